r"""Control design at equal peak control force (the paper's comparison).

The paper compares laws "under the same maximum control force": LQR's weight R is
tuned until its peak force under a design record equals the target; the bang-bang laws
get ``u_max`` = target. For the modified law, ``alpha`` must satisfy Eq. 17,
:math:`\alpha \ge \max|v| / \sqrt 2`, where ``v`` is the switching function *of the
controlled run*; it is not known before the run, so the design solves the fixed point
:math:`\alpha = \max_t |v(t; \alpha)| / \sqrt 2` (the smallest admissible alpha, the
strongest law that keeps :math:`|y| \le 1`) by bracketing and Brent's method on the
design record.

The state weightings (:data:`WEIGHTS`, :func:`weight_Q`; the same Q serves LQR and
the Lyapunov equation, Eq. 9): ``"energy"``, :math:`Q = \mathrm{diag}(K, M)` (the
paper's SDOF study); ``"acceleration"``, :math:`Q = C_a^T C_a` with
:math:`C_a = [-M^{-1}K, -M^{-1}C]`, the squared absolute floor accelerations, which
raises mode i by :math:`\omega_i^2` against the energy weight's first-mode dominance;
``"acceleration_energy"`` (:func:`acceleration_energy_Q`), the accelerations plus
gamma times the first mode's share of the energy (docs/virtual-lab.md, "Designs with
a gain margin", has the numbers).

**Gain margin.** The modified law's small-signal gain is
:math:`u_{max} b / (\alpha S_N(-1))` (:func:`pipeline.physics.loop.small_signal_gain`),
so the alpha that gives the case's loop (:func:`loop_spec`) a gain margin m is
:math:`u_{max} m / (S_N(-1) m_b)`, with :math:`m_b` the margin of the row b itself
(:func:`margin_alpha`); the design takes the larger of it and Eq. 17's. A margin caps
the largest applied force the law reaches: a target above it is an error naming it.

The peak force is measured on the design case's simulation (:meth:`DesignCase.run`):
the frame with an ideal force actuator (:class:`DesignCase`), or the force *applied*
by a tendon rig (:class:`TendonDesignCase`), whose residual ``k_h (x_a - x_cmd)``
adds to the commanded force, so ``u_max`` is tuned until the applied peak equals the
target (:func:`design_equal_applied_peak`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize as opt

from pipeline.config import DESIGN_WEIGHT_NAMES
from pipeline.data import SimulationResult
from pipeline.physics.control import (
    BRACE_CANCELLING,
    PAPER_FORMULATION,
    BangBang,
    ControlLaw,
    LinearFeedback,
    ModifiedBangBang,
    NoControl,
    design_lqr,
    design_lyapunov,
)
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.loop import LoopSpec, loop_margins, series_at_minus_one
from pipeline.physics.simulate import (
    ActuatorDynamics,
    DigitalController,
    LoopPlant,
    VelocityChain,
    direct_force_plant,
    ground_on_grid,
    result_from_loop,
    simulate,
    simulate_loop,
    tendon_plant,
    with_analog_velocity,
)
from pipeline.physics.structure import StructuralModel
from pipeline.physics.value_memo import ValueMemo

log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_ENERGY_WEIGHT",
    "FORCE_STATISTICS",
    "KEPT_RUN_BYTES",
    "WEIGHTS",
    "DesignCase",
    "LawSpec",
    "TendonDesignCase",
    "acceleration_Q",
    "acceleration_energy_Q",
    "design_alpha",
    "design_equal_applied_peak",
    "design_equal_peak",
    "energy_Q",
    "loop_spec",
    "margin_alpha",
    "peak_force_N",
    "rms_force_N",
    "row_gain_margin",
    "tune_lqr",
    "tune_u_max",
    "weight_Q",
    "weight_text",
]


def energy_Q(model: StructuralModel) -> np.ndarray:
    """The energy weight ``Q = blockdiag(K, M)``."""
    n = model.n
    Q = np.zeros((2 * n, 2 * n))
    Q[:n, :n] = model.K
    Q[n:, n:] = model.M
    return Q


def acceleration_Q(model: StructuralModel) -> np.ndarray:
    """The acceleration weight ``Q = Ca^T Ca``, ``Ca = [-M^-1 K, -M^-1 C]``.

    ``Ca z`` is the absolute floor acceleration without the control force's direct
    part, so ``z^T Q z`` is its sum of squares (m^2/s^4). Q is positive semi-definite
    of rank n; the pair (A, Ca) is observable for any frame with K invertible, so the
    Lyapunov solution S is positive definite.
    """
    M_inv = np.linalg.inv(np.asarray(model.M, float))
    Ca = np.hstack([-M_inv @ model.K, -M_inv @ model.C])
    Q = Ca.T @ Ca
    return 0.5 * (Q + Q.T)


#: The default ``energy_weight`` (gamma) of :func:`acceleration_energy_Q`.
DEFAULT_ENERGY_WEIGHT = 0.4


def acceleration_energy_Q(
    model: StructuralModel, energy_weight: float = DEFAULT_ENERGY_WEIGHT
) -> np.ndarray:
    r"""The acceleration weight plus a share of the energy weight:
    :math:`Q = C_a^T C_a + \gamma\,(\omega_1^2 / ar m)\,\mathrm{diag}(K, M)`.

    :math:`\omega_1` is the model's first natural frequency and :math:`ar m` its mean
    floor mass, so the second term is, in the units of the first (m^2/s^4), the squared
    acceleration of a first-mode motion with the structure's energy (twice its energy
    per unit mass, times :math:`\omega_1^2`); ``energy_weight`` (gamma) weighs it
    against the floor accelerations. gamma = 0 is :func:`acceleration_Q`.
    """
    if not (math.isfinite(energy_weight) and energy_weight >= 0):
        raise ValueError(f"energy_weight must be finite and >= 0, got {energy_weight!r}")
    w1 = 2.0 * math.pi * float(model.modal().frequencies_hz[0])
    m_bar = float(np.mean(np.diag(model.M)))
    return acceleration_Q(model) + energy_weight * w1**2 / m_bar * energy_Q(model)


#: The named state weightings: name -> (builder, a line for reports and metadata).
WEIGHTS: dict[str, tuple[Callable[[StructuralModel], np.ndarray], str]] = {
    "energy": (energy_Q, "energy weight Q = diag(K, M)"),
    "acceleration": (acceleration_Q, "acceleration weight Q = Ca^T Ca, Ca = [-M^-1 K, -M^-1 C]"),
    "acceleration_energy": (
        acceleration_energy_Q,
        "acceleration-energy weight Q = Ca^T Ca + gamma (w1^2 / m) diag(K, M)",
    ),
}


if set(WEIGHTS) != set(DESIGN_WEIGHT_NAMES):  # pragma: no cover - a programming error
    raise AssertionError("pipeline.config.DESIGN_WEIGHT_NAMES must list the keys of WEIGHTS")


def weight_Q(
    model: StructuralModel, name: str, *, energy_weight: float = DEFAULT_ENERGY_WEIGHT
) -> np.ndarray:
    """The weighting ``name`` (a key of :data:`WEIGHTS`) for ``model``; ``energy_weight``
    is gamma of ``acceleration_energy`` (ignored by the others)."""
    try:
        builder, _ = WEIGHTS[name]
    except KeyError:
        raise ValueError(
            f"unknown design weight {name!r}; choose one of {', '.join(sorted(WEIGHTS))}"
        ) from None
    if name == "acceleration_energy":
        return acceleration_energy_Q(model, energy_weight)
    return builder(model)


def weight_text(name: str, energy_weight: float = DEFAULT_ENERGY_WEIGHT) -> str:
    """A line naming the weight (for reports and metadata), gamma included."""
    text = WEIGHTS[name][1]
    return f"{text}, gamma = {energy_weight:g}" if name == "acceleration_energy" else text


@dataclass(frozen=True)
class DesignCase:
    """What a design is tuned on: model, record, controller timing, actuator, and the
    analog chain the law reads its velocities through (``velocity_chain``; None: the
    exact states)."""

    model: StructuralModel
    ground: GroundMotion
    controller: DigitalController = field(default_factory=DigitalController)
    actuator: ActuatorDynamics = field(default_factory=ActuatorDynamics)
    duration_s: float | None = None
    velocity_chain: VelocityChain | None = None
    #: The case's latest runs by law (:meth:`run`), up to :data:`KEPT_RUN_BYTES`.
    _runs: ValueMemo = field(
        default_factory=lambda: ValueMemo(max_bytes=KEPT_RUN_BYTES, nbytes=_result_bytes),
        init=False, repr=False, compare=False,
    )  # fmt: skip

    @property
    def law_model(self) -> StructuralModel:
        """The structure the laws are designed on (CARE, Lyapunov, the weight Q): here
        ``model`` itself."""
        return self.model

    def run(self, law: ControlLaw) -> SimulationResult:
        """The case's simulation under ``law`` (:meth:`simulate`), kept for the case's
        next runs of an equal law (the searches ask again for their brackets' ends and
        their answers, the designs for the uncontrolled run): the same result, without
        simulating again. The latest runs are kept by the law's value (a
        :class:`ValueMemo`), up to :data:`KEPT_RUN_BYTES`."""
        result: SimulationResult = self._runs.get((law,), lambda: self.simulate(law))
        return result

    def simulate(self, law: ControlLaw) -> SimulationResult:
        """The case's record simulated under ``law`` (the frame with its actuator, the
        velocities read through the case's chain where it has one)."""
        if self.velocity_chain is None:
            return simulate(
                self.model,
                law,
                self.ground,
                controller=self.controller,
                actuator=self.actuator,
                duration_s=self.duration_s,
            )
        plant = _read_through_chain(direct_force_plant(self.model, self.actuator),
                                    self.velocity_chain)  # fmt: skip
        w = ground_on_grid(self.ground, self.controller.sim_dt_s, self.duration_s)
        res = simulate_loop(plant, law, w, self.controller, actuator_delay_s=self.actuator.delay_s)
        return result_from_loop(plant, res)


