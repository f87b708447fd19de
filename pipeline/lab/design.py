"""How the virtual lab designs its controllers before the test day.

The lab uses the project's own design step
(:func:`pipeline.physics.design.design_equal_applied_peak`, named
:func:`design_lab_laws` here) on the NOMINAL frame model (the laws act on the frame
alone with u on floor 1). ``design_plant = "frame"`` measures the peak force on the
frame with an ideal force actuator; ``"tendon"`` (the schedule's default) on the
nominal tendon rig the lab believes in (:class:`~pipeline.physics.design.TendonDesignCase`:
nominal ``k_h``, the catalogue actuator, the digital controller reading through the
analog chain), whose *applied* peak is tuned to the target as the paper reports it.
The weight Q is ``controller.design_weight``, the gain margin
``controller.min_gain_margin`` (:func:`pipeline.physics.design.margin_alpha`).
docs/virtual-lab.md ("Controller design") has the values and why. Either way the
design knows only nominal values; the true rig differs.
"""

from __future__ import annotations

from pipeline.physics.control import BRACE_CANCELLING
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
    command_formulation: str = BRACE_CANCELLING,
) -> DesignCase:
    """The lab's design case on the nominal rig (see the module docstring).

    ``velocity_chain`` (tendon plant only): the analog chain the controller reads its
    velocities through; None: exact states. ``command_formulation`` (tendon plant
    only): the paper's designs the laws on the braced structure and tunes the piston's
    force (:class:`~pipeline.physics.design.TendonDesignCase`).
    """
    if plant == "frame":
        return DesignCase(model=nominal.frame_model(), ground=ground, controller=controller)
    if plant == "tendon":
        act = actuator or CATALOGUE_ACTUATOR
        return TendonDesignCase(
            model=nominal.frame_model(), ground=ground, controller=controller, actuator=act,
            tendon_horizontal_stiffness_N_per_m=nominal.tendons.horizontal_stiffness_N_per_m,
            velocity_chain=velocity_chain, command_formulation=command_formulation,
        )  # fmt: skip
    raise ValueError(f"design plant must be 'frame' or 'tendon', got {plant!r}")
