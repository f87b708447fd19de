"""Identified models as physics: the design model, the tested structure, the default actuator.

An :class:`~pipeline.data.IdentifiedModel` (what identification returns) becomes the
:class:`~pipeline.physics.structure.StructuralModel` a law is designed on
(:func:`frame_model`: the frame alone) or the structure as tested
(:func:`tested_model`: tendons attached, actuator locked). One home for these
conversions, used by re-simulation, the sweep and the report.
"""

from __future__ import annotations

import numpy as np

from pipeline.data import ActuatorModel, IdentifiedModel
from pipeline.physics.structure import StructuralModel, shear_stiffness_matrix

__all__ = ["DEFAULT_ACTUATOR", "frame_model", "tested_model"]

#: The rig's catalogue actuator: a servo-hydraulic actuator of this class (first-order
#: bandwidth 60 Hz, 2 ms pure delay, unit gain). Identification assumes it when a day has
#: no actuator-identification run (nominal, not identified); the virtual lab designs its
#: laws with it (:data:`pipeline.lab.design.CATALOGUE_ACTUATOR`).
DEFAULT_ACTUATOR = ActuatorModel(bandwidth_hz=60.0, delay_s=0.002, gain=1.0)


def frame_model(model: IdentifiedModel) -> StructuralModel:
    """The identified frame alone (u on the control floor): the control design model."""
    return StructuralModel(
        M=np.diag(np.asarray(model.masses_kg, float)),
        K=shear_stiffness_matrix(model.story_stiffness_N_per_m),
        C=np.asarray(model.damping_C, float),
        control_floor=model.control_floor,
    )


def tested_model(model: IdentifiedModel) -> StructuralModel:
    """The identified structure as tested (tendons attached, actuator locked)."""
    return frame_model(model).with_stiffness_added(model.tendon_horizontal_stiffness_N_per_m)
