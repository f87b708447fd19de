r"""Small-signal model of the closed control loop and its stability margins.

A law is linearised at the rest state (:func:`small_signal_gain`): LQR is its gain K;
the modified bang-bang law of order N, :math:`u = -u_{max} v / (\alpha p_N(y))` with
:math:`y = (v^2 - \alpha^2)/\alpha^2`, has at :math:`v = 0` (:math:`y = -1`) the slope
:math:`u_{max} / (\alpha\, S_N(-1))` on :math:`v = b z`, where :math:`S_N(-1) =
p_N(-1)` = 0.5, 0.375, 0.3125, 0.2734, 0.2461 for orders 1-5: a state-feedback row
:math:`g = u_{max} b / (\alpha S_N(-1))`. The plain bang-bang law
(:math:`u = -u_{max}\,\mathrm{sgn}(v)`) has no small-signal gain: its slope at
:math:`v = 0` is infinite, so its gain margin is 0 by this definition (any loop whose
phase reaches -180 degrees limit-cycles under a relay; the describing function gives
the amplitude), and :func:`small_signal_gain` returns ``None`` for it.

The loop (:class:`LoopSpec`) is the one the simulator runs
(:mod:`pipeline.physics.simulate`): the frame, the tendons (``k_h``, true or
identified) and the controller's command :math:`x_{cmd} = x_1 + u / k_{cmd}`
(brace-cancelling) or :math:`u / k_{cmd}` (the paper's formulation), the
actuator (:class:`~pipeline.physics.actuator.ActuatorDynamics`: servo order 1,
:math:`g_a e^{-s\tau}/(1 + s/\omega_a)`, or 2, the valve and the oil column with the
floor's motion fed back into the stroke), the digital controller (rate,
zero-order hold, ``delay_samples``), the velocities read through the analog velocity
chain (low-pass + differentiator; displacement read directly), or the exact states
without it. With ``tendon_horizontal_stiffness_N_per_m = 0`` the law's force acts
directly on the control floor through the actuator dynamics (an ideal force actuator
when its bandwidth is None and its delay 0).

The loop is discretised exactly at the controller's sample period T
(:mod:`pipeline.physics.discretise`): the plant between samples by the matrix
exponential, the command held (ZOH) and delayed by
:math:`D = d\,T + \tau` (the actuator delay rounded to the simulation step, as
:func:`~pipeline.physics.simulate.simulate_loop` applies it), a fractional part of a
sample included (a "modified z-transform": two input matrices). The inner feedback of
the command (:math:`x_1` into :math:`x_{cmd}`) is part of the plant. The loop is broken
at the law's force command u: :math:`L(z) = g\,P(z)`, with P from u to the
controller's inputs, so the closed loop is :math:`1 + L(z) = 0` and a gain margin
below 1 means the linearised loop is unstable (a limit cycle for the saturating laws).

:func:`loop_margins` sweeps :math:`L(e^{j\omega T})` up to the Nyquist frequency (all
frequencies in one compiled loop, :func:`sweep_response`) and refines the crossings by Brent's
method (all together, :func:`brentq_all`, on the one-solve-a-point evaluator).
Conventions are python-control's
(``control.stability_margins``, checked in the tests): the gain margin is
:math:`1/|L|` at the phase crossing (phase -180 degrees, :math:`L` on the negative
real axis) whose margin is closest to 1 in log; the phase margin is
:math:`\angle L + 180` degrees at the gain crossover (:math:`|L| = 1`) with the
smallest magnitude.

A process computes each discrete loop (:func:`discrete_loop`), each law's margins
(:func:`law_margins`) and each loop's sweep solutions (:func:`sweep_response`) once per
value of their arguments and hands the same result to every later call: a day's
repeated trials, its laws on one loop, loop health's two break points and a design's
trial gains share them, with the values of a computation each.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np
import scipy.optimize as opt

from pipeline.physics.control import (
    BRACE_CANCELLING,
    BangBang,
    ControlLaw,
    LinearFeedback,
    ModifiedBangBang,
    NoControl,
)
from pipeline.physics.discretise import delayed_zoh
from pipeline.physics.simulate import (
    ActuatorDynamics,
    DigitalController,
    LoopPlant,
    VelocityChain,
    direct_force_plant,
    tendon_plant,
    with_analog_velocity,
)
from pipeline.physics.structure import StructuralModel
from pipeline.physics.value_memo import ValueMemo

#: Relative tolerance of every gain-margin check (:func:`below_margin`). A design for a
#: margin m meets m to the rounding of the linear algebra under it (a margin of 1.5 has
#: come out as 1.4999999999999998 with one LAPACK build and 1.5000000000000002 with
#: another), so a margin counts as below m only when it is below m by more than this.
MARGIN_RTOL = 1e-6


def below_margin(gain_margin: float, required: float) -> bool:
    """Whether ``gain_margin`` is below ``required`` by more than :data:`MARGIN_RTOL`.

    Parameters
    ----------
    gain_margin : float
        The loop's gain margin (NaN: not computed, never below).
    required : float
        The margin asked for; 0 or less asks for none.

    Returns
    -------
    bool
        True when ``gain_margin < required * (1 - MARGIN_RTOL)``.
    """
    return bool(required > 0 and gain_margin < required * (1.0 - MARGIN_RTOL))


__all__ = [
    "ACTUATOR_INPUT",
    "BREAK_POINTS",
    "LAW_OUTPUT",
    "MARGIN_RTOL",
    "DiscreteLoop",
    "DominantPole",
    "LoopMargins",
    "LoopSpec",
    "below_margin",
    "break_row",
    "brentq_all",
    "discrete_loop",
    "dominant_pole",
    "frequency_grid",
    "law_margins",
    "loop_margins",
    "loop_plant",
    "series_at_minus_one",
    "small_signal_gain",
    "sweep_response",
]


def series_at_minus_one(law: ModifiedBangBang) -> float:
    """``S_N(-1)``: the law's truncated series of sqrt(1 + y) at y = -1 (v = 0)."""
    return float(np.polynomial.polynomial.polyval(-1.0, law.coeffs))


