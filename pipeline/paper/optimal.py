r"""The offline J-optimal constrained control (Eq. 4-7): the reference no causal law can beat.

:func:`optimal_control` minimises :math:`J = \frac12\int z^T Q z\,dt` under
:math:`|u| \le u_{max}` with the whole record known; :func:`optimal_row` turns its
result into a row of the variants table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import scipy.optimize as opt

from pipeline.data import G_M_S2
from pipeline.paper.config import PaperConfig
from pipeline.paper.study import StudyResult, StudyRow, horizontal_per_paper_force
from pipeline.physics.design import DesignCase
from pipeline.physics.discretise import discretise
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.simulate import ground_on_grid
from pipeline.physics.structure import StructuralModel

__all__ = ["OptimalResult", "optimal_control", "optimal_row"]


@numba.njit(cache=True)
def _forward(Phi, Gc, E0, E1, u, w):  # pragma: no cover - compiled
    n = Phi.shape[0]
    N = u.shape[0]
    z = np.zeros((N + 1, n))
    for k in range(N):
        for i in range(n):
            acc = Gc[i] * u[k] + E0[i] * w[k] + E1[i] * w[k + 1]
            for j in range(n):
                acc += Phi[i, j] * z[k, j]
            z[k + 1, i] = acc
    return z


@numba.njit(cache=True)
def _backward(Phi, Gc, Q, z, cw):  # pragma: no cover - compiled
    # discrete co-state: lam_N = cw_N Q z_N, lam_k = Phi^T lam_{k+1} + cw_k Q z_k;
    # dJ/du_k = Gc^T lam_{k+1}
    n = Phi.shape[0]
    N = z.shape[0] - 1
    lam = np.zeros(n)
    tmp = np.zeros(n)
    grad = np.zeros(N)
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += Q[i, j] * z[N, j]
        lam[i] = cw[N] * s
    for k in range(N - 1, -1, -1):
        s = 0.0
        for i in range(n):
            s += Gc[i] * lam[i]
        grad[k] = s
        for i in range(n):
            a = 0.0
            for j in range(n):
                a += Phi[j, i] * lam[j]
            b = 0.0
            for j in range(n):
                b += Q[i, j] * z[k, j]
            tmp[i] = a + cw[k] * b
        for i in range(n):
            lam[i] = tmp[i]
    return grad


@dataclass(frozen=True)
class OptimalResult:
    """The J-optimal control under ``|u| <= u_max`` with the whole record known.

    ``u_N`` is held over each step of ``t_s`` (ZOH); ``switching_N`` is the discrete
    ``B^T lambda`` (the gradient of J), whose sign gives Eq. 6 where it is not zero.
    """

    t_s: np.ndarray
    u_N: np.ndarray
    z: np.ndarray
    switching: np.ndarray
    cost_J: float
    cost_uncontrolled_J: float
    kkt_residual: float
    iterations: int
    converged: bool
    saturated_fraction: float
    message: str


def optimal_control(
    model: StructuralModel,
    ground: GroundMotion,
    u_max_N: float,
    Q: np.ndarray,
    *,
    rate_hz: float = 100.0,
    max_iter: int = 20000,
    kkt_rtol: float = 1e-5,
    duration_s: float | None = None,
) -> OptimalResult:
    r"""Minimise :math:`J = \frac12\int_0^{t_f} z^T Q z\,dt` s.t. :math:`|u| \le u_{max}`.

    The plant is discretised exactly (ZOH for u, first-order hold for the record) at
    ``rate_hz``, J by the trapezoid rule on that grid. J is then a convex quadratic in
    the control samples, whose gradient is the discrete co-state of Eq. 7 integrated
    backward from :math:`\lambda(t_f) = 0` (plus the trapezoid end weight); the box
    constraint is handled by L-BFGS-B (projected quasi-Newton). Convex problem, so the
    KKT point found is the global optimum of the discrete problem. KKT: ``u = -u_max``
    where the gradient is positive, ``+u_max`` where negative, and gradient zero in
    between (singular arcs, where Eq. 6 does not determine u).
    """
    ss = model.state_space()
    h = 1.0 / rate_hz
    d = discretise(ss.A, h, zoh=ss.B, foh=ss.E)
    Phi, Gc, E0, E1 = d.transition, d.zoh_gain, d.foh_gain_start, d.foh_gain_end
    w = ground_on_grid(ground, h, duration_s)
    N = w.size - 1
    cw = np.full(N + 1, h)
    cw[0] = cw[-1] = h / 2
    Qc = np.ascontiguousarray(Q, dtype=float)

    def cost(z: np.ndarray) -> float:
        return 0.5 * float(np.sum(cw * np.einsum("ki,ij,kj->k", z, Qc, z)))

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        z = _forward(Phi, Gc, E0, E1, x * u_max_N, w)
        return cost(z), _backward(Phi, Gc, Qc, z, cw) * u_max_N

    x0 = np.zeros(N)
    J0, g0 = fun(x0)
    res = opt.minimize(
        fun,
        x0,
        jac=True,
        method="L-BFGS-B",
        bounds=[(-1.0, 1.0)] * N,
        options={
            "maxiter": max_iter,
            "maxfun": 2 * max_iter,
            "ftol": 1e-15,
            "gtol": 1e-12,
            "maxcor": 30,
        },
    )
    x = np.clip(res.x, -1.0, 1.0)
    J, g = fun(x)
    at_lo, at_hi = x <= -1 + 1e-9, x >= 1 - 1e-9
    pg = np.where(at_lo, np.minimum(g, 0.0), np.where(at_hi, np.maximum(g, 0.0), g))
    kkt = float(np.max(np.abs(pg)) / max(np.max(np.abs(g0)), 1e-300))
    z = _forward(Phi, Gc, E0, E1, x * u_max_N, w)
    return OptimalResult(
        t_s=h * np.arange(N + 1),
        u_N=x * u_max_N,
        z=z,
        switching=g / u_max_N,
        cost_J=J,
        cost_uncontrolled_J=J0,
        kkt_residual=kkt,
        iterations=int(res.nit),
        converged=kkt <= kkt_rtol,
        saturated_fraction=float(np.mean(at_lo | at_hi)),
        message=str(res.message),
    )


def optimal_row(
    cfg: PaperConfig, case: DesignCase, study: StudyResult, opt_res: OptimalResult
) -> StudyRow:
    """The optimal control's peaks, for the variants table."""
    model = case.model
    n = model.n
    r0 = study.row("none")
    Cz, Du, _ = model.output_map("abs_acc")
    u_node = np.append(opt_res.u_N, opt_res.u_N[-1])
    acc = opt_res.z @ Cz.T + u_node[:, None] * Du[None, :]
    # the force jumps at the nodes: the acceleration just before each node counts too
    u_prev = np.insert(opt_res.u_N, 0, 0.0)
    acc_prev = opt_res.z @ Cz.T + u_prev[:, None] * Du[None, :]
    d = float(np.max(np.abs(opt_res.z[:, :n])))
    a = float(max(np.max(np.abs(acc)), np.max(np.abs(acc_prev))))
    f = float(np.max(np.abs(opt_res.u_N)))
    return StudyRow(
        law="optimal",
        order=None,
        label="optimal",
        peak_force_kN=f / horizontal_per_paper_force(cfg) / 1e3,
        peak_horizontal_force_kN=f / 1e3,
        peak_disp_mm=d * 1e3,
        peak_acc_g=a / G_M_S2,
        disp_reduction_pct=100 * (1 - d * 1e3 / r0.peak_disp_mm),
        acc_reduction_pct=100 * (1 - a / G_M_S2 / r0.peak_acc_g),
        cost_J=opt_res.cost_J,
        design={
            "rate_hz": cfg.optimal.rate_hz,
            "iterations": opt_res.iterations,
            "kkt_residual": opt_res.kkt_residual,
            "saturated_fraction": opt_res.saturated_fraction,
        },
    )