#: The bytes of the latest runs a design case keeps (:meth:`DesignCase.run`; the
#: newest is kept whatever its size).
KEPT_RUN_BYTES = 64 << 20


def _result_bytes(r: SimulationResult) -> int:
    return sum(int(a.nbytes) for a in vars(r).values() if isinstance(a, np.ndarray))


def _read_through_chain(plant: LoopPlant, vc: VelocityChain) -> LoopPlant:
    """``plant`` with its velocities read through the analog chain ``vc``."""
    return with_analog_velocity(plant, lowpass_hz=vc.lowpass_hz, lowpass_order=vc.lowpass_order,
                                differentiator_hz=vc.differentiator_hz)  # fmt: skip


@dataclass(frozen=True)
class TendonDesignCase(DesignCase):
    """A design case whose runs go through a tendon rig.

    ``model`` stays the frame; the laws are designed on :attr:`law_model` (the frame, or
    the braced structure under the paper's ``command_formulation``); :meth:`simulate`
    simulates ``tendon_plant(model, k_h, k_cmd, actuator, command_formulation)`` and
    reports the force the law applies.
    ``command_stiffness_N_per_m`` (k_cmd) is the stiffness the controller divides by,
    by default the tendons' own. With ``velocity_chain`` the law reads its velocities
    through that analog chain (:func:`~pipeline.physics.simulate.with_analog_velocity`),
    as on the rig; without, it reads the exact states.
    """

    tendon_horizontal_stiffness_N_per_m: float = 0.0
    command_stiffness_N_per_m: float | None = None
    command_formulation: str = BRACE_CANCELLING

    @property
    def law_model(self) -> StructuralModel:
        """The frame (brace-cancelling command), or the braced structure, the frame
        with the tendons' ``k_h`` on the control floor (the paper's formulation)."""
        if self.command_formulation == PAPER_FORMULATION:
            return self.model.with_stiffness_added(self.tendon_horizontal_stiffness_N_per_m)
        return self.model

    def simulate(self, law: ControlLaw) -> SimulationResult:
        """The tendon loop's run; its ``control_force_N`` is the force the law applies:
        the tendon force ``k_h (x_a - x_c)`` (brace-cancelling), or the piston's
        ``k_h x_a`` (the paper's formulation: "the control force was obtained from
        measured displacements of the actuator piston"; the brace's ``-k_h x_c`` is the
        structure's, as in the uncontrolled trials)."""
        k_h = self.tendon_horizontal_stiffness_N_per_m
        plant = tendon_plant(
            self.model,
            tendon_horizontal_stiffness_N_per_m=k_h,
            command_stiffness_N_per_m=(
                k_h if self.command_stiffness_N_per_m is None else self.command_stiffness_N_per_m
            ),
            actuator=self.actuator,
            command_formulation=self.command_formulation,
        )
        if self.velocity_chain is not None:
            plant = _read_through_chain(plant, self.velocity_chain)
        w = ground_on_grid(self.ground, self.controller.sim_dt_s, self.duration_s)
        res = simulate_loop(plant, law, w, self.controller, actuator_delay_s=self.actuator.delay_s)
        out = result_from_loop(plant, res)
        if self.command_formulation == PAPER_FORMULATION:
            c = self.model.control_floor - 1
            piston_N = out.control_force_N + k_h * np.asarray(out.rel_disp_m)[:, c]
            out = dataclasses.replace(out, control_force_N=piston_N)
        return out


