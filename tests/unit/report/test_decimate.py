"""Min/max envelopes of long time histories (pipeline.report.decimate)."""

from __future__ import annotations

import numpy as np

from pipeline.report.decimate import RRD_MAX_POINTS, minmax_envelope


def test_short_series_are_sent_whole() -> None:
    t = np.arange(RRD_MAX_POINTS) * 1e-3
    y = np.sin(t)
    te, ye = minmax_envelope(t, y)
    assert te is not None and np.array_equal(te, t) and np.array_equal(ye, y)


def test_envelope_keeps_every_bins_extremes_at_their_own_times() -> None:
    rng = np.random.default_rng(5)
    n = 1_000_003
    t = np.arange(n) * 1e-3
    y = rng.standard_normal(n)
    y[123_456] = 9.0  # a spike: drawn at its own time
    y[700_000:700_050] = np.nan
    te, ye = minmax_envelope(t, y, max_points=2000)
    assert te.size <= 2000 and np.all(np.diff(te) >= 0)
    width = -(-n // 1000)
    for b in (0, 123_456 // width, 999):
        seg = y[b * width : (b + 1) * width]
        inside = (te >= t[b * width]) & (te <= t[min((b + 1) * width, n) - 1])
        assert set(ye[inside]) == {np.nanmin(seg), np.nanmax(seg)}
    k = np.flatnonzero(ye == 9.0)
    assert k.size == 1 and te[k[0]] == t[123_456]
    assert np.nanmax(ye) == np.nanmax(y) and np.nanmin(ye) == np.nanmin(y)
    # every kept sample is a sample of the signal
    idx = np.round(te / 1e-3).astype(int)
    assert np.array_equal(ye, y[idx], equal_nan=True)


def test_an_all_nan_bin_stays_a_gap() -> None:
    y = np.ones(1000)
    y[100:200] = np.nan
    te, ye = minmax_envelope(np.arange(1000.0), y, max_points=20)
    assert np.isnan(ye).sum() == 1 and te[np.isnan(ye)][0] == 100.0
