r"""Shear-building structural models with active-tendon control (paper Eq. 1-3).

The equation of motion, with x the floor displacements relative to the base,

.. math::

    M \ddot x + C \dot x + K x = d\,u - M 1 \ddot x_g ,

and in state space, :math:`z = [x; \dot x]`,

.. math::

    \dot z = A z + B u + E \ddot x_g, \quad
    A = \begin{bmatrix} 0 & I \\ -M^{-1}K & -M^{-1}C \end{bmatrix}, \;
    B = \begin{bmatrix} 0 \\ M^{-1} d \end{bmatrix}, \;
    E = \begin{bmatrix} 0 \\ -1 \end{bmatrix}.

``u`` is the horizontal control force on the control floor (unit vector ``d``).
Absolute floor acceleration is :math:`\ddot x + \ddot x_g`.

Tendons (``docs/architecture.md``): n tendons at angle theta connect the actuator at the base to the
control floor. Horizontal force on it: :math:`k_h (x_a - x_c)`,
:math:`k_h = n k_c \cos^2\theta`. With the actuator locked the tendons are a passive
brace adding ``k_h`` at the control floor ("as tested" stiffness). With the loop closed
the actuator command ``x_cmd = x_c + u/k_h`` cancels the passive stiffness, so the laws
are designed on the frame alone with ``u`` acting on the control floor.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg as sla

from pipeline.data import G_M_S2

__all__ = [
    "NOMINAL_RIG",
    "ModalProperties",
    "RigParameters",
    "StateSpace",
    "StructuralModel",
    "Tendons",
    "modal_damping_matrix",
    "shear_building",
    "shear_stiffness_matrix",
]


def _positive_vector(name: str, values: object) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D sequence, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    bad = np.flatnonzero(arr <= 0)
    if bad.size:
        raise ValueError(
            f"{name} must be positive: entry {int(bad[0]) + 1} is {arr[bad[0]]!r} "
            f"(all: {arr.tolist()})"
        )
    return arr


def shear_stiffness_matrix(story_stiffness_N_per_m: object) -> np.ndarray:
    """Tridiagonal stiffness matrix of a shear building from story stiffnesses.

    Story i connects floor i-1 (the base for i = 1) to floor i.
    """
    k = _positive_vector("story_stiffness_N_per_m", story_stiffness_N_per_m)
    n = k.size
    K = np.zeros((n, n))
    for i in range(n):
        K[i, i] += k[i]
        if i + 1 < n:
            K[i, i] += k[i + 1]
            K[i, i + 1] -= k[i + 1]
            K[i + 1, i] -= k[i + 1]
    return K


def modal_damping_matrix(M: np.ndarray, K: np.ndarray, damping_ratios: object) -> np.ndarray:
    r"""Classical damping matrix with given modal damping ratios.

    :math:`C = M \Phi \,\mathrm{diag}(2\zeta_i\omega_i/\mu_i)\, \Phi^T M`, with
    :math:`\mu_i = \phi_i^T M \phi_i`. One ratio for all modes may be given.
    """
    n = M.shape[0]
    zeta = np.atleast_1d(np.asarray(damping_ratios, dtype=float))
    if zeta.size == 1:
        zeta = np.full(n, float(zeta[0]))
    if zeta.size != n:
        raise ValueError(f"damping_ratios: expected 1 or {n} values, got {zeta.size}")
    if np.any(zeta < 0) or not np.all(np.isfinite(zeta)):
        raise ValueError(f"damping_ratios must be finite and >= 0, got {zeta.tolist()}")
    w2, phi = sla.eigh(K, M)
    omega = np.sqrt(w2)
    mu = np.einsum("ij,jk,ki->i", phi.T, M, phi)
    return M @ phi @ np.diag(2.0 * zeta * omega / mu) @ phi.T @ M


@dataclass(frozen=True)
class StateSpace:
    """Continuous state space ``z' = A z + B u + E xg''`` with ``z = [x; x']``."""

    A: np.ndarray
    B: np.ndarray  # (2n,), force on the control floor, N
    E: np.ndarray  # (2n,), ground acceleration, m/s^2

    @property
    def n_states(self) -> int:
        return int(self.A.shape[0])


@dataclass(frozen=True)
class ModalProperties:
    """Natural frequencies (Hz), modal damping ratios and mode shapes (columns,
    normalised to +1 at the top floor), sorted by frequency."""

    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    shapes: np.ndarray


@dataclass(frozen=True)
class StructuralModel:
    """A linear lumped-mass model ``M x'' + C x' + K x = d u - M 1 xg''``.

    Parameters
    ----------
    M, K, C
        Mass (kg), stiffness (N/m) and damping (N s/m) matrices, ``(n, n)``.
    control_floor
        1-based floor on which the horizontal control force acts.
    """

    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    control_floor: int = 1

    def __post_init__(self) -> None:
        M = np.asarray(self.M, dtype=float)
        n = M.shape[0]
        for name in ("M", "K", "C"):
            mat = np.asarray(getattr(self, name), dtype=float)
            if mat.shape != (n, n):
                raise ValueError(f"{name} must be ({n}, {n}), got {mat.shape}")
            if not np.all(np.isfinite(mat)):
                raise ValueError(f"{name} has non-finite entries")
            if not np.allclose(mat, mat.T, rtol=1e-10, atol=1e-12 * max(1.0, abs(mat).max())):
                raise ValueError(f"{name} must be symmetric")
            object.__setattr__(self, name, mat)
        if np.any(np.linalg.eigvalsh(M) <= 0):
            raise ValueError("M must be positive definite (masses > 0)")
        if np.any(np.linalg.eigvalsh(self.K) <= 0):
            raise ValueError("K must be positive definite (story stiffnesses > 0)")
        if not 1 <= self.control_floor <= n:
            raise ValueError(f"control_floor must be in 1..{n}, got {self.control_floor}")

    @property
    def n(self) -> int:
        """Number of stories (degrees of freedom)."""
        return int(self.M.shape[0])

    @property
    def d(self) -> np.ndarray:
        """Control-force location vector (unit at the control floor)."""
        d = np.zeros(self.n)
        d[self.control_floor - 1] = 1.0
        return d

    @cached_property
    def _minv(self) -> np.ndarray:
        return np.linalg.inv(self.M)

    def state_space(self) -> StateSpace:
        """Continuous state-space matrices (A, B, E)."""
        n = self.n
        Minv = self._minv
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ self.K, -Minv @ self.C]])
        B = np.concatenate([np.zeros(n), Minv @ self.d])
        E = np.concatenate([np.zeros(n), -np.ones(n)])
        return StateSpace(A=A, B=B, E=E)

    # ---- output maps: y = Cz z + Du u + Dw xg''
    def output_map(self, quantity: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Output matrices ``(Cz, Du, Dw)`` so that ``y = Cz z + Du u + Dw xg''``.

        ``quantity``: ``rel_disp`` (m), ``rel_vel`` (m/s), ``abs_acc`` (m/s^2),
        ``drift`` (inter-story drift, m), ``control_force`` (N).
        """
        n = self.n
        Minv = self._minv
        zeros = np.zeros((n, n))
        if quantity == "rel_disp":
            return np.hstack([np.eye(n), zeros]), np.zeros(n), np.zeros(n)
        if quantity == "rel_vel":
            return np.hstack([zeros, np.eye(n)]), np.zeros(n), np.zeros(n)
        if quantity == "abs_acc":
            # x'' + xg'' = -M^-1 K x - M^-1 C x' + M^-1 d u   (the xg'' terms cancel)
            return np.hstack([-Minv @ self.K, -Minv @ self.C]), Minv @ self.d, np.zeros(n)
        if quantity == "drift":
            T = np.eye(n) - np.eye(n, k=-1)
            return np.hstack([T, zeros]), np.zeros(n), np.zeros(n)
        if quantity == "control_force":
            return np.zeros((1, 2 * n)), np.ones(1), np.zeros(1)
        raise ValueError(
            f"unknown output quantity {quantity!r}: expected rel_disp, rel_vel, abs_acc, "
            "drift or control_force"
        )

    def modal(self) -> ModalProperties:
        """Modal properties from the complex eigenvalues of A (valid for any C)."""
        ss = self.state_space()
        lam, vec = np.linalg.eig(ss.A)
        keep = lam.imag > 0
        lam, vec = lam[keep], vec[:, keep]
        order = np.argsort(np.abs(lam))
        lam, vec = lam[order], vec[:, order]
        wn = np.abs(lam)
        zeta = -lam.real / wn
        shapes = vec[: self.n, :]
        # make real: rotate each complex shape so its top-floor entry is real
        shapes = shapes / shapes[-1, :]
        return ModalProperties(
            frequencies_hz=wn / (2 * np.pi), damping_ratios=zeta, shapes=shapes.real.copy()
        )

    def with_stiffness_added(self, k_N_per_m: float) -> StructuralModel:
        """A copy with a grounded spring at the control floor (the locked tendons)."""
        K = self.K.copy()
        c = self.control_floor - 1
        K[c, c] += k_N_per_m
        return StructuralModel(M=self.M, K=K, C=self.C, control_floor=self.control_floor)


