"""Tests of the reconstruct stage against analytic answers, filterpy, and known truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.signal
from filterpy.kalman import KalmanFilter
from numpy.testing import assert_allclose

from pipeline.formats.outputs import VELOCITY_METHODS, kinematics_columns
from pipeline.reconstruct import (
    ReconstructConfig,
    chain_velocity,
    compensate_anti_alias,
    control_force_from_tensions,
    filter_and_smooth,
    kalman_inputs,
    kalman_model,
    kalman_velocity,
    reconstruct,
    remove_linear_drift,
)
from tests.builders.filterpy_reference import filterpy_filter, rts_smoother_numpy
from tests.builders.trials import SyntheticSpec, make_trial_and_truth, with_daq

FS = 1000.0
GAPS = (
    ("floor2_disp", 3.0, 3.3),
    ("floor1_acc", 5.0, 5.2),
    ("base_acc", 7.0, 7.05),
    ("base_disp", 8.0, 8.2),
)


@pytest.fixture(scope="module")
def synthetic() -> tuple:
    trial, truth = make_trial_and_truth(SyntheticSpec(seed=0))
    return trial, truth, reconstruct(trial)


def _rel_rms(est: np.ndarray, true: np.ndarray) -> float:
    return float(np.sqrt(np.nanmean((est - true) ** 2)) / np.sqrt(np.mean(true**2)))


# --------------------------------------------------------------------------- config


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"aa_pass_fraction": 0.9, "aa_stop_fraction": 0.8}, "aa_pass_fraction"),
        ({"chain_lowpass_hz": -1.0}, "chain_lowpass_hz"),
        ({"drift": "linear"}, "drift"),
        ({"kalman_input_hold": "cubic"}, "kalman_input_hold"),
        ({"quiet_window_s": 0.0}, "quiet_window_s"),
        ({"kalman_bias_rw_m2_s5": -1.0}, "kalman_bias_rw_m2_s5"),
        ({"min_quiet_samples": 1}, "min_quiet_samples"),
    ],
)
def test_config_rejects_bad_values(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ReconstructConfig(**kwargs)


# ---------------------------------------------------------- anti-alias compensation


def test_compensation_undoes_analog_butterworth_on_sines() -> None:
    t = np.arange(-1000, 4000) / FS
    freqs = [1.3, 7.7, 21.0, 40.0]
    b, a = scipy.signal.butter(4, 2 * np.pi * 100.0, analog=True)
    _, h = scipy.signal.freqs(b, a, worN=2 * np.pi * np.array(freqs))
    x = np.sum([np.sin(2 * np.pi * f * t + 0.3) for f in freqs], axis=0)
    # exact steady-state output of the analog filter
    y = np.sum(
        [
            abs(hk) * np.sin(2 * np.pi * f * t + 0.3 + np.angle(hk))
            for f, hk in zip(freqs, h, strict=True)
        ],
        axis=0,
    )
    c = compensate_anti_alias(y, FS, 100.0, 4)
    inner = slice(200, -200)
    assert np.max(np.abs(y - x)[inner]) > 1.0  # the filter's phase lag matters ...
    assert_allclose(c[inner], x[inner], atol=2e-4)  # ... and is undone


def test_compensation_leaves_content_above_taper_and_keeps_nan() -> None:
    t = np.arange(4000) / FS
    x = np.sin(2 * np.pi * 90.0 * t)  # above 0.8 * 100 Hz: left as recorded
    x[1000:1010] = np.nan
    c = compensate_anti_alias(x, FS, 100.0, 4)
    assert np.isnan(c[1000:1010]).all()
    ok = np.isfinite(x)
    ok[800:1200] = False  # the interpolated gap's edges spread a little
    assert_allclose(c[ok][100:-100], x[ok][100:-100], atol=1e-3)


# ------------------------------------------------------------------ chain, analytic


def test_zero_phase_chain_differentiates_line_and_sine() -> None:
    t = np.arange(-1000, 3000) / FS
    v = chain_velocity(0.01 * t, FS, zero_phase=True)
    assert_allclose(v[300:-300], 0.01, rtol=1e-10)
    A, f = 0.005, 3.0
    w = 2 * np.pi * f
    v = chain_velocity(A * np.sin(w * t), FS, lowpass_hz=30.0, lowpass_order=2, zero_phase=True)
    sos = scipy.signal.butter(2, 30.0, fs=FS, output="sos")
    _, h = scipy.signal.sosfreqz(sos, [f], fs=FS)
    # |H|^2 of the forward-backward low-pass times the central difference sin(wT)/T
    expected = A * np.sin(w / FS) * FS * abs(h[0]) ** 2 * np.cos(w * t)
    assert_allclose(v[300:-300], expected[300:-300], atol=1e-9 * A * w)
    assert_allclose(v[300:-300], A * w * np.cos(w * t[300:-300]), atol=2e-4 * A * w)


def test_causal_chain_matches_its_transfer_function() -> None:
    t = np.arange(0, 4000) / FS
    v = chain_velocity(0.01 * t, FS, zero_phase=False)
    assert_allclose(v[500:], 0.01, rtol=1e-10)  # the derivative of a line, after settling
    A, f = 0.005, 5.0
    w = 2 * np.pi * f
    v = chain_velocity(A * np.sin(w * t), FS, 30.0, 2, 100.0, zero_phase=False)
    sos = scipy.signal.butter(2, 30.0, fs=FS, output="sos")
    _, h1 = scipy.signal.sosfreqz(sos, [f], fs=FS)
    wd = 2 * np.pi * 100.0
    bd, ad = scipy.signal.bilinear([1.0, 0.0], [1.0 / wd, 1.0], fs=FS)
    _, h2 = scipy.signal.freqz(bd, ad, [f], fs=FS)
    H = h1[0] * h2[0]
    expected = A * abs(H) * np.sin(w * t + np.angle(H))
    assert_allclose(v[1000:], expected[1000:], atol=1e-8 * A * w)


# ----------------------------------------------------------------- Kalman, analytic


def test_discretisation_matches_closed_form() -> None:
    T = 1.0 / FS
    acc_var, q_b = 4e-6, 1e-5
    m = kalman_model(FS, 1e-11, acc_var, q_b, hold="foh")
    F_exact = np.array([[1, T, -(T**2) / 2], [0, 1, -T], [0, 0, 1]])
    assert_allclose(m.F, F_exact, rtol=1e-12, atol=1e-18)
    # piecewise-linear input: d += T^2 (a0/3 + a1/6), v += T (a0 + a1)/2
    B_exact = np.array([[T**2 / 3, T**2 / 6], [T / 2, T / 2], [0, 0]])
    assert_allclose(m.B, B_exact, rtol=1e-12, atol=1e-18)
    g = np.array([T**2 / 2, T, 0.0])
    # bias random walk (Van Loan, closed form for this A)
    Qb = q_b * np.array(
        [
            [T**5 / 20, T**4 / 8, -(T**3) / 6],
            [T**4 / 8, T**3 / 3, -(T**2) / 2],
            [-(T**3) / 6, -(T**2) / 2, T],
        ]
    )
    assert_allclose(m.Q, acc_var * np.outer(g, g) + Qb, rtol=1e-9, atol=1e-30)
    mz = kalman_model(FS, 1e-11, acc_var, q_b, hold="zoh")
    assert_allclose(mz.B[:, 0], g, rtol=1e-12, atol=1e-18)


def test_kalman_smoother_differentiates_line_and_sine() -> None:
    t = np.arange(-1000, 3000) / FS
    m = kalman_model(FS, (3e-6) ** 2, (2e-3) ** 2)
    res = kalman_velocity(0.01 * t, np.zeros_like(t), m)
    assert_allclose(res.x_smoothed[:, 1], 0.01, atol=1e-7)  # 1e-5 relative, whole record
    A, w = 0.005, 2 * np.pi * 3.0
    res = kalman_velocity(A * np.sin(w * t), -A * w * w * np.sin(w * t), m)
    assert_allclose(res.x_smoothed[:, 1], A * w * np.cos(w * t), atol=5e-5 * A * w)


def test_smoother_beats_filter_and_keeps_input_term() -> None:
    rng = np.random.default_rng(7)
    t = np.arange(0, 5000) / FS
    A, w = 0.004, 2 * np.pi * 4.0
    v_true = A * w * np.cos(w * t)
    z = A * np.sin(w * t) + 3e-6 * rng.standard_normal(t.size)
    a = -A * w * w * np.sin(w * t) + 2e-3 * rng.standard_normal(t.size)
    m = kalman_model(FS, (3e-6) ** 2, (2e-3) ** 2)
    res = kalman_velocity(z, a, m)
    err_f = _rel_rms(res.x_filtered[:, 1], v_true)
    err_s = _rel_rms(res.x_smoothed[:, 1], v_true)
    assert err_s < 0.7 * err_f
    # filterpy's rts_smoother recomputes the prior as F x and so drops B u: far worse
    kf = KalmanFilter(dim_x=3, dim_z=1)
    kf.F, kf.Q = m.F, m.Q
    P0 = np.diag([m.R, 0.01**2, 0.01**2])
    u = kalman_inputs(a, m.hold)
    xf, Pf, _, _ = filterpy_filter(z, u, m, np.array([z[0], 0.0, 0.0]), P0, float(np.var(a)))
    assert_allclose(xf, res.x_filtered, rtol=0, atol=1e-12 * np.max(np.abs(xf)))
    xs_fp, *_ = kf.rts_smoother(xf[:, :, None], Pf)
    assert _rel_rms(xs_fp[:, 1, 0], v_true) > 10 * err_s


def _gappy_record(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A displacement and an acceleration with noise, a bias, lost measurement and
    input blocks (also across the checkpoint blocks' edges)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    z = 0.003 * np.sin(2 * np.pi * 2.7 * t) + 3e-6 * rng.standard_normal(n)
    a = -0.003 * (2 * np.pi * 2.7) ** 2 * np.sin(2 * np.pi * 2.7 * t) + 0.01
    a += 2e-3 * rng.standard_normal(n)
    z[400:430] = np.nan  # lost measurement blocks
    z[4090:4100] = np.nan
    a[900:910] = np.nan  # lost input blocks
    a[(n - 1) // 4096 * 4096 - 1] = np.nan  # the last sample of a block
    return z, a


@pytest.mark.parametrize("hold", ["foh", "zoh"])
def test_filter_and_smoother_equal_filterpy_and_the_numpy_smoother(hold: str) -> None:
    """kalman_velocity (the production filter, as reconstruction calls it) against
    filterpy's predict/update loop and a plain NumPy RTS smoother over filterpy's
    covariances: the filtered and smoothed states, the displacement's prior and its
    variance agree to 1e-12 of each state's scale."""
    z, a = _gappy_record(6000, 3)
    m = kalman_model(FS, (3e-6) ** 2, (2e-3) ** 2, 1e-6, hold)
    res = kalman_velocity(z, a, m, 0.01, 0.02)
    x0 = np.array([z[0], 0.0, 0.0])
    P0 = np.diag([m.R, 0.01**2, 0.02**2])
    gap_var = float(np.var(a[np.isfinite(a)]))  # kalman_velocity's default
    xf, Pf, xp, Pp = filterpy_filter(z, kalman_inputs(a, hold), m, x0, P0, gap_var)
    xs, _ = rts_smoother_numpy(xf, Pf, xp, Pp, m.F)
    assert res.x_filtered is not None
    for got, want in (
        (res.x_filtered, xf),
        (res.x_smoothed, xs),
        (res.x_prior_disp_m, xp[:, 0]),
        (res.var_prior_disp_m2, Pp[:, 0, 0]),
    ):
        assert np.all(np.abs(got - want) <= 1e-12 * np.max(np.abs(want), axis=0))


