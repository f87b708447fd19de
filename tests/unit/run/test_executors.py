"""The executors: order kept, one bad item (or a dying worker) never stops the others;
a cluster whose workers do not see a day is refused before any work is sent."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from pipeline.errors import UsageError
from pipeline.run.executors import (
    day_listing,
    listing_mismatch,
    make_executor,
)


def _square(x: int) -> int:
    if x == 3:
        raise ValueError("three is bad")
    return x * x


def _die(x: int) -> int:
    if x == 1:
        os._exit(7)  # a worker killed under its item
    return x


@pytest.mark.parametrize("jobs", [1, 2])
def test_executor_map_keeps_order_and_isolates_errors(jobs: int) -> None:
    seen: list[int] = []
    with make_executor(jobs) as ex:
        outs = ex.map(_square, list(range(6)), seen.append)
    assert [o.value for o in outs] == [0, 1, 4, None, 16, 25]
    assert outs[3].error == "ValueError: three is bad"
    assert not outs[3].ok and outs[2].ok
    assert sum(seen) == 6


def test_process_executor_survives_a_dying_worker() -> None:
    with make_executor(2) as ex:
        outs = ex.map(_die, [0, 1, 2])
    assert not outs[1].ok
    assert "worker failed" in (outs[1].error or "")


def test_make_executor_rejects_bad_jobs() -> None:
    with (
        pytest.raises(ValueError, match="--jobs must be an integer >= 1, got 0"),
        make_executor(0),
    ):
        pass


# ------------------------------------------------------- a cluster's folder check

SAME = "(the workers must mount the same folders at the same paths)"


def test_day_listing_is_the_mcap_names_or_none(tmp_path: Path) -> None:
    day = tmp_path / "day"
    day.mkdir()
    for name in ("02-b.mcap", "01-a.mcap", "notes.txt"):
        (day / name).write_bytes(b"x")
    assert day_listing(day) == ["01-a.mcap", "02-b.mcap"]
    assert day_listing(tmp_path / "missing") is None
    assert day_listing(tmp_path) is None  # a folder without .mcap files


def test_listing_mismatch_names_the_worker_and_the_folder() -> None:
    here = {"/data/raw/d": ["01-a.mcap", "02-b.mcap"]}
    w = "tcp://10.0.0.7:40001"
    assert listing_mismatch(w, here, {"/data/raw/d": ["01-a.mcap", "02-b.mcap"]}) is None
    assert listing_mismatch(w, here, {"/data/raw/d": None}) == (
        f"worker {w} cannot see /data/raw/d {SAME}"
    )
    assert listing_mismatch(w, here, {"/data/raw/d": ["01-a.mcap"]}) == (
        f"worker {w} sees other files in /data/raw/d (1 .mcap files, no 02-b.mcap; here 2) {SAME}"
    )
    extra = listing_mismatch(w, here, {"/data/raw/d": ["01-a.mcap", "02-b.mcap", "03-c.mcap"]})
    assert extra == (
        f"worker {w} sees other files in /data/raw/d (3 .mcap files, an extra 03-c.mcap; "
        f"here 2) {SAME}"
    )
    failed = listing_mismatch(w, here, ModuleNotFoundError("No module named 'pipeline'\nmore"))
    assert failed == (
        f"worker {w} failed the folder check: ModuleNotFoundError: No module named 'pipeline' "
        "(the scheduler and the workers must have this version of the package installed)"
    )


@pytest.fixture(scope="module")
def two_threads_cluster() -> Iterator[Any]:
    """An in-process cluster of two single-thread workers (they share this process's
    module globals, so a test can give one of them another view of the folders)."""
    import distributed

    with distributed.LocalCluster(
        n_workers=2, processes=False, threads_per_worker=1, dashboard_address=":0"
    ) as cluster:
        yield cluster


def test_cluster_check_names_the_worker_that_cannot_see_the_day(
    two_threads_cluster: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import distributed

    import pipeline.run.executors as executors

    day = tmp_path / "raw" / "2026-12-12"
    day.mkdir(parents=True)
    (day / "01-a.mcap").write_bytes(b"x")
    address = two_threads_cluster.scheduler_address
    with make_executor(scheduler=address, days=[day]) as ex:  # both workers see the day
        assert [o.value for o in ex.map(_square, [2, 4])] == [4, 16]
    blind = sorted(w.address for w in two_threads_cluster.workers.values())[1]
    real = executors.day_listing

    def listing(folder: str | Path) -> list[str] | None:  # the blind worker's view
        return None if distributed.get_worker().address == blind else real(folder)

    monkeypatch.setattr(executors, "day_listing", listing)
    with (
        pytest.raises(UsageError) as err,
        make_executor(scheduler=address, days=[day]),
    ):
        pass
    assert str(err.value) == f"worker {blind} cannot see {day} {SAME}"


# ------------------------------------------------------------- what workers start with

_WORKER_START = """
import sys
from pipeline.run.executors import make_executor


