"""Kalman filter and Rauch-Tung-Striebel smoother of one floor.

State ``[relative displacement, relative velocity, accelerometer bias]``, input the
relative acceleration, measurement the relative displacement, exact discretisation at
the DAQ rate (:func:`kalman_model`). The production filter and smoother are compiled
loops (numba, cached on disk); they implement exactly the math of filterpy's
``KalmanFilter.predict``/``update`` (Joseph-form covariance update) so the two agree to
rounding (tested to 1e-9). :func:`rts_smoother_numpy` is the plain-NumPy reference.
:func:`kalman_velocity` runs the same filter and smoother without storing the
per-sample covariances (:mod:`pipeline.reconstruct.kalman_lean`, the same bits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numba import njit

from pipeline.reconstruct.kalman_lean import filter_and_smooth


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
    u = np.empty((a.size, 2 if hold == "foh" else 1))  # filled in place (a long run)
    u[:1, 0] = 0.0
    u[1:, 0] = a[:-1]
    if hold == "foh":
        u[:, 1] = a
    return u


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
    """Forward filter and RTS smoother output of one floor (what the pipeline keeps).

    ``x_filtered`` and ``x_smoothed`` are ``(n, 3)``: columns displacement (m), velocity
    (m/s), bias (m/s^2); ``x_prior_disp_m`` and ``var_prior_disp_m2`` the one-step
    prediction of the displacement and its variance, ``(n,)`` (the innovations). The
    per-sample covariances are not kept (:mod:`pipeline.reconstruct.kalman_lean`);
    :func:`kalman_filter` and :func:`rts_smoother` return them all.
    """

    x_filtered: np.ndarray | None  # None: written to ``filtered_velocity_out`` only
    x_smoothed: np.ndarray
    x_prior_disp_m: np.ndarray
    var_prior_disp_m2: np.ndarray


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
    filtered_velocity_out: np.ndarray | None = None,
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
    filtered_velocity_out
        An ``(n,)`` array to receive the filtered velocity; the result's
        ``x_filtered`` is then ``None`` (the smoother runs in place over the filtered
        means: the same numbers, one ``(n, 3)`` array fewer on a long run).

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
    zok = np.isfinite(z)
    x0 = np.array([z[int(zok.argmax())] if zok.any() else 0.0, 0.0, 0.0])
    del zok
    P0 = np.diag([model.R, vel_initial_std_m_s**2, bias_initial_std_m_s2**2])
    u = kalman_inputs(a, model.hold)
    lean = filter_and_smooth(
        z,
        u,
        model.F,
        model.B,
        model.H,
        model.R,
        model.Q,
        model.Qu,
        gap_acc_var,
        x0,
        P0,
        filtered_velocity_out=filtered_velocity_out,
    )  # the numbers of kalman_filter + rts_smoother, without the covariances
    return KalmanResult(
        lean.x_filtered, lean.x_smoothed, lean.x_prior_disp_m, lean.var_prior_disp_m2
    )


@dataclass(frozen=True)
class InnovationStats:
    """The forward filter's innovations against their predicted variance, one floor.

    The normalised innovation squared ``NIS_k = (z_k - H x_{k|k-1})^2 / S_k``, ``S_k = H
    P_{k|k-1} H^T + R``, has mean 1 when the model (its noise variances and its
    input) describes the data. ``mean_nis`` is its mean over the evaluated samples,
    ``max_window_nis`` the largest mean over a sliding window of ``window_s`` (at
    ``t_max_s``, the window's centre); ``t_start_s``/``t_end_s`` span the windows whose
    mean exceeds ``threshold`` (NaN when none does).
    """

    mean_nis: float
    max_window_nis: float
    window_s: float
    t_max_s: float
    threshold: float
    t_start_s: float
    t_end_s: float
    n_samples: int

    def as_params(self) -> dict[str, float | int]:
        return {
            "mean_nis": self.mean_nis,
            "max_window_nis": self.max_window_nis,
            "window_s": self.window_s,
            "t_max_s": self.t_max_s,
            "threshold": self.threshold,
            "t_start_s": self.t_start_s,
            "t_end_s": self.t_end_s,
            "n_samples": self.n_samples,
        }


def _window_mean(num: np.ndarray, cnt: np.ndarray, where: np.ndarray) -> np.ndarray:
    """``np.where(where, num / np.maximum(cnt, 1.0), nan)``, in one new array."""
    out = np.maximum(cnt, 1.0)
    np.divide(num, out, out=out)
    out[~where] = np.nan
    return out


def innovation_stats(
    z: np.ndarray,
    result: KalmanResult,
    R: float,
    t_s: np.ndarray,
    evaluate: np.ndarray,
    window_s: float,
    threshold: float,
) -> InnovationStats:
    """:class:`InnovationStats` of the measurements ``z`` (NaN: none) at the samples
    where ``evaluate`` is true (the first sample, the filter's start, is left out)."""
    # computed in place, a few full-length arrays at a time (a long run: docs/long-runs.md);
    # the same operations as y = z - x_prior, nis = y * y / S
    t_s = np.asarray(t_s, dtype=float)
    nis = np.subtract(np.asarray(z, dtype=float), result.x_prior_disp_m)
    np.multiply(nis, nis, out=nis)
    S = np.add(result.var_prior_disp_m2, float(R))
    np.divide(nis, S, out=nis)
    del S
    ok = np.isfinite(nis)
    ok &= np.asarray(evaluate, bool)
    ok[:1] = False
    nan = float("nan")
    n_ok = int(ok.sum())
    if n_ok == 0:
        return InnovationStats(nan, nan, window_s, nan, threshold, nan, nan, 0)
    mean_nis = float(np.mean(nis[ok]))
    i_first, i_last = int(ok.argmax()), ok.size - 1 - int(ok[::-1].argmax())
    fs = 1.0 / float(np.median(np.diff(t_s)))
    n_win = max(1, round(window_s * fs))
    box = np.ones(n_win)
    np.copyto(nis, 0.0, where=~ok)  # np.where(ok, nis, 0.0)
    num = np.convolve(nis, box, "same")
    del nis
    cnt = np.convolve(ok.astype(float), box, "same")
    del ok
    win = _window_mean(num, cnt, cnt >= 0.5 * n_win)
    if not np.any(np.isfinite(win)):
        win = _window_mean(num, cnt, cnt > 0)
    del num, cnt
    i_max = int(np.nanargmax(win))
    above = np.flatnonzero(win > threshold)
    t_a = max(float(t_s[above[0]]) - 0.5 * window_s, float(t_s[i_first])) if above.size else nan
    t_b = min(float(t_s[above[-1]]) + 0.5 * window_s, float(t_s[i_last])) if above.size else nan
    return InnovationStats(
        mean_nis=mean_nis,
        max_window_nis=float(win[i_max]),
        window_s=float(window_s),
        t_max_s=float(t_s[i_max]),
        threshold=float(threshold),
        t_start_s=t_a,
        t_end_s=t_b,
        n_samples=n_ok,
    )