@pytest.mark.parametrize("checkpoint_steps", [1, 7, 4096])
def test_covariance_checkpoints_change_no_bit(checkpoint_steps: int) -> None:
    """The smoother recomputes each block's covariances from the forward pass's
    checkpoints: any block length gives the bits of one block over the whole record,
    with lost measurements and inputs across block edges; the in-place smoother (the
    filtered velocity written out to a single-precision column, as the kinematics hold
    it) gives the same numbers."""
    z, a = _gappy_record(9001, 11)
    for hold in ("foh", "zoh"):
        m = kalman_model(FS, (3e-6) ** 2, (2e-3) ** 2, 1e-6, hold)
        u = kalman_inputs(a, hold)
        x0 = np.array([z[0], 0.0, 0.0])
        P0 = np.diag([m.R, 1e-4, 1e-4])
        gap_var = float(np.nanvar(a))
        whole = filter_and_smooth(z, u, m, x0, P0, gap_var, checkpoint_steps=z.size)
        assert whole.x_filtered is not None
        blocks = filter_and_smooth(z, u, m, x0, P0, gap_var, checkpoint_steps=checkpoint_steps)
        for name in ("x_filtered", "x_smoothed", "x_prior_disp_m", "var_prior_disp_m2"):
            assert np.array_equal(getattr(blocks, name), getattr(whole, name)), name
        out = np.zeros((z.size, 2), np.float32)
        inplace = filter_and_smooth(z, u, m, x0, P0, gap_var, checkpoint_steps=checkpoint_steps,
                                    filtered_velocity_out=out[:, 1])  # fmt: skip
        assert inplace.x_filtered is None
        assert np.array_equal(inplace.x_smoothed, whole.x_smoothed)
        assert np.array_equal(out[:, 1], whole.x_filtered[:, 1].astype(np.float32))
        assert np.array_equal(inplace.x_prior_disp_m, whole.x_prior_disp_m)


