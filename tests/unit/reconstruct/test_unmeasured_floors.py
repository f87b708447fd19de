"""Floors without a displacement transducer (pipeline.reconstruct.unmeasured_floors).

A synthetic three-story trial (tests/builders/trials.py: an independent ``lsim`` of
the shear building, the tendons braces on floor 1, sensors with noise, offsets,
anti-alias filters and a 16-bit ADC) loses ``floor2_disp``; reconstruction leaves
floor 2 to the model, and the model-based filter on the true model must recover its
velocity and displacement against the simulation's truth. The steady-state gain is
checked against python-control's ``dlqe`` (an independent Riccati solver).
"""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

from pipeline.data import ActuatorModel, IdentifiedModel, Trial
from pipeline.reconstruct import reconstruct
from pipeline.reconstruct.unmeasured_floors import (
    MODEL_VELOCITY_METHOD,
    _frame_filter_model,
    _steady_gain,
    estimate_unmeasured_floors,
)
from tests.builders.trials import SyntheticSpec, make_trial_and_truth, shear_building

SPEC = SyntheticSpec(seed=5, acc_bias_drift_g=0.0)


def _without(trial: Trial, *names: str) -> Trial:
    daq = {k: v for k, v in trial.daq.items() if k not in names}
    channels = {k: v for k, v in trial.channels.items() if k.split("/")[-1] not in names}
    return dataclasses.replace(trial, daq=daq, channels=channels)


def _true_model(spec: SyntheticSpec) -> IdentifiedModel:
    """The synthetic rig as an identified model: the frame is the tested structure
    less the tendons' k_h on story 1 (the load cells carry the tendon force)."""
    M, C, _ = shear_building(spec.masses_kg, spec.story_stiffness_N_per_m, spec.damping_ratio)
    c = np.cos(np.deg2rad(spec.tendon_angle_deg))
    kh = spec.n_tendons * spec.tendon_stiffness_N_per_m * c * c
    k = np.array(spec.story_stiffness_N_per_m, float)
    k[0] -= kh
    n = k.size
    return IdentifiedModel(
        masses_kg=np.diag(M).copy(),
        story_stiffness_N_per_m=k,
        tendon_horizontal_stiffness_N_per_m=float(kh),
        damping_C=C,
        frequencies_hz=np.ones(n),
        damping_ratios=np.full(n, spec.damping_ratio),
        mode_shapes=np.eye(n),
        actuator=ActuatorModel(bandwidth_hz=60.0, delay_s=0.002),
    )


def _rel_rms_pct(est: np.ndarray, true: np.ndarray) -> float:
    return float(np.sqrt(np.mean((est - true) ** 2)) / np.sqrt(np.mean(true**2)) * 100.0)


@pytest.fixture(scope="module")
def case():
    trial, truth = make_trial_and_truth(SPEC)
    trial = _without(trial, "floor2_disp")
    kin = reconstruct(trial)
    return trial, truth, kin


def test_reconstruction_leaves_the_floor_to_the_model(case) -> None:
    _, _, kin = case
    assert kin.floors_without_displacement == (2,)
    assert kin.needs_model_estimate
    assert np.all(np.isnan(kin.rel_vel_m_s[:, 1])) and np.all(np.isnan(kin.rel_disp_m[:, 1]))
    assert np.all(np.isfinite(kin.rel_vel_m_s[:, [0, 2]]))
    assert np.all(np.isnan(kin.displacement_estimates_m["difference"][:, 1]))
    kalman = next(s for s in kin.steps if s.name == "velocity_kalman")
    assert kalman.params["floors"][1] == {"floor": 2, "skipped": "no displacement transducer"}


def test_floor_without_transducer_against_truth(case) -> None:
    trial, truth, kin = case
    est = estimate_unmeasured_floors(trial, kin, _true_model(SPEC))
    assert est.model_estimated_floors == (2,) and not est.needs_model_estimate
    after = kin.t_s >= 0.0
    v_err = _rel_rms_pct(est.rel_vel_m_s[after, 1], truth["floor2_rel_vel_m_s"].to_numpy()[after])
    d_err = _rel_rms_pct(est.rel_disp_m[after, 1], truth["floor2_rel_disp_m"].to_numpy()[after])
    # the target on a floor with only an accelerometer is 5 %
    assert v_err < 1.0, v_err
    assert d_err < 1.0, d_err
    # the floors with a transducer keep their own filter's estimate
    np.testing.assert_array_equal(est.rel_vel_m_s[:, [0, 2]], kin.rel_vel_m_s[:, [0, 2]])
    # the model-based estimate of every floor is kept, and agrees on the measured ones
    mv = est.velocity_estimates_m_s[MODEL_VELOCITY_METHOD]
    for i in (0, 2):
        true_v = truth[f"floor{i + 1}_rel_vel_m_s"].to_numpy()[after]
        assert _rel_rms_pct(mv[after, i], true_v) < 2.0
    flag = next(f for f in est.flags if f.kind == "model_estimate")
    assert flag.topic == "/daq/floor2_disp" and "no displacement transducer" in flag.detail
    step = next(s for s in est.steps if s.name == "model_based_estimate")
    assert step.params["floors"] == [2] and step.params["q_m2_s3"] > 0


