"""The Kalman filter and Rauch-Tung-Striebel smoother of one floor, in O(N) memory.

State ``[relative displacement, relative velocity, accelerometer bias]``, input the
relative acceleration, measurement the relative displacement, exact discretisation at
the DAQ rate (:func:`kalman_model`, through :mod:`pipeline.physics.discretise`).
:func:`filter_and_smooth` is the compiled filter (numba, cached on disk) and the
smoother that keeps the input term; the filter is the math of filterpy's
``KalmanFilter.predict``/``update`` (Joseph-form covariance update): the two agree to
1e-12 (tested; ``tests/builders/filterpy_reference.py`` holds filterpy's loop and a
plain NumPy RTS smoother). The per-sample 3x3 covariances (216 bytes a sample a floor)
are not stored: a long run's smoother would otherwise hold more than its raw data.
:func:`kalman_velocity` is what reconstruction calls; :func:`innovation_stats` checks
the filter's innovations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from pipeline.physics.discretise import discretise, van_loan

#: Steps between the forward pass's covariance checkpoints (and the backward pass's
#: recomputed block): 4096 steps of 3x3 doubles are 0.6 MB.
CHECKPOINT_STEPS = 4096
#: The model's state ``[d, v, b]``; a constant of the compiled loops (they unroll).
STATES = 3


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

    At ``fs_hz``, with the variances of the relative-displacement measurement
    (``meas_var_m2``) and of one relative-acceleration input sample (``acc_var_m2_s4``),
    the bias random walk's intensity (``bias_rw_m2_s5``, (m/s^2)^2/s) and the input's
    ``hold``: ``"foh"`` (piecewise linear) or ``"zoh"`` (piecewise constant).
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
    if hold == "foh":
        d = discretise(A, T, foh=Bc)
        F, B = d.transition, np.hstack([d.foh_gain_start, d.foh_gain_end])
    else:
        d = discretise(A, T, zoh=Bc)
        F, B = d.transition, d.zoh_gain.copy()
    g = B.sum(axis=1)
    # bias random walk: white noise of intensity bias_rw_m2_s5 on the bias
    W = np.zeros((3, 3))
    W[2, 2] = bias_rw_m2_s5
    _, Qb = van_loan(A, W, T)
    Q = acc_var_m2_s4 * np.outer(g, g) + Qb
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


# ------------------------------------------------------ the compiled filter + smoother
#
# What the RTS pass needs at step k is P_{k|k}, P_{k+1|k} and x_{k+1|k}. The covariance
# recursion does not depend on the data (only on which z and u are missing), so instead
# of storing the (N, 3, 3) covariances the forward pass keeps the prior covariance every
# ``block`` steps (a checkpoint) and the backward pass recomputes one block's
# covariances from its checkpoint with the same operations in the same order (so the
# same bits), and the prior mean from the filtered mean. Memory: O(N) for the means,
# O(N / block + block) for the covariances. The step helpers are inlined into the
# passes and the state size is the constant STATES, so the 3x3 loops unroll (the same
# operations in the same order: the same bits, 2.6x faster than calls over loops of a
# run-time length).


@njit(cache=True, inline="always")
def _sandwich(L, P, tmp, out):  # pragma: no cover - compiled
    """``out = L P L^T`` (``tmp = L P`` first: ``out`` may be ``P``)."""
    n = STATES
    for i in range(n):
        for j in range(n):
            s = 0.0
            for q in range(n):
                s += L[i, q] * P[q, j]
            tmp[i, j] = s
    for i in range(n):
        for j in range(n):
            s = 0.0
            for q in range(n):
                s += tmp[i, q] * L[j, q]
            out[i, j] = s


@njit(cache=True, inline="always")
def _cov_predict(P, k, u, F, Q, Qu, gap_var, tmp):  # pragma: no cover - compiled
    """``P = F P F^T + Q (+ gap terms)`` in place."""
    n = STATES
    m = Qu.shape[0]
    _sandwich(F, P, tmp, P)
    for i in range(n):
        for j in range(n):
            qij = Q[i, j]
            for jj in range(m):
                if np.isnan(u[k, jj]):
                    qij += gap_var * Qu[jj, i, j]
            P[i, j] = P[i, j] + qij


@njit(cache=True, inline="always")
def _cov_update(P, H, R, PHT, K, IKH, tmp):  # pragma: no cover - compiled
    """Kalman gain into ``K`` and the Joseph-form update of ``P`` in place."""
    n = STATES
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
        for j in range(n):
            IKH[i, j] = (1.0 if i == j else 0.0) - K[i] * H[j]
    _sandwich(IKH, P, tmp, P)
    for i in range(n):
        for j in range(n):
            P[i, j] = P[i, j] + K[i] * R * K[j]


@njit(cache=True, inline="always")
def _x_predict(X, r, k, u, F, B, xn):  # pragma: no cover - compiled
    """``xn = F X[r] + B u_k`` (a NaN input taken as 0)."""
    n = STATES
    m = B.shape[1]
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += F[i, j] * X[r, j]
        su = 0.0
        for j in range(m):
            uj = u[k, j]
            if not np.isnan(uj):
                su += B[i, j] * uj
        xn[i] = s + su


@njit(cache=True)
def _kf_forward(z, u, F, B, H, R, Q, Qu, gap_var, x0, P0, block):  # pragma: no cover
    N = z.shape[0]
    n = STATES
    xf = np.empty((N, n))
    xp0 = np.empty(N)
    pp00 = np.empty(N)
    n_blocks = (N + block - 1) // block
    checkpoints = np.empty((max(n_blocks, 1), n, n))
    x = x0.copy()
    P = P0.copy()
    xn = np.empty(n)
    tmp = np.empty((n, n))
    PHT = np.empty(n)
    K = np.empty(n)
    IKH = np.empty((n, n))
    for k in range(N):
        if k > 0:
            _x_predict(xf, k - 1, k, u, F, B, xn)
            for i in range(n):
                x[i] = xn[i]
            _cov_predict(P, k, u, F, Q, Qu, gap_var, tmp)
        if k % block == 0:
            for i in range(n):
                for j in range(n):
                    checkpoints[k // block, i, j] = P[i, j]
        xp0[k] = x[0]
        pp00[k] = P[0, 0]
        zk = z[k]
        if not np.isnan(zk):
            hx = 0.0
            for i in range(n):
                hx += H[i] * x[i]
            y = zk - hx
            _cov_update(P, H, R, PHT, K, IKH, tmp)
            for i in range(n):
                x[i] = x[i] + K[i] * y
        for i in range(n):
            xf[k, i] = x[i]
    return xf, xp0, pp00, checkpoints


@njit(cache=True)
def _block_covariances(
    k0, k1, checkpoint, z, u, F, H, R, Q, Qu, gap_var, Pf, Pp
):  # pragma: no cover
    """Recompute ``Pp[j] = P_{k|k-1}`` for ``k = k0 .. k1`` (``k1`` included when it is a
    step) and ``Pf[j] = P_{k|k}`` for ``k = k0 .. k1 - 1`` (``j = k - k0``)."""
    n = STATES
    N = z.shape[0]
    P = checkpoint.copy()
    tmp = np.empty((n, n))
    PHT = np.empty(n)
    K = np.empty(n)
    IKH = np.empty((n, n))
    for k in range(k0, k1 + 1):
        if k >= N:
            break
        if k > k0:
            _cov_predict(P, k, u, F, Q, Qu, gap_var, tmp)
        for i in range(n):
            for j in range(n):
                Pp[k - k0, i, j] = P[i, j]
        if k == k1:
            break
        if not np.isnan(z[k]):
            _cov_update(P, H, R, PHT, K, IKH, tmp)
        for i in range(n):
            for j in range(n):
                Pf[k - k0, i, j] = P[i, j]


@njit(cache=True, inline="always")
def _rts_step(k, Pf, jf, Pp, jp, xf, xs, xpk1, F, M, X, C):  # pragma: no cover
    """One smoother step: ``C = P_{k|k} F^T P_{k+1|k}^{-1}`` (``P_{k+1|k}^T C^T = F
    P_{k|k}^T`` solved by Gaussian elimination with partial pivoting) and ``xs[k]`` in
    place. The smoothed covariance ``P_{k|N}`` is not computed: the means do not read
    it and nothing keeps it."""
    n = STATES
    for i in range(n):
        for j in range(n):
            M[i, j] = Pp[jp, j, i]
            s = 0.0
            for q in range(n):
                s += F[i, q] * Pf[jf, j, q]
            X[i, j] = s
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
        s = 0.0
        for j in range(n):
            s += C[i, j] * (xs[k + 1, j] - xpk1[j])
        xs[k, i] = xf[k, i] + s


@njit(cache=True)
def _rts_backward(
    xf, checkpoints, block, z, u, F, B, H, R, Q, Qu, gap_var, in_place
):  # pragma: no cover
    # in place: step k reads xf[k] (still the filtered mean: the pass runs backwards and
    # writes xs[k] last) and xs[k + 1] (smoothed already) - the same numbers
    N = xf.shape[0]
    n = STATES
    xs = xf if in_place else xf.copy()
    Pf = np.empty((block, n, n))
    Pp = np.empty((block + 1, n, n))
    xpk1 = np.empty(n)
    M = np.empty((n, n))
    X = np.empty((n, n))
    C = np.empty((n, n))
    n_blocks = (N + block - 1) // block
    for b in range(n_blocks - 1, -1, -1):
        k0 = b * block
        k1 = min(k0 + block, N)
        _block_covariances(k0, k1, checkpoints[b], z, u, F, H, R, Q, Qu, gap_var, Pf, Pp)
        # x_{N-1|N} = x_{N-1|N-1}: the last block starts one step lower
        k_top = k1 - 2 if b == n_blocks - 1 else k1 - 1
        for k in range(k_top, k0 - 1, -1):
            # P_{k+1|k}: in this block, or the next block's checkpoint (Pp[k1 - k0])
            _x_predict(xf, k, k + 1, u, F, B, xpk1)  # x_{k+1|k}, from the filtered mean
            _rts_step(k, Pf, k - k0, Pp, k + 1 - k0, xf, xs, xpk1, F, M, X, C)
    return xs


@dataclass(frozen=True)
class KalmanResult:
    """Forward filter and RTS smoother output of one floor (what the pipeline keeps).

    ``x_filtered`` and ``x_smoothed`` are ``(n, 3)``: columns displacement (m), velocity
    (m/s), bias (m/s^2); ``x_prior_disp_m`` and ``var_prior_disp_m2`` the one-step
    prediction of the displacement and its variance, ``(n,)`` (the innovations). The
    per-sample covariances are not kept.
    """

    x_filtered: np.ndarray | None  # None: written to ``filtered_velocity_out`` only
    x_smoothed: np.ndarray
    x_prior_disp_m: np.ndarray
    var_prior_disp_m2: np.ndarray


def filter_and_smooth(
    z: np.ndarray,
    u: np.ndarray,
    model: KalmanModel,
    x0: np.ndarray,
    P0: np.ndarray,
    gap_acc_var: float = 0.0,
    checkpoint_steps: int = CHECKPOINT_STEPS,
    filtered_velocity_out: np.ndarray | None = None,
) -> KalmanResult:
    """Forward Kalman filter (filterpy's predict/update math) and the RTS smoother that
    keeps the input term, in O(N) memory.

    Step 0 updates ``x0, P0`` with ``z[0]``; step ``k >= 1`` predicts with ``u[k]``
    (:func:`kalman_inputs`) then updates with ``z[k]``. A NaN ``z[k]`` skips the update;
    a NaN ``u[k, j]`` is taken as 0 and adds ``gap_acc_var * model.Qu[j]`` to that
    step's process noise. The smoother:

    .. math::
        C_k = P_{k|k} F^T P_{k+1|k}^{-1}, \\quad
        x_{k|N} = x_{k|k} + C_k (x_{k+1|N} - x_{k+1|k}),

    with the priors ``x_{k+1|k} = F x_{k|k} + B u_{k+1}`` (filterpy's ``rts_smoother``
    recomputes them as ``F x`` and so drops ``B u``). The forward pass keeps the prior
    covariance every ``checkpoint_steps`` steps and the backward pass recomputes each
    block's covariances from its checkpoint (the same operations in the same order:
    the same numbers for every block length).

    ``filtered_velocity_out``: an ``(N,)`` array (any float dtype, a column view too)
    that receives the filtered velocity; the smoother then runs in place over the
    filtered means (the same numbers, one ``(N, 3)`` array fewer: a long run,
    docs/long-runs.md) and the result's ``x_filtered`` is ``None``.
    """
    if checkpoint_steps < 1:
        raise ValueError(f"checkpoint_steps must be >= 1, got {checkpoint_steps}")
    if model.F.shape != (STATES, STATES):
        raise ValueError(f"filter_and_smooth: a {STATES}-state model, got F {model.F.shape}")
    z = np.ascontiguousarray(z, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    if u.shape != (z.size, model.B.shape[1]):
        raise ValueError(
            f"filter_and_smooth: u must have shape ({z.size}, {model.B.shape[1]}), got {u.shape}"
        )
    F, B, H, Q, Qu = (
        np.ascontiguousarray(a, dtype=float) for a in (model.F, model.B, model.H, model.Q, model.Qu)
    )
    R, gap_var, block = float(model.R), float(gap_acc_var), int(checkpoint_steps)
    if z.size == 0:
        empty = np.empty((0, F.shape[0]))
        return KalmanResult(empty, empty.copy(), np.empty(0), np.empty(0))
    xf, xp0, pp00, checkpoints = _kf_forward(
        z, u, F, B, H, R, Q, Qu, gap_var, np.array(x0, dtype=float),
        np.array(P0, dtype=float), block,
    )  # fmt: skip
    in_place = filtered_velocity_out is not None
    if filtered_velocity_out is not None:
        filtered_velocity_out[...] = xf[:, 1]
    xs = _rts_backward(xf, checkpoints, block, z, u, F, B, H, R, Q, Qu, gap_var, in_place)
    return KalmanResult(None if in_place else xf, xs, xp0, pp00)


def kalman_velocity(
    rel_disp_m: np.ndarray,
    rel_acc_m_s2: np.ndarray,
    model: KalmanModel,
    vel_initial_std_m_s: float = 0.01,
    bias_initial_std_m_s2: float = 0.01,
    gap_acc_var: float | None = None,
    filtered_velocity_out: np.ndarray | None = None,
) -> KalmanResult:
    """Kalman filter and input-aware RTS smoother of one floor (:func:`filter_and_smooth`).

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
    return filter_and_smooth(
        z, u, model, x0, P0, gap_acc_var, filtered_velocity_out=filtered_velocity_out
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


def window_count(mask: np.ndarray, n_win: int) -> np.ndarray:
    """How many of the ``n_win`` samples of ``mask`` (bool, 1-D) around each sample are
    true: ``np.convolve(mask.astype(float), np.ones(n_win), "same")``, the same numbers
    (whole counts: an integer running sum has no rounding), by differences of one
    cumulative sum instead of ``n_win`` additions a sample."""
    mask = np.asarray(mask, dtype=bool)
    n = mask.size
    if mask.ndim != 1 or n_win < 1 or n < n_win:
        return np.convolve(mask.astype(float), np.ones(n_win), "same")
    # the window of sample i is [i - n_win // 2, i + (n_win - 1) // 2], cut at the ends:
    # counts[i] = total[i + n_win] - total[i] with the running total padded both sides
    total = np.zeros(n + n_win, dtype=np.int64)
    np.cumsum(mask, out=total[n_win // 2 + 1 : n_win // 2 + 1 + n])
    total[n_win // 2 + 1 + n :] = total[n_win // 2 + n]
    return np.subtract(total[n_win:], total[:n]).astype(float)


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
    cnt = window_count(ok, n_win)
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