def small_signal_gain(law: ControlLaw) -> np.ndarray | None:
    """The law's state-feedback row gain at z = 0 (``u = -g . y`` for small y).

    LQR: K; modified bang-bang: ``u_max b / (alpha S_N(-1))``; no control: an empty
    row (no loop: :func:`law_margins` gives infinite margins);
    plain bang-bang: ``None`` (an infinite gain at v = 0, see the module docstring).
    """
    if isinstance(law, LinearFeedback):
        return np.array(law.K, dtype=float)
    if isinstance(law, ModifiedBangBang):
        return law.u_max_N / (law.alpha * series_at_minus_one(law)) * np.array(law.b, float)
    if isinstance(law, BangBang):
        return None
    if isinstance(law, NoControl):
        return np.zeros(0)
    raise TypeError(f"no small-signal gain for a {type(law).__name__}")


@dataclass(frozen=True)
class LoopSpec:
    """The loop a law runs in (see the module docstring).

    ``model`` is the frame (the law's design model, u on its control floor);
    ``tendon_horizontal_stiffness_N_per_m`` the tendons' ``k_h`` (0: the force acts
    directly, through ``actuator``); ``command_stiffness_N_per_m`` the ``k_h`` the
    controller divides by; ``velocity_chain`` the analog chain the velocities are read
    through (None: exact states); ``command_formulation`` whether the command adds the
    measured control-floor displacement (:data:`~pipeline.physics.control.BRACE_CANCELLING`)
    or not (the paper's).
    """

    model: StructuralModel
    tendon_horizontal_stiffness_N_per_m: float
    command_stiffness_N_per_m: float
    actuator: ActuatorDynamics
    controller: DigitalController
    velocity_chain: VelocityChain | None = None
    command_formulation: str = BRACE_CANCELLING


