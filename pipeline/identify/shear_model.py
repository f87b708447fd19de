r"""The shear-building FRF model the structure fit adjusts.

A classically damped shear building under base acceleration, by modal superposition:

.. math:: H_x(\omega) = -\sum_r \frac{\phi_r \Gamma_r}
          {\omega_r^2 - \omega^2 + 2 i \zeta_r \omega_r \omega}, \qquad
          H_a = 1 - \omega^2 H_x ,

(:func:`shear_building_frf`), and :class:`StructureProblem`, its weighted complex
least-squares residual on measured H1 FRFs, optionally smeared by the Welch window's
leakage kernel exactly as the estimator smears the true FRF.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla

from pipeline.physics.structure import shear_stiffness_matrix

__all__ = ["StructureProblem", "modal_params", "shear_building_frf"]


def modal_params(
    masses_kg: np.ndarray, story_k: np.ndarray, added_K: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(omega_n, phi, gamma)``: mass-normalised modes and participation phi^T M 1."""
    M = np.diag(masses_kg)
    K = shear_stiffness_matrix(story_k) + added_K
    w2, phi = sla.eigh(K, M)
    gamma = phi.T @ masses_kg
    return np.sqrt(np.maximum(w2, 0.0)), phi, gamma


def _h_disp(
    f_hz: np.ndarray, wn: np.ndarray, zeta: np.ndarray, phi: np.ndarray, gamma: np.ndarray
) -> np.ndarray:
    """Base acceleration -> relative displacement, ``(n_f, n)``, modal superposition."""
    w = 2.0 * np.pi * np.asarray(f_hz, dtype=float)[..., None]
    denom = wn**2 - w**2 + 2j * zeta * wn * w
    return -(1.0 / denom) @ (phi * gamma).T


def shear_building_frf(
    f_hz: np.ndarray,
    masses_kg: Sequence[float] | np.ndarray,
    story_stiffness_N_per_m: Sequence[float] | np.ndarray,
    damping_ratios: Sequence[float] | np.ndarray,
    *,
    added_stiffness_N_per_m: float = 0.0,
    control_floor: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """FRFs of a classically damped shear building under base acceleration.

    Returns ``(H_abs_acc, H_rel_disp)``, each ``(n_f, n)``: floor absolute acceleration
    per unit base acceleration, and floor relative displacement (m) per unit base
    acceleration (m/s^2). ``added_stiffness_N_per_m`` is a grounded spring at
    ``control_floor`` (locked tendons); ``damping_ratios`` are the modal ratios of the
    structure with it.
    """
    m = np.asarray(masses_kg, dtype=float)
    added = np.zeros((m.size, m.size))
    added[control_floor - 1, control_floor - 1] = added_stiffness_N_per_m
    wn, phi, gamma = modal_params(m, np.asarray(story_stiffness_N_per_m, float), added)
    Hd = _h_disp(np.asarray(f_hz, float), wn, np.asarray(damping_ratios, float), phi, gamma)
    w2 = (2.0 * np.pi * np.asarray(f_hz, float)[:, None]) ** 2
    return 1.0 - w2 * Hd, Hd


class StructureProblem:
    """Weighted complex least squares of the shear-building FRF model."""

    def __init__(
        self,
        masses: np.ndarray,
        added_K: np.ndarray,
        kinds: tuple[str, ...],
        floors: np.ndarray,
        f_hz: np.ndarray,
        mask: np.ndarray,
        kernel: tuple[np.ndarray, np.ndarray] | None,
    ) -> None:
        self.m = masses
        self.n = masses.size
        self.added_K = added_K
        self.is_acc = np.array([k == "abs_acc" for k in kinds])
        self.floors = floors
        self.f = f_hz
        self.mask = mask
        self.kernel = kernel
        rows = np.flatnonzero(mask.any(axis=1))
        self.rows = rows

    def params(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.exp(theta[: self.n]), np.exp(theta[self.n :])

    def kernel_grid(self, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The angular frequencies ``(n_f, n_k, 1)`` (rad/s) at which a model FRF is
        evaluated for the bins ``f`` (Hz), and the weights ``(n_k,)`` that smear it as
        the window does (:func:`pipeline.identify.spectra.leakage_kernel`); one point of
        weight 1 a bin without the leakage correction."""
        if self.kernel is None:
            ff = f[:, None]
            wts = np.ones((1,))
        else:
            offs, wts = self.kernel
            ff = f[:, None] - offs[None, :]
        return 2.0 * np.pi * ff[..., None], wts

    def model(self, theta: np.ndarray, f_hz: np.ndarray | None = None) -> np.ndarray:
        """Model FRF ``(n_f, n_out)`` at ``f_hz`` (default: the fitted rows)."""
        f = self.f[self.rows] if f_hz is None else np.asarray(f_hz, float)
        k, zeta = self.params(theta)
        wn, phi, gamma = modal_params(self.m, k, self.added_K)
        w, wts = self.kernel_grid(f)
        inv = 1.0 / (wn**2 - w**2 + 2j * zeta * wn * w)  # (n_f, n_k, n_modes)
        A = np.einsum("fkr,k->fr", inv, wts)  # kernel-smoothed modal terms
        B = np.einsum("fkr,k->fr", inv * w**2, wts)
        P = (phi * gamma).T  # (n_modes, n)
        Hd = -A @ P  # relative displacement per base acceleration
        Ha = 1.0 + B @ P  # absolute acceleration: 1 - w^2 H_d
        return np.where(self.is_acc, Ha[:, self.floors], Hd[:, self.floors])

    def residual(self, theta: np.ndarray, H: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        r = (self.model(theta) - H[self.rows]) / sigma[self.rows]
        r = r[self.mask[self.rows]]
        return np.concatenate([r.real, r.imag])

    def frequencies(self, theta: np.ndarray) -> np.ndarray:
        k, _ = self.params(theta)
        wn, _, _ = modal_params(self.m, k, self.added_K)
        return wn / (2.0 * np.pi)
