"""The control side of a trial: horizontal control force from the tendon load cells,
and the actuator displacement.

The control force is ``sum_j direction_j cos(theta) (T_j - T_j0)`` with ``T_j`` the
tension of load cell ``tendon<j>_force`` (anti-alias compensated), ``T_j0`` its quiet-data
median and ``direction_j`` (+1 or -1) from the channel metadata.
"""

from __future__ import annotations

import logging
import re

import numpy as np

from pipeline.data import ProcessingStep, Trial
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
