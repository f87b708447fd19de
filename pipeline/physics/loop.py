r"""Small-signal model of the closed control loop and its stability margins.

A law is linearised at the rest state (:func:`small_signal_gain`): LQR is its gain K;
the modified bang-bang law of order N, :math:`u = -u_{max} v / (\alpha p_N(y))` with
:math:`y = (v^2 - \alpha^2)/\alpha^2`, has at :math:`v = 0` (:math:`y = -1`) the slope
:math:`u_{max} / (\alpha\, S_N(-1))` on :math:`v = b z`, where :math:`S_N(-1) =
p_N(-1)` = 0.5, 0.375, 0.3125, 0.2734 for orders 1-4: a state-feedback row
:math:`g = u_{max} b / (\alpha S_N(-1))`. The plain bang-bang law
(:math:`u = -u_{max}\,\mathrm{sgn}(v)`) has no small-signal gain: its slope at
:math:`v = 0` is infinite, so its gain margin is 0 by this definition (any loop whose
phase reaches -180 degrees limit-cycles under a relay; the describing function gives
the amplitude), and :func:`small_signal_gain` returns ``None`` for it.

The loop (:class:`LoopSpec`) is the one the simulator runs
(:mod:`pipeline.physics.simulate`): the frame, the tendons (``k_h``, true or
identified) and the controller's command :math:`x_{cmd} = x_1 + u / k_{cmd}`, the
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

:func:`loop_margins` sweeps :math:`L(e^{j\omega T})` up to the Nyquist frequency and
refines the crossings by Brent's method. Conventions are python-control's
(``control.stability_margins``, checked in the tests): the gain margin is
:math:`1/|L|` at the phase crossing (phase -180 degrees, :math:`L` on the negative
real axis) whose margin is closest to 1 in log; the phase margin is
:math:`\angle L + 180` degrees at the gain crossover (:math:`|L| = 1`) with the
smallest magnitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize as opt

from pipeline.physics.control import (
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
    "MARGIN_RTOL",
    "DiscreteLoop",
    "LoopMargins",
    "LoopSpec",
    "below_margin",
    "discrete_loop",
    "law_margins",
    "loop_margins",
    "loop_plant",
    "series_at_minus_one",
    "small_signal_gain",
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
    through (None: exact states).
    """

    model: StructuralModel
    tendon_horizontal_stiffness_N_per_m: float
    command_stiffness_N_per_m: float
    actuator: ActuatorDynamics
    controller: DigitalController
    velocity_chain: VelocityChain | None = None


@dataclass(frozen=True)
class LoopMargins:
    """Margins of ``L(e^{jwT})`` (python-control's conventions, module docstring).

    ``gain_margin`` inf when the phase never reaches -180 degrees below the Nyquist
    frequency (0 for a law of infinite small-signal gain); ``phase_margin_deg`` inf
    when ``|L|`` never crosses 1; the frequencies NaN then. ``f_hz`` and
    ``loop_response`` hold the sweep (for Bode and Nyquist plots).
    """

    gain_margin: float
    phase_margin_deg: float
    crossover_hz: float
    critical_hz: float
    f_hz: np.ndarray
    loop_response: np.ndarray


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
        """``L(e^{j 2 pi f T}) = gain . C (zI - A)^-1 B`` at the frequencies ``f_hz``."""
        z = np.exp(2j * np.pi * np.asarray(f_hz, float) * self.dt_s)
        n = self.A.shape[0]
        M = z[:, None, None] * np.eye(n)[None] - self.A[None]
        x = np.linalg.solve(M, np.broadcast_to(self.B.astype(complex), (z.size, n))[..., None])
        return (np.asarray(gain, float) @ self.C) @ x[..., 0].T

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


def discrete_loop(spec: LoopSpec) -> DiscreteLoop:
    """The loop of ``spec`` at the controller's samples, from u to the inputs y.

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
    c_now = (np.concatenate([plant.cmd_from_fb @ C_fb, np.zeros(nb)]), plant.cmd_from_u)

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


def _frequency_grid(rate_hz: float, n: int = 6000) -> np.ndarray:
    nyq = 0.5 * rate_hz
    return np.unique(np.concatenate([np.geomspace(0.01, nyq * 0.9999, n // 2),
                                     np.linspace(0.05, nyq * 0.9999, n // 2)]))  # fmt: skip


def _refine(fun, f: np.ndarray, vals: np.ndarray) -> list[float]:
    """Roots of ``fun`` where ``vals`` (``fun`` on the grid ``f``) changes sign."""
    idx = np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]
    return [float(opt.brentq(fun, f[i], f[i + 1], xtol=1e-10)) for i in idx]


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
    f = _frequency_grid(rate_hz)
    L = dl.response(f, g)

    def L_at(x: float) -> complex:
        return complex(dl.response(np.array([x]), g)[0])

    crossings = [x for x in _refine(lambda x: L_at(x).imag, f, L.imag) if L_at(x).real <= 0]
    gm, f_crit = math.inf, math.nan
    if crossings:
        gms = np.array([1.0 / abs(L_at(x)) for x in crossings])
        i = int(np.argmin(np.abs(np.log(gms))))
        gm, f_crit = float(gms[i]), crossings[i]
    gains = _refine(lambda x: abs(L_at(x)) - 1.0, f, np.abs(L) - 1.0)
    pm, f_c = math.inf, math.nan
    if gains:
        pms = np.array([np.remainder(np.angle(L_at(x), deg=True), 360.0) - 180.0 for x in gains])
        i = int(np.argmin(np.abs(pms)))
        pm, f_c = float(pms[i]), gains[i]
    return LoopMargins(gain_margin=gm, phase_margin_deg=pm, crossover_hz=f_c,
                       critical_hz=f_crit, f_hz=f, loop_response=L)  # fmt: skip


def law_margins(spec: LoopSpec, law: ControlLaw) -> LoopMargins:
    """:func:`loop_margins` of ``law``'s small-signal gain; for plain bang-bang the
    loop shape of its switching row gives the critical frequency and the gain margin
    is 0 (infinite small-signal gain)."""
    g = small_signal_gain(law)
    if g is not None and g.size:
        return loop_margins(spec, g)
    if isinstance(law, BangBang):
        m = _margins_of(discrete_loop(spec), np.asarray(law.b, float), spec.controller.rate_hz)
        nan = float("nan")
        return LoopMargins(0.0, nan, nan, m.critical_hz, m.f_hz, m.loop_response)
    nan = float("nan")
    return LoopMargins(math.inf, math.inf, nan, nan, np.zeros(0), np.zeros(0, complex))