def loop_spec(case: DesignCase) -> LoopSpec:
    """The small-signal loop of a design case (:mod:`pipeline.physics.loop`): the tendon
    rig of a :class:`TendonDesignCase`, else the force acting directly through the
    case's actuator."""
    if isinstance(case, TendonDesignCase):
        k_h = case.tendon_horizontal_stiffness_N_per_m
        k_cmd = case.command_stiffness_N_per_m
        return LoopSpec(model=case.model, tendon_horizontal_stiffness_N_per_m=k_h,
                        command_stiffness_N_per_m=k_h if k_cmd is None else k_cmd,
                        actuator=case.actuator, controller=case.controller,
                        velocity_chain=case.velocity_chain,
                        command_formulation=case.command_formulation)  # fmt: skip
    return LoopSpec(model=case.model, tendon_horizontal_stiffness_N_per_m=0.0,
                    command_stiffness_N_per_m=1.0, actuator=case.actuator,
                    controller=case.controller, velocity_chain=case.velocity_chain)  # fmt: skip


def row_gain_margin(case: DesignCase, b: np.ndarray) -> float:
    """Gain margin of the state-feedback row ``b`` itself (``u = -b . y``) in the
    case's small-signal loop (:func:`loop_spec`)."""
    return loop_margins(loop_spec(case), np.asarray(b, float)).gain_margin


