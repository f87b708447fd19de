"""Shared fixtures: the committed day, a second generated day, and both processed.

The committed day runs on the virtual lab's frame rig (outside the pipeline's model
class, issue 21); the second day on the idealised shear rig (inside it), with another
noise seed and another draw of the rig, for the checks that need the model class and
to show that nothing got worse there.

The processed days are session-scoped: the (slow) processing runs once per test
session (once per pytest-xdist worker), and every end-to-end test that asks for it reads
the same output folder.

The suite runs on every core (``-n auto --dist loadgroup``, pyproject.toml): a test
module's tests stay on one worker, so its module-scoped fixtures (a fault day, a rig's
day) are built once; the modules in one of :data:`SHARED_GROUPS` share a worker, so the
session-scoped days they all ask for are processed once.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
COMMITTED_DAY = ROOT / "raw" / "2026-12-12"
LAB_CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"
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


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Each test in its module's ``xdist_group`` (:data:`SHARED_GROUPS`, else the
    module's own), for ``--dist loadgroup``; an explicit ``xdist_group`` mark stands."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            module = item.module.__name__ if item.module is not None else item.nodeid
            item.add_marker(pytest.mark.xdist_group(SHARED_GROUPS.get(module, module)))


@pytest.fixture(scope="session")
def committed_day() -> Path:
    assert COMMITTED_DAY.is_dir(), f"the embedded day {COMMITTED_DAY} is missing"
    return COMMITTED_DAY


@pytest.fixture(scope="session")
def processed_day(committed_day: Path, tmp_path_factory: pytest.TempPathFactory):
    """The committed day processed with the default config (a DayResult)."""
    from pipeline import process_day

    out = tmp_path_factory.mktemp("processed") / committed_day.name
    return process_day(committed_day, out, use_cache=True)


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
