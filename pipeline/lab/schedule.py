"""The virtual lab's day schedule: read and validate ``configs/lab-*.toml``.

:func:`load_schedule` reads a schedule (a TOML path or its parsed mapping) into a
:class:`DaySchedule`: ``[day]`` (date, seeds, clock, operator, encoding, recording
margins), ``[controller]`` (rate, delay, actuator limit and the design: plant, weight Q,
``design_energy_weight``, ``min_gain_margin``, ``design_model``), ``[daq]`` (its rate,
``channel_rates_hz``, ``omit_channels``), ``[rig]`` (``kind``, :data:`RIG_KINDS`, the
lab's true analog velocity chain, :data:`VELOCITY_CHAIN_KEYS`, and the nominal rig;
:data:`~pipeline.physics.structure.NOMINAL_RIG` when absent or given only ``kind`` and
the chain's keys), ``[excitations.<key>]`` (a record, table white noise or actuator
noise) and ``[[trials]]`` in run order (an entry with ``repeat = n`` is n runs,
:func:`repeat_name`, ordered by ``[day] repeat_order``; docs/virtual-lab.md,
"Repeats"). An unknown key, a missing one or a value of the wrong type or range is a
:class:`~pipeline.config.ConfigError` naming it.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.config import ConfigError
from pipeline.lab.design import CATALOGUE_ACTUATOR
from pipeline.lab.rig import RigPerturbation
from pipeline.lab.trial import KIND_ACTUATOR_ID
from pipeline.physics.control import (
    BRACE_CANCELLING,
    MAX_SERIES_ORDER,
    check_command_formulation,
)
from pipeline.physics.design import DEFAULT_ENERGY_WEIGHT, WEIGHTS, LawSpec
from pipeline.physics.ground_motion import RECORDS
from pipeline.physics.simulate import VelocityChain
from pipeline.physics.structure import NOMINAL_RIG, RigParameters, Tendons

__all__ = [
    "MAX_REPEATS",
    "REPEAT_ORDERS",
    "RIG_KINDS",
    "VELOCITY_CHAIN_KEYS",
    "DaySchedule",
    "ExcitationConfig",
    "TrialConfig",
    "load_schedule",
    "only_trials",
    "repeat_name",
    "rig_daq_channels",
]

_NAME_RE = re.compile(r"^[a-z0-9][a-z0-9-]{0,60}$")
_LAWS = ("none", "lqr", "bang_bang", "modified_bang_bang")
_EXC_TYPES = ("record", "white_noise", "actuator_noise")


def _check_keys(table: Mapping[str, Any], allowed: Sequence[str], required: Sequence[str],
                where: str, src: str) -> None:  # fmt: skip
    for k in table:
        if k not in allowed:
            raise ConfigError(f"{src}: unknown key {where}.{k} (allowed: {', '.join(allowed)})")
    for k in required:
        if k not in table:
            raise ConfigError(f"{src}: missing key {where}.{k}")


def _num(table: Mapping[str, Any], key: str, where: str, src: str, *, positive: bool = True,
         default: float | None = None) -> float:  # fmt: skip
    if key not in table:
        if default is None:
            raise ConfigError(f"{src}: missing key {where}.{key}")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(f"{src}: {where}.{key} must be a finite number, got {v!r}")
    if positive and not v > 0:
        raise ConfigError(f"{src}: {where}.{key} must be > 0, got {v!r}")
    return float(v)


def _str(table: Mapping[str, Any], key: str, where: str, src: str, default: str | None = None
         ) -> str:  # fmt: skip
    if key not in table:
        if default is None:
            raise ConfigError(f"{src}: missing key {where}.{key}")
        return default
    v = table[key]
    if not isinstance(v, str):
        raise ConfigError(f"{src}: {where}.{key} must be a string, got {v!r}")
    return v


def _int(table: Mapping[str, Any], key: str, where: str, src: str, default: int | None = None
         ) -> int:  # fmt: skip
    if key not in table:
        if default is None:
            raise ConfigError(f"{src}: missing key {where}.{key}")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(f"{src}: {where}.{key} must be an integer, got {v!r}")
    return v


@dataclass(frozen=True)
class ExcitationConfig:
    """One excitation of the schedule (``[excitations.<key>]``)."""

    key: str
    type: str  # record | white_noise | actuator_noise
    label: str
    duration_s: float
    record: str = ""
    scale: float = 1.0
    target_peak_force_kN: float | None = None
    f_lo_hz: float = 0.0
    f_hi_hz: float = 0.0
    rms: float = 0.0  # white_noise: g; actuator_noise: mm
    #: white_noise: what the raised-cosine end tapers shape, ``"displacement"`` (the
    #: table starts and ends at rest: no drift, docs/long-runs.md) or
    #: ``"acceleration"`` (the drive before issue 13: its integral keeps the band-limited
    #: velocity's starting value and the table walks, 12 cm over the committed day's
    #: 60 s run; kept for that day, which was recorded with it).
    taper: str = "displacement"


@dataclass(frozen=True)
class TrialConfig:
    """One trial of the schedule (``[[trials]]``), in run order."""

    sequence: int
    name: str
    kind: str
    excitation: str
    law: str
    order: int | None = None
    operator: str = ""
    notes: str = ""
    #: A repeated entry (``repeat = n`` in ``[[trials]]``): the name of the group's first
    #: run (``repeat_of`` in the ``trial`` record, docs/raw-format.md), ``""`` otherwise.
    repeat_of: str = ""
    #: The run's number in its repeat group, 1 to n; 0 for a trial that is not repeated.
    repeat_index: int = 0

    @property
    def stem(self) -> str:
        return f"{self.sequence:02d}-{self.name}"

    @property
    def law_spec(self) -> LawSpec:
        return LawSpec(self.law, self.order)


@dataclass(frozen=True)
class DaySchedule:
    """A validated day schedule."""

    date: str
    seed: int
    rig_seed: int | None
    first_start_utc: str
    minutes_between_trials: float
    operator: str
    encoding: str
    controller_rate_hz: float
    controller_delay_samples: int
    actuator_limit_kN: float
    pre_start_s: float
    post_s: float
    design_plant: str
    design_weight: str
    design_actuator_bandwidth_hz: float
    design_actuator_delay_s: float
    design_substeps: int
    excitations: Mapping[str, ExcitationConfig]
    trials: tuple[TrialConfig, ...]
    source: str = "<dict>"
    min_gain_margin: float = 1.5
    design_energy_weight: float = DEFAULT_ENERGY_WEIGHT
    rig: RigParameters = NOMINAL_RIG
    damping_ratio_range: tuple[float, float] = RigPerturbation().damping_ratio_range
    #: What the laws are designed on: ``"nominal"`` (the rig record's nominal rig and the
    #: catalogue actuator) or ``"identified"`` (the model the pipeline identifies from
    #: the day's identification and actuator runs, written before the controlled trials,
    #: as a lab designs after its morning's identification).
    design_model: str = "nominal"
    #: ``[rig] kind`` (:data:`RIG_KINDS`): the idealised shear rig or the frame rig.
    rig_kind: str = "shear"
    #: ``controller.command_formulation``
    #: (:data:`~pipeline.physics.control.COMMAND_FORMULATIONS`): how the controller
    #: commands the piston from the law's force, recorded in the ``controller`` record.
    command_formulation: str = BRACE_CANCELLING
    #: ``[daq]``: the DAQ's rate, channels recorded at another rate, channels not recorded.
    daq_rate_hz: float = 1000.0
    channel_rates_hz: Mapping[str, float] = field(default_factory=dict)
    omit_channels: tuple[str, ...] = ()
    #: ``[rig] velocity_chain_lowpass_hz``, ``velocity_chain_lowpass_order``,
    #: ``velocity_differentiator_hz``: the lab's analog velocity chain as built (its
    #: electronics: true and known to the lab, so the laws are designed with it).
    velocity_chain: VelocityChain = field(default_factory=VelocityChain)
    #: ``[rig] record_velocity_chain``: write the chain into the ``floor<i>_vel``
    #: channel metadata (``chain_lowpass_hz``, ...; docs/raw-format.md), or not.
    record_velocity_chain: bool = True


DESIGN_MODELS = ("nominal", "identified")

_DAY_KEYS = ("date", "seed", "rig_seed", "first_start_utc", "minutes_between_trials",
             "operator", "encoding", "pre_start_s", "post_s", "repeat_order")  # fmt: skip
#: ``[day] repeat_order``: how the runs of repeated entries (``[[trials]] repeat``) are
#: ordered. ``"consecutive"`` (default): an entry's runs one after another;
#: ``"series"``: every entry once in the schedule's order, then the second runs of the
#: repeated entries in that order, then their third runs, ... (a slow drift of the rig
#: over the day then spreads over the laws instead of being confounded with one; the
#: first series keeps the sequence numbers of the schedule without repeats).
REPEAT_ORDERS = ("consecutive", "series")
_CTRL_KEYS = (
    "rate_hz",
    "delay_samples",
    "actuator_limit_kN",
    "design_plant",
    "design_weight",
    "design_actuator_bandwidth_hz",
    "design_actuator_delay_s",
    "design_substeps",
    "min_gain_margin",
    "design_energy_weight",
    "design_model",
    "command_formulation",
)
_EXC_KEYS = {
    "record": ("type", "label", "record", "scale", "duration_s", "target_peak_force_kN"),
    "white_noise": ("type", "label", "f_lo_hz", "f_hi_hz", "rms_g", "duration_s", "taper"),
    "actuator_noise": ("type", "label", "f_lo_hz", "f_hi_hz", "rms_mm", "duration_s"),
}
#: ``[rig] kind``: the rig the day runs on. ``"shear"`` (the default): the idealised rig
#: inside the pipeline's model class (:mod:`pipeline.lab.rig`, :mod:`pipeline.lab.trial`);
#: ``"frame"``: the frame rig written independently of the pipeline's models
#: (:mod:`pipeline.lab.frame_rig`, :mod:`pipeline.lab.frame_trial`; docs/virtual-lab.md).
RIG_KINDS = ("shear", "frame")
_RIG_KEYS = ("stories", "masses_kg", "story_stiffness_kN_per_m", "damping_ratios",
             "damping_ratio_range", "n_tendons", "tendon_angle_deg",
             "tendon_stiffness_kN_per_m", "control_floor", "story_height_m")  # fmt: skip
#: ``[rig]`` keys of the lab's true analog velocity chain (:class:`DaySchedule`
#: ``velocity_chain``, ``record_velocity_chain``; docs/virtual-lab.md): allowed with
#: either kind, and, like ``kind``, not part of the nominal rig.
VELOCITY_CHAIN_KEYS = ("velocity_chain_lowpass_hz", "velocity_chain_lowpass_order",
                       "velocity_differentiator_hz", "record_velocity_chain")  # fmt: skip
_DAQ_KEYS = ("rate_hz", "channel_rates_hz", "omit_channels")
#: The DAQ's and the controller's allowed rates (Hz): whole Hz, so that every device's
#: period is a whole number of ns on the lab's physics grid.
DAQ_RATE_RANGE_HZ = (200.0, 5000.0)
CONTROLLER_RATE_RANGE_HZ = (200.0, 2000.0)
#: DAQ channels a schedule may not omit (the table's motion is every trial's input).
REQUIRED_CHANNELS = ("base_acc", "base_disp")
_TRIAL_KEYS = ("name", "kind", "excitation", "law", "order", "operator", "notes", "repeat")
#: ``[[trials]] repeat``: at most this many runs of one entry.
MAX_REPEATS = 20


def repeat_name(name: str, index: int) -> str:
    """The name of run ``index`` (1-based) of a repeated entry: ``name`` for the first,
    ``name-r<index>`` after it (``el-centro-lqr``, ``el-centro-lqr-r2``, ...)."""
    return name if index == 1 else f"{name}-r{index}"


def _read(config: str | os.PathLike[str] | Mapping[str, Any]) -> tuple[Mapping[str, Any], str]:
    """The parsed schedule and its source's name (for messages)."""
    if isinstance(config, Mapping):
        return config, "<dict>"
    p = Path(config)
    src = str(p)
    if not p.is_file():
        raise FileNotFoundError(f"lab schedule {p} does not exist")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8")), src
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{src}: not valid TOML: {exc}") from None


