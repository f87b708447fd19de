"""The tendons' horizontal stiffness k_h = n k_c cos^2(theta) from an actuator run (or
the locked tendons' load cells): least squares of the horizontal force on
``x_a - x_1``, both zero-phase low-passed, with an offset
(:func:`identify_tendon_stiffness`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal as sig

from pipeline.config import IdentifyConfig

__all__ = ["TendonID", "identify_tendon_stiffness"]


@dataclass(frozen=True)
class TendonID:
    """Result of :func:`identify_tendon_stiffness`: ``F = k_h (x_a - x_c) + offset``."""

    k_h_N_per_m: float
    k_h_stderr_N_per_m: float
    offset_N: float
    r2: float
    n_samples: int
    method: str


def identify_tendon_stiffness(
    force_N: np.ndarray,
    actuator_disp_m: np.ndarray | None,
    floor_disp_m: np.ndarray,
    fs_hz: float,
    *,
    config: IdentifyConfig | None = None,
) -> TendonID:
    """k_h by least squares of ``F = k_h (x_a - x_c) + offset``.

    Both sides are zero-phase low-passed at ``config.tendon_lowpass_hz`` first (the
    relation is static, so it is untouched, and the transducer noise on ``x_a - x_c``
    that would bias the slope low is removed). ``actuator_disp_m=None`` means a locked
    actuator (``x_a = 0``). The standard error allows for the residuals' serial
    correlation (AR(1) effective sample size).
    """
    cfg = config or IdentifyConfig()
    F = np.asarray(force_N, dtype=float)
    xc = np.asarray(floor_disp_m, dtype=float)
    xa = np.zeros_like(xc) if actuator_disp_m is None else np.asarray(actuator_disp_m, float)
    if not (F.shape == xc.shape == xa.shape and F.ndim == 1):
        raise ValueError(
            f"identify_tendon_stiffness: force {F.shape}, actuator {xa.shape} and "
            f"floor {xc.shape} must be equal 1-D shapes"
        )
    d = xa - xc
    ok = np.isfinite(F) & np.isfinite(d)
    F, d = F[ok], d[ok]
    if F.size < 100:
        raise ValueError(f"identify_tendon_stiffness: only {F.size} finite samples")
    if cfg.tendon_lowpass_hz < 0.45 * fs_hz and F.size > 60:
        sos = sig.butter(4, cfg.tendon_lowpass_hz, fs=fs_hz, output="sos")
        F = sig.sosfiltfilt(sos, F)
        d = sig.sosfiltfilt(sos, d)
    A = np.column_stack([d, np.ones_like(d)])
    coef, *_ = np.linalg.lstsq(A, F, rcond=None)
    r = F - A @ coef
    if np.std(d) <= 0:
        raise ValueError("identify_tendon_stiffness: x_a - x_c does not vary")
    rho = float(np.corrcoef(r[:-1], r[1:])[0, 1]) if r.size > 2 and np.std(r) > 0 else 0.0
    rho = float(np.clip(rho, 0.0, 0.999))
    n_eff = max(F.size * (1 - rho) / (1 + rho), 3.0)
    s2 = float(np.sum(r**2) / max(n_eff - 2, 1.0)) * n_eff / F.size
    se = math.sqrt(s2 / np.sum((d - d.mean()) ** 2) * F.size / n_eff)
    r2 = 1.0 - float(np.sum(r**2) / np.sum((F - F.mean()) ** 2))
    return TendonID(
        k_h_N_per_m=float(coef[0]),
        k_h_stderr_N_per_m=se,
        offset_N=float(coef[1]),
        r2=r2,
        n_samples=int(F.size),
        method=f"least squares F on (x_a - x_c) + offset, zero-phase low-pass "
        f"{cfg.tendon_lowpass_hz:g} Hz",
    )
