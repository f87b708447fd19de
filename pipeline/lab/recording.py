r"""What both of the virtual lab's rigs share in a trial: the plan, the physics grid and the
devices' phases on it, the table's motion, every DAQ channel through its sensor path,
the controller's and the table's topics, the truth on the DAQ instants, and the writer.

The plant itself is the rig's: :mod:`pipeline.lab.trial` (the idealised shear rig, on the
pipeline's own simulation code) and :mod:`pipeline.lab.frame_trial` (the frame rig,
independent of it). This module imports nothing of the pipeline's models
(``pipeline.physics.simulate``, ``models``, ``structure``, ``loop``) nor ``identify``.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.signal as sig

from pipeline.data import G_M_S2, ProcessingStep
from pipeline.formats.raw import (
    DAQ_PREFIX,
    FORCE_CMD_TOPIC,
    SWITCHING_TOPIC,
    TABLE_DRIVE_TOPIC,
    BlockStream,
    RawTrialWriter,
)
from pipeline.formats.truth import trial_truth_table
from pipeline.lab.sensors import DeviceTiming, SensorSpec
from pipeline.lab.table import TableDynamics
from pipeline.physics.control import ControlLaw, NoControl
from pipeline.physics.ground_motion import GroundMotion

__all__ = [
    "BLOCK_S",
    "KIND_ACTUATOR_ID",
    "LOCKED_KINDS",
    "TAIL_STEPS",
    "Grid",
    "Motion",
    "TableMotion",
    "TopicRecord",
    "TrialPlan",
    "TrialRecording",
    "base_acc",
    "check_pretension",
    "compensate_drive",
    "controller_adc",
    "controller_topics",
    "daq_topics",
    "physical_signals",
    "record_trial",
    "started_at",
    "table_drive",
    "table_motion",
    "table_topic",
    "timing_facts",
    "trial_grid",
    "truth_on_daq_instants",
    "write_trial",
]

#: Every device writes one sample block per this many seconds (its acquisition
#: buffer): 250 DAQ samples, 125 controller samples, 62 table samples a block. A lost
#: block is a 0.25 s gap.
BLOCK_S = 0.25


KIND_ACTUATOR_ID = "actuator_identification"
LOCKED_KINDS = ("identification", "earthquake")

#: Physics steps simulated past the end of the recording (so that the actuator delay
#: and the last held samples are all inside the simulation).
TAIL_STEPS = 64


def table_drive(
    record: GroundMotion,
    *,
    scale: float,
    rate_hz: float,
    duration_s: float | None = None,
    highpass_hz: float = 0.1,
    taper_s: float = 0.5,
) -> GroundMotion:
    """The table controller's drive for a record: the acceleration it will target.

    The record is scaled, cut to ``duration_s`` (the part played), resampled to the
    table controller's rate (band-limited), given a raised-cosine fade-out of
    ``taper_s`` at the cut, and baseline corrected as a table's displacement
    compensation does: a zero-phase 4th-order Butterworth high-pass at ``highpass_hz``
    (run over the record padded with zeros) so the table does not drift off centre.
    """
    g = record.scaled(scale) if scale != 1.0 else record
    if duration_s is not None and duration_s < g.duration_s:
        n = round(duration_s / g.dt_s) + 1
        acc = np.array(g.acc_m_s2[:n])
        n_tap = min(round(taper_s / g.dt_s), n // 2)
        if n_tap > 0:
            acc[n - n_tap :] *= 0.5 * (1.0 + np.cos(np.pi * np.arange(1, n_tap + 1) / n_tap))
        g = GroundMotion(
            name=g.name, dt_s=g.dt_s, acc_m_s2=acc, source=g.source, scale=g.scale,
            units_note=g.units_note, description=g.description, steps=g.steps,
        )  # fmt: skip
    g = g.resampled(rate_hz)
    return compensate_drive(g, highpass_hz=highpass_hz)


def compensate_drive(g: GroundMotion, *, highpass_hz: float = 0.1) -> GroundMotion:
    """The table controller's displacement compensation of a drive record.

    A zero-phase 4th-order Butterworth high-pass at ``highpass_hz`` (over the record
    padded with zeros; 0 for none), then two smooth pulses (zero at both ends) are
    subtracted so that the table ends at rest where it started (zero velocity and
    displacement after the drive, for a drive held over each sample).
    """
    acc = np.array(g.acc_m_s2)
    if highpass_hz > 0:
        fs = g.rate_hz
        pad = round(10.0 / highpass_hz * fs)
        x = np.concatenate([np.zeros(pad), acc, np.zeros(pad)])
        sos = sig.butter(4, highpass_hz, btype="highpass", fs=fs, output="sos")
        acc = sig.sosfiltfilt(sos, x)[pad : pad + g.n_samples]
    acc = _end_at_rest(acc, g.dt_s)
    step = ProcessingStep("table_compensation", {"highpass_hz": highpass_hz, "end_at_rest": True})
    return GroundMotion(
        name=g.name, dt_s=g.dt_s, acc_m_s2=acc, source=g.source, scale=g.scale,
        units_note=g.units_note, description=g.description, steps=(*g.steps, step),
    )  # fmt: skip


#: A repeated run's table variation (docs/virtual-lab.md, "Repeats"): the drive's
#: amplitude factor is drawn uniformly in ``1 +- REPEAT_AMPLITUDE_RANGE`` (the table's
#: gain from run to run: oil temperature, the servo's tuning) and its start delay
#: uniformly in ``[0, REPEAT_DELAY_MAX_S]`` (the table controller's start latency).
REPEAT_AMPLITUDE_RANGE = 0.015
REPEAT_DELAY_MAX_S = 0.003


@dataclass(frozen=True)
class RunVariation:
    """How one repeated run's table drive differs from the schedule's: the amplitude
    factor and the start delay (s)."""

    amplitude_factor: float = 1.0
    delay_s: float = 0.0

    @classmethod
    def draw(cls, rng: np.random.Generator) -> RunVariation:
        """A run's variation, drawn from ``rng`` in the documented ranges."""
        a = 1.0 + float(rng.uniform(-REPEAT_AMPLITUDE_RANGE, REPEAT_AMPLITUDE_RANGE))
        return cls(amplitude_factor=a, delay_s=float(rng.uniform(0.0, REPEAT_DELAY_MAX_S)))

    def truth_dict(self) -> dict[str, float]:
        """The variation as ``truth/rig.toml`` records it (``trials.<stem>.repeat``)."""
        return {"drive_amplitude_factor": self.amplitude_factor, "drive_delay_s": self.delay_s}


