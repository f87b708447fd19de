"""Reconstruct stage: a trial's DAQ channels to relative kinematics per floor.

The stage turns an ingested :class:`~pipeline.data.Trial` into
:class:`~pipeline.data.Kinematics`: relative displacement, relative velocity (several
estimates) and absolute acceleration per floor, the base acceleration, the actuator
displacement and the horizontal control force, all on the DAQ time base.

What it does, in order (each step leaves a :class:`~pipeline.data.ProcessingStep`):

1. **Quiet window and offsets.** Samples before the ``start`` event (``t < 0``, minus a
   short guard) are the quiet data. Every channel used has its quiet-data median
   removed (a transducer's zero is never exact).
2. **Anti-alias compensation.** Every DAQ channel went through an analog Butterworth
   anti-alias filter ahead of the ADC (``lowpass_hz``, ``lowpass_order`` in the channel
   metadata). Offline its phase lag and magnitude droop are divided out in the
   frequency domain (:func:`compensate_anti_alias`), so the estimates line up with the
   physical motion. The analog velocity channels are kept as recorded (offset only).
3. **Relative displacement** ``floor<i>_disp - base_disp``, quiet median removed. The
   magnetostrictive transducers measure absolute position and do not drift, so no
   drift correction is needed in principle; with ``drift="auto"`` a linear trend is
   removed only when the record ends in a quiet segment (after the ``stop`` event,
   as quiet as the pre-start data), estimated from the medians of the pre-start and
   the final quiet segment (:func:`remove_linear_drift`). Real response is never
   high-passed.
4. **Relative velocity**, several ways (keys of ``Kinematics.velocity_estimates_m_s``):

   - ``chain_causal``: the lab's analog chain done digitally and causally, a
     Butterworth low-pass followed by the band-limited differentiator
     ``s / (1 + s / w_d)`` (bilinear transform), on the *uncompensated* relative
     displacement: what a real-time controller sees (:func:`chain_velocity`);
   - ``chain_zero_phase``: offline version, zero-phase low-pass (``sosfiltfilt``) of
     the compensated displacement and a central difference;
   - ``kalman_filtered`` / ``kalman_smoothed``: a Kalman filter per floor with state
     ``[relative displacement, relative velocity, accelerometer bias]``, input the
     relative acceleration (floor minus base accelerometer), measurement the relative
     displacement, exact discretisation at the DAQ rate (first-order hold of the
     input by default), noise covariances from the quiet data; then a
     Rauch-Tung-Striebel smoother that keeps the input term (:func:`kalman_velocity`).
     ``rel_vel_m_s`` is the smoothed estimate;
   - ``analog``: the lab's analog velocity channels as recorded (offset removed).

5. **Absolute acceleration** from the compensated accelerometers, with a consistency
   check against the second derivative of the compensated absolute displacement in a
   common band (ratio of RMS values, per floor and base); a channel at its noise level
   (band-limited RMS below ``check_min_snr`` times the quiet one) is recorded but not
   judged.
6. **Control force** from the tendon load cells:
   ``sum_j direction_j cos(theta) (T_j - T_j0)`` with ``T_j0`` the quiet-data median.

Samples that are NaN (lost blocks, clipping) stay NaN in the displacement and
acceleration outputs; the Kalman filter skips a missing measurement (prediction only)
and a missing input (zero input, process noise inflated by the input's variance), so
its velocity bridges short gaps. The chain estimates are NaN on the missing samples.

The production Kalman filter and smoother are compiled loops (numba); they implement
exactly the math of filterpy's ``KalmanFilter.predict``/``update`` (Joseph-form
covariance update) so the two agree to rounding (tested to 1e-9).
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.fft
import scipy.linalg
import scipy.signal
from numba import njit

from pipeline.config import ReconstructConfig
from pipeline.data import UNIT_TO_SI, Kinematics, ProcessingStep, Trial

log = logging.getLogger(__name__)


_TENDON_RE = re.compile(r"^tendon(\d+)_force$")


# ------------------------------------------------------------------------------ config


# -------------------------------------------------------------------- small helpers


def _fill_nan(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


# ------------------------------------------------------------ anti-alias compensation


def anti_alias_correction(
    f_hz: np.ndarray,
    lowpass_hz: float,
    order: int,
    pass_fraction: float = 0.5,
    stop_fraction: float = 0.8,
) -> np.ndarray:
    """Frequency response that undoes an analog Butterworth, tapered off smoothly.

    With ``H(jw)`` the analog Butterworth ``scipy.signal.butter(order, 2 pi fc,
    analog=True)`` and ``w(f)`` a weight equal to 1 below ``pass_fraction * fc``, 0 above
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
    b, a = scipy.signal.butter(order, 2.0 * np.pi * lowpass_hz, analog=True)
    _, h = scipy.signal.freqs(b, a, worN=2.0 * np.pi * np.asarray(f_hz, dtype=float))
    f1 = pass_fraction * lowpass_hz
    f2 = stop_fraction * lowpass_hz
    w = np.clip((f2 - f_hz) / (f2 - f1), 0.0, 1.0)
    w = 0.5 - 0.5 * np.cos(np.pi * w)
    log_h = np.log(np.abs(h)) + 1j * np.unwrap(np.angle(h))
    return np.exp(-w * log_h)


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
    filled, bad = _fill_nan(x)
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
    f = np.fft.rfftfreq(n_fft, 1.0 / fs_hz)
    spec *= anti_alias_correction(f, lowpass_hz, order, pass_fraction, stop_fraction)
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
    x, bad = _fill_nan(np.asarray(disp_m, dtype=float))
    sos = scipy.signal.butter(lowpass_order, lowpass_hz, fs=fs_hz, output="sos")
    if zero_phase:
        y = scipy.signal.sosfiltfilt(sos, x)
        v = np.gradient(y, 1.0 / fs_hz)
    else:
        if not diff_corner_hz > 0:
            raise ValueError(f"chain_velocity: diff_corner_hz must be > 0, got {diff_corner_hz}")
        zi = scipy.signal.sosfilt_zi(sos) * x[0]
        y, _ = scipy.signal.sosfilt(sos, x, zi=zi)
        wd = 2.0 * np.pi * diff_corner_hz
        b, a = scipy.signal.bilinear([1.0, 0.0], [1.0 / wd, 1.0], fs=fs_hz)
        zi_d = scipy.signal.lfilter_zi(b, a) * y[0]
        v, _ = scipy.signal.lfilter(b, a, y, zi=zi_d)
    v = np.asarray(v, dtype=float)
    v[bad] = np.nan
    return v


