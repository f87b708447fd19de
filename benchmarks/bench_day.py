"""Benchmark: processing whole days with ``shaketable run`` (the CLI, end to end), by phase.

Measures, with the command a user types (``python -m pipeline run``, a fresh process
each time, so interpreter start-up and imports count):

* cold: the committed day into an empty output folder (no stage cache), with
  ``--jobs 1`` and ``--jobs 2`` (``--jobs``), wall and CPU time (the process and its
  workers, ``getrusage(RUSAGE_CHILDREN)``), medians of ``--repeats``;
* the phases of this code's cold runs, from the run's own timing records
  (``shaketable run --timings FILE``, :attr:`pipeline.run.api.DayResult.timings_s`):
  start-up (interpreter and the imports before the run: the wall time minus the run's
  ``total``), imports (of the day's processing, ``pipeline.run.day``; 0 for code that
  does not record it), workers (importing the first stages' modules and forking the
  local workers; the other stage modules are imported while they ingest),
  ingest, reconstruct, identify, resimulate, loop health, validate, report, and the
  rest of the run (hashing the inputs, summary and manifest); medians over the
  repeats and their shares of the median wall time. With ``--jobs N`` ingest and
  reconstruct run in the workers at once: their wall time (``ingest_reconstruct``)
  is split between them in the ratio of the trials' own times summed;
* the 2-core bound of this code, when it ran with ``--jobs 1`` and ``--jobs 2``: its
  serial start (start-up, imports and workers of the ``--jobs 2`` runs, one process,
  medians) plus the rest of its ``--jobs 1`` CPU time split evenly over 2 cores
  (``serial + (CPU(--jobs 1) - serial) / 2``), against the baseline's ``--jobs 2`` wall:
  what a perfect split of today's work would reach, with no cost for the split;
* warm: the same command again, nothing changed (``--warm`` runs, median);
* with ``--plots-off``, this code's cold runs with ``[report] plots = false`` too
  (a config written to the work folder): what the run costs without the figures;
* the same cold runs of other code, interleaved with this code's (so that a busy
  machine slows all alike), and the ratios this / other: the named baseline
  (``--baseline-python PY --baseline-day DAY [--baseline-name NAME]``: a checkout
  with its own venv, processing its own committed day, e.g. ``git worktree add
  ../base-e61 e61b162``) and any number of ``--also NAME PY DAY``. Code whose CLI
  has no ``--timings`` gets wall and CPU times only;
* the package's bytecode alike for every code (``--bytecode``): by default each code's
  ``pipeline/`` is compiled first (``python -m compileall``, as the README's set-up
  does), so that no run compiles the package's ~150 modules from source (0.2-0.3 s of
  CPU in the main process where ``PYTHONDONTWRITEBYTECODE`` is set, as on the lab's
  shared machine; elsewhere the first run writes the ``.pyc`` files); ``as-is`` leaves
  every checkout as it is (a read-only baseline) and prints how many ``.pyc`` files
  each has;
* with ``--multi-day``, 1, 2 and 4 generated days (``pipeline.lab.day.build_day`` with
  other seeds, built once) with ``--jobs 1`` and ``--jobs 2``, cold: linearity in
  days and the ``--jobs 2`` speed-up.

Targets (issue 24): cold ``--jobs 2`` at most 0.5x the baseline's; warm < 0.3 s.

Usage::

    .venv/bin/python benchmarks/bench_day.py [--repeats 5] [--jobs 1 2] [--warm 5]
        [--baseline-python ../base-e61/.venv/bin/python
         --baseline-day ../base-e61/raw/2026-12-12 --baseline-name e61b162]
        [--also main ../main/.venv/bin/python ../main/raw/2026-12-12]
        [--plots-off] [--multi-day [--days-dir DIR]] [--bytecode compiled|as-is]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DAY = ROOT / "raw" / "2026-12-12"
LAB_CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"
SEEDS = (101, 202, 303, 404)

#: The phases printed, in run order: (label, key of ``DayResult.timings_s``).
PHASES = (
    ("start-up (interpreter, imports)", "startup"),
    ("imports (the day's processing)", "imports"),
    ("workers (first imports, fork)", "workers"),
    ("ingest", "ingest"),
    ("reconstruct", "reconstruct"),
    ("identify", "identify"),
    ("resimulate", "resimulate"),
    ("loop health", "loop_health"),
    ("validate", "validate"),
    ("report", "report"),
    ("rest of the run", "rest"),
)


@dataclass(frozen=True)
class Code:
    """Code to run: a name, the Python of its venv, the day it processes, its checkout."""

    name: str
    python: Path
    day: Path
    root: Path
    timings: bool  # its CLI has --timings

    @staticmethod
    def of(name: str, python: Path, day: Path) -> Code:
        python = python.absolute()  # not resolved: the venv's python, not its target
        root = python.parents[2] if python.parent.parent.name == ".venv" else ROOT
        help_text = subprocess.run(
            [str(python), "-m", "pipeline", "run", "--help"],
            cwd=root,
            capture_output=True,
            text=True,
            env=_env(),
        ).stdout
        return Code(name, python, day.absolute(), root, "--timings" in help_text)


@dataclass
class Runs:
    """One code's measured runs of one setting."""

    wall_s: list[float] = field(default_factory=list)
    cpu_s: list[float] = field(default_factory=list)
    phases: list[dict[str, float]] = field(default_factory=list)