def _day_section(day: Mapping[str, Any], src: str) -> tuple[str, int, int | None, str, str]:
    """``[day]``: date, seed, rig seed, first start (ISO 8601 UTC) and encoding."""
    _check_keys(day, _DAY_KEYS, ("date", "seed"), "day", src)
    date = _str(day, "date", "day", src)
    try:
        dt.date.fromisoformat(date)
    except ValueError:
        raise ConfigError(f"{src}: day.date must be YYYY-MM-DD, got {date!r}") from None
    seed = _int(day, "seed", "day", src)
    rig_seed = _int(day, "rig_seed", "day", src) if "rig_seed" in day else None
    if seed < 0 or (rig_seed is not None and rig_seed < 0):
        raise ConfigError(f"{src}: day.seed and day.rig_seed must be >= 0")
    first = _str(day, "first_start_utc", "day", src, f"{date}T09:30:00Z")
    try:
        dt.datetime.fromisoformat(first.replace("Z", "+00:00"))
    except ValueError:
        raise ConfigError(f"{src}: day.first_start_utc is not ISO 8601: {first!r}") from None
    encoding = _str(day, "encoding", "day", src, "protobuf")
    if encoding not in ("protobuf", "json"):
        raise ConfigError(f"{src}: day.encoding must be protobuf or json, got {encoding!r}")
    return date, seed, rig_seed, first, encoding


