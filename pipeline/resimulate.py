"""Re-simulation of a trial with the identified model and the trial's own control law.

For every trial:

* the model is the identified one (:class:`pipeline.data.IdentifiedModel`): frame
  stiffnesses, damping matrix, the tendons' horizontal stiffness, the actuator path
  (gain, first-order bandwidth, pure delay);
* the law is rebuilt from the trial's ``controller`` metadata (gain, switching row,
  order, alpha, force limit) - not re-designed - and runs at the recorded controller
  rate with the recorded computation delay;
* the input is the trial's *measured* table acceleration (the reconstructed base
  acceleration, anti-alias lag compensated), not the drive signal;
* the actuator-identification run (table still, actuator following its open-loop
  test command) is driven by the recorded ``actuator_cmd`` (anti-alias lag
  compensated) through the identified actuator path, the tendons pulling on the
  structure; its table motion (standing still) is not simulated;
* controlled trials use the tendon loop (``x_cmd = x_c + u / k_h,nominal``, force
  ``k_h (x_a - x_c)``); uncontrolled and identification trials the structure as
  tested with the actuator locked (the load cells then read the passive tendon force
  ``-k_h x_c``);
* feedback (``ResimulateConfig.feedback``): ``"ideal"`` - the law reads the model's
  exact relative displacements and velocities; ``"sensor_model"`` - it reads the
  displacements and the output of a model of the lab's analog low-pass +
  differentiator chain, as the lab's controller does.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from pipeline.config import ResimulateConfig
from pipeline.data import IdentifiedModel, Kinematics, ProcessingStep, SimulationResult, Trial
from pipeline.formats.outputs import simulation_frame
from pipeline.physics.control import NoControl, law_from_metadata
from pipeline.physics.models import frame_model, tested_model
from pipeline.physics.simulate import (
    ActuatorDynamics,
    DigitalController,
    direct_force_plant,
    result_from_loop,
    simulate_loop,
    tendon_plant,
    with_analog_velocity,
)

log = logging.getLogger(__name__)

__all__ = ["ResimulateConfig", "frame_model", "resimulate", "simulation_frame", "tested_model"]


_CHAIN_DEFAULTS = {"chain_lowpass_hz": 50.0, "chain_lowpass_order": 2, "differentiator_hz": 100.0}


def _chain_params(trial: Trial, cfg: ResimulateConfig) -> dict[str, float]:
    extra: dict[str, str] = {}
    ch = trial.channels.get("/daq/floor1_vel")
    if ch is not None:
        extra = dict(ch.info.extra)
    out = {}
    for key, cfg_val in (
        ("chain_lowpass_hz", cfg.velocity_chain_lowpass_hz),
        ("chain_lowpass_order", cfg.velocity_chain_lowpass_order),
        ("differentiator_hz", cfg.velocity_differentiator_hz),
    ):
        if cfg_val is not None:
            out[key] = float(cfg_val)
        elif key in extra:
            out[key] = float(extra[key])
        else:
            out[key] = _CHAIN_DEFAULTS[key]
    return out


def _fill_gaps(x: np.ndarray) -> tuple[np.ndarray, int]:
    bad = ~np.isfinite(x)
    if not bad.any():
        return x, 0
    idx = np.arange(x.size)
    good = ~bad
    if not good.any():
        raise ValueError("the measured table acceleration has no finite samples")
    return np.interp(idx, idx[good], x[good]), int(bad.sum())


def resimulate(
    trial: Trial,
    kin: Kinematics,
    model: IdentifiedModel,
    config: ResimulateConfig | None = None,
) -> SimulationResult:
    """Re-simulate one trial (see the module docstring); output on the trial's DAQ
    instants from t = 0."""
    cfg = config or ResimulateConfig()
    steps: list[ProcessingStep] = []
    t = kin.t_s
    keep = t >= -1e-12
    t_out = t[keep]
    if t_out.size < 2:
        raise ValueError(f"{trial.stem}: no data after the start event to re-simulate")
    acc, n_filled = _fill_gaps(np.asarray(kin.base_acc_m_s2, float)[keep])
    if n_filled:
        steps.append(
            ProcessingStep("fill_base_acc_gaps", {"samples": n_filled, "method": "linear"})
        )
    daq_rate = 1.0 / float(np.median(np.diff(t_out)))
    ctrl_meta = trial.controller
    law_name = trial.meta.control_law
    controlled = law_name != "none" and ctrl_meta is not None
    rate = ctrl_meta.sample_rate_hz if ctrl_meta is not None else 500.0
    delay = ctrl_meta.delay_samples if ctrl_meta is not None else 1
    substeps = max(cfg.min_substeps, math.ceil(daq_rate / rate - 1e-9))
    controller = DigitalController(rate_hz=rate, delay_samples=delay, substeps=substeps)
    h = controller.sim_dt_s
    n_steps = int(np.floor((t_out[-1] - t_out[0]) / h + 1e-9))
    t_grid = t_out[0] + h * np.arange(n_steps + 1)
    w = np.interp(t_grid, t_out, acc)
    act = model.actuator
    actuator = ActuatorDynamics(bandwidth_hz=act.bandwidth_hz, delay_s=act.delay_s, gain=act.gain)
    kh = model.tendon_horizontal_stiffness_N_per_m
    feedback = "ideal"
    if trial.meta.kind == "actuator_identification":
        sim, force, feedback = _actuator_run(trial, model, t_grid, controller, actuator, steps)
    elif controlled:
        assert ctrl_meta is not None
        law = law_from_metadata(
            ctrl_meta.law,
            u_max_N=ctrl_meta.u_max_N,
            gain_K=ctrl_meta.gain_K,
            switching_row=ctrl_meta.switching_row,
            order=ctrl_meta.order,
            alpha=ctrl_meta.alpha,
            y3_coefficient=float(ctrl_meta.extra.get("y3_coefficient", 1.0 / 16.0)),
        )
        plant = tendon_plant(
            frame_model(model),
            tendon_horizontal_stiffness_N_per_m=kh,
            command_stiffness_N_per_m=trial.rig.tendon_horizontal_stiffness_N_per_m,
            actuator=actuator,
        )
        if cfg.feedback == "sensor_model":
            chain = _chain_params(trial, cfg)
            plant = with_analog_velocity(
                plant,
                lowpass_hz=chain["chain_lowpass_hz"],
                lowpass_order=int(chain["chain_lowpass_order"]),
                differentiator_hz=chain["differentiator_hz"],
            )
            feedback = "sensor_model"
            steps.append(ProcessingStep("sensor_model_feedback", chain))
        res = simulate_loop(
            plant, law, w, controller, actuator_delay_s=actuator.delay_s, t0_s=float(t_grid[0])
        )
        sim = result_from_loop(plant, res, stem=trial.stem, feedback=feedback)
        force = sim.control_force_N
    else:
        law = NoControl()
        plant = direct_force_plant(tested_model(model))
        res = simulate_loop(plant, law, w, controller, t0_s=float(t_grid[0]))
        sim = result_from_loop(plant, res, stem=trial.stem, feedback="ideal")
        c = model.control_floor - 1
        force = -kh * sim.rel_disp_m[:, c]  # passive tendon force, as the load cells read it

    def on_out(x: np.ndarray) -> np.ndarray:
        if x.ndim == 1:
            return np.interp(t_out, sim.t_s, x)
        return np.column_stack([np.interp(t_out, sim.t_s, x[:, i]) for i in range(x.shape[1])])

    steps.append(
        ProcessingStep(
            "resimulate",
            {
                "law": law_name,
                "controller_rate_hz": rate,
                "delay_samples": delay,
                "substeps": substeps,
                "feedback": feedback,
                "input": "measured base acceleration",
                "actuator": {
                    "bandwidth_hz": act.bandwidth_hz,
                    "delay_s": act.delay_s,
                    "gain": act.gain,
                },
            },
        )
    )
    return SimulationResult(
        t_s=t_out,
        rel_disp_m=on_out(sim.rel_disp_m),
        rel_vel_m_s=on_out(sim.rel_vel_m_s),
        abs_acc_m_s2=on_out(sim.abs_acc_m_s2),
        control_force_N=on_out(force),
        force_cmd_N=on_out(sim.force_cmd_N) if sim.force_cmd_N is not None else None,
        stem=trial.stem,
        feedback=feedback,
        steps=tuple(steps),
    )


def _actuator_run(
    trial: Trial,
    model: IdentifiedModel,
    t_grid: np.ndarray,
    controller: DigitalController,
    actuator: ActuatorDynamics,
    steps: list[ProcessingStep],
) -> tuple[SimulationResult, np.ndarray, str]:
    """The open-loop actuator run: the recorded command drives the actuator lag state
    (fed through the plant's external input), delayed by the identified delay."""
    import dataclasses

    from pipeline.reconstruct import compensate_anti_alias

    if "actuator_cmd" not in trial.daq:
        raise ValueError(f"{trial.stem}: actuator identification run without actuator_cmd")
    cmd = np.asarray(trial.daq["actuator_cmd"], float)
    info = trial.info("actuator_cmd")
    fs = trial.daq_rate_hz
    cmd_filled, _ = _fill_gaps(cmd)
    if info.lowpass_hz and info.lowpass_order:
        cmd_filled = compensate_anti_alias(cmd_filled, fs, info.lowpass_hz, info.lowpass_order)
    quiet = trial.t_s < 0
    if quiet.any():
        cmd_filled = cmd_filled - float(np.median(cmd_filled[quiet]))
    w = np.interp(t_grid - actuator.delay_s, trial.t_s, cmd_filled, left=0.0, right=0.0)
    plant = tendon_plant(
        frame_model(model),
        tendon_horizontal_stiffness_N_per_m=model.tendon_horizontal_stiffness_N_per_m,
        command_stiffness_N_per_m=trial.rig.tendon_horizontal_stiffness_N_per_m,
        actuator=actuator,
    )
    plant = dataclasses.replace(
        plant, e_ground=plant.b_cmd.copy(), cmd_from_fb=np.zeros_like(plant.cmd_from_fb)
    )
    res = simulate_loop(plant, NoControl(), w, controller, t0_s=float(t_grid[0]))
    sim = result_from_loop(plant, res, stem=trial.stem, feedback="ideal")
    # the plant's "ground" input here is the command: absolute = relative acceleration
    steps.append(
        ProcessingStep(
            "actuator_run_input",
            {
                "input": "recorded actuator_cmd, anti-alias compensated, delayed "
                f"{actuator.delay_s:.4f} s",
                "table": "standing still (not simulated)",
            },
        )
    )
    return sim, sim.control_force_N, "open_loop_command"
