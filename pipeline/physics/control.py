r"""Control laws behind one interface, each with its design step.

* :class:`NoControl`
* :class:`LinearFeedback` - LQR, :math:`u = -K z`, :math:`K = R^{-1} B^T P` with P from
  the continuous algebraic Riccati equation :math:`A^T P + P A - P B R^{-1} B^T P + Q = 0`
  (:func:`design_lqr`);
* :class:`BangBang` - the Lyapunov (suboptimal) bang-bang law of Eq. 8-12,
  :math:`A^T S + S A = -Q`, :math:`u = -u_{max}\,\mathrm{sgn}(B^T S z)`
  (:func:`design_lyapunov`);
* :class:`ModifiedBangBang` - Eq. 13-19: :math:`v = B^T S z`,
  :math:`y = (v^2 - \alpha^2)/\alpha^2`, :math:`u = -u_{max} v / (\alpha\, p_N(y))` with
  :math:`p_N` the binomial series of :math:`\sqrt{1+y}` truncated after :math:`y^N`:
  :math:`1 + y/2 - y^2/8 + y^3/16 - 5y^4/128 + 7y^5/256` (orders 1 to
  :data:`MAX_SERIES_ORDER` = 5; the paper tested up to five and saw the actuator loop
  go unstable above four). Eq. 19 of the paper prints 3/16 for the
  :math:`y^3` term, contradicting its own Eq. 16 (:math:`\frac12\cdot\frac14\cdot\frac36
  = \frac1{16}`); 1/16 is used, and 3/16 is selectable (``y3_coefficient``) only to
  compare.

Every law saturates at its ``u_max_N`` (the actuator limit). The laws evaluate a batch
of states at once (:meth:`force`); the closed-loop simulator uses the numeric
parameters (:meth:`kernel_params`) in its compiled loop.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import scipy.linalg as sla

__all__ = [
    "BRACE_CANCELLING",
    "COMMAND_FORMULATIONS",
    "LAW_BANG_BANG",
    "LAW_LINEAR",
    "LAW_MODIFIED",
    "LAW_NONE",
    "MAX_SERIES_ORDER",
    "PAPER_FORMULATION",
    "BangBang",
    "ControlLaw",
    "KernelParams",
    "LQRDesign",
    "LinearFeedback",
    "ModifiedBangBang",
    "NoControl",
    "check_command_formulation",
    "command_follows_floor",
    "design_lqr",
    "design_lyapunov",
    "law_from_metadata",
    "series_coefficients",
]

LAW_NONE, LAW_LINEAR, LAW_BANG_BANG, LAW_MODIFIED = 0, 1, 2, 3

#: How a tendon controller turns the law's force u into the actuator command
#: (the ``controller`` record's ``command_formulation``, docs/raw-format.md):
#: ``x_cmd = x_c + u / k_h``, cancelling the tendons' passive brace (the law's plant is
#: the bare frame; a zero law output leaves the frame unbraced). A record without the
#: key means this one (every day recorded before the key existed).
BRACE_CANCELLING = "brace_cancelling"
#: ``x_cmd = u / k_h``, the paper's: the piston is commanded from the law's force, the
#: braced structure is the law's plant, and a zero law output leaves the brace in place.
PAPER_FORMULATION = "paper"
COMMAND_FORMULATIONS = (BRACE_CANCELLING, PAPER_FORMULATION)


def check_command_formulation(name: str, where: str = "command_formulation") -> str:
    """``name`` if it is one of :data:`COMMAND_FORMULATIONS`, else ``ValueError`` naming
    ``where``."""
    if name not in COMMAND_FORMULATIONS:
        raise ValueError(f"{where}: {name!r} is not one of {', '.join(COMMAND_FORMULATIONS)}")
    return name


def command_follows_floor(formulation: str) -> float:
    """The coefficient of the measured control-floor displacement in the actuator
    command: 1 (brace-cancelling) or 0 (the paper's)."""
    return 1.0 if check_command_formulation(formulation) == BRACE_CANCELLING else 0.0


#: Binomial coefficients of sqrt(1 + y) = sum_k c_k y^k (Eq. 16).
_SQRT_SERIES = (1.0, 0.5, -0.125, 0.0625, -5.0 / 128.0, 7.0 / 256.0)
#: The highest series order of the modified bang-bang law (Eq. 16 truncated after y^N).
MAX_SERIES_ORDER = len(_SQRT_SERIES) - 1


def series_coefficients(order: int, *, y3_coefficient: float = 1.0 / 16.0) -> np.ndarray:
    """Coefficients ``c_0..c_N`` of the truncated series of sqrt(1 + y), Eq. 16.

    Parameters
    ----------
    order
        Series order N, 1 to :data:`MAX_SERIES_ORDER` (5).
    y3_coefficient
        The y^3 coefficient: 1/16 is the binomial value (Eq. 16); the paper's
        Eq. 19 prints 3/16, selectable here only to compare.
    """
    if not isinstance(order, int | np.integer) or not 1 <= int(order) <= MAX_SERIES_ORDER:
        raise ValueError(
            f"modified bang-bang order must be an integer 1..{MAX_SERIES_ORDER}, got {order!r}"
        )
    c = np.array(_SQRT_SERIES[: int(order) + 1], dtype=float)
    if order >= 3:
        c[3] = y3_coefficient
    return c


@dataclass(frozen=True)
class KernelParams:
    """Numeric description of a law for the compiled simulation loop."""

    code: int
    gain: np.ndarray  # K (linear) or b (switching row), length n_states
    u_max_N: float
    alpha: float
    coeffs: np.ndarray


@runtime_checkable
class ControlLaw(Protocol):
    """A state-feedback law ``u = f(z)`` with a force limit."""

    @property
    def name(self) -> str: ...

    @property
    def u_max_N(self) -> float: ...

    def force(self, z: np.ndarray) -> np.ndarray:
        """Control force (N) for states ``z`` of shape ``(..., n_states)``."""
        ...

    def kernel_params(self, n_states: int) -> KernelParams: ...

    def metadata(self) -> dict[str, str]:
        """The ``controller`` metadata fields of ``docs/raw-format.md`` this law defines."""
        ...


def _json_list(a: np.ndarray) -> str:
    return json.dumps([float(x) for x in np.ravel(a)])


@dataclass(frozen=True)
class NoControl:
    """No law: zero force (uncontrolled and identification runs)."""

    name: str = "none"

    @property
    def u_max_N(self) -> float:
        return 0.0

    def force(self, z: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(z)[:-1])

    def kernel_params(self, n_states: int) -> KernelParams:
        return KernelParams(LAW_NONE, np.zeros(n_states), 0.0, 1.0, np.zeros(1))

    def metadata(self) -> dict[str, str]:
        return {"law": "none"}


@dataclass(frozen=True)
class LinearFeedback:
    """``u = clip(-K z, +-u_max)`` (LQR); ``u_max_N`` is the actuator limit."""

    K: np.ndarray
    u_max_N: float = math.inf
    Q: np.ndarray | None = None
    R: float | None = None
    name: str = "lqr"

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", np.ravel(np.asarray(self.K, dtype=float)))
        if not self.u_max_N > 0:
            raise ValueError(f"u_max_N must be > 0, got {self.u_max_N}")

    def force(self, z: np.ndarray) -> np.ndarray:
        return np.clip(-(np.asarray(z) @ self.K), -self.u_max_N, self.u_max_N)

    def kernel_params(self, n_states: int) -> KernelParams:
        _check_len(self.K, n_states, "gain_K")
        return KernelParams(LAW_LINEAR, self.K, self.u_max_N, 1.0, np.zeros(1))

    def metadata(self) -> dict[str, str]:
        md = {"law": "lqr", "gain_K": _json_list(self.K), "u_max_kN": f"{self.u_max_N / 1e3:.9g}"}
        if self.Q is not None:
            md["Q"] = json.dumps(np.asarray(self.Q, float).tolist())
        if self.R is not None:
            md["R"] = json.dumps([[float(self.R)]])
        return md


@dataclass(frozen=True)
class BangBang:
    """Lyapunov bang-bang, Eq. 12: ``u = -u_max sgn(b z)``, ``b = B^T S``."""

    b: np.ndarray
    u_max_N: float
    Q: np.ndarray | None = None
    name: str = "bang_bang"

    def __post_init__(self) -> None:
        object.__setattr__(self, "b", np.ravel(np.asarray(self.b, dtype=float)))
        if not (self.u_max_N > 0 and math.isfinite(self.u_max_N)):
            raise ValueError(f"u_max_N must be finite and > 0, got {self.u_max_N}")

    def force(self, z: np.ndarray) -> np.ndarray:
        return -self.u_max_N * np.sign(np.asarray(z) @ self.b)

    def kernel_params(self, n_states: int) -> KernelParams:
        _check_len(self.b, n_states, "switching_row")
        return KernelParams(LAW_BANG_BANG, self.b, self.u_max_N, 1.0, np.zeros(1))

    def metadata(self) -> dict[str, str]:
        md = {"law": "bang_bang", "switching_row": _json_list(self.b)}
        md["u_max_kN"] = f"{self.u_max_N / 1e3:.9g}"
        if self.Q is not None:
            md["Q"] = json.dumps(np.asarray(self.Q, float).tolist())
        return md


@dataclass(frozen=True)
class ModifiedBangBang:
    """Modified bang-bang of order 1-5, Eq. 13-19, saturated at ``u_max_N``.

    ``alpha`` must satisfy ``alpha >= max|v| / sqrt(2)`` (Eq. 17) over the run for the
    series to converge (|y| <= 1); :func:`pipeline.physics.design.design_alpha`
    iterates it on a design record.
    """

    b: np.ndarray
    u_max_N: float
    alpha: float
    order: int = 3
    y3_coefficient: float = 1.0 / 16.0
    Q: np.ndarray | None = None
    name: str = "modified_bang_bang"

    def __post_init__(self) -> None:
        object.__setattr__(self, "b", np.ravel(np.asarray(self.b, dtype=float)))
        series_coefficients(self.order)  # validates the order
        if not (self.u_max_N > 0 and math.isfinite(self.u_max_N)):
            raise ValueError(f"u_max_N must be finite and > 0, got {self.u_max_N}")
        if not (self.alpha > 0 and math.isfinite(self.alpha)):
            raise ValueError(f"alpha must be finite and > 0, got {self.alpha}")

    @property
    def coeffs(self) -> np.ndarray:
        return series_coefficients(self.order, y3_coefficient=self.y3_coefficient)

    def force(self, z: np.ndarray) -> np.ndarray:
        v = np.asarray(z) @ self.b
        a = self.alpha
        y = (v * v - a * a) / (a * a)
        p = np.polynomial.polynomial.polyval(y, self.coeffs)
        u = -self.u_max_N * v / (a * p)
        return np.clip(u, -self.u_max_N, self.u_max_N)

    def kernel_params(self, n_states: int) -> KernelParams:
        _check_len(self.b, n_states, "switching_row")
        return KernelParams(LAW_MODIFIED, self.b, self.u_max_N, self.alpha, self.coeffs)

    def metadata(self) -> dict[str, str]:
        md = {
            "law": "modified_bang_bang",
            "switching_row": _json_list(self.b),
            "u_max_kN": f"{self.u_max_N / 1e3:.9g}",
            "order": str(self.order),
            "alpha": f"{self.alpha:.12g}",
        }
        if self.y3_coefficient != 1.0 / 16.0:
            md["y3_coefficient"] = repr(self.y3_coefficient)
        if self.Q is not None:
            md["Q"] = json.dumps(np.asarray(self.Q, float).tolist())
        return md


def _check_len(vec: np.ndarray, n_states: int, name: str) -> None:
    if vec.size != n_states:
        raise ValueError(f"{name} has {vec.size} entries, the model has {n_states} states")


# --------------------------------------------------------------------------- designs


@dataclass(frozen=True)
class LQRDesign:
    """Result of :func:`design_lqr`: gain K (u = -K z), Riccati solution P, closed-loop
    eigenvalues."""

    K: np.ndarray
    P: np.ndarray
    poles: np.ndarray


def design_lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: float) -> LQRDesign:
    r"""Continuous LQR minimising :math:`J = \int_0^\infty (z^T Q z + R u^2)\, dt`.

    Returns :math:`K = R^{-1} B^T P` with P the stabilising solution of the CARE.
    """
    A = np.asarray(A, float)
    Bm = np.asarray(B, float).reshape(A.shape[0], -1)
    Q = np.asarray(Q, float)
    if not (np.isfinite(R) and R > 0):
        raise ValueError(f"LQR weight R must be finite and > 0, got {R}")
    if Q.shape != A.shape:
        raise ValueError(f"Q must be {A.shape}, got {Q.shape}")
    if np.any(np.linalg.eigvalsh((Q + Q.T) / 2) < -1e-12 * max(1.0, abs(Q).max())):
        raise ValueError("Q must be positive semi-definite")
    Rm = np.array([[float(R)]])
    P = sla.solve_continuous_are(A, Bm, Q, Rm)
    K = np.linalg.solve(Rm, Bm.T @ P).ravel()
    poles = np.linalg.eigvals(A - Bm @ K[None, :])
    return LQRDesign(K=K, P=P, poles=poles)


