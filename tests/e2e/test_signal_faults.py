"""The signal fault suite (issue 20, part 1): faults only the sensors' physics can
catch, each made by rewriting the copy of a short day's LQR trial
(tests/builders/signal_faults.py, docs/faults.md "Signal faults").

One day holds them all, processed once from its files; each case asserts that its
trial is processed, that the check's flag marks the cell the fault hits (in
``table1.csv`` and on the page), and that every Table 1 cell that moved from the clean
LQR trial by more than 0.5 % is marked in both (:mod:`tests.builders.table_marks`).
The clean base day raises none of the new checks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.builders.faults import STEMS, TARGET, FaultCase, FaultRun, run_fault_day
from tests.builders.signal_faults import SIGNAL_CASES
from tests.builders.table_marks import (
    assert_moved_cells_marked,
    csv_marks,
    page_cells,
    summary_trials,
    table1_rows,
)

pytestmark = pytest.mark.slow

#: The base day's quiet record after each excitation (s): the committed day's 3 s, so
#: that the zeros after the excitation can be compared with those before.
POST_S = 3.0
#: The kinds this suite's checks raise.
SIGNAL_KINDS = {"glitch", "mains_line", "zero_drift", "sensor_consistency"}


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> FaultRun:
    return run_fault_day(tmp_path_factory.mktemp("signal-faults"), SIGNAL_CASES, post_s=POST_S)


def _kinds(trial: dict[str, Any]) -> set[str]:
    return {f["kind"] for f in trial.get("quality_flags", [])}


def test_clean_base_day_raises_no_signal_check(run: FaultRun) -> None:
    for stem in STEMS:
        assert not _kinds(summary_trials(run.clean)[stem]) & SIGNAL_KINDS, stem


@pytest.mark.parametrize("case", SIGNAL_CASES, ids=[c.name for c in SIGNAL_CASES])
def test_signal_fault(case: FaultCase, run: FaultRun) -> None:
    expect = run.expect[case.name]
    t = summary_trials(run.out)[expect.stem]
    assert t["status"] == "processed", t.get("error")
    rows = table1_rows(run.out, expect.stem)
    page = page_cells(run.out)
    for floor, column, kind in expect.marks:
        assert kind in _kinds(t), (kind, t["flags"])
        (row,) = [r for r in rows if r["floor"] == str(floor) and r["source"] == "exp"]
        assert (column, kind) in csv_marks(row), (floor, column, kind, row.get("flags"))
        assert kind in page[(expect.stem, floor, column, "exp")], (floor, column)
    assert_moved_cells_marked(run.clean, TARGET, run.out, expect.stem)


def test_the_suite_has_every_signal_fault_of_issue_20() -> None:
    names = {c.name for c in SIGNAL_CASES}
    assert len(names) == len(SIGNAL_CASES) >= 10
    doc = (Path(__file__).resolve().parents[2] / "docs" / "faults.md").read_text(encoding="utf-8")
    for c in SIGNAL_CASES:
        assert f"`{c.name}`" in doc, c.name
