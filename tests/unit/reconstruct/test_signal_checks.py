"""The signal checks of issue 20 against answers known by construction: the transfer
gain of a signal and its scaled second derivative, the anti-alias filter's bound on a
second difference (reached by the worst-case input, simulated by scipy's ``lsim``), a
spike repaired, a mains line's amplitude, the notch, a zero's drift."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

from pipeline.config import ReconstructConfig
from pipeline.reconstruct import reconstruct
from pipeline.reconstruct.signal_checks import (
    DRIFT_MAX_DISP_M,
    DRIFT_TAIL_S,
    MAINS_MAX_RATIO,
    band_gain,
    glitch_repair,
    mains_lines,
    median_filter5,
    notch_lines,
    second_difference_gain,
    welch_cross,
    welch_power,
    welch_segment_spectra,
)
from tests.builders.trials import SyntheticSpec, make_trial_and_truth, with_daq

FS = 1000.0
RNG = np.random.default_rng(20)


def _motion(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``t``, a displacement of three modes and its exact second derivative."""
    t = np.arange(n) / FS
    f = np.array([2.6, 7.7, 9.9])
    a = np.array([1e-2, 2e-3, 1e-3])
    ph = np.array([0.3, 1.1, 2.0])
    x = (a * np.sin(2 * np.pi * f * t[:, None] + ph)).sum(axis=1)
    d2 = (-a * (2 * np.pi * f) ** 2 * np.sin(2 * np.pi * f * t[:, None] + ph)).sum(axis=1)
    return t, x, d2


@pytest.mark.parametrize(
    ("n", "nperseg"), [(30_000, 1000), (12_345, 4000), (9_999, 999), (4_000, 1002)]
)
def test_welch_spectra_are_scipys_welch_and_csd(n: int, nperseg: int) -> None:
    """The batched segment spectra give scipy's linear-detrend Welch PSDs and CSD (odd
    and even segment lengths, a record that does not end on a segment): scipy's
    arithmetic, so equal to rounding (bit for bit under the lock)."""
    rng = np.random.default_rng(7)
    t = np.arange(n) / FS
    rows = np.stack(
        [
            0.3 * t + np.sin(2 * np.pi * 50.0 * t) + rng.standard_normal(n),
            -0.1 * t + 0.5 * np.sin(2 * np.pi * 50.0 * t + 0.4) + rng.standard_normal(n),
        ]
    )
    f, (sx, sy) = welch_segment_spectra(list(rows), FS, nperseg)
    f_ref, pxx = scipy.signal.welch(rows[0], FS, nperseg=nperseg, detrend="linear")
    _, pyy = scipy.signal.welch(rows[1], FS, nperseg=nperseg, detrend="linear")
    _, pxy = scipy.signal.csd(rows[0], rows[1], FS, nperseg=nperseg, detrend="linear")
    assert_allclose(f, f_ref, rtol=0, atol=0)
    assert_allclose(welch_power(sx, nperseg), pxx, rtol=1e-12)
    assert_allclose(welch_power(sy, nperseg), pyy, rtol=1e-12)
    assert_allclose(welch_cross(sx, sy, nperseg), pxy, rtol=1e-12, atol=1e-12 * np.abs(pxy).max())


def test_band_gain_of_a_scaled_second_derivative() -> None:
    t, x, d2 = _motion(40_000)
    y = 1.03 * d2 + 1e-3 * RNG.standard_normal(t.size)
    g = band_gain(x + 5e-6 * RNG.standard_normal(t.size), y, FS, (0.5, 20.0), t >= 0, 2)
    assert_allclose(g.gain, 1.03, rtol=1e-3)
    assert g.n_bins >= 3 and 0.5 <= g.f_lo_hz <= g.f_hi_hz <= 20.0
    same = band_gain(y, 0.97 * y, FS, (0.5, 20.0), t >= 0)
    assert_allclose(same.gain, 0.97, rtol=1e-9)


def test_band_gain_leaves_missing_samples_out_of_both_signals() -> None:
    """A gap (0.5 s of NaN: a clipped or lost stretch) in either signal keeps the gain
    of the samples both have; the gap interpolated instead reads as a gain error."""
    t, x, d2 = _motion(40_000)
    y = 1.03 * d2
    gap = (t >= 3.0) & (t < 3.5)
    y_gap = np.where(gap, np.nan, y)
    x_gap = np.where(gap, np.nan, x)
    assert_allclose(band_gain(x, y_gap, FS, (0.5, 20.0), t >= 0, 2).gain, 1.03, rtol=1e-3)
    assert_allclose(band_gain(x_gap, y, FS, (0.5, 20.0), t >= 0, 2).gain, 1.03, rtol=1e-3)
    assert_allclose(band_gain(d2, y_gap, FS, (0.5, 20.0), t >= 0).gain, 1.03, rtol=1e-9)
    filled = np.interp(t, t[~gap], y[~gap])  # what the check saw before
    assert abs(band_gain(x, filled, FS, (0.5, 20.0), t >= 0, 2).gain / 1.03 - 1.0) > 5e-3


