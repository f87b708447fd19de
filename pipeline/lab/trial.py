r"""Simulate one trial of the virtual lab and write it in the raw format.

:func:`simulate_trial` runs the physics of the idealised shear rig (``[rig] kind =
"shear"``, :class:`pipeline.lab.rig.TrueRig`) on the common grid
(:func:`pipeline.lab.sensors.physics_rate_for`) and passes every signal through its
sensor path (:mod:`pipeline.lab.sensors`); :func:`write_trial` writes the result with
:class:`pipeline.formats.raw.RawTrialWriter`. What both rigs share (the plan, the grid,
the table, the DAQ, the topics, the writer) is :mod:`pipeline.lab.recording`; the frame
rig's trials are :mod:`pipeline.lab.frame_trial`.

Three kinds of run (docs/virtual-lab.md, "Trials"): actuator locked (the structure as
tested, the tendons a passive brace), controlled (the tendon plant with the true
frame, ``k_h`` and actuator, the digital controller commanding
``x_cmd = x_1 + u / k_h,nominal`` through the analog velocity chain), and
``actuator_identification`` (the table still, the open-loop command entering the
tendon plant as its exogenous input, the "ground" slot of
:class:`~pipeline.physics.simulate.LoopPlant`). The structure sees the table model's
acceleration (first-order hold on the physics grid).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass

import numpy as np

from pipeline.lab.recording import (
    BLOCK_S,
    KIND_ACTUATOR_ID,
    LOCKED_KINDS,
    Grid,
    Motion,
    TopicRecord,
    TrialPlan,
    TrialRecording,
    check_pretension,
    compensate_drive,
    controller_adc,
    physical_signals,
    record_trial,
    started_at,
    table_drive,
    table_motion,
    trial_grid,
    write_trial,
)
from pipeline.lab.rig import TrueRig
from pipeline.lab.sensors import DeviceTiming, SensorSpec
from pipeline.physics.control import BRACE_CANCELLING
from pipeline.physics.simulate import (
    DigitalController,
    LoopPlant,
    LoopResult,
    direct_force_plant,
    simulate_loop,
    tendon_plant,
    with_analog_velocity,
)

__all__ = [
    "BLOCK_S",
    "KIND_ACTUATOR_ID",
    "TopicRecord",
    "TrialPlan",
    "TrialRecording",
    "compensate_drive",
    "simulate_trial",
    "started_at",
    "table_drive",
    "write_trial",
]

# ------------------------------------------------------------------------- plants


def _locked_plant(rig: TrueRig) -> LoopPlant:
    return direct_force_plant(rig.tested_model())


def _controlled_plant(rig: TrueRig, command_formulation: str = BRACE_CANCELLING) -> LoopPlant:
    return tendon_plant(
        rig.frame_model(),
        tendon_horizontal_stiffness_N_per_m=rig.tendon_horizontal_stiffness_N_per_m,
        command_stiffness_N_per_m=rig.nominal_tendon_horizontal_stiffness_N_per_m,
        actuator=rig.actuator,
        command_formulation=command_formulation,
    )


def _actuator_test_plant(rig: TrueRig) -> LoopPlant:
    """The tendon plant with the actuator command as the exogenous input."""
    tp = _controlled_plant(rig)
    return LoopPlant(
        A=tp.A, b_cmd=np.zeros_like(tp.b_cmd), e_ground=tp.b_cmd.copy(), C_fb=tp.C_fb,
        cmd_from_u=0.0, cmd_from_fb=np.zeros_like(tp.cmd_from_fb),
        force_from_state=tp.force_from_state, force_from_cmd=0.0, structure=tp.structure,
        state_names=tp.state_names,
    )  # fmt: skip


@dataclass(frozen=True)
class _Loop:
    """The closed (or open) loop as simulated: the plant with its analog velocity chain,
    the result, the controller's ADC noise and quantization steps, the open-loop
    actuator command (zero unless ``actuator_identification``) and the actuator's delay
    in grid steps; ``locked``: the actuator held at zero."""

    plant: LoopPlant
    result: LoopResult
    noise: np.ndarray
    quant: np.ndarray
    cmd_test: np.ndarray
    delay_steps: int
    locked: bool


def _loop_plant(rig: TrueRig, plan: TrialPlan, locked: bool) -> LoopPlant:
    """The trial kind's plant, reading its velocities through the rig's analog chain."""
    if plan.kind == KIND_ACTUATOR_ID:
        base_plant = _actuator_test_plant(rig)
    elif locked:
        base_plant = _locked_plant(rig)
    else:
        base_plant = _controlled_plant(rig, plan.command_formulation)
    vc = rig.velocity_chain
    return with_analog_velocity(
        base_plant, lowpass_hz=vc.lowpass_hz, lowpass_order=vc.lowpass_order,
        differentiator_hz=vc.differentiator_hz,
    )  # fmt: skip


def _exogenous_input(
    plan: TrialPlan, g: Grid, w_table: np.ndarray, delay_steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """The plant's exogenous input and the open-loop actuator command: the table's
    acceleration and zeros, or (``actuator_identification``) the command delayed by the
    actuator's pure delay and the command."""
    n_sim = g.n_sim
    cmd_test = np.zeros(n_sim + 1)
    if plan.kind != KIND_ACTUATOR_ID:
        return w_table, cmd_test
    assert plan.actuator_command_m is not None
    if abs(plan.command_dt_s - g.h_s) > 1e-12:
        raise ValueError(
            f"the actuator command must be on the physics grid ({g.h_s} s), got "
            f"command_dt_s={plan.command_dt_s}"
        )
    c = np.asarray(plan.actuator_command_m, float)
    m1 = min(n_sim + 1, g.k_start + c.size)
    cmd_test[g.k_start : m1] = c[: m1 - g.k_start]
    w = np.zeros(n_sim + 1)
    w[delay_steps:] = cmd_test[: n_sim + 1 - delay_steps]  # the actuator's pure delay
    return w, cmd_test


