"""``shaketable figures``: static figures from a processed day's outputs only."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pipeline import compare
from pipeline.cli import main
from pipeline.data import G_M_S2
from pipeline.errors import UsageError
from pipeline.formats.outputs import kinematics_columns, simulation_columns
from pipeline.io import atomic_write_parquet_columns, csv_text
from pipeline.report import plots
from pipeline.report.figures import read_histories, reference_stems, write_figures
from tests.builders.results import make_day_input

RESIDUAL = {"structure": {"band_edges_hz": [0.5, 1.0, 2.0], "combined": [1.1, 0.9],
                          "outputs": {"a": [1.0, 0.8], "b": [1.3, None]}}}  # fmt: skip


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The synthetic day's outputs as a run writes them: Parquet tables, table1.csv,
    summary.json (only what the command reads)."""
    day = make_day_input().day
    out = tmp_path_factory.mktemp("day")
    for r in day.trials:
        folder = out / "trials" / r.outcome.stem
        folder.mkdir(parents=True)
        as_run = {"chunk_rows": 1 << 20, "dtype": np.dtype(float)}  # doubles, as a run's
        if r.kinematics is not None:
            cols = kinematics_columns(r.kinematics)
            atomic_write_parquet_columns(folder / "kinematics.parquet", cols, **as_run)
        if r.simulation is not None:
            cols = simulation_columns(r.simulation)
            atomic_write_parquet_columns(folder / "simulation.parquet", cols, **as_run)
    (out / "table1.csv").write_text(csv_text(compare.table1(day)))
    trials = [{"stem": r.outcome.stem, "status": r.outcome.status} for r in day.trials]
    summary = {"trials": trials, "model": {"control_floor": 1, "residual_spectrum": RESIDUAL}}
    (out / "summary.json").write_text(json.dumps(summary))
    return out


def test_histories_read_back_and_drawn(outputs: Path) -> None:
    """The Parquet columns read back as the kinematics; the Fig. 4 curves are the
    samples after the start (800, fewer than the envelope's points), in cm, g, kN."""
    day = make_day_input().day
    r = next(x for x in day.trials if x.outcome.stem == "2026-12-12_04_el_mbb1")
    k = r.kinematics
    assert k is not None
    h = read_histories(outputs / "trials" / r.outcome.stem / "kinematics.parquet")
    assert h is not None
    assert_allclose(h.rel_disp_m, k.rel_disp_m, rtol=0, atol=0)
    assert_allclose(h.control_force_N, k.control_force_N, rtol=0, atol=0)
    fig = plots.time_histories(h, None, None, n_stories=k.n_stories)
    m = k.t_s >= 0
    top = k.n_stories - 1
    want = [k.rel_disp_m[m, top] * 100, k.abs_acc_m_s2[m, top] / G_M_S2,
            k.control_force_N[m] / 1000]  # fmt: skip
    for ax, y in zip(fig.axes, want, strict=True):
        (line,) = [ln for ln in ax.get_lines() if ln.get_label() == "experiment"]
        assert_allclose(line.get_ydata(), y, rtol=1e-12)


def test_reference_as_table1_chose_it(outputs: Path) -> None:
    day = make_day_input().day
    refs = reference_stems(outputs / "table1.csv")
    want = {}
    for r in day.trials:
        ref = compare.find_reference(day, r) if r.meta is not None else None
        if ref is not None:
            want[r.outcome.stem] = ref.outcome.stem
    assert refs == want and want


def test_figures_written_per_trial_reproducibly(outputs: Path, tmp_path: Path) -> None:
    paths = write_figures(outputs, tmp_path / "a", "svg")
    processed = [p.parent.name for p in (outputs / "trials").glob("*/kinematics.parquet")]
    assert sorted(p.name for p in paths) == sorted(
        [f"{s}-time-histories.svg" for s in processed] + ["residual-spectrum.svg"]
    )
    again = write_figures(outputs, tmp_path / "b", "svg")
    for a, b in zip(paths, again, strict=True):
        assert a.read_bytes() == b.read_bytes()  # no dates in the files
    assert main(["figures", str(outputs), "--format", "pdf", "--out", str(tmp_path / "c")]) == 0
    pdfs = sorted((tmp_path / "c").iterdir())
    assert len(pdfs) == len(paths) and all(p.read_bytes()[:5] == b"%PDF-" for p in pdfs)
    assert not list(outputs.glob("**/.*.tmp"))


def test_not_a_processed_day(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="not a processed day"):
        write_figures(tmp_path)
    assert main(["figures", str(tmp_path)]) == 2