def _env() -> dict[str, str]:
    return {**os.environ, "RERUN_ANALYTICS": "0"}


def bytecode(code: Code, compile_first: bool) -> str:
    """Compile ``code``'s package to bytecode first (``compile_first``), and say how many
    of its modules have a ``.pyc`` file of this Python's version."""
    package = code.root / "pipeline"
    if compile_first:
        done = subprocess.run(
            [str(code.python), "-m", "compileall", "-q", str(package)],
            capture_output=True,
            text=True,
            env=_env(),
        )
        if done.returncode != 0:
            raise RuntimeError(
                f"cannot compile {package} (read-only? run with --bytecode as-is): "
                f"{(done.stdout + done.stderr)[-500:]}"
            )
    tag = subprocess.run(
        [str(code.python), "-c", "import sys; print(sys.implementation.cache_tag)"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    sources = list(package.rglob("*.py"))
    compiled = sum((p.parent / "__pycache__" / f"{p.stem}.{tag}.pyc").is_file() for p in sources)
    return f"{compiled} of {len(sources)} modules compiled"


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_cli(
    code: Code, days: list[Path], out: Path, jobs: int, config: Path | None = None
) -> tuple[float, float, dict[str, float] | None]:
    """``(wall s, CPU s, phases or None)`` of one ``python -m pipeline run`` of ``code``
    (must exit 0); the phases from ``--timings`` of a single day."""
    cmd = [str(code.python), "-m", "pipeline", "-q", "run", *map(str, days)]
    cmd += ["--out", str(out), "--jobs", str(jobs), "--no-progress"]
    if config is not None:
        cmd += ["--config", str(config)]
    timings = out.with_name(out.name + "-timings.json")
    if code.timings:
        cmd += ["--timings", str(timings)]
    cpu0 = _children_cpu_s()
    t = time.perf_counter()
    done = subprocess.run(cmd, cwd=code.root, env=_env(), capture_output=True, text=True)
    wall = time.perf_counter() - t
    cpu = _children_cpu_s() - cpu0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} -> {done.returncode}\n{done.stderr[-2000:]}")
    phases = None
    if code.timings and len(days) == 1:
        (recorded,) = json.loads(timings.read_text()).values()
        phases = _phases(recorded, wall) if recorded else None
    return wall, cpu, phases


def _phases(t: dict[str, float], wall_s: float) -> dict[str, float]:
    """The printed phases (:data:`PHASES`) from one run's ``timings_s`` and wall time."""
    out = {k: float(t.get(k, 0.0)) for k in ("imports", "workers", "identify", "resimulate")}
    out.update({k: float(t.get(k, 0.0)) for k in ("loop_health", "validate", "report")})
    both = t.get("ingest_reconstruct", 0.0)
    parts = t.get("ingest", 0.0) + t.get("reconstruct", 0.0)
    share = t.get("ingest", 0.0) / parts if parts > 0 else 0.5
    out["ingest"], out["reconstruct"] = both * share, both * (1.0 - share)
    out["startup"] = wall_s - t.get("total", wall_s)
    out["rest"] = t.get("total", wall_s) - sum(v for k, v in out.items() if k != "startup")
    return out


def median(xs: list[float]) -> float:
    return statistics.median(xs)


def print_phases(label: str, runs: Runs) -> None:
    """This code's phases: medians over the repeats and their shares of the median wall."""
    wall = median(runs.wall_s)
    print(f"\n  phases of {label} (median of {len(runs.phases)}; share of the {wall:.2f} s wall):")
    for name, key in PHASES:
        m = median([p[key] for p in runs.phases])
        print(f"    {name:34s} {m:8.3f} s  {100 * m / wall:5.1f} %")


def side_by_side(
    codes: list[Code], jobs_list: list[int], repeats: int, work: Path, plots_off: bool
) -> dict[tuple[str, int], Runs]:
    """Cold runs of every code (and, ``plots_off``, of this code without plots),
    interleaved: repeat by repeat, each ``--jobs`` and code in turn."""
    config = None
    settings = [(c.name, c, None) for c in codes]
    if plots_off:
        config = work / "plots-off.toml"
        config.write_text("[report]\nplots = false\n")
        settings.append((f"{codes[0].name}, plots off", codes[0], config))
    runs: dict[tuple[str, int], Runs] = {}
    for r in range(repeats):
        for jobs in jobs_list:
            for name, code, cfg in settings:
                out = work / f"cold-{len(runs)}"
                shutil.rmtree(out, ignore_errors=True)
                wall, cpu, phases = run_cli(code, [code.day], out, jobs, cfg)
                got = runs.setdefault((name, jobs), Runs())
                got.wall_s.append(wall)
                got.cpu_s.append(cpu)
                if phases is not None:
                    got.phases.append(phases)
                shutil.rmtree(out, ignore_errors=True)
                print(
                    f"  repeat {r + 1}, --jobs {jobs}, {name}: {wall:.2f} s wall, {cpu:.2f} s CPU"
                )
    return runs


def print_ratios(
    codes: list[Code], runs: dict[tuple[str, int], Runs], jobs_list: list[int]
) -> None:
    """Medians of every setting, and the ratios of this code's to the others'."""
    this = codes[0].name
    for jobs in jobs_list:
        print(f"\ncold, --jobs {jobs} (medians):")
        names = [n for (n, j) in runs if j == jobs]
        for n in names:
            got = runs[(n, jobs)]
            print(
                f"  {n:28s} wall {median(got.wall_s):7.2f} s  CPU {median(got.cpu_s):7.2f} s  "
                f"of {[round(x, 2) for x in got.wall_s]}"
            )
        mine = runs[(this, jobs)]
        for n in names:
            if n == this:
                continue
            other = runs[(n, jobs)]
            print(
                f"  {this} / {n}: wall {median(mine.wall_s) / median(other.wall_s):.3f}, "
                f"CPU {median(mine.cpu_s) / median(other.cpu_s):.3f}"
            )
        for n in names:
            if runs[(n, jobs)].phases:
                print_phases(f"{n}, --jobs {jobs}", runs[(n, jobs)])


def two_core_bound_s(runs: dict[tuple[str, int], Runs]) -> tuple[float, float]:
    """``(serial s, bound s)`` of this code: the median serial start of its ``--jobs 2``
    runs (start-up, imports, workers: one process, before any worker computes) and that
    plus the rest of its median ``--jobs 1`` CPU time split evenly over 2 cores."""
    serial = median([p["startup"] + p["imports"] + p["workers"] for p in runs[("this", 2)].phases])
    cpu_1 = median(runs[("this", 1)].cpu_s)
    return serial, serial + max(cpu_1 - serial, 0.0) / 2.0


def print_two_core_bound(runs: dict[tuple[str, int], Runs], baseline: str | None) -> None:
    """The 2-core bound (:func:`two_core_bound_s`), and its ratio to the baseline's
    ``--jobs 2`` wall."""
    serial, bound = two_core_bound_s(runs)
    line = (
        f"2-core bound of this code: serial start {serial:.2f} s + "
        f"(--jobs 1 CPU {median(runs[('this', 1)].cpu_s):.2f} s - {serial:.2f} s) / 2 "
        f"= {bound:.2f} s"
    )
    if baseline is not None and (baseline, 2) in runs:
        line += f" = {bound / median(runs[(baseline, 2)].wall_s):.3f}x {baseline} (--jobs 2)"
    print(line)


def warm_runs(code: Code, work: Path, n: int) -> list[float]:
    """Wall times of ``n`` runs of an unchanged day (after one cold run)."""
    out = work / "warm"
    shutil.rmtree(out, ignore_errors=True)
    run_cli(code, [code.day], out, 1)
    return [run_cli(code, [code.day], out, 1)[0] for _ in range(n)]


def build_days(folder: Path, n: int) -> list[Path]:
    """``n`` generated days (the committed day's config, other seeds), built once."""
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


def multi_day(code: Code, work: Path, days_dir: Path | None) -> None:
    """1, 2 and 4 generated days, ``--jobs 1`` and ``2``: linearity and speed-up."""
    folder = days_dir or work / "raw"
    folder.mkdir(parents=True, exist_ok=True)
    print(f"\ngenerated days in {folder}:")
    days = build_days(folder, 4)
    times: dict[tuple[int, int], float] = {}
    for jobs in (1, 2):
        for n in (1, 2, 4):
            out = work / f"multi-{jobs}-{n}"
            shutil.rmtree(out, ignore_errors=True)
            times[(jobs, n)] = run_cli(code, days[:n], out, jobs)[0]
            shutil.rmtree(out, ignore_errors=True)
    print("\n  days  --jobs 1 (s)  per day  x(1 day)  --jobs 2 (s)  per day  x(1 day)")
    for n in (1, 2, 4):
        t1, t2 = times[(1, n)], times[(2, n)]
        print(
            f"  {n:4d}  {t1:12.2f}  {t1 / n:7.2f}  {t1 / n / times[(1, 1)]:8.2f}"
            f"  {t2:12.2f}  {t2 / n:7.2f}  {t2 / n / times[(2, 1)]:8.2f}"
        )
    s = times[(1, 4)] / times[(2, 4)]
    print(f"  --jobs 2 speed-up on 4 days: {s:.2f}x (baseline: --jobs 1 on 4 days)")
    lin = times[(1, 4)] / (4 * times[(1, 1)])
    print(f"  linearity, --jobs 1: time(4 days) / (4 x time(1 day)) = {lin:.2f} (1 = linear)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats of the cold runs")
    ap.add_argument("--jobs", type=int, nargs="+", default=[1, 2], help="--jobs of the cold runs")
    ap.add_argument("--warm", type=int, default=5, help="warm runs of this code (0: none)")
    ap.add_argument("--baseline-python", type=Path, default=None, help="the baseline's venv python")
    ap.add_argument("--baseline-day", type=Path, default=None, help="the day the baseline runs")
    ap.add_argument("--baseline-name", default="baseline", help="the baseline's name (a commit)")
    ap.add_argument(
        "--also",
        nargs=3,
        action="append",
        default=[],
        metavar=("NAME", "PYTHON", "DAY"),
        help="other code to run side by side (repeatable)",
    )
    ap.add_argument("--plots-off", action="store_true", help="also this code with plots off")
    ap.add_argument("--multi-day", action="store_true", help="also 1, 2 and 4 generated days")
    ap.add_argument("--days-dir", type=Path, default=None, help="keep generated days here")
    ap.add_argument(
        "--bytecode",
        choices=["compiled", "as-is"],
        default="compiled",
        help="compile every code's package first (default), or leave the checkouts as they are",
    )
    args = ap.parse_args()
    if (args.baseline_python is None) != (args.baseline_day is None):
        ap.error("give --baseline-python and --baseline-day together")
    print(f"CPUs: {os.cpu_count()}; python {sys.version.split()[0]}; load {os.getloadavg()}")
    codes = [Code.of("this", Path(sys.executable), DAY)]
    if args.baseline_python is not None:
        codes.append(Code.of(args.baseline_name, args.baseline_python, args.baseline_day))
    codes += [Code.of(n, Path(py), Path(d)) for n, py, d in args.also]
    for c in codes:
        compiled = bytecode(c, args.bytecode == "compiled")
        print(f"  {c.name}: {c.python} in {c.root}, day {c.day}, timings: {c.timings}, {compiled}")
    work = Path(tempfile.mkdtemp(prefix="bench_day_"))
    try:
        runs = side_by_side(codes, args.jobs, args.repeats, work, args.plots_off)
        print_ratios(codes, runs, args.jobs)
        if args.warm:
            warm = warm_runs(codes[0], work, args.warm)
            print(
                f"\nwarm (unchanged), --jobs 1: median {median(warm):.3f} s of "
                f"{[round(x, 3) for x in warm]} (target < 0.3 s: "
                f"{'met' if median(warm) < 0.3 else 'MISSED'})"
            )
        if len(codes) > 1 and 2 in args.jobs:
            ratio = median(runs[("this", 2)].wall_s) / median(runs[(codes[1].name, 2)].wall_s)
            ok = "met" if ratio <= 0.5 else "MISSED"
            print(f"target cold --jobs 2 <= 0.5x {codes[1].name}: {ratio:.3f} ({ok})")
        if 1 in args.jobs and 2 in args.jobs and runs[("this", 2)].phases:
            print_two_core_bound(runs, codes[1].name if len(codes) > 1 else None)
        if args.multi_day:
            multi_day(codes[0], work, args.days_dir)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
