"""The ``shaketable`` command line.

Exit codes (documented in README.md and in ``shaketable --help``):

* 0 - success; every trial processed (``sweep``: every grid point)
* 1 - finished, but one or more trials (grid points) failed: they are listed in the
  report, in ``summary.json`` (with the reason) and on stdout; or the day's model could
  not be identified (no identification run): the measured cells stand, the simulated
  ones are empty (flag ``no_model``)
* 2 - bad usage or bad input (a missing folder, no ``.mcap`` files, an invalid
  config, ``--jobs 0``, an unreachable ``--scheduler`` or a worker of it that does not
  see the day), or the output folder is in use by another ``shaketable run`` (or
  ``cache prune``); nothing written
* 3 - an internal error (a bug), or a day of several that could not be processed
  at all: the traceback is logged
* 130 - interrupted (Ctrl-C, or SIGTERM: handled alike, one line, the lock released)
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from pipeline.errors import (
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TRIALS_FAILED,
    EXIT_USAGE,
    OutputWriteFailed,
    UsageError,
)

log = logging.getLogger("pipeline")


EXIT_CODES_HELP = """exit codes:
  0    success: every trial processed
  1    finished, but some trials failed (listed in summary.json and the report),
       or the day's model could not be identified (the simulated cells are empty)
  2    bad usage or input: missing folder, no .mcap files, invalid config,
       --jobs < 1, a --scheduler worker that does not see the day; or the output
       folder is in use by another run (see --wait)
  3    internal error (a bug; the traceback is logged)
  130  interrupted"""


SCHEDULER_HELP = (
    "Dask distributed scheduler address (tcp://host:8786); the scheduler and the workers "
    "need this package installed, the workers the same folders at the same absolute paths "
    "(checked before any work is sent)"
)


def default_jobs() -> int:
    """Local worker processes by default: the CPUs this process may use, at most 4."""
    import os

    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        n = os.cpu_count() or 1
    return max(1, min(4, n))


def build_parser() -> argparse.ArgumentParser:
    """The ``shaketable`` argument parser: every command and its options."""
    p = argparse.ArgumentParser(
        prog="shaketable",
        description="Shaking-table active-tendon control pipeline: ingest, reconstruct, "
        "identify, re-simulate and report a lab day; reproduce the paper's SDOF study; "
        "run the virtual lab.",
        epilog=EXIT_CODES_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-vv: debug)")
    p.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    _add_paper_parser(sub)

    sp = sub.add_parser("lab", help="run the virtual lab: write a day of raw logs and truth")
    sp.add_argument("config", help="day schedule TOML, e.g. configs/lab-2026-12-12.toml")
    sp.add_argument("--out", default=None, help="output day folder (default raw/<day>)")
    sp.add_argument("--seed", type=int, default=None, help="override the schedule's seed")
    sp.add_argument(
        "--encoding", choices=["protobuf", "json"], default=None, help="sample block encoding"
    )
    sp.add_argument("--force", action="store_true", help="overwrite an existing day folder")
    trials_help = "comma-separated trial names to run alone, e.g. white-noise-id,actuator-id"
    sp.add_argument("--trials", default=None, help=trials_help)

    sp = sub.add_parser("inspect", help="print a raw day as a table (trials, laws, flags)")
    sp.add_argument("day", help="raw day folder, e.g. raw/2026-12-12")
    sp = sub.add_parser(
        "run",
        help="process one or more days into reports",
        description="Process raw lab days: ingest, reconstruct, identify, re-simulate, "
        "compare, report. Every stage is cached by content hash in <out>/.cache; an "
        "unchanged day returns at once.",
        epilog=EXIT_CODES_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sp.add_argument("days", nargs="+", help="raw day folders, e.g. raw/2026-12-12 (or raw/*)")
    sp.add_argument(
        "--out",
        default=None,
        help="output folder of one day (default reports/<day>); with several days, the "
        "folder that gets one <day> folder each",
    )
    sp.add_argument(
        "--config",
        default=None,
        help="TOML config (default: the built-in defaults, spelled out in configs/pipeline.toml)",
    )
    sp.add_argument(
        "--jobs",
        "-j",
        type=int,
        default=default_jobs(),
        help="local worker processes (one day: its trials in parallel; several: whole days); "
        f"default: the number of CPUs, at most 4 (here {default_jobs()}); 1 runs everything "
        "in this process",
    )
    sp.add_argument("--scheduler", default=None, help=SCHEDULER_HELP)
    sp.add_argument("--no-cache", action="store_true", help="ignore and rebuild the stage cache")
    sp.add_argument("--no-progress", action="store_true", help="no progress bar")
    sp.add_argument("--timings", metavar="FILE", help="also write the phase timings (s) as JSON")
    sp.add_argument(
        "--wait", type=float, default=0.0, metavar="SECONDS",
        help="when another run is writing the same output folder, wait up to this long "
        "for it to finish (default 0: fail at once with exit code 2)",
    )  # fmt: skip

    sp = sub.add_parser(
        "cache",
        help="manage a processed day's stage cache (<out>/.cache)",
        description="The stage cache of a processed day's output folder.",
    )
    csub = sp.add_subparsers(dest="cache_command", required=True, metavar="ACTION")
    cp = csub.add_parser(
        "prune",
        help="remove stage-cache entries, unused ones first",
        description="Remove entries of <out>/.cache. The entries the current outputs were "
        "made from (listed in manifest.json) are kept; the others go, least recently used "
        "first. --max-size removes entries (unused first, then used, least recently used "
        "first) until the cache holds at most MB megabytes; --all removes every entry (the "
        "outputs stay current; a changed trial then recomputes everything). Exit code 2 "
        "when the folder is missing or a run is writing it.",
    )
    cp.add_argument("out", help="a processed day's output folder, e.g. reports/2026-12-12")
    size = cp.add_mutually_exclusive_group()
    size.add_argument(
        "--max-size", type=float, default=None, metavar="MB", help="keep at most MB (1e6 bytes)"
    )
    size.add_argument("--all", action="store_true", help="remove every entry")
    cp.add_argument("--wait", type=float, default=0.0, metavar="SECONDS", help="as for run")

    sp = sub.add_parser("sweep", help="re-simulate a grid of control designs over a day")
    sp.add_argument("day", help="raw day folder")
    sp.add_argument(
        "--out",
        default=None,
        help="output folder (default reports/<day>/sweep, reusing the stage cache of "
        "`shaketable run` in reports/<day>/.cache; with --out the cache is <out>/.cache)",
    )
    sp.add_argument("--config", default=None, help="TOML config with a [sweep] table")
    sp.add_argument("--jobs", "-j", type=int, default=1, help="local worker processes")
    sp.add_argument("--scheduler", default=None, help="Dask distributed scheduler address")
    sp.add_argument("--no-progress", action="store_true")
    sp.add_argument(
        "--wait",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="when a run (or cache prune) holds the folder whose stage cache the sweep "
        "uses, wait up to this long (default: fail at once, exit code 2)",
    )
    _add_figures_parser(sub)
    _add_import_parser(sub)
    return p


def _add_paper_parser(sub: argparse._SubParsersAction) -> None:
    sp = sub.add_parser("paper", help="reproduce the paper's SDOF numerical example")
    sp.add_argument("--out", default="reports/paper", help="output folder (default reports/paper)")
    sp.add_argument("--config", default=None, help="TOML config (default configs/paper.toml)")
    sp.add_argument(
        "--figures",
        choices=["pdf", "png", "svg"],
        default=None,
        help="also write Fig. 1 and Fig. 2 as static figures into <out>/figures/ "
        "(the page's plots are interactive; a default run writes none)",
    )


def _add_figures_parser(sub: argparse._SubParsersAction) -> None:
    sp = sub.add_parser(
        "figures",
        help="a processed day's static figures for a manuscript (Fig. 4 per trial, ...)",
        description="Static figures from a processed day's outputs (no reprocessing): the "
        "paper's Fig. 4 per trial from its Parquet tables, the fits' residual spectrum.",
    )
    sp.add_argument("day", help="processed day folder (reports/<day>), or its raw day folder")
    sp.add_argument("--format", choices=["pdf", "png", "svg"], default="pdf")
    sp.add_argument("--out", default=None, help="output folder (default <day outputs>/figures)")


def _add_import_parser(sub: argparse._SubParsersAction) -> None:
    sp = sub.add_parser(
        "import",
        help="convert a DAQ's files (CSV/TSV, TDMS, MAT, HDF5, Parquet, MDF4) into raw trial files",
        description="Convert a DAQ's files into the lab's raw format, one .mcap a trial, "
        "from a channel map in TOML (docs/import.md). Each file written is read back by "
        "the ingest and its flags printed. Exit code 0: every trial written; 1: one or "
        "more could not be (named, the others are written); 2: a bad map or usage "
        "(nothing written). --init SOURCE... --out MAP.toml drafts a map from the files; "
        "--check MAP lists the TODOs a map still holds (exit 2 if any, or if it is invalid).",
    )
    sp.add_argument(
        "paths",
        nargs="*",
        metavar="MAP [SOURCE ...]",
        help="the channel map TOML, then source files (they select the trials that name "
        "them) or folders (every trial's files are looked up there; default: the map's "
        "folder); with --init: the source files or folders only",
    )
    sp.add_argument(
        "--out",
        help="raw day folder to write, e.g. raw/2027-01-15 (with --init: the map to write)",
    )
    sp.add_argument("--force", action="store_true", help="replace files that exist")
    mode = sp.add_mutually_exclusive_group()
    mode.add_argument("--init", action="store_true", help="draft a channel map from the files")
    mode.add_argument("--check", action="store_true", help="list the TODOs left in MAP")


# ---------------------------------------------------------------------- the commands
# Each handler takes the parsed arguments and returns an exit code. The library code
# it calls is imported inside it, so that ``shaketable --help`` stays fast and nothing
# in the package needs to import this module.


def _cmd_paper(args: argparse.Namespace) -> int:
    """``shaketable paper [--out DIR] [--config TOML] [--figures pdf|png|svg]``."""
    from pipeline.paper import DEFAULT_CONFIG, load_paper_config, run_paper

    config_path = (
        Path(args.config) if args.config else (DEFAULT_CONFIG if DEFAULT_CONFIG.is_file() else None)
    )
    cfg = load_paper_config(config_path)
    out = Path(args.out or "reports/paper")
    t_start = time.perf_counter()
    summary = run_paper(cfg, out, config_path=config_path, figures_format=args.figures)
    for r in summary["rows"]:
        lab = r["label"]
        pd_, pa = r["paper_disp_reduction_pct"], r["paper_acc_reduction_pct"]
        paper = "" if pd_ is None else f"   paper {pd_:.1f} / {pa:.1f}"
        print(
            f"{lab:22s} {r['peak_force_kN']:.3f} kN  disp -{r['disp_reduction_pct']:5.1f} %"
            f"  acc -{r['acc_reduction_pct']:5.1f} %{paper}"
        )
    print(f"wrote {out}/index.html ({time.perf_counter() - t_start:.1f} s)")
    return EXIT_OK


def _cmd_lab(args: argparse.Namespace) -> int:
    """``shaketable lab CONFIG --out DIR [--seed N] [--encoding E] [--force]
    [--trials NAMES]``."""
    from pipeline.lab.day import build_day, load_schedule
    from pipeline.lab.schedule import only_trials

    schedule = load_schedule(args.config)
    if args.trials is not None:
        schedule = only_trials(schedule, [n.strip() for n in args.trials.split(",") if n.strip()])
    out = Path(args.out) if args.out else Path("raw") / schedule.date
    if out.exists() and not args.force:
        raise UsageError(f"{out} exists: refusing to overwrite it without --force")
    build = build_day(schedule, out, seed=args.seed, encoding=args.encoding, force=args.force)
    total = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    print(f"wrote {len(build.files)} trials to {out} ({total / 1e6:.2f} MB)")
    return EXIT_OK


def _cmd_inspect(args: argparse.Namespace) -> int:
    """``shaketable inspect raw/<day>``: the day's trials, laws, status and flags.

    Exit code 0 when every file was read, 1 when one or more could not be read.
    """
    from pipeline.ingest import IngestError, day_files, format_day_table, read_day

    day = Path(args.day)
    if not day_files(day):
        raise FileNotFoundError(f"no .mcap files in {day}")
    items = read_day(day)
    print(f"{day}: {len(items)} trial files")
    print(format_day_table(items))
    return EXIT_TRIALS_FAILED if any(isinstance(it, IngestError) for it in items) else EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    """``shaketable run DAY [DAY ...]``."""
    from pipeline.run.api import run_days

    if args.jobs < 1 and not args.scheduler:
        raise UsageError(f"--jobs must be an integer >= 1, got {args.jobs}")
    if not args.wait >= 0:
        raise UsageError(f"--wait must be >= 0 seconds, got {args.wait}")
    days = [Path(d) for d in args.days]
    for d in days:
        if not d.is_dir():
            raise UsageError(f"not a raw day folder: {d}")
        if not any(p.is_file() for p in d.glob("*.mcap")):
            raise UsageError(f"no .mcap files in {d}")
    if len(days) == 1:
        pairs: list[tuple[Path, Path | None]] = [
            (days[0], Path(args.out) if args.out is not None else None)
        ]
    else:
        pairs = [(d, Path(args.out) / d.name if args.out is not None else None) for d in days]
    results = run_days(
        pairs,
        config=args.config,
        jobs=args.jobs,
        scheduler=args.scheduler,
        use_cache=not args.no_cache,
        progress=not args.no_progress,
        wait_s=args.wait,
    )
    if args.timings is not None:
        from pipeline.io import atomic_write_json

        pairs_out = zip(days, results, strict=True)
        timings = {str(d): res.timings_s if res else None for d, (_, res, _) in pairs_out}
        atomic_write_json(Path(args.timings), timings)
    code = EXIT_OK
    for day, (_, res, err) in zip(days, results, strict=True):  # the days as given
        if res is None:
            print(f"{day}: FAILED: {err}")
            code = max(code, EXIT_INTERNAL)
            continue
        n = len(res.summary["trials"])
        bad = res.failed
        state = "unchanged (cached)" if res.from_cache else f"{res.timings_s.get('total', 0):.1f} s"
        print(
            f"{day}: {n - len(bad)}/{n} trials processed -> {res.out_dir / 'index.html'} [{state}]"
        )
        for t in bad:
            print(f"  failed: {t['file']}: {t.get('error', '')}")
        if not res.summary.get("model"):  # the measured cells stand, the simulated are empty
            print("  no model: the day's model could not be identified (flag no_model)")
        if bad or not res.summary.get("model"):
            code = max(code, EXIT_TRIALS_FAILED)
    return code


def _cmd_cache(args: argparse.Namespace) -> int:
    """``shaketable cache prune OUT [--max-size MB | --all]``."""
    from pipeline.run.manifest import prune_cache

    out = Path(args.out)
    if not out.is_dir():
        raise UsageError(f"not an output folder: {out}")
    if args.max_size is not None and not args.max_size >= 0:
        raise UsageError(f"--max-size must be >= 0 MB, got {args.max_size}")
    if not args.wait >= 0:
        raise UsageError(f"--wait must be >= 0 seconds, got {args.wait}")
    max_bytes = None if args.max_size is None else int(args.max_size * 1e6)
    res = prune_cache(out, max_bytes=max_bytes, remove_all=args.all, wait_s=args.wait)
    print(
        f"{out}: removed {len(res.removed)} cache entries ({res.removed_bytes / 1e6:.1f} MB), "
        f"kept {len(res.kept)} ({res.kept_bytes / 1e6:.1f} MB)"
    )
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    """``shaketable sweep DAY``: the design grid over the day's identified model."""
    import pandas as pd

    from pipeline.config import load_config
    from pipeline.io import atomic_write_text, csv_text
    from pipeline.report.sweep import write_sweep_page
    from pipeline.run.executors import make_executor
    from pipeline.run.folders import absolute
    from pipeline.run.manifest import output_lock
    from pipeline.run.sweep_inputs import day_model_and_records
    from pipeline.sweep import run_sweep

    cfg = load_config(args.config)
    day = Path(args.day)
    if not day.is_dir():
        raise FileNotFoundError(f"raw day folder not found: {day}")
    out = Path(args.out) if args.out else Path("reports") / day.name / "sweep"
    # the day's stage cache: that of `shaketable run` by default, else beside the sweep
    cache_dir = Path("reports") / day.name / ".cache" if not args.out else out / ".cache"
    # one command at a time in the folder whose cache it uses (docs/outputs.md, "Lock")
    with (
        output_lock(cache_dir.parent, args.wait, "sweep"),
        make_executor(args.jobs, args.scheduler, days=[absolute(day)]) as ex,
    ):
        inputs = day_model_and_records(day, cfg, ex, cache_dir=cache_dir)
        df = run_sweep(inputs.model, inputs.records, cfg.sweep, ex,
                       inputs.command_stiffness_N_per_m, inputs.velocity_chain,
                       command_formulation=inputs.command_formulation)  # fmt: skip
    atomic_write_text(out / "sweep.csv", csv_text(df))
    page = write_sweep_page(df, out, title=day.name, min_gain_margin=cfg.sweep.min_gain_margin,
                            limit_cycle_fraction=cfg.sweep.limit_cycle_fraction)  # fmt: skip
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(df.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    print(f"-> {out / 'sweep.csv'}, {page}")
    failed = "error" in df.columns and bool(df["error"].notna().any())
    return EXIT_TRIALS_FAILED if failed else EXIT_OK


def _cmd_figures(args: argparse.Namespace) -> int:
    """``shaketable figures DAY``: static figures of a processed day."""
    from pipeline.report.figures import write_figures

    paths = write_figures(Path(args.day), Path(args.out) if args.out else None, args.format)
    for p in paths:
        print(p)
    return EXIT_OK


def _cmd_import_init(args: argparse.Namespace) -> int:
    """``shaketable import --init SOURCE... --out MAP.toml``: a drafted map."""
    from pipeline.importers.draft import draft_map
    from pipeline.importers.errors import SourceError
    from pipeline.io import atomic_write_text

    if not args.paths or not args.out:
        raise UsageError("import --init: give the source files or folders and --out MAP.toml")
    out = Path(args.out)
    if out.exists() and not args.force:
        raise UsageError(f"{out} exists: refusing to overwrite it without --force")
    try:
        text = draft_map([Path(p) for p in args.paths])
    except (SourceError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    atomic_write_text(out, text)
    todo = sum(line.count('"TODO') for line in text.splitlines())
    print(f"wrote {out}: {len(text.splitlines())} lines, {todo} TODO to fill in")
    return EXIT_OK


def _cmd_import_check(args: argparse.Namespace) -> int:
    """``shaketable import --check MAP``: the TODOs left, else the map validated."""
    import tomllib

    from pipeline.config import ConfigError
    from pipeline.importers import load_channel_map
    from pipeline.importers.templates import todo_keys

    if len(args.paths) != 1:
        raise UsageError("import --check: give one channel map")
    path = Path(args.paths[0])
    try:
        todo = todo_keys(tomllib.loads(path.read_text(encoding="utf-8")))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UsageError(f"{path}: cannot be read as TOML ({exc})") from None
    for item in todo:
        print(f"{path}: TODO {item}")
    if todo:
        print(f"{len(todo)} TODO left in {path}")
        return EXIT_USAGE
    try:
        cmap = load_channel_map(path)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    print(f"{path}: no TODO left; the map is valid ({len(cmap.trials)} trials)")
    return EXIT_OK


def _cmd_import(args: argparse.Namespace) -> int:
    """``shaketable import MAP [SOURCE ...] --out DIR [--force]`` (``--init``,
    ``--check``: above). Errors of the map or the usage are reported in the lab's words
    (no Python class names), exit code 2."""
    if args.init:
        return _cmd_import_init(args)
    if args.check:
        return _cmd_import_check(args)
    if not args.paths or not args.out:
        raise UsageError("import: give the channel map (and sources) and --out DIR")
    if not Path(args.paths[0]).is_file():  # before the map's imports (numpy, mcap)
        raise UsageError(f"channel map not found: {args.paths[0]}")
    from pipeline.config import ConfigError
    from pipeline.importers import load_channel_map, select_trials

    try:
        cmap = load_channel_map(args.paths[0])
        chosen = select_trials(cmap, [Path(s) for s in args.paths[1:]])
    except (ConfigError, FileNotFoundError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    out = Path(args.out)
    existing = [out / t.out for t, _ in chosen if (out / t.out).exists()]
    if existing and not args.force:
        raise UsageError(f"{existing[0]} exists: refusing to overwrite it without --force")
    from pipeline.importers import SourceError, import_trial
    from pipeline.ingest import IngestError, read_trial

    failed = []
    for spec, files in chosen:
        try:
            res = import_trial(cmap, spec, files, out, overwrite=args.force)
            flags = read_trial(res.path).flags
        except (SourceError, IngestError) as exc:
            if isinstance(exc, IngestError):
                exc.path.unlink(missing_ok=True)  # never leave a file the ingest refuses
            log.error("%s: %s", spec.where, exc)
            failed.append(spec.out)
            continue
        kinds = ", ".join(sorted({f.kind for f in flags})) or "no flags"
        src = ", ".join(p.name for p in res.sources)
        skipped = f" (left out: {', '.join(res.skipped)})" if res.skipped else ""
        print(
            f"{res.path.name} <- {src}: {len(res.topics)} topics{skipped}, "
            f"{res.duration_s:.1f} s; ingest: {kinds}"
        )
        if len(res.file_starts_s) > 1:  # the devices' own start times, as honoured
            starts = ", ".join(f"{n} {s * 1e3:+.3f} ms" for n, s in res.file_starts_s.items())
            print(f"  first samples from the start event: {starts}")
    print(f"wrote {len(chosen) - len(failed)} of {len(chosen)} trials to {out}")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return EXIT_TRIALS_FAILED if failed else EXIT_OK


_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "paper": _cmd_paper,
    "lab": _cmd_lab,
    "inspect": _cmd_inspect,
    "run": _cmd_run,
    "cache": _cmd_cache,
    "sweep": _cmd_sweep,
    "figures": _cmd_figures,
    "import": _cmd_import,
}


def _setup_logging(verbose: int, quiet: bool) -> None:
    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the process is, so that it unwinds as after Ctrl-C: the
    output folder's lock released and emptied, no temporary file left."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command ``argv`` (default: the process's arguments); returns its exit
    code (:mod:`pipeline.errors`: errors are logged and mapped to their codes). SIGTERM
    is handled as SIGINT is (exit code 130, one line)."""
    import signal
    import threading

    from pipeline import scipy_docs

    scipy_docs.install()  # before any stage imports scipy: a cheaper start-up
    args = build_parser().parse_args(argv)
    _setup_logging(args.verbose, args.quiet)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return int(_COMMANDS[args.command](args))
    except UsageError as exc:
        log.error("%s", exc)
        return EXIT_USAGE
    except OutputWriteFailed as exc:
        log.error("%s", exc)
        return EXIT_INTERNAL
    except (FileNotFoundError, NotADirectoryError, ValueError) as exc:
        log.error("%s: %s", type(exc).__name__, exc)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        why = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
        log.error(
            "%s: stopped; every file written is whole and the output folder's lock is "
            "released (the next run recomputes what this one did not finish)",
            why,
        )
        return EXIT_INTERRUPTED
    except Exception:
        log.exception("internal error")
        return EXIT_INTERNAL
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def exit_process(code: int) -> NoReturn:
    """End this process with exit code ``code`` at once, once the logging handlers
    and the standard streams are flushed, without the interpreter's teardown.

    A day's run leaves scipy, pandas, numba, Rerun and the stages loaded: tearing them
    down module by module costs about 0.5 s of CPU time, and nothing is left to do by
    then (every file is written whole and closed, the workers are joined, the lock is
    released). For the ``shaketable`` command and ``python -m pipeline`` only, never
    from :func:`main` (a caller in Python keeps its interpreter)."""
    import os

    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed pipe: nothing to say
            stream.flush()
    os._exit(code)


def command() -> NoReturn:
    """The ``shaketable`` command: :func:`main` with the process's arguments, then
    :func:`exit_process` with its exit code."""
    exit_process(main())


if __name__ == "__main__":  # pragma: no cover
    command()
