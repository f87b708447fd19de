"""Tests of pipeline.validate: truth loading, reconstruction, model and day validation.

The expected numbers are analytic: estimates are the truth plus known offsets, scale
errors or gaps, so every RMS, peak and percentage error is known in closed form.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import tomli_w
from numpy.testing import assert_allclose

from pipeline.data import (
    ActuatorModel,
    IdentifiedModel,
    Kinematics,
    ProcessingStep,
    SimulationResult,
    TrialOutcome,
    TrialResult,
)
from pipeline.lab.rig import perturbed_rig
from pipeline.validate import (
    PEAK_DISP_TARGET_PCT,
    TARGETS,
    TruthRig,
    error_stats,
    load_truth,
    peak_displacement_summary,
    validate_day,
    validate_kinematics,
    validate_model,
    validate_simulation,
)

FS = 1000.0
N_PRE = 200
N = 3000
T = (np.arange(N_PRE + N) - N_PRE) / FS  # quiet data before the start event
OMEGA = 2 * np.pi * np.array([1.0, 2.0, 3.0])


def _truth_df(t: np.ndarray = T) -> pd.DataFrame:
    on = (t >= 0).astype(float)
    cols: dict[str, np.ndarray] = {"t_s": t}
    for i, w in enumerate(OMEGA):
        cols[f"floor{i + 1}_rel_disp_m"] = on * 0.01 * (i + 1) * np.sin(w * t)
        cols[f"floor{i + 1}_rel_vel_m_s"] = on * 0.01 * (i + 1) * w * np.cos(w * t)
        cols[f"floor{i + 1}_abs_acc_m_s2"] = on * -0.01 * (i + 1) * w**2 * np.sin(w * t)
    cols["control_force_N"] = on * 500.0 * np.sin(OMEGA[0] * t)
    cols["base_acc_m_s2"] = on * 0.3 * np.cos(5.0 * t)
    return pd.DataFrame(cols)


def _kin_from(df: pd.DataFrame, *, disp_offset: float = 0.0, acc_scale: float = 1.0,
              vel_scale: dict[str, float] | None = None) -> Kinematics:  # fmt: skip
    def stack(q: str) -> np.ndarray:
        return np.column_stack([df[f"floor{i + 1}_{q}"].to_numpy() for i in range(3)])

    vel = stack("rel_vel_m_s")
    est = {m: s * vel for m, s in (vel_scale or {"kalman_smoothed": 1.0}).items()}
    return Kinematics(
        stem="03-el-centro",
        t_s=df["t_s"].to_numpy(),
        rel_disp_m=stack("rel_disp_m") + disp_offset,
        rel_vel_m_s=est.get("kalman_smoothed", vel),
        abs_acc_m_s2=acc_scale * stack("abs_acc_m_s2"),
        control_force_N=df["control_force_N"].to_numpy() + 10.0,
        base_acc_m_s2=df["base_acc_m_s2"].to_numpy(),
        velocity_estimates_m_s=est,
    )


def _rig_toml(tmp: Path, seed: int = 7) -> dict[str, object]:
    """A truth/rig.toml as the virtual lab writes it (its own truth_dict)."""
    data = {"format": "virtual lab truth, SI units (pipeline.lab)",
            **perturbed_rig(seed).truth_dict()}  # fmt: skip
    (tmp / "truth").mkdir(parents=True, exist_ok=True)
    (tmp / "truth" / "rig.toml").write_text(tomli_w.dumps(data), encoding="utf-8")
    return data


def _model_from(rig: TruthRig, *, f_scale: float = 1.0, z_scale: float = 1.0,
                k_scale: float = 1.0, kh_scale: float = 1.0, delay_add_s: float = 0.0,
                steps: tuple[ProcessingStep, ...] = ()) -> IdentifiedModel:  # fmt: skip
    assert rig.damping_ratios is not None and rig.damping_C is not None
    assert rig.actuator_bandwidth_hz is not None and rig.actuator_delay_s is not None
    return IdentifiedModel(
        masses_kg=rig.masses_kg.copy(),
        story_stiffness_N_per_m=k_scale * rig.frame_story_stiffness_N_per_m,
        tendon_horizontal_stiffness_N_per_m=kh_scale * rig.tendon_horizontal_stiffness_N_per_m,
        damping_C=rig.damping_C.copy(),
        frequencies_hz=f_scale * rig.frequencies_hz,
        damping_ratios=z_scale * rig.damping_ratios,
        mode_shapes=np.eye(3),
        actuator=ActuatorModel(
            bandwidth_hz=1.1 * rig.actuator_bandwidth_hz,
            delay_s=rig.actuator_delay_s + delay_add_s,
            gain=1.0,
        ),
        steps=steps,
    )


# ------------------------------------------------------------------------------ truth


def test_load_truth_none_without_truth_folder(tmp_path: Path) -> None:
    assert load_truth(tmp_path) is None
    assert validate_day(tmp_path, {}, None) == {}


def test_load_truth_reads_the_virtual_labs_files(tmp_path: Path) -> None:
    data = _rig_toml(tmp_path)
    df = _truth_df()
    df.to_parquet(tmp_path / "truth" / "03-el-centro.parquet")
    truth = load_truth(tmp_path)
    assert truth is not None
    assert list(truth.trials) == ["03-el-centro"]
    pd.testing.assert_frame_equal(truth.trials["03-el-centro"], df)
    s = data["structure"]
    assert isinstance(s, dict)
    r = truth.rig
    assert_allclose(r.masses_kg, s["masses_kg"])
    assert_allclose(r.frame_story_stiffness_N_per_m, s["frame_story_stiffness_N_per_m"])
    assert_allclose(r.frequencies_hz, s["frequencies_hz"])
    assert_allclose(r.damping_ratios, s["damping_ratios"])  # type: ignore[arg-type]
    assert r.damping_C is not None and r.damping_C.shape == (3, 3)
    assert r.tendon_horizontal_stiffness_N_per_m == pytest.approx(
        data["tendons"]["horizontal_stiffness_N_per_m"]  # type: ignore[index]
    )
    assert r.actuator_delay_s == pytest.approx(data["actuator"]["delay_s"])  # type: ignore[index]
    assert r.actuator_bandwidth_hz == pytest.approx(
        data["actuator"]["bandwidth_hz"]  # type: ignore[index]
    )
    assert r.control_floor == 1


def _minimal_rig(n: int = 2) -> dict[str, dict[str, object]]:
    """The entries validation needs, where the contract puts them."""
    return {
        "structure": {
            "masses_kg": [1.0, 2.0][:n],
            "frame_story_stiffness_N_per_m": [3.0, 4.0][:n],
            "frequencies_hz": [6.0, 7.0][:n],
        },
        "tendons": {"horizontal_stiffness_N_per_m": 5.0},
    }


def test_truth_rig_reads_the_contract_keys_and_errors(tmp_path: Path) -> None:
    r = TruthRig.from_mapping(_minimal_rig())
    assert r.damping_ratios is None and r.actuator_delay_s is None
    assert r.tendon_horizontal_stiffness_N_per_m == 5.0
    # no guessing: a flat record (the keys outside their tables) is not the format
    flat = {k: v for table in _minimal_rig().values() for k, v in table.items()}
    with pytest.raises(ValueError, match=r"x\.toml: missing structure\.masses_kg"):
        TruthRig.from_mapping(flat, "x.toml")
    no_k = _minimal_rig()
    del no_k["structure"]["frame_story_stiffness_N_per_m"]
    with pytest.raises(
        ValueError, match=r"x\.toml: missing structure\.frame_story_stiffness_N_per_m$"
    ):
        TruthRig.from_mapping(no_k, "x.toml")
    short = _minimal_rig()
    short["structure"]["masses_kg"] = [1.0]
    with pytest.raises(ValueError, match="differ in length"):
        TruthRig.from_mapping(short)
    (tmp_path / "truth").mkdir()
    with pytest.raises(ValueError, match=r"rig\.toml: not found"):
        load_truth(tmp_path)
    (tmp_path / "truth" / "rig.toml").write_text("not = [valid", encoding="utf-8")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_truth(tmp_path)
    (tmp_path / "truth" / "rig.toml").write_text(tomli_w.dumps(_minimal_rig()), encoding="utf-8")
    pd.DataFrame({"x": [1.0]}).to_parquet(tmp_path / "truth" / "01-a.parquet")
    with pytest.raises(ValueError, match=r"01-a\.parquet: truth table has no t_s"):
        load_truth(tmp_path)


# --------------------------------------------------------------------- reconstruction


def test_error_stats_analytic() -> None:
    t = np.linspace(0, 1, 1001)
    true = np.sin(2 * np.pi * 5 * t)
    est = 1.02 * true
    est[10] = np.nan
    e = error_stats(est, true)
    ok = np.isfinite(est)
    assert e["n_samples"] == 1000 and e["n_missing"] == 1
    assert_allclose(e["rms_err"], 0.02 * np.sqrt(np.mean(true[ok] ** 2)))
    assert_allclose(e["rms_err_pct"], 2.0)
    assert_allclose(e["peak_value_err_pct"], 2.0)
    assert_allclose(e["peak_err"], 0.02 * np.max(np.abs(true[ok])))
    with pytest.raises(ValueError, match="differ in shape"):
        error_stats(np.zeros(3), np.zeros(4))


def test_validate_kinematics_known_errors() -> None:
    df = _truth_df()
    kin = _kin_from(
        df, disp_offset=1e-4, acc_scale=1.03,
        vel_scale={"kalman_smoothed": 1.0, "chain_causal": 0.95, "analog": 1.1},
    )  # fmt: skip
    v = validate_kinematics(kin, df)
    assert v["time_match"] == "exact" and v["max_dt_s"] == 0.0
    assert v["n_samples"] == N  # t >= 0 only
    on = df["t_s"].to_numpy() >= 0
    for i in range(3):
        fl = v["floors"][f"floor{i + 1}"]
        true_d = df[f"floor{i + 1}_rel_disp_m"].to_numpy()[on]
        assert_allclose(fl["rel_disp"]["rms_err"], 1e-4, rtol=1e-9)
        assert_allclose(fl["rel_disp"]["bias"], 1e-4, rtol=1e-9)
        assert_allclose(
            fl["rel_disp"]["rms_err_pct"], 100 * 1e-4 / np.sqrt(np.mean(true_d**2)), rtol=1e-9
        )
        assert_allclose(
            fl["rel_disp"]["peak_value_err_pct"],
            100 * (np.max(np.abs(true_d + 1e-4)) / np.max(np.abs(true_d)) - 1),
            rtol=1e-9,
        )
        assert_allclose(fl["abs_acc"]["rms_err_pct"], 3.0, rtol=1e-9)
        assert_allclose(fl["rel_vel"]["best"]["rms_err"], 0.0, atol=1e-15)
        assert_allclose(fl["rel_vel"]["chain_causal"]["rms_err_pct"], 5.0, rtol=1e-9)
        assert_allclose(fl["rel_vel"]["analog"]["rms_err_pct"], 10.0, rtol=1e-9)
    assert_allclose(v["control_force"]["rms_err"], 10.0, rtol=1e-9)
    assert_allclose(v["base_acc"]["rms_err"], 0.0, atol=1e-15)
    # headline numbers, worst over floors
    assert_allclose(v["acc_rms_err_pct"], 3.0, rtol=1e-9)
    assert_allclose(v["vel_rms_err_pct"], 0.0, atol=1e-12)
    assert_allclose(v["vel_rms_err_pct_by_method"]["analog"], 10.0, rtol=1e-9)
    assert v["disp_rms_err_pct"] == pytest.approx(
        max(v["floors"][f]["rel_disp"]["rms_err_pct"] for f in v["floors"])
    )
    json.dumps(v, allow_nan=False)


def test_every_displacement_estimate_is_validated_and_the_day_headline() -> None:
    df = _truth_df()
    kin = _kin_from(df)
    exact = kin.rel_disp_m.copy()
    scale = np.array([1.002, 0.995, 1.0])  # the difference: peaks off by +0.2, -0.5, 0 %
    kin = Kinematics(**{**kin.__dict__, "rel_disp_m": exact * 1.0001,
                        "displacement_estimates_m": {"kalman_smoothed": exact * 1.0001,
                                                     "difference": exact * scale}})  # fmt: skip
    v = validate_kinematics(kin, df)
    for i in range(3):
        fl = v["floors"][f"floor{i + 1}"]
        assert_allclose(fl["rel_disp"]["peak_value_err_pct"], 0.01, rtol=1e-6)
        by = fl["rel_disp_by_method"]
        assert_allclose(by["kalman_smoothed"]["peak_value_err_pct"], 0.01, rtol=1e-6)
        assert_allclose(by["difference"]["peak_value_err_pct"], 100 * (scale[i] - 1), atol=1e-9)
    assert_allclose(v["peak_disp_err_pct_by_method"]["difference"], 0.5, rtol=1e-6)
    assert_allclose(v["peak_disp_err_pct_by_method"]["kalman_smoothed"], 0.01, rtol=1e-6)
    assert_allclose(v["disp_rms_err_pct_by_method"]["difference"], 0.5, rtol=1e-6)

    # the day: earthquake trials only, the worst signed error and where
    bad = Kinematics(**{**kin.__dict__, "stem": "04-quake",
                        "rel_disp_m": exact * np.array([1.0, 0.98, 1.0])})  # fmt: skip
    recon = {"03-el-centro": v, "04-quake": validate_kinematics(bad, df),
             "01-noise": validate_kinematics(bad, df)}  # fmt: skip
    kinds = {"03-el-centro": "earthquake", "04-quake": "earthquake", "01-noise": "identification"}
    head = peak_displacement_summary(recon, kinds)
    assert head["n_trials"] == 2 and head["trials"] == "earthquake"
    assert_allclose(head["worst_pct"], -2.0, rtol=1e-6)
    assert (head["worst_trial"], head["worst_floor"]) == ("04-quake", "floor2")
    assert_allclose(head["per_floor"]["floor1"], 0.01, rtol=1e-6)
    assert_allclose(head["per_floor"]["floor2"], -2.0, rtol=1e-6)
    assert_allclose(head["by_method"]["difference"], 0.5, rtol=1e-6)
    assert head["target_pct"] == PEAK_DISP_TARGET_PCT == 1.0
    assert head["within_target"] is False
    ok = peak_displacement_summary({"03-el-centro": v}, kinds)
    assert ok["within_target"] is True
    json.dumps(head, allow_nan=False)


def test_validate_kinematics_counts_missing_samples() -> None:
    df = _truth_df()
    kin = _kin_from(df)
    kin.rel_disp_m[N_PRE + 100 : N_PRE + 150, 1] = np.nan
    v = validate_kinematics(kin, df)
    assert v["floors"]["floor2"]["rel_disp"]["n_missing"] == 50
    assert v["floors"]["floor2"]["rel_disp"]["n_samples"] == N - 50
    assert v["floors"]["floor1"]["rel_disp"]["n_missing"] == 0


def test_validate_kinematics_interpolates_other_instants() -> None:
    """Truth on other instants (half a sample later): interpolated, and said so."""
    df = _truth_df()
    shifted = _truth_df(T + 0.5 / FS)
    kin = _kin_from(df)
    v = validate_kinematics(kin, shifted, t_min_s=0.01)  # past the onset kink
    assert v["time_match"] == "interpolated"
    assert "interpolated" in v["note"]
    assert v["max_dt_s"] == pytest.approx(0.5 / FS)
    # linear interpolation half-way between samples of a sine: error (w h)^2 / 8 of it
    assert_allclose(v["disp_rms_err_pct"], 100 * (OMEGA[2] / FS) ** 2 / 8, rtol=1e-3)
    with pytest.raises(ValueError, match="no common time span"):
        validate_kinematics(kin, _truth_df(T + 100.0))


def test_validate_kinematics_missing_column() -> None:
    df = _truth_df().drop(columns=["floor2_abs_acc_m_s2"])
    with pytest.raises(ValueError, match="no column 'floor2_abs_acc_m_s2'"):
        validate_kinematics(_kin_from(_truth_df()), df)


def test_validate_simulation() -> None:
    df = _truth_df()
    on = df[df["t_s"] >= 0]
    t = on["t_s"].to_numpy()

    def stack(q: str) -> np.ndarray:
        return np.column_stack([on[f"floor{i + 1}_{q}"].to_numpy() for i in range(3)])

    sim = SimulationResult(
        t_s=t, rel_disp_m=0.9 * stack("rel_disp_m"), rel_vel_m_s=stack("rel_vel_m_s"),
        abs_acc_m_s2=stack("abs_acc_m_s2"), control_force_N=on["control_force_N"].to_numpy(),
        stem="03-el-centro",
    )  # fmt: skip
    v = validate_simulation(sim, df)
    assert v["time_match"] == "exact"
    assert_allclose(v["disp_rms_err_pct"], 10.0, rtol=1e-9)
    assert_allclose(v["peak_disp_err_pct"], 10.0, rtol=1e-9)
    assert_allclose(v["force_rms_err_pct"], 0.0, atol=1e-12)


# --------------------------------------------------------------------- identification


def test_validate_model_percentages_and_targets(tmp_path: Path) -> None:
    _rig_toml(tmp_path)
    truth = load_truth(tmp_path)
    assert truth is not None
    rig = truth.rig
    good = validate_model(_model_from(rig, f_scale=1.004, z_scale=0.8, k_scale=0.992,
                                      kh_scale=1.005, delay_add_s=-0.4e-3), rig)  # fmt: skip
    assert_allclose(good["frequencies_hz"]["error_pct"], [0.4] * 3, rtol=1e-9)
    assert_allclose(good["damping_ratios"]["error_pct"], [-20.0] * 3, rtol=1e-9)
    assert_allclose(good["story_stiffness_N_per_m"]["error_pct"], [-0.8] * 3, rtol=1e-9)
    assert_allclose(good["tendon_horizontal_stiffness_N_per_m"]["error_pct"], 0.5, rtol=1e-9)
    assert_allclose(good["actuator_delay_s"]["error_ms"], -0.4, rtol=1e-9)
    assert good["actuator_delay_s"]["target_ms"] == 0.5 == TARGETS["actuator_delay_ms"]
    assert_allclose(good["actuator_bandwidth_hz"]["error_pct"], 10.0, rtol=1e-9)
    assert_allclose(good["masses_kg"]["error_pct"], [0.0] * 3, atol=1e-12)
    assert_allclose(good["damping_C"]["rel_frobenius_err_pct"], 0.0, atol=1e-9)
    # tested first story = frame + k_h
    kt = rig.frame_story_stiffness_N_per_m.copy()
    kt[0] += rig.tendon_horizontal_stiffness_N_per_m
    k_id = 0.992 * rig.frame_story_stiffness_N_per_m
    k_id[0] += 1.005 * rig.tendon_horizontal_stiffness_N_per_m
    assert_allclose(good["tested_story_stiffness_N_per_m"]["error_pct"], 100 * (k_id / kt - 1))
    assert good["all_within_target"] is True
    assert good["frequencies_hz"]["target_pct"] == TARGETS["frequencies_pct"]
    json.dumps(good, allow_nan=False)

    bad = validate_model(_model_from(rig, f_scale=1.006, delay_add_s=0.6e-3), rig)
    assert bad["frequencies_hz"]["within_target"] is False
    assert bad["actuator_delay_s"]["within_target"] is False
    assert bad["all_within_target"] is False


def test_tested_stiffness_compares_like_with_like(tmp_path: Path) -> None:
    """The as-tested story stiffnesses carry the locked brace the structure feels where
    it is identified (not k_h), and for the general model they are the equivalent shear
    building of the full stiffness with it, as the frame rig's truth builds them: a
    model equal to the truth has no error (before: +15 % at story 1 on the frame day)."""
    import dataclasses

    from pipeline.identify.model_choice import equivalent_story_stiffness
    from pipeline.physics.structure import shear_stiffness_matrix

    _rig_toml(tmp_path)
    truth = load_truth(tmp_path)
    assert truth is not None
    rig = truth.rig
    brace = 0.89 * rig.tendon_horizontal_stiffness_N_per_m
    K = shear_stiffness_matrix(rig.frame_story_stiffness_N_per_m)
    K[0, 2] = K[2, 0] = 0.04 * K[1, 1]
    K_locked = K.copy()
    K_locked[0, 0] += brace
    start = rig.frame_story_stiffness_N_per_m + np.array([brace, 0.0, 0.0])
    k_frame = equivalent_story_stiffness(rig.masses_kg, K, rig.frame_story_stiffness_N_per_m)
    true_tested = equivalent_story_stiffness(rig.masses_kg, K_locked, start)
    rig_truth = dataclasses.replace(
        rig, frame_story_stiffness_N_per_m=k_frame, tested_story_stiffness_N_per_m=true_tested
    )
    model = dataclasses.replace(
        _model_from(rig_truth), structure_model="general", stiffness_K_N_per_m=K,
        locked_brace_stiffness_N_per_m=brace,
    )  # fmt: skip
    v = validate_model(model, rig_truth)
    assert np.max(np.abs(v["tested_story_stiffness_N_per_m"]["error_pct"])) < 1e-4
    # the shear model: frame + brace on story 1, exactly
    shear = dataclasses.replace(_model_from(rig), locked_brace_stiffness_N_per_m=brace)
    tested = rig.frame_story_stiffness_N_per_m + np.array([brace, 0.0, 0.0])
    v = validate_model(shear, dataclasses.replace(rig, tested_story_stiffness_N_per_m=tested))
    assert np.max(np.abs(v["tested_story_stiffness_N_per_m"]["error_pct"])) < 1e-9
    assert v["story_stiffness_N_per_m"]["target_pct"] == 2.0


def test_servo_order_2_is_compared_with_the_true_servo(tmp_path: Path) -> None:
    """An order-2 actuator against a frame rig's ``[servo]``: each parameter in the
    order-2 parametrisation (servo_order2_equivalents), with its z in stated sigma."""
    _rig_toml(tmp_path)
    truth = load_truth(tmp_path)
    assert truth is not None
    kh = truth.rig.tendon_horizontal_stiffness_N_per_m
    servo = {"valve_natural_hz": 170.0, "valve_damping_ratio": 0.7, "loop_gain_1_per_s": 290.0,
             "feedback_gain": 0.97, "oil_stiffness_N_per_m": 8 * kh, "piston_mass_kg": 4.0,
             "piston_damping_N_s_per_m": 2400.0, "command_delay_s": 0.0015}  # fmt: skip
    rig = TruthRig.from_mapping({**truth.rig.raw, "servo": servo})
    true = rig.servo
    assert true["series_compliance_ratio"] == pytest.approx(1 / 9, rel=1e-12)
    assert true["oil_column_hz"] == pytest.approx(math.sqrt(9 * kh / 4.0) / (2 * math.pi))
    assert true["oil_column_damping_ratio"] == pytest.approx(2400.0 / (2 * math.sqrt(36 * kh)))
    assert true["bandwidth_hz"] == pytest.approx(290.0 * 0.97 / (2 * math.pi))
    model = _model_from(rig)
    fields: dict[str, Any] = {
        **true,
        "valve_natural_hz": 1.02 * true["valve_natural_hz"],
        "valve_natural_hz_stderr": 0.01 * true["valve_natural_hz"],
        "servo_order": 2,
        "gain_stderr": 0.001,
    }
    act = ActuatorModel(**fields)
    out = validate_model(dataclasses.replace(model, actuator=act), rig)
    assert_allclose(out["actuator_valve_natural_hz"]["error_pct"], 2.0, rtol=1e-9)
    assert_allclose(out["actuator_valve_natural_hz"]["z"], 2.0, rtol=1e-9)
    assert_allclose(out["actuator_bandwidth_hz"]["error_pct"], 0.0, atol=1e-9)
    assert_allclose(out["actuator_gain"]["z"], 0.0, atol=1e-9)
    assert out["actuator_oil_column_hz"]["z"] is None  # no stated error
    # an order-1 actuator on the same rig: the -3 dB bandwidth of [actuator], no servo
    order1 = validate_model(model, rig)
    assert "actuator_valve_natural_hz" not in order1
    assert_allclose(order1["actuator_bandwidth_hz"]["true"], rig.actuator_bandwidth_hz)


def test_validate_model_reports_nominal_parts_and_floor_mismatch(tmp_path: Path) -> None:
    _rig_toml(tmp_path)
    truth = load_truth(tmp_path)
    assert truth is not None
    step = ProcessingStep("identify_actuator", {"status": "nominal, not identified"})
    v = validate_model(_model_from(truth.rig, steps=(step,)), truth.rig)
    assert v["not_identified"] == ["identify_actuator"]
    two = TruthRig.from_mapping(_minimal_rig())
    with pytest.raises(ValueError, match=r"model has 3 floors, truth/rig\.toml has 2"):
        validate_model(_model_from(truth.rig), two)


# ------------------------------------------------------------------------------ day


def test_validate_day_block(tmp_path: Path) -> None:
    _rig_toml(tmp_path)
    df = _truth_df()
    df.to_parquet(tmp_path / "truth" / "03-el-centro.parquet")
    truth = load_truth(tmp_path)
    assert truth is not None
    kin = _kin_from(df, acc_scale=1.01)
    other = Kinematics(**{**kin.__dict__, "stem": "04-no-truth"})
    model = _model_from(truth.rig)
    v = validate_day(tmp_path, {kin.stem: kin, other.stem: other}, model)
    assert set(v) == {
        "truth_dir", "reconstruction", "peak_displacement", "identification", "targets", "notes"
    }  # fmt: skip
    assert v["peak_displacement"]["trials"] == "all"  # kinds unknown from a mapping
    assert list(v["reconstruction"]) == ["03-el-centro"]
    assert v["reconstruction"]["03-el-centro"]["acc_rms_err_pct"] == pytest.approx(1.0)
    assert v["notes"] == ["04-no-truth: no truth/04-no-truth.parquet"]
    assert v["identification"]["all_within_target"] is True
    json.dumps(v, allow_nan=False)

    # the orchestrator's form: the day's TrialResults, with their simulations
    sim = SimulationResult(
        t_s=kin.t_s, rel_disp_m=kin.rel_disp_m, rel_vel_m_s=kin.rel_vel_m_s,
        abs_acc_m_s2=kin.abs_acc_m_s2, control_force_N=kin.control_force_N, stem=kin.stem,
    )  # fmt: skip
    outcome = TrialOutcome(stem=kin.stem, file=f"{kin.stem}.mcap", trial_id="x", kind="earthquake",
                           law="none", status="processed")  # fmt: skip
    failed = TrialOutcome(stem="05-bad", file="05-bad.mcap", trial_id="y", kind="earthquake",
                          law="none", status="failed", error="decode_error")  # fmt: skip
    results = [TrialResult(outcome=outcome, kinematics=kin, simulation=sim),
               TrialResult(outcome=failed)]  # fmt: skip
    v2 = validate_day(tmp_path, results, None)
    assert list(v2["reconstruction"]) == ["03-el-centro"]
    assert v2["peak_displacement"]["trials"] == "earthquake"
    assert v2["peak_displacement"]["n_trials"] == 1
    assert v2["simulation"]["03-el-centro"]["acc_rms_err_pct"] == pytest.approx(1.0)
    assert "identification" not in v2
    assert v2["notes"] == ["no identified model to validate"]


# ------------------------------------------------------------ the frame rig's true loop

EMBEDDED_DAY = Path(__file__).resolve().parents[3] / "raw" / "2026-12-12"


def test_true_frame_model_is_the_frame_rigs_own() -> None:
    """On a frame day (the committed one) the true structure is the frame's condensed K
    with the dynamic masses and the full C: its complex modes (eigenvalues of the
    first-order form, computed here) are the truth's ``[modes] frame_*``."""
    from pipeline.formats.truth import read_rig_truth
    from pipeline.validate import true_frame_model

    raw = read_rig_truth(EMBEDDED_DAY / "truth" / "rig.toml")
    rig = TruthRig.from_mapping(raw)
    model = true_frame_model(rig)
    assert_allclose(model.K, np.array(raw["frame"]["stiffness_K_N_per_m"]), rtol=0, atol=0)
    assert abs(model.K[0, 2]) > 0.01 * model.K[0, 0]  # a frame, not a shear building
    n = rig.masses_kg.size
    Minv = np.linalg.inv(model.M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ model.K, -Minv @ model.C]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    assert_allclose(np.abs(lam) / (2 * np.pi), raw["modes"]["frame_frequencies_hz"], rtol=1e-9)
    assert_allclose(-lam.real / np.abs(lam), raw["modes"]["frame_damping_ratios"], rtol=1e-6)


