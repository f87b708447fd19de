"""Peak picking of the structural identification (pipeline.identify.structure): a
mode's peak split in two by the estimate's noise is one mode, not two (seen on a
five-story day with the tendons on floor 2: the split second mode's shoulder displaced
the weak fifth mode, and the fit went 30 % off)."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from pipeline.identify.structure import PEAK_MIN_SEPARATION_FRAC, _pick_peaks


def _mode(f: np.ndarray, fn: float, zeta: float, gain: float) -> np.ndarray:
    r = f / fn
    return gain / np.sqrt((1 - r**2) ** 2 + (2 * zeta * r) ** 2)


def test_split_peak_is_one_mode_and_the_weak_mode_is_kept() -> None:
    df = 0.05
    f = np.arange(0.5, 8.0, df)
    S = _mode(f, 1.0, 0.01, 1.0) + _mode(f, 3.0, 0.01, 1.0) + _mode(f, 6.0, 0.01, 0.02)
    i = int(np.argmin(np.abs(f - 3.0)))
    S[i + 1] *= 0.3  # a noise dip: local maxima at 3.0 and 3.1 Hz, two bins apart
    S[i + 2] = S[i] * 0.9
    # the shoulder is a more prominent local maximum than the weak third mode
    assert S[i + 2] - S[i + 1] > _mode(np.array([6.0]), 6.0, 0.01, 0.02)[0]
    freqs, zetas = _pick_peaks(f, S, 3)
    assert_allclose(freqs, [1.0, 3.0, 6.0], atol=df)
    assert np.all((zetas > 0) & (zetas <= 0.1))


def test_separated_modes_are_all_kept() -> None:
    """Modes 10 % apart (an eight-story frame's closest) stay apart."""
    df = 0.02
    f = np.arange(0.5, 15.0, df)
    fn = [10.0, 11.0]
    assert (fn[1] - fn[0]) / fn[0] > PEAK_MIN_SEPARATION_FRAC
    S = sum(_mode(f, x, 0.008, 1.0) for x in fn)
    freqs, _ = _pick_peaks(f, S, 2)
    assert_allclose(freqs, fn, atol=df)
