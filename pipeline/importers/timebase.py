"""A time array's uniform time base (docs/import.md): the grid ``t0 + k period`` a time
array is fitted to (:func:`uniform_time_base`) and how far a sample may stray from it
(:data:`TIME_JITTER_FRACTION`); used by the converter (time columns) and the MDF4
reader (its masters' timestamps)."""

from __future__ import annotations

import numpy as np

__all__ = ["TIME_JITTER_FRACTION", "uniform_time_base"]

#: A time array may stray from its fitted uniform grid by at most this fraction of a
#: sample period (rounding of the times as written, e.g. to microseconds).
TIME_JITTER_FRACTION = 0.05


def uniform_time_base(t_ns: np.ndarray) -> tuple[int, int, float]:
    """``(t0_ns, period_ns, worst deviation in periods)`` of sample times ``t_ns``
    (int64, increasing): the first time and the mean period, rounded to ns."""
    n = t_ns.size
    if n < 2:
        raise ValueError(f"{n} sample(s): a time array needs at least 2")
    d = np.diff(t_ns)
    if (d <= 0).any():
        k = int(np.flatnonzero(d <= 0)[0])
        raise ValueError(f"times do not increase at sample {k + 1} ({t_ns[k]} -> {t_ns[k + 1]} ns)")
    period = round((int(t_ns[-1]) - int(t_ns[0])) / (n - 1))
    dev = (t_ns - int(t_ns[0])) - period * np.arange(n, dtype=np.int64)
    worst = float(np.max(np.abs(dev))) / period
    return int(t_ns[0]), period, worst