def shear_building(
    masses_kg: object,
    story_stiffness_N_per_m: object,
    *,
    damping_ratios: object | None = None,
    C: np.ndarray | None = None,
    control_floor: int = 1,
) -> StructuralModel:
    """Build a shear-building :class:`StructuralModel`.

    Give the damping either as modal ratios (one for all modes, or one per mode; of
    the model as built) or as a full ``C`` matrix.
    """
    m = _positive_vector("masses_kg", masses_kg)
    k = _positive_vector("story_stiffness_N_per_m", story_stiffness_N_per_m)
    if m.size != k.size:
        raise ValueError(f"masses_kg has {m.size} entries but story_stiffness_N_per_m has {k.size}")
    M = np.diag(m)
    K = shear_stiffness_matrix(k)
    if (damping_ratios is None) == (C is None):
        raise ValueError("give exactly one of damping_ratios or C")
    Cmat = modal_damping_matrix(M, K, damping_ratios) if C is None else np.asarray(C, float)
    return StructuralModel(M=M, K=K, C=Cmat, control_floor=control_floor)


@dataclass(frozen=True)
class Tendons:
    """Active tendons from the actuator at the base to the control floor."""

    n_tendons: int = 2
    angle_deg: float = 36.0
    stiffness_N_per_m: float = 438e3  # each tendon, k_c
    control_floor: int = 1

    def __post_init__(self) -> None:
        if self.n_tendons < 1:
            raise ValueError(f"n_tendons must be >= 1, got {self.n_tendons}")
        if not 0.0 <= self.angle_deg < 90.0:
            raise ValueError(f"tendon angle_deg must be in [0, 90), got {self.angle_deg}")
        if not self.stiffness_N_per_m > 0:
            raise ValueError(f"tendon stiffness_N_per_m must be > 0, got {self.stiffness_N_per_m}")

    @property
    def cos_theta(self) -> float:
        return float(np.cos(np.deg2rad(self.angle_deg)))

    @property
    def horizontal_stiffness_N_per_m(self) -> float:
        """k_h = n k_c cos^2(theta)."""
        return self.n_tendons * self.stiffness_N_per_m * self.cos_theta**2