def test_second_difference_bound_is_reached_by_the_worst_input() -> None:
    """The input +-1 with the signs of the kernel ``h(s + dt) - 2 h(s) + h(s - dt)``,
    run backwards from the instant T, drives the filter's output second difference at
    T (scipy's ``lsim``) to the bound."""
    fc, order, dt = 100.0, 4, 1.0 / FS
    gain = second_difference_gain(fc, order, dt)
    b, a = scipy.signal.butter(order, 2 * np.pi * fc, analog=True)
    k = 64
    step = dt / k
    t = np.arange(0.0, 0.4, step)
    _, h = scipy.signal.impulse((b, a), T=t)
    g = np.zeros(h.size + 2 * k)  # g[m]: tau = (m - k) step, from -dt on
    g[: h.size] += h
    g[k : k + h.size] -= 2 * h
    g[2 * k :] += h
    n_t = h.size  # T = t[n_t]; the input on [0, T + dt]
    u = np.sign(g[n_t + k - np.arange(n_t + k + 1)])
    tt = np.arange(n_t + k + 1) * step
    _, y, _ = scipy.signal.lsim((b, a), u, tt)
    reached = y[n_t + k] - 2 * y[n_t] + y[n_t - k]
    assert_allclose(abs(reached), gain, rtol=0.02)
    assert 0.3 < gain < 2.0


def test_spike_is_flagged_and_repaired_clean_record_is_not() -> None:
    t, x, _ = _motion(20_000)
    ramp = np.clip((t - 2.0) / 1.0, 0.0, 1.0)  # at rest, then the motion fades in
    x = x * (0.5 - 0.5 * np.cos(np.pi * ramp)) + 5e-6 * RNG.standard_normal(t.size)
    quiet = t < 2.0
    clean = glitch_repair(x, quiet, FS, 100.0, 4)
    assert clean.repaired.size == 0 and clean.max_ratio < 1.0
    bad = x.copy()
    bad[12_345] += 0.05
    r = glitch_repair(bad, quiet, FS, 100.0, 4)
    assert r.repaired.tolist() == [12_345] and r.max_ratio > 1.0
    assert_allclose(r.x[12_345], 0.5 * (x[12_344] + x[12_346]), atol=1e-12)
    assert np.array_equal(np.delete(r.x, 12_345), np.delete(x, 12_345))


def test_mains_line_amplitude_and_notch() -> None:
    t = np.arange(30_000) / FS
    noise = 1e-3 * RNG.standard_normal(t.size)
    lines = {ln.f_hz: ln for ln in mains_lines(noise, FS)}
    assert set(lines) == {50.0, 100.0, 150.0, 60.0, 120.0, 180.0}
    assert max(ln.ratio for ln in lines.values()) < 3.0
    hum = noise + 0.02 * np.sin(2 * np.pi * 50.0 * t)
    line = {ln.f_hz: ln for ln in mains_lines(hum, FS)}[50.0]
    assert_allclose(line.amplitude_rms_si, 0.02 / np.sqrt(2), rtol=0.03)
    assert line.ratio > 1e3 * MAINS_MAX_RATIO
    notched = notch_lines(hum, FS, [line])
    after = {ln.f_hz: ln for ln in mains_lines(notched, FS)}[50.0]
    assert after.ratio < MAINS_MAX_RATIO


SPEC = SyntheticSpec(duration_s=6.0, excitation_s=4.0)


@pytest.fixture(scope="module")
def trial():
    return make_trial_and_truth(SPEC)[0]