def test_true_loop_margin_is_where_the_frame_rig_limit_cycles() -> None:
    """The committed day's El Centro LQR trial on the true loop: gain margin and
    critical frequency at the onset of the limit cycle found by direct simulation of the
    frame rig (``pipeline.lab.limit_cycle.onset_gain``, scripts/frame_limit_cycle.py:
    between c = 3.6285 and 3.6433, at 16.15 Hz; docs/virtual-lab.md). With the shear
    building of the frame's frequencies instead of the frame it was 3.786 (+4 %)."""
    from pipeline.formats.truth import read_rig_truth
    from pipeline.ingest import read_trial
    from pipeline.physics.loop import law_margins
    from pipeline.physics.recorded_controller import command_formulation, controller_law
    from pipeline.validate import true_loop_spec

    spec = true_loop_spec(
        TruthRig.from_mapping(read_rig_truth(EMBEDDED_DAY / "truth" / "rig.toml"))
    )
    trial = read_trial(EMBEDDED_DAY / "04-el-centro-lqr.mcap")
    assert trial.controller is not None
    spec = dataclasses.replace(spec, command_formulation=command_formulation(trial.controller))
    m = law_margins(spec, controller_law(trial.controller))
    assert 3.6285 * 0.99 < m.gain_margin < 3.6433 * 1.01
    assert m.critical_hz == pytest.approx(16.15, rel=0.005)
