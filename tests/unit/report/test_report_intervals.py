"""Table 1's intervals of the simulated values in the HTML, CSV and LaTeX, and the
identified-model section's residual spectrum and expected agreement (escaped)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

import pipeline.compare
from pipeline.compare import TABLE1_INTERVAL_COLUMNS, table1
from pipeline.report import write_day_report
from pipeline.report.layout import interval_text
from tests.builders.outputs import table1_html_rows, table1_tex_rows
from tests.builders.results import make_day_input, page_plots
from tests.unit.compare.test_model_uncertainty import _with_draws

RESIDUALS = {
    "structure": {
        "band_edges_hz": [0.0, 1.0, 2.0],
        "combined": [1.2, None],
        "n_values": [10, 0],
        "outputs": {"floor1_acc": [1.1, None], "<b>x</b>": [1.3, None]},
    }
}


def _day():  # type: ignore[no-untyped-def]
    day = make_day_input().day
    rng = np.random.default_rng(4)
    draws = {
        r.outcome.stem: 0.01 * (1.0 + 0.01 * rng.standard_normal((16, 3)))
        for r in day.trials
        if r.simulation is not None
    }
    day = _with_draws(day, draws)
    assert day.model is not None
    return dataclasses.replace(
        day, model=dataclasses.replace(day.model, residual_spectrum=RESIDUALS)
    )


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("intervals")
    write_day_report(out, _day())
    return out


def test_interval_text() -> None:
    assert interval_text(0.99, 1.01, 3) == "± 0.010"
    assert interval_text(0.9998, 1.0002, 3) == "± 0.0002"  # one significant digit
    assert interval_text(float("nan"), 1.0, 3) == ""
    assert interval_text(None, 1.0, 3) == ""


def test_intervals_in_csv_html_and_latex(written: Path) -> None:
    """The CSV's interval columns are Table 1's; every shown simulated cell with an
    interval has its ``± h`` in the HTML (h the CSV's half-width) and in the LaTeX."""
    day = _day()
    csv = pd.read_csv(written / "table1.csv")
    t1 = table1(day)
    for c in TABLE1_INTERVAL_COLUMNS:
        assert_allclose(csv[c].to_numpy(float), t1[c].to_numpy(float), rtol=1e-12)
    index = (written / "index.html").read_text(encoding="utf-8")
    n_spans = index.count('<span class="interval muted"')
    sim = csv[csv["source"] == "sim"].dropna(subset=["peak_rel_disp_cm_lo"])
    assert n_spans >= len(sim)  # every simulated displacement at least
    row = sim.iloc[0]
    half = (row["peak_rel_disp_cm_hi"] - row["peak_rel_disp_cm_lo"]) / 2
    assert interval_text(row["peak_rel_disp_cm_lo"], row["peak_rel_disp_cm_hi"], 3) in index
    assert f"{half:.3f}" in interval_text(row["peak_rel_disp_cm_lo"], row["peak_rel_disp_cm_hi"], 3)
    tex = (written / "table1.tex").read_text(encoding="utf-8")
    assert tex.count(r"$\pm$") == n_spans
    # the value itself, marks and interval apart, as the pages' readers take it
    html_rows = table1_html_rows(index)
    with_interval = [a for _s, _f, cells in html_rows for _t, a in cells if "data-interval" in a]
    assert len(with_interval) == n_spans
    assert {a["data-source"] for a in with_interval} == {"sim"}
    tex_rows = table1_tex_rows(tex)
    for cells, (_stem, _floor, hcells) in zip(tex_rows, html_rows, strict=True):
        assert cells[2:] == ["--" if c[0] == "–" else c[0] for c in hcells]


def test_model_section_residual_figure_and_agreement(written: Path) -> None:
    index = (written / "index.html").read_text(encoding="utf-8")
    assert 'id="model-residual-figure"' in index
    residual = page_plots(index)["model-residual-figure"]
    combined = [t for t in residual["data"] if t["name"].endswith(": combined")]
    assert combined and all(np.isfinite(t["y"]).any() for t in combined)
    assert "Expected exp-vs-sim agreement, peak displacement" in index
    assert "16 models drawn from the parameters&#39; covariance (seed 1)" in index


def test_agreement_text_is_escaped(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    day = _day()
    real = pipeline.compare.propagated_uncertainty

    def tricky(d):  # type: ignore[no-untyped-def]
        out = real(d)
        return {**out, "interval": "<script>alert(1)</script> & more"}

    monkeypatch.setattr(pipeline.compare, "propagated_uncertainty", tricky)
    write_day_report(tmp_path, day)
    index = (tmp_path / "index.html").read_text(encoding="utf-8")
    assert "<script>alert" not in index
    assert "&lt;script&gt;alert(1)&lt;/script&gt; &amp; more" in index
