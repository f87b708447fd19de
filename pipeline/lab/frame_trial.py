r"""One trial on the frame rig (``[rig] kind = "frame"``), written independently of the
pipeline's simulation code (it imports nothing of ``pipeline.physics.simulate``,
``models``, ``structure``, ``loop`` nor ``pipeline.identify``).

:func:`simulate_frame_trial` is :func:`pipeline.lab.trial.simulate_trial`'s counterpart:
the same plan, grid, table, sensors, DAQ, topics, truth and writer
(:mod:`pipeline.lab.recording`); the plant is :mod:`pipeline.lab.frame_plant`:

* actuator locked (``identification``, uncontrolled ``earthquake``): the servo valve
  shut, the piston held by the trapped oil (the structure feels the tendons in series
  with the oil column; the piston's small motion is on ``actuator_disp``);
* controlled ``earthquake``: the digital controller (the lab's firmware: its rate, its
  sample of delay, zero-order hold, the law of :mod:`pipeline.physics.control` evaluated
  by the law's own :meth:`~pipeline.physics.control.ControlLaw.force`) reads the
  floor-minus-base displacements and the analog velocities with ADC noise and
  quantization, and commands ``x_cmd = x_c,measured + u / k_h,nominal`` (the
  brace-cancelling formulation) or ``x_cmd = u / k_h,nominal`` (the paper's: the plan's
  ``command_formulation``); the servo follows it after its command delay;
* ``actuator_identification``: the table still, the servo driven open loop by the
  test command (after its command delay; linear between the grid's instants, the
  signal the DAQ records as ``actuator_cmd``).

The accelerometers (``base_acc``, ``floor<i>_acc``) carry 1/f noise (:func:`pink_noise`)
beside the white noise of their sensor spec.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass

import numpy as np

from pipeline.lab.frame_plant import FramePlant, advance, frame_plant, step_plant
from pipeline.lab.frame_rig import FrameRig
from pipeline.lab.recording import (
    KIND_ACTUATOR_ID,
    LOCKED_KINDS,
    Grid,
    Motion,
    TrialPlan,
    TrialRecording,
    base_acc,
    check_pretension,
    controller_adc,
    physical_signals,
    record_trial,
    table_motion,
    trial_grid,
)
from pipeline.lab.sensors import DeviceTiming, SensorSpec
from pipeline.physics.control import command_follows_floor

__all__ = ["pink_noise", "simulate_frame_trial"]


def pink_noise(
    n: int, rate_hz: float, level_per_sqrt_hz: float, rng: np.random.Generator, *,
    f_min_hz: float = 0.01,
) -> np.ndarray:  # fmt: skip
    """``n`` samples at ``rate_hz`` of Gaussian 1/f noise: one-sided power spectral
    density ``level^2 / f`` (units^2/Hz) from ``f_min_hz`` up, ``level^2 / f_min_hz``
    below it, zero mean (white noise shaped in the frequency domain)."""
    if n < 2:
        return np.zeros(n)
    f = np.fft.rfftfreq(n, 1.0 / rate_hz)
    psd = level_per_sqrt_hz**2 / np.maximum(f, f_min_hz)
    psd[0] = 0.0
    # unit white noise has a one-sided PSD of 2 / rate_hz
    spectrum = np.fft.rfft(rng.standard_normal(n)) * np.sqrt(psd * rate_hz / 2.0)
    return np.fft.irfft(spectrum, n)


@dataclass(frozen=True)
class _Run:
    """The plant's states on the grid, the DAC's output, the law's outputs and the
    controller's readings (one row a sample), the command delay in grid steps."""

    plant: FramePlant
    states: np.ndarray
    cmd_dac: np.ndarray
    u_ctrl: np.ndarray
    feedback: np.ndarray
    delay_steps: int


def _delayed(cmd: np.ndarray, steps: int, lo: int, hi: int, out: np.ndarray) -> None:
    """``out[k] = cmd[k - steps]`` for ``lo <= k < hi`` (zero before the start)."""
    src = np.arange(lo, hi) - steps
    out[lo:hi] = np.where(src >= 0, cmd[np.maximum(src, 0)], 0.0)


