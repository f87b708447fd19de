"""How the virtual lab designs its controllers before the test day.

The lab uses the project's own design step (:func:`pipeline.physics.design.design_equal_peak`)
on the NOMINAL frame model (the laws act on the frame alone with u on floor 1). What
"equal peak force" is measured on is a choice of the design case's simulation:

* ``design_plant = "frame"``: the force acts directly on the frame (an ideal force
  actuator), as :class:`~pipeline.physics.design.DesignCase` does by default;
* ``design_plant = "tendon"`` (the schedule's default): the nominal tendon rig the lab
  believes in - nominal ``k_h``, the actuator's nominal (catalogue) bandwidth and delay,
  gain 1 - driven by the digital controller with ``x_cmd = x_1 + u / k_h``, reading
  its velocities through the lab's analog chain (when the day gives it). The peak
  *applied* tendon force is then tuned to the target, as the paper's simulations
  report it (1.000 kN for every law in Table 1). With the actuator's lag and delay
  the tendons' passive stiffness is cancelled only in part; the residual,
  ``k_h (x_a - x_cmd)``, adds a few hundred newtons to the applied force, so a
  frame-only design lands 26-30 % above its target on the rig (60 Hz, 2 ms actuator
  and one 500 Hz controller sample).

The weight Q (the same for LQR and the Lyapunov laws) is the schedule's
``controller.design_weight``: ``"acceleration"`` by default
(:func:`pipeline.physics.design.acceleration_Q`). With the energy weight the modified
law's top-floor acceleration reduction falls below LQR's on this three-storey frame
even with an ideal force actuator (El Centro x 1/4: 22 % against 33 %), see
``docs/virtual-lab.md``.

Either way the design knows only nominal values; the true rig differs.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize as opt

from pipeline.data import SimulationResult
from pipeline.physics.control import BangBang, ControlLaw, ModifiedBangBang
from pipeline.physics.design import (
    DesignCase,
    LawSpec,
    design_alpha,
    design_equal_peak,
    peak_force_N,
)
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.models import DEFAULT_ACTUATOR
from pipeline.physics.simulate import (
    ActuatorDynamics,
    DigitalController,
    VelocityChain,
    ground_on_grid,
    result_from_loop,
    simulate_loop,
    tendon_plant,
    with_analog_velocity,
)
from pipeline.physics.structure import RigParameters

log = logging.getLogger(__name__)

__all__ = [
    "CATALOGUE_ACTUATOR",
    "TendonDesignCase",
    "design_case",
    "design_lab_laws",
]

#: The actuator as the lab's catalogue gives it (60 Hz, 2 ms, unit gain): what the
#: controller design assumes. The true one is drawn around it
#: (:func:`pipeline.lab.rig.perturbed_rig`).
CATALOGUE_ACTUATOR = ActuatorDynamics(
    bandwidth_hz=DEFAULT_ACTUATOR.bandwidth_hz,
    delay_s=DEFAULT_ACTUATOR.delay_s,
    gain=DEFAULT_ACTUATOR.gain,
)


@dataclass(frozen=True)
class TendonDesignCase(DesignCase):
    """A design case whose runs go through a tendon rig.

    ``model`` stays the frame (the laws are designed on it); :meth:`run` simulates
    ``tendon_plant(model, k_h, k_cmd, actuator)`` and reports the applied tendon force.
    ``command_stiffness_N_per_m`` (k_cmd) is the stiffness the controller divides by,
    by default the tendons' own. With ``velocity_chain`` the law reads its velocities
    through that analog chain (:func:`~pipeline.physics.simulate.with_analog_velocity`),
    as on the rig; without, it reads the exact states.
    """

    tendon_horizontal_stiffness_N_per_m: float = 0.0
    command_stiffness_N_per_m: float | None = None
    velocity_chain: VelocityChain | None = None

    def run(self, law: ControlLaw) -> SimulationResult:
        k_h = self.tendon_horizontal_stiffness_N_per_m
        plant = tendon_plant(
            self.model,
            tendon_horizontal_stiffness_N_per_m=k_h,
            command_stiffness_N_per_m=(
                k_h if self.command_stiffness_N_per_m is None else self.command_stiffness_N_per_m
            ),
            actuator=self.actuator,
        )
        if self.velocity_chain is not None:
            vc = self.velocity_chain
            plant = with_analog_velocity(
                plant,
                lowpass_hz=vc.lowpass_hz,
                lowpass_order=vc.lowpass_order,
                differentiator_hz=vc.differentiator_hz,
            )
        w = ground_on_grid(self.ground, self.controller.sim_dt_s, self.duration_s)
        res = simulate_loop(plant, law, w, self.controller, actuator_delay_s=self.actuator.delay_s)
        return result_from_loop(plant, res)


def design_case(
    nominal: RigParameters,
    ground: GroundMotion,
    controller: DigitalController,
    *,
    plant: str = "tendon",
    actuator: ActuatorDynamics | None = None,
    velocity_chain: VelocityChain | None = None,
) -> DesignCase:
    """The lab's design case on the nominal rig (see the module docstring).

    ``velocity_chain`` (tendon plant only): the analog chain the controller reads its
    velocities through; None: exact states.
    """
    if plant == "frame":
        return DesignCase(model=nominal.frame_model(), ground=ground, controller=controller)
    if plant == "tendon":
        act = actuator or CATALOGUE_ACTUATOR
        return TendonDesignCase(
            model=nominal.frame_model(), ground=ground, controller=controller, actuator=act,
            tendon_horizontal_stiffness_N_per_m=nominal.tendons.horizontal_stiffness_N_per_m,
            velocity_chain=velocity_chain,
        )  # fmt: skip
    raise ValueError(f"design plant must be 'frame' or 'tendon', got {plant!r}")


def design_lab_laws(
    case: DesignCase, target_peak_N: float, specs: list[LawSpec], *, Q: np.ndarray | None = None
) -> dict[str, ControlLaw]:
    """Every law at the same peak *applied* force on ``case`` (keys as
    :func:`~pipeline.physics.design.design_equal_peak`), all with the weight ``Q``
    (default: the energy weight; see :func:`~pipeline.physics.design.weight_Q`).

    LQR is tuned by :func:`design_equal_peak` (its R already targets the applied peak
    force of ``case.run``). For the bang-bang laws ``design_equal_peak`` sets
    ``u_max`` = target, which bounds the commanded force only; on a tendon design case
    their ``u_max`` is instead tuned (Brent's method on ``log u_max``, ``alpha``
    re-designed by Eq. 17 at each trial value) until the applied peak equals the
    target. On a frame case applied and commanded forces agree and the result is
    ``design_equal_peak``'s.
    """
    laws = design_equal_peak(case, target_peak_N, specs, Q=Q)
    if not isinstance(case, TendonDesignCase):
        return laws
    out: dict[str, ControlLaw] = {}
    for spec in specs:
        law = laws[spec.label]
        if isinstance(law, ModifiedBangBang | BangBang):
            out[spec.label] = _tune_u_max(case, law, target_peak_N)
        else:
            out[spec.label] = law
    return out


def _law_with_u_max(case: DesignCase, law: ControlLaw, u_max_N: float) -> ControlLaw:
    if isinstance(law, ModifiedBangBang):
        alpha = design_alpha(case, law.b, u_max_N, law.order, y3_coefficient=law.y3_coefficient)
        return ModifiedBangBang(b=law.b, u_max_N=u_max_N, alpha=alpha, order=law.order,
                                y3_coefficient=law.y3_coefficient, Q=law.Q)  # fmt: skip
    if isinstance(law, BangBang):
        return BangBang(b=law.b, u_max_N=u_max_N, Q=law.Q)
    raise TypeError(f"cannot retune u_max of a {type(law).__name__}")


def _tune_u_max(case: DesignCase, law: ControlLaw, target_peak_N: float) -> ControlLaw:
    def g(log_u: float) -> float:
        trial = _law_with_u_max(case, law, math.exp(log_u))
        return math.log(peak_force_N(case, trial) / target_peak_N)

    lo, hi = math.log(0.05 * target_peak_N), math.log(target_peak_N)
    g_lo, g_hi = g(lo), g(hi)
    if g_lo > 0 or g_hi < 0:
        raise ValueError(
            f"cannot reach an applied peak force of {target_peak_N:.4g} N with "
            f"{law.name}: u_max in [{math.exp(lo):.4g}, {math.exp(hi):.4g}] N gives "
            f"log ratios {g_lo:.3g}, {g_hi:.3g}"
        )
    log_u = float(opt.brentq(g, lo, hi, xtol=1e-6))
    tuned = _law_with_u_max(case, law, math.exp(log_u))
    log.debug("%s: u_max %.4g N for an applied peak of %.4g N", law.name, tuned.u_max_N,
              target_peak_N)  # fmt: skip
    return tuned
