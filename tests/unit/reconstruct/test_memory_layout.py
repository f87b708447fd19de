"""What a reconstruction keeps, and how (docs/long-runs.md): the comparison estimates
in single precision, the estimates later stages compute with in double, and the
innovation statistics computed in place with the same bits as the direct formula."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.reconstruct import reconstruct
from pipeline.reconstruct.kalman import InnovationStats, KalmanResult, innovation_stats
from pipeline.reconstruct.trial import COMPARISON_DTYPE, comparison_estimate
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


def test_comparison_estimates_are_single_and_primaries_double() -> None:
    trial, truth = make_trial_and_truth(SyntheticSpec(seed=0))
    kin = reconstruct(trial)
    assert np.dtype(COMPARISON_DTYPE) == np.dtype(np.float32)
    for name in ("rel_disp_m", "rel_vel_m_s", "abs_acc_m_s2"):
        assert getattr(kin, name).dtype == np.float64, name
    assert kin.velocity_estimates_m_s["kalman_smoothed"] is kin.rel_vel_m_s
    assert kin.displacement_estimates_m["kalman_smoothed"] is kin.rel_disp_m
    for m, v in kin.velocity_estimates_m_s.items():
        if m != "kalman_smoothed":
            assert v.dtype == np.float32, m
    assert kin.displacement_estimates_m["difference"].dtype == np.float32
    # single precision is far below the estimates' own errors against the truth
    n = kin.rel_vel_m_s.shape[1]
    true = np.column_stack([truth[f"floor{i + 1}_rel_vel_m_s"].to_numpy() for i in range(n)])
    assert true.shape == kin.rel_vel_m_s.shape
    v32 = kin.velocity_estimates_m_s["kalman_filtered"].astype(float)
    err = float(np.sqrt(np.nanmean((v32 - true) ** 2)))
    assert err > 1e3 * 2.0**-24 * float(np.max(np.abs(true)))


def test_comparison_estimate_rounds_to_nearest_single() -> None:
    a = np.array([0.1, -3.0e-5, np.nan, 1.0 / 3.0])
    s = comparison_estimate(a)
    assert s.dtype == np.float32
    np.testing.assert_array_equal(s, a.astype(np.float32))
    ok = np.isfinite(a)
    assert np.max(np.abs(s[ok] / a[ok] - 1.0)) <= 2.0**-24
