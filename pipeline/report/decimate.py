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


#: Samples per block of bins in :func:`minmax_envelope`.
_BLOCK_SAMPLES = 1 << 18


def _block_extremes(
    y: np.ndarray, width: int, n_rows: int, i_lo: np.ndarray, i_hi: np.ndarray
) -> None:
    """Into ``i_lo``, ``i_hi``: per bin of ``width`` samples of ``y`` (the last bin
    padded), the offset of its smallest and largest finite sample; 0 for a bin with
    none."""
    finite = np.isfinite(y)
    pad = n_rows * width - y.size
    v = np.concatenate([np.where(finite, y, np.inf), np.full(pad, np.inf)]).reshape(n_rows, width)
    np.argmin(v, axis=1, out=i_lo)
    empty = ~np.isfinite(v[np.arange(n_rows), i_lo])  # no finite sample in the bin
    v = np.concatenate([np.where(finite, y, -np.inf), np.full(pad, -np.inf)])
    np.argmax(v.reshape(n_rows, width), axis=1, out=i_hi)
    i_lo[empty] = 0
    i_hi[empty] = 0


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
    i_lo = np.empty(n_bins, dtype=np.intp)
    i_hi = np.empty(n_bins, dtype=np.intp)
    rows = max(1, _BLOCK_SAMPLES // width)  # bins per block: no full-length temporaries
    for r0 in range(0, n_bins, rows):
        r1 = min(r0 + rows, n_bins)
        _block_extremes(y[r0 * width : r1 * width], width, r1 - r0, i_lo[r0:r1], i_hi[r0:r1])
    base = np.arange(n_bins) * width
    i_lo += base
    i_hi += base
    i_lo = np.minimum(i_lo, n - 1)
    i_hi = np.minimum(i_hi, n - 1)
    first = np.minimum(i_lo, i_hi)
    second = np.maximum(i_lo, i_hi)
    idx = np.column_stack([first, second]).ravel()
    keep = np.ones(idx.size, bool)
    keep[1::2] = second != first  # one sample when the bin's min and max are the same
    idx = idx[keep]
    return t[idx], y[idx]