# ----------------------------------------------------------------------- Kalman filter


@dataclass(frozen=True)
class KalmanModel:
    """Discrete model of one floor: state ``[d, v, b]`` (m, m/s, m/s^2).

    Continuous model: ``d' = v``, ``v' = a_meas - b``, ``b' = w_b`` (random walk of
    intensity ``q_b``), with ``a_meas`` the measured relative acceleration. Discretised
    exactly at ``fs_hz``: ``x_k = F x_{k-1} + B u_k + noise`` where ``u_k`` is
    ``[a_{k-1}, a_k]`` (first-order hold) or ``[a_{k-1}]`` (zero-order hold).

    ``Q = acc_var g g^T + Q_b``: ``g = B 1`` is the response to a constant unit input
    over one step (the accelerometer noise, one independent value per step) and ``Q_b``
    the exact (Van Loan) covariance of the bias random walk. ``Qu[j] = B[:, j]
    B[:, j]^T`` is added times ``gap_acc_var`` for a missing input ``u_k[j]``.
    """

    F: np.ndarray  # (3, 3)
    B: np.ndarray  # (3, m)
    H: np.ndarray  # (3,): z = H x
    Q: np.ndarray  # (3, 3)
    Qu: np.ndarray  # (m, 3, 3)
    R: float  # m^2
    fs_hz: float
    hold: str
    acc_var_m2_s4: float
    bias_rw_m2_s5: float


def kalman_model(
    fs_hz: float,
    meas_var_m2: float,
    acc_var_m2_s4: float,
    bias_rw_m2_s5: float = 1e-7,
    hold: str = "foh",
) -> KalmanModel:
    """Exact discretisation of the displacement/velocity/bias model of one floor.

    Parameters
    ----------
    fs_hz
        Sample rate (Hz).
    meas_var_m2
        Variance of the relative-displacement measurement (m^2).
    acc_var_m2_s4
        Variance of one relative-acceleration input sample ((m/s^2)^2).
    bias_rw_m2_s5
        Bias random-walk intensity ((m/s^2)^2/s).
    hold
        ``"foh"`` (piecewise-linear input) or ``"zoh"`` (piecewise-constant).

    Returns
    -------
    KalmanModel
    """
    if not fs_hz > 0:
        raise ValueError(f"kalman_model: fs_hz must be > 0, got {fs_hz}")
    if not (meas_var_m2 > 0 and math.isfinite(meas_var_m2)):
        raise ValueError(f"kalman_model: meas_var_m2 must be finite and > 0, got {meas_var_m2}")
    if not (acc_var_m2_s4 >= 0 and math.isfinite(acc_var_m2_s4)):
        raise ValueError(
            f"kalman_model: acc_var_m2_s4 must be finite and >= 0, got {acc_var_m2_s4}"
        )
    if hold not in ("foh", "zoh"):
        raise ValueError(f"kalman_model: hold must be 'foh' or 'zoh', got {hold!r}")
    T = 1.0 / fs_hz
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]])
    Bc = np.array([[0.0], [1.0], [0.0]])
    n = 3
    # augmented exponential: [[A, B, 0], [0, 0, I/T], [0, 0, 0]] * T
    aug = np.zeros((n + 2, n + 2))
    aug[:n, :n] = A * T
    aug[:n, n : n + 1] = Bc * T
    aug[n, n + 1] = 1.0
    E = scipy.linalg.expm(aug)
    F = E[:n, :n]
    gam0 = E[:n, n]  # int_0^T e^{A tau} B d tau (zero-order hold)
    gam1 = E[:n, n + 1]  # response to the ramp part
    B = np.column_stack([gam0 - gam1, gam1]) if hold == "foh" else gam0[:, None].copy()
    g = B.sum(axis=1)
    # Van Loan: bias random walk, G = [0, 0, 1]^T
    Gq = np.zeros((n, n))
    Gq[2, 2] = bias_rw_m2_s5
    vl = np.zeros((2 * n, 2 * n))
    vl[:n, :n] = -A * T
    vl[:n, n:] = Gq * T
    vl[n:, n:] = A.T * T
    Ev = scipy.linalg.expm(vl)
    Qb = Ev[n:, n:].T @ Ev[:n, n:]
    Q = acc_var_m2_s4 * np.outer(g, g) + 0.5 * (Qb + Qb.T)
    Qu = np.stack([np.outer(B[:, j], B[:, j]) for j in range(B.shape[1])])
    return KalmanModel(
        F=F,
        B=B,
        H=np.array([1.0, 0.0, 0.0]),
        Q=Q,
        Qu=Qu,
        R=float(meas_var_m2),
        fs_hz=float(fs_hz),
        hold=hold,
        acc_var_m2_s4=float(acc_var_m2_s4),
        bias_rw_m2_s5=float(bias_rw_m2_s5),
    )