def _run(
    rig: FrameRig, sensors: Mapping[str, SensorSpec], plan: TrialPlan, timing: DeviceTiming,
    g: Grid, ground: np.ndarray, rng_ctrl: np.random.Generator,
) -> _Run:  # fmt: skip
    """Step the plant over the trial, the controller in the loop when there is a law."""
    n = rig.n_stories
    locked = plan.kind in LOCKED_KINDS and plan.law.name == "none"
    plant = frame_plant(rig, locked=locked)
    sp = step_plant(plant, g.h_s, rig.substeps)
    delay = round(rig.servo.command_delay_s / g.h_s)
    n_sim, every = g.n_sim, g.every_ctrl
    n_ctrl = n_sim // every + 1
    quant, noise = controller_adc(sensors, rig.control_floor, n, n_ctrl, rng_ctrl)
    states = np.zeros((n_sim + 1, plant.n_states))
    s = np.zeros(plant.n_states)
    cmd_dac, servo_cmd = np.zeros(n_sim + 1), np.zeros(n_sim + 1)
    u_ctrl, feedback = np.zeros(n_ctrl), np.zeros((n_ctrl, 2 * n))
    if plan.law.name == "none":
        if plan.kind == KIND_ACTUATOR_ID:
            assert plan.actuator_command_m is not None
            c = np.asarray(plan.actuator_command_m, float)
            m1 = min(n_sim + 1, g.k_start + c.size)
            cmd_dac[g.k_start : m1] = c[: m1 - g.k_start]
            _delayed(cmd_dac, delay, 0, n_sim + 1, servo_cmd)
        # the open-loop test command is an analog signal, linear between the grid's
        # instants (as the DAQ records it, and as the shear rig applies it); a held
        # command here would reach the servo half a physics step (0.125 ms) later
        # than the recorded one
        advance(sp, s, servo_cmd, ground, 0, n_sim, states, command_linear=True)
        return _Run(plant, states, cmd_dac, u_ctrl, feedback, delay)
    cf = rig.control_floor - 1
    k_cmd = rig.nominal_tendon_horizontal_stiffness_N_per_m
    follows_floor = command_follows_floor(plan.command_formulation)
    cmd_hist = np.zeros(n_ctrl)
    d = timing.controller_delay_samples
    for j in range(n_ctrl):
        k = j * every
        y = quant * np.round((plant.C_fb @ s + noise[j]) / quant)
        u = float(plan.law.force(y))
        feedback[j], u_ctrl[j] = y, u
        cmd_hist[j] = follows_floor * y[cf] + u / k_cmd
        k_end = min(k + every, n_sim + 1)
        cmd_dac[k:k_end] = cmd_hist[j - d] if j >= d else 0.0
        _delayed(cmd_dac, delay, k, k_end, servo_cmd)
        if k < n_sim:
            advance(sp, s, servo_cmd, ground, k, min(k + every, n_sim), states)
    return _Run(plant, states, cmd_dac, u_ctrl, feedback, delay)


def _motion(run: _Run) -> Motion:
    p, s = run.plant, run.states
    n = p.n_floors
    return Motion(
        x=s[:, :n], v=s[:, n : 2 * n], v_analog=s @ p.C_fb[n:].T, force=s @ p.force_row,
        x_act=s[:, p.i_piston].copy(), cmd_dac=run.cmd_dac, abs_acc=s @ p.C_acc.T,
    )  # fmt: skip


def simulate_frame_trial(
    rig: FrameRig,
    sensors: Mapping[str, SensorSpec],
    plan: TrialPlan,
    *,
    seed: int | np.random.SeedSequence,
    timing: DeviceTiming | None = None,
    tendon_pretension_N: tuple[float, ...] = (4500.0, 4300.0),
    omit_channels: Collection[str] = (),
) -> TrialRecording:
    """Simulate one trial on the frame rig (arguments as
    :func:`pipeline.lab.trial.simulate_trial`); return every topic and the truth."""
    timing = timing or DeviceTiming()
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    rng_time, rng_ctrl, rng_daq, rng_pink = (np.random.default_rng(s) for s in ss.spawn(4))
    check_pretension(tendon_pretension_N, rig.n_tendons)
    g = trial_grid(plan, timing, rng_time)
    table = table_motion(rig.table, plan, timing, g)
    run = _run(rig, sensors, plan, timing, g, base_acc(plan, table), rng_ctrl)
    motion = _motion(run)
    physical = physical_signals(sensors, plan, table, motion, tendon_pretension_N,
                                cos_theta=rig.cos_theta)  # fmt: skip
    for name, level in rig.pink_level_g_per_sqrt_hz:
        physical[name] = physical[name] + pink_noise(
            physical[name].size, 1.0 / g.h_s, level, rng_pink, f_min_hz=rig.pink_f_min_hz
        )
    return record_trial(
        sensors, physical, plan, timing, g, table, motion, rng_daq=rng_daq,
        omit_channels=omit_channels, u_ctrl_N=run.u_ctrl,
        feedback=lambda m: run.feedback[:m], delay_steps=run.delay_steps,
    )  # fmt: skip