def _run_loop(
    rig: TrueRig, sensors: Mapping[str, SensorSpec], plan: TrialPlan, timing: DeviceTiming,
    g: Grid, w_table: np.ndarray, rng_ctrl: np.random.Generator,
) -> _Loop:  # fmt: skip
    """Simulate the loop on the grid (the digital controller at its rate and delay)."""
    n = rig.structure.n_stories
    locked = plan.kind in LOCKED_KINDS and plan.law.name == "none"
    plant = _loop_plant(rig, plan, locked)
    delay_steps = round(rig.actuator.delay_s / g.h_s)
    w, cmd_test = _exogenous_input(plan, g, w_table, delay_steps)
    controller = DigitalController(
        rate_hz=timing.controller_rate_hz,
        delay_samples=timing.controller_delay_samples,
        substeps=g.every_ctrl,
    )
    n_ctrl = g.n_sim // g.every_ctrl + 1
    control_floor = rig.structure.tendons.control_floor
    quant, noise = controller_adc(sensors, control_floor, n, n_ctrl, rng_ctrl)
    res = simulate_loop(
        plant, plan.law, w, controller,
        actuator_delay_s=0.0 if plan.kind == KIND_ACTUATOR_ID else rig.actuator.delay_s,
        noise=noise, quantization=quant,
    )  # fmt: skip
    return _Loop(plant=plant, result=res, noise=noise, quant=quant, cmd_test=cmd_test,
                 delay_steps=delay_steps, locked=locked)  # fmt: skip


