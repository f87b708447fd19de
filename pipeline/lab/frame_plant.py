r"""The frame rig's plant and its time stepping, written independently of the pipeline's
simulation code (it imports nothing of ``pipeline.physics.simulate``, ``models``,
``structure``, ``loop`` nor ``pipeline.identify``).

State, relative to the table: the floors' displacements and velocities, the servo's
five states (:data:`pipeline.lab.servo.SERVO_STATES`), and each floor's analog velocity
chain (:class:`pipeline.lab.frame_rig.VelocityChainFilters`, driven by the floor's
displacement). The structure:

.. math::

    M \ddot x + C \dot x + K x = d\, k_h (x_p - x_c) - M 1 \ddot x_g

(C includes the dashpot at the control floor). The linear part is stepped exactly over
each sub-step ``h / substeps`` (zero-order hold,
:func:`pipeline.physics.discretise.discretise`): the controller's command is
constant over a physics step (the DAC holds it, and its delay is a whole number of
steps), the actuator test's open-loop command (``command_linear``) and the table's
acceleration are taken at each sub-step's midpoint (linear between the physics grid's
instants, as the DAQ's emulation records them), and the piston's friction
``F_c tanh(x_p' / v_s)`` is evaluated at the start of each sub-step and held over it
(explicit). At the default 4 sub-steps (16 kHz) the friction's stiffness
``F_c / (v_s m_p)`` times the sub-step is about 0.1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from pipeline.lab.frame_rig import FrameRig
from pipeline.lab.servo import SERVO_STATES
from pipeline.physics.discretise import discretise

__all__ = ["FramePlant", "SteppedPlant", "advance", "frame_plant", "step_plant"]


@dataclass(frozen=True)
class FramePlant:
    """The continuous plant ``s' = A s + b_cmd c + b_ground xg'' + b_friction f``.

    ``C_fb`` maps the state to what the controller reads (the floors' displacements,
    then their analog velocities); ``C_acc`` to the floors' absolute accelerations;
    ``force_row`` to the force on the control floor; ``i_piston`` / ``i_piston_vel`` are
    the piston's displacement and velocity states.
    """

    A: np.ndarray
    b_cmd: np.ndarray
    b_ground: np.ndarray
    b_friction: np.ndarray
    C_fb: np.ndarray
    C_acc: np.ndarray
    force_row: np.ndarray
    n_floors: int
    i_piston: int
    i_piston_vel: int
    friction_N: float
    friction_velocity_m_s: float
    state_names: tuple[str, ...]

    @property
    def n_states(self) -> int:
        return int(self.A.shape[0])


def frame_plant(rig: FrameRig, *, locked: bool, with_velocity_chain: bool = True) -> FramePlant:
    """The rig's plant: ``locked`` with the servo valve shut (identification and
    uncontrolled runs), else with the inner displacement loop running."""
    n = rig.n_stories
    kh = rig.tendon_horizontal_stiffness_N_per_m
    c = rig.control_floor - 1
    blk = rig.servo.block(kh, locked=locked)
    a_f, b_f, c_f, d_f = rig.velocity_chain.state_space()
    nf = a_f.shape[0] if with_velocity_chain else 0
    o_servo, o_chain = 2 * n, 2 * n + 5
    ns = o_chain + n * nf
    Minv = np.diag(1.0 / np.asarray(rig.masses_kg))
    A = np.zeros((ns, ns))
    A[:n, n : 2 * n] = np.eye(n)
    A[n : 2 * n, :n] = -Minv @ rig.K
    A[n : 2 * n, n : 2 * n] = -Minv @ rig.C
    # the tendon force k_h (x_p - x_c) on the control floor
    A[n + c, c] -= kh * Minv[c, c]
    A[n + c, o_servo + 3] += kh * Minv[c, c]
    A[o_servo:o_chain, o_servo:o_chain] = blk.A
    A[o_servo:o_chain, c] += blk.b_floor
    b_cmd, b_ground, b_fric = np.zeros(ns), np.zeros(ns), np.zeros(ns)
    b_ground[n : 2 * n] = -1.0
    b_cmd[o_servo:o_chain] = blk.b_cmd
    b_ground[o_servo:o_chain] = blk.b_ground
    b_fric[o_servo:o_chain] = blk.b_friction
    C_fb = np.zeros((2 * n, ns))
    C_fb[:n, :n] = np.eye(n)
    names = [f"x{i + 1}" for i in range(n)] + [f"v{i + 1}" for i in range(n)]
    names += list(SERVO_STATES)
    for i in range(n):
        if not with_velocity_chain:
            C_fb[n + i, n + i] = 1.0
            continue
        sl = slice(o_chain + i * nf, o_chain + (i + 1) * nf)
        A[sl, sl] = a_f
        A[sl, i] = b_f
        C_fb[n + i, sl] = c_f
        C_fb[n + i, i] += d_f
        names += [f"vel_chain{i + 1}_{k}" for k in range(nf)]
    force_row = np.zeros(ns)
    force_row[o_servo:o_chain] = blk.force_row
    force_row[c] -= kh
    C_acc = A[n : 2 * n, :].copy()  # x'' + xg'': the table's acceleration cancels
    return FramePlant(
        A=A, b_cmd=b_cmd, b_ground=b_ground, b_friction=b_fric, C_fb=C_fb, C_acc=C_acc,
        force_row=force_row, n_floors=n, i_piston=o_servo + 3, i_piston_vel=o_servo + 4,
        friction_N=rig.servo.friction_N, friction_velocity_m_s=rig.servo.friction_velocity_m_s,
        state_names=tuple(names),
    )  # fmt: skip


@dataclass(frozen=True)
class SteppedPlant:
    """One sub-step ``h_sub`` of the plant's linear part, exact for inputs held over it:
    ``s+ = Phi s + g_cmd c + g_ground w + g_friction f``."""

    plant: FramePlant
    h_s: float
    substeps: int
    Phi: np.ndarray
    g_cmd: np.ndarray
    g_ground: np.ndarray
    g_friction: np.ndarray


def step_plant(plant: FramePlant, h_s: float, substeps: int) -> SteppedPlant:
    """Discretise ``plant`` for physics steps ``h_s`` of ``substeps`` sub-steps each."""
    held = np.column_stack([plant.b_cmd, plant.b_ground, plant.b_friction])
    d = discretise(plant.A, h_s / substeps, zoh=held)  # each input held over a sub-step
    return SteppedPlant(
        plant=plant, h_s=h_s, substeps=substeps, Phi=np.ascontiguousarray(d.transition),
        g_cmd=d.zoh_gain[:, 0].copy(), g_ground=d.zoh_gain[:, 1].copy(),
        g_friction=d.zoh_gain[:, 2].copy(),
    )  # fmt: skip


def advance(sp: SteppedPlant, state: np.ndarray, cmd: np.ndarray, ground: np.ndarray,
            k0: int, k1: int, states_out: np.ndarray, *,
            command_linear: bool = False) -> None:  # fmt: skip
    """Step physics steps ``k0 .. k1 - 1`` in place: ``state`` is the state at ``k0`` and
    is left at ``k1``; ``states_out[k]`` receives the state at ``k`` (``k0 < k <= k1``).
    ``cmd[k]`` is the servo's command over step ``k`` (held: a DAC's output), or with
    ``command_linear`` at grid instant ``k``, linear between instants as the table's
    acceleration (an analog signal, as the DAQ's emulation records it); ``ground[k]``
    the table's acceleration at grid instant ``k``."""
    p = sp.plant
    friction_N = p.friction_N if math.isfinite(p.friction_N) else 0.0
    _advance(sp.Phi, sp.g_cmd, sp.g_ground, sp.g_friction, state, cmd, ground, friction_N,
             p.friction_velocity_m_s, p.i_piston_vel, sp.substeps, k0, k1,
             states_out, command_linear)  # fmt: skip


@numba.njit(cache=True)
def _advance(Phi, g_cmd, g_ground, g_fric, s, cmd, w, f_c, v_s, i_v, substeps, k0, k1,
             out, cmd_linear):  # pragma: no cover - compiled  # fmt: skip
    ns = Phi.shape[0]
    snew = np.empty(ns)
    for k in range(k0, k1):
        for sub in range(substeps):
            frac = (sub + 0.5) / substeps
            c = cmd[k] + (cmd[k + 1] - cmd[k]) * frac if cmd_linear else cmd[k]
            wk = w[k] + (w[k + 1] - w[k]) * frac
            f = f_c * np.tanh(s[i_v] / v_s)
            for m in range(ns):
                acc = g_cmd[m] * c + g_ground[m] * wk + g_fric[m] * f
                for r in range(ns):
                    acc += Phi[m, r] * s[r]
                snew[m] = acc
            for m in range(ns):
                s[m] = snew[m]
        for m in range(ns):
            out[k + 1, m] = s[m]
