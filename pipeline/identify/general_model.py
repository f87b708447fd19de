r"""The general structural model: a full symmetric stiffness and non-proportional damping.

Next to the shear building (:mod:`pipeline.identify.shear_model`) the structure fit
tries a model that can represent a frame. Base excitation FRFs fix only :math:`M^{-1}K`
and :math:`M^{-1}C`, so the control floor's mass is the weighed one (its absolute scale
comes from the measured control force, :mod:`pipeline.identify.mass_scale`), and

* the other floors' masses relative to it: the weighed ones times free ratios
  :math:`r_i` (:math:`n - 1` parameters, as logarithms): with :math:`K` symmetric,
  :math:`M^{-1}K` fixes the mass ratios (measured on the frame day: 1.0021 +- 0.0009 and
  1.0047 +- 0.0009, the Jacobian's errors, against the true 1.0028 and 1.0057; the
  stated errors are the jackknife's, :data:`pipeline.identify.model_choice.JACKKNIFED`);

* a general symmetric positive-definite stiffness :math:`K = L L^T` (:math:`L` lower
  triangular, its diagonal positive: :math:`n(n+1)/2` parameters, the diagonal as
  logarithms), as tested;
* non-proportional damping: classical modal damping of :math:`(M, K)` with ratios
  :math:`\zeta_r` plus one local dashpot :math:`c_d` at the control floor (the tendon
  assembly), :math:`C = C_{modal}(\zeta) + c_d e_c e_c^T`.

Its FRFs come from the complex modes of the state matrix
:math:`A = [[0, I], [-M^{-1}K, -M^{-1}C]]`: relative displacement per base acceleration
:math:`H_x(\omega) = \sum_r R_r / (i\omega - \lambda_r)`, :math:`H_a = 1 - \omega^2 H_x`,
smeared by the Welch window's leakage kernel as the shear model is.
:class:`GeneralStructureProblem` is its weighted complex least-squares problem (the
residual of :class:`~pipeline.identify.shear_model.StructureProblem`).
"""

from __future__ import annotations

import numpy as np

from pipeline.identify.shear_model import StructureProblem
from pipeline.physics.structure import modal_damping_matrix

__all__ = ["GeneralStructureProblem", "complex_modes", "general_frf"]