def _num_list(table: Mapping[str, Any], key: str, src: str, n: int | None) -> tuple[float, ...]:
    v = table[key]
    if (
        not isinstance(v, list)
        or not v
        or any(isinstance(x, bool) or not isinstance(x, int | float) for x in v)
    ):
        raise ConfigError(f"{src}: rig.{key} must be a non-empty list of numbers, got {v!r}")
    if n is not None and len(v) not in ((1, n) if key == "damping_ratios" else (n,)):
        raise ConfigError(f"{src}: rig.{key} has {len(v)} entries for {n} stories")
    if not all(math.isfinite(x) and x > 0 for x in v):
        raise ConfigError(f"{src}: rig.{key} entries must be finite and > 0, got {v!r}")
    return tuple(float(x) for x in v)


def _rig_section(rig: Mapping[str, Any], src: str
                 ) -> tuple[RigParameters, tuple[float, float] | None]:  # fmt: skip
    """``[rig]``: the nominal rig (the ``rig`` record) and the true damping ratios' range."""
    allowed = (*_RIG_KEYS, "kind", *VELOCITY_CHAIN_KEYS)  # named in the message; read apart
    _check_keys(rig, allowed, ("masses_kg", "story_stiffness_kN_per_m"), "rig", src)
    masses = _num_list(rig, "masses_kg", src, None)
    n = len(masses)
    if not 1 <= n <= 8:
        raise ConfigError(f"{src}: rig.masses_kg: 1 to 8 stories, got {n}")
    if _int(rig, "stories", "rig", src, n) != n:
        raise ConfigError(f"{src}: rig.stories is {rig['stories']} but masses_kg has {n} entries")
    k = _num_list(rig, "story_stiffness_kN_per_m", src, n)
    nom = NOMINAL_RIG
    zeta = _num_list(rig, "damping_ratios", src, n) if "damping_ratios" in rig else (0.008,)
    zeta = zeta * n if len(zeta) == 1 else zeta
    zrange = _num_list(rig, "damping_ratio_range", src, 2) if "damping_ratio_range" in rig else None
    if zrange is not None and not zrange[0] <= zrange[1] < 1.0:
        raise ConfigError(f"{src}: rig.damping_ratio_range must be [lo, hi], lo <= hi < 1")
    if zrange is None and "damping_ratios" in rig:  # the true ratios: nominal -25 % to +25 %
        zrange = (0.75 * min(zeta), 1.25 * max(zeta))
    floor = _int(rig, "control_floor", "rig", src, nom.tendons.control_floor)
    if not 1 <= floor <= n:
        raise ConfigError(f"{src}: rig.control_floor must be in 1..{n}, got {floor}")
    n_tendons = _int(rig, "n_tendons", "rig", src, nom.tendons.n_tendons)
    if n_tendons < 1:
        raise ConfigError(f"{src}: rig.n_tendons must be >= 1, got {n_tendons}")
    angle = _num(rig, "tendon_angle_deg", "rig", src, positive=False,
                 default=nom.tendons.angle_deg)  # fmt: skip
    if not 0.0 <= angle < 90.0:
        raise ConfigError(f"{src}: rig.tendon_angle_deg must be in [0, 90), got {angle}")
    tendons = Tendons(
        n_tendons=n_tendons, angle_deg=angle, control_floor=floor,
        stiffness_N_per_m=_num(rig, "tendon_stiffness_kN_per_m", "rig", src,
                               default=nom.tendons.stiffness_N_per_m / 1e3) * 1e3,
    )  # fmt: skip
    params = RigParameters(
        masses_kg=masses, frame_story_stiffness_N_per_m=tuple(x * 1e3 for x in k),
        tendons=tendons, damping_ratios_tested=zeta,
        story_height_m=_num(rig, "story_height_m", "rig", src, default=nom.story_height_m),
    )  # fmt: skip
    return params, (zrange[0], zrange[1]) if zrange is not None else None