def kalman_inputs(acc_m_s2: np.ndarray, hold: str) -> np.ndarray:
    """Per-step input vectors ``u_k`` from acceleration samples (row 0 unused).

    ``"foh"``: ``u_k = [a_{k-1}, a_k]``; ``"zoh"``: ``u_k = [a_{k-1}]``. Shape ``(n, m)``.
    """
    a = np.asarray(acc_m_s2, dtype=float)
    prev = np.concatenate([[0.0], a[:-1]])
    if hold == "foh":
        return np.column_stack([prev, a])
    return prev[:, None].copy()


@njit(cache=True)
def _kf_kernel(z, u, F, B, H, R, Q, Qu, gap_var, x0, P0):  # pragma: no cover - compiled
    N = z.shape[0]
    n = F.shape[0]
    m = B.shape[1]
    xf = np.empty((N, n))
    Pf = np.empty((N, n, n))
    xp = np.empty((N, n))
    Pp = np.empty((N, n, n))
    x = x0.copy()
    P = P0.copy()
    xn = np.empty(n)
    tmp = np.empty((n, n))
    Pn = np.empty((n, n))
    PHT = np.empty(n)
    K = np.empty(n)
    IKH = np.empty((n, n))
    for k in range(N):
        if k > 0:
            # predict: x = F x + B u ; P = F P F^T + Q (+ gap terms)
            for i in range(n):
                s = 0.0
                for j in range(n):
                    s += F[i, j] * x[j]
                su = 0.0
                for j in range(m):
                    uj = u[k, j]
                    if not np.isnan(uj):
                        su += B[i, j] * uj
                xn[i] = s + su
            for i in range(n):
                x[i] = xn[i]
            for i in range(n):
                for j in range(n):
                    s = 0.0
                    for q in range(n):
                        s += F[i, q] * P[q, j]
                    tmp[i, j] = s
            for i in range(n):
                for j in range(n):
                    s = 0.0
                    for q in range(n):
                        s += tmp[i, q] * F[j, q]
                    qij = Q[i, j]
                    for jj in range(m):
                        if np.isnan(u[k, jj]):
                            qij += gap_var * Qu[jj, i, j]
                    Pn[i, j] = s + qij
            for i in range(n):
                for j in range(n):
                    P[i, j] = Pn[i, j]
        for i in range(n):
            xp[k, i] = x[i]
            for j in range(n):
                Pp[k, i, j] = P[i, j]
        zk = z[k]
        if not np.isnan(zk):
            # update (filterpy's math, Joseph form)
            hx = 0.0
            for i in range(n):
                hx += H[i] * x[i]
            y = zk - hx
            for i in range(n):
                s = 0.0
                for j in range(n):
                    s += P[i, j] * H[j]
                PHT[i] = s
            S = 0.0
            for i in range(n):
                S += H[i] * PHT[i]
            S += R
            SI = 1.0 / S
            for i in range(n):
                K[i] = PHT[i] * SI
            for i in range(n):
                x[i] = x[i] + K[i] * y
            for i in range(n):
                for j in range(n):
                    IKH[i, j] = (1.0 if i == j else 0.0) - K[i] * H[j]
            for i in range(n):
                for j in range(n):
                    s = 0.0
                    for q in range(n):
                        s += IKH[i, q] * P[q, j]
                    tmp[i, j] = s
            for i in range(n):
                for j in range(n):
                    s = 0.0
                    for q in range(n):
                        s += tmp[i, q] * IKH[j, q]
                    Pn[i, j] = s + K[i] * R * K[j]
            for i in range(n):
                for j in range(n):
                    P[i, j] = Pn[i, j]
        for i in range(n):
            xf[k, i] = x[i]
            for j in range(n):
                Pf[k, i, j] = P[i, j]
    return xf, Pf, xp, Pp


