"""Table 1's marks as the report writes them: the CSV ``flags`` column, the HTML cells
(letters linking to the flag on the trial's page, a title, notes under the table), the
LaTeX superscripts with their notes, and the trial pages' flag tables.

The synthetic day (tests/builders/results.py) with T02, the uncontrolled El Centro
reference of T03, T04 and T05, flagged ``clipped`` on ``/daq/floor3_acc``.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from pipeline.compare import REPEAT_COLUMNS, TABLE1_COLUMNS, TABLE1_INTERVAL_COLUMNS
from pipeline.data import QualityFlag
from pipeline.report import write_day_report
from pipeline.report.layout import letter
from tests.builders.outputs import table1_html_rows, table1_tex_rows
from tests.builders.results import DEFAULT_SPECS, make_day_input, parse_tables, with_specs

EL_NONE, EL_LQR, EL_MBB1, EL_MBB3 = (s.stem for s in DEFAULT_SPECS[1:5])
QUARTER, BROKEN = DEFAULT_SPECS[7].stem, DEFAULT_SPECS[8].stem
CLIPPED = QualityFlag("clipped", "/daq/floor3_acc", 1.0, 1.5, count=500, detail="at full scale")


@pytest.fixture(scope="module")
def out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    day = make_day_input(with_specs((EL_NONE, {"flags": (CLIPPED,)}))).day
    out = tmp_path_factory.mktemp("marks") / "report"
    write_day_report(out, day)
    return out


def _marks_by_cell(index: str) -> dict[tuple[str, int, str, str], dict[str, str]]:
    cells = {}
    for stem, floor, row in table1_html_rows(index):
        for text, attrs in row:
            if "data-marks" in attrs:
                attrs = {**attrs, "value": text}
                cells[(stem, floor, attrs["data-source"], attrs["data-q"])] = attrs
    return cells


def test_csv_flags_column(out: Path) -> None:
    csv = pd.read_csv(out / "table1.csv", keep_default_na=False)
    n = len(TABLE1_COLUMNS)
    assert list(csv.columns[n : n + 3]) == ["stem", "name", "flags"]
    assert tuple(csv.columns[n + 3 :]) == (*TABLE1_INTERVAL_COLUMNS, *REPEAT_COLUMNS)
    flagged = {
        (r.stem, r.floor, r.source): r.flags
        for r in csv.itertuples()
        if r.flags and r.stem not in (QUARTER, BROKEN)
    }
    want = {(EL_NONE, 3, "exp"): "peak_abs_acc_g=clipped"}
    want |= {(s, 3, "exp"): "acc_reduction_pct=clipped" for s in (EL_LQR, EL_MBB1, EL_MBB3)}
    assert flagged == want
    # cells without a value are empty, with the reason
    q = csv[(csv["stem"] == QUARTER) & (csv["source"] == "sim") & (csv["floor"] == 1)].iloc[0]
    assert q["peak_abs_acc_g"] == ""
    assert "peak_abs_acc_g=no_data:not re-simulated" in q["flags"].split(";")


def test_html_cells_marked_exactly(out: Path) -> None:
    index = (out / "index.html").read_text(encoding="utf-8")
    cells = _marks_by_cell(index)
    clipped = {k for k, a in cells.items() if "clipped" in a["data-flags"].split()}
    # the flag's topic is floor 3's accelerometer: it marks floor 3's cells only
    want = {(EL_NONE, 3, "exp", "peak_abs_acc_g")}
    want |= {(s, 3, "exp", "acc_reduction_pct") for s in (EL_LQR, EL_MBB1, EL_MBB3)}
    assert clipped == want
    others = {k[0] for k, a in cells.items() if a["data-flags"] != "clipped"}
    assert others == {QUARTER, BROKEN}  # their no-value cells
    a = cells[(EL_NONE, 3, "exp", "peak_abs_acc_g")]
    assert a["value"] == "0.400"  # the value stays, marked
    (lt,) = a["data-marks"].split()
    assert a["title"] == f"T02 ({EL_NONE}): {CLIPPED}"
    # every cell marked by the flag shares its letter, linked to the flag on T02's page
    assert {cells[k]["data-marks"] for k in want} == {lt}
    assert (
        f'<a href="trials/{EL_NONE}.html#flag-1" title="T02 ({EL_NONE}): {CLIPPED}">{lt}</a>'
        in index
    )
    assert f'<li id="note-{lt}" data-kind="clipped">' in index
    # a cell without a value shows the dash with its reason
    q = cells[(QUARTER, 3, "sim", "peak_rel_disp_cm")]
    assert q["value"] == "–" and q["data-flags"] == "no_data"
    assert q["title"].endswith("no value: not re-simulated")


def test_html_notes_list(out: Path) -> None:
    index = (out / "index.html").read_text(encoding="utf-8")
    notes = [c[0] for r in parse_tables(index).get("table1", []) for c in r]
    assert notes  # the table parsed
    items = index.split('<ol class="notes" id="table1-notes">', 1)[1].split("</ol>", 1)[0]
    n = items.count("<li ")
    assert [f'id="note-{letter(i)}"' in items for i in range(n)] == [True] * n
    assert "no value: trial failed (decode_error)" in items


def test_trial_page_lists_the_flag_and_its_cells(out: Path) -> None:
    page = (out / "trials" / f"{EL_NONE}.html").read_text(encoding="utf-8")
    rows = parse_tables(page)["flags"]
    (row,) = [r for r in rows[1:]]
    texts = [c[0] for c in row]
    assert texts[:5] == ["1", "clipped", "/daq/floor3_acc", "1.00-1.50 s", "500"]
    assert texts[6] == str(CLIPPED)
    assert texts[7] == (
        "T02 floor 3 exp peak_abs_acc_g; T03 floor 3 exp acc_reduction_pct; "
        "T04 floor 3 exp acc_reduction_pct; T05 floor 3 exp acc_reduction_pct"
    )
    assert '<tr id="flag-1" class="flag" data-kind="clipped">' in page
    marks = parse_tables(page)["table1-marks"]
    assert [[c[0] for c in r] for r in marks[1:]] == [
        ["3", "exp", "peak_abs_acc_g", "clipped", str(CLIPPED)]
    ]
    lqr = parse_tables((out / "trials" / f"{EL_LQR}.html").read_text(encoding="utf-8"))
    assert [[c[0] for c in r] for r in lqr["table1-marks"][1:]] == [
        ["3", "exp", "acc_reduction_pct", "clipped", f"reference T02: {CLIPPED}"]
    ]


def test_tex_marks_and_notes(out: Path) -> None:
    tex = (out / "table1.tex").read_text(encoding="utf-8")
    index = (out / "index.html").read_text(encoding="utf-8")
    tex_rows = table1_tex_rows(tex, marks=True)
    html_rows = table1_html_rows(index)
    assert len(tex_rows) == len(html_rows)
    for cells, (_stem, _floor, hcells) in zip(tex_rows, html_rows, strict=True):
        for (text, letters), (htext, attrs) in zip(cells[2:], hcells, strict=True):
            assert text == ("--" if htext == "–" else htext)
            assert letters == ",".join(attrs.get("data-marks", "").split())
    a = _marks_by_cell(index)[(EL_NONE, 3, "exp", "peak_abs_acc_g")]["data-marks"]
    assert rf"0.400\textsuperscript{{{a}}}" in tex
    notes = tex.split(r"\end{tabular}", 1)[1]
    assert (
        rf"\textsuperscript{{{a}}}~T02 (2026-12-12\_02\_el\_none): clipped /daq/floor3\_acc"
        in notes
    )
    assert tex.index(r"\end{tabular}") < tex.index(r"\end{table}")


def test_clean_day_has_no_flag_marks(tmp_path: Path) -> None:
    write_day_report(tmp_path, make_day_input().day)
    index = (tmp_path / "index.html").read_text(encoding="utf-8")
    kinds = {a["data-flags"] for a in _marks_by_cell(index).values()}
    assert kinds == {"no_data"}  # T08's and the failed T09's missing values only
