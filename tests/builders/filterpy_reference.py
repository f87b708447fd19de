"""filterpy reference for the project's compiled Kalman filter (tests and benchmarks)."""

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
    :func:`pipeline.reconstruct.kalman_filter` (NaN ``z``: ``update(None)``; NaN input:
    0 and the process noise inflated by ``gap_acc_var * Qu[j]``)."""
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