def margin_alpha(
    u_max_N: float, order: int, min_gain_margin: float, row_margin: float, *,
    y3_coefficient: float = 1.0 / 16.0,
) -> float:  # fmt: skip
    """The smallest alpha at which the modified law's small-signal loop has a gain
    margin of ``min_gain_margin``.

    The law's gain at rest is ``u_max b / (alpha S_N(-1))`` and the loop is linear in
    it, so with ``row_margin`` the gain margin of the row ``b`` itself
    (:func:`row_gain_margin`) the law's margin is ``row_margin alpha S_N(-1) / u_max``:
    alpha = ``u_max min_gain_margin / (S_N(-1) row_margin)``. 0 when
    ``min_gain_margin`` is 0 (no requirement) or the loop never reaches -180 degrees
    (an infinite ``row_margin``).
    """
    if not (min_gain_margin > 0 and math.isfinite(row_margin)):
        return 0.0
    probe = ModifiedBangBang(b=np.ones(1), u_max_N=1.0, alpha=1.0, order=order,
                             y3_coefficient=y3_coefficient)  # fmt: skip
    return u_max_N * min_gain_margin / (series_at_minus_one(probe) * row_margin)


def _alpha(
    case: DesignCase, b: np.ndarray, u_max_N: float, order: int, y3_coefficient: float,
    min_gain_margin: float, row_margin: float, alpha_xtol: float = 1e-10,
) -> float:  # fmt: skip
    """Eq. 17's alpha (to ``alpha_xtol`` in ``log10 alpha``), raised to
    :func:`margin_alpha` when that is larger (then Eq. 17 holds at it: one run checks
    ``max|v| <= sqrt(2) alpha``)."""
    a_m = margin_alpha(u_max_N, order, min_gain_margin, row_margin, y3_coefficient=y3_coefficient)
    if a_m > 0:
        law = ModifiedBangBang(b=b, u_max_N=u_max_N, alpha=a_m, order=order,
                               y3_coefficient=y3_coefficient)  # fmt: skip
        r = case.run(law)
        v = np.hstack([r.rel_disp_m, r.rel_vel_m_s]) @ b
        if float(np.max(np.abs(v))) <= math.sqrt(2) * a_m:
            return a_m
    return max(a_m, design_alpha(case, b, u_max_N, order, y3_coefficient=y3_coefficient,
                                 xtol=alpha_xtol))  # fmt: skip