def complex_modes(
    M: np.ndarray, K: np.ndarray, C: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(frequencies_hz, damping_ratios, shapes)`` of the oscillating complex modes of
    ``M q'' + C q' + K q = 0``, lowest first: ``|lambda| / 2 pi``,
    ``-Re(lambda) / |lambda|``, displacement shapes (columns) scaled to 1 at the top
    floor."""
    lam, vec, _ = _eig(M, K, C)
    keep = lam.imag > 0
    lam, vec = lam[keep], vec[:, keep]
    order = np.argsort(np.abs(lam))
    lam, vec = lam[order], vec[: M.shape[0], order]
    wn = np.abs(lam)
    return wn / (2.0 * np.pi), -lam.real / wn, vec / vec[-1, :]


def _eig(M: np.ndarray, K: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues, eigenvectors and the modal residues ``(2n, n)`` of base acceleration
    to relative displacement of the state form ``z' = A z + b a_g``, ``b = [0; -1]``."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    lam, V = np.linalg.eig(A)
    b = np.concatenate([np.zeros(n), -np.ones(n)])
    beta = np.linalg.solve(V, b)
    R = (V[:n, :] * beta[None, :]).T  # (2n, n): H_x = sum_r R_r / (i w - lam_r)
    return lam, V, R


def general_frf(
    f_hz: np.ndarray, M: np.ndarray, K: np.ndarray, C: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(H_abs_acc, H_rel_disp)`` ``(n_f, n)`` of ``M q'' + C q' + K q = -M 1 a_g`` by
    direct solution, ``H_x = -(K - w^2 M + i w C)^{-1} M 1``, ``H_a = 1 - w^2 H_x``."""
    w = 2.0 * np.pi * np.asarray(f_hz, float)
    Z = K[None] - (w**2)[:, None, None] * M[None] + 1j * w[:, None, None] * C[None]
    rhs = np.broadcast_to(-(M @ np.ones(M.shape[0])), (w.size, M.shape[0]))
    Hx = np.linalg.solve(Z, rhs[..., None])[..., 0]
    return 1.0 - (w**2)[:, None] * Hx, Hx


class GeneralStructureProblem(StructureProblem):
    """Weighted complex least squares of the general model (module docstring).

    ``theta``: the ``n(n+1)/2`` entries of ``L`` (row by row, lower triangle; the
    diagonal as logarithms; ``K = k_scale L L^T``), ``log zeta`` (``n``),
    ``c_d / c_scale`` (the dashpot, may come out slightly negative when there is none)
    and the ``n - 1`` log mass ratios of the floors other than the control floor to the
    given (weighed) masses (:meth:`masses`).
    """

    def __init__(
        self,
        masses: np.ndarray,
        added_K: np.ndarray,
        kinds: tuple[str, ...],
        floors: np.ndarray,
        f_hz: np.ndarray,
        mask: np.ndarray,
        kernel: tuple[np.ndarray, np.ndarray] | None,
        control_floor: int,
        k_scale: float,
        c_scale: float,
    ) -> None:
        super().__init__(masses, added_K, kinds, floors, f_hz, mask, kernel)
        self.control_floor = control_floor
        self.k_scale = float(k_scale)
        self.c_scale = float(c_scale)
        self.tril = np.tril_indices(self.n)
        self.diag_pos = np.flatnonzero(self.tril[0] == self.tril[1])

    @property
    def n_params(self) -> int:
        return self.n * (self.n + 1) // 2 + self.n + 1 + (self.n - 1)

    def theta_from(self, K: np.ndarray, zeta: np.ndarray, c_d: float) -> np.ndarray:
        """The parameters of a stiffness ``K`` (as tested), ratios and dashpot, the
        masses the given ones."""
        L = np.linalg.cholesky(np.asarray(K, float) / self.k_scale)
        ell = L[self.tril].copy()
        ell[self.diag_pos] = np.log(ell[self.diag_pos])
        return np.concatenate([ell, np.log(zeta), [c_d / self.c_scale], np.zeros(self.n - 1)])

    def masses(self, theta: np.ndarray) -> np.ndarray:
        """The floor masses (kg): the given ones, those of the floors other than the
        control floor times their fitted ratios."""
        log_r = np.insert(np.asarray(theta[self.n_params - (self.n - 1) :], float),
                          self.control_floor - 1, 0.0)  # fmt: skip
        return self.m * np.exp(log_r)

    def matrices(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """``(K, C, zeta, c_d)``: the stiffness as tested, the damping matrix, the
        modal ratios of its classical part and the dashpot."""
        n = self.n
        m = n * (n + 1) // 2
        ell = np.array(theta[:m], float)
        ell[self.diag_pos] = np.exp(ell[self.diag_pos])
        L = np.zeros((n, n))
        L[self.tril] = ell
        K = self.k_scale * (L @ L.T)
        zeta = np.exp(theta[m : m + n])
        c_d = float(theta[m + n]) * self.c_scale
        C = modal_damping_matrix(np.diag(self.masses(theta)), K, zeta)
        c = self.control_floor - 1
        C[c, c] += c_d
        return K, C, zeta, c_d

    def model(self, theta: np.ndarray, f_hz: np.ndarray | None = None) -> np.ndarray:
        f = self.f[self.rows] if f_hz is None else np.asarray(f_hz, float)
        K, C, _, _ = self.matrices(theta)
        lam, _, R = _eig(np.diag(self.masses(theta)), K, C)
        w, wts = self.kernel_grid(f)
        inv = 1.0 / (1j * w - lam)  # (n_f, n_k, 2n)
        A = np.einsum("fkr,k->fr", inv, wts)
        B = np.einsum("fkr,k->fr", inv * w**2, wts)
        Hd = A @ R
        Ha = 1.0 - B @ R
        return np.where(self.is_acc, Ha[:, self.floors], Hd[:, self.floors])

    def frequencies(self, theta: np.ndarray) -> np.ndarray:
        K, C, _, _ = self.matrices(theta)
        return complex_modes(np.diag(self.masses(theta)), K, C)[0]

    def damping(self, theta: np.ndarray) -> np.ndarray:
        """The complex modes' damping ratios."""
        K, C, _, _ = self.matrices(theta)
        return complex_modes(np.diag(self.masses(theta)), K, C)[1]
