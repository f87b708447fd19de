"""Faults of the machine, not of the data: a read-only output folder, a full disk, a
raw file name of 250 bytes, SIGTERM. Each ends in one clear line, the documented exit
code (README.md, "Exit codes"), the output folder's lock released and emptied, and no
half-written file (docs/faults.md, "The machine").

The full disk and the read-only folder are simulated by monkeypatching (a small tmpfs
is not available here): the atomic writer raising ENOSPC, the lock file's ``open``
raising EROFS. SIGTERM goes to a real ``shaketable run`` process caught while it holds
the lock (:func:`tests.unit.run.test_lock_and_cache.start_holding`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from pipeline import process_day
from pipeline.cli import main
from pipeline.errors import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_TRIALS_FAILED, EXIT_USAGE
from pipeline.io import NAME_MAX_BYTES, atomic_write_text
from pipeline.run.manifest import LOCK, MANIFEST
from tests.builders.raw_files import write_raw_trial
from tests.unit.run.test_lock_and_cache import (
    ENV,
    FINISHED,
    ROOT,
    run_cmd,
    small_day,
    start_holding,
)


def _errors(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]


def _no_temporary_files(out: Path) -> None:
    assert [p.name for p in out.rglob("*.tmp")] == []
    assert [p.name for p in out.rglob(".tmp-*")] == []


def test_sigterm_is_handled_as_sigint(tmp_path: Path) -> None:
    day, out = small_day(tmp_path / "raw" / "2026-12-12"), tmp_path / "out"
    proc = start_holding(day, out)
    proc.send_signal(signal.SIGTERM)
    proc.send_signal(signal.SIGCONT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == EXIT_INTERRUPTED
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert "Traceback" not in stderr
    assert lines[-1].startswith("ERROR pipeline: terminated (SIGTERM): stopped;"), lines
    assert (out / LOCK).read_text(encoding="utf-8") == ""  # names no dead process
    _no_temporary_files(out)
    again = subprocess.run(run_cmd(day, out), cwd=ROOT, env=ENV, capture_output=True, text=True)
    assert again.returncode in FINISHED, again.stderr  # the lock is free


def _refuse_lock(monkeypatch: pytest.MonkeyPatch) -> None:
    """The lock file's ``os.open`` fails as on a read-only file system."""
    import pipeline.run.manifest as manifest

    real_open = os.open

    def ro_open(path: str | os.PathLike[str], flags: int, *args: int) -> int:
        if Path(path).name == LOCK:
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        return real_open(path, flags, *args)

    monkeypatch.setattr(manifest.os, "open", ro_open)


def test_read_only_output_folder_is_one_line_exit_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    day, out = small_day(tmp_path / "raw" / "2026-12-12"), tmp_path / "out"
    _refuse_lock(monkeypatch)
    code = main(["-q", "run", str(day), "--out", str(out), "--no-progress", "--jobs", "1"])
    assert code == EXIT_USAGE
    (msg,) = _errors(caplog)
    assert msg == (
        f"output folder {out} cannot be written (Read-only file system: {out / LOCK}); "
        "nothing written; make it writable or pass another --out"
    )
    assert sorted(p.name for p in out.iterdir()) == []


def test_read_only_output_folder_with_current_outputs_answers_them(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
    capsys: pytest.CaptureFixture[str],
) -> None:
    day, out = small_day(tmp_path / "raw" / "2026-12-12"), tmp_path / "out"
    first = main(["-q", "run", str(day), "--out", str(out), "--no-progress", "--jobs", "1"])
    assert first in FINISHED
    before = (out / MANIFEST).read_bytes()
    capsys.readouterr()
    caplog.clear()
    _refuse_lock(monkeypatch)
    code = main(["-q", "run", str(day), "--out", str(out), "--no-progress", "--jobs", "1"])
    assert code == first
    assert "unchanged (cached)" in capsys.readouterr().out
    assert _errors(caplog) == []
    assert (out / MANIFEST).read_bytes() == before


