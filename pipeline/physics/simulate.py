r"""Closed-loop simulation of a structure under a digital controller.

The plant is a linear continuous system, augmented with whatever the loop contains
(the structure's state ``z = [x; x']``, a first-order actuator, analog filters):

.. math::

    \dot s = A s + b_c\, c(t) + e\, \ddot x_g(t), \qquad y = C_{fb}\, s

The controller samples ``y`` (plus optional measurement noise and quantization) at
``rate_hz``, evaluates its law ``u = f(y)``, saturates it at ``u_max``, forms the
actuator command ``c = c_u u + c_y \cdot y`` (``c = u`` for a force actuator;
``c = x_c + u / k_h`` for the tendon rig), and outputs it ``delay_samples`` controller
samples later through a zero-order hold; a pure actuator delay follows (rounded to the
simulation step). The plant is discretised exactly at the simulation step
``h = 1 / (rate_hz * substeps)`` (:func:`pipeline.physics.discretise.discretise`):
zero-order hold for the command (exact: it is piecewise constant), first-order hold
for the ground acceleration (exact for a record that is piecewise linear between its
samples, the usual assumption for strong-motion records).

The per-step loop is compiled with numba; it costs well under a microsecond a step for
the 3-story rig (``benchmarks/bench_simulate.py``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numba
import numpy as np
import scipy.signal as sig

from pipeline.data import SimulationResult
from pipeline.physics.actuator import ActuatorBlock, ActuatorDynamics
from pipeline.physics.control import (
    BRACE_CANCELLING,
    ControlLaw,
    KernelParams,
    NoControl,
    command_follows_floor,
)
from pipeline.physics.discretise import discretise
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.structure import StructuralModel

__all__ = [
    "ActuatorBlock",
    "ActuatorDynamics",
    "ChunkedLoop",
    "DigitalController",
    "LoopChunk",
    "LoopPlant",
    "LoopResult",
    "VelocityChain",
    "command_driven_plant",
    "command_from_rest",
    "direct_force_plant",
    "ground_on_grid",
    "held_control",
    "open_loop_command_on_grid",
    "physical_outputs",
    "simulate",
    "simulate_loop",
    "simulate_open_loop_command",
    "tendon_plant",
    "with_analog_velocity",
]


@dataclass(frozen=True)
class DigitalController:
    """Controller timing: sample rate, computation delay, plant steps per sample."""

    rate_hz: float = 500.0
    delay_samples: int = 1
    substeps: int = 1

    def __post_init__(self) -> None:
        if not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            raise ValueError(f"controller rate_hz must be > 0, got {self.rate_hz}")
        if self.delay_samples < 0:
            raise ValueError(f"controller delay_samples must be >= 0, got {self.delay_samples}")
        if self.substeps < 1:
            raise ValueError(f"controller substeps must be >= 1, got {self.substeps}")

    @property
    def sim_dt_s(self) -> float:
        return 1.0 / (self.rate_hz * self.substeps)


@dataclass(frozen=True)
class LoopPlant:
    """Augmented continuous plant of a closed loop (see the module docstring).

    ``structure`` is the model on which the applied control force ``F`` acts as an
    external force on the control floor (the frame, for the tendon rig); its first
    ``2n`` states are ``z``. ``F = force_from_state @ s + force_from_cmd * c``.
    """

    A: np.ndarray
    b_cmd: np.ndarray
    e_ground: np.ndarray
    C_fb: np.ndarray
    cmd_from_u: float
    cmd_from_fb: np.ndarray
    force_from_state: np.ndarray
    force_from_cmd: float
    structure: StructuralModel
    state_names: tuple[str, ...] = field(default=())

    @property
    def n_states(self) -> int:
        return int(self.A.shape[0])


def direct_force_plant(
    model: StructuralModel, actuator: ActuatorDynamics | None = None
) -> LoopPlant:
    """The law's force acts on the control floor, through the actuator's command path
    (:meth:`ActuatorDynamics.block`: the force follows the command as the piston
    would; no floor or ground coupling), or directly with ``bandwidth_hz=None``.

    Feedback is the ideal state ``z``.
    """
    actuator = actuator or ActuatorDynamics()
    ss = model.state_space()
    n2 = ss.n_states
    names = tuple(f"x{i + 1}" for i in range(model.n)) + tuple(f"v{i + 1}" for i in range(model.n))
    if actuator.bandwidth_hz is None:
        return LoopPlant(
            A=ss.A,
            b_cmd=ss.B * actuator.gain,
            e_ground=ss.E,
            C_fb=np.eye(n2),
            cmd_from_u=1.0,
            cmd_from_fb=np.zeros(n2),
            force_from_state=np.zeros(n2),
            force_from_cmd=actuator.gain,
            structure=model,
            state_names=names,
        )
    blk = actuator.block()
    na = blk.A.shape[0]
    A = np.zeros((n2 + na, n2 + na))
    A[:n2, :n2] = ss.A
    A[:n2, n2 + blk.stroke_state] = ss.B
    A[n2:, n2:] = blk.A
    f = np.zeros(n2 + na)
    f[n2 + blk.stroke_state] = 1.0
    return LoopPlant(
        A=A,
        b_cmd=np.concatenate([np.zeros(n2), blk.b_cmd]),
        e_ground=np.concatenate([ss.E, np.zeros(na)]),
        C_fb=np.eye(n2, n2 + na),
        cmd_from_u=1.0,
        cmd_from_fb=np.zeros(n2),
        force_from_state=f,
        force_from_cmd=0.0,
        structure=model,
        state_names=(*names, "force", *blk.state_names[1:]),
    )


def tendon_plant(
    frame: StructuralModel,
    *,
    tendon_horizontal_stiffness_N_per_m: float,
    command_stiffness_N_per_m: float,
    actuator: ActuatorDynamics,
    command_formulation: str = BRACE_CANCELLING,
) -> LoopPlant:
    """The tendon rig: force ``k_h (x_a - x_c)``, command ``x_cmd = x_c + u / k_cmd``
    (``command_formulation`` brace-cancelling) or ``x_cmd = u / k_cmd`` (the paper's:
    :data:`~pipeline.physics.control.PAPER_FORMULATION`).

    ``tendon_horizontal_stiffness_N_per_m`` is the (true or identified) ``k_h`` of the
    tendons; ``command_stiffness_N_per_m`` is the ``k_h`` the controller divides by (the
    nominal one from the ``rig`` record). The actuator displacement follows the
    command (and, through a series compliance, the floor) as
    :meth:`ActuatorDynamics.block` says (a ``bandwidth_hz`` is required here).
    """
    if actuator.bandwidth_hz is None:
        raise ValueError("tendon_plant needs an actuator bandwidth_hz (a lag state)")
    kh = float(tendon_horizontal_stiffness_N_per_m)
    if not kh > 0 or not command_stiffness_N_per_m > 0:
        raise ValueError("tendon stiffnesses must be > 0")
    blk = actuator.block()
    ss = frame.state_space()
    n, n2, na = frame.n, ss.n_states, blk.A.shape[0]
    c, xa = frame.control_floor - 1, n2 + blk.stroke_state
    A = np.zeros((n2 + na, n2 + na))
    A[:n2, :n2] = ss.A
    # F = kh (xa - xc) acts through B; the floor's displacement drives the actuator
    A[:n2, c] += -kh * ss.B
    A[:n2, xa] = kh * ss.B
    A[n2:, n2:] = blk.A
    A[n2:, c] += blk.b_floor
    f = np.zeros(n2 + na)
    f[xa] = kh
    f[c] = -kh
    cmd_fb = np.zeros(n2)
    cmd_fb[c] = command_follows_floor(command_formulation)
    names = tuple(f"x{i + 1}" for i in range(n)) + tuple(f"v{i + 1}" for i in range(n))
    return LoopPlant(
        A=A,
        b_cmd=np.concatenate([np.zeros(n2), blk.b_cmd]),
        e_ground=np.concatenate([ss.E, blk.b_ground]),
        C_fb=np.eye(n2, n2 + na),
        cmd_from_u=1.0 / float(command_stiffness_N_per_m),
        cmd_from_fb=cmd_fb,
        force_from_state=f,
        force_from_cmd=0.0,
        structure=frame,
        state_names=(*names, *blk.state_names),
    )


def analog_velocity_filter(
    lowpass_hz: float | None, lowpass_order: int, differentiator_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State space (a, b, c, d) of the lab's analog velocity chain from displacement.

    Butterworth low-pass (``lowpass_hz``, ``lowpass_order``; None for none) in series
    with a band-limited differentiator ``s / (1 + s / (2 pi differentiator_hz))``.
    """
    a, b, c, d = _analog_velocity_ss(lowpass_hz, lowpass_order, differentiator_hz)
    return a.copy(), b.copy(), c.copy(), d.copy()


