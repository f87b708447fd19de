"""The Kalman filter and RTS smoother of :mod:`pipeline.reconstruct.kalman` in O(N) memory.

:func:`filter_and_smooth` returns the same numbers as
:func:`~pipeline.reconstruct.kalman.kalman_filter` followed by
:func:`~pipeline.reconstruct.kalman.rts_smoother` (the same operations in the same order:
the same bits; tested) without storing the per-sample 3x3 covariances (216 bytes a
sample a floor): a long run's smoother would otherwise hold more than its raw data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

#: Steps between the forward pass's covariance checkpoints (and the backward pass's
#: recomputed block): 4096 steps of 3x3 doubles are 0.6 MB.
CHECKPOINT_STEPS = 4096

# ----------------------------------------------------------- the lean filter + smoother
#
# What the RTS pass needs at step k is P_{k|k}, P_{k+1|k} and x_{k+1|k}. The covariance
# recursion does not depend on the data (only on which z and u are missing), so instead
# of storing the (N, 3, 3) covariances the forward pass keeps the prior covariance every
# ``block`` steps (a checkpoint) and the backward pass recomputes one block's
# covariances from its checkpoint with the same operations in the same order (so the
# same bits), and the prior mean from the filtered mean. Memory: O(N) for the means,
# O(N / block + block) for the covariances.


@njit(cache=True)
def _cov_predict(P, k, u, F, Q, Qu, gap_var, tmp, Pn):  # pragma: no cover - compiled
    """``P = F P F^T + Q (+ gap terms)`` in place, :func:`_kf_kernel`'s operations."""
    n = F.shape[0]
    m = Qu.shape[0]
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


@njit(cache=True)
def _cov_update(P, H, R, PHT, K, IKH, tmp, Pn):  # pragma: no cover - compiled
    """Kalman gain into ``K`` and the Joseph-form update of ``P`` in place."""
    n = P.shape[0]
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


@njit(cache=True)
def _x_predict(x, k, u, F, B, xn):  # pragma: no cover - compiled
    """``xn = F x + B u_k`` (a NaN input taken as 0), :func:`_kf_kernel`'s operations."""
    n = F.shape[0]
    m = B.shape[1]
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


@njit(cache=True)
def _kf_forward_lean(z, u, F, B, H, R, Q, Qu, gap_var, x0, P0, block):  # pragma: no cover
    N = z.shape[0]
    n = F.shape[0]
    xf = np.empty((N, n))
    xp0 = np.empty(N)
    pp00 = np.empty(N)
    n_blocks = (N + block - 1) // block
    checkpoints = np.empty((max(n_blocks, 1), n, n))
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
            _x_predict(x, k, u, F, B, xn)
            for i in range(n):
                x[i] = xn[i]
            _cov_predict(P, k, u, F, Q, Qu, gap_var, tmp, Pn)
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
            _cov_update(P, H, R, PHT, K, IKH, tmp, Pn)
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
    n = F.shape[0]
    N = z.shape[0]
    P = checkpoint.copy()
    tmp = np.empty((n, n))
    Pn = np.empty((n, n))
    PHT = np.empty(n)
    K = np.empty(n)
    IKH = np.empty((n, n))
    for k in range(k0, k1 + 1):
        if k >= N:
            break
        if k > k0:
            _cov_predict(P, k, u, F, Q, Qu, gap_var, tmp, Pn)
        for i in range(n):
            for j in range(n):
                Pp[k - k0, i, j] = P[i, j]
        if k == k1:
            break
        if not np.isnan(z[k]):
            _cov_update(P, H, R, PHT, K, IKH, tmp, Pn)
        for i in range(n):
            for j in range(n):
                Pf[k - k0, i, j] = P[i, j]


@njit(cache=True)
def _rts_step(k, Pfk, Ppk1, Ps, xf, xs, xpk1, F, M, X, C, D, tmp):  # pragma: no cover
    """One step of :func:`_rts_kernel` (same operations): ``xs[k]`` and ``Ps`` (in
    place, ``P_{k+1|N}`` -> ``P_{k|N}``)."""
    n = xf.shape[1]
    for i in range(n):
        for j in range(n):
            M[i, j] = Ppk1[j, i]
            s = 0.0
            for q in range(n):
                s += F[i, q] * Pfk[j, q]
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
    for i in range(n):
        for j in range(n):
            D[i, j] = Ps[i, j] - Ppk1[i, j]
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
            Ps[i, j] = Pfk[i, j] + s


