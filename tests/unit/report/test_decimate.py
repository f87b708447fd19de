"""Min/max envelopes of long time histories (pipeline.report.decimate)."""

from __future__ import annotations

import numpy as np
import pytest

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


def _envelope_whole(t: np.ndarray, y: np.ndarray, max_points: int) -> tuple[np.ndarray, ...]:
    """The former computation, on whole-length temporaries."""
    n = y.size
    n_bins = max(1, max_points // 2)
    width = -(-n // n_bins)
    n_bins = -(-n // width)
    pad = n_bins * width - n
    finite = np.isfinite(y)
    lo_v = np.concatenate([np.where(finite, y, np.inf), np.full(pad, np.inf)])
    hi_v = np.concatenate([np.where(finite, y, -np.inf), np.full(pad, -np.inf)])
    base = np.arange(n_bins) * width
    i_lo = base + np.argmin(lo_v.reshape(n_bins, width), axis=1)
    i_hi = base + np.argmax(hi_v.reshape(n_bins, width), axis=1)
    empty = ~np.isfinite(lo_v[i_lo])
    i_lo = np.where(empty, base, np.minimum(i_lo, n - 1))
    i_hi = np.where(empty, base, np.minimum(i_hi, n - 1))
    first, second = np.minimum(i_lo, i_hi), np.maximum(i_lo, i_hi)
    idx = np.column_stack([first, second]).ravel()
    keep = np.ones(idx.size, bool)
    keep[1::2] = second != first
    idx = idx[keep]
    return t[idx], y[idx]


def test_blocks_of_bins_give_the_whole_array_envelope(monkeypatch: pytest.MonkeyPatch) -> None:
    import pipeline.report.decimate as dec

    rng = np.random.default_rng(9)
    n = 200_003
    t = np.arange(n) * 1e-3
    y = np.round(rng.standard_normal(n), 1)  # ties: the first extreme of a bin is kept
    y[5_000:5_300] = np.nan  # an all-NaN bin
    y[77] = np.inf
    for block in (1, 1000, 1 << 18):
        monkeypatch.setattr(dec, "_BLOCK_SAMPLES", block)
        for max_points in (2000, 999, 2):
            te, ye = minmax_envelope(t, y, max_points=max_points)
            tr, yr = _envelope_whole(t, y, max_points)
            assert np.array_equal(te, tr) and np.array_equal(ye, yr, equal_nan=True)
