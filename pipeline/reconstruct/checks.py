"""Consistency of the accelerometers with the displacement transducers.

In a common band (zero-phase Butterworth low-pass), the RMS of each accelerometer is
compared with that of the second derivative of the displacement measured at the same
place (base and every floor). A channel at its noise level (band-limited RMS below
``check_min_snr`` times the quiet one) is recorded but not judged; a judged ratio
outside ``1 +- check_tolerance`` is logged as a warning.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import scipy.signal

from pipeline.config import ReconstructConfig
from pipeline.data import ProcessingStep
from pipeline.reconstruct.signals import fill_nan, rms

#: The stage's logger (its records keep the name they had as one module).
log = logging.getLogger("pipeline.reconstruct")


def acc_consistency(
    disp: np.ndarray,
    acc: np.ndarray,
    fs: float,
    fc: float,
    evaluate: np.ndarray,
    quiet: np.ndarray,
) -> tuple[float, float, float]:
    """RMS ratio and relative RMS difference of d2(disp)/dt2 and acc in a common band,
    and the band-limited acc's signal-to-noise ratio (RMS over ``evaluate`` / RMS over
    ``quiet``; NaN where the quiet RMS is zero)."""
    sos = scipy.signal.butter(4, min(fc, 0.45 * fs), fs=fs, output="sos")
    d, bad_d = fill_nan(disp)
    a, bad_a = fill_nan(acc)
    d = scipy.signal.sosfiltfilt(sos, d)
    a = scipy.signal.sosfiltfilt(sos, a)
    d2 = np.full_like(d, np.nan)
    d2[1:-1] = (d[2:] - 2.0 * d[1:-1] + d[:-2]) * fs * fs
    sel = evaluate & ~bad_d & ~bad_a & np.isfinite(d2)
    if sel.sum() < 10:
        return float("nan"), float("nan"), float("nan")
    ra = rms(a[sel])
    if ra == 0.0:
        return float("nan"), float("nan"), float("nan")
    rq = rms(a[quiet & ~bad_a])
    snr = ra / rq if rq > 0 else float("nan")
    return rms(d2[sel]) / ra, rms(d2[sel] - a[sel]) / ra, snr


def acceleration_checks(
    stem: str,
    places: Sequence[tuple[str, np.ndarray, np.ndarray]],
    t: np.ndarray,
    fs: float,
    quiet: np.ndarray,
    config: ReconstructConfig,
) -> tuple[ProcessingStep, ProcessingStep]:
    """Check every ``(name, displacement, acceleration)`` of ``places`` (trial ``stem``).

    The band-limited RMS values are compared from ``t = 0`` to 0.2 s before the end.
    Returns the ``absolute_acceleration`` and ``acceleration_consistency`` steps.
    """
    evaluate = (t >= 0.0) & (t <= t[-1] - 0.2)
    check: dict[str, dict[str, float]] = {}
    for name, d, a in places:
        ratio, rel, snr = acc_consistency(d, a, fs, config.check_lowpass_hz, evaluate, quiet)
        judged = not snr < config.check_min_snr  # NaN (no quiet noise) counts as judged
        check[name] = {"rms_ratio": ratio, "rel_rms_diff": rel, "snr": snr, "judged": judged}
        if judged and not (abs(ratio - 1.0) <= config.check_tolerance):
            log.warning(
                "trial %s: %s accelerometer vs displacement'' RMS ratio %.3f (tolerance %.2f)",
                stem,
                name,
                ratio,
                config.check_tolerance,
            )
    absolute = ProcessingStep(
        "absolute_acceleration",
        {"source": "accelerometers, compensated, quiet median removed"},
    )
    consistency = ProcessingStep(
        "acceleration_consistency",
        {
            "method": "rms(d2 disp/dt2) / rms(acc), zero-phase Butterworth(4) band",
            "lowpass_hz": config.check_lowpass_hz,
            "min_snr": config.check_min_snr,
            "channels": check,
        },
    )
    return absolute, consistency
