"""Cutting one continuous recording into trials (docs/import.md): a trial's
``crop_s = [from, to]`` (files' time, seconds) or its ``marker`` (a trigger line
recorded with the DAQ: the trial is its ``pulse``-th high, with ``before_s`` and
``after_s`` of margin; the start and stop events default to the pulse's edges).

:func:`marker_edges` finds a pulse's edges; :func:`cropped` keeps the samples of one
topic inside a window (on its own grid, so the instants stay exact).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pipeline.config import ConfigError

__all__ = ["MarkerCrop", "cropped_range", "cut_name", "marker_edges"]


@dataclass(frozen=True)
class MarkerCrop:
    """A trial's ``marker = { source, threshold, pulse, before_s, after_s }``: the array
    ``source`` of the trial's ``source`` file (on its DAQ channels' time base); the
    trial is its ``pulse``-th stretch above ``threshold`` (default: halfway between its
    lowest and highest value), widened by ``before_s`` and ``after_s`` (the quiet
    window before the start belongs to the trial)."""

    source: str
    threshold: float | None = None
    pulse: int = 1
    before_s: float = 0.0
    after_s: float = 0.0

    def __post_init__(self) -> None:
        if self.pulse < 1:
            raise ValueError(f"pulse must be >= 1 (the first pulse is 1), got {self.pulse}")
        for key in ("before_s", "after_s"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{key} must be finite and >= 0, got {v}")


def marker_edges(values: np.ndarray, marker: MarkerCrop) -> tuple[int, int]:
    """The sample indices of the rising edge of the marker's ``pulse``-th high and of
    the last sample before it falls (the recording's end if it does not); ValueError
    naming what is wrong."""
    v = np.asarray(values, dtype=float)
    finite = v[np.isfinite(v)]
    if finite.size == 0:
        raise ValueError("the marker holds no finite sample")
    level = marker.threshold
    if level is None:
        level = 0.5 * (float(finite.min()) + float(finite.max()))
    high = np.nan_to_num(v, nan=-np.inf) > level
    rises = np.flatnonzero(high & ~np.r_[False, high[:-1]])
    if rises.size < marker.pulse:
        raise ValueError(
            f"the marker has {rises.size} pulse(s) above {level:g}, no pulse {marker.pulse}"
        )
    rise = int(rises[marker.pulse - 1])
    falls = np.flatnonzero(~high[rise:])
    last = rise + int(falls[0]) - 1 if falls.size else v.size - 1
    return rise, last


def cropped_range(t0_ns: int, period_ns: int, n: int, lo_ns: int, hi_ns: int) -> slice:
    """The samples ``t0 + k period`` (k < n) that lie within ``[lo_ns, hi_ns]``."""
    k0 = max(0, -(-(lo_ns - t0_ns) // period_ns))
    k1 = min(n - 1, (hi_ns - t0_ns) // period_ns)
    return slice(k0, max(k0, k1 + 1))


def cut_name(
    crop_s: tuple[float, float] | None,
    marker: MarkerCrop | None,
    trial_md: Mapping[str, str],
    twhere: str,
) -> str | None:
    """``NN-name`` (the raw file's stem) of a trial cut from a recording (``crop_s`` or
    ``marker``), else None; a window that is not one is a :class:`ConfigError`."""
    if crop_s is not None and marker is not None:
        raise ConfigError(f"{twhere}: give crop_s or marker, not both")
    if crop_s is not None and not (all(math.isfinite(v) for v in crop_s) and crop_s[1] > crop_s[0]):
        raise ConfigError(f"{twhere} crop_s: {list(crop_s)} is not a window [from, to]")
    if crop_s is None and marker is None:
        return None
    return f"{int(trial_md['sequence']):02d}-{trial_md.get('name', 'trial')}"
