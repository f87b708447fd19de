"""Re-simulation of a trial with the identified model and the trial's own control law.

For every trial:

* the model is the identified one (:class:`pipeline.data.IdentifiedModel`): frame
  stiffnesses, damping matrix, the tendons' horizontal stiffness, the actuator path
  (gain, first-order bandwidth, pure delay);
* the law is rebuilt from the trial's ``controller`` metadata (gain, switching row,
  order, alpha, force limit) - not re-designed, :mod:`pipeline.physics.recorded_controller`,
  as loop health rebuilds it - and runs at the recorded controller
  rate with the recorded computation delay;
* the input is the trial's *measured* table acceleration (the reconstructed base
  acceleration, anti-alias lag compensated), not the drive signal;
* the actuator-identification run (table still, actuator following its open-loop
  test command) is driven by the recorded ``actuator_cmd`` (anti-alias lag
  compensated as reconstruction compensates its channels: the same function and
  config, :func:`pipeline.reconstruct.channels.anti_alias_compensated`) through the
  identified actuator path, the tendons pulling on the structure; its table motion
  (standing still) is not simulated;
* controlled trials use the tendon loop (``x_cmd = x_c + u / k_h,nominal``, force
  ``k_h (x_a - x_c)``); uncontrolled and identification trials the structure as
  tested with the actuator locked (the load cells then read the passive tendon force
  ``-k_h x_c``); where the trial's kinematics carry the piston's force (the paper's
  command formulation, :func:`pipeline.physics.recorded_controller.shows_piston_force`)
  the simulation gives its own, ``k_h x_a`` = its tendon force plus ``k_h x_c``
  (:attr:`SimulationResult.piston_force_N`);
* feedback (``ResimulateConfig.feedback``): ``"ideal"`` - the law reads the model's
  exact relative displacements and velocities; ``"sensor_model"`` - it reads the
  displacements and the output of a model of the lab's analog low-pass +
  differentiator chain, as the lab's controller does.

The loops are built by :mod:`pipeline.physics.models` (``identified_tendon_plant``,
``identified_tested_plant``) and the open-loop actuator run is that of
:func:`pipeline.physics.simulate.simulate_open_loop_command`; this module prepares the
measured inputs, sets the loop timing, runs the trial's case and records the steps.
The loop runs a chunk of steps at a time (:class:`~pipeline.physics.simulate.ChunkedLoop`),
each chunk interpolated onto the output instants it spans: the states and outputs on
the simulation grid are never all held (:mod:`pipeline.memory`), and the numbers are
those of the whole run interpolated at once.

Every re-simulation is then checked against its experiment (:func:`resim_flags`): a
peak differing by more than :data:`MAX_PEAK_DIFF_PCT`, or a displacement history
with ``J_rms`` above :data:`MAX_J_RMS_DISP`, is a ``resim_error`` flag on
:attr:`SimulationResult.flags` (docs/outputs.md, "Quality flags").
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.config import ReconstructConfig, ResimulateConfig
from pipeline.data import (
    SAMPLE_DTYPE,
    FlagKind,
    IdentifiedModel,
    Kinematics,
    ModelDrawPeaks,
    ProcessingStep,
    QualityFlag,
    SimulationResult,
    Trial,
    shown_control_force_N,
)
from pipeline.identify.model_draws import draw_models
from pipeline.memory import finite_pair
from pipeline.physics.control import ControlLaw, NoControl
from pipeline.physics.models import (
    identified_actuator,
    identified_tendon_plant,
    identified_tested_plant,
)
from pipeline.physics.recorded_controller import command_formulation, trial_law, velocity_chain
from pipeline.physics.simulate import (
    ChunkedLoop,
    DigitalController,
    LoopPlant,
    command_driven_plant,
    command_from_rest,
    held_control,
    physical_outputs,
    with_analog_velocity,
)
from pipeline.reconstruct.channels import PreparedChannel, anti_alias_compensated
from pipeline.reconstruct.forces import piston_force_N
from pipeline.response import j_rms_and_peak, response_rows

log = logging.getLogger(__name__)

__all__ = [
    "MAX_J_RMS_DISP",
    "MAX_PEAK_DIFF_PCT",
    "ResimulateConfig",
    "day_model_draws",
    "model_draw_peaks",
    "resim_flags",
    "resimulate",
]


@dataclass(frozen=True)
class _LoopTiming:
    """The recorded controller's timing, and the simulation grid it sets: ``n_steps``
    steps of ``controller.sim_dt_s`` from ``t0_s``."""

    controller: DigitalController
    rate_hz: float
    delay_samples: int
    substeps: int
    n_steps: int
    t0_s: float


@dataclass(frozen=True)
class _Run:
    """One re-simulation, to run a chunk of steps at a time (:func:`_on_output_grid`):
    the loop, what the law read, the processing records of the run, and
    ``passive_force`` ``(floor index, k_h)`` when the load cells read the passive tendon
    force ``-k_h x`` of that floor (else the loop's applied force)."""

    loop: ChunkedLoop
    feedback: str
    steps: tuple[ProcessingStep, ...] = ()
    passive_force: tuple[int, float] | None = None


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
    reconstruct_config: ReconstructConfig | None = None,
) -> SimulationResult:
    """Re-simulate one trial (see the module docstring); output on the trial's DAQ
    instants from t = 0. ``reconstruct_config``: how the recorded actuator command of
    the actuator run is compensated (as reconstruction compensates every channel)."""
    cfg = config or ResimulateConfig()
    t_out, input_steps, timing, run = _trial_run(trial, kin, model, cfg, reconstruct_config)
    steps = (*input_steps, *run.steps, _resimulate_step(trial, model, timing, run.feedback))
    sim = _on_output_grid(trial, t_out, run, steps)
    if kin.piston_force_N is not None:
        sim = dataclasses.replace(sim, piston_force_N=_piston_force(sim, model))
    return dataclasses.replace(sim, flags=resim_flags(kin, sim, model.control_floor))


