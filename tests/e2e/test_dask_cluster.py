"""A real Dask cluster in another working folder (issue 25).

A ``dask scheduler`` and a ``dask worker --nworkers 2 --nthreads 1`` are started as
separate processes, in a temporary folder that is not the checkout, on 127.0.0.1 (the
scheduler picks a free port and writes it to its scheduler file). From the folder that
holds the committed day's six-trial subset as ``raw/2026-12-12`` (the session's
``subset_day``, laid out as the checkout holds its day),
``python -m pipeline run raw/2026-12-12 --scheduler ...`` with the day and the output
folder given as relative paths must process every trial, with the outputs of the local
run (the session's ``processed_subset_day``) apart from the documented run-specific
fields, compared by ``scripts/compare_outputs.py``, and ``table1.csv`` byte for byte.
It is the suite's one run of a day on Dask (the command calls the API's
``process_day(scheduler=...)`` path).

Workers that cannot see the day are made without a second mount namespace: the day is
given as ``/proc/self/cwd/raw/2026-12-12``, an absolute path that every process
resolves against its own working folder. The command, run in the checkout, sees the
committed day there; the workers, in the temporary folder, see no such folder (or, for
the second case, a folder with other files that the test puts there). That is what a
worker of a cluster that does not mount the same folders at the same paths sees, on any
Linux machine, with nothing to clean up but files.

No skip: without dask these tests fail.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import distributed  # a missing dask fails here: these tests must not skip
import pytest

from pipeline import DayResult

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
DAY = "raw/2026-12-12"
DASK = Path(sys.executable).with_name("dask")
#: The bound of every wait for the cluster (start, workers joining, shutdown), s.
CLUSTER_TIMEOUT_S = 60.0
SAME = "(the workers must mount the same folders at the same paths)"


@dataclass(frozen=True)
class Cluster:
    address: str
    workers: tuple[str, ...]
    cwd: Path  # the scheduler's and the workers' working folder


def _start(cmd: list[str], cwd: Path, log: Path) -> subprocess.Popen[bytes]:
    with log.open("wb") as f:
        return subprocess.Popen(
            cmd, cwd=cwd, stdout=f, stderr=subprocess.STDOUT, start_new_session=True
        )


def _stop(proc: subprocess.Popen[bytes]) -> None:
    """End the process and its children (its own session: its process group)."""
    if proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    assert DASK.is_file(), f"the dask command is missing: {DASK} (pip install dask[distributed])"
    cwd = tmp_path_factory.mktemp("dask-elsewhere")
    sched_file = cwd / "scheduler.json"
    procs: list[subprocess.Popen[bytes]] = []
    try:
        scheduler = [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0"]
        scheduler += ["--no-dashboard", "--scheduler-file", str(sched_file)]
        procs.append(_start(scheduler, cwd, cwd / "scheduler.log"))
        deadline = time.monotonic() + CLUSTER_TIMEOUT_S
        while not sched_file.is_file():
            assert procs[0].poll() is None, (cwd / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.2)
        time.sleep(0.2)  # the file is written whole, but give it a moment to be
        address = json.loads(sched_file.read_text())["address"]
        workers = [str(DASK), "worker", address, "--nworkers", "2", "--nthreads", "1"]
        workers += ["--host", "127.0.0.1", "--no-dashboard"]
        procs.append(_start(workers, cwd, cwd / "workers.log"))
        with distributed.Client(address, timeout=f"{CLUSTER_TIMEOUT_S}s") as client:
            client.wait_for_workers(2, timeout=CLUSTER_TIMEOUT_S)
            assert set(client.run(os.getcwd).values()) == {str(cwd)}
            joined = tuple(sorted(client.ncores()))
        yield Cluster(address, joined, cwd)
    finally:
        for p in reversed(procs):
            _stop(p)


def _run(
    day: str, out: Path, cluster: Cluster, cwd: Path = ROOT
) -> subprocess.CompletedProcess[str]:
    """``python -m pipeline run DAY --scheduler ...`` in ``cwd``, ``out`` relative to it."""
    cmd = [sys.executable, "-m", "pipeline", "run", day, "--scheduler", cluster.address]
    cmd += ["--out", os.path.relpath(out, cwd), "--no-progress"]
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def test_relative_day_on_a_cluster_elsewhere_equals_the_local_run(
    cluster: Cluster, subset_day: Path, processed_subset_day: DayResult, tmp_path: Path
) -> None:
    here = subset_day.parents[1]  # holds raw/2026-12-12, as the checkout does
    assert (here / DAY).resolve() == subset_day.resolve()
    assert not (cluster.cwd / DAY).exists()
    out = tmp_path / "dask"
    done = _run(DAY, out, cluster, cwd=here)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"{DAY}: 6/6 trials processed" in done.stdout
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert [t["status"] for t in summary["trials"]] == ["processed"] * 6
    assert summary["provenance"]["executor"] == f"dask:{cluster.address}"
    assert cluster.address.startswith("tcp://127.0.0.1:")
    table1 = (processed_subset_day.out_dir / "table1.csv").read_bytes()
    assert (out / "table1.csv").read_bytes() == table1
    assert processed_subset_day.summary["provenance"]["executor"] == "serial"
    compare = [sys.executable, str(ROOT / "scripts" / "compare_outputs.py")]
    compared = subprocess.run(
        [*compare, str(processed_subset_day.out_dir), str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert compared.returncode == 0, compared.stdout + compared.stderr
    assert re.fullmatch(r"0 differences over \d+ files\n", compared.stdout), compared.stdout


@pytest.mark.parametrize("view", ["no folder", "other files"])
def test_workers_that_cannot_see_the_day_exit_2_within_10_s(
    cluster: Cluster, tmp_path: Path, view: str
) -> None:
    day = f"/proc/self/cwd/{DAY}"  # the checkout's day here; the workers' folder's there
    theirs = cluster.cwd / DAY
    if view == "other files":
        theirs.mkdir(parents=True)
        shutil.copy2(ROOT / DAY / "01-white-noise-id.mcap", theirs)
    out = tmp_path / "out"
    try:
        t0 = time.monotonic()
        done = _run(day, out, cluster)
        elapsed_s = time.monotonic() - t0
    finally:
        shutil.rmtree(cluster.cwd / "raw", ignore_errors=True)
    assert done.returncode == 2, done.stdout + done.stderr
    assert elapsed_s < 10.0
    assert done.stdout == ""  # no trial reported, failed or not
    [line] = done.stderr.splitlines()
    worker = r"tcp://127\.0\.0\.1:\d+"
    n_here = len(list((ROOT / DAY).glob("*.mcap")))
    if view == "no folder":
        pattern = rf"ERROR pipeline: worker ({worker}) cannot see {re.escape(day)} "
    else:
        pattern = (
            rf"ERROR pipeline: worker ({worker}) sees other files in {re.escape(day)} "
            rf"\(1 \.mcap files, no 02-actuator-id\.mcap; here {n_here}\) "
        )
    m = re.fullmatch(pattern + re.escape(SAME), line)
    assert m, line
    assert m.group(1) in cluster.workers
    assert [p.name for p in out.iterdir()] == [".lock"]  # nothing written but the lock
    assert (out / ".lock").read_bytes() == b""  # the lock file of an idle folder