def test_reconstruct_flags_a_drifting_transducer_and_notches_on_request(trial) -> None:
    t = trial.t_s
    drift = 3 * DRIFT_MAX_DISP_M * np.clip(t, 0.0, None) / t[-1]
    hum = 0.05 * np.sin(2 * np.pi * 60.0 * t)
    bad = with_daq(
        trial,
        {
            "floor2_disp": trial.daq["floor2_disp"] + drift,
            "floor1_acc": trial.daq["floor1_acc"] + hum,
        },
    )
    kin = reconstruct(bad)
    kinds = {(f.kind, f.topic) for f in kin.flags}
    assert ("zero_drift", "/daq/floor2_disp") in kinds
    assert ("mains_line", "/daq/floor1_acc") in kinds
    drift_flag = next(f for f in kin.flags if f.kind == "zero_drift")
    middle_of_tail = t[-1] - DRIFT_TAIL_S / 2  # the Blackman window's centre
    expected = 3 * DRIFT_MAX_DISP_M * middle_of_tail / t[-1]
    assert_allclose(dict(drift_flag.values)["shift_si"], expected, rtol=0.05)
    steps = {s.name: s.params for s in kin.steps}
    assert steps["mains_lines"]["removed"] == {}
    notched = reconstruct(bad, ReconstructConfig(mains_notch=True))
    removed = {s.name: s.params for s in notched.steps}["mains_lines"]["removed"]
    assert [ln["f_hz"] for ln in removed["floor1_acc"]] == [60.0]
    g = 9.80665  # the channel's unit is g: the amplitude is given in it
    assert_allclose(removed["floor1_acc"][0]["amplitude_rms"], 0.05 / g / np.sqrt(2), rtol=0.05)


def test_load_cells_against_the_identified_tendon_stiffness() -> None:
    """``F = k_h (x_a - x_1)`` by construction: gain 1, no flag; the load cells reading
    3 % high: a flag on the first load cell; a nominal k_h (no standard error): not run."""
    from dataclasses import replace

    from pipeline.data import Kinematics, ProcessingStep
    from pipeline.reconstruct.checks import tendon_stiffness_check
    from tests.builders.results import make_model

    t, x1, _ = _motion(30_000)
    xa = 0.3 * np.roll(x1, 5) + 1e-6 * RNG.standard_normal(t.size)
    kh = 5.6e5
    model = replace(
        make_model(),
        tendon_horizontal_stiffness_N_per_m=kh,
        stderr={"tendon_horizontal_stiffness_N_per_m": 100.0},
    )
    disp = np.column_stack([x1, 2 * x1, 3 * x1])

    def kin(scale: float) -> Kinematics:
        return Kinematics(
            stem="T",
            t_s=t - 2.0,
            rel_disp_m=disp,
            rel_vel_m_s=disp,
            abs_acc_m_s2=disp,
            control_force_N=scale * kh * (xa - x1) + 4.0 * RNG.standard_normal(t.size),
            base_acc_m_s2=x1,
            velocity_estimates_m_s={},
            actuator_disp_m=xa,
            steps=(ProcessingStep("control_force", {"channels": ["tendon1_force"]}),),
        )

    clean = tendon_stiffness_check(kin(1.0), model, ReconstructConfig())
    step = clean.steps[-1].params
    assert clean.flags == () and abs(step["gain"] - 1.0) < 1e-3
    assert_allclose(step["tolerance"], 0.01 + 3 * 100.0 / kh)
    off = tendon_stiffness_check(kin(1.03), model, ReconstructConfig())
    (flag,) = off.flags
    assert (flag.kind, flag.topic) == ("sensor_consistency", "/daq/tendon1_force")
    assert_allclose(dict(flag.values)["gain"], 1.03, rtol=1e-3)
    nominal = replace(model, stderr={})
    assert tendon_stiffness_check(kin(1.03), nominal, ReconstructConfig()).flags == ()


@pytest.mark.parametrize("kind", ["ties", "gaussian", "rounded", "signed zeros"])
def test_median_filter5_is_scipy_medfilt_to_the_bit(kind: str) -> None:
    rng = np.random.default_rng(5)
    for n in (*range(1, 12), 997, 60_000):
        if kind == "ties":
            x = rng.integers(-3, 4, n).astype(float)
        elif kind == "gaussian":
            x = np.cumsum(rng.standard_normal(n)) * 1e-3 + 0.02
        elif kind == "rounded":
            x = np.round(rng.standard_normal(n), 1)
        else:
            x = rng.choice([-0.0, 0.0, -1.5, 2.0], n)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # scipy: a kernel longer than the record
            expected = scipy.signal.medfilt(x, 5)
        got = median_filter5(x)  # n < 5 too, without the warning
        assert got.dtype == expected.dtype and got.shape == expected.shape
        assert np.array_equal(got, expected), (kind, n)
    with pytest.raises(ValueError, match="1-D"):
        median_filter5(np.zeros((2, 5)))
