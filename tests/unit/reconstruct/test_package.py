"""The reconstruct package keeps the public names of the former module."""

from __future__ import annotations

import pipeline.reconstruct as reconstruct_pkg
from pipeline.config import ReconstructConfig
from pipeline.reconstruct.trial import reconstruct

PUBLIC = {
    "KalmanModel",
    "KalmanResult",
    "ReconstructConfig",
    "anti_alias_correction",
    "chain_velocity",
    "compensate_anti_alias",
    "control_force_from_tensions",
    "filter_and_smooth",
    "kalman_inputs",
    "kalman_model",
    "kalman_velocity",
    "reconstruct",
    "remove_linear_drift",
}


def test_all_lists_the_public_names() -> None:
    assert set(reconstruct_pkg.__all__) == PUBLIC
    for name in PUBLIC:
        assert getattr(reconstruct_pkg, name) is not None


def test_reexports_are_the_homes() -> None:
    assert reconstruct_pkg.ReconstructConfig is ReconstructConfig
    assert reconstruct_pkg.reconstruct is reconstruct