@dataclass(frozen=True)
class LoopMargins:
    """Margins of ``L(e^{jwT})`` (python-control's conventions, module docstring).

    ``gain_margin`` inf when the phase never reaches -180 degrees below the Nyquist
    frequency (0 for a law of infinite small-signal gain); ``phase_margin_deg`` inf
    when ``|L|`` never crosses 1; the frequencies NaN then. ``f_hz`` and
    ``loop_response`` hold the sweep (for Bode and Nyquist plots).
    ``sensitivity_peak`` is Ms = max |1 / (1 + L)| below the Nyquist frequency (its
    inverse the disk of the critical point -1 that ``L`` stays out of: python-control's
    ``stability_margins`` "stability margin"), at ``sensitivity_peak_hz``.
    """

    gain_margin: float
    phase_margin_deg: float
    crossover_hz: float
    critical_hz: float
    f_hz: np.ndarray
    loop_response: np.ndarray
    sensitivity_peak: float = math.nan
    sensitivity_peak_hz: float = math.nan


@dataclass(frozen=True)
class DiscreteLoop:
    """The plant at the controller's samples, from the force command u to the
    controller's inputs y: ``X[k+1] = A X[k] + B u[k]``, ``y[k] = C X[k]``; ``dt_s``
    the sample period."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    dt_s: float

    def response(self, f_hz: np.ndarray, gain: np.ndarray) -> np.ndarray:
        """``L(e^{j 2 pi f T}) = gain . C (zI - A)^-1 B`` at the frequencies ``f_hz``.

        All frequencies in one compiled loop (:func:`sweep_response`): the sweep's
        evaluator.
        """
        z = np.exp(2j * np.pi * np.asarray(f_hz, float) * self.dt_s)
        return sweep_response(self.A, self.B, np.asarray(gain, float) @ self.C, z)

    def response_at_points(self, f_hz: np.ndarray, gain: np.ndarray) -> np.ndarray:
        """``L`` at ``f_hz`` by one LU solve per frequency, each point exactly as a
        one-frequency call computes it (whatever else is in the batch): the evaluator
        the margins' root refinement calls, so that a crossing does not depend on the
        other crossings refined with it."""
        z = np.exp(2j * np.pi * np.asarray(f_hz, float) * self.dt_s)
        n = self.A.shape[0]
        M = z[:, None, None] * np.eye(n)[None] - self.A[None]
        x = np.linalg.solve(M, np.broadcast_to(self.B.astype(complex), (z.size, n))[..., None])
        row = np.asarray(gain, float) @ self.C
        return np.array([(row @ x[i : i + 1, :, 0].T)[0] for i in range(z.size)], complex)

    def closed_loop_poles(self, gain: np.ndarray) -> np.ndarray:
        """Eigenvalues (z-plane) of the loop closed by ``u = -gain . y``."""
        g = np.asarray(gain, float) @ self.C
        return np.linalg.eigvals(self.A - np.outer(self.B, g))


def loop_plant(spec: LoopSpec) -> LoopPlant:
    """The continuous plant of ``spec`` (:mod:`pipeline.physics.simulate`'s builders)."""
    kh = float(spec.tendon_horizontal_stiffness_N_per_m)
    if kh > 0:
        plant = tendon_plant(
            spec.model,
            tendon_horizontal_stiffness_N_per_m=kh,
            command_stiffness_N_per_m=spec.command_stiffness_N_per_m,
            actuator=spec.actuator,
            command_formulation=spec.command_formulation,
        )
    else:
        plant = direct_force_plant(spec.model, spec.actuator)
    vc = spec.velocity_chain
    if vc is not None:
        plant = with_analog_velocity(
            plant, lowpass_hz=vc.lowpass_hz, lowpass_order=vc.lowpass_order,
            differentiator_hz=vc.differentiator_hz,
        )  # fmt: skip
    return plant


#: Where a loop is broken (:func:`discrete_loop`, :func:`law_margins`): at the law's
#: force output u (the margins the design and the laws speak of), or at the actuator's
#: command input x_cmd (where actuator gain and ``k_h`` errors act; differs from the
#: law output only where the command feeds the measured floor back, brace-cancelling).
LAW_OUTPUT = "law_output"
ACTUATOR_INPUT = "actuator_input"
BREAK_POINTS = (LAW_OUTPUT, ACTUATOR_INPUT)


def break_row(spec: LoopSpec, gain: np.ndarray, at: str) -> np.ndarray:
    """The feedback row on the controller's inputs that closes :func:`discrete_loop`
    ``(spec, at)``: the law's ``gain`` (law output), or ``cmd_u gain - cmd_fb`` (actuator
    input: the command is ``c = cmd_fb . y + cmd_u u = -(cmd_u gain - cmd_fb) . y``)."""
    if at == LAW_OUTPUT:
        return np.asarray(gain, float)
    if at != ACTUATOR_INPUT:
        raise ValueError(f"break point must be one of {', '.join(BREAK_POINTS)}, got {at!r}")
    plant = loop_plant(spec)
    return plant.cmd_from_u * np.asarray(gain, float) - np.asarray(plant.cmd_from_fb, float)


def discrete_loop(spec: LoopSpec, at: str = LAW_OUTPUT) -> DiscreteLoop:
    """The loop of ``spec`` at the controller's samples, from u to the inputs y
    (``at`` :data:`ACTUATOR_INPUT`: from the actuator command c itself, the command's
    feedback of y left open; :func:`break_row` closes it). Made once per value of
    ``(spec, at)`` in a process (:class:`ValueMemo`): loop health's margins, its
    dominant pole and a design's margin evaluations share it."""
    return _DISCRETE_LOOPS.get((spec, at), lambda: _read_only_loop(_discrete_loop(spec, at)))


def _read_only_loop(dl: DiscreteLoop) -> DiscreteLoop:
    for x in (dl.A, dl.B, dl.C):
        x.setflags(write=False)
    return dl


def _discrete_loop(spec: LoopSpec, at: str) -> DiscreteLoop:
    """:func:`discrete_loop`, computed.

    The command ``c[k] = cmd_u u[k] + cmd_fb . y[k]`` acts over
    ``[kT + D, (k+1)T + D)``, ``D = d T + tau`` (``tau`` rounded to the simulation
    step): with ``D = (m + f) T`` the state steps by
    ``s[k+1] = Phi s[k] + G1 c[k-m-1] + G2 c[k-m]``; the last ``m + 1`` commands are
    states.
    """
    plant = loop_plant(spec)
    ctrl = spec.controller
    T = 1.0 / ctrl.rate_hz
    h = ctrl.sim_dt_s
    tau = round(spec.actuator.delay_s / h) * h
    D = ctrl.delay_samples * T + tau
    m = math.floor(D / T + 1e-9)
    f = max(0.0, D / T - m)
    A = plant.A
    Phi, G1, G2 = delayed_zoh(A, plant.b_cmd, T, f)
    ns, nb = A.shape[0], m + 1
    N = ns + nb
    C_fb = plant.C_fb
    # c[k-j] as (row over X, coefficient of u)
    if at == LAW_OUTPUT:
        c_now = (np.concatenate([plant.cmd_from_fb @ C_fb, np.zeros(nb)]), plant.cmd_from_u)
    elif at == ACTUATOR_INPUT:
        c_now = (np.zeros(N), 1.0)
    else:
        raise ValueError(f"break point must be one of {', '.join(BREAK_POINTS)}, got {at!r}")

    def past(j: int) -> tuple[np.ndarray, float]:
        if j == 0:
            return c_now
        row = np.zeros(N)
        row[ns + j - 1] = 1.0
        return row, 0.0

    Ad = np.zeros((N, N))
    Bd = np.zeros(N)
    Ad[:ns, :ns] = Phi
    for G, j in ((G2, m), (G1, m + 1)):
        row, cu = past(j)
        Ad[:ns] += np.outer(G, row)
        Bd[:ns] += G * cu
    Ad[ns] = c_now[0]
    Bd[ns] = c_now[1]
    for i in range(1, nb):
        Ad[ns + i, ns + i - 1] = 1.0
    Cd = np.hstack([C_fb, np.zeros((C_fb.shape[0], nb))])
    return DiscreteLoop(A=Ad, B=Bd, C=Cd, dt_s=T)


def sweep_response(A: np.ndarray, B: np.ndarray, row: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``row . (zI - A)^-1 B`` at every point of ``z``: a compiled loop over the points,
    each an LU factorisation with partial pivoting of ``zI - A`` and its two triangular
    solves (the dense LU LAPACK would do, without a call and its copies a point).

    Agrees with one LAPACK solve a point to about 1e-12 of ``|L|`` (tested), not bit
    for bit; the margins' refinement uses :meth:`DiscreteLoop.response_at_points`.
    The solutions ``(zI - A)^-1 B`` do not depend on ``row``: they are solved once per
    value of ``(A, B, z)`` in a process (:class:`ValueMemo`; the laws of a day, and a
    design's trial gains, share a loop), and each row's sum is taken in the order the
    back substitution gives them, so the values are those of one solve per row.
    """
    solutions = _SWEEP_SOLUTIONS.get(
        (A, B, z),
        lambda: _lu_solutions(
            np.ascontiguousarray(A, complex), np.ascontiguousarray(B, complex),
            np.ascontiguousarray(z, complex),
        ),
    )  # fmt: skip
    return _row_times_solutions(np.ascontiguousarray(row, complex), solutions)


@numba.njit(cache=True, fastmath=False)
def _lu_solutions(
    A: np.ndarray, B: np.ndarray, z: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """``(z_p I - A)^-1 B`` for every point ``z_p``, one row a point (see
    :func:`sweep_response`)."""
    n = A.shape[0]
    out = np.empty((z.size, n), np.complex128)
    M = np.empty((n, n), np.complex128)
    r = np.empty(n, np.complex128)
    for p in range(z.size):
        for i in range(n):
            r[i] = B[i]
            for j in range(n):
                M[i, j] = -A[i, j]
            M[i, i] += z[p]
        for k in range(n):
            piv, best = k, abs(M[k, k].real) + abs(M[k, k].imag)
            for i in range(k + 1, n):
                v = abs(M[i, k].real) + abs(M[i, k].imag)
                if v > best:
                    piv, best = i, v
            if piv != k:
                for j in range(n):
                    M[k, j], M[piv, j] = M[piv, j], M[k, j]
                r[k], r[piv] = r[piv], r[k]
            inv = 1.0 / M[k, k]
            for i in range(k + 1, n):
                factor = M[i, k] * inv
                if factor != 0:
                    for j in range(k + 1, n):
                        M[i, j] -= factor * M[k, j]
                    r[i] -= factor * r[k]
        for i in range(n - 1, -1, -1):
            s = r[i]
            for j in range(i + 1, n):
                s -= M[i, j] * r[j]
            r[i] = s / M[i, i]
            out[p, i] = r[i]
    return out


@numba.njit(cache=True, fastmath=False)
def _row_times_solutions(
    row: np.ndarray, solutions: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """``row . x_p`` for every solution ``x_p`` (a row of ``solutions``), summed from the
    last state to the first, as the back substitution finds them."""
    n = solutions.shape[1]
    out = np.empty(solutions.shape[0], np.complex128)
    for p in range(solutions.shape[0]):
        acc = 0j
        for i in range(n - 1, -1, -1):
            acc += row[i] * solutions[p, i]
        out[p] = acc
    return out


def frequency_grid(rate_hz: float, n: int = 6000) -> np.ndarray:
    """The margins' sweep, Hz: ``n/2`` log-spaced from 0.01 Hz and ``n/2`` linear from
    0.05 Hz, both to just below the Nyquist frequency of ``rate_hz``."""
    nyq = 0.5 * rate_hz
    return np.unique(np.concatenate([np.geomspace(0.01, nyq * 0.9999, n // 2),
                                     np.linspace(0.05, nyq * 0.9999, n // 2)]))  # fmt: skip


#: Relative closeness to a sign change of the sweep below which a grid point is
#: evaluated again by :meth:`DiscreteLoop.response_at_points` (the brackets are those
#: of the per-point values).
_SWEEP_RECHECK = 1e-3

#: scipy's default relative tolerance of ``brentq`` (4 machine epsilons).
_BRENT_RTOL = 4 * np.finfo(float).eps


def brentq_all(
    fun: Callable[[np.ndarray], np.ndarray],
    lower: np.ndarray,
    upper: np.ndarray,
    xtol: float,
    max_iter: int = 100,
) -> np.ndarray:
    """Roots of ``fun`` in every bracket ``[lower_i, upper_i]`` at once.

    Brent's method step for step as ``scipy.optimize.brentq`` takes it (same
    arithmetic, its ``rtol`` default, so each root equals brentq's bit for bit: tested),
    with ``fun`` called once per iteration on the brackets still open, a vector of
    points in, a vector of values out. Each bracket must change sign.
    """
    xpre, xcur = np.array(lower, float), np.array(upper, float)
    n = xpre.size
    fpre, fcur = fun(xpre), fun(xcur)
    if np.any((fpre != 0) & (fcur != 0) & (np.signbit(fpre) == np.signbit(fcur))):
        raise ValueError("brentq_all: f(a) and f(b) must have different signs")
    root = np.where(fpre == 0, xpre, xcur)
    active = (fpre != 0) & (fcur != 0)
    xblk, fblk, spre, scur = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    for _ in range(max_iter):
        if not active.any():
            return root
        for i in np.nonzero(active)[0]:
            if fpre[i] != 0 and fcur[i] != 0 and np.signbit(fpre[i]) != np.signbit(fcur[i]):
                xblk[i], fblk[i] = xpre[i], fpre[i]
                spre[i] = scur[i] = xcur[i] - xpre[i]
            if abs(fblk[i]) < abs(fcur[i]):
                xpre[i], xcur[i], xblk[i] = xcur[i], xblk[i], xcur[i]
                fpre[i], fcur[i], fblk[i] = fcur[i], fblk[i], fcur[i]
            delta = (xtol + _BRENT_RTOL * abs(xcur[i])) / 2
            sbis = (xblk[i] - xcur[i]) / 2
            if fcur[i] == 0 or abs(sbis) < delta:
                root[i], active[i] = xcur[i], False
                continue
            spre[i], scur[i] = _brent_step(
                xpre[i], xcur[i], xblk[i], fpre[i], fcur[i], fblk[i], spre[i], scur[i],
                sbis, delta,
            )  # fmt: skip
            xpre[i], fpre[i] = xcur[i], fcur[i]
            xcur[i] += scur[i] if abs(scur[i]) > delta else (delta if sbis > 0 else -delta)
        idx = np.nonzero(active)[0]
        if idx.size:
            fcur[idx] = fun(xcur[idx])
    root[active] = xcur[active]
    return root


def _brent_step(
    xpre: float, xcur: float, xblk: float, fpre: float, fcur: float, fblk: float,
    spre: float, scur: float, sbis: float, delta: float,
) -> tuple[float, float]:  # fmt: skip
    """Brent's next (spre, scur): inverse interpolation when it is a good short step,
    else bisection (scipy's brentq.c)."""
    if abs(spre) > delta and abs(fcur) < abs(fpre):
        if xpre == xblk:
            stry = -fcur * (xcur - xpre) / (fcur - fpre)
        else:
            dpre = (fpre - fcur) / (xpre - xcur)
            dblk = (fblk - fcur) / (xblk - xcur)
            stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
        if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):
            return scur, stry
    return sbis, sbis


def _sign_changes(f: np.ndarray, vals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The grid brackets ``[f_i, f_{i+1}]`` where ``vals`` changes sign."""
    idx = np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]
    return f[idx], f[idx + 1]


def loop_margins(spec: LoopSpec, gain: np.ndarray | None) -> LoopMargins:
    """Gain and phase margins of ``L = gain . P`` for the loop ``spec``.

    ``gain``: the row of :func:`small_signal_gain` (on the controller's inputs:
    the n displacements, then the n velocities). ``None`` (plain bang-bang):
    gain margin 0, the critical frequency that of the phase alone is not defined
    without a row: use :func:`law_margins`.
    """
    if gain is None:
        nan = float("nan")
        return LoopMargins(0.0, nan, nan, nan, np.zeros(0), np.zeros(0, complex))
    dl = discrete_loop(spec)
    return _margins_of(dl, np.asarray(gain, float), spec.controller.rate_hz)


def _margins_of(dl: DiscreteLoop, g: np.ndarray, rate_hz: float) -> LoopMargins:
    """The sweep over the whole grid at once, then every crossing refined together
    (:func:`brentq_all`) on the per-point evaluator."""
    f = frequency_grid(rate_hz)
    L = dl.response(f, g)
    # where the sweep is near a sign change of Im L or |L| - 1, the per-point values
    # decide (the sweep's rounding must not move a bracket)
    near = (np.abs(L.imag) < _SWEEP_RECHECK * np.abs(L)) | (
        np.abs(np.abs(L) - 1.0) < _SWEEP_RECHECK * np.abs(L)
    )
    L[near] = dl.response_at_points(f[near], g)

    def L_at(x: np.ndarray) -> np.ndarray:
        return dl.response_at_points(x, g)

    phase_x = brentq_all(lambda x: L_at(x).imag, *_sign_changes(f, L.imag), xtol=1e-10)
    L_phase = L_at(phase_x)
    crossings, L_cross = phase_x[L_phase.real <= 0], L_phase[L_phase.real <= 0]
    gm, f_crit = math.inf, math.nan
    if crossings.size:
        gms = np.array([1.0 / abs(complex(v)) for v in L_cross])
        i = int(np.argmin(np.abs(np.log(gms))))
        gm, f_crit = float(gms[i]), float(crossings[i])

    def magnitude_excess(x: np.ndarray) -> np.ndarray:  # Python's abs, as brentq had it
        return np.array([abs(complex(v)) for v in L_at(x)]) - 1.0

    gain_x = brentq_all(magnitude_excess, *_sign_changes(f, np.abs(L) - 1.0),
                        xtol=1e-10)  # fmt: skip
    pm, f_c = math.inf, math.nan
    if gain_x.size:
        L_gain = L_at(gain_x)
        pms = np.array([np.remainder(np.angle(complex(v), deg=True), 360.0) - 180.0
                        for v in L_gain])  # fmt: skip
        i = int(np.argmin(np.abs(pms)))
        pm, f_c = float(pms[i]), float(gain_x[i])
    ms, f_ms = _sensitivity_peak(f, L, L_at)
    return LoopMargins(gain_margin=gm, phase_margin_deg=pm, crossover_hz=f_c,
                       critical_hz=f_crit, f_hz=f, loop_response=L,
                       sensitivity_peak=ms, sensitivity_peak_hz=f_ms)  # fmt: skip


def _sensitivity_peak(
    f: np.ndarray, L: np.ndarray, L_at: Callable[[np.ndarray], np.ndarray]
) -> tuple[float, float]:
    """Ms = max |1 / (1 + L)| and its frequency: the sweep's largest, refined between its
    neighbours (bounded Brent on |1 + L|, per-point evaluator)."""
    distance = np.abs(1.0 + L)
    i = int(np.argmin(distance))
    lo, hi = f[max(i - 1, 0)], f[min(i + 1, f.size - 1)]
    best_f, best = float(f[i]), float(distance[i])
    if hi > lo:
        res = opt.minimize_scalar(
            lambda x: float(np.abs(1.0 + L_at(np.array([x]))[0])),
            bounds=(lo, hi), method="bounded", options={"xatol": 1e-9},
        )  # fmt: skip
        if res.fun < best:
            best_f, best = float(res.x), float(res.fun)
    return (math.inf if best == 0 else 1.0 / best), best_f


@dataclass(frozen=True)
class DominantPole:
    """The closed small-signal loop's pole of largest modulus: its modulus (z-plane; above
    1 the loop is unstable at rest), its growth rate ``ln|z| / T`` (1/s; positive:
    growing) and its frequency ``|arg z| / (2 pi T)`` (Hz)."""

    modulus: float
    growth_per_s: float
    frequency_hz: float


def dominant_pole(spec: LoopSpec, law: ControlLaw) -> DominantPole | None:
    """The pole of largest modulus of ``spec``'s sampled loop closed by ``law``'s
    small-signal gain (:func:`small_signal_gain`, :meth:`DiscreteLoop.closed_loop_poles`);
    None for a law without a finite small-signal gain (plain bang-bang) or none at all."""
    g = small_signal_gain(law)
    if g is None or not g.size:
        return None
    dl = discrete_loop(spec)
    poles = dl.closed_loop_poles(g)
    p = complex(poles[int(np.argmax(np.abs(poles)))])
    modulus = abs(p)
    return DominantPole(
        modulus=modulus,
        growth_per_s=math.log(modulus) / dl.dt_s if modulus > 0 else -math.inf,
        frequency_hz=abs(math.atan2(p.imag, p.real)) / (2.0 * math.pi * dl.dt_s),
    )


def law_margins(spec: LoopSpec, law: ControlLaw, at: str = LAW_OUTPUT) -> LoopMargins:
    """:func:`loop_margins` of ``law``'s small-signal gain, the loop broken ``at`` the
    law's output (default) or the actuator's input (:data:`BREAK_POINTS`); for plain
    bang-bang the loop shape of its switching row gives the critical frequency and the
    gain margin is 0 (infinite small-signal gain).

    Computed once per value of ``(spec, law, at)`` in a process (:class:`ValueMemo`:
    a day's repeated trials run one law in one loop); the result's arrays are
    read-only, shared by the callers."""
    return _LAW_MARGINS.get((spec, law, at), lambda: _read_only(_law_margins(spec, law, at)))


def _read_only(m: LoopMargins) -> LoopMargins:
    for x in (m.f_hz, m.loop_response):
        x.setflags(write=False)
    return m


def _law_margins(spec: LoopSpec, law: ControlLaw, at: str) -> LoopMargins:
    """:func:`law_margins`, computed."""
    g = small_signal_gain(law)
    if g is not None and g.size:
        if at == LAW_OUTPUT:
            return loop_margins(spec, g)
        dl = discrete_loop(spec, at)
        return _margins_of(dl, break_row(spec, g, at), spec.controller.rate_hz)
    if isinstance(law, BangBang):
        m = _margins_of(discrete_loop(spec), np.asarray(law.b, float), spec.controller.rate_hz)
        nan = float("nan")
        return LoopMargins(0.0, nan, nan, m.critical_hz, m.f_hz, m.loop_response)
    nan = float("nan")
    return LoopMargins(math.inf, math.inf, nan, nan, np.zeros(0), np.zeros(0, complex))


_DISCRETE_LOOPS = ValueMemo(32)
_LAW_MARGINS = ValueMemo(32)
#: The sweep's solutions, 6000 x n complex a loop (2 MB for 23 states): a few loops.
_SWEEP_SOLUTIONS = ValueMemo(4)
