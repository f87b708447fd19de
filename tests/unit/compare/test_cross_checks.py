"""The cross-checks that feed Table 1's marks, each against an answer known by
construction: sensor consistency and Kalman innovations (reconstruct), identification
fit quality (identify.quality), experiment against re-simulation (resimulate)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pipeline.data import ProcessingStep, SimulationResult
from pipeline.identify.quality import MAX_DELAY_STDERR_S, MAX_REDUCED_CHI2, fit_flags
from pipeline.reconstruct import reconstruct
from pipeline.reconstruct.checks import INNOVATION_MAX_NIS
from pipeline.reconstruct.kalman import KalmanResult, innovation_stats
from pipeline.resimulate import MAX_PEAK_DIFF_PCT, resim_flags
from tests.builders.results import DEFAULT_SPECS, make_kinematics, make_model
from tests.builders.trials import SyntheticSpec, make_trial_and_truth, with_daq

SPEC = SyntheticSpec(duration_s=6.0, excitation_s=4.0)


@pytest.fixture(scope="module")
def trial():
    return make_trial_and_truth(SPEC)[0]


def _innovation(kin, floor: int) -> dict:
    step = next(s for s in kin.steps if s.name == "velocity_kalman")
    return step.params["floors"][floor - 1]["innovation"]


def test_consistent_trial_raises_no_flag(trial) -> None:
    kin = reconstruct(trial)
    assert kin.flags == ()
    for floor in (1, 2, 3):
        st = _innovation(kin, floor)
        assert 0.5 < st["mean_nis"] < 2.0  # the model describes the data
        assert st["max_window_nis"] < INNOVATION_MAX_NIS


def test_miscalibrated_accelerometer_flags_its_floor(trial) -> None:
    """floor2_acc reading 1.3 times too much: its gain against the displacement's
    second derivative is 1.3, and the floor's filter sees it in its innovations."""
    bad = with_daq(trial, {"floor2_acc": 1.3 * trial.daq["floor2_acc"]})
    kin = reconstruct(bad)
    by_kind = {(f.kind, f.topic): f for f in kin.flags}
    assert set(by_kind) == {
        ("sensor_consistency", "/daq/floor2_acc"),
        ("kalman_innovation", "/daq/floor2_disp"),
    }
    cons = by_kind[("sensor_consistency", "/daq/floor2_acc")]
    values = dict(cons.values)
    assert_allclose(values["gain"], 1.3, rtol=0.002)
    assert values["tolerance"] == 0.01
    assert "gain 1.30" in cons.detail and "/daq/floor2_disp" in cons.detail
    assert cons.t_start_s is not None and 0.0 <= cons.t_start_s < cons.t_end_s <= 6.0
    inn = by_kind[("kalman_innovation", "/daq/floor2_disp")]
    assert dict(inn.values)["max_window_nis"] > INNOVATION_MAX_NIS
    assert dict(inn.values)["threshold"] == INNOVATION_MAX_NIS


def test_innovation_stats_analytic() -> None:
    """Priors 0 with no variance and R = 1: NIS = z^2. A block of z = 3 over samples
    400-599 (of 1000 at 1 kHz): windows of 0.1 s average 9 inside; a window's mean is
    above 5 when more than 5/9 of it overlaps the block."""
    n = 1000
    t = np.arange(n) / 1000.0
    z = np.zeros(n)
    z[400:600] = 3.0
    zeros = np.zeros((n, 3))
    res = KalmanResult(zeros, zeros, np.zeros(n), np.zeros(n))
    st = innovation_stats(z, res, 1.0, t, np.ones(n, bool), 0.1, 5.0)
    assert_allclose(st.mean_nis, 9.0 * 200 / 999)
    assert_allclose(st.max_window_nis, 9.0)
    assert 0.45 <= st.t_max_s <= 0.55
    # centres 406..594 exceed 5 (overlap >= 56 of 100), then half a window each side
    assert_allclose([st.t_start_s, st.t_end_s], [0.406 - 0.05, 0.594 + 0.05], atol=1.5e-3)


def _model_with(step: ProcessingStep, **stderr):
    m = make_model()
    return replace(m, steps=(step,), stderr={**m.stderr, **stderr})