def _rig_kind(rig: Any, src: str) -> tuple[str, dict[str, Any]]:
    """``[rig] kind`` (default ``"shear"``) and the table's nominal-rig keys (all but
    ``kind`` and :data:`VELOCITY_CHAIN_KEYS`)."""
    if not isinstance(rig, Mapping):
        raise ConfigError(f"{src}: [rig] must be a table")
    kind = _str(rig, "kind", "rig", src, "shear")
    if kind not in RIG_KINDS:
        raise ConfigError(f"{src}: rig.kind must be one of {', '.join(RIG_KINDS)}, got {kind!r}")
    return kind, {k: v for k, v in rig.items() if k != "kind" and k not in VELOCITY_CHAIN_KEYS}


def _velocity_chain(rig: Mapping[str, Any], src: str) -> tuple[VelocityChain, bool]:
    """``[rig]``'s velocity chain (:data:`VELOCITY_CHAIN_KEYS`; the lab's 50 Hz
    2nd-order Butterworth and 100 Hz differentiator by default) and whether the
    velocity channels' metadata records it (default ``true``)."""
    d = VelocityChain()
    chain = VelocityChain(
        lowpass_hz=_num(rig, "velocity_chain_lowpass_hz", "rig", src, default=d.lowpass_hz),
        lowpass_order=_int(rig, "velocity_chain_lowpass_order", "rig", src, d.lowpass_order),
        differentiator_hz=_num(rig, "velocity_differentiator_hz", "rig", src,
                               default=d.differentiator_hz),
    )  # fmt: skip
    if not 1 <= chain.lowpass_order <= 8:
        raise ConfigError(
            f"{src}: rig.velocity_chain_lowpass_order must be 1..8, got {chain.lowpass_order}"
        )
    record = rig.get("record_velocity_chain", True)
    if not isinstance(record, bool):
        raise ConfigError(f"{src}: rig.record_velocity_chain must be true or false, got {record!r}")
    return chain, record


