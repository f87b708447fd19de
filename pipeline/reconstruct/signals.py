"""One-channel signal steps: NaN bridging, anti-alias compensation, the velocity chain
and drift removal.

- :func:`compensate_anti_alias` divides out the analog Butterworth anti-alias filter
  every DAQ channel went through ahead of the ADC (phase lag and magnitude droop);
- :func:`chain_velocity` is the lab's analog velocity chain done digitally (low-pass,
  then band-limited differentiator), causal or zero-phase;
- :func:`remove_linear_drift` removes a linear trend only when the record ends quiet.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import scipy.fft
import scipy.signal


def fill_nan(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linearly interpolate over NaN samples (edges held); return (filled, nan mask)."""
    bad = ~np.isfinite(x)
    if not bad.any():
        return x, bad
    good = ~bad
    if not good.any():
        return np.zeros_like(x), bad
    idx = np.arange(x.size)
    filled = x.copy()
    filled[bad] = np.interp(idx[bad], idx[good], x[good])
    return filled, bad


@functools.lru_cache(maxsize=16)
def _lowpass_sos_design(order: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """The digital Butterworth low-pass ``scipy.signal.butter(order, cutoff_hz,
    fs=fs_hz, output="sos")`` (bilinear, pre-warped), read-only, made once a design:
    every floor of every trial filters with the same few (a design costs about 3 ms,
    filtering a 20 s channel about 1 ms)."""
    sos = np.asarray(scipy.signal.butter(order, cutoff_hz, fs=fs_hz, output="sos"))
    sos.flags.writeable = False
    return sos


@functools.lru_cache(maxsize=16)
def _lowpass_sos_zi(order: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """``scipy.signal.sosfilt_zi`` of the design (its step response's steady state per
    unit input), read-only: one linear solve a section, made once a design instead of
    once a filtered channel (about 1 ms each)."""
    zi = np.asarray(scipy.signal.sosfilt_zi(_lowpass_sos_design(order, cutoff_hz, fs_hz)))
    zi.flags.writeable = False
    return zi


def lowpass_filtfilt(x: np.ndarray, order: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """``scipy.signal.sosfiltfilt(scipy.signal.butter(order, cutoff_hz, fs=fs_hz,
    output="sos"), x)`` of a 1-D
    ``x``, to the bit: the same odd extension by ``3 (2 n_sections + 1 - ...)`` samples
    (scipy's default ``padlen``), the same forward and backward ``sosfilt`` from the
    same initial conditions, with the design and its ``sosfilt_zi`` made once a design
    instead of once a call."""
    key = (int(order), float(cutoff_hz), float(fs_hz))
    sos, zi = _lowpass_sos_design(*key), _lowpass_sos_zi(*key)
    x = np.asarray(x)
    ntaps = 2 * sos.shape[0] + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    edge = 3 * ntaps
    if x.ndim != 1 or x.size <= edge:
        raise ValueError(
            f"lowpass_filtfilt: x must be 1-D and longer than {edge} samples (the odd "
            f"extension), got shape {x.shape}"
        )
    # scipy.signal's odd_ext, as sosfiltfilt makes it
    ext = np.concatenate(
        (2 * x[0:1] - x[edge:0:-1], x, 2 * x[-1:] - x[-2 : -(edge + 2) : -1]), axis=0
    )
    sos = sos.copy()  # sosfilt's buffers are writeable ones
    y, _ = scipy.signal.sosfilt(sos, ext, zi=zi * ext[0:1])
    y, _ = scipy.signal.sosfilt(sos, y[::-1], zi=zi * y[-1:])
    return np.asarray(y[::-1][edge:-edge])


@functools.lru_cache(maxsize=16)
def _chain_differentiator(diff_corner_hz: float, fs_hz: float) -> tuple[np.ndarray, ...]:
    """The chain's band-limited differentiator ``s / (1 + s / w_d)`` by the bilinear
    transform, ``(b, a, lfilter_zi(b, a))``, read-only, made once a design (scipy's
    ``bilinear`` costs about 8 ms)."""
    wd = 2.0 * np.pi * diff_corner_hz
    b, a = scipy.signal.bilinear([1.0, 0.0], [1.0 / wd, 1.0], fs=fs_hz)
    out = (np.asarray(b), np.asarray(a), np.asarray(scipy.signal.lfilter_zi(b, a)))
    for arr in out:
        arr.flags.writeable = False
    return out


def rms(x: np.ndarray) -> float:
    """Root mean square of ``x``; NaN for an empty array."""
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


# ------------------------------------------------------------ anti-alias compensation


def analog_butterworth_response(f_hz: np.ndarray, lowpass_hz: float, order: int) -> np.ndarray:
    """Complex response at ``f_hz`` (Hz) of the analog Butterworth low-pass of corner
    ``lowpass_hz`` and ``order`` (``scipy.signal.butter(order, 2 pi lowpass_hz,
    analog=True)``): the anti-alias filter a DAQ channel's metadata describe. Divided
    out of the samples by :func:`anti_alias_correction` and out of the actuator's
    measured frequency response by identification."""
    b, a = scipy.signal.butter(int(order), 2.0 * np.pi * float(lowpass_hz), analog=True)
    _, h = scipy.signal.freqs(b, a, worN=2.0 * np.pi * np.asarray(f_hz, dtype=float))
    return np.asarray(h)


def anti_alias_correction(
    f_hz: np.ndarray,
    lowpass_hz: float,
    order: int,
    pass_fraction: float = 0.5,
    stop_fraction: float = 0.8,
) -> np.ndarray:
    """Frequency response that undoes an analog Butterworth, tapered off smoothly.

    With ``H(jw)`` the analog Butterworth (:func:`analog_butterworth_response`) and
    ``w(f)`` a weight equal to 1 below ``pass_fraction * fc``, 0 above
    ``stop_fraction * fc`` and a raised cosine between, the correction is

    .. math:: C(f) = \\exp\\left(-w(f) \\left[\\ln|H| + j \\arg H\\right]\\right),

    i.e. exactly ``1 / H`` in the pass band, exactly 1 above the taper, and a smooth
    blend of log-magnitude and (unwrapped) phase in between.

    Parameters
    ----------
    f_hz
        Non-negative frequencies (Hz), increasing.
    lowpass_hz, order
        The analog filter's cutoff (Hz) and order.
    pass_fraction, stop_fraction
        Taper edges as fractions of ``lowpass_hz``.

    Returns
    -------
    numpy.ndarray
        Complex correction at ``f_hz``.
    """
    if not (lowpass_hz > 0 and order >= 1):
        raise ValueError(
            f"anti-alias filter needs lowpass_hz > 0 and order >= 1, got {lowpass_hz}, {order}"
        )
    h = analog_butterworth_response(f_hz, lowpass_hz, order)
    f1 = pass_fraction * lowpass_hz
    f2 = stop_fraction * lowpass_hz
    w = np.clip((f2 - f_hz) / (f2 - f1), 0.0, 1.0)
    w = 0.5 - 0.5 * np.cos(np.pi * w)
    log_h = np.log(np.abs(h)) + 1j * np.unwrap(np.angle(h))
    return np.exp(-w * log_h)


@functools.lru_cache(maxsize=1)
def _correction_on_grid(
    n_fft: int,
    fs_hz: float,
    lowpass_hz: float,
    order: int,
    pass_fraction: float,
    stop_fraction: float,
) -> np.ndarray:
    """:func:`anti_alias_correction` on the bins of an ``n_fft``-sample real FFT at
    ``fs_hz``, read-only, held for the next channel of the same length and filter (a
    trial's DAQ channels share both, so it is computed once a trial instead of once a
    channel; one spectrum held, the size of one channel in double)."""
    f = np.fft.rfftfreq(n_fft, 1.0 / fs_hz)
    correction = anti_alias_correction(f, lowpass_hz, order, pass_fraction, stop_fraction)
    correction.flags.writeable = False
    return correction


def compensate_anti_alias(
    x: np.ndarray,
    fs_hz: float,
    lowpass_hz: float,
    order: int,
    pass_fraction: float = 0.5,
    stop_fraction: float = 0.8,
    pad_s: float = 0.5,
) -> np.ndarray:
    """Undo an analog Butterworth anti-alias filter offline (zero-padded FFT).

    The record is padded on both sides by ``pad_s`` seconds (plus up to a fast FFT
    length) with a raised-cosine blend from the last sample back to the first, so the
    periodic extension has no step; it is multiplied by
    :func:`anti_alias_correction` in the frequency domain and cut back. NaN samples are
    linearly interpolated for the transform and are NaN again in the result.

    Parameters
    ----------
    x
        Samples, shape ``(n,)``.
    fs_hz
        Sample rate (Hz).
    lowpass_hz, order
        The analog Butterworth (from the channel metadata).
    pass_fraction, stop_fraction, pad_s
        See :class:`ReconstructConfig` (``aa_*``).

    Returns
    -------
    numpy.ndarray
        The compensated samples, shape ``(n,)``.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"compensate_anti_alias: x must be 1-D, got shape {x.shape}")
    filled, bad = fill_nan(x)
    if bad.all() or x.size < 2:
        return x.copy()
    n = x.size
    pad = max(round(pad_s * fs_hz), 16)
    n_fft = scipy.fft.next_fast_len(n + 2 * pad, real=True)
    n_gap = n_fft - n  # padding samples between the end and the (wrapped) start
    ramp = 0.5 - 0.5 * np.cos(np.pi * (np.arange(1, n_gap + 1) / (n_gap + 1)))
    gap = filled[-1] + (filled[0] - filled[-1]) * ramp
    # layout: [data, gap] is one period; the gap joins the end back to the start
    y = np.concatenate([filled, gap])
    spec = np.fft.rfft(y)
    spec *= _correction_on_grid(n_fft, fs_hz, lowpass_hz, order, pass_fraction, stop_fraction)
    out = np.fft.irfft(spec, n_fft)[:n]
    out[bad] = np.nan
    return out


# --------------------------------------------------------------- differentiator chain


def chain_velocity(
    disp_m: np.ndarray,
    fs_hz: float,
    lowpass_hz: float = 30.0,
    lowpass_order: int = 2,
    diff_corner_hz: float = 100.0,
    zero_phase: bool = False,
) -> np.ndarray:
    """Velocity by the lab's analog chain done digitally: low-pass, then differentiate.

    Causal (``zero_phase=False``, what a real-time controller sees): a digital
    Butterworth low-pass (``scipy.signal.butter``, bilinear with pre-warping) followed
    by the band-limited differentiator ``s / (1 + s / w_d)``, ``w_d = 2 pi
    diff_corner_hz``, discretised by the bilinear transform; both start in steady
    state at the first sample. Zero-phase (offline): the same low-pass forward and
    backward (``sosfiltfilt``: magnitude squared, no phase) followed by a central
    difference (exact phase, magnitude ``sin(wT)/T``); ``diff_corner_hz`` is unused.

    Parameters
    ----------
    disp_m
        Relative displacement (m), shape ``(n,)``; NaN samples are interpolated for the
        filters and NaN in the result.
    fs_hz
        Sample rate (Hz).
    lowpass_hz, lowpass_order, diff_corner_hz
        The chain (see :class:`ReconstructConfig`).
    zero_phase
        Offline zero-phase version instead of the causal one.

    Returns
    -------
    numpy.ndarray
        Velocity (m/s), shape ``(n,)``.
    """
    nyq = 0.5 * fs_hz
    if not 0 < lowpass_hz < nyq:
        raise ValueError(f"chain_velocity: lowpass_hz must be in (0, {nyq}), got {lowpass_hz}")
    x, bad = fill_nan(np.asarray(disp_m, dtype=float))
    design = (int(lowpass_order), float(lowpass_hz), float(fs_hz))
    if zero_phase:
        y = lowpass_filtfilt(x, *design)
        v = np.gradient(y, 1.0 / fs_hz)
    else:
        if not diff_corner_hz > 0:
            raise ValueError(f"chain_velocity: diff_corner_hz must be > 0, got {diff_corner_hz}")
        zi = _lowpass_sos_zi(*design) * x[0]
        y, _ = scipy.signal.sosfilt(_lowpass_sos_design(*design).copy(), x, zi=zi)
        b, a, zi_unit = _chain_differentiator(float(diff_corner_hz), float(fs_hz))
        v, _ = scipy.signal.lfilter(b, a, y, zi=zi_unit * y[0])
    v = np.asarray(v, dtype=float)
    v[bad] = np.nan
    return v


# ------------------------------------------------------------------------------ drift


def remove_linear_drift(
    x: np.ndarray,
    t_s: np.ndarray,
    quiet: np.ndarray,
    tail: np.ndarray,
    quiet_factor: float = 3.0,
    min_samples: int = 50,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Remove a linear trend estimated from the pre-start and a final quiet segment.

    The trend is the line through (median time, median value) of the pre-start samples
    ``quiet`` and of the final samples ``tail``. It is applied only if ``tail`` has at
    least ``min_samples`` valid samples and is quiet: its standard deviation is at most
    ``quiet_factor`` times that of the pre-start data (a structure still ringing is not
    at rest, and its mean says nothing about drift). Otherwise ``x`` is returned
    unchanged. The response itself is never filtered.

    Returns
    -------
    x_corrected, info
        ``info`` has ``applied`` (bool), ``slope_m_per_s`` and a ``reason`` when not
        applied.
    """
    xq = x[quiet & np.isfinite(x)]
    xt = x[tail & np.isfinite(x)]
    if xq.size < min_samples or xt.size < min_samples:
        return x, {"applied": False, "reason": "no final quiet segment", "slope_m_per_s": 0.0}
    s_pre = float(np.std(xq))
    s_tail = float(np.std(xt))
    if s_tail > quiet_factor * s_pre:
        return x, {
            "applied": False,
            "reason": f"final segment not quiet (std {s_tail:.3g} vs pre-start {s_pre:.3g})",
            "slope_m_per_s": 0.0,
        }
    tq = float(np.median(t_s[quiet & np.isfinite(x)]))
    tt = float(np.median(t_s[tail & np.isfinite(x)]))
    mq = float(np.median(xq))
    mt = float(np.median(xt))
    slope = (mt - mq) / (tt - tq)
    return x - (mq + slope * (t_s - tq)), {"applied": True, "slope_m_per_s": slope}
