"""References of the production Kalman filter and smoother (``pipeline.reconstruct.kalman``),
for tests and benchmarks: filterpy's per-step predict/update loop, and a plain NumPy
Rauch-Tung-Striebel smoother over its stored covariances."""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

from pipeline.reconstruct import KalmanModel


def filterpy_filter(
    z: np.ndarray,
    u: np.ndarray,
    model: KalmanModel,
    x0: np.ndarray,
    P0: np.ndarray,
    gap_acc_var: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """filterpy ``KalmanFilter`` per-step predict/update loop, same conventions as
    :func:`pipeline.reconstruct.filter_and_smooth` (NaN ``z``: ``update(None)``; NaN
    input: 0 and the process noise inflated by ``gap_acc_var * Qu[j]``).

    Returns
    -------
    x_filtered, P_filtered, x_prior, P_prior
        ``(N, 3)``, ``(N, 3, 3)``, ``(N, 3)``, ``(N, 3, 3)``.
    """
    N = z.size
    m = model.B.shape[1]
    kf = KalmanFilter(dim_x=3, dim_z=1, dim_u=m)
    kf.F = model.F.copy()
    kf.B = model.B.copy()
    kf.H = model.H[None, :].copy()
    kf.R = np.array([[model.R]])
    kf.Q = model.Q.copy()
    kf.x = np.asarray(x0, dtype=float)[:, None].copy()
    kf.P = np.asarray(P0, dtype=float).copy()
    xf = np.empty((N, 3))
    Pf = np.empty((N, 3, 3))
    xp = np.empty((N, 3))
    Pp = np.empty((N, 3, 3))
    for k in range(N):
        if k > 0:
            uk = np.array(u[k], dtype=float)
            miss = np.isnan(uk)
            Qk = model.Q
            if miss.any():
                Qk = model.Q + gap_acc_var * model.Qu[miss].sum(axis=0)
                uk[miss] = 0.0
            kf.predict(u=uk[:, None], Q=Qk)
        xp[k] = kf.x[:, 0]
        Pp[k] = kf.P
        kf.update(None if np.isnan(z[k]) else z[k])
        xf[k] = kf.x[:, 0]
        Pf[k] = kf.P
    return xf, Pf, xp, Pp


def rts_smoother_numpy(
    x_filtered: np.ndarray,
    P_filtered: np.ndarray,
    x_prior: np.ndarray,
    P_prior: np.ndarray,
    F: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Rauch-Tung-Striebel smoother over stored filter output, in plain NumPy::

        C_k = P_{k|k} F^T P_{k+1|k}^-1
        x_{k|N} = x_{k|k} + C_k (x_{k+1|N} - x_{k+1|k})
        P_{k|N} = P_{k|k} + C_k (P_{k+1|N} - P_{k+1|k}) C_k^T

    with the stored priors ``x_{k+1|k}`` (which hold the input term ``B u``; filterpy's
    own ``rts_smoother`` recomputes them as ``F x`` and so drops it).

    Returns
    -------
    x_smoothed, P_smoothed
    """
    xs = np.array(x_filtered, dtype=float)
    Ps = np.array(P_filtered, dtype=float)
    for k in range(xs.shape[0] - 2, -1, -1):
        C = Ps[k] @ F.T @ np.linalg.inv(P_prior[k + 1])
        xs[k] = xs[k] + C @ (xs[k + 1] - x_prior[k + 1])
        Ps[k] = Ps[k] + C @ (Ps[k + 1] - P_prior[k + 1]) @ C.T
    return xs, Ps