def _controller_section(ctrl: Mapping[str, Any], src: str) -> tuple[int, str, str, int]:
    """``[controller]``: delay (samples), design plant, design weight, design substeps."""
    _check_keys(ctrl, _CTRL_KEYS, (), "controller", src)
    delay = _int(ctrl, "delay_samples", "controller", src, 1)
    if delay < 0:
        raise ConfigError(f"{src}: controller.delay_samples must be >= 0, got {delay}")
    design_plant = _str(ctrl, "design_plant", "controller", src, "tendon")
    if design_plant not in ("tendon", "frame"):
        raise ConfigError(
            f"{src}: controller.design_plant must be 'tendon' or 'frame', got {design_plant!r}"
        )
    design_weight = _str(ctrl, "design_weight", "controller", src, "acceleration")
    if design_weight not in WEIGHTS:
        raise ConfigError(
            f"{src}: controller.design_weight must be one of {', '.join(sorted(WEIGHTS))}, "
            f"got {design_weight!r}"
        )
    design_substeps = _int(ctrl, "design_substeps", "controller", src, 4)
    if design_substeps < 1:
        raise ConfigError(f"{src}: controller.design_substeps must be >= 1")
    for key in ("min_gain_margin", "design_energy_weight"):
        if _num(ctrl, key, "controller", src, positive=False, default=0.0) < 0:
            raise ConfigError(f"{src}: controller.{key} must be >= 0, got {ctrl[key]!r}")
    return delay, design_plant, design_weight, design_substeps


def _rate(v: Any, where: str, lo_hi: tuple[float, float], src: str) -> float:
    """A device rate: a whole number of Hz in ``lo_hi`` whose period is a whole number of
    ns."""
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(f"{src}: {where} must be a number (Hz), got {v!r}")
    lo, hi = lo_hi
    if not lo <= v <= hi:
        raise ConfigError(f"{src}: {where} must be {lo:g} to {hi:g} Hz, got {v!r}")
    if v != round(v) or 1e9 % round(v) != 0:
        raise ConfigError(
            f"{src}: {where} must be a whole number of Hz with a whole-ns period, got {v!r}"
        )
    return float(v)


def rig_daq_channels(rig: RigParameters) -> tuple[str, ...]:
    """The DAQ channel names of a rig (docs/raw-format.md), as the virtual lab wires them."""
    names = ["base_disp", "base_acc"]
    for i in range(1, rig.n_stories + 1):
        names += [f"floor{i}_disp", f"floor{i}_acc", f"floor{i}_vel"]
    names.append("actuator_disp")
    names += [f"tendon{j}_force" for j in range(1, rig.tendons.n_tendons + 1)]
    names.append("actuator_cmd")
    return tuple(names)


def _daq_section(daq: Any, rig: RigParameters, src: str
                 ) -> tuple[float, dict[str, float], tuple[str, ...]]:  # fmt: skip
    """``[daq]``: the DAQ rate, per-channel rates and the channels not recorded."""
    if not isinstance(daq, Mapping):
        raise ConfigError(f"{src}: [daq] must be a table")
    _check_keys(daq, _DAQ_KEYS, (), "daq", src)
    rate = _rate(daq.get("rate_hz", 1000.0), "daq.rate_hz", DAQ_RATE_RANGE_HZ, src)
    names = rig_daq_channels(rig)
    per = daq.get("channel_rates_hz", {})
    if not isinstance(per, Mapping):
        raise ConfigError(f"{src}: daq.channel_rates_hz must be a table channel = rate_hz")
    rates: dict[str, float] = {}
    for name, v in per.items():
        if name not in names:
            raise ConfigError(
                f"{src}: daq.channel_rates_hz.{name}: not a channel of this rig "
                f"({', '.join(names)})"
            )
        rates[name] = _rate(v, f"daq.channel_rates_hz.{name}", DAQ_RATE_RANGE_HZ, src)
    omit = daq.get("omit_channels", [])
    if not isinstance(omit, list) or not all(isinstance(x, str) for x in omit):
        raise ConfigError(f"{src}: daq.omit_channels must be a list of channel names")
    for name in omit:
        if name not in names:
            raise ConfigError(
                f"{src}: daq.omit_channels: {name!r} is not a channel of this rig "
                f"({', '.join(names)})"
            )
        if name in REQUIRED_CHANNELS:
            raise ConfigError(
                f"{src}: daq.omit_channels: {name!r} cannot be omitted (the table's motion "
                "is every trial's input)"
            )
        if name in rates:
            raise ConfigError(f"{src}: daq.{name} is both omitted and given a rate")
    if len(set(omit)) != len(omit):
        raise ConfigError(f"{src}: daq.omit_channels lists a channel twice")
    fastest = max([rate, *rates.values()])
    for name, r in {"rate_hz": rate, **{f"channel_rates_hz.{k}": v for k, v in rates.items()}
                    }.items():  # fmt: skip
        if round(fastest) % round(r):
            raise ConfigError(
                f"{src}: daq.{name} = {r:g} Hz does not divide the fastest DAQ rate "
                f"{fastest:g} Hz (every channel samples off one DAQ clock)"
            )
    return rate, rates, tuple(omit)


