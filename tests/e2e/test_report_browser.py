"""The report as a browser renders it: headless Chromium, offline, DOM dumped: the
tables, the escaping, and every page's interactive plots drawn, with data, zoomed.

Fails (does not skip) when Chromium is missing: the check matters.
Install it with ``apt-get update && apt-get install -y chromium``.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pandas as pd
import pytest

from pipeline.paper import PaperConfig, run_paper
from pipeline.paper.config import Fig1Config, OptimalConfig, SensitivityConfig
from pipeline.report import write_day_report
from pipeline.report.layout import COLUMNS, MISSING, fmt
from pipeline.report.sweep import write_sweep_page
from tests.builders.outputs import dump_dom, unmarked
from tests.builders.results import make_day_input, page_plots, page_scripts, parse_tables

#: The zoom the pages are opened with: the first second after the start event (time
#: plots), 0.5 to 2 Hz (frequency plots), 1 to 2 on the other plots' x axes (the paper
#: page's Fig. 1: kN).
ZOOM = "#t=0,1&f=0.5,2&x=1,2"

WN = "2026-12-12_01_wn.html"


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, str]:
    out = tmp_path_factory.mktemp("browser")
    day = make_day_input().day
    assert day.model is not None
    outputs = {"floor1_acc": [1.0, 2.0, 0.8], "floor2_acc": [1.4, 1.1, 1.0]}
    residual = {"structure": {"band_edges_hz": [0.5, 1.0, 2.0, 4.0], "combined": [1.2, None, 0.9],
                              "outputs": outputs}}  # fmt: skip
    day = dataclasses.replace(day, model=dataclasses.replace(day.model, residual_spectrum=residual))
    write_day_report(out / "report", day)
    index = dump_dom(out / "report" / "index.html", out / "profile", ZOOM)
    trial = dump_dom(
        out / "report" / "trials" / "2026-12-12_04_el_mbb1.html", out / "profile", ZOOM
    )
    return out / "report", index, trial


@pytest.fixture(scope="module")
def wn_page(rendered: tuple[Path, str, str], tmp_path_factory: pytest.TempPathFactory) -> str:
    out, _, _ = rendered
    return dump_dom(out / "trials" / WN, tmp_path_factory.mktemp("wn"), ZOOM)


def _drawn(dom: str) -> dict[str, dict[str, str]]:
    """Per plot ``div`` of a rendered page: its attributes (plotly's class, the driver's
    ``data-points`` and ``data-xrange``) and, under ``svg``, its SVG's line paths."""
    plots = {}
    for m in re.finditer(r'<div class="plot([^"]*)" id="([^"]+)"([^>]*)>', dom):
        attrs = dict(re.findall(r'([\w-]+)="([^"]*)"', m.group(3)))
        end = dom.find('class="plot-data"', m.end())
        paths = re.findall(r'<path class="js-line" d="(M[^"]+)"', dom[m.end() : end])
        plots[m.group(2)] = {**attrs, "class": m.group(1), "svg": " ".join(paths)}
    return plots


def _check_drawn(dom: str, html: str) -> dict[str, dict[str, str]]:
    """Every plot of the page (``html`` as written) drawn in ``dom``: plotly's div with
    line paths, as many points as the page's data hold, zoomed as ``ZOOM`` asks."""
    written = page_plots(html)
    drawn = _drawn(dom)
    assert sorted(drawn) == sorted(written) and written
    assert f'data-plots-drawn="{len(written)}"' in dom
    for pid, fig in written.items():
        d = drawn[pid]
        assert "js-plotly-plot" in d["class"], pid
        n = sum(len(t["x"]) for t in fig["data"])
        assert int(d["data-points"]) == n > 0, pid
        assert d["svg"].count("L") > 0, pid  # lines drawn through the points
        lo, hi = (float(v) for v in d["data-xrange"].split(","))
        want = {"time": (0.0, 1.0), "frequency": (0.5, 2.0), "value": (1.0, 2.0)}[d["data-xkind"]]
        assert (lo, hi) == pytest.approx(want, rel=1e-5, abs=1e-9), pid
    return drawn


def test_trial_plots_render_with_their_data_and_zoom(rendered: tuple[Path, str, str]) -> None:
    """The trial page's Fig. 4 plot is drawn, holds its points, and zoomed into the first
    second after the start its y axes fit the curves there (the sine of 1 Hz: at most
    its amplitude)."""
    out, _, trial = rendered
    html = (out / "trials" / "2026-12-12_04_el_mbb1.html").read_text("utf-8")
    drawn = _check_drawn(trial, html)
    assert list(drawn) == ["plot-histories"]
    page_scripts(trial)


