"""The day page's margin section: the day's own margins and the packaged design study."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from pipeline.report import write_day_report
from pipeline.report.advantage_over_lqr import _study, design_study
from tests.builders.results import make_day_input

ROOT = Path(__file__).resolve().parents[3]


def test_the_study_on_the_page_is_the_one_in_the_docs() -> None:
    """pipeline/data/why_margin.json (written by scripts/why_margin.py) and the table of
    docs/virtual-lab.md give the same points, row by row."""
    doc = _study()
    assert doc is not None
    study = design_study()
    assert study is not None and study["paper"] == "+16.9 / +8.5"
    text = (ROOT / "docs" / "virtual-lab.md").read_text(encoding="utf-8")
    a = text.index("## Why the paper's margin is larger")
    b = text.index("### The margin attributed without an order: Shapley values")
    doc_rows = [
        ln
        for ln in text[a:b].splitlines()
        if ln.startswith("| El Centro") or ln.startswith("| stand-in")
    ]
    assert len(doc_rows) == len(study["rows"]) == 10
    cell = re.compile(r"([+-]\d+\.\d) / ([+-]\d+\.\d)")
    for line, row in zip(doc_rows, study["rows"], strict=True):
        in_docs = cell.findall(line)[:3]
        on_page = [cell.match(c).groups() for c in row["cells"]]  # type: ignore[union-attr]
        assert in_docs == on_page, (line, row)


def test_day_page_shows_the_margin_section(tmp_path: Path) -> None:
    out = tmp_path / "out"
    write_day_report(out, make_day_input().day)
    html = (out / "index.html").read_text(encoding="utf-8")
    assert 'id="section-margin"' in html
    assert (
        "Why the paper&#39;s margin is larger" in html or "Why the paper's margin is larger" in html
    )
    assert "+16.9 / +8.5" in html


def test_the_shapley_attribution_on_the_page_is_the_one_in_the_docs(tmp_path: Path) -> None:
    """pipeline/data/why_margin_shapley.json (scripts/why_margin.py without --path), the
    Shapley table of docs/virtual-lab.md and the day page give the same points; the
    values sum to the change from the paper's idealisation to the lab's design, and the
    printed 3/16 is worth what the issue measured under El Centro (+2.3 / +1.7 alone)."""
    from pipeline.report.advantage_over_lqr import SHAPLEY_FILE, shapley_study

    doc = _study(SHAPLEY_FILE)
    study = shapley_study()
    assert doc is not None and study is not None
    assert doc["stages"] == ["actuator, delays", "tendon loop", "velocity chain",
                             "gain margin 1.75", "y3 1/16"]  # fmt: skip
    for r in doc["rows"]:
        for i in range(2):
            total = r["lab_design"][i] - r["paper_idealisation"][i]
            assert sum(r["shapley"][s][i] for s in doc["stages"]) == pytest.approx(total, abs=1e-9)
    el = next(r for r in doc["rows"] if r["record"] == "el_centro")
    assert [round(-x, 1) for x in el["alone"]["y3 1/16"]] == [2.3, 1.7]
    assert el["alone"]["gain margin 1.75"] == pytest.approx([0.0, 0.0], abs=1e-9)
    text = (ROOT / "docs" / "virtual-lab.md").read_text(encoding="utf-8")
    a = text.index("### The margin attributed without an order: Shapley values")
    doc_rows = [ln for ln in text[a:].splitlines()
                if ln.startswith("| El Centro |") or ln.startswith("| stand-in |")][:2]  # fmt: skip
    cell = re.compile(r"([+-]\d+\.\d) / ([+-]\d+\.\d)")
    assert len(doc_rows) == len(study["rows"]) == 2
    for line, row in zip(doc_rows, study["rows"], strict=True):
        assert cell.findall(line) == [cell.match(c).groups() for c in row["cells"]]  # type: ignore[union-attr]
    out = tmp_path / "out"
    write_day_report(out, make_day_input().day)
    html = (out / "index.html").read_text(encoding="utf-8")
    assert 'id="why-margin-shapley-table"' in html
    assert all(c in html for c in study["rows"][0]["cells"])