def first_compiled_call(x):
    before = set(sys.modules)
    import numba

    value = numba.njit(lambda y: y + 1)(x)
    registries = ("numba.cpython", "numba.np", "numba.core.typing")  # ~70 modules
    return value, sorted(m for m in set(sys.modules) - before if m.startswith(registries))


if __name__ == "__main__":
    with make_executor(2, preload=["pipeline.physics.simulate"]) as ex:
        outs = ex.map(first_compiled_call, [1, 2])
    print([o.value if o.ok else o.error for o in outs])
"""


def test_local_workers_start_with_the_preloads_and_numbas_target_ready(tmp_path: Path) -> None:
    # a fresh interpreter: the workers' first compiled call imports none of numba's
    # registrations (its target initialised once before the fork, not in every worker:
    # ~0.2 s each)
    assert _fresh_interpreter(tmp_path, _WORKER_START) == "[(2, []), (3, [])]"


def _fresh_interpreter(tmp_path: Path, script: str, **modules: str) -> str:
    """The standard output (stripped) of ``script`` run by a fresh interpreter, with
    ``tmp_path`` (holding ``modules``: name -> source) as its first argument."""
    for name, source in modules.items():
        (tmp_path / f"{name}.py").write_text(source, encoding="utf-8")
    path = tmp_path / "script.py"
    path.write_text(script, encoding="utf-8")
    done = subprocess.run(
        [sys.executable, str(path), str(tmp_path)],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    return done.stdout.strip()


_LATER = """
import os
import sys
import time

sys.path.insert(0, sys.argv[1])
from pipeline.run.executors import make_executor


def seen(seconds):
    time.sleep(seconds)
    return os.getpid(), "sp_later_module" in sys.modules


if __name__ == "__main__":
    later = ["sp_no_such_module", "sp_later_module"]
    with make_executor(2, preload=["json"], later_modules=later) as ex:
        running = ex.start(seen, [0.5, 0.5])
        meanwhile = ex.start(seen, [0.0])  # the first work still runs: the same workers
        first = running.results() + meanwhile.results()
        second = ex.map(seen, [0.0, 0.0, 0.0, 0.0])
    pids = [{o.value[0] for o in outs} for outs in (first, second)]
    print(
        [o.value[1] for o in first],
        [o.value[1] for o in second],
        not pids[0] & pids[1],
        "sp_later_module" in sys.modules,
    )
"""


def test_later_modules_are_imported_meanwhile_and_the_next_workers_start_with_them(
    tmp_path: Path,
) -> None:
    # a fresh interpreter: the first workers are forked before the later import and do
    # not have it, nor does work submitted while theirs runs; the next submission once
    # they are idle forks new workers (other pids) that do; an import that fails in the
    # background stops nothing
    out = _fresh_interpreter(tmp_path, _LATER, sp_later_module="VALUE = 1\n")
    assert out == "[False, False, False] [True, True, True, True] True True"


_LONG_LIVED = """
import gc
import sys

from pipeline.run.executors import long_lived_imports

sys.path.insert(0, sys.argv[1])
frozen = gc.get_freeze_count()
with long_lived_imports():
    inside = gc.isenabled()
nothing_imported = (gc.isenabled(), gc.get_freeze_count() - frozen)
with long_lived_imports():
    import sp_fresh_module
after = (gc.isenabled(), gc.get_freeze_count() - frozen >= len(sp_fresh_module.TABLE))
gc.disable()
with long_lived_imports():
    pass
print(inside, nothing_imported, after, gc.isenabled())
"""


def test_long_lived_imports_collect_nothing_and_freeze_only_what_they_imported(
    tmp_path: Path,
) -> None:
    # in a fresh interpreter: freezing every live object is not for a test session
    table = "TABLE = [[i] for i in range(1000)]\n"
    out = _fresh_interpreter(tmp_path, _LONG_LIVED, sp_fresh_module=table)
    # off inside; nothing imported: on again, nothing frozen; the module's 1000 lists
    # frozen; a caller's disabled collector stays disabled
    assert out == "False (True, 0) (True, True) False"
