"""Signal cross-checks from the physics of the sensors, and the flags they raise.

- :func:`band_gain`: the transfer magnitude from one sensor to another in the band
  where they are coherent (the sensitivity checks of :mod:`.checks`: an accelerometer
  against the double-differentiated displacement at its place, a load cell against the
  other load cells of the trial);
- :func:`glitch_repair`: samples that change faster than the channel's anti-alias filter
  allows (``glitch`` flags with their times), replaced by linear interpolation between
  their neighbours, the repair recorded in the step and the flag;
- :func:`mains_lines`: 50/60 Hz lines and their harmonics above a channel's noise
  floor (``mains_line`` flags), with the optional notch (``[reconstruct] mains_notch``)
  that removes them and records what it removed;
- :func:`zero_drift`: a displacement's or a load cell's zero in the quiet window before
  the excitation against the record's last :attr:`ReconstructConfig.drift_tail_s`
  (``zero_drift`` flags).

The thresholds are the module's constants; what clean days give beside them is in
docs/outputs.md ("Quality flags from the cross-checks").
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.fft
import scipy.linalg
import scipy.signal
from numpy.lib.stride_tricks import sliding_window_view

from pipeline.data import UNIT_TO_SI, FlagKind, ProcessingStep, QualityFlag, Trial
from pipeline.reconstruct.signals import fill_nan

# ---------------------------------------------------------------- Welch spectra


@functools.lru_cache(maxsize=8)
def _welch_frame(nperseg: int, fs_hz: float) -> scipy.signal.ShortTimeFFT:
    """The frame ``scipy.signal.welch`` and ``csd`` build for ``nperseg`` (periodic
    Hann, half overlap, one-sided, density scaling): its window, hop and frequencies."""
    return scipy.signal.ShortTimeFFT(
        scipy.signal.get_window("hann", nperseg),
        nperseg - nperseg // 2,
        fs_hz,
        fft_mode="onesided",
        mfft=nperseg,
        scale_to="psd",
        phase_shift=None,
    )


def _linear_detrended(segments: np.ndarray) -> np.ndarray:
    """Each row of ``segments`` less its least-squares line, as
    ``scipy.signal.detrend(row, type="linear")`` removes it, to the bit: the same LAPACK
    least squares (``gelsd``, one right-hand side a segment, as scipy solves it) and the
    same ``A @ coef`` (a stacked ``matmul`` makes one matrix-vector product a segment,
    as scipy's does), without scipy's per-call overhead."""
    n = segments.shape[1]
    design = np.ones((n, 2))
    design[:, 0] = np.arange(1, n + 1, dtype=float) / n
    design_f = np.asfortranarray(design)  # gelsd's layout (C order for the matmul)
    gelsd, gelsd_lwork = scipy.linalg.get_lapack_funcs(("gelsd", "gelsd_lwork"), (design,))
    cond = float(np.finfo(float).eps)
    work, iwork, info = gelsd_lwork(n, 2, 1, cond)
    if info != 0:
        raise ValueError(f"gelsd work size query failed: {info}")
    lwork = int(work)
    coef = np.empty((segments.shape[0], 2, 1))
    for k, row in enumerate(segments):
        solution, _, _, info = gelsd(design_f, row[:, None], lwork, iwork, cond, False, False)
        if info != 0:
            raise ValueError(f"the linear detrend's least squares failed (gelsd info {info})")
        coef[k] = solution[:2]
    return np.asarray(segments - np.matmul(design, coef)[:, :, 0])


#: Segments detrended and transformed per call (a batch's temporaries: 16 MB for 4 s
#: segments at 1 kHz, whatever the record's length).
WELCH_BATCH_SEGMENTS = 512


def welch_segment_spectra(
    rows: Sequence[np.ndarray], fs_hz: float, nperseg: int
) -> tuple[np.ndarray, list[np.ndarray]]:
    """The segments' spectra that ``scipy.signal.welch`` and ``csd`` average
    (``nperseg``-sample periodic Hann segments at half overlap, a linear trend removed
    from each, density scaling), of every signal of ``rows`` (1-D, finite, of one
    length): the frequencies (Hz) and, per signal, its ``(frequency, segment)`` array.

    The segments are detrended and transformed :data:`WELCH_BATCH_SEGMENTS` at a time
    (one FFT call a batch, its temporaries bounded for a long record), with scipy's
    arithmetic: :func:`welch_power` and :func:`welch_cross` of them are ``welch`` and
    ``csd`` of the rows bit for bit, at a fraction of the cost of one ``welch`` call a
    signal (whose segment loop detrends and transforms one segment at a time). Memory:
    the spectra, as scipy's (16 bytes a sample a row).
    """
    frame = _welch_frame(int(nperseg), float(fs_hz))
    n_bins = nperseg // 2 + 1
    out = []
    for signal in rows:
        row = np.asarray(signal, dtype=float)
        n_seg = (row.size - nperseg // 2) // frame.hop
        segments = sliding_window_view(row, nperseg)[: n_seg * frame.hop : frame.hop]
        spectra = np.empty((n_bins, n_seg), dtype=complex)
        for k0 in range(0, n_seg, WELCH_BATCH_SEGMENTS):
            k1 = min(k0 + WELCH_BATCH_SEGMENTS, n_seg)
            detrended = _linear_detrended(np.ascontiguousarray(segments[k0:k1]))
            detrended *= frame.win
            spectra[:, k0:k1] = scipy.fft.rfft(detrended, n=nperseg, axis=-1).T
        out.append(spectra)
    return frame.f, out


def _segment_mean(per_segment: np.ndarray, nperseg: int) -> np.ndarray:
    """The one-sided segments' average as ``welch``/``csd`` take it: the bins other than
    0 (and Nyquist, for an even ``nperseg``) doubled (in place: ``per_segment`` is the
    caller's temporary), then the mean over the segments."""
    per_segment[1 : -1 if nperseg % 2 == 0 else None] *= 2
    return np.asarray(per_segment.mean(axis=-1))


def welch_power(spectra: np.ndarray, nperseg: int) -> np.ndarray:
    """``scipy.signal.welch`` of a signal from its :func:`welch_segment_spectra`."""
    return _segment_mean(spectra.real**2 + spectra.imag**2, nperseg)


def welch_cross(spectra_x: np.ndarray, spectra_y: np.ndarray, nperseg: int) -> np.ndarray:
    """``scipy.signal.csd(x, y)`` (``conj(X) Y`` averaged) from the two signals'
    :func:`welch_segment_spectra`."""
    return _segment_mean(spectra_y * spectra_x.conj(), nperseg)


# ------------------------------------------------------------------ transfer gain

#: Welch segment of the sensitivity checks (s; a quarter of a shorter record).
GAIN_SEGMENT_S = 4.0
#: Bins whose magnitude-squared coherence is below this are not used.
GAIN_MIN_COHERENCE = 0.98
#: Fewer coherent bins than this: the gain is not judged (NaN).
GAIN_MIN_BINS = 3
#: Lowest frequency of the sensitivity checks' band (Hz).
GAIN_BAND_LO_HZ = 0.5


@dataclass(frozen=True)
class BandGain:
    """The transfer magnitude ``|P_xy| / P_xx`` (weighted by ``P_xx``) over the
    ``n_bins`` coherent bins between ``f_lo_hz`` and ``f_hi_hz`` (NaN when too few)."""

    gain: float
    n_bins: int
    f_lo_hz: float
    f_hi_hz: float


def band_gain(
    x: np.ndarray,
    y: np.ndarray,
    fs_hz: float,
    band_hz: tuple[float, float],
    evaluate: np.ndarray,
    x_derivative: int = 0,
) -> BandGain:
    """The gain from ``x`` to ``y`` over the evaluated samples, in the bins of
    ``band_hz`` where their coherence is at least :data:`GAIN_MIN_COHERENCE`.

    ``x_derivative`` = 2 compares ``y`` with the second derivative of ``x``: the central
    second difference taken before the spectra (so that the window's leakage sees the
    same signal in both), its response ``(2 fs sin(pi f / fs))^2`` corrected to
    ``(2 pi f)^2`` bin by bin. The gain is ``sum |P_xy| c / sum P_xx c^2`` (``c`` the
    correction): the H1 estimate weighted by the input's power, so the strong bins
    around the modes count most; 1 for two sensors that agree.

    Samples missing in either signal (NaN: lost blocks, clipping; for ``x_derivative``
    = 2 every second difference that reaches one) are zeroed in both: the same mask on
    ``x`` and ``y = g x`` leaves their gain ``g``, where an interpolated gap in one of
    them would read as a sensitivity error (0.5 s of a clipped floor accelerometer in
    the strong motion: 0.959 against 1.000).
    """
    sel = np.flatnonzero(evaluate)
    nan = BandGain(float("nan"), 0, float("nan"), float("nan"))
    if sel.size < 64:
        return nan
    lo, hi = sel[0], sel[-1] + 1
    xs, bad_x = fill_nan(np.asarray(x, dtype=float))
    ys, bad_y = fill_nan(np.asarray(y[lo:hi], dtype=float))
    if x_derivative == 2:
        d2 = np.zeros_like(xs)
        d2[1:-1] = (xs[2:] - 2.0 * xs[1:-1] + xs[:-2]) * fs_hz * fs_hz
        xs = d2[lo:hi]
        reach = bad_x.copy()
        reach[1:] |= bad_x[:-1]
        reach[:-1] |= bad_x[1:]
        bad_x = reach
    elif x_derivative == 0:
        xs = xs[lo:hi]
    else:
        raise ValueError(f"x_derivative must be 0 or 2, got {x_derivative}")
    bad = bad_x[lo:hi] | bad_y
    if bad.any():
        xs = np.where(bad, 0.0, xs)
        ys = np.where(bad, 0.0, ys)
    nper = int(min(GAIN_SEGMENT_S * fs_hz, xs.size // 4))
    if nper < 32:
        return nan
    f, (sx, sy) = welch_segment_spectra((xs, ys), fs_hz, nper)
    pxx, pyy, pxy = welch_power(sx, nper), welch_power(sy, nper), welch_cross(sx, sy, nper)
    with np.errstate(divide="ignore", invalid="ignore"):
        coherence = np.abs(pxy) ** 2 / (pxx * pyy)
        c = np.ones_like(f)
        if x_derivative == 2:
            c[1:] = (np.pi * f[1:] / fs_hz) ** 2 / np.sin(np.pi * f[1:] / fs_hz) ** 2
    use = (f >= band_hz[0]) & (f <= band_hz[1]) & (coherence >= GAIN_MIN_COHERENCE)
    if use.sum() < GAIN_MIN_BINS:
        return nan
    gain = float(np.sum(np.abs(pxy[use]) * c[use]) / np.sum(pxx[use] * c[use] ** 2))
    return BandGain(gain, int(use.sum()), float(f[use].min()), float(f[use].max()))


# ------------------------------------------------------------------------ glitches

#: A sample's second difference beyond this many standard deviations of the quiet
#: noise's (above the filter's bound) is a glitch.
GLITCH_NOISE_SIGMAS = 8.0
#: The input's peak taken as this multiple of the channel's median-filtered peak.
GLITCH_PEAK_FACTOR = 1.5


@functools.lru_cache(maxsize=32)
def second_difference_gain(lowpass_hz: float, order: int, dt_s: float) -> float:
    """``integral |h(t + dt) - 2 h(t) + h(t - dt)| dt`` of the analog Butterworth's
    impulse response ``h`` (zero before the impulse): the largest second difference at
    step ``dt_s`` its output can have per unit of its input's peak
    (``|d2 y| <= gain * max |x|``, reached by the input of that kernel's signs); cached
    (every channel of a DAQ has the same filter)."""
    b, a = scipy.signal.butter(int(order), 2.0 * np.pi * float(lowpass_hz), analog=True)
    k = 64
    step = dt_s / k
    t = np.arange(0.0, 40.0 / float(lowpass_hz) + 2 * dt_s, step)
    _, h = scipy.signal.impulse((b, a), T=t)
    kernel = np.zeros(2 * k + 1)
    kernel[[0, k, 2 * k]] = 1.0, -2.0, 1.0
    return float(np.sum(np.abs(np.convolve(h, kernel))) * step)


def median_filter5(x: np.ndarray) -> np.ndarray:
    """``scipy.signal.medfilt(x, 5)`` of a 1-D float array without NaN (zero-padded at
    the ends), the same values: each sample's median of five picked by a network of
    elementwise minima and maxima (a median is one of its five samples; a minimum or
    maximum of two floats is one of them, exactly), about 9x faster than the rank
    filter (60 000 samples: 0.23 ms against 2.2 ms; without scipy's warning for a record
    shorter than five samples)."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"median_filter5: a 1-D array, got shape {x.shape}")
    n = x.size
    padded = np.zeros(n + 4)
    padded[2:-2] = x
    a, b, c, d, e = (padded[i : i + n] for i in range(5))
    # the median of five: the median of c and of the middle two of a, b, d, e's four
    # (the larger of the pairs' minima, the smaller of their maxima)
    low = np.maximum(np.minimum(a, b), np.minimum(d, e))
    high = np.minimum(np.maximum(a, b), np.maximum(d, e))
    lower = np.minimum(low, high)
    np.maximum(low, high, out=high)
    np.minimum(high, c, out=high)
    return np.maximum(lower, high, out=high)


@dataclass(frozen=True)
class GlitchResult:
    """One channel's glitch check: the repaired samples (the input itself when none
    were), the repaired sample indices, the bound (SI) and the largest second difference
    over it."""

    x: np.ndarray
    repaired: np.ndarray
    bound: float
    max_ratio: float


def glitch_repair(
    x: np.ndarray, quiet: np.ndarray, fs_hz: float, lowpass_hz: float, order: int
) -> GlitchResult:
    """Find and repair the samples of ``x`` (SI, as recorded) that change faster than
    the anti-alias Butterworth ``(lowpass_hz, order)`` allows.

    The bound on ``|x[n+1] - 2 x[n] + x[n-1]|`` is :func:`second_difference_gain` times
    the input's peak (:data:`GLITCH_PEAK_FACTOR` times the largest excursion of the
    5-sample median-filtered record from its quiet median, which no glitch of one or two
    samples moves), plus :data:`GLITCH_NOISE_SIGMAS` standard deviations of the quiet
    data's second difference (noise, quantisation). Where it is exceeded, the samples
    off the median-filtered record by more than half the bound are glitches; they are
    replaced by linear interpolation between the nearest good samples.
    """
    xf = np.asarray(x, dtype=float)
    good = np.isfinite(xf)
    filled, _ = fill_nan(xf)
    med = median_filter5(filled)
    q = quiet & good
    zero = float(np.median(filled[q])) if q.any() else 0.0
    peak = float(np.max(np.abs(med[good] - zero))) if good.any() else 0.0
    d2 = np.zeros_like(filled)
    d2[1:-1] = filled[2:] - 2.0 * filled[1:-1] + filled[:-2]
    qd = d2[1:-1][q[1:-1] & good[2:] & good[:-2]]
    noise = float(np.std(qd)) if qd.size > 1 else 0.0
    gain = second_difference_gain(lowpass_hz, order, 1.0 / fs_hz)
    bound = gain * GLITCH_PEAK_FACTOR * peak + GLITCH_NOISE_SIGMAS * noise
    empty = np.zeros(0, dtype=int)
    if bound <= 0.0:
        return GlitchResult(x, empty, bound, float("nan"))
    if good.all():  # every second difference reads good samples (the common case)
        d2_ok = np.abs(d2)
    else:
        d2_ok = np.where(good & np.roll(good, 1) & np.roll(good, -1), np.abs(d2), 0.0)
    d2_ok[[0, -1]] = 0.0
    max_ratio = float(d2_ok.max() / bound)
    if max_ratio <= 1.0:
        return GlitchResult(x, empty, bound, max_ratio)
    near = np.zeros(filled.size, dtype=bool)
    for i in np.flatnonzero(d2_ok > bound):
        near[max(i - 2, 0) : i + 3] = True
    bad = near & good & (np.abs(filled - med) > 0.5 * bound)
    if not bad.any():  # a step, not a spike: flagged, nothing repaired
        return GlitchResult(x, empty, bound, max_ratio)
    idx = np.arange(filled.size)
    keep = good & ~bad
    out = np.array(x, copy=True)
    out[bad] = np.interp(idx[bad], idx[keep], xf[keep])
    return GlitchResult(out, np.flatnonzero(bad), bound, max_ratio)


def _glitch_flag(name: str, unit_si: str, t: np.ndarray, r: GlitchResult) -> QualityFlag:
    times = t[r.repaired] if r.repaired.size else np.zeros(0)
    listed = ", ".join(f"{v:.3f}" for v in times[:5]) + (" ..." if times.size > 5 else "")
    what = (
        f"{r.repaired.size} samples replaced by linear interpolation at t = {listed} s"
        if r.repaired.size
        else "no isolated samples to repair (a step)"
    )
    return QualityFlag(
        FlagKind.GLITCH,
        f"/daq/{name}",
        float(times[0]) if times.size else None,
        float(times[-1]) if times.size else None,
        count=int(r.repaired.size),
        detail=f"second difference {r.max_ratio:.3g} x the anti-alias filter's bound "
        f"{r.bound:.4g} {unit_si}: {what}",
        values=(
            ("max_ratio", r.max_ratio),
            ("bound_si", r.bound),
            ("n_repaired", float(r.repaired.size)),
            *((f"t{i}_s", float(v)) for i, v in enumerate(times[:5])),
        ),
    )


#: SI units of the DAQ channels' quantities, for the flags' text.
_SI_UNIT = {"displacement": "m", "acceleration": "m/s^2", "velocity": "m/s", "force": "N"}


def _checked_channels(trial: Trial) -> list[str]:
    """The DAQ channels the signal checks look at: displacements, accelerations and
    load cells that describe their anti-alias filter."""
    out = []
    for name in trial.daq:
        info = trial.info(name)
        if info.quantity not in ("displacement", "acceleration", "force"):
            continue
        if not name.startswith(("base_", "floor", "tendon")):
            continue
        out.append(name)
    return out


def repair_glitches(
    trial: Trial, quiet: np.ndarray
) -> tuple[Trial, ProcessingStep, tuple[QualityFlag, ...]]:
    """The trial with every checked channel's glitches repaired (:func:`glitch_repair`),
    the ``glitch_repair`` step and a ``glitch`` flag per channel that had any."""
    fs = trial.daq_rate_hz
    daq: dict[str, np.ndarray] = dict(trial.daq)
    flags: list[QualityFlag] = []
    per_channel: dict[str, dict[str, float | list[float]]] = {}
    for name in _checked_channels(trial):
        info = trial.info(name)
        if info.lowpass_hz is None or info.lowpass_order is None:
            continue
        r = glitch_repair(daq[name], quiet, fs, info.lowpass_hz, info.lowpass_order)
        per_channel[name] = {"bound_si": r.bound, "max_ratio": r.max_ratio}
        if r.max_ratio > 1.0:
            per_channel[name]["repaired_t_s"] = [float(v) for v in trial.t_s[r.repaired]]
            flags.append(_glitch_flag(name, _SI_UNIT.get(info.quantity or "", ""), trial.t_s, r))
            daq[name] = np.asarray(r.x, dtype=np.asarray(trial.daq[name]).dtype)
    step = ProcessingStep(
        "glitch_repair",
        {
            "method": "second difference against the anti-alias Butterworth's bound "
            "(its impulse response's second-difference L1 norm x 1.5 x the median-filtered "
            f"peak + {GLITCH_NOISE_SIGMAS:g} quiet sd); glitches linearly interpolated",
            "channels": per_channel,
        },
    )
    if flags:
        trial = dataclasses.replace(trial, daq=daq)
    return trial, step, tuple(flags)


# ---------------------------------------------------------------------- mains lines

#: The mains frequencies and the harmonics checked (Hz).
MAINS_HZ = (50.0, 60.0)
MAINS_HARMONICS = 3
#: A line whose power density is this many times the floor around it is flagged.
MAINS_MAX_RATIO = 30.0
#: Welch segment of the line check (s): 1 Hz bins.
MAINS_SEGMENT_S = 1.0


@dataclass(frozen=True)
class MainsLine:
    """One line: frequency, RMS amplitude in SI above the floor, and its peak density
    over the floor's (the median density 3-10 Hz either side)."""

    f_hz: float
    amplitude_rms_si: float
    ratio: float


def mains_lines(x: np.ndarray, fs_hz: float) -> list[MainsLine]:
    """Every mains line and harmonic below 0.45 ``fs_hz`` in ``x`` (all checked, the
    flagging is the caller's: ``ratio`` > :data:`MAINS_MAX_RATIO`)."""
    xs, _ = fill_nan(np.asarray(x, dtype=float))
    nper = int(min(MAINS_SEGMENT_S * fs_hz, xs.size // 4))
    f, (spectra,) = welch_segment_spectra((xs,), fs_hz, nper)
    p = welch_power(spectra, nper)
    df = float(f[1] - f[0])
    out = []
    for f0, line, side in _line_bins(nper, float(fs_hz)):
        floor = float(np.median(p[side]))
        power = float(np.sum(np.maximum(p[line] - floor, 0.0)) * df)
        ratio = float(np.max(p[line]) / floor) if floor > 0 else float("inf")
        out.append(MainsLine(f0, math.sqrt(power), ratio))
    return out


@functools.lru_cache(maxsize=8)
def _line_bins(nperseg: int, fs_hz: float) -> tuple[tuple[float, np.ndarray, np.ndarray], ...]:
    """The lines :func:`mains_lines` checks on the ``nperseg``-sample Welch bins at
    ``fs_hz``, in order: ``(f0, the line's bins, its floor's bins)`` (read-only
    indices), a line without a bin or with fewer than 3 floor bins left out. The floor
    bins lie 3-10 Hz either side, none within 1.5 bins of any line. Made once a
    segment length (every channel of a trial has the same)."""
    f = _welch_frame(nperseg, fs_hz).f
    df = float(f[1] - f[0])
    near_a_line = np.any([np.abs(f - o) <= 1.5 * df for o in _all_lines(fs_hz)], axis=0)
    out = []
    for base in MAINS_HZ:
        for h in range(1, MAINS_HARMONICS + 1):
            f0 = base * h
            if f0 > 0.45 * fs_hz:
                continue
            line = np.abs(f - f0) <= 1.5 * df
            side = (np.abs(f - f0) >= 3.0) & (np.abs(f - f0) <= 10.0) & ~near_a_line
            if not line.any() or side.sum() < 3:
                continue
            bins = (np.flatnonzero(line), np.flatnonzero(side))
            for b in bins:
                b.flags.writeable = False
            out.append((f0, *bins))
    return tuple(out)


def _all_lines(fs_hz: float) -> list[float]:
    return [b * h for b in MAINS_HZ for h in range(1, MAINS_HARMONICS + 1) if b * h < fs_hz / 2]


def notch_lines(x: np.ndarray, fs_hz: float, lines: list[MainsLine]) -> np.ndarray:
    """``x`` with each line removed by a zero-phase notch (``iirnotch``, Q 30)."""
    y, bad = fill_nan(np.asarray(x, dtype=float))
    for line in lines:
        b, a = scipy.signal.iirnotch(line.f_hz, 30.0, fs=fs_hz)
        y = scipy.signal.filtfilt(b, a, y)
    y = np.asarray(y, dtype=np.asarray(x).dtype)
    y[bad] = np.nan
    return y


def mains_check(trial: Trial, notch: bool) -> tuple[Trial, ProcessingStep, tuple[QualityFlag, ...]]:
    """A ``mains_line`` flag for every checked channel with a line above
    :data:`MAINS_MAX_RATIO` times its floor (amplitude in engineering units of the
    channel); with ``notch`` the lines are removed from the trial's channel and the
    step records what was removed."""
    fs = trial.daq_rate_hz
    daq: dict[str, np.ndarray] = dict(trial.daq)
    flags = []
    largest: dict[str, float] = {}
    removed: dict[str, list[dict[str, float]]] = {}
    for name in _checked_channels(trial):
        info = trial.info(name)
        lines = mains_lines(daq[name], fs)
        largest[name] = max((ln.ratio for ln in lines), default=float("nan"))
        strong = [ln for ln in lines if ln.ratio > MAINS_MAX_RATIO]
        if not strong:
            continue
        to_unit = _si_to_unit(info.unit)
        text = ", ".join(
            f"{ln.f_hz:g} Hz {ln.amplitude_rms_si * to_unit:.3g} {info.unit} rms "
            f"({ln.ratio:.3g} x the floor)"
            for ln in strong
        )
        if notch:
            daq[name] = notch_lines(daq[name], fs, strong)
            removed[name] = [
                {"f_hz": ln.f_hz, "amplitude_rms": ln.amplitude_rms_si * to_unit} for ln in strong
            ]
        top = max(strong, key=lambda ln: ln.ratio)
        flags.append(
            QualityFlag(
                FlagKind.MAINS_LINE,
                f"/daq/{name}",
                detail=f"mains lines {text} (allowed {MAINS_MAX_RATIO:g} x)"
                + ("; removed by the notch" if notch else ""),
                values=(
                    ("f_hz", top.f_hz),
                    ("amplitude_rms", top.amplitude_rms_si * to_unit),
                    ("ratio", top.ratio),
                    ("max_ratio", MAINS_MAX_RATIO),
                    ("notched", float(notch)),
                ),
            )
        )
    step = ProcessingStep(
        "mains_lines",
        {
            "method": "Welch 1 s, line density over the median 3-10 Hz either side",
            "lines_hz": _all_lines(fs),
            "max_ratio": MAINS_MAX_RATIO,
            "largest_ratio": largest,
            "notch": notch,
            "removed": removed,
        },
    )
    if removed:
        trial = dataclasses.replace(trial, daq=daq)
    return trial, step, tuple(flags)


def _si_to_unit(unit: str) -> float:
    """Factor from SI to the channel's engineering ``unit``."""
    return 1.0 / UNIT_TO_SI[unit] if unit in UNIT_TO_SI else 1.0


# --------------------------------------------------------------------------- drift

#: A displacement's zero that moves more than this between the quiet windows (m).
DRIFT_MAX_DISP_M = 0.1e-3
#: A load cell's zero that moves more than this (N).
DRIFT_MAX_FORCE_N = 10.0
#: The window at the record's end whose Blackman-weighted mean is the zero after (s):
#: its main lobe (+-1.2 Hz) leaves out a structure still ringing at its modes.
DRIFT_TAIL_S = 2.5
#: The check is judged only when the table is at rest in that window: the base
#: accelerometer's RMS there at most this multiple of its quiet-window RMS.
DRIFT_TABLE_QUIET_FACTOR = 3.0


def _weighted_mean(x: np.ndarray) -> float:
    w = np.blackman(x.size)
    ok = np.isfinite(x)
    return float(np.sum(w[ok] * x[ok]) / np.sum(w[ok]))


def zero_drift(trial: Trial, quiet: np.ndarray) -> tuple[ProcessingStep, tuple[QualityFlag, ...]]:
    """``zero_drift`` flags: each floor's displacement relative to the base (a moving
    table moves both) and each load cell, the Blackman-weighted mean over the record's
    last :data:`DRIFT_TAIL_S` against the quiet-window median, beyond
    :data:`DRIFT_MAX_DISP_M` or :data:`DRIFT_MAX_FORCE_N`; judged only where the
    table is at rest at the end (:data:`DRIFT_TABLE_QUIET_FACTOR`)."""
    t = trial.t_s
    tail = t >= t[-1] - DRIFT_TAIL_S
    params: dict[str, Any] = {
        "method": "Blackman-weighted mean of the last tail_s against the quiet-window median",
        "tail_s": DRIFT_TAIL_S,
        "limits_si": {"displacement": DRIFT_MAX_DISP_M, "force": DRIFT_MAX_FORCE_N},
    }
    table = np.asarray(trial.daq["base_acc"], dtype=float) if "base_acc" in trial.daq else None
    if table is not None and tail.sum() >= 10 and quiet.sum() >= 10:
        table = table - np.nanmedian(table[quiet])
        rest = _rms(table[tail]) / _rms(table[quiet])
        params["table_rms_ratio"] = rest
        if not rest <= DRIFT_TABLE_QUIET_FACTOR:
            params["judged"] = False
            params["reason"] = "the table is not at rest at the end of the record"
            return ProcessingStep("zero_drift", params), ()
    signals: dict[str, tuple[np.ndarray, float, str, float]] = {}
    base = np.asarray(trial.daq["base_disp"], dtype=float) if "base_disp" in trial.daq else None
    for name, x in trial.daq.items():
        info = trial.info(name)
        if name.startswith("floor") and info.quantity == "displacement" and base is not None:
            signals[name] = (np.asarray(x, dtype=float) - base, DRIFT_MAX_DISP_M, "mm", 1e3)
        elif name.startswith("tendon") and info.quantity == "force":
            signals[name] = (np.asarray(x, dtype=float), DRIFT_MAX_FORCE_N, "kN", 1e-3)
    flags = []
    shifts: dict[str, float] = {}
    for name, (x, limit, unit, scale) in signals.items():
        xq, xt = x[quiet & np.isfinite(x)], x[tail]
        if xq.size < 10 or np.isfinite(xt).sum() < 10:
            continue
        shift = _weighted_mean(xt) - float(np.median(xq))
        shifts[name] = shift
        if abs(shift) > limit:
            what = "relative to the base " if unit == "mm" else ""
            flags.append(
                QualityFlag(
                    FlagKind.ZERO_DRIFT,
                    f"/daq/{name}",
                    float(t[quiet][0]),
                    float(t[-1]),
                    detail=f"{name}'s zero {what}moved {shift * scale:+.3g} {unit} between "
                    f"the quiet window before the start and the last {DRIFT_TAIL_S:g} s "
                    f"(allowed {limit * scale:g} {unit})",
                    values=(("shift_si", shift), ("limit_si", limit)),
                )
            )
    params["judged"] = True
    params["shifts_si"] = shifts
    return ProcessingStep("zero_drift", params), tuple(flags)


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def signal_checks(
    trial: Trial, quiet: np.ndarray, mains_notch: bool
) -> tuple[Trial, tuple[ProcessingStep, ...], tuple[QualityFlag, ...]]:
    """The trial's glitches repaired (:func:`repair_glitches`), its mains lines
    flagged and, with ``mains_notch``, removed (:func:`mains_check`), its zeros
    compared (:func:`zero_drift`): the trial the later phases read, the three steps
    and the flags."""
    trial, glitch_step, glitch_flags = repair_glitches(trial, quiet)
    trial, mains_step, mains_flags = mains_check(trial, mains_notch)
    drift_step, drift_flags = zero_drift(trial, quiet)
    return (
        trial,
        (glitch_step, mains_step, drift_step),
        (*glitch_flags, *mains_flags, *drift_flags),
    )
