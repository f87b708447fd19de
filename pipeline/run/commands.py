"""The ``shaketable run`` and ``shaketable sweep`` command handlers.

Each takes the parsed :class:`argparse.Namespace` (:mod:`pipeline.cli`) and returns
an exit code; the exit codes are listed in :mod:`pipeline.cli`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["cli_run", "cli_sweep"]


def cli_run(args: Any) -> int:
    """``shaketable run DAY [DAY ...]``; exit codes in :mod:`pipeline.cli`."""
    from pipeline.errors import EXIT_INTERNAL, EXIT_OK, EXIT_TRIALS_FAILED, UsageError
    from pipeline.run.api import run_days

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
    )
    code = EXIT_OK
    for day, res, err in results:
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
        if bad:
            code = max(code, EXIT_TRIALS_FAILED)
    return code


def cli_sweep(args: Any) -> int:
    """``shaketable sweep DAY``: see :func:`pipeline.sweep.cli_sweep`."""
    from pipeline.sweep import cli_sweep as _cli

    return _cli(args)
