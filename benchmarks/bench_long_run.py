"""Benchmark: peak memory and time of processing a long white-noise run (issue 13).

Builds two virtual-lab days from the embedded schedule (``configs/lab-2026-12-12.toml``)
cut to its identification runs - the white-noise run, lengthened, and the 25 s actuator
test - once, into a cache folder:

* the baseline: a 1-minute white-noise run (the embedded day's);
* the long run: ``--minutes`` (default 60) of white noise at 1 kHz.

Each day is processed cold with ``python -m pipeline run DAY --out OUT --jobs 1`` in a
fresh process, and that process's peak resident memory is read from the kernel
(``os.wait4``: ``ru_maxrss``, the whole process, interpreter and imports included).
"Raw sample data" is the bytes of the samples the files hold, 8 bytes a sample (the raw
format's doubles), every topic (DAQ channels, the table drive; docs/long-runs.md).

Prints, per day: data duration (the trials' recorded seconds), raw sample bytes, peak
RSS, RSS / raw bytes, processing seconds per data-minute; then the long run against the
baseline measured in the same call: the ratios of RSS / raw bytes and of seconds per
data-minute. Targets: RSS <= 3x the raw sample data on the long run; seconds per
data-minute of the long run at most ~1.2x the baseline's (linear in duration). Also
printed: the long run's peak above the baseline's, per raw byte it adds (what the
data costs beyond the fixed footprint of the process; docs/long-runs.md).

Usage::

    .venv/bin/python benchmarks/bench_long_run.py [--minutes 60] [--days-dir DIR]
        [--repeats 1]
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
LAB_CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"
ID_TRIALS = ("white-noise-id", "actuator-id")


def schedule(minutes: float) -> dict[str, Any]:
    """The embedded schedule: its identification runs only, the white noise ``minutes`` long."""
    raw = copy.deepcopy(tomllib.loads(LAB_CONFIG.read_text()))
    raw["trials"] = [t for t in raw["trials"] if t["name"] in ID_TRIALS]
    raw["excitations"]["white_noise"]["duration_s"] = 60.0 * minutes
    # the committed day's drive tapers its acceleration (it was recorded so); a long
    # run needs the displacement taper, else its table walks off (docs/long-runs.md)
    raw["excitations"]["white_noise"]["taper"] = "displacement"
    return raw


def _in_child(code: str, *args: str) -> str:
    """Run ``code`` in a fresh Python (its stdout returned): the benchmark's own process
    stays small, so the processes it forks start small (a forked child's peak RSS
    counts the parent's pages until it execs)."""
    done = subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, capture_output=True,
                          text=True, env={**os.environ, "RERUN_ANALYTICS": "0"})  # fmt: skip
    if done.returncode != 0:
        raise RuntimeError(done.stderr[-2000:])
    return done.stdout


_BUILD = """
import json, sys
from pipeline.lab.day import build_day
build_day(json.loads(sys.argv[1]), sys.argv[2])
"""

_COUNT = """
import sys
from pathlib import Path
from pipeline.ingest import read_trial
n, seconds = 0, 0.0
for p in sorted(Path(sys.argv[1]).glob("*.mcap")):
    trial = read_trial(p)
    n += sum(int(ch.values_si.size) for ch in trial.channels.values())
    seconds += float(trial.t_s[-1] - trial.t_s[0])
print(8 * n, seconds)
"""


def build(folder: Path, minutes: float) -> Path:
    """The day of ``minutes`` of white noise (built once, in a child process; keyed by
    the schedule and the package's sources)."""
    src = b"".join(p.read_bytes() for p in sorted((ROOT / "pipeline").rglob("*.py")))
    key = hashlib.sha256(repr(schedule(minutes)).encode() + src).hexdigest()[:10]
    day = folder / f"white-noise-{minutes:g}min-{key}"
    if not day.is_dir():
        t = time.perf_counter()
        _in_child(_BUILD, json.dumps(schedule(minutes)), str(day))
        print(f"  built {day.name} in {time.perf_counter() - t:.1f} s", flush=True)
    return day


def raw_sample_bytes(day: Path) -> tuple[int, float]:
    """(8 x the samples the day's files hold, every topic; the trials' recorded seconds)."""
    n, seconds = _in_child(_COUNT, str(day)).split()
    return int(n), float(seconds)


def process(day: Path, out: Path) -> tuple[float, int]:
    """(wall seconds, peak RSS bytes) of one cold ``python -m pipeline run --jobs 1``."""
    cmd = [sys.executable, "-m", "pipeline", "-q", "run", str(day), "--out", str(out)]
    cmd += ["--jobs", "1", "--no-progress"]
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)  # fmt: skip
    assert proc.stderr is not None
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    dt = time.perf_counter() - t
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} -> {proc.returncode}\n{err.decode()[-2000:]}")
    return dt, int(usage.ru_maxrss) * 1024  # kB on Linux


def measure(day: Path, repeats: int, scratch: Path) -> dict[str, float]:
    raw, seconds = raw_sample_bytes(day)
    runs = []
    for r in range(repeats):
        out = scratch / f"{day.name}-{r}"
        runs.append(process(day, out))
    wall = statistics.median(w for w, _ in runs)
    rss = max(m for _, m in runs)
    return {"seconds": seconds, "raw": raw, "rss": rss, "wall": wall,
            "per_min": wall / (seconds / 60.0)}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="the long run's white noise")
    ap.add_argument("--days-dir", type=Path, default=None,
                    help="where the built days are kept (default: in the temp dir)")  # fmt: skip
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    folder = args.days_dir or Path(tempfile.gettempdir()) / "shaketable-bench-long-run"
    folder.mkdir(parents=True, exist_ok=True)
    days = {"baseline (1 min)": build(folder, 1.0),
            f"long ({args.minutes:g} min)": build(folder, args.minutes)}  # fmt: skip
    res = {}
    with tempfile.TemporaryDirectory() as scratch:
        for name, day in days.items():
            res[name] = m = measure(day, args.repeats, Path(scratch))
            print(f"{name:>18}: {m['seconds']:8.1f} s of data, raw samples "
                  f"{m['raw'] / 1e6:8.1f} MB, peak RSS {m['rss'] / 1e6:8.1f} MB "
                  f"= {m['rss'] / m['raw']:5.2f} x raw, {m['wall']:6.1f} s "
                  f"= {m['per_min']:5.2f} s per data-minute", flush=True)  # fmt: skip
    base, long = res["baseline (1 min)"], res[f"long ({args.minutes:g} min)"]
    per_raw = (long["rss"] / long["raw"]) / (base["rss"] / base["raw"])
    above = (long["rss"] - base["rss"]) / (long["raw"] - base["raw"])
    print(f"long / baseline: RSS per raw byte {per_raw:.2f}x, "
          f"seconds per data-minute {long['per_min'] / base['per_min']:.2f}x "
          f"(targets: RSS <= 3x raw on the long run, time per data-minute <= ~1.2x)")  # fmt: skip
    print(f"long - baseline: peak RSS above the baseline's (the interpreter, libraries, "
          f"compiled kernels and report the 1-minute day needs too) = {above:.2f} x the "
          f"raw samples the long day adds")  # fmt: skip


if __name__ == "__main__":
    main()
