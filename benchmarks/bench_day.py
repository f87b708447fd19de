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

With ``--baseline DIR`` (a checkout of other code, e.g. ``git worktree add DIR
<commit>``), the committed day's cold and warm runs of that code are measured side by
side with this one's, interleaved (so that a busy machine slows both alike), and the
ratios printed.

Usage::

    .venv/bin/python benchmarks/bench_day.py [--repeats 3] [--days-dir DIR] [--quick]
        [--baseline DIR]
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


def run_cli(days: list[Path], out: Path, jobs: int = 1, root: Path = ROOT) -> float:
    """Wall time of one ``python -m pipeline run`` of the code in ``root`` (must exit 0)."""
    cmd = [sys.executable, "-m", "pipeline", "-q", "run", *map(str, days)]
    cmd += ["--out", str(out), "--jobs", str(jobs), "--no-progress"]
    path = os.pathsep.join(p for p in (str(root), os.environ.get("PYTHONPATH", "")) if p)
    env = {**os.environ, "RERUN_ANALYTICS": "0", "PYTHONPATH": path}
    t = time.perf_counter()
    done = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True)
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


def side_by_side(baseline: Path, work: Path, repeats: int) -> None:
    """Cold and warm times of the committed day, this code and ``baseline``'s,
    interleaved; medians and ratios (this / baseline)."""
    trees = {"this": ROOT, "baseline": baseline.resolve()}
    cold: dict[str, list[float]] = {k: [] for k in trees}
    warm: dict[str, list[float]] = {k: [] for k in trees}
    for _ in range(repeats):
        for name, root in trees.items():
            out = work / f"side-{name}"
            shutil.rmtree(out, ignore_errors=True)
            cold[name].append(run_cli([DAY], out, root=root))
            for _ in range(2):
                warm[name].append(run_cli([DAY], out, root=root))
    print(f"\nside by side with {trees['baseline']} ({repeats} interleaved repeats, --jobs 1):")
    for label, times, fmt in (("cold", cold, ".2f"), ("warm", warm, ".3f")):
        a, b = median(times["this"]), median(times["baseline"])
        print(
            f"  {label}: this {a:{fmt}} s, baseline {b:{fmt}} s; ratio {a / b:.3f} "
            f"({'within' if abs(a / b - 1) <= 0.10 else 'OUTSIDE'} 10 %)"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="repeats of the single-day runs")
    ap.add_argument("--days-dir", type=Path, default=None, help="keep generated days here")
    ap.add_argument("--quick", action="store_true", help="skip the multi-day runs")
    ap.add_argument(
        "--baseline",
        type=Path,
        default=None,
        help="a checkout of other code: its committed-day cold and warm times side by side",
    )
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
        if args.baseline is not None:
            side_by_side(args.baseline, work, args.repeats)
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
