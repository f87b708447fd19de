"""The report as a browser renders it: headless Chromium, offline, DOM dumped.

Fails (does not skip) when Chromium is missing: the check matters.
Install it with ``apt-get update && apt-get install -y chromium``.
"""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

from pipeline.report import write_day_report
from pipeline.report.layout import COLUMNS, MISSING, fmt
from tests.builders.outputs import dump_dom, unmarked
from tests.builders.results import make_day_input, parse_tables


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, str]:
    out = tmp_path_factory.mktemp("browser")
    write_day_report(out / "report", make_day_input().day)
    index = dump_dom(out / "report" / "index.html", out / "profile")
    trial = dump_dom(out / "report" / "trials" / "2026-12-12_04_el_mbb1.html", out / "profile")
    return out / "report", index, trial


def test_table1_values_in_rendered_dom(rendered: tuple[Path, str, str]) -> None:
    out, dom, _ = rendered
    csv = pd.read_csv(out / "table1.csv")
    rows = parse_tables(dom)["table1"]
    stems_floors = re.findall(r'<tr data-stem="([^"]+)" data-floor="(\d+)">', dom)
    data_rows = [r for r in rows if sum("num" in c[1].get("class", "") for c in r) == 11]
    assert len(data_rows) == len(stems_floors) == 24  # the failed T09 too, without values
    checked = 0
    for (stem, floor), r in zip(stems_floors, data_rows, strict=True):
        cells = [c for c in r if "num" in c[1].get("class", "")][1:]
        for (text, attrs), (q, source, decimals) in zip(cells, COLUMNS, strict=True):
            if "data-q" not in attrs:
                continue
            text = unmarked(text, attrs)
            m = csv[
                (csv["stem"] == stem) & (csv["floor"] == int(floor)) & (csv["source"] == source)
            ]
            assert text == (MISSING if m.empty else fmt(m.iloc[0][q], decimals))
            checked += 1
    assert checked == 8 * (4 * 3 + 2) + 6 * 4
    assert "45.5" in dom and "40.0" in dom


def test_injected_script_did_not_run(rendered: tuple[Path, str, str]) -> None:
    _, index, trial = rendered
    for dom in (index, trial):
        assert "PWNED" not in re.search(r"<title>(.*?)</title>", dom, re.S).group(1)  # type: ignore[union-attr]
        assert '<p id="pwned">' not in dom  # the element the script would add
        assert "<script" not in dom.lower()
    # the script is on the page as text
    assert "&lt;script&gt;document.title='PWNED'" in trial
    assert "O'Brien &amp; &lt;Co&gt;" in trial


def test_sections_collapsible_and_offline(rendered: tuple[Path, str, str]) -> None:
    _, index, trial = rendered
    assert index.count("<details") >= 7
    assert "<summary>Table 1. Maximum response verification</summary>" in index
    assert re.search(r'<img class="figure"[^>]*src="data:image/png;base64,', trial)


def test_marks_in_rendered_dom(rendered: tuple[Path, str, str]) -> None:
    """The cells without a value (T08 not re-simulated, the failed T09) show the dash
    with a mark linking to the reason on the trial's page; the notes list them."""
    _, dom, _ = rendered
    assert '<ol class="notes" id="table1-notes">' in dom
    links = re.findall(
        r'<sup class="mark"><a href="([^"]+)" title="([^"]+)">([a-z]+)</a></sup>', dom
    )
    assert links
    assert {h for h, _, _ in links} == {
        "trials/2026-12-12_08_nr_lqr_quarter.html#section-table1-marks",
        "trials/2026-12-12_09_broken.html#section-table1-marks",
    }
    assert all("no value: " in title for _, title, _ in links)