def design_lyapunov(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Solve the Lyapunov equation ``A^T S + S A = -Q`` (Eq. 9) for S.

    Raises ``ValueError`` if A is not asymptotically stable (the Lyapunov design then
    has no positive-definite solution).
    """
    A = np.asarray(A, float)
    Q = np.asarray(Q, float)
    if Q.shape != A.shape:
        raise ValueError(f"Q must be {A.shape}, got {Q.shape}")
    re_max = float(np.max(np.linalg.eigvals(A).real))
    if re_max >= 0:
        raise ValueError(
            f"A is not stable (largest real part of its eigenvalues is {re_max:.4g} >= 0): "
            "the Lyapunov bang-bang design needs a stable open-loop system"
        )
    S = sla.solve_continuous_lyapunov(A.T, -Q)
    return 0.5 * (S + S.T)


def law_from_metadata(
    law: str,
    *,
    u_max_N: float,
    gain_K: np.ndarray | None = None,
    switching_row: np.ndarray | None = None,
    order: int | None = None,
    alpha: float | None = None,
    y3_coefficient: float = 1.0 / 16.0,
) -> ControlLaw:
    """Rebuild a law from a trial's ``controller`` metadata (not re-designed)."""
    if law == "none":
        return NoControl()
    if law == "lqr":
        if gain_K is None:
            raise ValueError("controller metadata: law 'lqr' needs gain_K")
        return LinearFeedback(K=gain_K, u_max_N=u_max_N)
    if law == "bang_bang":
        if switching_row is None:
            raise ValueError("controller metadata: law 'bang_bang' needs switching_row")
        return BangBang(b=switching_row, u_max_N=u_max_N)
    if law == "modified_bang_bang":
        if switching_row is None or order is None or alpha is None:
            raise ValueError(
                "controller metadata: law 'modified_bang_bang' needs switching_row, order and alpha"
            )
        return ModifiedBangBang(
            b=switching_row,
            u_max_N=u_max_N,
            alpha=alpha,
            order=int(order),
            y3_coefficient=y3_coefficient,
        )
    raise ValueError(
        f"unknown control law {law!r}: expected none, lqr, bang_bang or modified_bang_bang"
    )