@njit(cache=True)
def _rts_lean(
    xf, checkpoints, block, z, u, F, B, H, R, Q, Qu, gap_var, in_place
):  # pragma: no cover
    # in place: step k reads xf[k] (still the filtered mean: the pass runs backwards and
    # writes xs[k] last) and xs[k + 1] (smoothed already) - the same numbers
    N = xf.shape[0]
    n = xf.shape[1]
    xs = xf if in_place else xf.copy()
    Pf = np.empty((block, n, n))
    Pp = np.empty((block + 1, n, n))
    Ps = np.empty((n, n))
    xpk1 = np.empty(n)
    M = np.empty((n, n))
    X = np.empty((n, n))
    C = np.empty((n, n))
    D = np.empty((n, n))
    tmp = np.empty((n, n))
    n_blocks = (N + block - 1) // block
    started = False
    for b in range(n_blocks - 1, -1, -1):
        k0 = b * block
        k1 = min(k0 + block, N)
        _block_covariances(k0, k1, checkpoints[b], z, u, F, H, R, Q, Qu, gap_var, Pf, Pp)
        if not started:  # P_{N-1|N} = P_{N-1|N-1}
            for i in range(n):
                for j in range(n):
                    Ps[i, j] = Pf[k1 - 1 - k0, i, j]
            started = True
            k_top = k1 - 2
        else:
            k_top = k1 - 1
        for k in range(k_top, k0 - 1, -1):
            # P_{k+1|k}: in this block, or the next block's checkpoint (Pp[k1 - k0])
            _x_predict(xf[k], k + 1, u, F, B, xpk1)
            _rts_step(k, Pf[k - k0], Pp[k + 1 - k0], Ps, xf, xs, xpk1, F, M, X, C, D, tmp)
    return xs


@dataclass(frozen=True)
class LeanKalman:
    """What the lean pass keeps: the filtered and smoothed means ``(N, 3)``, and the
    one-step prediction of the displacement with its variance ``(N,)`` (the
    innovations)."""

    x_filtered: np.ndarray | None  # None: smoothed in place (``filtered_velocity_out``)
    x_smoothed: np.ndarray
    x_prior_disp_m: np.ndarray
    var_prior_disp_m2: np.ndarray


def filter_and_smooth(
    z: np.ndarray,
    u: np.ndarray,
    F: np.ndarray,
    B: np.ndarray,
    H: np.ndarray,
    R: float,
    Q: np.ndarray,
    Qu: np.ndarray,
    gap_var: float,
    x0: np.ndarray,
    P0: np.ndarray,
    block: int = CHECKPOINT_STEPS,
    filtered_velocity_out: np.ndarray | None = None,
) -> LeanKalman:
    """Forward filter (checkpointing its prior covariance every ``block`` steps) and
    the input-aware RTS smoother (recomputing each block's covariances backwards).

    Arguments as :func:`pipeline.reconstruct.kalman.kalman_filter`'s (the model's
    matrices unpacked). ``filtered_velocity_out``: an ``(N,)`` array (any float dtype,
    a column view too) that receives the filtered velocity; the smoother then runs in
    place over the filtered means (the same numbers, one ``(N, 3)`` array fewer: a long
    run, docs/long-runs.md) and the result's ``x_filtered`` is ``None``."""
    if block < 1:
        raise ValueError(f"block must be >= 1, got {block}")
    z = np.ascontiguousarray(z, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    F, B, H, Q, Qu = (np.ascontiguousarray(a, dtype=float) for a in (F, B, H, Q, Qu))
    R, gap_var = float(R), float(gap_var)
    if z.size == 0:
        empty = np.empty((0, F.shape[0]))
        return LeanKalman(empty, empty.copy(), np.empty(0), np.empty(0))
    xf, xp0, pp00, checkpoints = _kf_forward_lean(
        z, u, F, B, H, R, Q, Qu, gap_var, np.array(x0, dtype=float),
        np.array(P0, dtype=float), int(block),
    )  # fmt: skip
    in_place = filtered_velocity_out is not None
    if filtered_velocity_out is not None:
        filtered_velocity_out[...] = xf[:, 1]
    xs = _rts_lean(xf, checkpoints, int(block), z, u, F, B, H, R, Q, Qu, gap_var, in_place)
    return LeanKalman(None if in_place else xf, xs, xp0, pp00)