def varied_drive(g: GroundMotion, variation: RunVariation) -> GroundMotion:
    """The drive ``g`` as a repeated run plays it: scaled by the amplitude factor and
    delayed by ``delay_s`` (a band-limited fractional delay: the spectrum times
    ``exp(-i w delay_s)`` over the drive padded with zeros, lengthened by the delay's
    whole samples plus one), then brought to rest at its end again
    (:func:`compensate_drive`'s pulses)."""
    fs = g.rate_hz
    n_extra = math.ceil(variation.delay_s * fs) + 1
    x = np.concatenate([np.asarray(g.acc_m_s2, float), np.zeros(n_extra)])
    n_fft = 2 * x.size
    w = 2.0 * np.pi * np.fft.rfftfreq(n_fft, 1.0 / fs)
    spec = np.fft.rfft(x, n_fft) * np.exp(-1j * w * variation.delay_s)
    acc = variation.amplitude_factor * np.fft.irfft(spec, n_fft)[: x.size]
    acc = _end_at_rest(acc, g.dt_s)
    step = ProcessingStep("run_to_run_variation", variation.truth_dict())
    return GroundMotion(
        name=g.name, dt_s=g.dt_s, acc_m_s2=acc, source=g.source, scale=g.scale,
        units_note=g.units_note, description=g.description, steps=(*g.steps, step),
    )  # fmt: skip