def _piston_force(sim: SimulationResult, model: IdentifiedModel) -> np.ndarray:
    """The re-simulation's piston force ``k_h x_a``: its applied tendon force plus the
    model's ``k_h`` times its control-floor displacement (the model's tendons,
    ``k_h (x_a - x_c)``, so exactly ``k_h`` times its piston)."""
    c = model.control_floor - 1
    k_h = model.tendon_horizontal_stiffness_N_per_m
    force = piston_force_N(sim.control_force_N, np.asarray(sim.rel_disp_m)[:, c], k_h)
    return np.asarray(force, dtype=SAMPLE_DTYPE)


def _trial_run(
    trial: Trial,
    kin: Kinematics,
    model: IdentifiedModel,
    cfg: ResimulateConfig,
    reconstruct_config: ReconstructConfig | None,
) -> tuple[np.ndarray, tuple[ProcessingStep, ...], _LoopTiming, _Run]:
    """The trial's output instants, input records, loop timing and run (its loop not
    yet run) with ``model``."""
    t_out, acc, input_steps = _measured_input(trial, kin)
    timing = _loop_timing(trial, t_out, cfg)
    run = _model_run(trial, model, cfg, reconstruct_config, timing, t_out, acc)
    return t_out, input_steps, timing, run


def _model_run(
    trial: Trial,
    model: IdentifiedModel,
    cfg: ResimulateConfig,
    reconstruct_config: ReconstructConfig | None,
    timing: _LoopTiming,
    t_out: np.ndarray,
    acc: np.ndarray,
) -> _Run:
    """The trial's run (its loop not yet run) with ``model``, on the timing's grid,
    driven by the measured table acceleration ``acc`` at ``t_out``."""
    if trial.meta.kind == "actuator_identification":
        run = _actuator_run(trial, model, timing, reconstruct_config or ReconstructConfig())
    elif trial.meta.control_law != "none" and trial.controller is not None:
        run = _controlled_run(trial, model, cfg, timing, t_out, acc)
    else:
        run = _passive_run(trial, model, timing, t_out, acc)
    return run