@functools.lru_cache(maxsize=64)
def _analog_velocity_ss(
    lowpass_hz: float | None, lowpass_order: int, differentiator_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`analog_velocity_filter`'s matrices, made once per chain (a day's loops and
    model draws read the same few chains); read-only, the caller copies."""
    a, b, c, d = sig.tf2ss(*analog_velocity_tf(lowpass_hz, lowpass_order, differentiator_hz))
    out = (a, b.ravel(), c.ravel(), d.ravel())
    for x in out:
        x.setflags(write=False)
    return out


def analog_velocity_tf(
    lowpass_hz: float | None, lowpass_order: int, differentiator_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` in ``s`` of the lab's analog velocity chain from displacement (the
    one definition :func:`analog_velocity_filter` and
    :meth:`VelocityChain.frequency_response` use)."""
    wd = 2 * np.pi * differentiator_hz
    num, den = np.array([wd, 0.0]), np.array([1.0, wd])
    if lowpass_hz is not None:
        bl, al = sig.butter(lowpass_order, 2 * np.pi * lowpass_hz, analog=True)
        num, den = np.polymul(num, bl), np.polymul(den, al)
    return num, den


@dataclass(frozen=True)
class VelocityChain:
    """The lab's analog velocity chain: Butterworth low-pass, then a band-limited
    differentiator ``s / (1 + s / (2 pi differentiator_hz))`` (the parameters of
    :func:`with_analog_velocity`)."""

    lowpass_hz: float = 50.0
    lowpass_order: int = 2
    differentiator_hz: float = 100.0

    def frequency_response(self, f_hz: np.ndarray) -> np.ndarray:
        """The chain's response, displacement (m) to velocity (m/s), at ``f_hz`` (Hz):
        :func:`analog_velocity_tf`'s, evaluated from the Butterworth prototype's poles
        (``scipy.signal.buttap``, the poles ``butter`` scales; fast enough to fit)."""
        s = 2j * np.pi * np.asarray(f_hz, float)
        h = s / (1.0 + s / (2 * np.pi * self.differentiator_hz))
        _z, poles, _k = sig.buttap(int(self.lowpass_order))
        for p in poles:
            h = h / (1.0 - s / (2 * np.pi * self.lowpass_hz * p))
        return np.asarray(h)

    def phase_deg(self, f_hz: float) -> float:
        """The chain's phase (deg) at ``f_hz``: +90 (the derivative) minus its lag."""
        return float(np.degrees(np.angle(self.frequency_response(np.array([f_hz]))[0])))


