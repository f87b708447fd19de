"""The truth contract (pipeline.formats.truth): what the virtual lab writes is exactly
what validation reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from numpy.testing import assert_allclose

from pipeline.formats.truth import (
    RIG_FILE,
    TIME,
    TRUTH_DIR,
    TRUTH_RIG_KEYS,
    check_rig_record,
    load_truth,
    read_rig_truth,
    read_trial_truth,
    rig_record,
    trial_columns,
    trial_file_name,
    trial_record,
    trial_truth_table,
    write_rig_truth,
    write_trial_truth,
)
from pipeline.lab.rig import perturbed_rig
from pipeline.lab.sensors import DeviceTiming, default_sensor_specs

EMBEDDED_DAY = Path(__file__).resolve().parents[3] / "raw" / "2026-12-12"


def _record(n_trials: int = 1) -> dict[str, object]:
    rig = perturbed_rig(3)
    sensors = default_sensor_specs(3, 2, np.random.default_rng(0))
    timing = {"grid_t0_ns": 1, "physics_step_ns": 250_000, "daq_phase_steps": 1,
              "table_phase_steps": 2, "controller_phase_steps": 0, "start_grid_index": 9,
              "actuator_delay_steps": 9}  # fmt: skip
    trials = {f"0{i + 1}-x": trial_record("none", timing, start_ns=10, end_ns=20,
                                          excitation_seed=5) for i in range(n_trials)}  # fmt: skip
    adc = {"inputs": "x", "displacement_noise_rms_m": 1e-6, "displacement_step_m": 1e-6,
           "velocity_noise_rms_m_s": 1e-4, "velocity_step_m_s": 1e-5}  # fmt: skip
    return rig_record(
        day="2026-01-01", seed=1, rig=rig.truth_dict(), rig_seed=3,
        tendon_pretension_N=(4500.0, 4300.0), timing=DeviceTiming().truth_dict(),
        sensors={n: s.truth_dict() for n, s in sensors.items()}, controller_adc=adc,
        trials=trials,
    )  # fmt: skip


def test_trial_table_round_trip(tmp_path: Path) -> None:
    n, t = 3, np.arange(5) * 1e-3
    x = np.arange(15.0).reshape(5, 3)
    df = trial_truth_table(t, x, 2 * x, 3 * x, t + 1, t + 2, t + 3)
    assert tuple(df.columns) == trial_columns(n)
    assert trial_columns(1) == ("t_s", "floor1_rel_disp_m", "floor1_rel_vel_m_s",
                                "floor1_abs_acc_m_s2", "control_force_N", "base_acc_m_s2",
                                "actuator_disp_m")  # fmt: skip
    path = tmp_path / trial_file_name("01-a")
    write_trial_truth(path, df)
    back = read_trial_truth(path)
    assert back[TIME].dtype == np.float64
    assert all(back[c].dtype == np.float32 for c in back.columns if c != TIME)
    assert_allclose(back.to_numpy(), df.to_numpy(), rtol=1e-7)


def test_rig_record_round_trip_and_check(tmp_path: Path) -> None:
    rec = _record()
    (tmp_path / TRUTH_DIR).mkdir()
    write_rig_truth(tmp_path / TRUTH_DIR / RIG_FILE, rec)
    assert read_rig_truth(tmp_path / TRUTH_DIR / RIG_FILE) == rec
    truth = load_truth(tmp_path)
    assert truth is not None and truth.trials == {}
    for name, dotted in TRUTH_RIG_KEYS.items():
        table, key = dotted.split(".")
        expected = rec[table][key]  # type: ignore[index]
        assert_allclose(np.asarray(getattr(truth.rig, name), float), np.asarray(expected, float))
    bad = {**rec, "structure": {**rec["structure"], "extra": 1.0}}  # type: ignore[dict-item]
    with pytest.raises(ValueError, match=r"\[structure\].*unknown keys \['extra'\]"):
        write_rig_truth(tmp_path / "bad.toml", bad)
    no_seed = {k: v for k, v in rec.items() if k != "seed"}
    with pytest.raises(ValueError, match=r"missing keys \['seed'\]"):
        check_rig_record(no_seed)


@pytest.mark.skipif(not (EMBEDDED_DAY / TRUTH_DIR).is_dir(), reason="no embedded day")
def test_embedded_day_follows_the_contract() -> None:
    check_rig_record(read_rig_truth(EMBEDDED_DAY / TRUTH_DIR / RIG_FILE))
    truth = load_truth(EMBEDDED_DAY)
    assert truth is not None
    stems = sorted(p.stem for p in EMBEDDED_DAY.glob("*.mcap"))
    assert sorted(truth.trials) == stems
    n = truth.rig.masses_kg.size
    for stem in stems:
        schema = pq.read_schema(EMBEDDED_DAY / TRUTH_DIR / trial_file_name(stem))
        assert tuple(schema.names) == trial_columns(n)
        assert isinstance(truth.trials[stem], pd.DataFrame)