def test_fit_flags() -> None:
    good = ProcessingStep("identify_structure", {"reduced_chi2": 1.1, "success": True})
    assert fit_flags(_model_with(good)) == ()
    bad = ProcessingStep("identify_structure", {"reduced_chi2": 7.5, "success": False})
    m = _model_with(bad, frequencies_hz=np.array([0.01, 0.2, 0.03]))
    flags = fit_flags(m)
    assert [f.topic for f in flags] == ["/model/structure"] * 3
    assert dict(flags[0].values)["reduced_chi2"] == 7.5
    assert f"limit {MAX_REDUCED_CHI2:g}" in flags[0].detail
    assert "did not converge" in flags[1].detail
    # natural frequency 2: 0.2 / 8.9 relative standard error, above 1 %
    assert "natural frequency 2" in flags[2].detail
    assert_allclose(dict(flags[2].values)["rel_stderr"], 0.2 / 8.9)


def test_actuator_fit_flags_judge_the_delay_absolutely() -> None:
    """The delay by its standard error in seconds (0.12 ms on a 1.8 ms delay is fine,
    0.3 ms is not); servo order 2's above-band valve and oil column are not flagged,
    however loosely resolved; gain and bandwidth by their relative error (5 %)."""
    act = ProcessingStep("identify_actuator", {"reduced_chi2": 1.2, "success": True})
    base = make_model()
    order2 = replace(
        base.actuator, servo_order=2, delay_s=1.8e-3, delay_s_stderr=0.12e-3,
        valve_natural_hz=170.0, valve_natural_hz_stderr=30.0, valve_damping_ratio=0.7,
        valve_damping_ratio_stderr=0.2, oil_column_hz=180.0, oil_column_hz_stderr=20.0,
        oil_column_damping_ratio=0.25, oil_column_damping_ratio_stderr=0.1,
        gain_stderr=0.001, bandwidth_hz_stderr=0.5,
    )  # fmt: skip
    m = replace(base, steps=(act,), actuator=order2)
    assert fit_flags(m) == ()
    loose = replace(m, actuator=replace(order2, delay_s_stderr=0.3e-3))
    (flag,) = fit_flags(loose)
    assert flag.topic == "/model/actuator" and "delay" in flag.detail
    assert dict(flag.values) == {"stderr_s": 0.3e-3, "limit": MAX_DELAY_STDERR_S}
    wide = replace(m, actuator=replace(order2, bandwidth_hz_stderr=0.06 * order2.bandwidth_hz))
    (flag,) = fit_flags(wide)
    assert_allclose(dict(flag.values)["rel_stderr"], 0.06)


def _sim_of(kin, factor: float) -> SimulationResult:
    keep = kin.t_s >= 0
    return SimulationResult(
        t_s=kin.t_s[keep],
        rel_disp_m=factor * kin.rel_disp_m[keep],
        rel_vel_m_s=kin.rel_vel_m_s[keep],
        abs_acc_m_s2=factor * kin.abs_acc_m_s2[keep],
        control_force_N=factor * kin.control_force_N[keep],
    )


def test_resim_flags() -> None:
    kin = make_kinematics(DEFAULT_SPECS[2])
    assert resim_flags(kin, _sim_of(kin, 1.05)) == ()
    flags = resim_flags(kin, _sim_of(kin, 1.2))  # 20 % above: peaks; J_rms 0.2 is not
    topics = [f.topic for f in flags]
    assert topics == [
        "/sim/floor1/rel_disp_cm",
        "/sim/floor1/abs_acc_g",
        "/sim/floor2/rel_disp_cm",
        "/sim/floor2/abs_acc_g",
        "/sim/floor3/rel_disp_cm",
        "/sim/floor3/abs_acc_g",
        "/sim/control_force_kN",
    ]
    for f in flags:
        v = dict(f.values)
        assert_allclose(v["peak_diff_pct"], 20.0, rtol=1e-9)
        assert_allclose(v["j_rms"], 0.2, rtol=1e-9)
        assert f"+20.0 %, allowed +-{MAX_PEAK_DIFF_PCT:g} %" in f.detail
    flags = resim_flags(kin, _sim_of(kin, 1.3))  # J_rms 0.3 of the displacements too
    assert "J_rms 0.300 (allowed 0.25)" in flags[0].detail
    assert "J_rms" not in flags[1].detail  # accelerations: peaks only