def _command_formulation(ctrl: Mapping[str, Any], src: str) -> str:
    """``controller.command_formulation``: ``brace_cancelling`` (default) or ``paper``."""
    name = _str(ctrl, "command_formulation", "controller", src, BRACE_CANCELLING)
    try:
        return check_command_formulation(name, f"{src}: controller.command_formulation")
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _design_model(ctrl: Mapping[str, Any], src: str) -> str:
    """``controller.design_model``: ``nominal`` (default) or ``identified``."""
    model = _str(ctrl, "design_model", "controller", src, "nominal")
    if model not in DESIGN_MODELS:
        raise ConfigError(
            f"{src}: controller.design_model must be one of {', '.join(DESIGN_MODELS)}, "
            f"got {model!r}"
        )
    return model


#: ``[excitations.<key>] taper`` of a white-noise excitation (:class:`ExcitationConfig`).
WHITE_NOISE_TAPERS = ("displacement", "acceleration")


def _excitation(key: str, ex: Any, src: str) -> ExcitationConfig:
    """``[excitations.<key>]``."""
    where = f"excitations.{key}"
    if not isinstance(ex, Mapping):
        raise ConfigError(f"{src}: {where} must be a table")
    etype = _str(ex, "type", where, src)
    if etype not in _EXC_TYPES:
        raise ConfigError(f"{src}: {where}.type must be one of {_EXC_TYPES}, got {etype!r}")
    _check_keys(ex, _EXC_KEYS[etype], ("type", "label", "duration_s"), where, src)
    kw: dict[str, Any] = {
        "key": key, "type": etype, "label": _str(ex, "label", where, src),
        "duration_s": _num(ex, "duration_s", where, src),
    }  # fmt: skip
    if etype == "record":
        rec = _str(ex, "record", where, src)
        if rec not in RECORDS and Path(rec).suffix.lower() not in (".at2", ".csv"):
            raise ConfigError(
                f"{src}: {where}.record {rec!r} is neither a record key "
                f"({', '.join(RECORDS)}) nor an .AT2/.csv path"
            )
        kw["record"] = rec
        kw["scale"] = _num(ex, "scale", where, src)
        if "target_peak_force_kN" in ex:
            kw["target_peak_force_kN"] = _num(ex, "target_peak_force_kN", where, src)
    else:
        kw["f_lo_hz"] = _num(ex, "f_lo_hz", where, src, positive=False)
        kw["f_hi_hz"] = _num(ex, "f_hi_hz", where, src)
        if kw["f_lo_hz"] < 0 or kw["f_lo_hz"] >= kw["f_hi_hz"]:
            raise ConfigError(f"{src}: {where} needs 0 <= f_lo_hz < f_hi_hz")
        kw["rms"] = _num(ex, "rms_g" if etype == "white_noise" else "rms_mm", where, src)
        if etype == "white_noise":
            kw["taper"] = _str(ex, "taper", where, src, "displacement")
            if kw["taper"] not in WHITE_NOISE_TAPERS:
                raise ConfigError(
                    f"{src}: {where}.taper must be one of {WHITE_NOISE_TAPERS}, got {kw['taper']!r}"
                )
    return ExcitationConfig(**kw)


#: The excitation types each trial kind may use.
_KIND_EXCITATIONS = {
    "identification": ("white_noise", "record"),
    "earthquake": ("record",),
    KIND_ACTUATOR_ID: ("actuator_noise",),
}