def _motion(rig: TrueRig, plan: TrialPlan, g: Grid, loop: _Loop) -> Motion:
    """The structure's motion, force and actuator signals from the loop's states."""
    n = rig.structure.n_stories
    c_floor = rig.structure.tendons.control_floor - 1
    n_sim = g.n_sim
    res = loop.result
    s = res.states
    x = s[:, :n]
    v = s[:, n : 2 * n]
    v_analog = s @ loop.plant.C_fb[n:].T
    frame = rig.frame_model()
    kh = rig.tendon_horizontal_stiffness_N_per_m
    if loop.locked:
        force = -kh * x[:, c_floor]
        x_act = np.zeros(n_sim + 1)
        cmd_dac = np.zeros(n_sim + 1)
    else:
        force = res.force_N
        x_act = s[:, 2 * n]
        if plan.kind == KIND_ACTUATOR_ID:
            cmd_dac = loop.cmd_test
        else:
            # the DAC output is the applied command before the actuator's pure delay
            delay_steps = loop.delay_steps
            cmd_dac = np.empty(n_sim + 1)
            cmd_dac[: n_sim + 1 - delay_steps] = res.cmd_applied[delay_steps:]
            cmd_dac[n_sim + 1 - delay_steps :] = res.cmd_applied[-1]
    Minv = np.linalg.inv(frame.M)
    abs_acc = -(x @ (Minv @ frame.K).T) - v @ (Minv @ frame.C).T + np.outer(force, Minv @ frame.d)
    return Motion(x=x, v=v, v_analog=v_analog, force=force, x_act=x_act, cmd_dac=cmd_dac,
                   abs_acc=abs_acc)  # fmt: skip


def _feedback(g: Grid, loop: _Loop, m: int) -> np.ndarray:
    """The controller's first ``m`` readings (ADC noise and quantization included)."""
    s = loop.result.states
    y = s[: m * g.every_ctrl : g.every_ctrl] @ loop.plant.C_fb.T + loop.noise[:m]
    return loop.quant * np.round(y / loop.quant)


def simulate_trial(
    rig: TrueRig,
    sensors: Mapping[str, SensorSpec],
    plan: TrialPlan,
    *,
    seed: int | np.random.SeedSequence,
    timing: DeviceTiming | None = None,
    tendon_pretension_N: tuple[float, ...] = (4500.0, 4300.0),
    omit_channels: Collection[str] = (),
) -> TrialRecording:
    """Simulate one trial; return every topic as it would be written, and the truth.

    The phases: the grid and the devices' phases on it
    (:func:`~pipeline.lab.recording.trial_grid`), the table's motion
    (:func:`~pipeline.lab.recording.table_motion`), the loop (:func:`_run_loop`), the
    structure's motion (:func:`_motion`), then the topics - DAQ channels through their sensor
    paths, the controller's outputs, the table drive - and the truth on the DAQ
    instants. ``sensors``: the DAQ channels
    (:func:`pipeline.lab.sensors.default_sensor_specs`); ``plan``: kind, law, excitation
    and start time; ``seed`` seeds the device phases, the controller's ADC noise and the
    DAQ noise; ``tendon_pretension_N``: each tendon's static tension T_j0 (the load cells
    read it); ``omit_channels``: DAQ channels not recorded (the controller still reads its
    own analog chain).
    """
    timing = timing or DeviceTiming()
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    rng_time, rng_ctrl, rng_daq = (np.random.default_rng(s) for s in ss.spawn(3))
    check_pretension(tendon_pretension_N, rig.structure.tendons.n_tendons)
    g = trial_grid(plan, timing, rng_time)
    table = table_motion(rig.table, plan, timing, g)
    loop = _run_loop(rig, sensors, plan, timing, g, table.acc, rng_ctrl)
    motion = _motion(rig, plan, g, loop)
    physical = physical_signals(
        sensors, plan, table, motion, tendon_pretension_N, cos_theta=rig.structure.tendons.cos_theta
    )
    return record_trial(
        sensors, physical, plan, timing, g, table, motion, rng_daq=rng_daq,
        omit_channels=omit_channels, u_ctrl_N=loop.result.u_ctrl,
        feedback=lambda m: _feedback(g, loop, m), delay_steps=loop.delay_steps,
    )  # fmt: skip