def with_analog_velocity(
    plant: LoopPlant, *, lowpass_hz: float | None, lowpass_order: int, differentiator_hz: float
) -> LoopPlant:
    """Replace the plant's velocity feedback by the lab's analog differentiator chain.

    Each floor's relative displacement drives its own chain; the law then reads the
    displacement directly and the chain's output as the velocity.
    """
    a, b, c, d = analog_velocity_filter(lowpass_hz, lowpass_order, differentiator_hz)
    n = plant.structure.n
    nf = a.shape[0]
    ns = plant.n_states
    A = np.zeros((ns + n * nf, ns + n * nf))
    A[:ns, :ns] = plant.A
    C_fb = np.zeros((2 * n, ns + n * nf))
    C_fb[:n, :ns] = plant.C_fb[:n, :]
    names = list(plant.state_names)
    for i in range(n):
        sl = slice(ns + i * nf, ns + (i + 1) * nf)
        A[sl, sl] = a
        A[sl, i] = b  # driven by x_i (state i)
        C_fb[n + i, sl] = c
        C_fb[n + i, i] += d[0]
        names += [f"vel_filter{i + 1}_{k}" for k in range(nf)]
    pad = np.zeros(n * nf)
    return LoopPlant(
        A=A,
        b_cmd=np.append(plant.b_cmd, pad),
        e_ground=np.append(plant.e_ground, pad),
        C_fb=C_fb,
        cmd_from_u=plant.cmd_from_u,
        cmd_from_fb=plant.cmd_from_fb,
        force_from_state=np.append(plant.force_from_state, pad),
        force_from_cmd=plant.force_from_cmd,
        structure=plant.structure,
        state_names=tuple(names),
    )


