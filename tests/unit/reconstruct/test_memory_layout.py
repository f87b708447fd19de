"""What a reconstruction keeps, and how (docs/long-runs.md): every estimate held in
single precision (``pipeline.data.SAMPLE_DTYPE``, computed in double), the trial's
samples held so too, and the innovation statistics computed in place with the same bits
as the direct formula."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.data import SAMPLE_DTYPE
from pipeline.reconstruct import reconstruct
from pipeline.reconstruct.kalman import (
    InnovationStats,
    KalmanResult,
    innovation_stats,
    window_count,
)
from pipeline.reconstruct.trial import as_sample_dtype
from tests.builders.trials import SyntheticSpec, make_trial_and_truth


def _innovation_stats_direct(z, result, R, t_s, evaluate, window_s, threshold):  # type: ignore[no-untyped-def]
    """The formula as first written (every temporary a new full-length array)."""
    y = z - result.x_prior_disp_m
    S = result.var_prior_disp_m2 + float(R)
    nis = y * y / S
    ok = np.asarray(evaluate, bool) & np.isfinite(nis)
    ok[:1] = False
    fs = 1.0 / float(np.median(np.diff(t_s)))
    n_win = max(1, round(window_s * fs))
    box = np.ones(n_win)
    num = np.convolve(np.where(ok, nis, 0.0), box, "same")
    cnt = np.convolve(ok.astype(float), box, "same")
    full = cnt >= 0.5 * n_win
    win = np.where(full, num / np.maximum(cnt, 1.0), np.nan)
    if not np.any(np.isfinite(win)):
        win = np.where(cnt > 0, num / np.maximum(cnt, 1.0), np.nan)
    i_max = int(np.nanargmax(win))
    above = np.flatnonzero(win > threshold)
    t_ok = t_s[ok]
    t_a = max(float(t_s[above[0]]) - 0.5 * window_s, float(t_ok[0])) if above.size else np.nan
    t_b = min(float(t_s[above[-1]]) + 0.5 * window_s, float(t_ok[-1])) if above.size else np.nan
    mean, peak = float(np.mean(nis[ok])), float(win[i_max])
    return InnovationStats(
        mean, peak, float(window_s), float(t_s[i_max]), float(threshold), t_a, t_b, int(ok.sum())
    )


@pytest.mark.parametrize("sparse", [False, True])
def test_innovation_stats_in_place_has_the_direct_formulas_bits(sparse: bool) -> None:
    rng = np.random.default_rng(13)
    n = 20_000
    t = np.arange(n) / 1000.0 - 1.0
    xp = rng.normal(0.0, 1e-3, n)
    var = rng.uniform(1e-8, 4e-8, n)
    z = xp + rng.normal(0.0, 2e-4, n)
    z[5000:5400] += 3e-3  # a burst above the threshold
    z[rng.random(n) < (0.9 if sparse else 0.02)] = np.nan  # gaps / a slower channel
    res = KalmanResult(np.zeros((n, 3)), np.zeros((n, 3)), xp, var)
    evaluate = (t >= 0.0) & (t <= t[-1] - 0.5)
    got = innovation_stats(z, res, 4e-8, t, evaluate, 2.0, 5.0)
    want = _innovation_stats_direct(z, res, 4e-8, t, evaluate, 2.0, 5.0)
    for f in dataclasses.fields(InnovationStats):
        a, b = getattr(got, f.name), getattr(want, f.name)
        assert (a == b) or (np.isnan(a) and np.isnan(b)), f.name
    assert got.t_start_s < 4.4 < got.t_end_s  # the burst (4.0-4.4 s) is found


@pytest.mark.parametrize("n_win", [1, 2, 3, 4, 499, 500, 501, 4000])
def test_window_count_is_the_box_convolution(n_win: int) -> None:
    """The innovation windows' sample counts by one running sum are
    ``np.convolve(mask, ones(n_win), "same")``, bit for bit, windows of either parity,
    masks shorter than the window and all true or all false included."""
    rng = np.random.default_rng(n_win)
    for n in (1, 3, 999, 1000, 7001):
        for p in (0.0, 0.3, 0.97, 1.0):
            mask = rng.random(n) < p
            want = np.convolve(mask.astype(float), np.ones(n_win), "same")
            got = window_count(mask, n_win)
            assert got.dtype == want.dtype and np.array_equal(got, want), (n, p)


def _estimates(kin):  # type: ignore[no-untyped-def]
    """Every per-sample array of ``kin`` by name."""
    out = {n: getattr(kin, n) for n in ("rel_disp_m", "rel_vel_m_s", "abs_acc_m_s2",
                                        "control_force_N", "base_acc_m_s2")}  # fmt: skip
    out |= {f"vel:{m}": v for m, v in kin.velocity_estimates_m_s.items()}
    out |= {f"disp:{m}": d for m, d in kin.displacement_estimates_m.items()}
    return out


def test_estimates_are_held_single_and_the_rounding_is_far_below_their_errors() -> None:
    trial, truth = make_trial_and_truth(SyntheticSpec(seed=0))
    kin = reconstruct(trial)
    assert np.dtype(SAMPLE_DTYPE) == np.dtype(np.float32)
    assert kin.t_s.dtype == np.float64
    for name, a in _estimates(kin).items():
        assert a.dtype == SAMPLE_DTYPE, name
    assert kin.velocity_estimates_m_s["kalman_smoothed"] is kin.rel_vel_m_s
    assert kin.displacement_estimates_m["kalman_smoothed"] is kin.rel_disp_m
    # single precision is far below the estimates' own errors against the truth
    n = kin.rel_vel_m_s.shape[1]
    true = np.column_stack([truth[f"floor{i + 1}_rel_vel_m_s"].to_numpy() for i in range(n)])
    assert true.shape == kin.rel_vel_m_s.shape
    for m in ("kalman_smoothed", "kalman_filtered"):
        v32 = kin.velocity_estimates_m_s[m].astype(float)
        err = float(np.sqrt(np.nanmean((v32 - true) ** 2)))
        assert err > 1e3 * 2.0**-24 * float(np.max(np.abs(true))), m


def test_holding_the_trial_single_changes_the_estimates_by_rounding_only() -> None:
    """The same trial's samples held in double (as computed, before their rounding to
    single): every estimate within 1e-5 of its full scale (the rounding of the inputs
    carried through the filters) of the single-held trial's, and that difference under
    1e-3 of the estimate's own RMS error against the truth."""
    trial, truth = make_trial_and_truth(SyntheticSpec(seed=1))
    double, _ = make_trial_and_truth(SyntheticSpec(seed=1, sample_dtype="float64"))
    assert all(a.dtype == SAMPLE_DTYPE for a in trial.daq.values())  # as ingest holds them
    a, b = trial.daq["floor1_acc"], double.daq["floor1_acc"]
    assert b.dtype == np.float64 and np.count_nonzero(a != b) > 0  # rounded: not the same
    k32, k64 = reconstruct(trial), reconstruct(double)
    e32, e64 = _estimates(k32), _estimates(k64)
    for name, a in e32.items():
        b = e64[name].astype(float)
        ok = np.isfinite(b)
        np.testing.assert_array_equal(np.isfinite(a), ok)
        scale = float(np.max(np.abs(b[ok])))
        assert float(np.max(np.abs(a[ok] - b[ok]))) <= 1e-5 * scale, name
    n = k32.rel_vel_m_s.shape[1]
    for i in range(n):
        true = truth[f"floor{i + 1}_rel_vel_m_s"].to_numpy()
        v32, v64 = k32.rel_vel_m_s[:, i].astype(float), k64.rel_vel_m_s[:, i].astype(float)
        err = float(np.sqrt(np.mean((v64 - true) ** 2)))
        assert float(np.sqrt(np.mean((v32 - v64) ** 2))) < 1e-3 * err


def test_held_rounds_to_nearest_single() -> None:
    a = np.array([0.1, -3.0e-5, np.nan, 1.0 / 3.0])
    s = as_sample_dtype(a)
    assert s.dtype == np.float32
    np.testing.assert_array_equal(s, a.astype(np.float32))
    ok = np.isfinite(a)
    assert np.max(np.abs(s[ok] / a[ok] - 1.0)) <= 2.0**-24
