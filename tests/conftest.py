"""Shared fixtures: the committed day, six of its trials (:data:`SUBSET_STEMS`), a
second generated day, and each processed.

The committed day runs on the virtual lab's frame rig (outside the pipeline's model
class, issue 21); the second day on the idealised shear rig (inside it), with another
noise seed and another draw of the rig, for the checks that need the model class and
to show that nothing got worse there.

The processed days are session-scoped: the (slow) processing runs once per test
session, and every end-to-end test that asks for it reads the same output folder. The
committed day's and its subset's are shared by the pytest-xdist workers too
(:func:`shared_output`): the first worker to ask processes the day, under a lock, and
the others wait for it and load the finished folder. A test that needs a processed day,
not all 16 trials, takes the subset (about 60 % of the whole day's CPU time).

The suite runs on every core (``-n auto --dist loadgroup``, pyproject.toml): a test
module's tests stay on one worker, so its module-scoped fixtures (a fault day, a rig's
day) are built once; the modules in one of :data:`SHARED_GROUPS` share a worker, so the
session-scoped days they all ask for are processed once.
"""

from __future__ import annotations

import fcntl
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
COMMITTED_DAY = ROOT / "raw" / "2026-12-12"
LAB_CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"
#: The committed day's trials a whole-day test runs when it needs a day, not all 16 of
#: it (:func:`subset_day`): the identification runs, El Centro uncontrolled, with LQR
#: and with the modified law, and a repeat of the LQR run (a Table 1 repeat group).
SUBSET_STEMS = (
    "01-white-noise-id",
    "02-actuator-id",
    "03-el-centro-none",
    "04-el-centro-lqr",
    "05-el-centro-mbb3",
    "12-el-centro-lqr-r2",
)
#: The same schedule on the idealised shear rig (``[rig]`` absent: kind "shear").
SHEAR_LAB_CONFIG = ROOT / "configs" / "lab-2026-12-12-shear.toml"

#: The second day (idealised rig): another noise seed and another draw of the true rig.
SECOND_DAY_SEED = 4242
SECOND_DAY_RIG_SEED = 777

os.environ.setdefault("RERUN_ANALYTICS", "0")

#: Modules that share a pytest-xdist worker (their session-scoped processed second day
#: is built once); every other module is a group of its own.
SHARED_GROUPS = {
    "tests.e2e.test_report": "second-day",
    "tests.e2e.test_estimation": "second-day",
}
#: Modules whose tests are grouped by their parametrization instead (``<module>[<id>]``):
#: each parameter of the module-scoped fixture they all take builds a day of its own,
#: so the days can go to different workers (finer units for the two workers to share).
SPLIT_BY_PARAM = {"tests.e2e.test_rigs"}


#: The groups that take longest (worker seconds in CI, ecfc9c4's fresh-clone run, and
#: CPU seconds of ebae48f's groups at -n 0: coverage 168, the second day 110 with the
#: committed day, test_process_day's slow tests 114, the drafted maps 57, the rebuilt
#: day 39, the paper study's rerun 36, the three rig days 56, the record checks 18),
#: longest first. They are sent to the workers first and every other group after them
#: (``--no-loadscope-reorder``, pyproject.toml; xdist would otherwise send the groups
#: with the most tests first, which puts most of these last, so that one worker ran a
#: long group alone at the end): the longest jobs first, the short ones fill in at the
#: end. Only the order depends on this list.
LONGEST_GROUPS = (
    "second-day",
    "tests.e2e.test_coverage",
    "tests.unit.run.test_process_day",
    "tests.e2e.test_rates",
    "tests.e2e.test_faults",
    "tests.e2e.test_import_draft",
    "tests.unit.lab.test_lab",
    "tests.e2e.test_dask_cluster",
    "tests.e2e.test_paper_regime",
    "tests.e2e.test_import",
    "tests.unit.test_paper",
    "tests.e2e.test_reproducible",
    "tests.e2e.test_frame_limit_cycle",
    "tests.e2e.test_rigs[5story-floor1]",
    "tests.e2e.test_rigs[5story-floor2]",
    "tests.e2e.test_signal_faults",
    "tests.e2e.test_limit_cycle",
    "tests.unit.run.test_record_checks",
    "tests.e2e.test_rigs[1story-floor1]",
    "tests.unit.identify.test_identify",
    "tests.unit.lab.test_frame_rig",
    "tests.e2e.test_report_browser",
    "tests.e2e.test_piston_force",
    "tests.unit.sweep.test_sweep",
)