@numba.njit(cache=True, fastmath=False)
def _loop_kernel(
    PhiT,
    Gc,
    Ew0,
    Ew1,
    C_fb,
    w,
    substeps,
    delay_ctrl,
    delay_sim,
    code,
    gain,
    u_max,
    alpha,
    coeffs,
    cmd_u,
    cmd_fb,
    noise,
    quant,
    s,
    cmd_hist,
    k_start,
    states_out,
    cmd_out,
    u_out,
):  # pragma: no cover - compiled
    # steps k_start .. k_stop = k_start + w.shape[0] - 1 of the run: ``w``, ``states_out``
    # and ``cmd_out`` hold those steps' rows; ``s`` (the state at k_start, left at
    # k_stop's) and ``cmd_hist`` carry over to the next range, which starts at k_stop
    # (its controller sample is then taken again, with the same result)
    ns = PhiT.shape[0]
    nfb = C_fb.shape[0]
    k_stop = k_start + w.shape[0] - 1
    snew = np.empty(ns)
    y = np.empty(nfb)
    ncoef = coeffs.shape[0]
    for m in range(ns):
        states_out[0, m] = s[m]
    for k in range(k_start, k_stop + 1):  # the last pass samples the controller, no step
        if k % substeps == 0:
            j = k // substeps
            for i in range(nfb):
                acc = 0.0
                for m in range(ns):
                    acc += C_fb[i, m] * s[m]
                acc += noise[j, i]
                q = quant[i]
                if q > 0.0:
                    acc = q * np.round(acc / q)
                y[i] = acc
            u = 0.0
            if code != 0:
                v = 0.0
                for i in range(nfb):
                    v += gain[i] * y[i]
                if code == 1:
                    u = -v
                elif code == 2:
                    if v > 0.0:
                        u = -u_max
                    elif v < 0.0:
                        u = u_max
                else:
                    a2 = alpha * alpha
                    yy = (v * v - a2) / a2
                    p = coeffs[ncoef - 1]
                    for c_i in range(ncoef - 2, -1, -1):
                        p = p * yy + coeffs[c_i]
                    u = -u_max * v / (alpha * p)
                if u > u_max:
                    u = u_max
                elif u < -u_max:
                    u = -u_max
            u_out[j] = u
            c = cmd_u * u
            for i in range(nfb):
                c += cmd_fb[i] * y[i]
            cmd_hist[j] = c
        kk = k - delay_sim
        c_app = 0.0
        if kk >= 0:
            j_app = kk // substeps - delay_ctrl
            if j_app >= 0:
                c_app = cmd_hist[j_app]
        cmd_out[k - k_start] = c_app
        if k == k_stop:
            break
        wk = w[k - k_start]
        wk1 = w[k - k_start + 1]
        # snew[m] = Gc[m] c + Ew0[m] w_k + Ew1[m] w_k+1 + Phi[m, 0] s[0] + ... + Phi[m, ns-1]
        # s[ns-1], added in that order for each m; the loop over m innermost (PhiT's rows
        # are Phi's columns, contiguous) so that the states are updated side by side, eight
        # of the r terms a pass over m (the last few one a pass), added in order
        for m in range(ns):
            snew[m] = Gc[m] * c_app + Ew0[m] * wk + Ew1[m] * wk1
        r = 0
        while r + 8 <= ns:
            s0, s1, s2, s3 = s[r], s[r + 1], s[r + 2], s[r + 3]
            s4, s5, s6, s7 = s[r + 4], s[r + 5], s[r + 6], s[r + 7]
            for m in range(ns):
                acc = snew[m]
                acc += PhiT[r, m] * s0
                acc += PhiT[r + 1, m] * s1
                acc += PhiT[r + 2, m] * s2
                acc += PhiT[r + 3, m] * s3
                acc += PhiT[r + 4, m] * s4
                acc += PhiT[r + 5, m] * s5
                acc += PhiT[r + 6, m] * s6
                acc += PhiT[r + 7, m] * s7
                snew[m] = acc
            r += 8
        while r < ns:
            sr = s[r]
            for m in range(ns):
                snew[m] += PhiT[r, m] * sr
            r += 1
        for m in range(ns):
            s[m] = snew[m]
            states_out[k + 1 - k_start, m] = s[m]