def test_frequency_plots_render_and_zoom(rendered: tuple[Path, str, str], wn_page: str) -> None:
    """The identification run's page: its histories and its FRF plot (log frequency
    axis: the zoom reads back in Hz)."""
    out, _, _ = rendered
    drawn = _check_drawn(wn_page, (out / "trials" / WN).read_text("utf-8"))
    assert sorted(drawn) == ["plot-frf-1", "plot-histories"]


def test_index_plot_renders_and_zooms(rendered: tuple[Path, str, str]) -> None:
    out, index, _ = rendered
    drawn = _check_drawn(index, (out / "index.html").read_text("utf-8"))
    assert list(drawn) == ["model-residual-figure"]


def test_sweep_plot_renders_and_zooms(tmp_path: Path) -> None:
    """The sweep's trade-off plot (its own folder's assets), zoomed to gain margins 1 to 2."""
    df = pd.DataFrame({
        "excitation": ["El Centro"] * 4, "law": ["lqr"] + ["modified_bang_bang"] * 3,
        "order": [None, 1, 2, 3], "gain_margin": [3.0, 1.2, 1.8, 2.5],
        "disp_margin_over_lqr_pts": [0.0, 5.0, 3.0, -1.0],
        "acc_margin_over_lqr_pts": [0.0, 4.0, 2.0, 1.0], "limit_cycle": [False, True, False, False],
    })  # fmt: skip
    page = write_sweep_page(df, tmp_path / "sweep", title="d", min_gain_margin=1.5,
                            limit_cycle_fraction=0.05)  # fmt: skip
    dom = dump_dom(page, tmp_path / "profile", "#x=1,2")
    written = page_plots(page.read_text("utf-8"))
    drawn = _drawn(dom)
    assert list(drawn) == list(written) == ["plot-sweep-1"]
    d = drawn["plot-sweep-1"]
    assert int(d["data-points"]) == sum(len(t["x"]) for t in written["plot-sweep-1"]["data"])
    assert "js-plotly-plot" in d["class"] and 'class="point"' in dom  # the markers drawn
    assert [float(v) for v in d["data-xrange"].split(",")] == [1.0, 2.0]


def test_paper_page_plots_render_and_zoom(tmp_path: Path) -> None:
    """The paper study's page (a fast config: 3 forces, no sensitivity, no optimal):
    Fig. 1 (markers on its curves; zoomed to 1-2 kN, both panels: their axes match)
    and Fig. 2 (six panels on one time axis, zoomed to the first second) drawn with
    all their points, only the study folder's scripts run."""
    cfg = dataclasses.replace(
        PaperConfig(),
        fig1=Fig1Config(n_points=3),
        sensitivity=SensitivityConfig(enabled=False),
        optimal=OptimalConfig(enabled=False),
    )
    run_paper(cfg, tmp_path / "paper")
    page = tmp_path / "paper" / "index.html"
    dom = dump_dom(page, tmp_path / "profile", ZOOM)
    drawn = _check_drawn(dom, page.read_text("utf-8"))
    assert list(drawn) == ["plot-fig1", "plot-fig2"]
    assert 'class="point"' in dom  # Fig. 1's markers and the paper's stars
    for pid, (lo, hi) in (("plot-fig1", (1.0, 2.0)), ("plot-fig2", (0.0, 1.0))):
        start = dom.index(f'id="{pid}"')
        block = dom[start : dom.index('class="plot-data"', start)]
        ticks = [  # the tick labels of the left and the right panels' x axes
            sorted(float(v) for v in re.findall(rf'<g class="{ax}tick"><text[^>]*>([^<]*)<', block))
            for ax in ("x", "x2")
        ]
        assert ticks[0] == ticks[1] and len(ticks[0]) >= 2, (pid, ticks)  # zoomed alike
        assert lo <= ticks[0][0] and ticks[0][-1] <= hi, (pid, ticks)
    page_scripts(dom)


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
    # 8 trials x (3 floors x 4 values + 2 forces) + 6 controlled x 3 floors x 4 reductions
    assert checked == 8 * (4 * 3 + 2) + 6 * 4 * 3
    assert "45.5" in dom and "40.0" in dom


def test_injected_script_did_not_run(rendered: tuple[Path, str, str]) -> None:
    _, index, trial = rendered
    for dom in (index, trial):
        assert "PWNED" not in re.search(r"<title>(.*?)</title>", dom, re.S).group(1)  # type: ignore[union-attr]
        assert '<p id="pwned">' not in dom  # the element the script would add
        page_scripts(dom)  # only the report's scripts and plot data
    # the script is on the page as text
    assert "&lt;script&gt;document.title='PWNED'" in trial
    assert "O'Brien &amp; &lt;Co&gt;" in trial


def test_sections_collapsible_and_offline(rendered: tuple[Path, str, str]) -> None:
    _, index, trial = rendered
    assert index.count("<details") >= 7
    assert "<summary>Table 1. Maximum response verification</summary>" in index
    assert '<div class="plot js-plotly-plot" id="plot-histories"' in trial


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