def test_kalman_rejects_bad_shapes() -> None:
    m = kalman_model(FS, 1e-11, 1e-6)
    with pytest.raises(ValueError, match="equal length"):
        kalman_velocity(np.zeros(10), np.zeros(11), m)
    with pytest.raises(ValueError, match="meas_var_m2"):
        kalman_model(FS, 0.0, 1e-6)
    with pytest.raises(ValueError, match=r"u must have shape \(10, 2\)"):
        filter_and_smooth(np.zeros(10), np.zeros((10, 1)), m, np.zeros(3), np.eye(3))
    with pytest.raises(ValueError, match="checkpoint_steps"):
        filter_and_smooth(np.zeros(10), np.zeros((10, 2)), m, np.zeros(3), np.eye(3), 0.0, 0)


# ------------------------------------------------------------------------ drift


def test_linear_drift_removed_only_with_quiet_tail() -> None:
    rng = np.random.default_rng(5)
    t = np.arange(-1000, 12000) / FS
    burst = np.where(
        (t > 1) & (t < 6), 0.01 * np.sin(2 * np.pi * 2.5 * t) * np.sin(np.pi * (t - 1) / 5), 0
    )
    drift = 2e-5 * (t + 1.0)
    x = burst + drift + 3e-6 * rng.standard_normal(t.size)
    quiet = t < 0
    tail = t > 11
    y, info = remove_linear_drift(x, t, quiet, tail)
    assert info["applied"]
    assert_allclose(info["slope_m_per_s"], 2e-5, rtol=0.02)
    assert_allclose(y, burst, atol=2e-5)
    # still ringing at the end: nothing is touched
    x2 = x + 1e-3 * np.sin(2 * np.pi * 2.5 * t) * (t > 6)
    y2, info2 = remove_linear_drift(x2, t, quiet, tail)
    assert not info2["applied"]
    assert "not quiet" in info2["reason"]
    assert np.array_equal(y2, x2)


