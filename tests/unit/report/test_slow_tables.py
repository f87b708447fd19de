"""The report's slow tables (pipeline.report.slow_tables): made in a worker or here, the
same tables, and the report written from those handed over."""

from __future__ import annotations

import pickle
from pathlib import Path

import pandas as pd
import pytest
from pandas.testing import assert_frame_equal

from pipeline.compare import benchmark_criteria, margin_design_cost
from pipeline.data import DayReportInput
from pipeline.io import csv_text
from pipeline.report import write_day_report
from pipeline.report.slow_tables import SLOW_TABLES, SlowTableJob, slow_table, slow_tables
from tests.builders.results import make_day_input


@pytest.fixture(scope="module")
def day() -> DayReportInput:
    return make_day_input().day


def test_a_job_sent_to_a_worker_makes_the_table_of_the_day(day: DayReportInput) -> None:
    assert set(SLOW_TABLES) == {"criteria", "margin_cost"}
    wanted = {"criteria": benchmark_criteria(day), "margin_cost": margin_design_cost(day)}
    for name in SLOW_TABLES:
        job = pickle.loads(pickle.dumps(SlowTableJob(day, name)))  # as a worker gets it
        assert_frame_equal(slow_table(job), wanted[name])
    assert len(wanted["criteria"]) > 0  # the day has criteria to compare


def test_slow_tables_uses_those_given_and_makes_the_others(day: DayReportInput) -> None:
    given = pd.DataFrame({"marker": [1.5]})
    made = slow_tables(day, {"criteria": given})
    assert made["criteria"] is given
    assert_frame_equal(made["margin_cost"], margin_design_cost(day))


def test_the_report_is_written_from_the_tables_handed_over(
    day: DayReportInput, tmp_path: Path
) -> None:
    calls: list[int] = []
    criteria = benchmark_criteria(day).head(1)  # not the day's: shows where it came from

    def tables() -> dict[str, pd.DataFrame]:
        calls.append(1)
        return {"criteria": criteria}

    paths = write_day_report(tmp_path / "given", day, tables=tables)
    assert calls == [1]
    text = (tmp_path / "given" / "criteria.csv").read_text(encoding="utf-8")
    assert text == csv_text(criteria)
    assert paths[-1].name == "index.html" and tmp_path / "given" / "criteria.csv" in paths
    # without tables handed over: the day's own, and otherwise the same files
    write_day_report(tmp_path / "own", day)
    own = (tmp_path / "own" / "criteria.csv").read_text(encoding="utf-8")
    assert own == csv_text(benchmark_criteria(day)) and own != text
    for name in ("table1.csv", "table1.tex", "margin_over_lqr.csv", "order_trend.csv"):
        assert (tmp_path / "given" / name).read_bytes() == (tmp_path / "own" / name).read_bytes()