def test_full_disk_is_one_line_exit_3_and_no_trial_blamed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    import pipeline.io as io

    day, out = small_day(tmp_path / "raw" / "2026-12-12"), tmp_path / "out"

    @contextlib.contextmanager
    def full(path: str | os.PathLike[str]) -> Iterator[Path]:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        yield Path(path)  # pragma: no cover

    monkeypatch.setattr(io, "atomic_target", full)
    code = main(["-q", "run", str(day), "--out", str(out), "--no-progress", "--jobs", "1"])
    assert code == EXIT_INTERNAL
    errors = _errors(caplog)  # the synthetic day's identification may fail: logged
    (disk,) = [m for m in errors if "No space left" in m]  # said once, by the command
    assert errors[-1] == disk
    assert disk.startswith(f"{day.name}: cannot write {out}/"), disk
    assert disk.endswith(
        ": No space left on device; the run stopped (the files written are whole; the "
        "manifest still names the last complete run's outputs)"
    )
    assert not any("re-simulation failed" in m or "recording failed" in m for m in errors)
    assert (out / LOCK).read_text(encoding="utf-8") == ""
    assert not (out / MANIFEST).exists()
    _no_temporary_files(out)


def test_a_raw_file_name_of_250_bytes(tmp_path: Path) -> None:
    day = small_day(tmp_path / "raw" / "2026-12-12")
    name = "03-" + "x" * (250 - len("03-.mcap")) + ".mcap"
    assert len(os.fsencode(name)) == 250
    write_raw_trial(day / name, trial_id="2026-12-12/03", sequence=3, seed=3)
    out = tmp_path / "out"
    res = process_day(day, out, jobs=1)
    stems = {t["stem"]: t for t in res.summary["trials"]}
    assert set(stems) == {"01-noise", "02-quake", name[: -len(".mcap")]}
    assert stems[name[: -len(".mcap")]]["status"] == stems["02-quake"]["status"]
    assert (out / "trials" / f"{name[: -len('.mcap')]}.html").is_file()
    _no_temporary_files(out)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert len(summary["trials"]) == 3


@pytest.mark.parametrize("name", ["a" * 255, "é" * 127 + "a", "ab"])
def test_temporary_names_stay_within_255_bytes(tmp_path: Path, name: str) -> None:
    assert len(os.fsencode(name)) <= NAME_MAX_BYTES
    target = tmp_path / name
    atomic_write_text(target, "x")
    assert target.read_text(encoding="utf-8") == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


def _fill_disk(path: str) -> None:
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path)


def _bad_trial(path: str) -> None:
    raise OSError(errno.ENOENT, os.strerror(errno.ENOENT), path)


def test_a_worker_on_a_full_disk_stops_the_day_not_its_trial() -> None:
    from pipeline.run.executors import SerialExecutor, raise_write_fault

    (full,) = SerialExecutor().map(_fill_disk, ["/out/trials/a/simulation.parquet"])
    assert full.os_error == (errno.ENOSPC, "/out/trials/a/simulation.parquet")
    with pytest.raises(OSError, match=r"No space left on device: '/out/trials/a/simulation"):
        raise_write_fault(full)
    (missing,) = SerialExecutor().map(_bad_trial, ["/raw/gone.mcap"])
    raise_write_fault(missing)  # a trial's own error: its trial fails, the day goes on
    assert (
        missing.error == "FileNotFoundError: [Errno 2] No such file or directory: '/raw/gone.mcap'"
    )


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_failed_recording_fails_its_trial_and_day_rrd_is_made_without_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, jobs: int
) -> None:
    """A trial whose Rerun recording fails is reported failed, and ``day.rrd`` (made on
    a worker at first, with every trial) is made again without it."""
    import pipeline.report.rerun_export as rerun_export
    from tests.unit.report.test_rerun_export import read_rrd

    day, out = small_day(tmp_path / "raw" / "2026-12-12"), tmp_path / "out"
    write_trial_rrd = rerun_export.write_trial_rrd

    def broken(path: Path, result, *args, **kwargs):  # type: ignore[no-untyped-def]
        if result.outcome.stem == "02-quake":
            raise RuntimeError("the recorder broke")
        return write_trial_rrd(path, result, *args, **kwargs)

    monkeypatch.setattr(rerun_export, "write_trial_rrd", broken)  # the workers fork after
    code = main(["-q", "run", str(day), "--out", str(out), "--no-progress", "--jobs", str(jobs)])
    assert code == EXIT_TRIALS_FAILED
    trials = {t["stem"]: t for t in json.loads((out / "summary.json").read_text())["trials"]}
    assert trials["02-quake"]["status"] == "failed"
    assert trials["02-quake"]["error"] == "Rerun recording failed: RuntimeError: the recorder broke"
    assert trials["01-noise"]["status"] == "processed"
    entities = set(read_rrd(out / "day.rrd"))
    assert any("/01-noise/" in e for e in entities)
    assert not any("02-quake" in e for e in entities)
    assert not (out / "trials" / "02-quake.rrd").exists()