@dataclass(frozen=True)
class RigParameters:
    """The shaking-table rig: frame, masses, tendons, modal damping as tested.

    ``damping_ratios_tested`` are the modal ratios of the structure as tested
    (tendons attached, actuator locked); the damping matrix built from them is used
    for the frame model too (the tendons add stiffness, not damping).
    """

    masses_kg: tuple[float, ...] = (981.0, 981.0, 981.0)
    frame_story_stiffness_N_per_m: tuple[float, ...] = (1307e3, 910e3, 1345e3)
    tendons: Tendons = field(default_factory=Tendons)
    damping_ratios_tested: tuple[float, ...] = (0.008, 0.008, 0.008)
    story_height_m: float = 0.76

    def __post_init__(self) -> None:
        m = _positive_vector("masses_kg", self.masses_kg)
        k = _positive_vector("frame_story_stiffness_N_per_m", self.frame_story_stiffness_N_per_m)
        if m.size != k.size:
            raise ValueError("masses_kg and frame_story_stiffness_N_per_m differ in length")
        if not 1 <= self.tendons.control_floor <= m.size:
            raise ValueError(f"tendons.control_floor must be in 1..{m.size}")

    @property
    def n_stories(self) -> int:
        return len(self.masses_kg)

    @cached_property
    def damping_matrix(self) -> np.ndarray:
        tested = shear_building(
            self.masses_kg,
            self.frame_story_stiffness_N_per_m,
            damping_ratios=0.0,
            control_floor=self.tendons.control_floor,
        ).with_stiffness_added(self.tendons.horizontal_stiffness_N_per_m)
        return modal_damping_matrix(tested.M, tested.K, self.damping_ratios_tested)

    def frame_model(self) -> StructuralModel:
        """The frame alone, u acting on the control floor: the control design model."""
        return shear_building(
            self.masses_kg,
            self.frame_story_stiffness_N_per_m,
            C=self.damping_matrix,
            control_floor=self.tendons.control_floor,
        )

    def tested_model(self) -> StructuralModel:
        """As tested: tendons attached, actuator locked (k_h at the control floor)."""
        return self.frame_model().with_stiffness_added(self.tendons.horizontal_stiffness_N_per_m)

    @property
    def tested_story_stiffness_N_per_m(self) -> np.ndarray:
        """Story stiffnesses as tested (valid when the control floor is floor 1)."""
        k = np.array(self.frame_story_stiffness_N_per_m, dtype=float)
        if self.tendons.control_floor == 1:
            k[0] += self.tendons.horizontal_stiffness_N_per_m
        return k


#: The nominal rig (``docs/virtual-lab.md`` lists its values).
NOMINAL_RIG = RigParameters()

#: re-exported for convenience
G = G_M_S2