def peak_force_N(case: DesignCase, law: ControlLaw) -> float:
    """Peak applied control force of ``law`` on the design case."""
    return float(np.max(np.abs(case.run(law).control_force_N)))


def rms_force_N(case: DesignCase, law: ControlLaw) -> float:
    """RMS of the applied control force of ``law`` over the design case's run."""
    f = np.asarray(case.run(law).control_force_N, dtype=float)
    return float(np.sqrt(np.mean(f * f)))


#: The force statistics a law can be tuned to (:func:`tune_lqr`): the paper's equal
#: peak force, and the equal RMS force of the benchmark criteria's second comparison.
FORCE_STATISTICS: dict[str, Callable[[DesignCase, ControlLaw], float]] = {
    "peak": peak_force_N,
    "rms": rms_force_N,
}


def _evaluated_once(f: Callable[[float], float]) -> Callable[[float], float]:
    """``f`` with its value at each point kept (a :class:`ValueMemo` of the search's
    points): asked again, the same value (``f`` is a simulation's, deterministic)."""
    values = ValueMemo()
    return lambda x: float(values.get((x,), lambda: f(x)))


def _solve_monotone(
    f: Callable[[float], float], x0: float, step: float, *, what: str, max_expand: int = 60,
    xtol: float = 1e-10,
) -> float:  # fmt: skip
    """Root of ``f`` in log space, expanding a bracket from ``x0`` by ``step`` (each
    point evaluated once: Brent's method starts again at the bracket's ends)."""
    f = _evaluated_once(f)
    a, fa = x0, f(x0)
    b, fb = a, fa
    for _ in range(max_expand):
        b = a + (step if fa > 0 else -step)
        fb = f(b)
        if np.sign(fb) != np.sign(fa):
            break
        a, fa = b, fb
    else:
        raise ValueError(f"could not bracket the {what}")
    return float(opt.brentq(f, min(a, b), max(a, b), xtol=xtol, rtol=1e-10))


def tune_lqr(
    case: DesignCase,
    Q: np.ndarray,
    target_peak_N: float,
    *,
    u_max_N: float = math.inf,
    rtol: float = 1e-4,
    statistic: str = "peak",
) -> LinearFeedback:
    """LQR whose peak force on the design case equals ``target_peak_N`` (or, with
    ``statistic="rms"``, whose RMS force does: :data:`FORCE_STATISTICS`).

    R is found by Brent's method on ``log10 R`` (the force falls as R grows).
    ``u_max_N`` is the actuator limit recorded with the law (not reached at the
    design point).
    """
    if not target_peak_N > 0:
        raise ValueError(f"target_peak_N must be > 0, got {target_peak_N}")
    if statistic not in FORCE_STATISTICS:
        raise ValueError(f"statistic must be one of {sorted(FORCE_STATISTICS)}, got {statistic!r}")
    force_N = FORCE_STATISTICS[statistic]
    ss = case.law_model.state_space()

    def law_for(log_r: float) -> LinearFeedback:
        d = design_lqr(ss.A, ss.B, Q, 10.0**log_r)
        return LinearFeedback(K=d.K, u_max_N=u_max_N, Q=Q, R=10.0**log_r)

    def g(log_r: float) -> float:
        return math.log(force_N(case, law_for(log_r)) / target_peak_N)

    # initial guess from the scale of the problem: K ~ sqrt(q / R)
    q_scale = float(np.trace(Q[: case.model.n, : case.model.n]))
    if not q_scale > 0:
        q_scale = float(np.trace(Q))
    if not q_scale > 0:
        raise ValueError("Q has no positive diagonal: nothing for LQR to weigh")
    x0 = math.log10(q_scale * 1e-4 / target_peak_N**2)
    log_r = _solve_monotone(g, x0, 1.0, what="LQR weight R for the target peak force")
    law = law_for(log_r)
    got = force_N(case, law)
    if abs(got / target_peak_N - 1) > rtol * 10:
        raise RuntimeError(f"LQR tuning missed the target: {got:.6g} N vs {target_peak_N:.6g} N")
    log.debug("LQR tuned: R = %.4g, %s force %.6g N", 10**log_r, statistic, got)
    return law