@njit(cache=True)
def _rts_kernel(xf, Pf, xp, Pp, F):  # pragma: no cover - compiled
    N = xf.shape[0]
    n = xf.shape[1]
    xs = xf.copy()
    Ps = Pf.copy()
    M = np.empty((n, n))
    X = np.empty((n, n))
    C = np.empty((n, n))
    dx = np.empty(n)
    D = np.empty((n, n))
    tmp = np.empty((n, n))
    for k in range(N - 2, -1, -1):
        # C = Pf[k] F^T Pp[k+1]^-1  <=>  Pp[k+1]^T C^T = F Pf[k]^T ; solve for X = C^T
        for i in range(n):
            for j in range(n):
                M[i, j] = Pp[k + 1, j, i]
                s = 0.0
                for q in range(n):
                    s += F[i, q] * Pf[k, j, q]
                X[i, j] = s
        # Gaussian elimination with partial pivoting
        for c in range(n):
            piv = c
            best = abs(M[c, c])
            for r in range(c + 1, n):
                if abs(M[r, c]) > best:
                    best = abs(M[r, c])
                    piv = r
            if piv != c:
                for j in range(n):
                    t = M[c, j]
                    M[c, j] = M[piv, j]
                    M[piv, j] = t
                    t = X[c, j]
                    X[c, j] = X[piv, j]
                    X[piv, j] = t
            for r in range(c + 1, n):
                f = M[r, c] / M[c, c]
                if f != 0.0:
                    for j in range(c, n):
                        M[r, j] -= f * M[c, j]
                    for j in range(n):
                        X[r, j] -= f * X[c, j]
        for c in range(n - 1, -1, -1):
            for j in range(n):
                s = X[c, j]
                for q in range(c + 1, n):
                    s -= M[c, q] * X[q, j]
                X[c, j] = s / M[c, c]
        for i in range(n):
            for j in range(n):
                C[i, j] = X[j, i]
        for i in range(n):
            dx[i] = xs[k + 1, i] - xp[k + 1, i]
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += C[i, j] * dx[j]
            xs[k, i] = xf[k, i] + s
        for i in range(n):
            for j in range(n):
                D[i, j] = Ps[k + 1, i, j] - Pp[k + 1, i, j]
        for i in range(n):
            for j in range(n):
                s = 0.0
                for q in range(n):
                    s += C[i, q] * D[q, j]
                tmp[i, j] = s
        for i in range(n):
            for j in range(n):
                s = 0.0
                for q in range(n):
                    s += tmp[i, q] * C[j, q]
                Ps[k, i, j] = Pf[k, i, j] + s
    return xs, Ps


@dataclass(frozen=True)
class KalmanResult:
    """Forward filter and RTS smoother output of one floor.

    ``x_*`` are ``(n, 3)``: columns displacement (m), velocity (m/s), bias (m/s^2);
    ``P_*`` are ``(n, 3, 3)``. ``x_prior``/``P_prior`` are the one-step predictions
    (including the input term ``B u``) that the smoother uses.
    """

    x_filtered: np.ndarray
    P_filtered: np.ndarray
    x_prior: np.ndarray
    P_prior: np.ndarray
    x_smoothed: np.ndarray
    P_smoothed: np.ndarray


