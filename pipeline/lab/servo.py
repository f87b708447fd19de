r"""The frame rig's servo-hydraulic actuator: servo valve, oil column, piston, friction.

Written for the virtual lab's frame rig (:mod:`pipeline.lab.frame_rig`), independently of
the pipeline's actuator model (a first-order lag and a delay,
``pipeline.physics.simulate``): it imports nothing of the pipeline's models.

The actuator sits on the table; the tendons (horizontal stiffness ``k_h``) join its
piston to the control floor. Relative to the table, with ``x_c`` the control floor's
displacement and ``xg''`` the table's acceleration:

.. math::

    \ddot v_v + 2\zeta_v\omega_v \dot v_v + \omega_v^2 v_v
        &= \omega_v^2 K_v\,(x_{cmd}(t - \tau) - g_{fb} x_p)
        \quad\text{(servo valve, inner displacement loop)}\\
    \dot F_a &= k_{oil}\,(v_v - \dot x_p)
        \quad\text{(oil column: the flow's piston velocity } v_v\text{ against the piston's)}\\
    m_p \ddot x_p &= F_a - k_h (x_p - x_c) - c_p \dot x_p
        - F_c \tanh(\dot x_p / v_s) - m_p \ddot x_g

``v_v`` is the valve's flow over the piston area (the no-load piston velocity), ``K_v``
the inner loop's gain (1/s: its crossover), ``g_fb`` the gain of the inner loop's
displacement transducer (the steady-state stroke is ``x_cmd / g_fb``), ``tau`` the
command's delay (DAC and valve electronics). The force on the control floor is
``k_h (x_p - x_c)``. So the structure's motion moves the piston against the oil column
and feeds back into the applied force (control-structure interaction, Dyke et al.
1995). *Locked* (identification and uncontrolled runs): the valve is shut
(``v_v = 0``); the trapped oil holds the piston, so the structure feels the tendons in
series with the oil column, ``k_h k_oil / (k_h + k_oil)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize as opt

__all__ = ["SERVO_STATES", "ServoBlock", "ServoHydraulic"]

#: The servo's states, in order: hydraulic force, valve flow velocity and its rate,
#: piston displacement and velocity.
SERVO_STATES = ("hydraulic_force", "valve_velocity", "valve_acceleration", "piston_disp",
                "piston_vel")  # fmt: skip
_F, _VV, _AV, _XP, _VP = range(5)


@dataclass(frozen=True)
class ServoBlock:
    """The servo's linear equations ``s' = A s + b_cmd x_cmd + b_floor x_c + b_ground
    xg'' + b_friction f`` (``s`` as :data:`SERVO_STATES`, ``f = F_c tanh(x_p' / v_s)``);
    ``force_row @ s - k_h x_c`` is the force on the control floor."""

    A: np.ndarray
    b_cmd: np.ndarray
    b_floor: np.ndarray
    b_ground: np.ndarray
    b_friction: np.ndarray
    force_row: np.ndarray


@dataclass(frozen=True)
class ServoHydraulic:
    """The true servo-hydraulic actuator (the equations in the module docstring)."""

    valve_natural_hz: float = 140.0
    valve_damping_ratio: float = 0.7
    loop_gain_1_per_s: float = 2.0 * math.pi * 55.0
    feedback_gain: float = 0.97
    oil_stiffness_N_per_m: float = 8.0 * 573.3e3
    piston_mass_kg: float = 5.0
    piston_damping_N_s_per_m: float = 500.0
    command_delay_s: float = 0.0015
    friction_N: float = 10.0
    friction_velocity_m_s: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("valve_natural_hz", "valve_damping_ratio", "loop_gain_1_per_s",
                     "feedback_gain", "oil_stiffness_N_per_m", "piston_mass_kg",
                     "friction_velocity_m_s"):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"servo {name} must be finite and > 0, got {v!r}")
        for name in ("piston_damping_N_s_per_m", "command_delay_s", "friction_N"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"servo {name} must be finite and >= 0, got {v!r}")

    def block(self, tendon_stiffness_N_per_m: float, *, locked: bool) -> ServoBlock:
        """The linear part of the equations with tendons of horizontal stiffness
        ``tendon_stiffness_N_per_m``; ``locked``: the valve shut (no flow)."""
        kh = float(tendon_stiffness_N_per_m)
        wv = 2.0 * math.pi * self.valve_natural_hz
        mp = self.piston_mass_kg
        A = np.zeros((5, 5))
        b_cmd, b_floor, b_ground, b_fric = (np.zeros(5) for _ in range(4))
        if not locked:
            A[_VV, _AV] = 1.0
            A[_AV, _VV] = -wv * wv
            A[_AV, _AV] = -2.0 * self.valve_damping_ratio * wv
            A[_AV, _XP] = -wv * wv * self.loop_gain_1_per_s * self.feedback_gain
            b_cmd[_AV] = wv * wv * self.loop_gain_1_per_s
            A[_F, _VV] = self.oil_stiffness_N_per_m
        A[_F, _VP] = -self.oil_stiffness_N_per_m
        A[_XP, _VP] = 1.0
        A[_VP, _F] = 1.0 / mp
        A[_VP, _XP] = -kh / mp
        A[_VP, _VP] = -self.piston_damping_N_s_per_m / mp
        b_floor[_VP] = kh / mp
        b_ground[_VP] = -1.0
        b_fric[_VP] = -1.0 / mp
        force_row = np.zeros(5)
        force_row[_XP] = kh
        return ServoBlock(A=A, b_cmd=b_cmd, b_floor=b_floor, b_ground=b_ground,
                          b_friction=b_fric, force_row=force_row)  # fmt: skip

    def stroke_response(self, f_hz: np.ndarray, tendon_stiffness_N_per_m: float) -> np.ndarray:
        """``x_p / x_cmd`` at ``f_hz`` with the control floor held still (a rigid
        structure), without the command's delay and friction (its linear part)."""
        blk = self.block(tendon_stiffness_N_per_m, locked=False)
        out = np.empty(np.size(f_hz), dtype=complex)
        for i, f in enumerate(np.atleast_1d(np.asarray(f_hz, float))):
            s = 2j * math.pi * f
            out[i] = np.linalg.solve(s * np.eye(5) - blk.A, blk.b_cmd)[_XP]
        return out

    def bandwidth_hz(self, tendon_stiffness_N_per_m: float) -> float:
        """The -3 dB frequency of :meth:`stroke_response` against its steady state
        ``1 / feedback_gain``."""
        ref = 1.0 / self.feedback_gain

        def excess(f: float) -> float:
            mag = abs(self.stroke_response(np.array([f]), tendon_stiffness_N_per_m)[0])
            return mag / ref - 1.0 / math.sqrt(2.0)

        return float(opt.brentq(excess, 1.0, 2000.0, xtol=1e-6))

    def series_stiffness_N_per_m(self, tendon_stiffness_N_per_m: float) -> float:
        """The locked actuator's brace: the tendons in series with the oil column."""
        kh, ko = float(tendon_stiffness_N_per_m), self.oil_stiffness_N_per_m
        return kh * ko / (kh + ko)

    def truth_dict(self, tendon_stiffness_N_per_m: float) -> dict[str, float]:
        """``rig.toml``'s ``[servo]`` (SI)."""
        kh = float(tendon_stiffness_N_per_m)
        return {
            "valve_natural_hz": self.valve_natural_hz,
            "valve_damping_ratio": self.valve_damping_ratio,
            "loop_gain_1_per_s": self.loop_gain_1_per_s,
            "feedback_gain": self.feedback_gain,
            "oil_stiffness_N_per_m": self.oil_stiffness_N_per_m,
            "oil_stiffness_over_tendons": self.oil_stiffness_N_per_m / kh,
            "series_stiffness_N_per_m": self.series_stiffness_N_per_m(kh),
            "piston_mass_kg": self.piston_mass_kg,
            "piston_damping_N_s_per_m": self.piston_damping_N_s_per_m,
            "command_delay_s": self.command_delay_s,
            "friction_N": self.friction_N,
            "friction_velocity_m_s": self.friction_velocity_m_s,
            "bandwidth_hz": self.bandwidth_hz(kh),
        }
