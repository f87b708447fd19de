"""A trial's response: the window after the start event, and how far a simulated
response is from the measured one.

* :func:`response_samples`, :func:`response_rows`: the response window, ``t >= 0`` on
  a trial's time base (the samples before the start event are the quiet pre-start
  data: offsets, noise, the loop's quiet-window health), used wherever a stage takes a
  statistic of the response (peaks, errors, checks, identification, re-simulation);
* :func:`j_rms_and_peak`: the real-time hybrid simulation benchmark's normalised errors
  ``J_rms`` and ``J_peak`` of a simulated signal against the measured one, sample for
  sample (re-simulation's ``resim_error`` check and the compare stage's error table).
"""

from __future__ import annotations

import numpy as np

from pipeline.memory import row_selection

__all__ = [
    "RESPONSE_START_TOLERANCE_S",
    "j_rms_and_peak",
    "response_rows",
    "response_samples",
]

#: How far before ``t = 0`` a sample still counts as at the start event
#: (:func:`response_samples`). A trial's time base is whole nanoseconds from the start
#: event times 1e-9 (:mod:`pipeline.ingest.timebase`): a sample is at exactly 0 or at
#: least 1 ns from it, so any tolerance below 1 ns selects the same samples of a trial.
#: 1e-12 s also keeps the start sample of a time base computed in floating point (a
#: rounding error, about 1e-16 s, below zero in ``np.arange(n) / fs - t0``), and is
#: far below the shortest sample period of any DAQ (1 us at 1 MHz).
RESPONSE_START_TOLERANCE_S = 1e-12


def response_samples(t_s: np.ndarray) -> np.ndarray:
    """The response window of a time base: ``t >= 0``, from the start event on (the
    samples before it are the quiet pre-start data), as a boolean mask; within
    :data:`RESPONSE_START_TOLERANCE_S` of zero counts as zero."""
    return np.asarray(t_s, dtype=float) >= -RESPONSE_START_TOLERANCE_S


def response_rows(t_s: np.ndarray) -> slice | np.ndarray:
    """The rows of :func:`response_samples` (``t >= 0``): a slice where they are one
    run, the usual case (:func:`pipeline.memory.row_selection`)."""
    return row_selection(response_samples(t_s))


def j_rms_and_peak(exp: np.ndarray, sim: np.ndarray) -> tuple[float, float]:
    """The normalised errors of ``sim`` against ``exp``, sample for sample:
    ``J_rms = RMS(sim - exp) / RMS(exp)`` and ``J_peak = max|sim - exp| / max|exp|``
    (NaN where the experiment's RMS or peak is zero).

    The caller selects the samples (finite in both, at least one; the same instants),
    e.g. :func:`pipeline.compare.normalised_errors` after matching the time bases.
    """
    d = sim - exp
    rms_e = float(np.sqrt(np.mean(exp * exp)))
    peak_e = float(np.max(np.abs(exp)))
    j_rms = float(np.sqrt(np.mean(d * d))) / rms_e if rms_e > 0 else float("nan")
    j_peak = float(np.max(np.abs(d))) / peak_e if peak_e > 0 else float("nan")
    return j_rms, j_peak
