"""One run at a time per output folder, arguments checked before the cached-day answer,
and the stage cache pruned.

The lock tests start real ``shaketable run`` processes on a small synthetic day
(tests/builders/raw_files.py). A run is caught while it holds the lock (its lock file
names it) and stopped there with SIGSTOP, so the second run meets a held lock every
time, whatever the machine's speed; nothing waits on a clock.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipeline import process_day
from pipeline.cli import main
from pipeline.errors import EXIT_OK, EXIT_TRIALS_FAILED, EXIT_USAGE
from pipeline.run.cache import StageCache, cache_entries, prune
from pipeline.run.manifest import (
    LOCK,
    MANIFEST,
    OutputLocked,
    cache_references,
    output_lock,
    prune_cache,
    record_outputs,
)
from tests.builders.raw_files import write_raw_trial

ROOT = Path(__file__).resolve().parents[3]
ENV = {**os.environ, "RERUN_ANALYTICS": "0"}
FINISHED = (EXIT_OK, EXIT_TRIALS_FAILED)  # the synthetic day's trials may fail identification


def small_day(folder: Path, seed: int = 0) -> Path:
    folder.mkdir(parents=True)
    write_raw_trial(
        folder / "01-noise.mcap",
        trial_id="2026-12-12/01",
        sequence=1,
        kind="identification",
        control_law="none",
        seed=seed,
    )
    write_raw_trial(folder / "02-quake.mcap", trial_id="2026-12-12/02", sequence=2, seed=seed)
    return folder


def run_cmd(day: Path, out: Path, *extra: str) -> list[str]:
    cmd = [sys.executable, "-m", "pipeline", "run", str(day), "--out", str(out)]
    return [*cmd, "--no-progress", "--jobs", "1", *extra]


def start_holding(day: Path, out: Path) -> subprocess.Popen[str]:
    """A run started and stopped (SIGSTOP) while it holds ``out``'s lock."""
    proc = subprocess.Popen(
        run_cmd(day, out), cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    lock = out / LOCK
    deadline = time.monotonic() + 120  # a guard against a hung test, not a measurement
    while True:
        assert proc.poll() is None, f"the run ended before it was caught: {proc.communicate()}"
        assert time.monotonic() < deadline, "the run never took the lock"
        try:
            holder = json.loads(lock.read_text(encoding="utf-8") or "{}")
        except (OSError, ValueError):
            holder = {}
        if holder.get("pid") == proc.pid:
            proc.send_signal(signal.SIGSTOP)
            return proc
        time.sleep(0.005)


# ------------------------------------------------------------------------ the lock


def test_second_run_fails_or_waits_while_the_first_writes(tmp_path: Path) -> None:
    day = small_day(tmp_path / "raw" / "2026-12-12")
    out = tmp_path / "out"
    first = start_holding(day, out)
    try:
        second = subprocess.run(
            run_cmd(day, out), cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120
        )
        assert second.returncode == EXIT_USAGE, second.stderr
        assert f"output folder {out} is in use by another shaketable command (pid " in (
            second.stderr
        )
        assert f"(pid {first.pid} on " in second.stderr
        assert "--wait SECONDS" in second.stderr
        assert not (out / MANIFEST).exists()  # the second run wrote nothing

        # a third run that waits: it says so, then runs after the first one finished
        third = subprocess.Popen(
            run_cmd(day, out, "--wait", "600"), cwd=ROOT, env=ENV, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert third.stderr is not None
        seen = []
        for line in third.stderr:
            seen.append(line)
            if "waiting up to 600 s for it to finish" in line:
                break
        else:
            pytest.fail(f"the waiting run never said it waits: {''.join(seen)}")
        assert f"(pid {first.pid} on " in seen[-1]
    finally:
        first.send_signal(signal.SIGCONT)
    _, err1 = first.communicate(timeout=300)
    assert first.returncode in FINISHED, err1
    out3, err3 = third.communicate(timeout=300)
    assert third.returncode in FINISHED, err3
    assert "unchanged (cached)" in out3  # it found the first run's finished outputs
    assert (out / LOCK).read_text() == ""  # an idle folder's lock names nobody


def test_a_killed_holder_leaves_the_folder_free(tmp_path: Path) -> None:
    day = small_day(tmp_path / "raw" / "2026-12-12")
    out = tmp_path / "out"
    first = start_holding(day, out)
    first.send_signal(signal.SIGKILL)
    first.communicate(timeout=60)
    assert first.returncode == -signal.SIGKILL
    assert json.loads((out / LOCK).read_text())["pid"] == first.pid  # stale text, no lock
    again = subprocess.run(
        run_cmd(day, out), cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300
    )
    assert again.returncode in FINISHED, again.stderr
    assert "trials processed" in again.stdout and "unchanged" not in again.stdout
    assert (out / MANIFEST).is_file()


def test_lock_in_one_process_blocks_another_holder(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with output_lock(out, command="test"):
        holder = json.loads((out / LOCK).read_text())
        assert holder["pid"] == os.getpid() and holder["command"] == "test"
        with (
            pytest.raises(OutputLocked, match="is in use by another shaketable command"),
            output_lock(out),
        ):
            pass
        with pytest.raises(OutputLocked, match=r"after waiting 0\.2 s"), output_lock(out, 0.2):
            pass
    with output_lock(out):  # released
        pass
    with pytest.raises(ValueError, match="wait_s must be >= 0"), output_lock(out, wait_s=-1):
        pass


def test_run_into_a_locked_folder_is_a_usage_error(tmp_path: Path) -> None:
    day = small_day(tmp_path / "raw" / "2026-12-12")
    out = tmp_path / "out"
    with output_lock(out):
        assert main(["-q", "run", str(day), "--out", str(out), "--no-progress", "-j", "1"]) == (
            EXIT_USAGE
        )
        assert main(["-q", "cache", "prune", str(out)]) == EXIT_USAGE
        # the sweep uses <out>/sweep/.cache with --out <out>/sweep: it locks <out>/sweep
        sweep_out = out / "sweep"
        with output_lock(sweep_out):
            assert main(["-q", "sweep", str(day), "--out", str(sweep_out)]) == EXIT_USAGE
        assert not (sweep_out / "sweep.csv").exists()
        with pytest.raises(OutputLocked):
            process_day(day, out)
    assert not (out / MANIFEST).exists()
    assert main(["-q", "run", str(day), "--out", str(out), "--wait", "-1"]) == EXIT_USAGE


# ------------------------------------------------------ arguments before the cache


def test_bad_jobs_fail_even_when_the_day_is_cached(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    day = small_day(tmp_path / "raw" / "2026-12-12")
    out = tmp_path / "out"
    args = ["-q", "run", str(day), "--out", str(out), "--no-progress"]
    assert main([*args, "-j", "1"]) in FINISHED
    manifest = (out / MANIFEST).read_bytes()
    assert process_day(day, out).from_cache  # the day is current
    for text in ("0", "-3"):
        assert main([*args, "-j", text]) == EXIT_USAGE
    for jobs in (0, -3):
        with pytest.raises(ValueError, match="--jobs must be an integer >= 1"):
            process_day(day, out, jobs=jobs)
    assert (out / MANIFEST).read_bytes() == manifest  # nothing touched

    # another day into the same folder (one run after the other) says what it replaces
    other = small_day(tmp_path / "raw" / "2026-12-13")
    caplog.clear()
    assert main(["-q", "run", str(other), "--out", str(out), "--no-progress", "-j", "1"]) in (
        FINISHED
    )
    assert "2026-12-13: replacing the report of day '2026-12-12' in" in caplog.text


# ------------------------------------------------------------------ cache pruning


def _cache_with_entries(out: Path) -> dict[str, int]:
    """Five entries of known sizes and ages; returns name -> size. The manifest lists
    ``front/b`` and ``identify/d``."""
    cache = StageCache(out / ".cache")
    blobs = {"front/a": 1000, "front/b": 2000, "front/c": 3000, "identify/d": 4000}
    blobs["resimulate/e"] = 5000
    sizes = {}
    for age, (name, n) in enumerate(blobs.items()):
        stage, key = name.split("/")
        cache.put(stage, key, b"x" * n)
        p = out / ".cache" / stage / f"{key}.pkl"
        t = 1_700_000_000 + 100 * age  # a the oldest, e the newest
        os.utime(p, (t, t))
        sizes[name] = p.stat().st_size
    (out / ".cache" / "front" / ".tmp-unfinished.pkl").write_bytes(b"y" * 10)
    record_outputs(
        out, {}, {}, source_key="s", day_key="d", cache_entries=["identify/d", "front/b"]
    )
    return sizes


def _names(entries: object) -> set[str]:
    return {e.name for e in entries}  # type: ignore[attr-defined]


def test_prune_removes_unreferenced_entries_oldest_first(tmp_path: Path) -> None:
    out = tmp_path / "out"
    sizes = _cache_with_entries(out)
    assert cache_references(out) == {"front/b", "identify/d"}
    assert _names(cache_entries(out / ".cache")) == set(sizes)  # the temporary is no entry

    res = prune_cache(out)
    assert _names(res.removed) == {"front/a", "front/c", "resimulate/e"}
    assert res.removed_bytes == sizes["front/a"] + sizes["front/c"] + sizes["resimulate/e"]
    assert _names(res.kept) == {"front/b", "identify/d"}
    assert res.kept_bytes == sizes["front/b"] + sizes["identify/d"]
    assert _names(cache_entries(out / ".cache")) == {"front/b", "identify/d"}
    assert (out / ".cache" / "front" / ".tmp-unfinished.pkl").exists()  # not ours to judge


def test_prune_to_a_size_takes_unreferenced_then_referenced_oldest_first(
    tmp_path: Path,
) -> None:
    out = tmp_path / "out"
    sizes = _cache_with_entries(out)
    total = sum(sizes.values())
    # room for all but the oldest unreferenced entry: only front/a goes
    res = prune(out / ".cache", cache_references(out), max_bytes=total - sizes["front/a"])
    assert _names(res.removed) == {"front/a"}
    # down to what front/b and identify/d hold minus one byte: every unreferenced entry,
    # then the oldest referenced one (front/b) go
    cap = sizes["front/b"] + sizes["identify/d"] - 1
    res = prune(out / ".cache", cache_references(out), max_bytes=cap)
    assert _names(res.removed) == {"front/c", "resimulate/e", "front/b"}
    assert _names(res.kept) == {"identify/d"} and res.kept_bytes == sizes["identify/d"] <= cap


def test_prune_all_and_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    sizes = _cache_with_entries(out)
    cap_mb = (sizes["identify/d"] + sizes["resimulate/e"]) / 1e6
    assert main(["cache", "prune", str(out), "--max-size", f"{cap_mb}"]) == EXIT_OK
    assert _names(cache_entries(out / ".cache")) == {"front/b", "identify/d"}
    assert "removed 3 cache entries" in capsys.readouterr().out
    assert main(["cache", "prune", str(out), "--all"]) == EXIT_OK
    assert cache_entries(out / ".cache") == []
    assert "removed 2 cache entries" in capsys.readouterr().out
    assert main(["cache", "prune", str(tmp_path / "nope")]) == EXIT_USAGE
    assert main(["cache", "prune", str(out), "--max-size", "-1"]) == EXIT_USAGE
    with pytest.raises(SystemExit):  # argparse: --all and --max-size exclude each other
        main(["cache", "prune", str(out), "--all", "--max-size", "1"])


def test_a_cache_hit_makes_an_entry_the_newest(tmp_path: Path) -> None:
    cache = StageCache(tmp_path)
    cache.put("front", "k", [1, 2, 3])
    p = tmp_path / "front" / "k.pkl"
    os.utime(p, (1_700_000_000, 1_700_000_000))
    assert cache.get("front", "k") == [1, 2, 3]
    assert p.stat().st_mtime > 1_700_000_000 + 3600


def test_prune_after_a_changed_trial_keeps_what_the_outputs_came_from(tmp_path: Path) -> None:
    day = small_day(tmp_path / "raw" / "2026-12-12")
    out = tmp_path / "out"
    assert main(["-q", "run", str(day), "--out", str(out), "--no-progress", "-j", "1"]) in (
        FINISHED
    )
    first_refs = cache_references(out)
    assert {r.split("/")[0] for r in first_refs} >= {"reconstruct"}
    assert first_refs <= _names(cache_entries(out / ".cache"))
    (day / "02-quake.mcap").unlink()  # the trial re-logged: other content
    write_raw_trial(day / "02-quake.mcap", trial_id="2026-12-12/02", sequence=2, seed=7)
    assert main(["-q", "run", str(day), "--out", str(out), "--no-progress", "-j", "1"]) in (
        FINISHED
    )
    refs = cache_references(out)
    stale = first_refs - refs
    assert stale, "the changed trial's old front entry should no longer be referenced"
    before = _names(cache_entries(out / ".cache"))
    assert stale <= before

    res = prune_cache(out)
    assert stale <= _names(res.removed)
    assert _names(res.kept) == refs == _names(cache_entries(out / ".cache"))
    assert process_day(day, out).from_cache  # the outputs stay current
