"""How the virtual lab designs its controllers before the test day.

The lab uses the project's own design step (:func:`pipeline.physics.design.design_equal_peak`)
on the NOMINAL frame model (the laws act on the frame alone with u on floor 1). What
"equal peak force" is measured on is a choice of the design case's simulation:

* ``design_plant = "frame"``: the force acts directly on the frame (an ideal force
  actuator), as :class:`~pipeline.physics.design.DesignCase` does by default;
* ``design_plant = "tendon"`` (the schedule's default): the nominal tendon rig the lab
  believes in - nominal ``k_h``, the actuator's nominal (catalogue) bandwidth and delay,
  gain 1 - driven by the digital controller with ``x_cmd = x_1 + u / k_h``. The peak
  *applied* tendon force is then tuned to the target, as the paper's simulations
  report it (1.000 kN for every law in Table 1). With the actuator's lag and delay
  the tendons' passive stiffness is cancelled only in part; the residual,
  ``k_h (x_a - x_cmd)``, adds several hundred newtons to the applied force, so a
  frame-only design lands 30-50 % above its target on the rig.

Either way the design knows only nominal values; the true rig differs.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.data import SimulationResult
from pipeline.physics.control import ControlLaw
from pipeline.physics.design import DesignCase
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.simulate import (
    ActuatorDynamics,
    DigitalController,
    ground_on_grid,
    result_from_loop,
    simulate_loop,
    tendon_plant,
)
from pipeline.physics.structure import RigParameters

__all__ = ["TendonDesignCase", "design_case"]


@dataclass(frozen=True)
class TendonDesignCase(DesignCase):
    """A design case whose runs go through the nominal tendon rig (ideal state feedback).

    ``model`` stays the frame (the laws are designed on it); :meth:`run` simulates
    ``tendon_plant(model, k_h, k_h, actuator)`` and reports the applied tendon force.
    """

    tendon_horizontal_stiffness_N_per_m: float = 0.0

    def run(self, law: ControlLaw) -> SimulationResult:
        plant = tendon_plant(
            self.model,
            tendon_horizontal_stiffness_N_per_m=self.tendon_horizontal_stiffness_N_per_m,
            command_stiffness_N_per_m=self.tendon_horizontal_stiffness_N_per_m,
            actuator=self.actuator,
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
) -> DesignCase:
    """The lab's design case on the nominal rig (see the module docstring)."""
    if plant == "frame":
        return DesignCase(model=nominal.frame_model(), ground=ground, controller=controller)
    if plant == "tendon":
        act = actuator or ActuatorDynamics(bandwidth_hz=35.0, delay_s=0.005, gain=1.0)
        return TendonDesignCase(
            model=nominal.frame_model(), ground=ground, controller=controller, actuator=act,
            tendon_horizontal_stiffness_N_per_m=nominal.tendons.horizontal_stiffness_N_per_m,
        )  # fmt: skip
    raise ValueError(f"design plant must be 'frame' or 'tendon', got {plant!r}")