def _end_at_rest(acc: np.ndarray, dt_s: float) -> np.ndarray:
    """Subtract two smooth pulses (zero at both ends) so that a table driven by ``acc``
    held over each sample ends with zero velocity and zero displacement: the sum of
    the samples and their first moment about the end both vanish."""
    n = acc.size
    t = dt_s * np.arange(n)
    t_end = dt_s * n
    s = np.sin(np.pi * t / t_end) ** 2
    shapes = np.vstack([s, s * (t / t_end)])
    lever = t_end - t - 0.5 * dt_s  # integral of (t_end - t) over each held sample / dt
    A = np.array([[shapes[0].sum(), shapes[1].sum()],
                  [(shapes[0] * lever).sum(), (shapes[1] * lever).sum()]])  # fmt: skip
    rhs = np.array([acc.sum(), (acc * lever).sum()])
    coef = np.linalg.solve(A, rhs)
    return acc - coef @ shapes


@dataclass(frozen=True)
class TrialPlan:
    """What to run.

    ``drive`` is the table drive (acceleration target, m/s^2) at the table
    controller's rate, starting at the first table sample after the start event;
    ``actuator_command_m`` (``actuator_identification`` only) is the open-loop
    actuator command on the physics grid from the start event on.
    """

    kind: str
    law: ControlLaw = field(default_factory=NoControl)
    drive: GroundMotion | None = None
    actuator_command_m: np.ndarray | None = None
    command_dt_s: float = 0.00025
    start_ns: int = 1_797_069_600_000_000_000
    pre_start_s: float = 2.0
    post_s: float = 3.0
    #: how the controller commands the piston (``pipeline.physics.control``'s
    #: ``BRACE_CANCELLING``, ``x_cmd = x_c + u / k_h``, or ``PAPER_FORMULATION``,
    #: ``x_cmd = u / k_h``)
    command_formulation: str = "brace_cancelling"

    def __post_init__(self) -> None:
        if self.kind not in (*LOCKED_KINDS, KIND_ACTUATOR_ID):
            raise ValueError(f"trial kind {self.kind!r} is not one of the raw format's kinds")
        if self.kind == KIND_ACTUATOR_ID:
            if self.actuator_command_m is None:
                raise ValueError("an actuator_identification trial needs actuator_command_m")
            if self.law.name != "none":
                raise ValueError("an actuator_identification trial runs open loop (law none)")
        elif self.drive is None:
            raise ValueError(f"a {self.kind} trial needs a table drive")
        if self.kind == "identification" and self.law.name != "none":
            raise ValueError("identification trials run with the actuator locked (law none)")

    @property
    def excitation_duration_s(self) -> float:
        if self.drive is not None:
            return self.drive.duration_s
        assert self.actuator_command_m is not None
        return (self.actuator_command_m.size - 1) * self.command_dt_s


@dataclass(frozen=True)
class TopicRecord:
    """One sample-block topic as written: sample instants ``t0_ns + k period_ns``;
    ``values`` are what the file holds (volts for DAQ channels, engineering units
    otherwise); ``eng`` the engineering values before quantization (DAQ: at the ADC
    input, noise and zero error included); ``step_eng`` one ADC code (0: not
    quantized)."""

    topic: str
    t0_ns: int
    period_ns: int
    values: np.ndarray
    eng: np.ndarray
    unit: str
    metadata: Mapping[str, str]
    step_eng: float = 0.0
    clipped: np.ndarray | None = None
    block_size: int = 100

    @property
    def t_ns(self) -> np.ndarray:
        return self.t0_ns + self.period_ns * np.arange(self.values.size, dtype=np.int64)


@dataclass(frozen=True)
class TrialRecording:
    """A simulated trial: topics, events, truth on the DAQ instants and timing facts."""

    start_ns: int
    end_ns: int
    topics: Mapping[str, TopicRecord]
    events: tuple[tuple[int, str, str], ...]
    truth: pd.DataFrame
    timing: Mapping[str, int | float]

    def t_s(self, topic: str) -> np.ndarray:
        """Trial time (s) of a topic's samples (exact integer-ns arithmetic first)."""
        return (self.topics[topic].t_ns - self.start_ns) * 1e-9


