"""The reconstruction's cross-checks, and the quality flags they raise.

**Accelerometers against displacement transducers** (:func:`acceleration_checks`): in
a common band, the RMS of each accelerometer against that of the second derivative of
the displacement measured at the same place; a channel at its noise level is recorded
but not judged, a judged ratio outside ``1 +- check_tolerance`` is a
``sensor_consistency`` flag on the accelerometer's topic.
**Kalman innovations** (:func:`innovation_flags`): each floor's normalised innovation
squared has mean 1 when the data agree with the model; a mean over
:data:`INNOVATION_WINDOW_S` above :data:`INNOVATION_MAX_NIS` after the start event is a
``kalman_innovation`` flag on the floor's displacement topic. Both leave out the last
:data:`CHECK_END_GUARD_S` of the record (the filters' edges). The thresholds, and what
the committed and a second generated day give, are in docs/outputs.md ("Quality flags
from the cross-checks").
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import numpy as np
import scipy.signal

from pipeline.config import ReconstructConfig
from pipeline.data import FlagKind, ProcessingStep, QualityFlag
from pipeline.reconstruct.signals import fill_nan, rms
from pipeline.response import response_samples

#: The stage's logger (its records keep the name they had as one module).
log = logging.getLogger("pipeline.reconstruct")

#: The checks leave out this much of the record's end (s).
CHECK_END_GUARD_S = 0.2
#: Sliding window of the innovation check (s).
INNOVATION_WINDOW_S = 0.5
#: A window's mean normalised innovation squared above this is flagged (clean days:
#: at most 4.6, docs/outputs.md).
INNOVATION_MAX_NIS = 10.0


def _band_limited(
    disp: np.ndarray, acc: np.ndarray, fs: float, fc: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(d2, a, bad_d, bad_a)``: the second derivative of the band-limited displacement
    and the band-limited acceleration (gaps filled, marked in ``bad_*``)."""
    sos = scipy.signal.butter(4, min(fc, 0.45 * fs), fs=fs, output="sos")
    d, bad_d = fill_nan(disp)
    a, bad_a = fill_nan(acc)
    d = scipy.signal.sosfiltfilt(sos, d)
    a = scipy.signal.sosfiltfilt(sos, a)
    d2 = np.full_like(d, np.nan)
    d2[1:-1] = (d[2:] - 2.0 * d[1:-1] + d[:-2]) * fs * fs
    return d2, a, bad_d, bad_a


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
    d2, a, bad_d, bad_a = _band_limited(disp, acc, fs, fc)
    sel = evaluate & ~bad_d & ~bad_a & np.isfinite(d2)
    if sel.sum() < 10:
        return float("nan"), float("nan"), float("nan")
    ra = rms(a[sel])
    if ra == 0.0:
        return float("nan"), float("nan"), float("nan")
    rq = rms(a[quiet & ~bad_a])
    snr = ra / rq if rq > 0 else float("nan")
    return rms(d2[sel]) / ra, rms(d2[sel] - a[sel]) / ra, snr


def _mismatch_span(
    disp: np.ndarray, acc: np.ndarray, t: np.ndarray, fs: float, fc: float, evaluate: np.ndarray
) -> tuple[float, float]:
    """Where the band-limited ``d2 disp/dt2 - acc`` is at least half its largest over
    ``evaluate`` (the evaluated window when it cannot be told)."""
    d2, a, bad_d, bad_a = _band_limited(disp, acc, fs, fc)
    sel = evaluate & ~bad_d & ~bad_a & np.isfinite(d2)
    r = np.where(sel, np.abs(d2 - a), 0.0)
    big = np.flatnonzero(sel & (r >= 0.5 * r.max())) if r.max() > 0 else np.zeros(0, int)
    if big.size == 0:
        big = np.flatnonzero(evaluate)
    return float(t[big[0]]), float(t[big[-1]])


def _consistency_flag(
    name: str, check: dict[str, float], span: tuple[float, float], tolerance: float
) -> QualityFlag:
    ratio = check["rms_ratio"]
    return QualityFlag(
        FlagKind.SENSOR_CONSISTENCY,
        f"/daq/{name}_acc",
        span[0],
        span[1],
        detail=f"{name} accelerometer against the displacement /daq/{name}_disp: RMS ratio "
        f"{ratio:.3f} (allowed 1 +- {tolerance:.2f}), relative RMS difference "
        f"{check['rel_rms_diff']:.3f}",
        values=(
            ("rms_ratio", float(ratio)),
            ("tolerance", float(tolerance)),
            ("rel_rms_diff", float(check["rel_rms_diff"])),
            ("snr", float(check["snr"])),
        ),
    )


def acceleration_checks(
    stem: str,
    places: Sequence[tuple[str, np.ndarray, np.ndarray]],
    t: np.ndarray,
    fs: float,
    quiet: np.ndarray,
    config: ReconstructConfig,
) -> tuple[tuple[ProcessingStep, ProcessingStep], tuple[QualityFlag, ...]]:
    """Check every ``(name, displacement, acceleration)`` of ``places`` (trial ``stem``).

    The band-limited RMS values are compared from ``t = 0`` to 0.2 s before the end.
    Returns the ``absolute_acceleration`` and ``acceleration_consistency`` steps, and a
    ``sensor_consistency`` flag for every judged place outside the tolerance.
    """
    evaluate = response_samples(t) & (t <= t[-1] - CHECK_END_GUARD_S)
    check: dict[str, dict[str, float]] = {}
    flags: list[QualityFlag] = []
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
            span = _mismatch_span(d, a, t, fs, config.check_lowpass_hz, evaluate)
            flags.append(_consistency_flag(name, check[name], span, config.check_tolerance))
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
    return (absolute, consistency), tuple(flags)


def innovation_flags(kalman_step: ProcessingStep) -> tuple[QualityFlag, ...]:
    """A ``kalman_innovation`` flag for every floor of the ``velocity_kalman`` step
    whose windowed innovation statistic exceeds :data:`INNOVATION_MAX_NIS`."""
    flags = []
    for i, floor in enumerate(kalman_step.params.get("floors", ())):
        st = floor.get("innovation") if isinstance(floor, dict) else None
        if not st or not st["max_window_nis"] > st["threshold"]:
            continue
        n = i + 1
        t_a, t_b = st["t_start_s"], st["t_end_s"]
        flags.append(
            QualityFlag(
                FlagKind.KALMAN_INNOVATION,
                f"/daq/floor{n}_disp",
                t_a if math.isfinite(t_a) else None,
                t_b if math.isfinite(t_b) else None,
                detail=f"floor{n} Kalman filter: mean normalised innovation squared "
                f"{st['max_window_nis']:.3g} over {st['window_s']:g} s at "
                f"{st['t_max_s']:.2f} s (allowed {st['threshold']:g}; whole trial "
                f"{st['mean_nis']:.3g}): floor{n} displacement and accelerations disagree",
                values=(
                    ("max_window_nis", float(st["max_window_nis"])),
                    ("threshold", float(st["threshold"])),
                    ("mean_nis", float(st["mean_nis"])),
                    ("window_s", float(st["window_s"])),
                    ("t_max_s", float(st["t_max_s"])),
                ),
            )
        )
    return tuple(flags)