def design_alpha(
    case: DesignCase,
    b: np.ndarray,
    u_max_N: float,
    order: int,
    *,
    y3_coefficient: float = 1.0 / 16.0,
    xtol: float = 1e-10,
) -> float:
    """Solve ``alpha = max|v(alpha)| / sqrt 2`` (Eq. 17 with equality) on the case, to
    ``xtol`` in ``log10 alpha``."""
    z_unc = case.run(NoControl())
    v_unc = float(np.max(np.abs(np.hstack([z_unc.rel_disp_m, z_unc.rel_vel_m_s]) @ b)))
    if not v_unc > 0:
        raise ValueError("the design record does not excite the switching function v")

    def g(log_a: float) -> float:
        law = ModifiedBangBang(
            b=b, u_max_N=u_max_N, alpha=10.0**log_a, order=order, y3_coefficient=y3_coefficient
        )
        r = case.run(law)
        v = np.hstack([r.rel_disp_m, r.rel_vel_m_s]) @ b
        return math.log(float(np.max(np.abs(v))) / math.sqrt(2) / 10.0**log_a)

    x0 = math.log10(v_unc / math.sqrt(2))
    return 10.0 ** _solve_monotone(g, x0, 0.3, what="modified bang-bang alpha (Eq. 17)",
                                   xtol=xtol)  # fmt: skip


@dataclass(frozen=True)
class LawSpec:
    """A law to design: ``kind`` none | lqr | bang_bang | modified_bang_bang."""

    kind: str
    order: int | None = None

    @property
    def label(self) -> str:
        return f"{self.kind}{self.order}" if self.order else self.kind


def design_equal_peak(
    case: DesignCase,
    target_peak_N: float,
    specs: list[LawSpec],
    *,
    Q: np.ndarray | None = None,
    y3_coefficient: float = 1.0 / 16.0,
    min_gain_margin: float = 0.0,
) -> dict[str, ControlLaw]:
    """Design every law in ``specs`` at the same peak control force.

    Returns laws keyed by :attr:`LawSpec.label` (``none``, ``lqr``, ``bang_bang``,
    ``modified_bang_bang3``...). ``min_gain_margin`` > 0: the modified laws' alpha is
    raised above Eq. 17's bound where needed for that small-signal gain margin on the
    case's loop (:func:`margin_alpha`); 0 keeps Eq. 17's alpha.
    """
    Qm = energy_Q(case.law_model) if Q is None else np.asarray(Q, float)
    ss = case.law_model.state_space()
    out: dict[str, ControlLaw] = {}
    b: np.ndarray | None = None
    row_margin = math.inf
    for spec in specs:
        if spec.kind == "none":
            out[spec.label] = NoControl()
        elif spec.kind == "lqr":
            out[spec.label] = tune_lqr(case, Qm, target_peak_N)
        elif spec.kind in ("bang_bang", "modified_bang_bang"):
            if b is None:
                b = design_lyapunov(ss.A, Qm) @ ss.B
                if min_gain_margin > 0:
                    row_margin = row_gain_margin(case, b)
            if spec.kind == "bang_bang":
                out[spec.label] = BangBang(b=b, u_max_N=target_peak_N, Q=Qm)
            else:
                if spec.order is None:
                    raise ValueError("modified_bang_bang needs an order")
                alpha = _alpha(case, b, target_peak_N, spec.order, y3_coefficient,
                               min_gain_margin, row_margin)  # fmt: skip
                out[spec.label] = ModifiedBangBang(
                    b=b,
                    u_max_N=target_peak_N,
                    alpha=alpha,
                    order=spec.order,
                    y3_coefficient=y3_coefficient,
                    Q=Qm,
                )
        else:
            raise ValueError(f"unknown law kind {spec.kind!r}")
    return out


