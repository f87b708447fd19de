"""The sweep: a grid of control designs re-simulated over the day's identified model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.config import ConfigError, PipelineConfig, from_dict
from pipeline.sweep import SweepConfig


def test_grid_expands_orders_for_the_modified_law_only() -> None:
    cfg = SweepConfig(laws=("lqr", "modified_bang_bang"), orders=(1, 3), peak_forces_kN=(0.5, 1))
    assert cfg.grid() == [
        ("lqr", None, 0.5),
        ("lqr", None, 1),
        ("modified_bang_bang", 1, 0.5),
        ("modified_bang_bang", 1, 1),
        ("modified_bang_bang", 3, 0.5),
        ("modified_bang_bang", 3, 1),
    ]


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"laws": ["pid"]}, "unknown law 'pid'"),
        ({"orders": [5]}, "orders: 5 is not in 1..4"),
        ({"peak_forces_kN": [1.0, 0.0]}, "peak_forces_kN must all be > 0"),
        ({"peak_force_kN": [1.0]}, "unknown key 'peak_force_kN'"),
        ({"design_weight": "kinetic"}, "design_weight must be one of acceleration, energy"),
    ],
)
def test_bad_sweep_tables(table: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        from_dict(SweepConfig, table, "[sweep]")


@pytest.mark.slow
def test_sweep_small_grid_on_the_day(processed_day, committed_day: Path, tmp_path: Path) -> None:
    from pipeline.run.executors import make_executor
    from pipeline.run.sweep_inputs import day_model_and_records
    from pipeline.sweep import run_sweep

    cfg = PipelineConfig.default()
    grid = SweepConfig(laws=("lqr", "modified_bang_bang"), orders=(3,), peak_forces_kN=(0.8,))
    with make_executor(2) as ex:
        model, records, k_cmd = day_model_and_records(
            committed_day, cfg, ex, cache_dir=processed_day.out_dir / ".cache"
        )
        df = run_sweep(model, records, grid, ex, k_cmd)
    assert set(records) == {
        "El Centro 1940 N-S x 0.25",
        "Loma Prieta 1989 Corralitos CLS000 (stand-in for Taft 1952) x 0.14",
    }
    np.testing.assert_allclose(k_cmd, 2 * 438e3 * np.cos(np.deg2rad(36.0)) ** 2, rtol=1e-9)
    assert len(df) == 2 * len(records)
    assert "error" not in df.columns or df["error"].isna().all()
    # the design simulation (the identified tendon loop) meets the designed peak force,
    # and so does the sweep's own simulation of that loop
    assert (df["design_plant"] == "tendon").all()
    assert (df["design_weight"] == "acceleration").all()
    np.testing.assert_allclose(df["design_sim_peak_force_kN"], 0.8, rtol=0.02)
    np.testing.assert_allclose(df["peak_control_force_kN"], 0.8, rtol=0.02)
    for col in ("disp_reduction_pct", "acc_reduction_pct"):
        assert np.isfinite(df[col]).all()
    el = df[df["excitation"].str.startswith("El Centro")]
    assert (el["disp_reduction_pct"] > 10).all()  # 0.8 kN does reduce the El Centro peak
    # (the loop cancels the tendons' passive stiffness: the controlled frame is softer
    # than the uncontrolled, braced one, so a reduction can be small under another record)
    assert (df["disp_reduction_pct"].abs() < 80).all()
    unc = df.groupby("excitation")["uncontrolled_peak_rel_disp_cm"].first()
    t1 = processed_day.table1
    sim_top = t1[(t1["source"] == "sim") & (t1["law"] == "none") & (t1["floor"] == 3)]
    # the sweep's uncontrolled loop is the day's uncontrolled re-simulation, near enough
    np.testing.assert_allclose(
        np.sort(unc.to_numpy()), np.sort(sim_top["peak_rel_disp_cm"].to_numpy()), rtol=0.05
    )
    assert isinstance(df, pd.DataFrame)