def day_model_draws(
    model: IdentifiedModel, config: ResimulateConfig
) -> tuple[IdentifiedModel, ...]:
    """The day's ``config.n_model_draws`` models drawn from the identified covariance
    (:func:`pipeline.identify.model_draws.draw_models`, seed ``config.model_draw_seed``),
    made once for every trial of the day (so that a reduction pairs each draw with
    itself); empty without a covariance, with no draws asked for, or when no valid
    draws can be made (logged)."""
    try:
        return tuple(draw_models(model, config.n_model_draws, config.model_draw_seed))
    except ValueError as exc:
        log.warning("no model draws: %s", exc)
        return ()


def model_draw_peaks(
    trial: Trial,
    kin: Kinematics,
    models: Sequence[IdentifiedModel],
    config: ResimulateConfig | None = None,
    reconstruct_config: ReconstructConfig | None = None,
) -> ModelDrawPeaks | None:
    """The trial re-simulated (as :func:`resimulate`, the same loop) with each of the
    drawn ``models`` (:func:`day_model_draws`); per draw the peaks over the simulation
    grid (t >= 0) of every floor's relative displacement and absolute acceleration and
    of the control force (the piston's ``k_h x_a``, the drawn model's ``k_h``, where
    ``kin`` has the piston force, as :func:`resimulate`). ``None`` without models."""
    cfg = config or ResimulateConfig()
    if not models:
        return None
    n = np.asarray(models[0].masses_kg).size
    disp, acc, force = np.zeros((len(models), n)), np.zeros((len(models), n)), np.zeros(len(models))
    # the measured input and the loop's timing are the trial's, whatever the model
    t_out, acc_in, _steps = _measured_input(trial, kin)
    timing = _loop_timing(trial, t_out, cfg)
    for j, drawn in enumerate(models):
        run = _model_run(trial, drawn, cfg, reconstruct_config, timing, t_out, acc_in)
        for ch in run.loop.chunks():
            outs = physical_outputs(run.loop.plant, ch.states, ch.force_N)
            disp[j] = np.maximum(disp[j], _column_peaks(outs[0]))
            acc[j] = np.maximum(acc[j], _column_peaks(outs[2]))
            if run.passive_force is None:
                f = np.asarray(ch.force_N, float)
            else:
                c, k_h = run.passive_force
                f = -k_h * outs[0][:, c]
            if kin.piston_force_N is not None:
                c = drawn.control_floor - 1
                f = piston_force_N(f, outs[0][:, c], drawn.tendon_horizontal_stiffness_N_per_m)
            force[j] = max(force[j], float(np.max(np.abs(f))))
    return ModelDrawPeaks(
        rel_disp_m=disp, abs_acc_m_s2=acc, control_force_N=force, seed=cfg.model_draw_seed
    )


def _column_peaks(x: np.ndarray) -> np.ndarray:
    """``max |x|`` of each column (as ``np.max(np.abs(x), axis=0)``, exactly: a maximum
    does not round; a column at a time, several times faster on a loop's strided
    columns)."""
    return np.array([np.max(np.abs(x[:, i])) for i in range(x.shape[1])])


def _measured_input(
    trial: Trial, kin: Kinematics
) -> tuple[np.ndarray, np.ndarray, tuple[ProcessingStep, ...]]:
    """The output instants (t >= 0) and the measured table acceleration on them, its
    gaps filled linearly."""
    t = kin.t_s
    keep = response_rows(t)
    t_out = np.asarray(t[keep])  # a view of the kinematics' instants when one run
    if t_out.size < 2:
        raise ValueError(f"{trial.stem}: no data after the start event to re-simulate")
    acc, n_filled = _fill_gaps(np.asarray(kin.base_acc_m_s2, float)[keep])
    if not n_filled:
        return t_out, acc, ()
    step = ProcessingStep("fill_base_acc_gaps", {"samples": n_filled, "method": "linear"})
    return t_out, acc, (step,)