def design_equal_applied_peak(
    case: DesignCase,
    target_peak_N: float,
    specs: list[LawSpec],
    *,
    Q: np.ndarray | None = None,
    min_gain_margin: float = 0.0,
    y3_coefficient: float = 1.0 / 16.0,
) -> dict[str, ControlLaw]:
    """Every law at the same peak *applied* force on ``case`` (keys as
    :func:`design_equal_peak`), all with the weight ``Q`` (default: the energy weight;
    see :func:`weight_Q`), the modified laws with at least ``min_gain_margin`` (0:
    Eq. 17's alpha, see :func:`design_equal_peak`) and the ``y^3`` coefficient
    ``y3_coefficient`` (Eq. 16's 1/16; the 3/16 printed in Eq. 19 only to compare).

    LQR is tuned by :func:`design_equal_peak` (its R already targets the applied peak
    force of ``case.run``). For the bang-bang laws ``design_equal_peak`` sets
    ``u_max`` = target, which bounds the commanded force only; on a tendon design case
    their ``u_max`` is instead tuned (Brent's method on ``log u_max``, ``alpha``
    re-designed at each trial value) until the applied peak equals the target. On a
    frame case applied and commanded forces agree and the result is
    ``design_equal_peak``'s (with a margin, a raised alpha leaves the commanded peak
    below ``u_max``: its ``u_max`` is tuned too).
    """
    laws = design_equal_peak(case, target_peak_N, specs, Q=Q, min_gain_margin=min_gain_margin,
                             y3_coefficient=y3_coefficient)  # fmt: skip
    if not isinstance(case, TendonDesignCase) and not min_gain_margin > 0:
        return laws
    row_margin = math.inf
    out: dict[str, ControlLaw] = {}
    for spec in specs:
        law = laws[spec.label]
        if isinstance(law, ModifiedBangBang) and min_gain_margin > 0 and math.isinf(row_margin):
            row_margin = row_gain_margin(case, law.b)
        if isinstance(law, ModifiedBangBang | BangBang):
            out[spec.label] = tune_u_max(case, law, target_peak_N, min_gain_margin, row_margin)
        else:
            out[spec.label] = law
    return out


#: The secant steps :func:`tune_u_max` takes from a guess before it brackets.
_SECANT_STEPS = 5


def _law_with_u_max(
    case: DesignCase, law: ControlLaw, u_max_N: float, min_gain_margin: float, row_margin: float,
    alpha_xtol: float = 1e-10,
) -> ControlLaw:  # fmt: skip
    if isinstance(law, ModifiedBangBang):
        alpha = _alpha(case, law.b, u_max_N, law.order, law.y3_coefficient, min_gain_margin,
                       row_margin, alpha_xtol)  # fmt: skip
        return ModifiedBangBang(b=law.b, u_max_N=u_max_N, alpha=alpha, order=law.order,
                                y3_coefficient=law.y3_coefficient, Q=law.Q)  # fmt: skip
    if isinstance(law, BangBang):
        return BangBang(b=law.b, u_max_N=u_max_N, Q=law.Q)
    raise TypeError(f"cannot retune u_max of a {type(law).__name__}")


def _secant_log_u(g: Callable[[float], float], x: float, tol: float) -> float:
    """Secant steps on ``g`` (increasing) from ``x``, the first with slope 1, at most
    :data:`_SECANT_STEPS`; the last point tried (``|g| <= tol`` there when they
    converged)."""
    gx, slope = g(x), 1.0
    for _ in range(_SECANT_STEPS):
        if abs(gx) <= tol:
            break
        x_new = x - gx / slope
        g_new = g(x_new)
        if x_new != x and (g_new - gx) / (x_new - x) > 0.1:  # keep a sane, rising slope
            slope = (g_new - gx) / (x_new - x)
        x, gx = x_new, g_new
    return x