def _repeats(tr: Mapping[str, Any], kind: str, where: str, src: str) -> int:
    """``[[trials]] repeat``: the number of runs of the entry (1 without the key)."""
    n = _int(tr, "repeat", where, src, 1)
    if not 1 <= n <= MAX_REPEATS:
        raise ConfigError(f"{src}: {where}.repeat must be 1..{MAX_REPEATS}, got {n}")
    if n > 1 and kind != "earthquake":
        raise ConfigError(f"{src}: {where}.repeat: only earthquake trials are repeated")
    return n


def _trial_runs(
    entry: int, tr: Any, excitations: Mapping[str, ExcitationConfig],
    earlier_names: Sequence[str], src: str,
) -> list[TrialConfig]:  # fmt: skip
    """The runs of ``[[trials]]`` entry number ``entry`` (from 1): one, or ``repeat`` of
    them (:func:`repeat_name`), numbered later (:func:`_in_run_order`)."""
    one = _trial(entry, tr, excitations, earlier_names, src, where=f"trials[{entry}]")
    n = _repeats(tr, one.kind, f"trials[{entry}]", src)
    if n == 1:
        return [one]
    runs: list[TrialConfig] = []
    for i in range(1, n + 1):
        name = repeat_name(one.name, i)
        if i > 1 and name in earlier_names:
            raise ConfigError(f"{src}: trials[{entry}]: repeat {i}'s name {name!r} is used twice")
        runs.append(dataclasses.replace(one, name=name, repeat_of=one.name, repeat_index=i))
    return runs


def _in_run_order(entries: Sequence[Sequence[TrialConfig]], order: str) -> tuple[TrialConfig, ...]:
    """Every entry's runs in run order (``[day] repeat_order``, :data:`REPEAT_ORDERS`),
    numbered from 1."""
    if order == "consecutive":
        runs = [r for e in entries for r in e]
    else:
        depth = max(len(e) for e in entries)
        runs = [e[k] for k in range(depth) for e in entries if k < len(e)]
    return tuple(dataclasses.replace(r, sequence=i) for i, r in enumerate(runs, start=1))


def _trial(
    sequence: int, tr: Any, excitations: Mapping[str, ExcitationConfig],
    earlier_names: Sequence[str], src: str, where: str = "",
) -> TrialConfig:  # fmt: skip
    """``[[trials]]`` entry ``where`` (default ``trials[<sequence>]``), of sequence number
    ``sequence`` (from 1), after the trials named ``earlier_names``."""
    where = where or f"trials[{sequence}]"
    if not isinstance(tr, Mapping):
        raise ConfigError(f"{src}: {where} must be a table")
    _check_keys(tr, _TRIAL_KEYS, ("name", "kind", "excitation", "law"), where, src)
    name = _str(tr, "name", where, src)
    if not _NAME_RE.match(name):
        raise ConfigError(
            f"{src}: {where}.name {name!r} must be lower-case letters, digits and '-'"
        )
    if name in earlier_names:
        raise ConfigError(f"{src}: {where}.name {name!r} is used twice")
    kind = _str(tr, "kind", where, src)
    if kind not in _KIND_EXCITATIONS:
        raise ConfigError(f"{src}: {where}.kind {kind!r} is not a trial kind of docs/raw-format.md")
    exc_key = _str(tr, "excitation", where, src)
    if exc_key not in excitations:
        raise ConfigError(f"{src}: {where}.excitation {exc_key!r} is not in [excitations]")
    etype = excitations[exc_key].type
    if etype not in _KIND_EXCITATIONS[kind]:
        raise ConfigError(f"{src}: {where}: a {kind} trial cannot use a {etype} excitation")
    law = _str(tr, "law", where, src)
    if law not in _LAWS:
        raise ConfigError(f"{src}: {where}.law must be one of {_LAWS}, got {law!r}")
    if law != "none" and kind != "earthquake":
        raise ConfigError(f"{src}: {where}: a {kind} trial runs with law 'none'")
    if law != "none" and excitations[exc_key].target_peak_force_kN is None:
        raise ConfigError(
            f"{src}: {where}: law {law!r} needs excitations.{exc_key}.target_peak_force_kN"
        )
    order: int | None = None
    if law == "modified_bang_bang":
        order = _int(tr, "order", where, src)
        if not 1 <= order <= MAX_SERIES_ORDER:
            raise ConfigError(f"{src}: {where}.order must be 1..{MAX_SERIES_ORDER}, got {order}")
    elif "order" in tr:
        raise ConfigError(f"{src}: {where}.order is only for law 'modified_bang_bang'")
    return TrialConfig(
        sequence=sequence, name=name, kind=kind, excitation=exc_key, law=law, order=order,
        operator=_str(tr, "operator", where, src, ""), notes=_str(tr, "notes", where, src, ""),
    )  # fmt: skip