def kalman_filter(
    z: np.ndarray,
    u: np.ndarray,
    model: KalmanModel,
    x0: np.ndarray,
    P0: np.ndarray,
    gap_acc_var: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run the compiled Kalman filter (filterpy's predict/update math).

    Step 0 updates ``x0, P0`` with ``z[0]``; step ``k >= 1`` predicts with ``u[k]`` then
    updates with ``z[k]``. A NaN ``z[k]`` skips the update; a NaN ``u[k, j]`` is taken
    as 0 and adds ``gap_acc_var * model.Qu[j]`` to that step's process noise.

    Returns
    -------
    x_filtered, P_filtered, x_prior, P_prior
    """
    z = np.ascontiguousarray(z, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    if u.shape != (z.size, model.B.shape[1]):
        raise ValueError(
            f"kalman_filter: u must have shape ({z.size}, {model.B.shape[1]}), got {u.shape}"
        )
    result: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] = _kf_kernel(
        z,
        u,
        np.ascontiguousarray(model.F),
        np.ascontiguousarray(model.B),
        np.ascontiguousarray(model.H),
        float(model.R),
        np.ascontiguousarray(model.Q),
        np.ascontiguousarray(model.Qu),
        float(gap_acc_var),
        np.array(x0, dtype=float),
        np.array(P0, dtype=float),
    )
    return result


def rts_smoother(
    x_filtered: np.ndarray,
    P_filtered: np.ndarray,
    x_prior: np.ndarray,
    P_prior: np.ndarray,
    F: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Compiled Rauch-Tung-Striebel smoother that keeps the input term.

    .. math::
        C_k = P_{k|k} F^T P_{k+1|k}^{-1}, \\quad
        x_{k|N} = x_{k|k} + C_k (x_{k+1|N} - x_{k+1|k}), \\quad
        P_{k|N} = P_{k|k} + C_k (P_{k+1|N} - P_{k+1|k}) C_k^T,

    with the priors ``x_{k+1|k} = F x_{k|k} + B u_{k+1}`` as stored by the forward
    pass (filterpy's ``rts_smoother`` recomputes them as ``F x`` and so drops ``B u``).

    Returns
    -------
    x_smoothed, P_smoothed
    """
    result: tuple[np.ndarray, np.ndarray] = _rts_kernel(
        np.ascontiguousarray(x_filtered),
        np.ascontiguousarray(P_filtered),
        np.ascontiguousarray(x_prior),
        np.ascontiguousarray(P_prior),
        np.ascontiguousarray(F, dtype=float),
    )
    return result


def rts_smoother_numpy(
    x_filtered: np.ndarray,
    P_filtered: np.ndarray,
    x_prior: np.ndarray,
    P_prior: np.ndarray,
    F: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Plain-NumPy reference of :func:`rts_smoother` (same equations, ``numpy.linalg.inv``,
    filterpy's formula with the stored priors); for tests and benchmarks."""
    xs = np.array(x_filtered, dtype=float)
    Ps = np.array(P_filtered, dtype=float)
    for k in range(xs.shape[0] - 2, -1, -1):
        C = Ps[k] @ F.T @ np.linalg.inv(P_prior[k + 1])
        xs[k] = xs[k] + C @ (xs[k + 1] - x_prior[k + 1])
        Ps[k] = Ps[k] + C @ (Ps[k + 1] - P_prior[k + 1]) @ C.T
    return xs, Ps


def kalman_velocity(
    rel_disp_m: np.ndarray,
    rel_acc_m_s2: np.ndarray,
    model: KalmanModel,
    vel_initial_std_m_s: float = 0.01,
    bias_initial_std_m_s2: float = 0.01,
    gap_acc_var: float | None = None,
) -> KalmanResult:
    """Kalman filter and input-aware RTS smoother of one floor.

    Parameters
    ----------
    rel_disp_m
        Measured relative displacement (m), ``(n,)``; NaN = no measurement.
    rel_acc_m_s2
        Measured relative acceleration (m/s^2), ``(n,)``; NaN = no input.
    model
        From :func:`kalman_model` at the samples' rate.
    vel_initial_std_m_s, bias_initial_std_m_s2
        Initial uncertainty of velocity and bias (initial mean 0; displacement starts at
        the first valid measurement with variance ``model.R``).
    gap_acc_var
        Process-noise inflation for a missing input sample; default: the variance of
        the valid input samples.

    Returns
    -------
    KalmanResult
    """
    z = np.asarray(rel_disp_m, dtype=float)
    a = np.asarray(rel_acc_m_s2, dtype=float)
    if z.shape != a.shape or z.ndim != 1:
        raise ValueError(
            f"kalman_velocity: rel_disp_m and rel_acc_m_s2 must be 1-D of equal length, "
            f"got {z.shape} and {a.shape}"
        )
    if gap_acc_var is None:
        ok = np.isfinite(a)
        gap_acc_var = float(np.var(a[ok])) if ok.any() else 1.0
    zok = np.flatnonzero(np.isfinite(z))
    x0 = np.array([z[zok[0]] if zok.size else 0.0, 0.0, 0.0])
    P0 = np.diag([model.R, vel_initial_std_m_s**2, bias_initial_std_m_s2**2])
    u = kalman_inputs(a, model.hold)
    xf, Pf, xp, Pp = kalman_filter(z, u, model, x0, P0, gap_acc_var)
    xs, Ps = rts_smoother(xf, Pf, xp, Pp, model.F)
    return KalmanResult(xf, Pf, xp, Pp, xs, Ps)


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


# ------------------------------------------------------------------------- reconstruct


def _quiet_mask(t: np.ndarray, config: ReconstructConfig) -> np.ndarray:
    end = -config.quiet_guard_s
    mask = t <= end
    if config.quiet_window_s is not None:
        mask &= t >= end - config.quiet_window_s
    return mask


def _lsb_m(trial: Trial, name: str, bits: int) -> float:
    """Quantisation step of a DAQ channel in SI, 0 if the metadata cannot say."""
    info = trial.info(name)
    if info.range_v is None or info.sensitivity is None or info.unit not in UNIT_TO_SI:
        return 0.0
    return float(2.0 * info.range_v * abs(info.sensitivity) * UNIT_TO_SI[info.unit] / 2**bits)


class _Prep:
    """Per-trial preparation: channel lookup, offsets and anti-alias compensation."""

    def __init__(self, trial: Trial, config: ReconstructConfig, quiet: np.ndarray) -> None:
        self.trial = trial
        self.config = config
        self.quiet = quiet
        self.fs = trial.daq_rate_hz
        self.offsets: dict[str, float] = {}
        self.compensated: dict[str, dict[str, float]] = {}
        self.not_compensated: list[str] = []

    def has(self, name: str) -> bool:
        return name in self.trial.daq

    def raw(self, name: str, purpose: str) -> np.ndarray:
        if name not in self.trial.daq:
            raise ValueError(
                f"trial {self.trial.stem!r}: DAQ channel {name!r} is missing (needed for {purpose})"
            )
        x = np.asarray(self.trial.daq[name], dtype=float)
        if x.shape != self.trial.t_s.shape:
            raise ValueError(
                f"trial {self.trial.stem!r}: DAQ channel {name!r} has {x.size} samples, "
                f"the time base {self.trial.t_s.size}"
            )
        return x

    def quiet_median(self, name: str, x: np.ndarray) -> float:
        q = x[self.quiet]
        q = q[np.isfinite(q)]
        if q.size < self.config.min_quiet_samples:
            raise ValueError(
                f"trial {self.trial.stem!r}: channel {name!r} has {q.size} valid quiet samples "
                f"before the start event (ReconstructConfig.min_quiet_samples = "
                f"{self.config.min_quiet_samples}); offsets cannot be removed"
            )
        return float(np.median(q))

    def get(self, name: str, purpose: str, compensate: bool = True) -> np.ndarray:
        """Channel in SI, quiet median removed, anti-alias compensated if configured."""
        x = self.raw(name, purpose)
        off = self.quiet_median(name, x)
        self.offsets[name] = off
        x = x - off
        info = self.trial.info(name)
        if compensate and self.config.compensate_anti_alias:
            if info.lowpass_hz is None or info.lowpass_order is None:
                self.not_compensated.append(name)
            else:
                c = self.config
                x = compensate_anti_alias(
                    x,
                    self.fs,
                    float(info.lowpass_hz),
                    int(info.lowpass_order),
                    c.aa_pass_fraction,
                    c.aa_stop_fraction,
                    c.aa_pad_s,
                )
                self.compensated[name] = {
                    "lowpass_hz": float(info.lowpass_hz),
                    "lowpass_order": int(info.lowpass_order),
                }
        return x


def _quiet_var(x: np.ndarray, quiet: np.ndarray) -> float:
    q = x[quiet]
    q = q[np.isfinite(q)]
    return float(np.var(q)) if q.size > 1 else 0.0


def _acc_consistency(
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
    d, bad_d = _fill_nan(disp)
    a, bad_a = _fill_nan(acc)
    d = scipy.signal.sosfiltfilt(sos, d)
    a = scipy.signal.sosfiltfilt(sos, a)
    d2 = np.full_like(d, np.nan)
    d2[1:-1] = (d[2:] - 2.0 * d[1:-1] + d[:-2]) * fs * fs
    sel = evaluate & ~bad_d & ~bad_a & np.isfinite(d2)
    if sel.sum() < 10:
        return float("nan"), float("nan"), float("nan")
    ra = _rms(a[sel])
    if ra == 0.0:
        return float("nan"), float("nan"), float("nan")
    rq = _rms(a[quiet & ~bad_a])
    snr = ra / rq if rq > 0 else float("nan")
    return _rms(d2[sel]) / ra, _rms(d2[sel] - a[sel]) / ra, snr


def reconstruct(trial: Trial, config: ReconstructConfig = ReconstructConfig()) -> Kinematics:
    """Reconstruct relative kinematics and control force of one trial.

    Parameters
    ----------
    trial
        The ingested trial (DAQ channels in SI on ``trial.t_s``; ``t < 0`` is quiet).
    config
        Settings; see :class:`ReconstructConfig`.

    Returns
    -------
    Kinematics
        ``rel_vel_m_s`` is the Kalman-smoothed estimate; every estimate is in
        ``velocity_estimates_m_s`` (``analog`` only if every ``floor<i>_vel`` channel
        exists). NaN samples of the inputs stay NaN in displacement and acceleration.

    Raises
    ------
    ValueError
        A needed channel is missing, the time base is not uniform, there is too little
        quiet data, or a load cell has no ``direction``.
    """
    t = np.asarray(trial.t_s, dtype=float)
    if t.ndim != 1 or t.size < 4:
        raise ValueError(f"trial {trial.stem!r}: time base must be 1-D with >= 4 samples")
    dt = np.diff(t)
    fs = trial.daq_rate_hz
    if np.max(np.abs(dt * fs - 1.0)) > 1e-3:
        raise ValueError(
            f"trial {trial.stem!r}: DAQ time base is not uniform "
            f"(steps {dt.min():.6g}-{dt.max():.6g} s)"
        )
    n_st = int(trial.rig.n_stories)
    N = t.size
    quiet = _quiet_mask(t, config)
    n_quiet = int(quiet.sum())
    if n_quiet < config.min_quiet_samples:
        raise ValueError(
            f"trial {trial.stem!r}: {n_quiet} quiet samples before the start event, need "
            f">= {config.min_quiet_samples} (ReconstructConfig.min_quiet_samples) for offsets "
            "and noise"
        )
    steps: list[ProcessingStep] = []
    prep = _Prep(trial, config, quiet)
    steps.append(
        ProcessingStep(
            "quiet_window",
            {
                "t_start_s": float(t[quiet][0]),
                "t_end_s": float(t[quiet][-1]),
                "n_samples": n_quiet,
                "guard_s": config.quiet_guard_s,
            },
        )
    )

    # -- channels (offset removed, compensated)
    base_disp = prep.get("base_disp", "relative displacement")
    base_acc = prep.get("base_acc", "relative acceleration")
    floor_disp = [prep.get(f"floor{i}_disp", "relative displacement") for i in range(1, n_st + 1)]
    floor_acc = [prep.get(f"floor{i}_acc", "absolute acceleration") for i in range(1, n_st + 1)]
    # uncompensated relative displacement: what the lab's real-time chain sees
    base_raw = prep.raw("base_disp", "relative displacement")
    rel_raw = np.column_stack(
        [prep.raw(f"floor{i}_disp", "relative displacement") - base_raw for i in range(1, n_st + 1)]
    )
    rel_raw -= np.nanmedian(rel_raw[quiet], axis=0)

    # -- relative displacement, offset and drift
    rel_disp = np.column_stack([d - base_disp for d in floor_disp])
    rel_off = np.nanmedian(rel_disp[quiet], axis=0)
    rel_disp = rel_disp - rel_off
    steps.append(
        ProcessingStep(
            "offsets",
            {
                "method": "quiet-data median",
                "offsets_si": {k: float(v) for k, v in prep.offsets.items()},
                "relative_displacement_offsets_m": [float(v) for v in rel_off],
            },
        )
    )
    steps.append(
        ProcessingStep(
            "anti_alias_compensation",
            {
                "enabled": config.compensate_anti_alias,
                "method": "divide by analog Butterworth H(jw), log-magnitude/phase taper",
                "pass_fraction": config.aa_pass_fraction,
                "stop_fraction": config.aa_stop_fraction,
                "pad_s": config.aa_pad_s,
                "channels": {k: dict(v) for k, v in prep.compensated.items()},
                "no_metadata": list(prep.not_compensated),
            },
        )
    )
    drift_info: list[dict[str, Any]] = []
    if config.drift == "auto":
        stops = [e.t_s for e in trial.events if e.event == "stop"]
        tail = t >= t[-1] - config.drift_tail_s
        if stops:
            tail &= t > max(stops)
        for i in range(n_st):
            rel_disp[:, i], info = remove_linear_drift(
                rel_disp[:, i],
                t,
                quiet,
                tail,
                config.drift_quiet_factor,
                config.min_quiet_samples,
            )
            drift_info.append(info)
    steps.append(
        ProcessingStep(
            "relative_displacement",
            {
                "method": "floor<i>_disp - base_disp",
                "drift": config.drift,
                "drift_per_floor": drift_info,
                "n_nan": [int(np.sum(~np.isfinite(rel_disp[:, i]))) for i in range(n_st)],
            },
        )
    )

    # -- velocities
    chain_kw: dict[str, float] = {
        "lowpass_hz": config.chain_lowpass_hz,
        "lowpass_order": config.chain_lowpass_order,
        "diff_corner_hz": config.chain_diff_corner_hz,
    }
    chain_args = (config.chain_lowpass_hz, config.chain_lowpass_order, config.chain_diff_corner_hz)
    v_causal = np.column_stack(
        [chain_velocity(rel_raw[:, i], fs, *chain_args, zero_phase=False) for i in range(n_st)]
    )
    v_zero = np.column_stack(
        [chain_velocity(rel_disp[:, i], fs, *chain_args, zero_phase=True) for i in range(n_st)]
    )
    steps.append(
        ProcessingStep(
            "velocity_chain",
            {
                **chain_kw,
                "causal_input": "uncompensated relative displacement",
                "causal": "Butterworth sosfilt + bilinear s/(1+s/wd)",
                "zero_phase": "Butterworth sosfiltfilt + central difference",
            },
        )
    )

    v_kf = np.empty((N, n_st))
    v_ks = np.empty((N, n_st))
    kalman_params: list[dict[str, float]] = []
    lsb_base_d = _lsb_m(trial, "base_disp", config.adc_bits)
    lsb_base_a = _lsb_m(trial, "base_acc", config.adc_bits)
    for i in range(n_st):
        rel_acc = floor_acc[i] - base_acc
        lsb_d = _lsb_m(trial, f"floor{i + 1}_disp", config.adc_bits)
        lsb_a = _lsb_m(trial, f"floor{i + 1}_acc", config.adc_bits)
        floor_r = (lsb_d**2 + lsb_base_d**2) / 12.0
        floor_q = (lsb_a**2 + lsb_base_a**2) / 12.0
        meas_var = max(_quiet_var(rel_disp[:, i], quiet), floor_r)
        acc_var = max(_quiet_var(rel_acc, quiet), floor_q)
        if not meas_var > 0:
            raise ValueError(
                f"trial {trial.stem!r}: floor{i + 1} relative displacement has zero quiet "
                "variance and no quantisation metadata (range_v, sensitivity)"
            )
        model = kalman_model(
            fs, meas_var, acc_var, config.kalman_bias_rw_m2_s5, config.kalman_input_hold
        )
        res = kalman_velocity(
            rel_disp[:, i],
            rel_acc,
            model,
            config.kalman_vel_initial_std_m_s,
            config.kalman_bias_initial_std_m_s2,
        )
        v_kf[:, i] = res.x_filtered[:, 1]
        v_ks[:, i] = res.x_smoothed[:, 1]
        kalman_params.append(
            {
                "meas_var_m2": meas_var,
                "acc_var_m2_s4": acc_var,
                "quantisation_floor_meas_var_m2": floor_r,
                "quantisation_floor_acc_var_m2_s4": floor_q,
                "final_bias_m_s2": float(res.x_smoothed[-1, 2]),
                "n_missing_measurements": int(np.sum(~np.isfinite(rel_disp[:, i]))),
                "n_missing_inputs": int(np.sum(~np.isfinite(rel_acc))),
            }
        )
    steps.append(
        ProcessingStep(
            "velocity_kalman",
            {
                "state": "[rel_disp_m, rel_vel_m_s, acc_bias_m_s2]",
                "input": "floor acc - base acc (compensated)",
                "measurement": "relative displacement (compensated)",
                "hold": config.kalman_input_hold,
                "bias_rw_m2_s5": config.kalman_bias_rw_m2_s5,
                "smoother": "RTS with input term",
                "floors": kalman_params,
            },
        )
    )
    estimates: dict[str, np.ndarray] = {
        "kalman_smoothed": v_ks,
        "kalman_filtered": v_kf,
        "chain_causal": v_causal,
        "chain_zero_phase": v_zero,
    }
    analog_names = [f"floor{i}_vel" for i in range(1, n_st + 1)]
    if all(prep.has(nm) for nm in analog_names):
        estimates["analog"] = np.column_stack(
            [prep.get(nm, "analog velocity", compensate=False) for nm in analog_names]
        )
        steps.append(
            ProcessingStep(
                "velocity_analog",
                {"channels": analog_names, "processing": "quiet median removed only"},
            )
        )
    else:
        missing = [nm for nm in analog_names if not prep.has(nm)]
        log.info("trial %s: no analog velocity estimate, missing %s", trial.stem, missing)
        steps.append(ProcessingStep("velocity_analog", {"skipped": True, "missing": missing}))

    # -- absolute acceleration and its consistency with the displacement
    abs_acc = np.column_stack(floor_acc)
    evaluate = (t >= 0.0) & (t <= t[-1] - 0.2)
    check: dict[str, dict[str, float]] = {}
    for name, d, a in [("base", base_disp, base_acc)] + [
        (f"floor{i + 1}", floor_disp[i], floor_acc[i]) for i in range(n_st)
    ]:
        ratio, rel, snr = _acc_consistency(d, a, fs, config.check_lowpass_hz, evaluate, quiet)
        judged = not snr < config.check_min_snr  # NaN (no quiet noise) counts as judged
        check[name] = {"rms_ratio": ratio, "rel_rms_diff": rel, "snr": snr, "judged": judged}
        if judged and not (abs(ratio - 1.0) <= config.check_tolerance):
            log.warning(
                "trial %s: %s accelerometer vs displacement'' RMS ratio %.3f (tolerance %.2f)",
                trial.stem,
                name,
                ratio,
                config.check_tolerance,
            )
    steps.append(
        ProcessingStep(
            "absolute_acceleration",
            {"source": "accelerometers, compensated, quiet median removed"},
        )
    )
    steps.append(
        ProcessingStep(
            "acceleration_consistency",
            {
                "method": "rms(d2 disp/dt2) / rms(acc), zero-phase Butterworth(4) band",
                "lowpass_hz": config.check_lowpass_hz,
                "min_snr": config.check_min_snr,
                "channels": check,
            },
        )
    )

    # -- control force
    force, force_step = _control_force(trial, prep)
    steps.append(force_step)

    actuator = None
    if prep.has("actuator_disp"):
        actuator = prep.get("actuator_disp", "actuator displacement")
        steps.append(
            ProcessingStep("actuator_displacement", {"processing": "offset, compensation"})
        )

    return Kinematics(
        stem=trial.stem,
        t_s=t.copy(),
        rel_disp_m=rel_disp,
        rel_vel_m_s=v_ks,
        abs_acc_m_s2=abs_acc,
        control_force_N=force,
        base_acc_m_s2=base_acc,
        velocity_estimates_m_s=estimates,
        actuator_disp_m=actuator,
        steps=(*trial.steps, *steps),
    )


def control_force_from_tensions(
    tensions_N: np.ndarray,
    directions: np.ndarray,
    angle_deg: float,
    pretension_N: np.ndarray,
) -> np.ndarray:
    """Horizontal control force ``sum_j direction_j cos(theta) (T_j - T_j0)``.

    Parameters
    ----------
    tensions_N
        ``(n, n_tendons)`` tensions including pretension (N).
    directions
        ``(n_tendons,)``, each +1 or -1.
    angle_deg
        Tendon angle from the horizontal (degrees).
    pretension_N
        ``(n_tendons,)`` pretensions ``T_j0`` (N).
    """
    T = np.asarray(tensions_N, dtype=float)
    d = np.asarray(directions, dtype=float)
    return np.asarray(np.cos(np.deg2rad(angle_deg)) * ((T - pretension_N) @ d), dtype=float)


def _control_force(trial: Trial, prep: _Prep) -> tuple[np.ndarray, ProcessingStep]:
    names = sorted(
        (nm for nm in trial.daq if _TENDON_RE.match(nm)),
        key=lambda nm: int(_TENDON_RE.match(nm).group(1)),  # type: ignore[union-attr]
    )
    if not names:
        log.info("trial %s: no tendon load cells; control force set to zero", trial.stem)
        return np.zeros(trial.t_s.size), ProcessingStep(
            "control_force", {"source": "none", "note": "no load cells: control force set to 0"}
        )
    tensions = []
    pretensions = []
    directions = []
    for nm in names:
        info = trial.info(nm)
        if info.direction is None or info.direction not in (1.0, -1.0):
            raise ValueError(
                f"trial {trial.stem!r}: load cell {nm!r} needs channel metadata direction "
                f"+1 or -1, got {info.direction!r}"
            )
        raw = prep.raw(nm, "control force")
        t0 = prep.quiet_median(nm, raw)
        # compensation with the pretension removed, then add it back for the formula
        tensions.append(prep.get(nm, "control force") + t0)
        pretensions.append(t0)
        directions.append(float(info.direction))
    force = control_force_from_tensions(
        np.column_stack(tensions),
        np.array(directions),
        trial.rig.tendon_angle_deg,
        np.array(pretensions),
    )
    return force, ProcessingStep(
        "control_force",
        {
            "source": "load cells",
            "formula": "sum_j direction_j cos(theta) (T_j - T_j0)",
            "channels": names,
            "directions": directions,
            "tendon_angle_deg": float(trial.rig.tendon_angle_deg),
            "pretension_N": [float(p) for p in pretensions],
        },
    )


# --------------------------------------------------------------------------- outputs