def _loop_timing(trial: Trial, t_out: np.ndarray, cfg: ResimulateConfig) -> _LoopTiming:
    """The recorded controller rate and delay, enough plant steps per controller sample
    to resolve the DAQ rate, and the simulation grid over the output instants."""
    daq_rate = 1.0 / float(np.median(np.diff(t_out)))
    ctrl_meta = trial.controller
    rate = ctrl_meta.sample_rate_hz if ctrl_meta is not None else 500.0
    delay = ctrl_meta.delay_samples if ctrl_meta is not None else 1
    substeps = max(cfg.min_substeps, math.ceil(daq_rate / rate - 1e-9))
    controller = DigitalController(rate_hz=rate, delay_samples=delay, substeps=substeps)
    h = controller.sim_dt_s
    n_steps = int(np.floor((t_out[-1] - t_out[0]) / h + 1e-9))
    # the grid's first instant, t_out[0] + h * 0, as the loop's instants are formed
    return _LoopTiming(controller, rate, delay, substeps, n_steps, float(t_out[0] + h * 0))


def _loop(
    plant: LoopPlant,
    law: ControlLaw,
    timing: _LoopTiming,
    ground: Callable[[np.ndarray], np.ndarray],
    actuator_delay_s: float = 0.0,
) -> ChunkedLoop:
    """The loop on the timing's grid, driven by ``ground(instants)``."""
    loop = ChunkedLoop(
        plant,
        law,
        lambda k0, k1: ground(loop.t_grid(k0, k1)),
        timing.n_steps,
        timing.controller,
        actuator_delay_s=actuator_delay_s,
        t0_s=timing.t0_s,
    )
    return loop


def _controlled_run(
    trial: Trial,
    model: IdentifiedModel,
    cfg: ResimulateConfig,
    timing: _LoopTiming,
    t_out: np.ndarray,
    acc: np.ndarray,
) -> _Run:
    """The trial's law, rebuilt from its metadata, in the identified tendon loop."""
    law = trial_law(trial)
    plant = identified_tendon_plant(
        model, command_stiffness_N_per_m=trial.rig.tendon_horizontal_stiffness_N_per_m,
        command_formulation=command_formulation(trial.controller),
    )  # fmt: skip
    feedback = "ideal"
    steps: tuple[ProcessingStep, ...] = ()
    if cfg.feedback == "sensor_model":
        chain = velocity_chain(trial, cfg, model.velocity_chain)
        plant = with_analog_velocity(
            plant,
            lowpass_hz=chain.lowpass_hz,
            lowpass_order=chain.lowpass_order,
            differentiator_hz=chain.differentiator_hz,
        )
        feedback = "sensor_model"
        params = {
            "chain_lowpass_hz": chain.lowpass_hz,
            "chain_lowpass_order": chain.lowpass_order,
            "differentiator_hz": chain.differentiator_hz,
        }
        steps = (ProcessingStep("sensor_model_feedback", params),)
    delay_s = identified_actuator(model).delay_s
    loop = _loop(plant, law, timing, lambda t: np.interp(t, t_out, acc), delay_s)
    return _Run(loop, feedback, steps)


def _passive_run(
    trial: Trial, model: IdentifiedModel, timing: _LoopTiming, t_out: np.ndarray, acc: np.ndarray
) -> _Run:
    """No law: the structure as tested; the load cells read the passive tendon force."""
    plant = identified_tested_plant(model)
    loop = _loop(plant, NoControl(), timing, lambda t: np.interp(t, t_out, acc))
    # passive tendon force, as the load cells read it
    passive = (model.control_floor - 1, model.locked_brace_N_per_m)
    return _Run(loop, "ideal", passive_force=passive)


def _recorded_command(trial: Trial, config: ReconstructConfig) -> PreparedChannel:
    """The recorded ``actuator_cmd``, gaps filled, its anti-alias filter compensated as
    reconstruction compensates its channels (``config``)."""
    if "actuator_cmd" not in trial.daq:
        raise ValueError(f"{trial.stem}: actuator identification run without actuator_cmd")
    cmd, _ = _fill_gaps(np.asarray(trial.daq["actuator_cmd"], float))
    return anti_alias_compensated(trial, "actuator_cmd", cmd, trial.daq_rate_hz, config)