# ---------------------------------------------------------- reconstruct vs truth


def test_velocity_accuracy_against_truth(synthetic: tuple) -> None:
    _, truth, kin = synthetic
    sel = kin.t_s >= 0.0
    est = kin.velocity_estimates_m_s
    assert set(est) == set(VELOCITY_METHODS)
    assert np.array_equal(kin.rel_vel_m_s, est["kalman_smoothed"])
    for i in range(3):
        v = truth[f"floor{i + 1}_rel_vel_m_s"].to_numpy()[sel]
        err = {m: _rel_rms(e[sel, i], v) for m, e in est.items()}
        assert err["kalman_smoothed"] < 0.02, err
        assert err["kalman_smoothed"] * 3 < err["chain_causal"], err
        assert err["kalman_smoothed"] < err["chain_zero_phase"], err
        assert err["kalman_smoothed"] < err["kalman_filtered"], err


def test_displacement_acceleration_force_against_truth(synthetic: tuple) -> None:
    _, truth, kin = synthetic
    for i in range(3):
        d = truth[f"floor{i + 1}_rel_disp_m"].to_numpy()
        a = truth[f"floor{i + 1}_abs_acc_m_s2"].to_numpy()
        assert_allclose(np.max(np.abs(kin.rel_disp_m[:, i])), np.max(np.abs(d)), rtol=0.01)
        assert_allclose(np.max(np.abs(kin.abs_acc_m_s2[:, i])), np.max(np.abs(a)), rtol=0.01)
        assert _rel_rms(kin.abs_acc_m_s2[:, i], a) < 0.01
    f = truth["control_force_N"].to_numpy()
    assert_allclose(np.max(np.abs(kin.control_force_N)), np.max(np.abs(f)), rtol=0.01)
    assert _rel_rms(kin.control_force_N, f) < 0.02
    assert _rel_rms(kin.base_acc_m_s2, truth["base_acc_m_s2"].to_numpy()) < 0.01


