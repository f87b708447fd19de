r"""The masses' absolute scale from the measured control force.

Base-excitation FRFs fix only :math:`M^{-1}K` and :math:`M^{-1}C`: the structure fit
(:mod:`pipeline.identify.structure`) takes the weighed masses :math:`M_w` and its
:math:`K_w`, :math:`C_w` are right only up to the factor by which the dynamic masses
exceed the weighed ones. The actuator-identification run gives that factor: the table is
at rest, the tendons' load cells measure the force :math:`F` on the control floor
:math:`c` and the floors' accelerometers the response, and the structure there is the
frame alone (the load cells measure the whole tendon force):

.. math::

    s M_w \ddot x + s C_w \dot x + (s K_{t,w} - k_b e_c e_c^T) x = e_c F,

with :math:`K_{t,w}` the fitted stiffness as tested (the locked tendons' brace
:math:`k_b` in it, identified in newtons per metre from the load cells, so not scaled)
and :math:`s` the one mass scale, dynamic over weighed. The floor accelerations per
force, :math:`H_a(\omega) = -\omega^2 Z(\omega)^{-1} e_c`, are fitted in :math:`\ln s`
by weighted complex least squares to the Welch H1 of the force to the floors' absolute
accelerations (the H1 standard errors as weights, the model smeared by the window's
leakage kernel as the structure fit's is), over the coherent bins of the structure
band. The stated error is the Jacobian's times the fit's Birge ratio.

One scale here, the per-floor ratios elsewhere: with the force on one floor and
:math:`M^{-1}K`, :math:`M^{-1}C` fixed by base excitation, the force FRF resolves only
:math:`M^{-1} e_c`, i.e. the control floor's mass (at high frequency the accelerance
tends to :math:`1 / m_c`; per-floor factors :math:`s_i` enter the model only as
:math:`s_c`). The other floors' masses relative to it come from the symmetry of
:math:`K`: the general structural model fits those ratios
(:mod:`pipeline.identify.general_model`), and ``masses_kg`` given here already carry
them. So :math:`s` is the control floor's dynamic over its weighed mass, and every floor
is scaled by it. Measured on the frame day: :math:`s` = 1.02373 +- 0.00039 against the
true 1.02343 of floor 1 (the floors' true factors 1.0234, 1.0263, 1.0293). The scale
is used where it is resolved (:data:`MASS_SCALE_MIN_Z`, :data:`MASS_SCALE_MIN_REL_DIFF`);
else the weighed masses stay and the record says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize as so

from pipeline.config import IdentifyConfig
from pipeline.identify.spectra import (
    birge_ratio,
    h1_sigma,
    jacobian_stderr,
    leakage_kernel,
    welch_frf,
)

__all__ = [
    "MASS_SCALE_MIN_REL_DIFF",
    "MASS_SCALE_MIN_Z",
    "MassScale",
    "force_accelerance",
    "identify_mass_scale",
]

#: The measured mass scale replaces the weighed masses where it differs from 1 by more
#: than this many (stated) standard errors and by more than
#: :data:`MASS_SCALE_MIN_REL_DIFF`. Measured: on shear-rig days (weighed masses exact)
#: the scale is 1 within its sigma; on the frame days 1.02-1.03, many sigma away.
MASS_SCALE_MIN_Z = 5.0
MASS_SCALE_MIN_REL_DIFF = 0.005


@dataclass(frozen=True)
class MassScale:
    """The fitted mass scale (dynamic over weighed masses) and whether it is used.

    ``stderr`` is the stated standard error (the statistical one, ``stderr_statistical``,
    times the fit's Birge ratio); ``z`` is ``(scale - 1) / stderr``; ``used`` says
    whether the model's masses, stiffness and damping carry the scale
    (:data:`MASS_SCALE_MIN_Z`), ``reason`` why not where not."""

    scale: float
    stderr: float
    stderr_statistical: float
    reduced_chi2: float
    n_bins: int
    source: str
    used: bool
    reason: str = ""

    @property
    def z(self) -> float:
        """``(scale - 1) / stderr``."""
        d = self.scale - 1.0
        return d / self.stderr if self.stderr > 0 else math.copysign(math.inf, d)

    @property
    def applied(self) -> float:
        """The factor the model's masses carry: ``scale`` where used, else 1."""
        return self.scale if self.used else 1.0

    @property
    def applied_rel_stderr(self) -> float:
        """The relative standard error the applied factor adds: ``stderr / scale``
        where used, else 0 (the weighed masses are taken as known)."""
        return self.stderr / self.scale if self.used else 0.0

    def record(self) -> dict[str, Any]:
        """The ``identify_mass_scale`` step's parameters."""
        return {
            "source": self.source,
            "method": "weighted complex least squares of the floor accelerations per "
            "measured control force (table at rest), ln(scale) on the structure fit's "
            "M^-1 K and M^-1 C",
            "mass_scale": self.scale,
            "stderr": self.stderr,
            "stderr_statistical": self.stderr_statistical,
            "z": self.z,
            "reduced_chi2": self.reduced_chi2,
            "n_bins_used": self.n_bins,
            "criterion": f"|z| > {MASS_SCALE_MIN_Z:g} and |scale - 1| > "
            f"{100 * MASS_SCALE_MIN_REL_DIFF:g} %",
            "used": self.used,
            **({"reason": self.reason} if self.reason else {}),
        }


def force_accelerance(
    f_hz: np.ndarray,
    masses_kg: np.ndarray,
    K_N_per_m: np.ndarray,
    C_N_s_per_m: np.ndarray,
    control_floor: int,
) -> np.ndarray:
    """Absolute floor accelerations per force on ``control_floor`` (table at rest),
    ``(n_f, n)``: ``-w^2 (K - w^2 M + i w C)^{-1} e_c`` (m/s^2 per N)."""
    w = 2.0 * np.pi * np.asarray(f_hz, float)
    M = np.diag(np.asarray(masses_kg, float))
    Z = K_N_per_m[None] - (w**2)[:, None, None] * M[None] + 1j * w[:, None, None] * C_N_s_per_m
    e = np.zeros(M.shape[0])
    e[control_floor - 1] = 1.0
    X = np.linalg.solve(Z, np.broadcast_to(e, (w.size, e.size))[..., None])[..., 0]
    return -(w**2)[:, None] * X


def _accept(scale: float, stderr: float) -> tuple[bool, str]:
    """Whether the scale is resolved, and the reason where it is not."""
    rel = abs(scale - 1.0)
    z = rel / stderr if stderr > 0 else math.inf
    if not math.isfinite(scale) or not math.isfinite(stderr):
        return False, "the fit gave no finite scale"
    if z <= MASS_SCALE_MIN_Z:
        return False, (
            f"the scale {scale:.5f} +- {stderr:.2g} is within {MASS_SCALE_MIN_Z:g} sigma of "
            "1: the weighed masses agree with the measured force"
        )
    if rel <= MASS_SCALE_MIN_REL_DIFF:
        return False, (f"the scale {scale:.5f} is within {100 * MASS_SCALE_MIN_REL_DIFF:g} % of 1")
    return True, ""


def identify_mass_scale(
    force_N: np.ndarray,
    abs_acc_m_s2: np.ndarray,
    fs_hz: float,
    *,
    masses_kg: np.ndarray,
    tested_K_N_per_m: np.ndarray,
    damping_C: np.ndarray,
    locked_brace_N_per_m: float,
    control_floor: int,
    config: IdentifyConfig | None = None,
    label: str = "",
) -> MassScale:
    """Fit the mass scale of the module docstring to one actuator-identification run.

    Parameters
    ----------
    force_N, abs_acc_m_s2
        The measured control force ``(N,)`` and the floors' absolute accelerations
        ``(N, n)`` (finite, uniform time base at ``fs_hz``, table at rest).
    masses_kg, tested_K_N_per_m, damping_C
        The structure fit's weighed masses, stiffness as tested (with the locked brace)
        and damping matrix.
    locked_brace_N_per_m
        The tendons' stiffness the structure felt in the fit (``k_b``), taken out for
        the frame alone.
    control_floor
        1-based floor the force acts on.

    Raises
    ------
    ValueError
        No bin coherent enough in the structure band, or inputs of the wrong shapes.
    """
    cfg = config or IdentifyConfig()
    F = np.asarray(force_N, float)
    Y = np.asarray(abs_acc_m_s2, float)
    m = np.asarray(masses_kg, float)
    if Y.ndim != 2 or Y.shape != (F.size, m.size):
        raise ValueError(
            f"identify_mass_scale: accelerations {Y.shape} against force {F.shape} and "
            f"{m.size} masses"
        )
    wf = welch_frf(
        [F], [Y], fs_hz, segment_s=cfg.welch_segment_s, overlap=cfg.welch_overlap,
        band_hz=cfg.band_hz,
    )  # fmt: skip
    H, coh = wf.estimate()
    sigma = h1_sigma(H, coh, wf.n_effective)
    mask = (coh >= cfg.coherence_min) & (sigma > 0)
    if mask.sum() < 4:
        raise ValueError(
            f"identify_mass_scale: only {int(mask.sum())} bins of force to floor "
            f"acceleration with coherence >= {cfg.coherence_min} in {label or 'the run'}"
        )
    offs, wts = (
        leakage_kernel(wf.window, fs_hz) if cfg.leakage_correction else (np.zeros(1), np.ones(1))
    )
    f_grid = (wf.f_hz[:, None] - offs[None, :]).ravel()
    c = control_floor - 1
    brace = np.zeros_like(tested_K_N_per_m)
    brace[c, c] = locked_brace_N_per_m

    def model(theta: np.ndarray) -> np.ndarray:
        s = math.exp(float(theta[0]))
        Ha = force_accelerance(f_grid, s * m, s * tested_K_N_per_m - brace, s * damping_C,
                               control_floor)  # fmt: skip
        return np.einsum("fkn,k->fn", Ha.reshape(wf.f_hz.size, offs.size, m.size), wts)

    def residual(theta: np.ndarray) -> np.ndarray:
        r = ((model(theta) - H) / np.where(mask, sigma, 1.0))[mask]
        return np.concatenate([r.real, r.imag])

    res = so.least_squares(residual, np.zeros(1), method="lm", x_scale=1.0)
    _cov, se_theta, chi2 = jacobian_stderr(res)
    scale = math.exp(float(res.x[0]))
    se_stat = scale * float(se_theta[0]) / math.sqrt(chi2) if chi2 > 0 else math.nan
    se = se_stat * birge_ratio(chi2)
    used, reason = _accept(scale, se)
    return MassScale(
        scale=scale,
        stderr=se,
        stderr_statistical=se_stat,
        reduced_chi2=chi2,
        n_bins=int(mask.sum()),
        source=label,
        used=used,
        reason=reason,
    )