def _actuator_run(
    trial: Trial, model: IdentifiedModel, timing: _LoopTiming, reconstruct_cfg: ReconstructConfig
) -> _Run:
    """The open-loop actuator run: the recorded command drives the identified actuator
    (as :func:`~pipeline.physics.simulate.simulate_open_loop_command`), the tendons
    pulling on the standing structure."""
    delay_s = identified_actuator(model).delay_s
    plant = identified_tendon_plant(
        model, command_stiffness_N_per_m=trial.rig.tendon_horizontal_stiffness_N_per_m
    )
    t_s = trial.t_s
    recorded = _recorded_command(trial, reconstruct_cfg)
    cmd = command_from_rest(t_s, recorded.x)
    driven = command_driven_plant(plant)
    loop = _loop(
        driven,
        NoControl(),
        timing,
        lambda t: np.interp(t - delay_s, t_s, cmd, left=0.0, right=0.0),
    )
    step = ProcessingStep(
        "actuator_run_input",
        {
            "input": "recorded actuator_cmd, "
            + ("anti-alias compensated" if recorded.compensation else "not compensated")
            + f", delayed {delay_s:.4f} s",
            "table": "standing still (not simulated)",
        },
    )
    return _Run(loop, "open_loop_command", (step,))


def _resimulate_step(
    trial: Trial, model: IdentifiedModel, timing: _LoopTiming, feedback: str
) -> ProcessingStep:
    act = model.actuator
    return ProcessingStep(
        "resimulate",
        {
            "law": trial.meta.control_law,
            "controller_rate_hz": timing.rate_hz,
            "delay_samples": timing.delay_samples,
            "substeps": timing.substeps,
            "feedback": feedback,
            "input": "measured base acceleration",
            "actuator": {
                "servo_order": act.servo_order,
                "bandwidth_hz": act.bandwidth_hz,
                "delay_s": act.delay_s,
                "gain": act.gain,
            },
        },
    )


def _on_output_grid(
    trial: Trial, t_out: np.ndarray, run: _Run, steps: tuple[ProcessingStep, ...]
) -> SimulationResult:
    """Run the loop a chunk of steps at a time, each chunk interpolated onto the output
    instants it spans (the values of one interpolation over the whole run: an instant
    falls between two steps of one chunk), into arrays allocated once."""
    loop = run.loop
    n_out, n = t_out.size, loop.plant.structure.n
    # computed in float64 a chunk at a time, held as the samples are (SAMPLE_DTYPE)
    rel_disp, rel_vel, abs_acc = (np.empty((n_out, n), SAMPLE_DTYPE) for _ in range(3))
    force, held = np.empty(n_out, SAMPLE_DTYPE), np.empty(n_out, SAMPLE_DTYPE)
    a = 0
    for ch in loop.chunks():
        b = _chunk_end(t_out, ch.t_s, ch.k0 + ch.t_s.size - 1 == loop.n_steps)
        x = t_out[a:b]
        outs = physical_outputs(loop.plant, ch.states, ch.force_N)
        for out, sim in zip((rel_disp, rel_vel, abs_acc), outs, strict=True):
            for i in range(n):
                out[a:b, i] = np.interp(x, ch.t_s, sim[:, i])
        if run.passive_force is None:
            force[a:b] = np.interp(x, ch.t_s, ch.force_N)
        else:
            c, k_h = run.passive_force
            force[a:b] = np.interp(x, ch.t_s, -k_h * outs[0][:, c])
        a = b
    # the law's output held, once all its samples are known
    t_first = loop.t_grid(0, 0)[0]
    a = 0
    for k0, k1 in loop.bounds():
        t_c = loop.t_grid(k0, k1)
        b = _chunk_end(t_out, t_c, k1 == loop.n_steps)
        u = held_control(t_c, t_first, loop.u_ctrl, loop.t_ctrl_s)
        held[a:b] = np.interp(t_out[a:b], t_c, u)
        a = b
    return SimulationResult(
        t_s=t_out,
        rel_disp_m=rel_disp,
        rel_vel_m_s=rel_vel,
        abs_acc_m_s2=abs_acc,
        control_force_N=force,
        force_cmd_N=held,
        stem=trial.stem,
        feedback=run.feedback,
        steps=steps,
    )


def _chunk_end(t_out: np.ndarray, t_chunk: np.ndarray, last: bool) -> int:
    """The end of the output instants a chunk of steps interpolates: those before its
    last step (the next chunk's first), or all that are left after the last chunk."""
    return t_out.size if last else int(np.searchsorted(t_out, t_chunk[-1], "left"))


