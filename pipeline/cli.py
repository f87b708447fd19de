"""The ``shaketable`` command line.

Exit codes (documented in README.md and in ``shaketable --help``):

* 0 - success; every trial processed (``sweep``: every grid point)
* 1 - finished, but one or more trials (grid points) failed: they are listed in the
  report, in ``summary.json`` (with the reason) and on stdout
* 2 - bad usage or bad input (a missing folder, no ``.mcap`` files, an invalid
  config, ``--jobs 0``, an unreachable ``--scheduler``); nothing written
* 3 - an internal error (a bug), or a day of several that could not be processed
  at all: the traceback is logged
* 130 - interrupted (Ctrl-C)
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from pipeline.errors import (
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    UsageError,
)

log = logging.getLogger("pipeline")


EXIT_CODES_HELP = """exit codes:
  0    success: every trial processed
  1    finished, but some trials failed (listed in summary.json and the report)
  2    bad usage or input: missing folder, no .mcap files, invalid config
  3    internal error (a bug; the traceback is logged)
  130  interrupted"""

# subcommand -> "module:function"; each function takes the parsed argparse.Namespace
# and returns an exit code. Imported lazily so that ``shaketable --help`` is fast.
_COMMANDS = {
    "paper": "pipeline.paper:cli",
    "lab": "pipeline.lab.day:cli",
    "inspect": "pipeline.ingest:cli_inspect",
    "run": "pipeline.run.commands:cli_run",
    "sweep": "pipeline.run.commands:cli_sweep",
}


def default_jobs() -> int:
    """Local worker processes by default: the CPUs this process may use, at most 4."""
    import os

    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        n = os.cpu_count() or 1
    return max(1, min(4, n))


def build_parser() -> argparse.ArgumentParser:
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

    sp = sub.add_parser("paper", help="reproduce the paper's SDOF numerical example")
    sp.add_argument("--out", default="reports/paper", help="output folder (default reports/paper)")
    sp.add_argument("--config", default=None, help="TOML config (default configs/paper.toml)")

    sp = sub.add_parser("lab", help="run the virtual lab: write a day of raw logs and truth")
    sp.add_argument("config", help="day schedule TOML, e.g. configs/lab-2026-12-12.toml")
    sp.add_argument("--out", default=None, help="output day folder (default raw/<day>)")
    sp.add_argument("--seed", type=int, default=None, help="override the schedule's seed")
    sp.add_argument(
        "--encoding", choices=["protobuf", "json"], default=None, help="sample block encoding"
    )
    sp.add_argument("--force", action="store_true", help="overwrite an existing day folder")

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
    sp.add_argument(
        "--scheduler", default=None, help="Dask distributed scheduler address (tcp://host:8786)"
    )
    sp.add_argument("--no-cache", action="store_true", help="ignore and rebuild the stage cache")
    sp.add_argument("--no-progress", action="store_true", help="no progress bar")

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
    return p


def _setup_logging(verbose: int, quiet: bool) -> None:
    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _setup_logging(args.verbose, args.quiet)
    module_name, func_name = _COMMANDS[args.command].split(":")
    try:
        func = getattr(importlib.import_module(module_name), func_name)
        return int(func(args))
    except UsageError as exc:
        log.error("%s", exc)
        return EXIT_USAGE
    except (FileNotFoundError, NotADirectoryError, ValueError) as exc:
        log.error("%s: %s", type(exc).__name__, exc)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except Exception:
        log.exception("internal error")
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
