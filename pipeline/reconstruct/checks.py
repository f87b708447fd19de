"""The reconstruction's cross-checks, and the quality flags they raise.

**Sensitivities** (:func:`acceleration_checks`, :func:`load_cell_checks`): in the band
where both sensors are well above their noise (the coherent bins between 0.5 Hz and
``check_lowpass_hz``, around the modes), the transfer magnitude from the second
derivative of each displacement transducer to the accelerometer at its place (base,
each floor), and from the other load cells to each load cell
(:func:`~pipeline.reconstruct.signal_checks.band_gain`); a gain outside ``1 +-
check_tolerance`` is a ``sensor_consistency`` flag on the accelerometer's (load cell's)
topic. An accelerometer at its noise level is recorded but not judged.
**Kalman innovations** (:func:`innovation_flags`): each floor's normalised innovation
squared has mean 1 when the data agree with the model; a mean over
:data:`INNOVATION_WINDOW_S` above :data:`INNOVATION_MAX_NIS` after the start event is a
``kalman_innovation`` flag on the floor's displacement topic. Both leave out the last
:data:`CHECK_END_GUARD_S` of the record (the filters' edges). The thresholds, and what
the committed and a second generated day give, are in docs/outputs.md ("Quality flags
from the cross-checks").
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Sequence

import numpy as np

from pipeline.config import ReconstructConfig
from pipeline.data import (
    FlagKind,
    IdentifiedModel,
    Kinematics,
    ProcessingStep,
    QualityFlag,
    Trial,
    find_step,
)
from pipeline.reconstruct.signal_checks import GAIN_BAND_LO_HZ, BandGain, band_gain
from pipeline.reconstruct.signals import fill_nan, lowpass_filtfilt, rms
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
    design = (4, min(fc, 0.45 * fs), fs)
    d, bad_d = fill_nan(disp)
    a, bad_a = fill_nan(acc)
    d = lowpass_filtfilt(d, *design)
    a = lowpass_filtfilt(a, *design)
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
    gain = check["gain"]
    return QualityFlag(
        FlagKind.SENSOR_CONSISTENCY,
        f"/daq/{name}_acc",
        span[0],
        span[1],
        detail=f"{name} accelerometer against the displacement /daq/{name}_disp: gain "
        f"{gain:.4f} over {check['n_bins']:.0f} coherent bins {check['f_lo_hz']:.2f}-"
        f"{check['f_hi_hz']:.2f} Hz (allowed 1 +- {tolerance:.3g}), relative RMS "
        f"difference {check['rel_rms_diff']:.3f}",
        values=(
            ("gain", float(gain)),
            ("tolerance", float(tolerance)),
            ("n_bins", float(check["n_bins"])),
            ("rel_rms_diff", float(check["rel_rms_diff"])),
            ("snr", float(check["snr"])),
        ),
    )


def check_window(t: np.ndarray) -> np.ndarray:
    """The samples the sensitivity checks compare: from ``t = 0`` to
    :data:`CHECK_END_GUARD_S` before the end."""
    return response_samples(t) & (t <= t[-1] - CHECK_END_GUARD_S)


def _gain_judged(gain: BandGain, tolerance: float) -> bool:
    """A finite gain outside ``1 +- tolerance``."""
    return math.isfinite(gain.gain) and not abs(gain.gain - 1.0) <= tolerance


def acceleration_checks(
    stem: str,
    places: Sequence[tuple[str, np.ndarray, np.ndarray]],
    t: np.ndarray,
    fs: float,
    quiet: np.ndarray,
    config: ReconstructConfig,
) -> tuple[tuple[ProcessingStep, ProcessingStep], tuple[QualityFlag, ...]]:
    """Check every ``(name, displacement, acceleration)`` of ``places`` (trial ``stem``).

    The accelerometer's gain against ``d2 disp / dt2`` (:func:`band_gain`) and the
    band-limited relative RMS difference are taken over :func:`check_window`. Returns
    the ``absolute_acceleration`` and ``acceleration_consistency`` steps, and a
    ``sensor_consistency`` flag for every judged place whose gain is outside the
    tolerance.
    """
    evaluate = check_window(t)
    band = (GAIN_BAND_LO_HZ, config.check_lowpass_hz)
    check: dict[str, dict[str, float]] = {}
    flags: list[QualityFlag] = []
    for name, d, a in places:
        ratio, rel, snr = acc_consistency(d, a, fs, config.check_lowpass_hz, evaluate, quiet)
        g = band_gain(d, a, fs, band, evaluate, x_derivative=2)
        judged = not snr < config.check_min_snr  # NaN (no quiet noise) counts as judged
        check[name] = {
            "gain": g.gain,
            "n_bins": g.n_bins,
            "f_lo_hz": g.f_lo_hz,
            "f_hi_hz": g.f_hi_hz,
            "rms_ratio": ratio,
            "rel_rms_diff": rel,
            "snr": snr,
            "judged": judged,
        }
        if judged and _gain_judged(g, config.check_tolerance):
            log.warning(
                "trial %s: %s accelerometer vs displacement'' gain %.4f (tolerance %.3g)",
                stem,
                name,
                g.gain,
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
            "method": "gain |P(d2 disp, acc)| / P(d2 disp) over the coherent bins (>= 0.98) "
            "of the band; relative RMS difference in a zero-phase Butterworth(4) band",
            "band_hz": list(band),
            "tolerance": config.check_tolerance,
            "lowpass_hz": config.check_lowpass_hz,
            "min_snr": config.check_min_snr,
            "channels": check,
        },
    )
    return (absolute, consistency), tuple(flags)


def load_cell_checks(
    trial: Trial, t: np.ndarray, fs: float, config: ReconstructConfig
) -> tuple[ProcessingStep, tuple[QualityFlag, ...]]:
    """Each tendon load cell's dynamic tension (times its ``direction``) against the
    mean of the others' (:func:`band_gain` over :func:`check_window`): the tendons
    share the control force equally, so the gain is 1. With two load cells the pair
    disagrees and the flag (on the second's topic) cannot say which is off; both
    mark the same cells (the experiment's control force)."""
    names = sorted(
        (n for n in trial.daq if n.startswith("tendon") and n.endswith("_force")),
        key=lambda n: (len(n), n),
    )
    evaluate = check_window(t)
    band = (GAIN_BAND_LO_HZ, config.check_lowpass_hz)
    signals = {}
    for n in names:
        direction = trial.info(n).direction
        if direction in (1.0, -1.0):
            signals[n] = np.asarray(trial.daq[n], dtype=float) * float(direction)
    gains: dict[str, dict[str, float]] = {}
    flags: list[QualityFlag] = []
    if len(signals) >= 2:
        checked = list(signals)[1:] if len(signals) == 2 else list(signals)
        for n in checked:
            others = np.mean([x for m, x in signals.items() if m != n], axis=0)
            g = band_gain(others, signals[n], fs, band, evaluate)
            gains[n] = {"gain": g.gain, "n_bins": g.n_bins}
            if _gain_judged(g, config.check_tolerance):
                flags.append(
                    QualityFlag(
                        FlagKind.SENSOR_CONSISTENCY,
                        f"/daq/{n}",
                        float(t[evaluate][0]),
                        float(t[evaluate][-1]),
                        detail=f"load cell {n} against the other load cells: gain "
                        f"{g.gain:.4f} over {g.n_bins} coherent bins {g.f_lo_hz:.2f}-"
                        f"{g.f_hi_hz:.2f} Hz (allowed 1 +- {config.check_tolerance:.3g})"
                        + ("; one of the two is off" if len(signals) == 2 else ""),
                        values=(
                            ("gain", g.gain),
                            ("tolerance", config.check_tolerance),
                            ("n_bins", float(g.n_bins)),
                        ),
                    )
                )
    step = ProcessingStep(
        "load_cell_consistency",
        {
            "method": "gain of each load cell's direction x tension against the mean of "
            "the others' over the coherent bins of the band",
            "band_hz": list(band),
            "tolerance": config.check_tolerance,
            "channels": gains,
        },
    )
    return step, tuple(flags)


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


def tendon_stiffness_check(
    kin: Kinematics, model: IdentifiedModel, config: ReconstructConfig
) -> Kinematics:
    """The kinematics with the load cells' control force checked against
    ``k_h (x_a - x_c)`` (the identified tendon stiffness, the actuator transducer and
    the control floor's displacement; :func:`band_gain` over :func:`check_window`): a
    gain outside ``1 +- (check_tolerance + 3 stderr(k_h) / k_h)`` is a
    ``sensor_consistency`` flag on the first load cell's topic (the load cells
    together; it marks the experiment's control force), and step
    ``tendon_stiffness_consistency`` records the gain. Run by the day command after
    identification; unchanged where the trial has no actuator transducer or load cells,
    or the day's ``k_h`` was not identified (the nominal one has no standard error)."""
    se = model.stderr.get("tendon_horizontal_stiffness_N_per_m")
    kh = float(model.tendon_horizontal_stiffness_N_per_m)
    force_step = find_step(kin.steps, "control_force")
    cells = list(force_step.params.get("channels", ())) if force_step is not None else []
    if (
        kin.actuator_disp_m is None
        or not cells
        or not isinstance(se, int | float)
        or not (math.isfinite(se) and se > 0 and kh > 0)
    ):
        return kin
    c = model.control_floor
    t = kin.t_s
    fs = float(1.0 / np.median(np.diff(t)))
    stretch = np.asarray(kin.actuator_disp_m, float) - np.asarray(kin.rel_disp_m[:, c - 1], float)
    band = (GAIN_BAND_LO_HZ, config.check_lowpass_hz)
    g = band_gain(kh * stretch, np.asarray(kin.control_force_N, float), fs, band, check_window(t))
    tolerance = config.check_tolerance + 3.0 * float(se) / kh
    step = ProcessingStep(
        "tendon_stiffness_consistency",
        {
            "method": "gain of the load cells' control force against k_h (x_a - x_c) over "
            "the coherent bins of the band",
            "k_h_N_per_m": kh,
            "band_hz": list(band),
            "gain": g.gain,
            "n_bins": g.n_bins,
            "tolerance": tolerance,
        },
    )
    flags: tuple[QualityFlag, ...] = ()
    if _gain_judged(g, tolerance):
        flags = (
            QualityFlag(
                FlagKind.SENSOR_CONSISTENCY,
                f"/daq/{cells[0]}",
                float(t[check_window(t)][0]),
                float(t[check_window(t)][-1]),
                detail=f"the load cells' control force against k_h (x_a - x_{c}) with the "
                f"identified k_h {kh / 1e3:.1f} kN/m: gain {g.gain:.4f} over {g.n_bins} "
                f"coherent bins {g.f_lo_hz:.2f}-{g.f_hi_hz:.2f} Hz (allowed 1 +- "
                f"{tolerance:.3g})",
                values=(("gain", g.gain), ("tolerance", tolerance), ("n_bins", float(g.n_bins))),
            ),
        )
    return dataclasses.replace(kin, steps=(*kin.steps, step), flags=(*kin.flags, *flags))
