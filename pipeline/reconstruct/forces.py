"""The control side of a trial: horizontal control force from the tendon load cells,
and the actuator displacement; and, once the day's tendon stiffness is identified, the
piston's force ``k_h x_a`` (:func:`with_piston_force`, run by the day command under the
paper's command formulation).

The control force is ``sum_j direction_j cos(theta) (T_j - T_j0)`` with ``T_j`` the
tension of load cell ``tendon<j>_force`` (anti-alias compensated), ``T_j0`` its quiet-data
median and ``direction_j`` (+1 or -1) from the channel metadata.
"""

from __future__ import annotations

import dataclasses
import logging
import re

import numpy as np

from pipeline.data import SAMPLE_DTYPE, Kinematics, ProcessingStep, Trial
from pipeline.reconstruct.channels import TrialChannels

#: The stage's logger (its records keep the name they had as one module).
log = logging.getLogger("pipeline.reconstruct")

_TENDON_RE = re.compile(r"^tendon(\d+)_force$")


def control_force_from_tensions(
    tensions_N: np.ndarray,
    directions: np.ndarray,
    angle_deg: float,
    pretension_N: np.ndarray,
) -> np.ndarray:
    """Horizontal control force ``sum_j direction_j cos(theta) (T_j - T_j0)`` (N), from
    the ``(n, n_tendons)`` tensions including pretension, each tendon's direction (+1 or
    -1), the tendon angle from the horizontal (degrees) and the pretensions ``T_j0``.
    """
    T = np.asarray(tensions_N, dtype=float)
    d = np.asarray(directions, dtype=float)
    return np.asarray(np.cos(np.deg2rad(angle_deg)) * ((T - pretension_N) @ d), dtype=float)


def control_force(trial: Trial, channels: TrialChannels) -> tuple[np.ndarray, ProcessingStep]:
    """Control force of the trial (zero without load cells) and its step.

    Raises
    ------
    ValueError
        A load cell has no ``direction`` of +1 or -1.
    """
    names = sorted(
        (nm for nm in trial.daq if _TENDON_RE.match(nm)),
        key=lambda nm: int(_TENDON_RE.match(nm).group(1)),  # type: ignore[union-attr]
    )
    if not names:
        log.info("trial %s: no tendon load cells; control force set to zero", trial.stem)
        return np.zeros(trial.t_s.size), ProcessingStep(
            "control_force", {"source": "none", "note": "no load cells: control force set to 0"}
        )
    tensions = []
    pretensions = []
    directions = []
    for nm in names:
        info = trial.info(nm)
        if info.direction is None or info.direction not in (1.0, -1.0):
            raise ValueError(
                f"trial {trial.stem!r}: load cell {nm!r} needs channel metadata direction "
                f"+1 or -1, got {info.direction!r}"
            )
        t0 = channels.quiet_median(nm, channels.recorded(nm, "control force"))
        # compensation with the pretension removed, then add it back for the formula
        tensions.append(channels.get(nm, "control force").x + t0)
        pretensions.append(t0)
        directions.append(float(info.direction))
    force = control_force_from_tensions(
        np.column_stack(tensions),
        np.array(directions),
        trial.rig.tendon_angle_deg,
        np.array(pretensions),
    )
    return force, ProcessingStep(
        "control_force",
        {
            "source": "load cells",
            "formula": "sum_j direction_j cos(theta) (T_j - T_j0)",
            "channels": names,
            "directions": directions,
            "tendon_angle_deg": float(trial.rig.tendon_angle_deg),
            "pretension_N": [float(p) for p in pretensions],
        },
    )


def actuator_displacement(
    channels: TrialChannels,
) -> tuple[np.ndarray | None, ProcessingStep | None]:
    """The ``actuator_disp`` channel (offset removed, compensated) and its step; ``None``
    for both when the trial has no such channel."""
    if not channels.has("actuator_disp"):
        return None, None
    actuator = channels.get("actuator_disp", "actuator displacement").x
    return actuator, ProcessingStep("actuator_displacement", {"processing": "offset, compensation"})


def piston_force_N(
    tendon_force_N: np.ndarray, control_floor_disp_m: np.ndarray, k_h_N_per_m: float
) -> np.ndarray:
    """The piston's force ``k_h x_a = F + k_h x_c`` (N) from the applied tendon force
    ``F = k_h (x_a - x_c)`` (N), the control floor's relative displacement ``x_c`` (m) and
    the tendons' horizontal stiffness ``k_h`` (N/m): the force the paper's command
    formulation commands (``x_cmd = u / k_h``), the tendons' passive brace
    ``-k_h x_c`` taken out of the load cells' force."""
    if not (np.isfinite(k_h_N_per_m) and k_h_N_per_m > 0.0):
        raise ValueError(f"tendon stiffness must be finite and > 0, got {k_h_N_per_m!r} N/m")
    f = np.asarray(tendon_force_N, dtype=float)
    return f + k_h_N_per_m * np.asarray(control_floor_disp_m, dtype=float)


def with_piston_force(kin: Kinematics, k_h_N_per_m: float, control_floor: int) -> Kinematics:
    """The kinematics with :attr:`~pipeline.data.Kinematics.piston_force_N` (the measured
    tendon force plus ``k_h x_c``, :func:`piston_force_N`, ``k_h`` the identified tendon
    stiffness) and a ``piston_force`` step. Where the trial records the piston
    (``actuator_disp_m``), the step gives the RMS and peak of the difference from
    ``k_h x_a,measured`` (N) and the RMS relative to the piston force's RMS: it is the
    tendon model's error (a tendon that slackens or stretches beyond ``k_h``) plus the
    sensors' noise."""
    c = control_floor - 1
    force = piston_force_N(kin.control_force_N, np.asarray(kin.rel_disp_m)[:, c], k_h_N_per_m)
    params: dict[str, object] = {
        "formula": "control_force_N + k_h x_c",
        "k_h_N_per_m": float(k_h_N_per_m),
        "control_floor": int(control_floor),
    }
    if kin.actuator_disp_m is not None:
        diff = force - k_h_N_per_m * np.asarray(kin.actuator_disp_m, dtype=float)
        ok = np.isfinite(diff)
        if ok.any():
            rms_f = float(np.sqrt(np.mean(force[ok] ** 2)))
            rms_d = float(np.sqrt(np.mean(diff[ok] ** 2)))
            params["vs_k_h_x_a_measured"] = {
                "rms_difference_N": rms_d,
                "peak_difference_N": float(np.max(np.abs(diff[ok]))),
                "relative_rms": rms_d / rms_f if rms_f > 0.0 else float("nan"),
            }
    step = ProcessingStep("piston_force", params)
    return dataclasses.replace(
        kin,
        piston_force_N=np.asarray(force, dtype=SAMPLE_DTYPE),
        steps=(*kin.steps, step),
    )