def tune_u_max(
    case: DesignCase, law: ControlLaw, target_peak_N: float, min_gain_margin: float = 0.0,
    row_margin: float = math.inf, *, u_max_guess_N: float | None = None, rtol: float = 1e-6,
    alpha_xtol: float = 1e-10,
) -> ControlLaw:  # fmt: skip
    """``law`` (bang-bang or modified bang-bang) with ``u_max`` tuned until its peak
    force on the design case (:func:`peak_force_N`) equals ``target_peak_N``.

    A modified law's alpha is re-designed at each trial ``u_max`` (:func:`_alpha`: Eq.
    17's fixed point, raised to :func:`margin_alpha` for ``min_gain_margin`` > 0 on the
    row's ``row_margin``). Brent's method on ``log u_max`` to ``rtol`` (relative, in
    ``u_max``) in a bracket that starts at [0.05, 1] x the target and widens upwards.
    With ``u_max_guess_N``, first a few secant steps on ``log u_max`` from the guess
    (the first with the slope 1 of a peak proportional to ``u_max``), done when the peak
    is within ``rtol`` of the target; where they do not get there, Brent's method in a
    bracket of [0.95, 1.05] x their last value, widened by factors of 1.5 both ways.
    ``alpha_xtol``: the tolerance of Eq. 17's alpha at each step (:func:`design_alpha`).
    ``ValueError`` naming the forces when the target cannot be reached (a gain margin
    caps the force).
    """
    laws: dict[float, ControlLaw] = {}  # the law of each u_max tried, for the result

    def log_ratio(log_u: float) -> float:
        trial = _law_with_u_max(case, law, math.exp(log_u), min_gain_margin, row_margin,
                                alpha_xtol)  # fmt: skip
        laws[log_u] = trial
        return math.log(peak_force_N(case, trial) / target_peak_N)

    g = _evaluated_once(log_ratio)  # a point asked again (its check, Brent's ends): its value
    if u_max_guess_N is None:
        lo, hi = math.log(0.05 * target_peak_N), math.log(target_peak_N)
        widen_down = False
    else:
        x = _secant_log_u(g, math.log(u_max_guess_N), rtol)
        if abs(g(x)) <= rtol:  # x was tried: its value
            return laws[x]
        lo, hi = x + math.log(0.95), x + math.log(1.05)
        widen_down = True
    g_lo, g_hi = g(lo), g(hi)
    # a raised alpha leaves the peak command below u_max, and the paper's formulation's
    # piston force follows the command without the brace's residual: widen upwards
    for _ in range(6):
        if widen_down and g_lo > 0:
            hi, g_hi = lo, g_lo
            lo = lo - math.log(1.5)
            g_lo = g(lo)
            continue
        if g_hi >= 0:
            break
        lo, g_lo = hi, g_hi
        hi = hi + math.log(2.0 if u_max_guess_N is None else 1.5)
        g_hi = g(hi)
    if g_lo > 0 or g_hi < 0:
        capped = (
            f" (a gain margin of {min_gain_margin:g} caps the law's small-signal gain, "
            f"and so its force: {target_peak_N * math.exp(g_hi):.4g} N at u_max "
            f"{math.exp(hi):.4g} N)"
            if min_gain_margin > 0 and g_hi < 0
            else ""
        )
        raise ValueError(
            f"cannot reach an applied peak force of {target_peak_N:.4g} N with "
            f"{law.name}: u_max in [{math.exp(lo):.4g}, {math.exp(hi):.4g}] N gives "
            f"log ratios {g_lo:.3g}, {g_hi:.3g}{capped}"
        )
    log_u = float(opt.brentq(g, lo, hi, xtol=rtol))
    tuned = laws.get(log_u) or _law_with_u_max(case, law, math.exp(log_u), min_gain_margin,
                                               row_margin, alpha_xtol)  # fmt: skip
    log.debug("%s: u_max %.4g N for an applied peak of %.4g N", law.name, tuned.u_max_N,
              target_peak_N)  # fmt: skip
    return tuned
