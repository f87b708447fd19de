"""How the virtual lab designs its controllers before the test day.

The lab uses the project's own design step
(:func:`pipeline.physics.design.design_equal_applied_peak`, named
:func:`design_lab_laws` here) on the NOMINAL frame model (the laws act on the frame
alone with u on floor 1). What "equal peak force" is measured on is a choice of the
design case's simulation:

* ``design_plant = "frame"``: the force acts directly on the frame (an ideal force
  actuator), as :class:`~pipeline.physics.design.DesignCase` does by default;
* ``design_plant = "tendon"`` (the schedule's default): the nominal tendon rig the lab
  believes in (:class:`~pipeline.physics.design.TendonDesignCase`) - nominal ``k_h``,
  the actuator's nominal (catalogue) bandwidth and delay, gain 1 - driven by the
  digital controller with ``x_cmd = x_1 + u / k_h``, reading its velocities through
  the lab's analog chain (when the day gives it). The peak
  *applied* tendon force is then tuned to the target, as the paper's simulations
  report it (1.000 kN for every law in Table 1). With the actuator's lag and delay
  the tendons' passive stiffness is cancelled only in part; the residual,
  ``k_h (x_a - x_cmd)``, adds a few hundred newtons to the applied force, so a
  frame-only design lands 26-30 % above its target on the rig (60 Hz, 2 ms actuator
  and one 500 Hz controller sample).

The weight Q (the same for LQR and the Lyapunov laws) is the schedule's
``controller.design_weight``: ``"acceleration"`` by default
(:func:`pipeline.physics.design.acceleration_Q`); the day's config uses
``"acceleration_energy"`` (:func:`pipeline.physics.design.acceleration_energy_Q`, gamma
``controller.design_energy_weight``). With the energy weight alone the modified law's
top-floor acceleration reduction falls below LQR's on this three-storey frame even
with an ideal force actuator (El Centro x 1/4: 22 % against 33 %), see
``docs/virtual-lab.md``.

``controller.min_gain_margin`` (default 1.5; the day's config 1.75): the modified laws'
alpha is raised above Eq. 17's bound where needed for that small-signal gain margin on
the design case's loop (:func:`pipeline.physics.design.margin_alpha`,
:mod:`pipeline.physics.loop`): the nominal tendons, the catalogue actuator and its
delay, the controller's sample delay and the velocity chain. 0 keeps Eq. 17's alpha
(with the acceleration weight: the design before issue 12, whose second- and
third-order laws limit-cycle at 18 Hz on the rig).

Either way the design knows only nominal values; the true rig differs.
"""

from __future__ import annotations

from pipeline.physics.design import DesignCase, TendonDesignCase, design_equal_applied_peak
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.models import DEFAULT_ACTUATOR
from pipeline.physics.simulate import ActuatorDynamics, DigitalController, VelocityChain
from pipeline.physics.structure import RigParameters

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

#: The lab designs every law at the same peak *applied* force on its design case.
design_lab_laws = design_equal_applied_peak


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
