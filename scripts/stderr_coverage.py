"""Print the coverage of the identification's stated standard errors on generated days.

Each day holds the identification runs alone (white noise and actuator test), is
identified by the pipeline and compared with the truth; the table gives, per parameter
group, the share of identified parameters within 2 sigma of truth (unresolved ones
apart). ``pipeline.lab.coverage`` is the one implementation (``tests/e2e/test_coverage.py``
asserts it). Usage::

    .venv/bin/python scripts/stderr_coverage.py [--jobs 2] [--days N] [--verbose]
"""

from __future__ import annotations

import argparse
import time

from pipeline.lab.coverage import DEFAULT_DAYS, coverage_table, format_table, run_coverage


def main() -> None:
    """Run the coverage days and print the per-group table (``--verbose``: every check)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="days in parallel (processes)")
    ap.add_argument("--days", type=int, default=len(DEFAULT_DAYS), help="the first N days")
    ap.add_argument("--verbose", action="store_true", help="every parameter's z")
    args = ap.parse_args()
    t0 = time.perf_counter()
    results = run_coverage(DEFAULT_DAYS[: args.days], jobs=args.jobs)
    if args.verbose:
        for r in results:
            print(r.day.label)
            for c in r.checks:
                flag = f"  UNRESOLVED: {c.unresolved}" if c.unresolved else ""
                print(f"  {c.name:20s} {c.identified:14.6g} {c.true:14.6g} "
                      f"err {100 * c.error / c.true:+8.3f} %  sigma {c.sigma:10.3g}  "
                      f"z {c.z:+8.2f}{flag}")  # fmt: skip
    print(format_table(coverage_table(results)))
    print(f"{len(results)} days in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
