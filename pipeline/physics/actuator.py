r"""The actuator's dynamics as the pipeline models it: command to piston stroke.

:class:`ActuatorDynamics` (re-exported by :mod:`pipeline.physics.simulate`, whose plant
builders put its :class:`ActuatorBlock` in the loop) is the one implementation of the
actuator model: its state equations (:meth:`ActuatorDynamics.block`) build the loops of
re-simulation, loop margins and design, and its frequency response
(:meth:`ActuatorDynamics.frequency_response`) is what identification fits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "ORDER2_FIELDS",
    "ActuatorBlock",
    "ActuatorDynamics",
    "actuator_frf",
    "order2_frequency_responses",
]


def actuator_frf(f_hz: np.ndarray, gain: float, bandwidth_hz: float, delay_s: float) -> np.ndarray:
    """The order-1 actuator's ``gain exp(-i w delay) / (1 + i f / bandwidth)`` at
    ``f_hz`` (any parameters: the fit's search may step outside the physical ones)."""
    f = np.asarray(f_hz, dtype=float)
    return gain * np.exp(-2j * np.pi * f * delay_s) / (1.0 + 1j * f / bandwidth_hz)


#: The parameters of a servo of order 2 (:class:`ActuatorDynamics`' fields), in the
#: order of :func:`order2_frequency_responses`' columns.
ORDER2_FIELDS = ("gain", "bandwidth_hz", "valve_natural_hz", "valve_damping_ratio",
                 "oil_column_hz", "oil_column_damping_ratio", "delay_s")  # fmt: skip


@dataclass(frozen=True)
class ActuatorDynamics:
    r"""Actuator: ``x_cmd`` (delayed by ``delay_s``) to the piston ``x_a``.

    ``servo_order=1``: ``gain * exp(-s delay_s) / (1 + s / (2 pi bandwidth_hz))``, a
    static servo valve in the displacement loop (``bandwidth_hz=None``: an ideal,
    infinitely fast actuator; the delay is then still applied).

    ``servo_order=2``: the servo valve of second order (``valve_natural_hz``,
    ``valve_damping_ratio``) in the same displacement loop (crossover
    ``bandwidth_hz``, steady-state ``gain``), and the oil column in series with the
    tendons: ``series_compliance_ratio`` ``r = k_h / (k_h + k_oil)`` (``1 -`` the
    locked brace over ``k_h``), the piston on the oil column resonating at
    ``oil_column_hz`` with ``oil_column_damping_ratio``. With ``y`` the valve's flow
    displacement, ``V(s)`` the valve's second-order response and ``P(s) = 1 + 2
    zeta_o s / w_o + s^2 / w_o^2``:
    ``s y = 2 pi bandwidth_hz gain V(s) (x_cmd e^{-s delay} - x_a / gain)``,
    ``P(s) x_a = (1 - r) y + r x_c`` (``x_c`` the control floor; ``-xg''`` acts on the
    piston). So the structure's motion feeds back into the stroke (control-structure
    interaction); ``r = 0`` and ``V = P = 1`` is order 1.
    """

    bandwidth_hz: float | None = None
    delay_s: float = 0.0
    gain: float = 1.0
    servo_order: int = 1
    valve_natural_hz: float | None = None
    valve_damping_ratio: float | None = None
    oil_column_hz: float | None = None
    oil_column_damping_ratio: float | None = None
    series_compliance_ratio: float = 0.0

    def __post_init__(self) -> None:
        if self.bandwidth_hz is not None and not self.bandwidth_hz > 0:
            raise ValueError(f"actuator bandwidth_hz must be > 0, got {self.bandwidth_hz}")
        if not self.delay_s >= 0:
            raise ValueError(f"actuator delay_s must be >= 0, got {self.delay_s}")
        if not self.gain > 0:
            raise ValueError(f"actuator gain must be > 0, got {self.gain}")
        if self.servo_order not in (1, 2):
            raise ValueError(f"actuator servo_order must be 1 or 2, got {self.servo_order!r}")
        if self.servo_order == 2:
            for name in ("bandwidth_hz", "valve_natural_hz", "valve_damping_ratio",
                         "oil_column_hz", "oil_column_damping_ratio"):  # fmt: skip
                v = getattr(self, name)
                if v is None or not (math.isfinite(v) and v > 0):
                    raise ValueError(f"a servo of order 2 needs actuator {name} > 0, got {v!r}")
        if not 0.0 <= self.series_compliance_ratio < 1.0:
            raise ValueError(
                "actuator series_compliance_ratio must be in [0, 1), got "
                f"{self.series_compliance_ratio!r}"
            )

    def block(self) -> ActuatorBlock:
        """The actuator's linear state equations (:class:`ActuatorBlock`); needs a
        ``bandwidth_hz``."""
        if self.bandwidth_hz is None:
            raise ValueError("the actuator's states need a bandwidth_hz (a lag state)")
        wb = 2.0 * math.pi * self.bandwidth_hz
        if self.servo_order == 1:
            one = np.ones((1, 1))
            return ActuatorBlock(-wb * one, np.array([wb * self.gain]), np.zeros(1),
                                 np.zeros(1), 0, ("actuator_disp",))  # fmt: skip
        assert self.valve_natural_hz and self.valve_damping_ratio and self.oil_column_hz
        assert self.oil_column_damping_ratio
        A, b_cmd, b_floor = _order2_matrices(
            self.gain, self.bandwidth_hz, self.valve_natural_hz, self.valve_damping_ratio,
            self.oil_column_hz, self.oil_column_damping_ratio, self.series_compliance_ratio,
        )  # fmt: skip
        b_ground = np.zeros(5)
        b_ground[1] = -1.0
        names = ("actuator_disp", "actuator_vel", "valve_flow_disp", "valve_flow_vel",
                 "valve_flow_acc")  # fmt: skip
        return ActuatorBlock(A, b_cmd, b_floor, b_ground, 0, names)

    def frequency_response(
        self, f_hz: np.ndarray, floor_over_cmd: np.ndarray | None = None
    ) -> np.ndarray:
        """``x_a / x_cmd`` at ``f_hz``, the delay included; ``floor_over_cmd``: the
        control floor's ``x_c / x_cmd`` at ``f_hz`` (``None``: held still)."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        if self.bandwidth_hz is None:
            return self.gain * np.exp(-2j * np.pi * f * self.delay_s)
        if self.servo_order == 1:
            return actuator_frf(f, self.gain, self.bandwidth_hz, self.delay_s)
        assert self.valve_natural_hz and self.valve_damping_ratio and self.oil_column_hz
        assert self.oil_column_damping_ratio
        return order2_frequency_responses(
            f, self._order2_row(), series_compliance_ratio=self.series_compliance_ratio,
            floor_over_cmd=floor_over_cmd,
        )[0]  # fmt: skip

    def _order2_row(self) -> np.ndarray:
        """This actuator's :data:`ORDER2_FIELDS`, ``(1, 7)``."""
        return np.array([[getattr(self, name) for name in ORDER2_FIELDS]], dtype=float)


def _order2_matrices(
    gain: Any,
    bandwidth_hz: Any,
    valve_natural_hz: Any,
    valve_damping_ratio: Any,
    oil_column_hz: Any,
    oil_column_damping_ratio: Any,
    series_compliance_ratio: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, b_cmd, b_floor)`` of an order-2 actuator (floats: ``(5, 5)``, ``(5,)``,
    ``(5,)``) or of ``k`` (arrays ``(k,)``: ``(k, 5, 5)``, ``(k, 5)``, ``(k, 5)``): the
    states and equations of :meth:`ActuatorDynamics.block`, each actuator's entries by
    the same float arithmetic either way."""
    wb = 2.0 * math.pi * bandwidth_hz
    wv, zv = 2.0 * math.pi * valve_natural_hz, valve_damping_ratio
    wo, zo = 2.0 * math.pi * oil_column_hz, oil_column_damping_ratio
    r = series_compliance_ratio
    lead = np.shape(wb)
    # states: x_a, x_a', flow displacement y, valve velocity y', its rate y''
    A = np.zeros((*lead, 5, 5))
    A[..., 0, 1] = 1.0
    A[..., 1, 0], A[..., 1, 1], A[..., 1, 2] = -wo * wo, -2.0 * zo * wo, wo * wo * (1.0 - r)
    A[..., 2, 3] = 1.0
    A[..., 3, 4] = 1.0
    A[..., 4, 0], A[..., 4, 3], A[..., 4, 4] = -wv * wv * wb, -wv * wv, -2.0 * zv * wv
    b_cmd, b_floor = np.zeros((*lead, 5)), np.zeros((*lead, 5))
    b_cmd[..., 4] = wv * wv * wb * gain
    b_floor[..., 1] = wo * wo * r
    return A, b_cmd, b_floor


def order2_frequency_responses(
    f_hz: np.ndarray,
    params: np.ndarray,
    *,
    series_compliance_ratio: float = 0.0,
    floor_over_cmd: np.ndarray | None = None,
) -> np.ndarray:
    """``x_a / x_cmd``, ``(k, f_hz.size)``, of ``k`` order-2 actuators at once
    (``params`` ``(k, 7)``, their :data:`ORDER2_FIELDS`, unchecked: a fit's search may step
    outside the physical ones): one :func:`numpy.linalg.solve` of all their 5x5
    systems (LAPACK solves each alone), each actuator's row the bits of its
    :meth:`ActuatorDynamics.frequency_response`, which is this with ``k = 1``.
    ``floor_over_cmd``: the control floor's ``x_c / x_cmd`` at ``f_hz`` (``None``:
    held still)."""
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    g, fb, fv, zv, fo, zo = params[:, :6].T
    A, b_cmd, b_floor = _order2_matrices(g, fb, fv, zv, fo, zo, series_compliance_ratio)
    # each actuator's delay phasor as one actuator's: ((-2j pi) f) delay, then exp
    minus_2j_pi_f = -2j * np.pi * f
    delay = np.stack([np.exp(minus_2j_pi_f * float(d)) for d in params[:, 6]])
    s_eye = (2j * np.pi * f)[:, None, None] * np.eye(5)
    lhs = s_eye[None] - A[:, None]
    rhs = b_cmd[:, None, :] * delay[:, :, None]
    if floor_over_cmd is not None:
        rhs = rhs + b_floor[:, None, :] * np.asarray(floor_over_cmd)[None, :, None]
    return np.linalg.solve(lhs, rhs[..., None])[:, :, 0, 0]


@dataclass(frozen=True)
class ActuatorBlock:
    """An actuator's linear equations ``q' = A q + b_cmd c + b_floor x_c + b_ground
    xg''`` (``c`` the command after its pure delay, ``x_c`` the control floor's relative
    displacement); ``q[stroke_state]`` is the piston's (relative) displacement."""

    A: np.ndarray
    b_cmd: np.ndarray
    b_floor: np.ndarray
    b_ground: np.ndarray
    stroke_state: int
    state_names: tuple[str, ...]
