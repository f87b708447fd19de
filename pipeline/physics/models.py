"""Identified models as physics: the design model, the tested structure, the default
actuator, and the loops they run in.

An :class:`~pipeline.data.IdentifiedModel` (what identification returns) becomes the
:class:`~pipeline.physics.structure.StructuralModel` a law is designed on
(:func:`frame_model`: the frame alone) or the structure as tested
(:func:`tested_model`: tendons attached, actuator locked); its actuator path becomes
:class:`~pipeline.physics.simulate.ActuatorDynamics` (:func:`identified_actuator`).
The loops built from them: the tendon rig under a law
(:func:`identified_tendon_plant`: the identified frame, ``k_h`` and actuator, the
controller dividing by its nominal command stiffness) and the structure as tested
with the force on its control floor (:func:`identified_tested_plant`). One home for
these conversions, used by re-simulation, the sweep and the report.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.data import ActuatorModel, IdentifiedModel
from pipeline.physics.control import BRACE_CANCELLING
from pipeline.physics.simulate import (
    ActuatorDynamics,
    LoopPlant,
    direct_force_plant,
    tendon_plant,
)
from pipeline.physics.structure import StructuralModel, shear_stiffness_matrix

__all__ = [
    "DEFAULT_ACTUATOR",
    "actuator_dynamics",
    "frame_model",
    "identified_actuator",
    "identified_tendon_plant",
    "identified_tested_plant",
    "tested_model",
]

#: The rig's catalogue actuator: a servo-hydraulic actuator of this class (first-order
#: bandwidth 60 Hz, 2 ms pure delay, unit gain). Identification assumes it when a day has
#: no actuator-identification run (nominal, not identified); the virtual lab designs its
#: laws with it (:data:`pipeline.lab.design.CATALOGUE_ACTUATOR`).
DEFAULT_ACTUATOR = ActuatorModel(bandwidth_hz=60.0, delay_s=0.002, gain=1.0)


def frame_model(model: IdentifiedModel) -> StructuralModel:
    """The identified frame alone (u on the control floor): the control design model.
    Its stiffness is the chosen structural model's: the full ``stiffness_K_N_per_m`` of
    the general model, else the shear building of ``story_stiffness_N_per_m``."""
    K = (
        shear_stiffness_matrix(model.story_stiffness_N_per_m)
        if model.stiffness_K_N_per_m is None
        else np.array(model.stiffness_K_N_per_m, float)
    )
    return StructuralModel(
        M=np.diag(np.asarray(model.masses_kg, float)),
        K=K,
        C=np.asarray(model.damping_C, float),
        control_floor=model.control_floor,
    )


def tested_model(model: IdentifiedModel) -> StructuralModel:
    """The identified structure as tested (tendons attached, actuator locked: their
    stiffness as the structure then feels it, ``model.locked_brace_N_per_m``)."""
    return frame_model(model).with_stiffness_added(model.locked_brace_N_per_m)


def identified_actuator(model: IdentifiedModel) -> ActuatorDynamics:
    """The identified actuator path (its servo order, gain, bandwidth, pure delay and,
    for order 2, the valve, the oil column and the series compliance)."""
    return actuator_dynamics(model.actuator)


def actuator_dynamics(a: ActuatorModel) -> ActuatorDynamics:
    """An :class:`~pipeline.data.ActuatorModel` (a record) as physics: its fields of
    :class:`~pipeline.physics.simulate.ActuatorDynamics` (the record adds the errors)."""
    return ActuatorDynamics(
        **{f.name: getattr(a, f.name) for f in dataclasses.fields(ActuatorDynamics)}
    )


def identified_tendon_plant(
    model: IdentifiedModel, *, command_stiffness_N_per_m: float,
    command_formulation: str = BRACE_CANCELLING,
) -> LoopPlant:  # fmt: skip
    """The identified tendon loop: frame, tendons' ``k_h`` and actuator as identified;
    the controller commands ``x_cmd = x_c + u / k_cmd`` (or ``u / k_cmd``: the paper's
    ``command_formulation``) with ``k_cmd`` = ``command_stiffness_N_per_m`` (the
    nominal ``k_h`` the rig's controller divides by).
    """
    return tendon_plant(
        frame_model(model),
        tendon_horizontal_stiffness_N_per_m=model.tendon_horizontal_stiffness_N_per_m,
        command_stiffness_N_per_m=command_stiffness_N_per_m,
        actuator=identified_actuator(model),
        command_formulation=command_formulation,
    )


def identified_tested_plant(model: IdentifiedModel) -> LoopPlant:
    """The identified structure as tested (:func:`tested_model`), a law's force acting
    directly on its control floor (no actuator): the loop of an uncontrolled run."""
    return direct_force_plant(tested_model(model))