def test_no_transducer_on_two_floors(case) -> None:
    trial0, truth = make_trial_and_truth(SPEC)
    trial = _without(trial0, "floor1_disp", "floor3_disp")
    kin = reconstruct(trial)
    est = estimate_unmeasured_floors(trial, kin, _true_model(SPEC))
    after = kin.t_s >= 0.0
    assert est.model_estimated_floors == (1, 3)
    for i in (0, 2):
        true_v = truth[f"floor{i + 1}_rel_vel_m_s"].to_numpy()[after]
        assert _rel_rms_pct(est.rel_vel_m_s[after, i], true_v) < 2.0


def test_every_floor_measured_is_unchanged() -> None:
    trial, _ = make_trial_and_truth(SyntheticSpec(seed=6, duration_s=4.0, excitation_s=3.0))
    kin = reconstruct(trial)
    assert kin.floors_without_displacement == ()
    assert estimate_unmeasured_floors(trial, kin, _true_model(SPEC)) is kin


def test_steady_state_gain_matches_python_control(case) -> None:
    trial, _, kin = case
    t = kin.t_s
    fs = 1.0 / float(np.median(np.diff(t)))
    from pipeline.config import ReconstructConfig

    dm = _frame_filter_model(trial, kin, _true_model(SPEC), [0, 2], fs, ReconstructConfig())
    q = 3e-7
    P, K, S = _steady_gain(dm, q)
    Q = q * dm.Qunit + 1e-30 * np.eye(dm.Phi.shape[0])
    # dlqe: x[k+1] = A x + G w, y = C x + v; returns the predictor gain A P C^T S^-1
    # and the steady state's prior covariance P
    L, P_ref, _ = control.dlqe(dm.Phi, np.eye(dm.Phi.shape[0]), dm.H, Q, np.diag(dm.R))
    np.testing.assert_allclose(P, P_ref, rtol=1e-6, atol=1e-12 * np.abs(P_ref).max())
    np.testing.assert_allclose(dm.Phi @ K, L, rtol=1e-6, atol=1e-9 * np.abs(L).max())
    np.testing.assert_allclose(S, dm.H @ P_ref @ dm.H.T + np.diag(dm.R), rtol=1e-9)


def test_model_of_other_size_is_an_error(case) -> None:
    trial, _, kin = case
    two = dataclasses.replace(
        _true_model(SPEC),
        masses_kg=np.array([981.0, 981.0]),
        story_stiffness_N_per_m=np.array([1e6, 1e6]),
        damping_C=np.eye(2),
    )
    with pytest.raises(ValueError, match="3 stories, the identified model 2"):
        estimate_unmeasured_floors(trial, kin, two)


def test_compiled_filter_and_in_place_smoother_match_plain_numpy(case) -> None:
    """The compiled steady-state filter and the in-place smoother (priors recomputed,
    not stored) against a plain NumPy Kalman filter and RTS smoother with the same
    gains and stored priors, on the first 3000 samples with a gap in the data."""
    from pipeline.config import ReconstructConfig
    from pipeline.reconstruct.unmeasured_floors import _inputs, _run_filter, _smoother_kernel

    trial, _, kin = case
    fs = 1.0 / float(np.median(np.diff(kin.t_s)))
    dm = _frame_filter_model(trial, kin, _true_model(SPEC), [0, 2], fs, ReconstructConfig())
    N = 3000
    diff = kin.displacement_estimates_m["difference"]
    y = np.ascontiguousarray(np.column_stack([diff[:, [0, 2]], kin.abs_acc_m_s2])[:N])
    y[1200:1260, 0] = np.nan  # a gap: prediction only
    w = np.ascontiguousarray(_inputs(kin)[0][:N])
    P, K, S = _steady_gain(dm, 2e-7)
    xf, e = _run_filter(dm, K, y, w, innovations=True)
    # plain NumPy
    n = dm.Phi.shape[0]
    x = np.zeros(n)
    ref_f, ref_p, ref_e = np.empty((N, n)), np.empty((N, n)), np.full(y.shape, np.nan)
    for k in range(N):
        ref_p[k] = x
        if np.all(np.isfinite(y[k])):
            ref_e[k] = y[k] - dm.H @ x - dm.D @ w[k]
            x = x + K @ ref_e[k]
        ref_f[k] = x
        if k + 1 < N:
            x = dm.Phi @ x + dm.G0 @ w[k] + dm.G1 @ w[k + 1]
    np.testing.assert_allclose(xf, ref_f, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(e, ref_e, rtol=1e-9, atol=1e-12)
    Cs = (P - K @ S @ K.T) @ dm.Phi.T @ np.linalg.inv(P)
    ref_s = ref_f.copy()
    for k in range(N - 2, -1, -1):
        ref_s[k] = ref_f[k] + Cs @ (ref_s[k + 1] - ref_p[k + 1])
    xs = xf.copy()
    _smoother_kernel(dm.Phi, dm.G0, dm.G1, np.ascontiguousarray(Cs), w, xs)
    np.testing.assert_allclose(xs, ref_s, rtol=1e-7, atol=1e-13)