def test_steps_record_processing(synthetic: tuple) -> None:
    _, _, kin = synthetic
    steps = {s.name: s.params for s in kin.steps}
    for name in (
        "quiet_window",
        "offsets",
        "anti_alias_compensation",
        "relative_displacement",
        "velocity_chain",
        "velocity_kalman",
        "velocity_analog",
        "acceleration_consistency",
        "control_force",
    ):
        assert name in steps
    assert len(steps["anti_alias_compensation"]["channels"]) >= 8
    for ch in steps["acceleration_consistency"]["channels"].values():
        assert abs(ch["gain"] - 1.0) < 0.01
    # noise from quiet data, never below the quantisation floor
    for fl in steps["velocity_kalman"]["floors"]:
        assert fl["meas_var_m2"] >= fl["quantisation_floor_meas_var_m2"]
        assert 1e-12 < fl["meas_var_m2"] < 1e-10  # ~3 um rms per transducer


def test_nan_gaps_are_bridged() -> None:
    trial, truth = make_trial_and_truth(SyntheticSpec(seed=4, nan_gaps=GAPS))
    kin = reconstruct(trial)
    assert np.isfinite(kin.rel_vel_m_s).all()
    gap2 = (kin.t_s >= 3.0) & (kin.t_s < 3.3)
    assert np.isnan(kin.rel_disp_m[gap2, 1]).all()
    assert np.isfinite(kin.rel_disp_m[gap2, 0]).all()
    sel = kin.t_s >= 0.0
    for i in range(3):
        v = truth[f"floor{i + 1}_rel_vel_m_s"].to_numpy()
        rms = np.sqrt(np.mean(v[sel] ** 2))
        assert _rel_rms(kin.rel_vel_m_s[sel, i], v[sel]) < 0.02
        for _, t0, t1 in GAPS:
            g = (kin.t_s >= t0) & (kin.t_s < t1)
            assert np.sqrt(np.mean((kin.rel_vel_m_s[g, i] - v[g]) ** 2)) < 0.05 * rms
    kal = next(s for s in kin.steps if s.name == "velocity_kalman").params["floors"]
    assert kal[1]["n_missing_measurements"] == 300 + 200  # floor2_disp and base_disp gaps
    assert kal[0]["n_missing_inputs"] == 200 + 50  # floor1_acc and base_acc gaps


# --------------------------------------------------------------- control force


def test_control_force_formula_on_crafted_tensions(synthetic: tuple) -> None:
    trial = synthetic[0]
    t = trial.t_s
    s = np.where(t > 0, np.sin(2 * np.pi * 1.7 * t), 0.0)
    T1 = 4000.0 + 300.0 * s
    T2 = 6000.0 - 250.0 * s**2
    crafted = with_daq(trial, {"tendon1_force": T1, "tendon2_force": T2})
    kin = reconstruct(crafted, ReconstructConfig(compensate_anti_alias=False))
    c = np.cos(np.deg2rad(36.0))
    # directions +1 (tendon 1), -1 (tendon 2); of the tensions as the trial holds them
    # (single precision: 2^-24 of 6 kN is 3.6e-4 N), to the force's own rounding
    h1, h2 = (crafted.daq[f"tendon{j}_force"].astype(float) for j in (1, 2))
    assert_allclose(kin.control_force_N, c * ((h1 - 4000.0) - (h2 - 6000.0)), rtol=2.0**-24,
                    atol=1e-12)  # fmt: skip
    assert_allclose(kin.control_force_N, c * (300.0 * s + 250.0 * s**2), atol=2 * 2.0**-24 * 6e3)
    assert_allclose(
        control_force_from_tensions(
            np.column_stack([T1, T2]), np.array([1.0, -1.0]), 36.0, np.array([4000.0, 6000.0])
        ),
        c * (300.0 * s + 250.0 * s**2),
        atol=1e-9,
    )