@dataclass(frozen=True)
class LoopResult:
    """Raw output of :func:`simulate_loop` on the simulation grid."""

    t_s: np.ndarray
    states: np.ndarray  # (N+1, n_states)
    cmd_applied: np.ndarray  # (N+1,), the actuator command acting from t_k
    u_ctrl: np.ndarray  # (n_ctrl,), the law's output at each controller sample
    t_ctrl_s: np.ndarray
    force_N: np.ndarray  # (N+1,), applied control force on the control floor


def simulate_loop(
    plant: LoopPlant,
    law: ControlLaw,
    ground_acc_m_s2: np.ndarray,
    controller: DigitalController,
    *,
    actuator_delay_s: float = 0.0,
    noise: np.ndarray | None = None,
    quantization: np.ndarray | None = None,
    s0: np.ndarray | None = None,
    t0_s: float = 0.0,
) -> LoopResult:
    """Run the closed loop on the simulation grid ``h = controller.sim_dt_s``.

    Parameters
    ----------
    ground_acc_m_s2
        Ground acceleration at the grid instants ``t0_s + k h``, ``k = 0..N``.
    noise
        Optional measurement noise added to the feedback at each controller sample,
        ``(n_ctrl, n_feedback)``.
    quantization
        Optional quantization step per feedback signal (0 for none).
    """
    w = np.ascontiguousarray(ground_acc_m_s2, dtype=float)
    if w.ndim != 1 or w.size < 2:
        raise ValueError("ground_acc_m_s2 must be a 1-D array with at least 2 samples")
    if not np.all(np.isfinite(w)):
        raise ValueError("ground_acc_m_s2 has non-finite samples")
    n_steps = w.size - 1
    k = _KernelArgs.make(plant, law, n_steps, controller, actuator_delay_s, noise, quantization)
    s_init = np.zeros(plant.n_states) if s0 is None else np.asarray(s0, float)
    states = np.empty((n_steps + 1, plant.n_states))
    cmd = np.empty(n_steps + 1)
    u_ctrl = np.zeros(k.n_ctrl)
    k.run(w, s_init.copy(), np.zeros(k.n_ctrl), 0, states, cmd, u_ctrl)
    force = states @ plant.force_from_state + plant.force_from_cmd * cmd
    t = t0_s + k.h * np.arange(n_steps + 1)
    t_ctrl = t0_s + (1.0 / controller.rate_hz) * np.arange(k.n_ctrl)
    return LoopResult(t, states, cmd, u_ctrl, t_ctrl, force)