def _group(item: pytest.Item) -> str:
    """The ``xdist_group`` name of the test ``item`` (its mark's first argument)."""
    mark = item.get_closest_marker("xdist_group")
    assert mark is not None, item.nodeid
    return str(mark.args[0] if mark.args else mark.kwargs.get("name"))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Each test in its module's ``xdist_group`` (:data:`SHARED_GROUPS`, else the
    module's own), for ``--dist loadgroup``; an explicit ``xdist_group`` mark stands.
    Then the tests in the order the groups are to start: :data:`LONGEST_GROUPS` in its
    order, then the other groups with slow tests, then the rest (each in collection
    order: a stable sort)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            module = item.module.__name__ if item.module is not None else item.nodeid
            group = SHARED_GROUPS.get(module, module)
            if module in SPLIT_BY_PARAM:
                callspec = getattr(item, "callspec", None)
                assert callspec is not None, f"{item.nodeid}: not parametrized"
                group = f"{module}[{callspec.id}]"
            item.add_marker(pytest.mark.xdist_group(group))
    slow = {_group(item) for item in items if item.get_closest_marker("slow") is not None}
    rank = {name: i for i, name in enumerate(LONGEST_GROUPS)}

    def start(item: pytest.Item) -> int:
        group = _group(item)
        return rank.get(group, len(rank) + (group not in slow))

    items.sort(key=start)


@pytest.fixture(scope="session")
def committed_day() -> Path:
    assert COMMITTED_DAY.is_dir(), f"the embedded day {COMMITTED_DAY} is missing"
    return COMMITTED_DAY


@contextmanager
def shared_output(tmp_path_factory: pytest.TempPathFactory, name: str) -> Iterator[Path]:
    """A folder ``name`` that every pytest-xdist worker of this session sees at the same
    path, held under an exclusive lock (``fcntl.flock`` on ``name.lock`` beside it) while
    the ``with`` block runs: the first worker makes what it holds, the others find it
    made. Without xdist the folder is in the session's own temporary folder."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # the session's root, shared by its workers (popen-gw0, ...)
    with open(base / f"{name}.lock", "w", encoding="utf-8") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield base / name
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def process_once(day: Path, name: str, tmp_path_factory: pytest.TempPathFactory):
    """``day`` processed with the default config into the shared folder ``name``
    (:func:`shared_output`), once for all the session's workers: the first processes
    it, a later one loads the finished folder (``DayResult.load``, as a run from the
    cache returns it). A DayResult."""
    from pipeline import DayResult, process_day

    with shared_output(tmp_path_factory, name) as folder:
        out, done = folder / day.name, folder / f"{day.name}.done"
        if done.is_file():
            return DayResult.load(out)
        result = process_day(day, out, use_cache=True)
        done.touch()
        return result


@pytest.fixture(scope="session")
def processed_day(committed_day: Path, tmp_path_factory: pytest.TempPathFactory):
    """The committed day processed with the default config (a DayResult), once for all
    the session's workers (:func:`process_once`)."""
    return process_once(committed_day, "processed", tmp_path_factory)


@pytest.fixture(scope="session")
def subset_day(committed_day: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """:data:`SUBSET_STEMS` of the committed day, with their truth, in a folder of its
    own (the same for all the session's workers; tests that change files copy it):
    ``<folder>/raw/2026-12-12``, as a checkout holds its day."""
    from tests.builders.raw_files import copy_day

    with shared_output(tmp_path_factory, "subset") as folder:
        day = folder / "raw" / committed_day.name
        done = folder / f"{committed_day.name}.done"
        if not done.is_file():
            shutil.rmtree(day, ignore_errors=True)  # a worker's copy cut short
            copy_day(committed_day, day, SUBSET_STEMS)
            done.touch()
        return day


@pytest.fixture(scope="session")
def processed_subset_day(subset_day: Path, tmp_path_factory: pytest.TempPathFactory):
    """:func:`subset_day` processed with the default config (a DayResult), once for all
    the session's workers (:func:`process_once`)."""
    return process_once(subset_day, "processed-subset", tmp_path_factory)


@pytest.fixture(scope="session")
def second_day(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A day of the idealised shear rig, with a different seed and a differently
    perturbed rig."""
    from pipeline.lab.day import build_day

    out = tmp_path_factory.mktemp("second") / "2026-12-13"
    build_day(SHEAR_LAB_CONFIG, out, seed=SECOND_DAY_SEED, rig_seed=SECOND_DAY_RIG_SEED)
    return out


@pytest.fixture(scope="session")
def processed_second_day(second_day: Path, tmp_path_factory: pytest.TempPathFactory):
    from pipeline import process_day

    out = tmp_path_factory.mktemp("processed2") / second_day.name
    return process_day(second_day, out, use_cache=True)
