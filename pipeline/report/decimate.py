"""Decimation of long time histories for drawing (plots, Rerun recordings).

A long run (docs/long-runs.md: 60 minutes at 1 kHz is 3.6 million samples a signal)
is drawn as a min/max envelope: the samples are cut into bins and each bin keeps its
smallest and its largest sample, at their own times, in time order. The envelope
holds every peak of the signal (the peak of each bin is drawn exactly), so a picture of
it is the picture of the signal at any zoom coarser than a bin.
"""

from __future__ import annotations

import numpy as np

#: A Rerun series longer than this is sent as a min/max envelope of half as many bins
#: (100 s at 1 kHz: every trial of the embedded day is sent whole).
RRD_MAX_POINTS = 100_000


def minmax_envelope(
    t: np.ndarray, y: np.ndarray, max_points: int = RRD_MAX_POINTS
) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` unchanged if it has at most ``max_points`` samples; else the smallest
    and the largest sample of each of ``max_points // 2`` bins of equal sample count,
    at their own times and in time order (NaN-aware: a bin with no finite sample keeps
    its first sample, NaN)."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = y.size
    if n <= max_points:
        return t, y
    n_bins = max(1, max_points // 2)
    width = -(-n // n_bins)  # ceil
    n_bins = -(-n // width)
    pad = n_bins * width - n
    finite = np.isfinite(y)
    lo_v = np.concatenate([np.where(finite, y, np.inf), np.full(pad, np.inf)])
    hi_v = np.concatenate([np.where(finite, y, -np.inf), np.full(pad, -np.inf)])
    base = np.arange(n_bins) * width
    i_lo = base + np.argmin(lo_v.reshape(n_bins, width), axis=1)
    i_hi = base + np.argmax(hi_v.reshape(n_bins, width), axis=1)
    empty = ~np.isfinite(lo_v[i_lo])  # no finite sample in the bin
    i_lo = np.where(empty, base, np.minimum(i_lo, n - 1))
    i_hi = np.where(empty, base, np.minimum(i_hi, n - 1))
    first = np.minimum(i_lo, i_hi)
    second = np.maximum(i_lo, i_hi)
    idx = np.column_stack([first, second]).ravel()
    keep = np.ones(idx.size, bool)
    keep[1::2] = second != first  # one sample when the bin's min and max are the same
    idx = idx[keep]
    return t[idx], y[idx]