@dataclass(frozen=True)
class _KernelArgs:
    """The arguments of :func:`_loop_kernel` that do not change along a run."""

    h: float
    n_ctrl: int
    head: tuple[object, ...]  # Phi transposed .. C_fb
    tail: tuple[object, ...]  # substeps .. quant

    @staticmethod
    def make(
        plant: LoopPlant,
        law: ControlLaw,
        n_steps: int,
        controller: DigitalController,
        actuator_delay_s: float,
        noise: np.ndarray | None,
        quantization: np.ndarray | None,
        zero_noise: np.ndarray | None = None,
    ) -> _KernelArgs:
        h = controller.sim_dt_s
        d = discretise(plant.A, h, zoh=plant.b_cmd, foh=plant.e_ground)
        Phi, Gc, Ew0, Ew1 = d.transition, d.zoh_gain, d.foh_gain_start, d.foh_gain_end
        n_ctrl = n_steps // controller.substeps + 1
        nfb = plant.C_fb.shape[0]
        kp: KernelParams = law.kernel_params(nfb)
        if noise is None:
            noise_arr = np.zeros((n_ctrl, nfb)) if zero_noise is None else zero_noise
        else:
            noise_arr = np.ascontiguousarray(noise, dtype=float)
            if noise_arr.shape[0] < n_ctrl or noise_arr.shape[1] != nfb:
                raise ValueError(f"noise must be ({n_ctrl}, {nfb}), got {noise_arr.shape}")
        quant = np.zeros(nfb) if quantization is None else np.asarray(quantization, float)
        delay_sim = round(actuator_delay_s / h)
        u_max = kp.u_max_N if math.isfinite(kp.u_max_N) else 1e300
        # the kernel reads the transition by columns: its transpose, C order
        PhiT = np.ascontiguousarray(Phi.T)
        head = (PhiT, Gc, Ew0, Ew1, np.ascontiguousarray(plant.C_fb, dtype=float))
        tail = (
            controller.substeps,
            controller.delay_samples,
            delay_sim,
            kp.code,
            np.ascontiguousarray(kp.gain, dtype=float),
            u_max,
            kp.alpha,
            np.ascontiguousarray(kp.coeffs, dtype=float),
            plant.cmd_from_u,
            np.ascontiguousarray(plant.cmd_from_fb, dtype=float),
            noise_arr,
            quant,
        )
        return _KernelArgs(h, n_ctrl, head, tail)

    def run(self, w: np.ndarray, *state_and_outputs: object) -> None:
        """Steps ``k_start .. k_start + w.size - 1`` (see :func:`_loop_kernel`)."""
        _loop_kernel(*self.head, w, *self.tail, *state_and_outputs)  # type: ignore[call-arg]


@dataclass(frozen=True)
class LoopChunk:
    """Steps ``k0 .. k0 + t_s.size - 1`` of a :class:`ChunkedLoop` (rows as in
    :class:`LoopResult`); the next chunk starts with this one's last step."""

    k0: int
    t_s: np.ndarray
    states: np.ndarray
    cmd_applied: np.ndarray
    force_N: np.ndarray


