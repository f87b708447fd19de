"""The day page's margin section: the day's own margins and the packaged design study."""

from __future__ import annotations

import re
from pathlib import Path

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
    doc_rows = [
        ln
        for ln in text[a:].splitlines()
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