# --------------------------------------------------------------------- simulation


def _iso_utc(t_ns: int) -> str:
    sec, ns = divmod(int(t_ns), 1_000_000_000)
    t = dt.datetime.fromtimestamp(sec, tz=dt.UTC).replace(microsecond=ns // 1000)
    return t.isoformat(timespec="microseconds").replace("+00:00", "Z")


@dataclass(frozen=True)
class Grid:
    """The trial's physics grid (step ``h_s``, ``h_ns``): its origin ``g0_ns``, the
    devices' samples per step and phases on it, the last index inside the recording
    (``n_rec``) and of the simulation (``n_sim``), and the start event's index."""

    h_ns: int
    h_s: float
    every_daq: int
    every_ctrl: int
    every_tab: int
    daq_phase: int
    tab_phase: int
    start_ns: int
    end_ns: int
    g0_ns: int
    n_rec: int
    n_sim: int
    k_start: int


def trial_grid(plan: TrialPlan, timing: DeviceTiming, rng_time: np.random.Generator) -> Grid:
    """Controller samples at k = 0, 8, 16, ... (at 4 kHz and 500 Hz); the DAQ clock (the
    fastest DAQ channel) and the table with seeded phases, and the grid starting a seeded
    lead before the pre-start recording."""
    h_ns = timing.step_ns
    every_daq = timing.every(timing.fastest_daq_rate_hz)  # the DAQ clock's
    every_ctrl = timing.every(timing.controller_rate_hz)
    every_tab = timing.every(timing.table_rate_hz)
    daq_phase = int(rng_time.integers(1, every_daq))
    tab_phase = int(rng_time.integers(0, every_tab))
    lead_hi = 3 * max(every_ctrl, every_daq)  # 3 controller samples at today's rates
    lead_ns = int(rng_time.integers(every_daq * h_ns, lead_hi * h_ns))
    start_ns = int(plan.start_ns)
    g0_ns = start_ns - round(plan.pre_start_s * 1e9) - lead_ns
    end_ns = start_ns + round((plan.excitation_duration_s + plan.post_s) * 1e9)
    n_rec = (end_ns - g0_ns) // h_ns  # last grid index inside the recording
    return Grid(
        h_ns=h_ns, h_s=timing.dt_s, every_daq=every_daq, every_ctrl=every_ctrl,
        every_tab=every_tab, daq_phase=daq_phase, tab_phase=tab_phase, start_ns=start_ns,
        end_ns=end_ns, g0_ns=g0_ns, n_rec=n_rec, n_sim=n_rec + TAIL_STEPS,
        k_start=-(-(start_ns - g0_ns) // h_ns),  # first grid index at/after the start event
    )  # fmt: skip


@dataclass(frozen=True)
class TableMotion:
    """The table drive at the table controller's samples (grid indices ``tab_idx``) and
    the table's response on the grid (``table``: displacement, velocity, acceleration)."""

    tab_idx: np.ndarray
    drive_tab: np.ndarray
    table: np.ndarray

    @property
    def acc(self) -> np.ndarray:
        return self.table[:, 2]


def table_motion(
    table_dynamics: TableDynamics, plan: TrialPlan, timing: DeviceTiming, g: Grid
) -> TableMotion:
    """The table drive (held between table samples) and the table's response."""
    tab_idx = np.arange(g.tab_phase, g.n_sim + 1, g.every_tab)
    drive_tab = np.zeros(tab_idx.size)
    if plan.drive is not None:
        if abs(plan.drive.rate_hz - timing.table_rate_hz) > 1e-9 * timing.table_rate_hz:
            raise ValueError(
                f"the table drive is at {plan.drive.rate_hz} Hz, the table controller runs at "
                f"{timing.table_rate_hz} Hz"
            )
        m0 = int(np.searchsorted(tab_idx, g.k_start))
        m1 = min(tab_idx.size, m0 + plan.drive.n_samples)
        drive_tab[m0:m1] = plan.drive.acc_m_s2[: m1 - m0]
    drive_grid = np.zeros(g.n_sim + 1)
    for m, k in enumerate(tab_idx):
        drive_grid[k : k + g.every_tab] = drive_tab[m]
    table = table_dynamics.respond(drive_grid, g.h_s)  # (N+1, 3): d, v, a
    table_dynamics.check_stroke(table[:, 0])  # StrokeError: refused before anything is written
    return TableMotion(tab_idx=tab_idx, drive_tab=drive_tab, table=table)


def controller_adc(
    sensors: Mapping[str, SensorSpec], control_floor: int, n: int, n_ctrl: int,
    rng_ctrl: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The controller's ADC quantization steps and noise (one row per controller
    sample): it reads floor-minus-base displacement and the analog velocity."""
    disp_spec = sensors[f"floor{control_floor}_disp"]
    vel_spec = sensors[f"floor{control_floor}_vel"]
    quant = np.concatenate([
        np.full(n, disp_spec.step_eng * 0.01), np.full(n, vel_spec.step_eng * 0.01)
    ])  # fmt: skip
    noise_sd = np.concatenate([
        np.full(n, math.sqrt(2.0) * disp_spec.noise_rms_eng * 0.01),
        np.full(n, vel_spec.noise_rms_eng * 0.01),
    ])  # fmt: skip
    noise = rng_ctrl.standard_normal((n_ctrl, 2 * n)) * noise_sd
    return quant, noise


@dataclass(frozen=True)
class Motion:
    """The physical motion on the grid: relative displacements and velocities, the
    analog velocities, the control force, the actuator's displacement, the DAC's
    command output and the absolute accelerations."""

    x: np.ndarray
    v: np.ndarray
    v_analog: np.ndarray
    force: np.ndarray
    x_act: np.ndarray
    cmd_dac: np.ndarray
    abs_acc: np.ndarray


def base_acc(plan: TrialPlan, table: TableMotion) -> np.ndarray:
    """The table's acceleration (m/s^2); zero when the table stands still."""
    w_table = table.acc
    return w_table if plan.kind != KIND_ACTUATOR_ID else 0.0 * w_table


def physical_signals(
    sensors: Mapping[str, SensorSpec], plan: TrialPlan, table: TableMotion, m: Motion,
    tendon_pretension_N: tuple[float, ...], *, cos_theta: float,
) -> dict[str, np.ndarray]:  # fmt: skip
    """Every DAQ channel's physical signal on the grid, in its engineering unit (the
    tendons at ``cos_theta`` to the horizontal, one pretension each)."""
    n = m.x.shape[1]
    n_tendons = len(tendon_pretension_N)
    cos_t = cos_theta
    w_table = table.acc
    d_table = table.table[:, 0]
    physical: dict[str, np.ndarray] = {
        "base_disp": 100.0 * d_table,
        "base_acc": w_table / G_M_S2 if plan.kind != KIND_ACTUATOR_ID else w_table * 0.0,
    }
    for i in range(n):
        physical[f"floor{i + 1}_disp"] = 100.0 * (d_table + m.x[:, i])
        physical[f"floor{i + 1}_acc"] = m.abs_acc[:, i] / G_M_S2
        physical[f"floor{i + 1}_vel"] = 100.0 * m.v_analog[:, i]
    physical["actuator_disp"] = 100.0 * m.x_act
    for j in range(n_tendons):
        name = f"tendon{j + 1}_force"
        direction = float(sensors[name].direction or "+1")
        physical[name] = (tendon_pretension_N[j] + direction * m.force / (n_tendons * cos_t)) / 1e3
    physical["actuator_cmd"] = 100.0 * m.cmd_dac
    return physical


def daq_topics(
    sensors: Mapping[str, SensorSpec], physical: Mapping[str, np.ndarray], timing: DeviceTiming,
    g: Grid, rng_daq: np.random.Generator, omit: Collection[str] = (),
) -> dict[str, TopicRecord]:  # fmt: skip
    """Every recorded DAQ channel (not in ``omit``) through its sensor path, sampled at its
    rate from the DAQ clock's first instant on (sensor order)."""
    topics: dict[str, TopicRecord] = {}
    sos_cache: dict[tuple[float, int], np.ndarray] = {}
    for name, spec in sensors.items():
        if name not in physical:
            raise ValueError(f"sensor {name!r} has no physical signal in the virtual lab")
        if name in omit:
            continue
        rate_hz = timing.channel_rate_hz(name)
        every = timing.every(rate_hz)
        idx = np.arange(g.daq_phase, g.n_rec + 1, every)
        key = (spec.antialias.cutoff_hz, spec.antialias.order)
        if key not in sos_cache:
            sos_cache[key] = spec.antialias.discrete_sos(g.h_s)
        reading = spec.acquire(physical[name], g.h_s, idx, rng_daq, sos=sos_cache[key])
        topics[DAQ_PREFIX + name] = TopicRecord(
            topic=DAQ_PREFIX + name, t0_ns=g.g0_ns + int(idx[0]) * g.h_ns,
            period_ns=every * g.h_ns, values=reading.volts, eng=reading.eng,
            unit=spec.unit, metadata=spec.channel_metadata(rate_hz),
            step_eng=spec.step_eng, clipped=reading.clipped,
            block_size=round(BLOCK_S * rate_hz),
        )  # fmt: skip
    return topics


def controller_topics(
    plan: TrialPlan, timing: DeviceTiming, g: Grid, u_ctrl_N: np.ndarray,
    feedback: Callable[[int], np.ndarray],
) -> dict[str, TopicRecord]:  # fmt: skip
    """The law's output (and, for the bang-bang laws, its switching function) at each
    controller sample instant; none when the actuator is locked.

    ``u_ctrl_N`` is the law's output at every controller sample; ``feedback(m)`` gives
    the first ``m`` of the controller's readings (noise and quantization included, one
    row a sample: displacements then velocities), from which ``v = b y`` is formed."""
    if plan.law.name == "none":
        return {}
    ctrl_period_ns = g.every_ctrl * g.h_ns
    n_ctrl_rec = g.n_rec // g.every_ctrl + 1
    ctrl_block = round(BLOCK_S * timing.controller_rate_hz)
    ctrl_md = {"unit": "kN", "sample_rate_hz": repr(float(timing.controller_rate_hz))}
    topics: dict[str, TopicRecord] = {}
    u_kN = u_ctrl_N[:n_ctrl_rec] / 1e3
    topics[FORCE_CMD_TOPIC] = TopicRecord(
        FORCE_CMD_TOPIC, g.g0_ns, ctrl_period_ns, u_kN, u_kN.copy(), "kN", ctrl_md,
        block_size=ctrl_block,
    )  # fmt: skip
    if plan.law.name in ("bang_bang", "modified_bang_bang"):
        y = feedback(n_ctrl_rec)
        b = plan.law.kernel_params(y.shape[1]).gain
        v_sw = y @ b
        sw_md = {"unit": "m", "sample_rate_hz": ctrl_md["sample_rate_hz"]}
        topics[SWITCHING_TOPIC] = TopicRecord(
            SWITCHING_TOPIC, g.g0_ns, ctrl_period_ns, v_sw, v_sw.copy(), "m", sw_md,
            block_size=ctrl_block,
        )  # fmt: skip
    return topics


def table_topic(timing: DeviceTiming, g: Grid, table: TableMotion) -> TopicRecord:
    """The table drive (g), at the table controller's instants inside the recording."""
    tab_rec = table.tab_idx <= g.n_rec
    drive_g = table.drive_tab[tab_rec] / G_M_S2
    return TopicRecord(
        TABLE_DRIVE_TOPIC, g.g0_ns + int(table.tab_idx[0]) * g.h_ns, g.every_tab * g.h_ns,
        drive_g, drive_g.copy(), "g",
        {"unit": "g", "sample_rate_hz": repr(float(timing.table_rate_hz))},
        block_size=round(BLOCK_S * timing.table_rate_hz),
    )  # fmt: skip


def truth_on_daq_instants(
    plan: TrialPlan, g: Grid, daq_idx: np.ndarray, table: TableMotion, m: Motion
) -> pd.DataFrame:
    """The truth table on the DAQ clock's instants (the fastest DAQ channel's;
    :mod:`pipeline.formats.truth`)."""
    t_daq_ns = g.g0_ns + daq_idx.astype(np.int64) * g.h_ns
    return trial_truth_table(
        t_s=(t_daq_ns - g.start_ns) * 1e-9,
        rel_disp_m=m.x[daq_idx],
        rel_vel_m_s=m.v[daq_idx],
        abs_acc_m_s2=m.abs_acc[daq_idx],
        control_force_N=m.force[daq_idx],
        base_acc_m_s2=base_acc(plan, table)[daq_idx],
        actuator_disp_m=m.x_act[daq_idx],
    )


def timing_facts(g: Grid, delay_steps: int) -> dict[str, int | float]:
    """The trial's timing as the truth records it: the grid's start and step (ns), the
    devices' phases and the controller's delay, in physics steps."""
    return {
        "grid_t0_ns": g.g0_ns,
        "physics_step_ns": g.h_ns,
        "daq_phase_steps": g.daq_phase,
        "table_phase_steps": g.tab_phase,
        "controller_phase_steps": 0,
        "start_grid_index": g.k_start,
        "actuator_delay_steps": delay_steps,
    }


def check_pretension(tendon_pretension_N: tuple[float, ...], n_tendons: int) -> None:
    """One pretension a tendon, or ``ValueError``."""
    if len(tendon_pretension_N) != n_tendons:
        raise ValueError(
            f"tendon_pretension_N has {len(tendon_pretension_N)} values for {n_tendons} tendons"
        )


def record_trial(
    sensors: Mapping[str, SensorSpec], physical: Mapping[str, np.ndarray], plan: TrialPlan,
    timing: DeviceTiming, g: Grid, table: TableMotion, motion: Motion, *,
    rng_daq: np.random.Generator, omit_channels: Collection[str], u_ctrl_N: np.ndarray,
    feedback: Callable[[int], np.ndarray], delay_steps: int,
) -> TrialRecording:  # fmt: skip
    """The trial as it is written: every DAQ channel through its sensor path
    (:func:`daq_topics`), the controller's outputs (:func:`controller_topics`), the table
    drive, the events, and the truth on the DAQ clock's instants."""
    topics = {
        **daq_topics(sensors, physical, timing, g, rng_daq, omit_channels),
        **controller_topics(plan, timing, g, u_ctrl_N, feedback),
        TABLE_DRIVE_TOPIC: table_topic(timing, g, table),
    }
    daq_idx = np.arange(g.daq_phase, g.n_rec + 1, g.every_daq)
    return TrialRecording(
        start_ns=g.start_ns, end_ns=g.end_ns, topics=topics,
        events=((g.start_ns, "start", ""), (g.end_ns, "stop", "")),
        truth=truth_on_daq_instants(plan, g, daq_idx, table, motion),
        timing=timing_facts(g, delay_steps),
    )  # fmt: skip


def write_trial(
    path: str | Path,
    rec: TrialRecording,
    metadata: Mapping[str, Mapping[str, str]],
    *,
    encoding: str = "protobuf",
) -> None:
    """Write a simulated trial in the raw format (file must not exist).

    ``metadata`` maps record names (``trial``, ``rig``, ``controller``) to their
    string fields; ``trial_end`` is written by the writer after the data.
    """
    with RawTrialWriter(path, encoding=encoding) as w:
        for name, md in metadata.items():
            w.add_metadata(name, dict(md))
        for topic, tr in rec.topics.items():
            w.add_channel(topic, dict(tr.metadata))
        streams = [
            BlockStream(tr.topic, tr.t0_ns, tr.period_ns, tr.values, tr.block_size)
            for tr in rec.topics.values()
        ]
        w.write_interleaved(streams, rec.events)
        w.end_trial("completed", "")


def started_at(t_ns: int) -> str:
    """ISO 8601 UTC of a lab-clock instant (for the ``trial`` record)."""
    return _iso_utc(t_ns)
