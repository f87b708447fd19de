r"""The shaking table of the virtual lab: a displacement-controlled servo-hydraulic table
and its stroke.

Shared by both rigs of the lab (:mod:`pipeline.lab.rig`, the idealised shear rig, and
:mod:`pipeline.lab.frame_rig`, the frame): it imports nothing of the pipeline's models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from pipeline.physics.discretise import discretise

__all__ = [
    "TABLE_DAMPING_RATIO_RANGE",
    "TABLE_GAIN_RANGE",
    "TABLE_NATURAL_HZ_RANGE",
    "StrokeError",
    "TableDynamics",
]

#: The tolerances of the lab's table (every rig's true table is drawn uniformly in them;
#: docs/virtual-lab.md, "Shaking table").
TABLE_NATURAL_HZ_RANGE = (32.0, 38.0)
TABLE_DAMPING_RATIO_RANGE = (0.65, 0.75)
TABLE_GAIN_RANGE = (0.97, 0.99)


@dataclass(frozen=True)
class TableDynamics:
    r"""The shaking table: a displacement-controlled servo-hydraulic table.

    The table controller turns its drive (the high-passed acceleration target, held
    between its samples: zero-order hold at ``rate_hz``) into a displacement reference
    :math:`d_{ref}`, its exact double integral, and the table's displacement tracks it:
    :math:`d(s) = g\,\omega^2 / (s^2 + 2\zeta\omega s + \omega^2)\; d_{ref}(s)`,
    :math:`\omega = 2\pi f`; so its acceleration is the same transfer of the drive.
    The drive's compensation (:func:`pipeline.lab.trial.compensate_drive`) makes the
    reference start and end at rest; ``stroke_m`` is the actuator's stroke (+-): a
    trial whose table displacement would exceed it is refused at generation
    (:class:`StrokeError`), so the table never reaches its end stops.
    """

    natural_hz: float = 35.0
    damping_ratio: float = 0.7
    gain: float = 0.98
    rate_hz: float = 250.0
    stroke_m: float = 0.125

    def __post_init__(self) -> None:
        for name in ("natural_hz", "damping_ratio", "gain", "rate_hz", "stroke_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"table {name} must be finite and > 0, got {v!r}")

    def state_space(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` of ``s = [d, v, a, a']`` (table displacement, velocity,
        acceleration and its rate) driven by the drive acceleration (m/s^2)."""
        w = 2.0 * math.pi * self.natural_hz
        A = np.zeros((4, 4))
        A[0, 1] = 1.0
        A[1, 2] = 1.0
        A[2, 3] = 1.0
        A[3, 2] = -w * w
        A[3, 3] = -2.0 * self.damping_ratio * w
        b = np.array([0.0, 0.0, 0.0, self.gain * w * w])
        return A, b

    def respond(self, drive_m_s2: np.ndarray, h_s: float) -> np.ndarray:
        """Table motion on a grid of step ``h_s`` for a drive that is constant over each
        step (exact zero-order-hold discretization).

        Returns ``(N, 3)``: displacement (m), velocity (m/s), acceleration (m/s^2) at
        the grid instants; sample ``k`` is the state at ``t_k`` with the drive
        ``drive[k]`` acting on ``[t_k, t_{k+1})``; the state at t_0 is rest.
        """
        A, b = self.state_space()
        d = discretise(A, h_s, zoh=b)
        Phi, g = d.transition, d.zoh_gain
        drive = np.ascontiguousarray(drive_m_s2, dtype=float)
        states = np.empty((drive.size, 4))
        _run_lti(Phi, g, drive, states)
        return states[:, :3].copy()

    def check_stroke(self, displacement_m: np.ndarray) -> None:
        """Raise :class:`StrokeError` if the table displacement leaves ``+-stroke_m``."""
        needed_m = float(np.max(np.abs(displacement_m), initial=0.0))
        if needed_m > self.stroke_m:
            raise StrokeError(needed_m, self.stroke_m)


class StrokeError(ValueError):
    """A table drive that needs more than the table's stroke."""

    def __init__(self, needed_m: float, available_m: float, *, trial: str | None = None,
                 excitation: str | None = None) -> None:  # fmt: skip
        self.needed_m = needed_m
        self.available_m = available_m
        where = "" if trial is None else f"trial {trial!r}"
        if excitation is not None:
            where += f" (excitation {excitation!r})"
        super().__init__(
            (f"{where}: " if where else "")
            + f"the table drive needs a stroke of +-{needed_m * 1e3:.1f} mm, the table has "
            f"+-{available_m * 1e3:.1f} mm (table stroke_m); lower the excitation's "
            "amplitude or its low-frequency content"
        )


@numba.njit(cache=True)
def _run_lti(Phi, g, u, out):  # pragma: no cover - compiled
    """``out[0] = 0``; ``out[k+1] = Phi out[k] + g u[k]``."""
    ns = Phi.shape[0]
    s = np.zeros(ns)
    snew = np.zeros(ns)
    for k in range(u.shape[0]):
        for m in range(ns):
            out[k, m] = s[m]
        for m in range(ns):
            acc = g[m] * u[k]
            for r in range(ns):
                acc += Phi[m, r] * s[r]
            snew[m] = acc
        for m in range(ns):
            s[m] = snew[m]