class ChunkedLoop:
    """:func:`simulate_loop` a chunk of steps at a time (memory: a long run's states are
    never all held). The chunks' rows are those of :func:`simulate_loop` bit for bit;
    ``u_ctrl`` and ``t_ctrl_s`` (as in :class:`LoopResult`) are complete once
    :meth:`chunks` is exhausted.

    ``ground(k0, k1)`` gives the ground acceleration at the grid instants
    ``t0_s + k h``, ``k = k0..k1`` (finite).
    """

    def __init__(
        self,
        plant: LoopPlant,
        law: ControlLaw,
        ground: Callable[[int, int], np.ndarray],
        n_steps: int,
        controller: DigitalController,
        *,
        actuator_delay_s: float = 0.0,
        t0_s: float = 0.0,
        chunk_steps: int = 1 << 16,
    ) -> None:
        if n_steps < 1:
            raise ValueError("a loop simulation needs at least 1 step")
        self.plant = plant
        self.ground = ground
        self.n_steps = n_steps
        self.t0_s = t0_s
        self.chunk_steps = max(1, chunk_steps)
        nfb = plant.C_fb.shape[0]
        # no measurement noise: one row of zeros for every controller sample
        zero = np.broadcast_to(np.zeros((1, nfb)), (n_steps // controller.substeps + 1, nfb))
        self._k = _KernelArgs.make(
            plant, law, n_steps, controller, actuator_delay_s, None, None, zero
        )
        self.h = self._k.h
        self.u_ctrl = np.zeros(self._k.n_ctrl)
        self.t_ctrl_s = t0_s + (1.0 / controller.rate_hz) * np.arange(self._k.n_ctrl)

    def t_grid(self, k0: int, k1: int) -> np.ndarray:
        """The grid instants of steps ``k0..k1`` (those of :class:`LoopResult`)."""
        return self.t0_s + self.h * np.arange(k0, k1 + 1)

    def bounds(self) -> Iterator[tuple[int, int]]:
        """``(k0, k1)`` of the chunks, in order (consecutive chunks share a step)."""
        for k0 in range(0, self.n_steps, self.chunk_steps):
            yield k0, min(self.n_steps, k0 + self.chunk_steps)

    def chunks(self) -> Iterator[LoopChunk]:
        """Run the loop, one chunk of steps after the other."""
        plant = self.plant
        s = np.zeros(plant.n_states)
        cmd_hist = np.zeros(self._k.n_ctrl)
        for k0, k1 in self.bounds():
            w = np.ascontiguousarray(self.ground(k0, k1), dtype=float)
            if w.shape != (k1 - k0 + 1,) or not np.all(np.isfinite(w)):
                raise ValueError("ground(k0, k1) must give k1 - k0 + 1 finite samples")
            states = np.empty((k1 - k0 + 1, plant.n_states))
            cmd = np.empty(k1 - k0 + 1)
            self._k.run(w, s, cmd_hist, k0, states, cmd, self.u_ctrl)
            force = states @ plant.force_from_state + plant.force_from_cmd * cmd
            yield LoopChunk(k0, self.t_grid(k0, k1), states, cmd, force)


def physical_outputs(
    plant: LoopPlant, states: np.ndarray, force_N: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rel_disp, rel_vel, abs_acc)`` (views where possible) of loop states and the
    applied force (rows of a :class:`LoopResult` or a :class:`LoopChunk`).

    ``abs_acc = z @ Cz.T + force_N[:, None] * Du[None, :]``, its force term added a
    floor at a time (the same products and sums, several times faster than the
    broadcast over rows of three)."""
    model = plant.structure
    n = model.n
    z = states[:, : 2 * n]
    Cz, Du, _ = model.output_map("abs_acc")
    abs_acc = z @ Cz.T
    force = np.asarray(force_N)
    for i in range(abs_acc.shape[1]):
        abs_acc[:, i] += force * Du[i]
    return z[:, :n], z[:, n:], abs_acc


def held_control(
    t_s: np.ndarray, t_first_s: float, u_ctrl: np.ndarray, t_ctrl_s: np.ndarray
) -> np.ndarray:
    """The law's output held between its samples, at the instants ``t_s`` of a run
    starting at ``t_first_s``."""
    if u_ctrl.size > 1:
        dt = t_ctrl_s[1] - t_ctrl_s[0]
        i = np.floor((t_s - t_first_s) / dt + 1e-9).astype(int)
        return u_ctrl[np.minimum(i, u_ctrl.size - 1)]
    return np.full(t_s.size, u_ctrl[0] if u_ctrl.size else 0.0)


def ground_on_grid(
    ground: GroundMotion, dt_s: float, duration_s: float | None = None, method: str = "linear"
) -> np.ndarray:
    """A record's acceleration on a uniform grid of step ``dt_s`` from t = 0.

    ``method="linear"`` treats the record as piecewise linear between its samples
    (exact for the FOH discretization); ``"bandlimited"`` resamples with a polyphase
    anti-aliasing filter. Zero beyond the record's end.
    """
    dur = ground.duration_s if duration_s is None else duration_s
    n = round(dur / dt_s)
    t = dt_s * np.arange(n + 1)
    if method == "linear":
        return np.interp(t, ground.t_s, ground.acc_m_s2, left=0.0, right=0.0)
    if method == "bandlimited":
        g = ground.resampled(1.0 / dt_s)
        return np.interp(t, g.t_s, g.acc_m_s2, left=0.0, right=0.0)
    raise ValueError(f"unknown resampling method {method!r}: expected linear or bandlimited")


def result_from_loop(
    plant: LoopPlant, res: LoopResult, *, stem: str = "", feedback: str = "ideal"
) -> SimulationResult:
    """Physical outputs (relative displacement, velocity, absolute acceleration,
    applied force) of a loop simulation."""
    rel_disp, rel_vel, abs_acc = physical_outputs(plant, res.states, res.force_N)
    return SimulationResult(
        t_s=res.t_s,
        rel_disp_m=rel_disp.copy(),
        rel_vel_m_s=rel_vel.copy(),
        abs_acc_m_s2=abs_acc,
        control_force_N=res.force_N,
        force_cmd_N=held_control(res.t_s, res.t_s[0], res.u_ctrl, res.t_ctrl_s),
        stem=stem,
        feedback=feedback,
    )


def simulate(
    model: StructuralModel,
    law: ControlLaw,
    ground: GroundMotion,
    *,
    controller: DigitalController | None = None,
    actuator: ActuatorDynamics | None = None,
    duration_s: float | None = None,
    resample: str = "linear",
) -> SimulationResult:
    """Simulate ``model`` under ``law`` driven by ``ground`` (force actuator, ideal
    state feedback). The convenience entry point for design and studies."""
    controller = controller or DigitalController()
    actuator = actuator or ActuatorDynamics()
    plant = direct_force_plant(model, actuator)
    w = ground_on_grid(ground, controller.sim_dt_s, duration_s, resample)
    res = simulate_loop(plant, law, w, controller, actuator_delay_s=actuator.delay_s)
    return result_from_loop(plant, res)


def command_driven_plant(plant: LoopPlant) -> LoopPlant:
    """The loop opened: the actuator follows an external command, no law, no feedback.

    The plant's external input (``e_ground``, the ground acceleration in a closed loop)
    becomes the actuator command (``b_cmd``), and nothing of the feedback enters the
    command. The base stands still, so the absolute accelerations are the relative ones.
    """
    return dataclasses.replace(
        plant, e_ground=plant.b_cmd.copy(), cmd_from_fb=np.zeros_like(plant.cmd_from_fb)
    )


def open_loop_command_on_grid(
    t_s: np.ndarray, command: np.ndarray, t_grid: np.ndarray, delay_s: float
) -> np.ndarray:
    """A recorded actuator command on the simulation grid, as the actuator sees it.

    The command is taken relative to its median before the start (``t_s < 0``, where
    the actuator is at rest) and delayed by the actuator's pure delay ``delay_s``;
    zero outside the record.
    """
    command = command_from_rest(t_s, command)
    return np.interp(t_grid - delay_s, t_s, command, left=0.0, right=0.0)


def command_from_rest(t_s: np.ndarray, command: np.ndarray) -> np.ndarray:
    """A recorded actuator command relative to its median before the start (``t_s <
    0``, where the actuator is at rest); unchanged without such samples."""
    quiet = t_s < 0
    if quiet.any():
        command = command - float(np.median(command[quiet]))
    return command


def simulate_open_loop_command(
    plant: LoopPlant,
    t_s: np.ndarray,
    command: np.ndarray,
    t_grid: np.ndarray,
    controller: DigitalController,
    delay_s: float,
    *,
    stem: str = "",
) -> SimulationResult:
    """An open-loop actuator run: the recorded ``command`` (at ``t_s``) drives the
    actuator of ``plant`` (:func:`command_driven_plant`), delayed by ``delay_s``
    (:func:`open_loop_command_on_grid`), on the grid ``t_grid``."""
    w = open_loop_command_on_grid(t_s, command, t_grid, delay_s)
    driven = command_driven_plant(plant)
    res = simulate_loop(driven, NoControl(), w, controller, t0_s=float(t_grid[0]))
    return result_from_loop(driven, res, stem=stem, feedback="ideal")
