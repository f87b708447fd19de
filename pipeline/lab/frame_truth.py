"""The frame rig's truth: its part of ``truth/rig.toml`` (:mod:`pipeline.formats.truth`).

The contract's shared tables hold what validation compares the identified model with,
as the nearest a shear model with a first-order actuator can come: ``structure`` the
dynamic masses, the *equivalent* story stiffnesses (those of the shear building with the
true masses and the frame's natural frequencies,
:func:`pipeline.lab.frame_rig.equivalent_story_stiffness`; as tested with the locked
actuator's series brace), the complex modes' frequencies and damping ratios
as tested and of the frame alone, the full damping matrix; ``actuator`` the servo's
-3 dB bandwidth (rigid structure), its command delay and steady-state gain
``1 / feedback_gain``. The frame rig's own tables hold the model itself: ``frame``,
``modes`` (complex, real and imaginary parts), ``servo`` and ``accelerometer_noise``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.lab.frame_plant import frame_plant
from pipeline.lab.frame_rig import (
    ComplexModes,
    FrameRig,
    complex_modes,
    equivalent_story_stiffness,
    nonadjacent_coupling,
)

__all__ = ["RIG_KIND", "frame_truth_dict", "modes_as_tested"]

#: ``rig.toml``'s ``rig_kind`` for this rig.
RIG_KIND = "frame"


def modes_as_tested(rig: FrameRig) -> ComplexModes:
    """As tested (tendons attached, the actuator locked: the trapped oil in series,
    the piston's mass and damping): the complex modes of the locked plant."""
    plant = frame_plant(rig, locked=True, with_velocity_chain=False)
    return complex_modes(plant.A, rig.n_stories, rig.n_stories)


def _floats(a: Any) -> Any:
    arr = np.asarray(a, float)
    return [float(x) for x in arr] if arr.ndim == 1 else [_floats(r) for r in arr]


def _modes(prefix: str, m: ComplexModes) -> dict[str, Any]:
    return {
        f"{prefix}_frequencies_hz": _floats(m.frequencies_hz),
        f"{prefix}_damping_ratios": _floats(m.damping_ratios),
        f"{prefix}_shapes_re": _floats(m.shapes.real),
        f"{prefix}_shapes_im": _floats(m.shapes.imag),
    }


def frame_truth_dict(rig: FrameRig) -> dict[str, Any]:
    """The rig part of ``truth/rig.toml`` (SI units, plain types)."""
    tested, frame = modes_as_tested(rig), rig.frame_modes()
    kh = rig.tendon_horizontal_stiffness_N_per_m
    a, b = rig.rayleigh_coefficients
    mb = rig.members
    k_frame = equivalent_story_stiffness(rig.K, rig.masses_kg, rig.drawing_story_stiffness_N_per_m)
    k_tested_start = k_frame.copy()
    k_tested_start[rig.control_floor - 1] += kh
    structure = {
        "n_stories": rig.n_stories,
        "masses_kg": _floats(rig.masses_kg),
        "frame_story_stiffness_N_per_m": _floats(k_frame),
        "tested_story_stiffness_N_per_m": _floats(
            equivalent_story_stiffness(rig.locked_stiffness(), rig.masses_kg, k_tested_start)
        ),
        "control_floor": rig.control_floor,
        "damping_ratios": _floats(tested.damping_ratios),
        "damping_C_N_s_per_m": _floats(rig.C),
        "frequencies_hz": _floats(tested.frequencies_hz),
        "frame_frequencies_hz": _floats(frame.frequencies_hz),
        "frame_damping_ratios": _floats(frame.damping_ratios),
        "mode_shapes": _floats(tested.shapes.real),
    }
    frame_table = {
        "weighed_masses_kg": _floats(rig.weighed_masses_kg),
        "dynamic_masses_kg": _floats(rig.masses_kg),
        "stiffness_K_N_per_m": _floats(rig.K),
        "locked_stiffness_K_N_per_m": _floats(rig.locked_stiffness()),
        "drawing_story_stiffness_N_per_m": _floats(rig.drawing_story_stiffness_N_per_m),
        "nonadjacent_coupling": nonadjacent_coupling(rig.K, rig.drawing_story_stiffness_N_per_m),
        "column_EI_N_m2": _floats(mb.column_EI_N_m2),
        "beam_EI_N_m2": _floats(mb.beam_EI_N_m2),
        "story_height_m": mb.story_height_m,
        "bay_width_m": mb.bay_width_m,
        "beam_column_ratio": mb.beam_column_ratio,
        "rayleigh_damping_ratios": _floats(rig.rayleigh_ratios),
        "rayleigh_mass_1_per_s": a,
        "rayleigh_stiffness_s": b,
        "dashpot_N_s_per_m": rig.dashpot_N_s_per_m,
        "integration_substeps": rig.substeps,
    }
    pink = dict(rig.pink_level_g_per_sqrt_hz)
    vc = rig.velocity_chain
    return {
        "rig_kind": RIG_KIND,
        "rig_seed": -1 if rig.rig_seed is None else int(rig.rig_seed),
        "structure": structure,
        "tendons": {
            "n_tendons": rig.n_tendons,
            "angle_deg": rig.tendon_angle_deg,
            "stiffness_N_per_m": rig.tendon_stiffness_N_per_m,
            "horizontal_stiffness_N_per_m": kh,
            "nominal_horizontal_stiffness_N_per_m": rig.nominal_tendon_horizontal_stiffness_N_per_m,
        },
        "actuator": {
            "bandwidth_hz": rig.servo.bandwidth_hz(kh),
            "delay_s": rig.servo.command_delay_s,
            "gain": 1.0 / rig.servo.feedback_gain,
        },
        "table": {
            "natural_hz": rig.table.natural_hz,
            "damping_ratio": rig.table.damping_ratio,
            "gain": rig.table.gain,
            "rate_hz": rig.table.rate_hz,
        },
        "velocity_chain": {
            "lowpass_hz": vc.lowpass_hz,
            "lowpass_order": vc.lowpass_order,
            "differentiator_hz": vc.differentiator_hz,
        },
        "frame": frame_table,
        "modes": {**_modes("frame", frame), **_modes("tested", tested)},
        "servo": rig.servo.truth_dict(kh),
        "accelerometer_noise": {
            "channels": list(pink),
            "pink_level_g_per_sqrt_hz": _floats(list(pink.values())),
            "pink_f_min_hz": rig.pink_f_min_hz,
        },
    }
