"""The report's day-wide tables that simulate, seconds each: the benchmark criteria
(``criteria.csv``: LQR re-tuned to each modified law's RMS force, by simulations) and
the cost of the gain-margin design (Eq. 17's designs at the same peak force, simulated).

Each is a function of the day alone, so the day command computes them on its workers
(:class:`SlowTableJob`, :func:`slow_table`) while this process writes the pages, and
hands them to :func:`pipeline.report.html.write_day_report` and ``summary.json``; any
table not handed over is computed where it is asked for (:func:`slow_tables`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import pandas as pd

from pipeline.compare import benchmark_criteria, margin_design_cost
from pipeline.data import DayReportInput

__all__ = ["SLOW_TABLES", "SlowTableJob", "slow_table", "slow_tables"]

#: Name -> the function of the day that makes the table.
SLOW_TABLES: dict[str, Callable[[DayReportInput], pd.DataFrame]] = {
    "criteria": benchmark_criteria,
    "margin_cost": margin_design_cost,
}


@dataclass(frozen=True)
class SlowTableJob:
    """Make the table ``name`` (a key of :data:`SLOW_TABLES`) of ``day`` (picklable:
    it runs on a worker)."""

    day: DayReportInput
    name: str


def slow_table(job: SlowTableJob) -> pd.DataFrame:
    """The table of :class:`SlowTableJob` ``job``."""
    return SLOW_TABLES[job.name](job.day)


def slow_tables(
    day: DayReportInput, given: Mapping[str, pd.DataFrame] | None = None
) -> dict[str, pd.DataFrame]:
    """Every table of :data:`SLOW_TABLES` of ``day``: those ``given`` (made elsewhere
    from the same day), the others computed here."""
    given = given or {}
    return {name: given[name] if name in given else make(day) for name, make in SLOW_TABLES.items()}