# ----------------------------------------------------------------------- the checks

#: Experiment against re-simulation: a peak (displacement, acceleration, force of a
#: floor) differing by more than this is a ``resim_error`` flag (clean days: at most
#: 3.7 %; the paper's "generally within 10 %").
MAX_PEAK_DIFF_PCT = 10.0
#: ... and a floor's displacement history with ``RMS(sim - exp) / RMS(exp)`` above this
#: (clean days: at most 0.079). The acceleration histories are not judged: a limit
#: cycle or actuator chatter at 18 Hz makes their phase-sensitive error large (up to
#: 1.3 on the committed day) while their peaks agree.
MAX_J_RMS_DISP = 0.25


def _diff_span(t: np.ndarray, d: np.ndarray) -> tuple[float, float]:
    """Where ``|d|`` is at least half its largest."""
    a = np.abs(np.where(np.isfinite(d), d, 0.0))
    big = np.flatnonzero(a >= 0.5 * a.max()) if a.max() > 0 else np.arange(t.size)
    return float(t[big[0]]), float(t[big[-1]])


def _signal_flags(
    topic: str, what: str, t: np.ndarray, exp: np.ndarray, sim: np.ndarray, j_rms_limit: float
) -> list[QualityFlag]:
    e, s_, ok = finite_pair(exp, sim)
    if e.size < 2:
        return []
    pe, ps = float(np.max(np.abs(e))), float(np.max(np.abs(s_)))
    if pe == 0.0:  # no experiment signal to judge against
        return []
    diff = (ps - pe) / pe * 100.0
    j_rms, _ = j_rms_and_peak(e, s_)
    bad = []
    if abs(diff) > MAX_PEAK_DIFF_PCT:
        bad.append(
            f"peak {ps:.4g} against {pe:.4g} measured ({diff:+.1f} %, "
            f"allowed +-{MAX_PEAK_DIFF_PCT:g} %)"
        )
    if j_rms > j_rms_limit:
        bad.append(f"J_rms {j_rms:.3f} (allowed {j_rms_limit:g})")
    if not bad:
        return []
    t_a, t_b = _diff_span(t if ok is None else t[ok], s_ - e)
    return [
        QualityFlag(
            FlagKind.RESIM_ERROR,
            topic,
            t_a,
            t_b,
            detail=f"{what}, simulation against experiment: " + "; ".join(bad),
            values=(("peak_diff_pct", diff), ("j_rms", j_rms), ("exp_peak", pe), ("sim_peak", ps)),
        )
    ]


def resim_flags(
    kin: Kinematics, sim: SimulationResult, control_floor: int = 1
) -> tuple[QualityFlag, ...]:
    """``resim_error`` flags of a re-simulation against its experiment (over the
    simulation's instants, which are the experiment's from t = 0): per floor the peak
    relative displacement and absolute acceleration and the displacement history
    (:data:`MAX_PEAK_DIFF_PCT`, :data:`MAX_J_RMS_DISP`), and the peak control force.
    Units in the texts: m, m/s^2, N."""
    keep = response_rows(kin.t_s)
    t = np.asarray(kin.t_s)[keep]
    if t.shape != sim.t_s.shape:
        return ()
    flags: list[QualityFlag] = []
    n = min(kin.rel_disp_m.shape[1], sim.rel_disp_m.shape[1])
    for i in range(n):
        f = i + 1
        flags += _signal_flags(
            f"/sim/floor{f}/rel_disp_cm",
            f"floor {f} relative displacement",
            t,
            kin.rel_disp_m[keep, i],
            sim.rel_disp_m[:, i],
            MAX_J_RMS_DISP,
        )
        flags += _signal_flags(
            f"/sim/floor{f}/abs_acc_g",
            f"floor {f} absolute acceleration",
            t,
            kin.abs_acc_m_s2[keep, i],
            sim.abs_acc_m_s2[:, i],
            math.inf,
        )
    flags += _signal_flags(
        "/sim/control_force_kN",
        f"control force on floor {control_floor}",
        t,
        shown_control_force_N(kin)[keep],
        shown_control_force_N(sim),
        math.inf,
    )
    return tuple(flags)
