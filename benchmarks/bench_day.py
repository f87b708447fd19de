"""Benchmark: processing whole days with ``shaketable run`` (the CLI, end to end).

Measures, with the command a user types (``python -m pipeline run``, a fresh process
each time, so imports count):

* cold: the committed day into an empty output folder (no stage cache), and the
  real-time factor (seconds of lab data per second of processing: the trials'
  recorded durations summed, over the cold time);
* warm: the same command again, nothing changed;
* 1, 2 and 4 generated days (``pipeline.lab.day.build_day`` with other seeds, built
  once into a temporary folder) with ``--jobs 1`` and ``--jobs 2``, cold.

Prints medians of repeats and the ratios against baselines measured in the same run:
``--jobs 2`` against ``--jobs 1`` on 4 days, and the time per day against 1 day
(linearity). Targets: cold < 10 s, warm < 1 s, linear in days, ``--jobs 2`` at least
1.7x faster than ``--jobs 1`` on 4 days (on a 2-core machine).

Usage::

    .venv/bin/python benchmarks/bench_day.py [--repeats 3] [--days-dir DIR] [--quick]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DAY = ROOT / "raw" / "2026-12-12"
LAB_CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"
SEEDS = (101, 202, 303, 404)


def run_cli(days: list[Path], out: Path, jobs: int = 1) -> float:
    """Wall time of one ``python -m pipeline run`` (must exit 0)."""
    cmd = [sys.executable, "-m", "pipeline", "-q", "run", *map(str, days)]
    cmd += ["--out", str(out), "--jobs", str(jobs), "--no-progress"]
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    t = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} -> {done.returncode}\n{done.stderr[-2000:]}")
    return dt


def lab_seconds(out: Path) -> float:
    """Sum of the trials' recorded durations (s) in a processed day."""
    import pandas as pd

    total = 0.0
    for p in sorted((out / "trials").glob("*/kinematics.parquet")):
        t = pd.read_parquet(p, columns=["t_s"])["t_s"]
        total += float(t.iloc[-1] - t.iloc[0])
    return total


def build_days(folder: Path, n: int) -> list[Path]:
    from pipeline.lab.day import build_day

    days = []
    for i, seed in enumerate(SEEDS[:n]):
        d = folder / f"2027-01-{i + 1:02d}"
        if not d.is_dir():
            t = time.perf_counter()
            build_day(LAB_CONFIG, d, seed=seed)
            print(f"  built {d.name} (seed {seed}) in {time.perf_counter() - t:.1f} s")
        days.append(d)
    return days


def median(xs: list[float]) -> float:
    return statistics.median(xs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="repeats of the single-day runs")
    ap.add_argument("--days-dir", type=Path, default=None, help="keep generated days here")
    ap.add_argument("--quick", action="store_true", help="skip the multi-day runs")
    args = ap.parse_args()
    print(f"CPUs: {os.cpu_count()}; python {sys.version.split()[0]}")
    work = Path(tempfile.mkdtemp(prefix="bench_day_"))
    try:
        # ---- the committed day: cold, warm
        cold, warm = [], []
        out = work / "out"
        for _ in range(args.repeats):
            shutil.rmtree(out, ignore_errors=True)
            cold.append(run_cli([DAY], out))
            for _ in range(2):
                warm.append(run_cli([DAY], out))
        lab_s = lab_seconds(out)
        c, w = median(cold), median(warm)
        print(f"\ncommitted day {DAY.name}: {lab_s:.0f} s of lab data in 10 trials")
        print(f"  cold (no cache), --jobs 1: median {c:.2f} s of {[round(x, 2) for x in cold]}")
        print(f"  real-time factor: {lab_s / c:.1f} s of lab data per s of processing")
        print(f"  warm (unchanged), --jobs 1: median {w:.3f} s of {[round(x, 3) for x in warm]}")
        cold2 = []
        for _ in range(args.repeats):
            shutil.rmtree(out, ignore_errors=True)
            cold2.append(run_cli([DAY], out, jobs=2))
        c2 = median(cold2)
        print(f"  cold (no cache), --jobs 2: median {c2:.2f} s; speed-up vs --jobs 1 {c / c2:.2f}x")
        print(f"  targets: cold < 10 s: {'met' if min(c, c2) < 10 else 'MISSED'}; ", end="")
        print(f"warm < 1 s: {'met' if w < 1 else 'MISSED'}")
        if args.quick:
            return

        # ---- several generated days
        days_dir = args.days_dir or work / "raw"
        days_dir.mkdir(parents=True, exist_ok=True)
        print(f"\ngenerated days in {days_dir}:")
        days = build_days(days_dir, 4)
        times: dict[tuple[int, int], float] = {}
        for jobs in (1, 2):
            for n in (1, 2, 4):
                root = work / f"multi-{jobs}-{n}"
                shutil.rmtree(root, ignore_errors=True)
                times[(jobs, n)] = run_cli(days[:n], root, jobs=jobs)
                shutil.rmtree(root, ignore_errors=True)
        print("\n  days  --jobs 1 (s)  per day  x(1 day)  --jobs 2 (s)  per day  x(1 day)")
        for n in (1, 2, 4):
            t1, t2 = times[(1, n)], times[(2, n)]
            print(
                f"  {n:4d}  {t1:12.2f}  {t1 / n:7.2f}  {t1 / n / times[(1, 1)]:8.2f}"
                f"  {t2:12.2f}  {t2 / n:7.2f}  {t2 / n / times[(2, 1)]:8.2f}"
            )
        s = times[(1, 4)] / times[(2, 4)]
        print(f"\n  baseline --jobs 1 on 4 days: {times[(1, 4)]:.2f} s")
        print(f"  --jobs 2 speed-up on 4 days: {s:.2f}x (target >= 1.7x: ", end="")
        print(f"{'met' if s >= 1.7 else 'MISSED'})")
        lin = times[(1, 4)] / (4 * times[(1, 1)])
        print(f"  linearity, --jobs 1: time(4 days) / (4 x time(1 day)) = {lin:.2f} (1 = linear)")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
