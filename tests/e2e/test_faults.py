"""The fault suite: every fault kind of docs/faults.md, each made by rewriting a valid
raw file of a short virtual-lab day (tests/builders/faults.py).

One day holds them all: the base day's four trials, untouched, and one file per fault
(a copy of its LQR trial with the fault, or what the case puts in the folder). It is
processed once, from its files (no stage cache), with ``pipeline.process_day(...,
jobs=1)``; each case then asserts, in ``summary.json``, its file's exact error (a
failed trial) or exact ingest flags (a processed one), and that no Table 1 cell of
its trial computed from flagged data is unmarked: ``table1.csv``'s ``flags`` column
holds ``column=kind`` entries (docs/outputs.md), and the day's page marks the cell.
The base day's trials must be bit-identical to a clean run of the base day alone
(their ``kinematics.parquet`` and ``simulation.parquet``, and their ``table1.csv``
rows), and the raw folder unchanged by the run.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from tests.builders.faults import (
    CASES as FORMAT_CASES,
)
from tests.builders.faults import (
    INGEST_KINDS,
    STEMS,
    Expect,
    FaultCase,
    FaultRun,
    case_stem,
    run_fault_day,
)
from tests.builders.record_faults import RECORD_CASES
from tests.builders.table_marks import (
    NUMBERS,
    assert_moved_cells_marked,
    csv_marks,
    page_cells,
    summary_trials,
    table1_rows,
)

pytestmark = pytest.mark.slow

#: Every case: the format-level faults, then the records against the data.
CASES: tuple[FaultCase, ...] = (*FORMAT_CASES, *RECORD_CASES)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> FaultRun:
    return run_fault_day(tmp_path_factory.mktemp("faults"), CASES)


def _flag_texts(trial: dict[str, Any]) -> list[str]:
    """The trial's ingest flags, as ``summary.json`` writes them."""
    texts = [f if isinstance(f, str) else f["text"] for f in trial["flags"]]
    return [t for t in texts if t.split(" ", 1)[0] in INGEST_KINDS]


def _check_marks(run: FaultRun, expect: Expect) -> None:
    """No number of the faulty trial reaches Table 1 unmarked."""
    t1 = table1_rows(run.out)
    rows = table1_rows(run.out, expect.stem)
    if expect.error is not None:  # a failed trial: no row, or rows without numbers
        for r in rows:
            assert all(r[c] == "" for c in NUMBERS), r
        return
    if expect.same_numbers:
        clean = table1_rows(run.clean, expect.source)
        assert len(rows) == len(clean) > 0
        for r, c in zip(rows, clean, strict=True):
            for col in NUMBERS:
                if c[col] == "":
                    assert r[col] == "", (col, r)
                else:
                    assert math.isclose(float(r[col]), float(c[col]), rel_tol=1e-9), (col, r)
    # no wrong value unmarked: every number that differs from the clean trial's it was
    # made from (``source``) at all is marked, or empty with a reason
    assert_moved_cells_marked(run.clean, expect.source, run.out, expect.stem, rel_tol=1e-9)
    if not expect.marks and not expect.sim_marks:
        return
    assert t1 and "flags" in t1[0], "table1.csv has no flags column (docs/outputs.md)"
    for source, marks in (("exp", expect.marks), ("sim", expect.sim_marks)):
        for floor, column, kind in marks:
            (row,) = [r for r in rows if r["floor"] == str(floor) and r["source"] == source]
            assert (column, kind) in csv_marks(row), (source, floor, column, kind, row.get("flags"))
    _check_page_mark(run.out / "index.html", expect)


def _check_page_mark(page: Path, expect: Expect) -> None:
    """The day's page marks the same cells (``data-flags``, a letter linking to the
    trial page's flag)."""
    cells = page_cells(page.parent)
    for source, marks in (("exp", expect.marks), ("sim", expect.sim_marks)):
        for floor, column, kind in marks:
            kinds = cells.get((expect.stem, floor, column, source))
            assert kinds is not None and kind in kinds, (expect.stem, source, floor, column, kinds)


def test_base_day_trials_are_bit_identical_to_a_clean_run(run: FaultRun) -> None:
    trials = summary_trials(run.out)
    clean_t1, t1 = table1_rows(run.clean), table1_rows(run.out)
    for stem in STEMS:
        assert trials[stem]["status"] == "processed", stem
        for name in ("kinematics.parquet", "simulation.parquet"):
            a = (run.clean / "trials" / stem / name).read_bytes()
            assert (run.out / "trials" / stem / name).read_bytes() == a, f"{stem}/{name}"
        assert [r for r in t1 if r["stem"] == stem] == [r for r in clean_t1 if r["stem"] == stem], (
            stem
        )
        assert trials[stem]["flags"] == summary_trials(run.clean)[stem]["flags"], stem


def test_every_file_is_listed_and_no_stray_one(run: FaultRun) -> None:
    stems = set(STEMS) | {case_stem(i, c) for i, c in enumerate(CASES)}
    assert set(summary_trials(run.out)) == stems


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_fault(case: FaultCase, run: FaultRun) -> None:
    expect = run.expect[case.name]
    t = summary_trials(run.out)[expect.stem]
    if expect.error is not None:
        assert t["status"] == "failed"
        assert t["error"] == expect.error
    else:
        assert t["status"] == "processed", t.get("error")
        assert _flag_texts(t) == list(expect.flags)
        texts = [f if isinstance(f, str) else f["text"] for f in t["flags"]]
        for part in expect.contains:
            assert any(part in text for text in texts), (part, texts)
    _check_marks(run, expect)


def test_the_suite_has_every_kind_of_issue_11() -> None:
    names = {c.name for c in CASES}
    assert len(names) == len(CASES) >= 25
    doc = (Path(__file__).resolve().parents[2] / "docs" / "faults.md").read_text(encoding="utf-8")
    for c in CASES:
        assert f"`{c.name}`" in doc, c.name


def test_a_trial_the_ingest_refuses_keeps_its_rows_with_empty_cells(run: FaultRun) -> None:
    """docs/outputs.md: a failed earthquake trial is listed with empty cells, a file the
    ingest refused too when its ``trial`` record can be read."""
    expect = run.expect["sensitivity_zero"]
    rows = table1_rows(run.out, expect.stem)
    assert [(r["floor"], r["source"]) for r in rows] == [
        (str(f), s) for s in ("exp", "sim") for f in (1, 2, 3)
    ]
    for r in rows:
        assert all(r[c] == "" for c in NUMBERS), r
        assert ("peak_abs_acc_g", "no_data:trial failed (IngestError)") in csv_marks(r), r