def load_schedule(config: str | os.PathLike[str] | Mapping[str, Any]) -> DaySchedule:
    """Read and validate a schedule (a TOML path, or the parsed TOML as a mapping)."""
    raw, src = _read(config)
    _check_keys(raw, ("day", "controller", "daq", "rig", "excitations", "trials"),
                ("day", "excitations", "trials"), "<top>", src)  # fmt: skip
    day = raw["day"]
    date, seed, rig_seed, first, encoding = _day_section(day, src)
    ctrl = raw.get("controller", {})
    delay, design_plant, design_weight, design_substeps = _controller_section(ctrl, src)
    excitations = {key: _excitation(key, ex, src) for key, ex in raw["excitations"].items()}
    rig, zrange, rig_kind = NOMINAL_RIG, None, "shear"
    chain, record_chain = _velocity_chain({}, src)
    if "rig" in raw:
        rig_kind, nominal_keys = _rig_kind(raw["rig"], src)
        chain, record_chain = _velocity_chain(raw["rig"], src)
        if nominal_keys:  # a [rig] table with only `kind` keeps the lab's nominal rig
            rig, zrange = _rig_section(nominal_keys, src)
    daq_rate, channel_rates, omit = _daq_section(raw.get("daq", {}), rig, src)
    ctrl_rate = _rate(ctrl.get("rate_hz", 500.0), "controller.rate_hz",
                      CONTROLLER_RATE_RANGE_HZ, src)  # fmt: skip
    entries: list[list[TrialConfig]] = []
    for entry, tr in enumerate(raw["trials"], start=1):
        names = [t.name for e in entries for t in e]
        entries.append(_trial_runs(entry, tr, excitations, names, src))
    if not entries:
        raise ConfigError(f"{src}: the schedule has no trials")
    repeat_order = _str(day, "repeat_order", "day", src, "consecutive")
    if repeat_order not in REPEAT_ORDERS:
        raise ConfigError(
            f"{src}: day.repeat_order must be one of {', '.join(REPEAT_ORDERS)}, "
            f"got {repeat_order!r}"
        )
    trials = _in_run_order(entries, repeat_order)
    return DaySchedule(
        date=date, seed=seed, rig_seed=rig_seed, first_start_utc=first,
        minutes_between_trials=_num(day, "minutes_between_trials", "day", src, default=15.0),
        operator=_str(day, "operator", "day", src, ""), encoding=encoding,
        controller_rate_hz=ctrl_rate,
        controller_delay_samples=delay,
        actuator_limit_kN=_num(ctrl, "actuator_limit_kN", "controller", src, default=4.0),
        pre_start_s=_num(day, "pre_start_s", "day", src, default=2.0),
        post_s=_num(day, "post_s", "day", src, default=3.0),
        design_plant=design_plant,
        design_weight=design_weight,
        design_actuator_bandwidth_hz=_num(ctrl, "design_actuator_bandwidth_hz", "controller",
                                          src, default=CATALOGUE_ACTUATOR.bandwidth_hz),
        design_actuator_delay_s=_num(ctrl, "design_actuator_delay_s", "controller", src,
                                     positive=False, default=CATALOGUE_ACTUATOR.delay_s),
        design_substeps=design_substeps,
        excitations=excitations, trials=trials, source=src,
        min_gain_margin=_num(ctrl, "min_gain_margin", "controller", src, positive=False,
                             default=1.5),
        design_energy_weight=_num(ctrl, "design_energy_weight", "controller", src,
                                  positive=False, default=DEFAULT_ENERGY_WEIGHT),
        rig=rig, damping_ratio_range=zrange or RigPerturbation().damping_ratio_range,
        design_model=_design_model(ctrl, src),
        daq_rate_hz=daq_rate, channel_rates_hz=channel_rates, omit_channels=omit,
        rig_kind=rig_kind, command_formulation=_command_formulation(ctrl, src),
        velocity_chain=chain, record_velocity_chain=record_chain,
    )  # fmt: skip


def only_trials(schedule: DaySchedule, names: Sequence[str]) -> DaySchedule:
    """The schedule with only the trials named ``names`` (``[[trials]] name``), each
    keeping its sequence number, stem and start slot (``shaketable lab --trials``): for
    instance a day of the identification runs alone. Controllers are designed only for
    the controlled trials kept. Raises :class:`ConfigError` naming an unknown name, or
    when none is given."""
    wanted = [str(n) for n in names]
    known = [tr.name for tr in schedule.trials]
    unknown = [n for n in wanted if n not in known]
    if unknown:
        raise ConfigError(
            f"{schedule.source}: no trial named {', '.join(unknown)} (the schedule has "
            f"{', '.join(known)})"
        )
    if not wanted:
        raise ConfigError(f"{schedule.source}: no trial named to keep")
    kept = tuple(tr for tr in schedule.trials if tr.name in wanted)
    return dataclasses.replace(schedule, trials=kept)
