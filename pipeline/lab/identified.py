"""Designing on the day's identified model, as a lab does after its identification runs.

With ``controller.design_model = "identified"`` the virtual lab writes the day's
identification and actuator runs first, processes them with the pipeline's own
ingest, reconstruction and identification (the processed files, not the truth), and
designs the controlled trials' laws on that model: the identified frame, tendons'
k_h and actuator, the controller dividing by the nominal k_h as on the rig. The laws
then meet their design force on the rig as it is, not on its nominal drawing.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pipeline.data import IdentifiedModel
from pipeline.physics.control import BRACE_CANCELLING
from pipeline.physics.design import DesignCase, TendonDesignCase
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.models import frame_model, identified_actuator
from pipeline.physics.simulate import DigitalController, VelocityChain

__all__ = ["identified_design_case", "identify_written_runs"]


def identify_written_runs(paths: Sequence[Path]) -> IdentifiedModel:
    """The model the pipeline identifies from the raw files ``paths`` (the day's
    identification and actuator runs written so far), with its default configuration:
    the structural model and the actuator's servo order the data choose (on the
    idealised rig the shear building and order 1, so those days' designs are as before
    issue 21; on the frame rig the general model and order 2, on which the laws meet
    their design force)."""
    from pipeline.identify import IdentifyConfig, identify_day
    from pipeline.ingest import read_trial
    from pipeline.reconstruct import reconstruct

    trials = [read_trial(p) for p in paths]
    kinematics = {t.stem: reconstruct(t) for t in trials}
    model, _ = identify_day(trials, kinematics, IdentifyConfig())
    return model


def identified_design_case(
    model: IdentifiedModel,
    ground: GroundMotion,
    controller: DigitalController,
    *,
    command_stiffness_N_per_m: float,
    velocity_chain: VelocityChain | None,
    command_formulation: str = BRACE_CANCELLING,
) -> DesignCase:
    """The tendon design case on the identified rig (see the module docstring)."""
    return TendonDesignCase(
        model=frame_model(model),
        ground=ground,
        controller=controller,
        actuator=identified_actuator(model),
        tendon_horizontal_stiffness_N_per_m=float(model.tendon_horizontal_stiffness_N_per_m),
        command_stiffness_N_per_m=float(command_stiffness_N_per_m),
        velocity_chain=velocity_chain,
        command_formulation=command_formulation,
    )