def test_no_load_cells_gives_zero_force(synthetic: tuple) -> None:
    trial = with_daq(synthetic[0], {"tendon1_force": None, "tendon2_force": None})
    kin = reconstruct(trial)
    assert np.array_equal(kin.control_force_N, np.zeros(trial.t_s.size))
    step = next(s for s in kin.steps if s.name == "control_force")
    assert "no load cells" in step.params["note"]


def test_load_cell_without_direction_is_an_error(synthetic: tuple) -> None:
    trial = synthetic[0]
    info = dataclasses.replace(trial.info("tendon2_force"), direction=None)
    bad = with_daq(trial, {"tendon2_force": trial.daq["tendon2_force"]}, {"tendon2_force": info})
    with pytest.raises(ValueError, match=r"tendon2_force.*direction"):
        reconstruct(bad)


# ------------------------------------------------------------------- bad input


def test_missing_channel_is_an_error(synthetic: tuple) -> None:
    trial = with_daq(synthetic[0], {"floor2_acc": None})
    with pytest.raises(ValueError, match="'floor2_acc' is missing"):
        reconstruct(trial)


def test_too_little_quiet_data_is_an_error(synthetic: tuple) -> None:
    trial = synthetic[0]
    keep = trial.t_s > -0.05
    short = dataclasses.replace(
        trial, t_s=trial.t_s[keep], daq={k: v[keep] for k, v in trial.daq.items()}
    )
    with pytest.raises(ValueError, match="quiet samples"):
        reconstruct(short)


def test_missing_analog_velocity_is_skipped(synthetic: tuple) -> None:
    trial = with_daq(synthetic[0], {"floor3_vel": None})
    kin = reconstruct(trial)
    assert "analog" not in kin.velocity_estimates_m_s
    assert "floor1_rel_vel_analog_m_s" not in kinematics_columns(kin)


# ------------------------------------------------------------------- the table


def test_kinematics_table_columns(synthetic: tuple) -> None:
    _, _, kin = synthetic
    cols = kinematics_columns(kin)
    required = ["t_s"]
    for i in (1, 2, 3):
        required += [f"floor{i}_rel_disp_m", f"floor{i}_rel_vel_m_s", f"floor{i}_abs_acc_m_s2"]
    required.append("control_force_N")
    assert list(cols)[: len(required)] == required
    for m in VELOCITY_METHODS:
        for i in (1, 2, 3):
            assert_allclose(
                cols[f"floor{i}_rel_vel_{m}_m_s"], kin.velocity_estimates_m_s[m][:, i - 1]
            )
    assert "base_acc_m_s2" in cols
    assert "actuator_disp_m" in cols
    assert {len(c) for c in cols.values()} == {kin.t_s.size}
    assert_allclose(cols["floor2_rel_vel_m_s"], kin.rel_vel_m_s[:, 1])


def test_quantisation_step_takes_the_channels_adc_bits() -> None:
    """A channel that states ``adc_bits`` is quantised at its own resolution."""
    import dataclasses

    from pipeline.reconstruct.channels import quantisation_step

    trial, _ = make_trial_and_truth(SyntheticSpec(duration_s=2.0))
    topic = "/daq/floor1_acc"
    ch = trial.channels[topic]
    info = ch.info
    lsb16 = 2.0 * info.range_v * abs(info.sensitivity) * 9.80665 / 2**16
    assert info.unit == "g"
    assert quantisation_step(trial, "floor1_acc", 16) == pytest.approx(lsb16, rel=1e-12)
    stated = dataclasses.replace(info, extra={**info.extra, "adc_bits": "12"})
    channels = {**trial.channels, topic: dataclasses.replace(ch, info=stated)}
    trial12 = dataclasses.replace(trial, channels=channels)
    assert quantisation_step(trial12, "floor1_acc", 16) == pytest.approx(16 * lsb16, rel=1e-12)
