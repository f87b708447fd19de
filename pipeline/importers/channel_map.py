"""The channel map: how a DAQ's files become the lab's raw trial files (docs/import.md).

A TOML file with, at the top level:

- ``encoding`` ("protobuf" | "json", the sample blocks' encoding) and ``block_s``
  (seconds of samples a block, 0.25 as the lab's devices write);
- ``[csv]``: :class:`~pipeline.importers.csv_text.CsvOptions` (``delimiter``,
  ``header_row``, ``units_row``, ``skip_rows``, ``comment``, ``decimal``, ``encoding``,
  per-file ``[csv.files."<glob>"]``);
- ``calibration`` (a sheet), ``calibration_from`` (an earlier raw day), ``source`` /
  ``sources`` (file-name templates, :mod:`~pipeline.importers.templates`);
- ``[rig]``, ``[trial]``, ``[controller]``: keys shared by every trial's metadata
  records (``[controller]`` only for trials with a control law);
- ``[channel_defaults]``: keys shared by every ``[channels.<name>]``;
- ``[channels.<name>]``: one DAQ channel, topic ``/daq/<name>`` (:class:`ChannelEntry`);
- ``[topics."<topic>"]``: ``/controller/force_cmd``, ``/controller/switching`` or
  ``/table/drive`` (engineering units: ``source``, ``unit``, time base);
- ``[[trials]]``: one raw file each (:class:`TrialEntry`), with its ``[trials.trial]``,
  ``[trials.rig]``, ``[trials.controller]`` records and, optionally,
  ``[trials.channels.<name>]`` / ``[trials.topics."<topic>"]`` overrides.

:func:`load_channel_map` checks every table's keys and types with
:func:`pipeline.config.from_dict`, resolves each trial's channels (defaults, channel,
trial override, in that order) and runs the ingest's own metadata checks
(:mod:`pipeline.ingest.metadata`) on the records and channel metadata the raw file will
hold, so that a map the ingest would refuse is refused here, before any file is read.
Every error is a :class:`~pipeline.config.ConfigError` naming the map file, the table
(the channel) and the key.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pipeline.config import ConfigError, from_dict
from pipeline.data import UNIT_TO_SI
from pipeline.formats.raw import (
    ADC_BITS_KEY,
    DAQ_PREFIX,
    DAQ_QUANTITIES,
    FORCE_CMD_TOPIC,
    FORMAT_VERSION,
    META_CONTROLLER,
    META_RIG,
    META_TRIAL,
    SWITCHING_TOPIC,
    TABLE_DRIVE_TOPIC,
    required_daq_channels,
)
from pipeline.importers.calibration import (
    CalibrationRow,
    calibration_for,
    raw_day_calibrations,
    read_calibration_sheet,
)
from pipeline.importers.crop import MarkerCrop, cut_name
from pipeline.importers.csv_text import CsvOptions, checked_csv_options
from pipeline.importers.names import DAQ_NAME, name_metadata, unknown_channel
from pipeline.importers.records import parse_iso_ns, record_strings, value_string
from pipeline.importers.templates import fill_templates, todo_keys

__all__ = [
    "BLOCK_S",
    "NON_DAQ_TOPICS",
    "SOURCE_SUFFIXES",
    "SOURCE_UNITS",
    "TIME_UNITS",
    "ChannelEntry",
    "ChannelMap",
    "ChannelSpec",
    "CsvOptions",
    "EventEntry",
    "TimeBase",
    "TrialEntry",
    "TrialSpec",
    "load_channel_map",
    "parse_iso_ns",
    "record_strings",
    "todo_keys",
]

#: Seconds of samples in one block: the lab's devices write one block per 0.25 s
#: (``pipeline.lab.trial.BLOCK_S``; a lost block is a 0.25 s gap).
BLOCK_S = 0.25

#: How the values in a source file are stated: ``volts`` (what the ADC read; written as
#: is) or ``engineering`` (calibrated: converted back to volts with the channel's
#: sensitivity and offset, and quantized when ``adc_bits`` is given).
SOURCE_UNITS = ("volts", "engineering")

#: The topics other than DAQ channels a map may fill (values in engineering units).
NON_DAQ_TOPICS = (FORCE_CMD_TOPIC, SWITCHING_TOPIC, TABLE_DRIVE_TOPIC)

#: Source file suffix -> format (the reader :func:`pipeline.importers.readers.read_arrays`
#: picks; a ``.mat`` file is told v5 from v7.3 or plain HDF5 by its header).
SOURCE_SUFFIXES: Mapping[str, str] = {
    ".csv": "csv",
    ".tsv": "tsv",
    ".tab": "tsv",
    ".txt": "tsv",
    ".tdms": "tdms",
    ".mat": "mat",
    ".h5": "hdf5",
    ".hdf5": "hdf5",
    ".parquet": "parquet",
    ".mf4": "mdf",
    ".mdf": "mdf",
}

#: A time array's unit -> seconds (``time_unit``; timestamps are the lab clock itself).
TIME_UNITS: Mapping[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: A unit in a time array's name, ``Time (ms)``, ``t [us]``, ``time_ms``.
_NAMED_TIME_UNIT = re.compile(r"(?:[(\[]\s*(s|ms|us|µs|ns)\s*[)\]]|_(s|ms|us|ns))\s*$")

_FRAMES = ("absolute", "relative")
_LOCATION = re.compile(r"^(base|actuator|floor[1-9][0-9]*|tendon[1-9][0-9]*)$")
_CHANNEL_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_OUT_NAME = re.compile(r"^[0-9]{2,}-[A-Za-z0-9._-]+\.mcap$")


# ------------------------------------------------------------------ TOML tables


@dataclass(frozen=True)
class ChannelEntry:
    """One ``[channels.<name>]`` / ``[topics."<topic>"]`` table (or the defaults, or a
    trial's override): every key optional here; :func:`_resolve_channel` says which a
    resolved channel needs.

    ``source`` names the array in the file: a CSV/TSV column, ``group/channel`` in a
    TDMS file, a variable or struct field path (``daq.floor1_acc``) in a MAT file.
    ``column``: the 0-based column of a 2-D MAT array (samples down the rows).
    ``source_scale`` multiplies the source values first (``1e-3`` for mV, ``100`` for
    m -> cm). The time base is ``rate_hz`` (+ ``t0_s``, source time of the first
    sample) or ``time`` (a time array in seconds, or timestamps, in the same file);
    a TDMS channel without either uses its ``wf_start_offset``/``wf_increment`` (and
    ``wf_start_time``, where it is set). ``time_unit``: the unit of a time array of
    numbers (``s`` default, ``ms``, ``us``, ``ns``).
    ``extra``: further channel metadata keys written as they are (strings).
    ``optional``: a channel missing from a source file is left out (not an error).
    ``zero = "quiet"``: each trial's ``offset_v`` is the mean of the channel's volts
    before the start event (the quiet window), not a number of the map.
    """

    source: str | None = None
    file: str | None = None
    column: int | None = None
    source_units: Literal["volts", "engineering"] | None = None
    source_scale: float | None = None
    quantity: str | None = None
    location: str | None = None
    frame: str | None = None
    unit: str | None = None
    sensitivity: float | None = None
    offset_v: float | None = None
    zero: Literal["quiet"] | None = None
    range_v: float | None = None
    adc_bits: int | None = None
    rate_hz: float | None = None
    time: str | None = None
    time_unit: Literal["s", "ms", "us", "ns"] | None = None
    t0_s: float | None = None
    lowpass_hz: float | None = None
    lowpass_order: int | None = None
    direction: int | str | None = None
    optional: bool | None = None
    extra: dict[str, Any] | None = None


#: The keys a ``[topics."<topic>"]`` table may hold (engineering units, no calibration).
_TOPIC_KEYS = frozenset(
    {"source", "file", "column", "source_scale", "unit", "rate_hz", "time", "time_unit", "t0_s"}
    | {"optional", "extra"}
)


@dataclass(frozen=True)
class EventEntry:
    """One entry of a trial's ``events`` list (source time, seconds)."""

    t_s: float
    event: Literal["start", "stop", "abort", "marker"]
    text: str = ""


@dataclass(frozen=True)
class TrialEntry:
    """One ``[[trials]]`` table.

    ``source``: the file holding the channels without a ``file`` key; ``sources``:
    further files by alias (a channel's ``file``). ``out``: the raw file's name
    (``NN-name.mcap``; default the source's stem, prefixed with the sequence if it has
    no ``NN-``). ``start_s``/``stop_s``: the start and stop events, source time;
    ``events``: more (``{t_s, event, text}``). ``clock_zero``: the lab clock of source
    time zero (ISO 8601 UTC with up to 9 decimals, or integer ns since the epoch;
    default the trial record's ``started_at``). ``crop_s`` (files' time) or
    ``marker``: the part of a continuous recording that is this trial
    (:mod:`pipeline.importers.crop`).
    """

    source: str | None = None
    sources: dict[str, str] | None = None
    out: str | None = None
    start_s: float | None = None
    stop_s: float | None = None
    events: tuple[EventEntry, ...] = ()
    clock_zero: str | int | None = None
    end_status: Literal["completed", "aborted"] = "completed"
    end_reason: str = ""
    trial: dict[str, Any] | None = None
    rig: dict[str, Any] | None = None
    controller: dict[str, Any] | None = None
    channels: dict[str, Any] | None = None
    topics: dict[str, Any] | None = None
    crop_s: tuple[float, float] | None = None
    marker: MarkerCrop | None = None


@dataclass(frozen=True)
class _MapFile:
    encoding: Literal["protobuf", "json"] = "protobuf"
    block_s: float = BLOCK_S
    csv: CsvOptions = field(default_factory=CsvOptions)
    rig: dict[str, Any] | None = None
    trial: dict[str, Any] | None = None
    controller: dict[str, Any] | None = None
    channel_defaults: dict[str, Any] | None = None
    channels: dict[str, Any] | None = None
    topics: dict[str, Any] | None = None
    trials: tuple[dict[str, Any], ...] = ()
    calibration: str | None = None
    calibration_from: str | None = None
    source: str | None = None
    sources: dict[str, str] | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.block_s) and 0.001 <= self.block_s <= 10.0):
            raise ValueError(f"block_s must lie within 0.001..10 s, got {self.block_s}")


# ------------------------------------------------------------------ resolved map


@dataclass(frozen=True)
class TimeBase:
    """How a channel's sample instants are found (exactly one of ``rate_hz``, ``time``;
    neither: the file's own, e.g. a TDMS waveform); ``time_unit_s``: seconds per unit of
    a time array of numbers."""

    rate_hz: float | None = None
    time: str | None = None
    t0_s: float = 0.0
    time_unit_s: float = 1.0


@dataclass(frozen=True)
class ChannelSpec:
    """One topic of a trial, resolved: where its values are and what the file says.

    ``metadata`` is the channel metadata as the raw file will hold it, without
    ``sample_rate_hz`` (known once the time base is read). ``table`` names the map
    table it came from, for error messages (``[channels.floor1_acc]``).
    """

    name: str
    topic: str
    table: str
    source: str
    file: str  # alias of the trial's file ("" = the trial's ``source``)
    column: int | None
    source_units: str  # volts | engineering (non-DAQ topics: engineering)
    source_scale: float
    time: TimeBase
    optional: bool
    metadata: Mapping[str, str]
    sensitivity: float = 1.0
    offset_v: float = 0.0
    range_v: float = 0.0
    adc_bits: int | None = None
    zero_from_quiet: bool = False

    @property
    def daq(self) -> bool:
        return self.topic.startswith(DAQ_PREFIX)


@dataclass(frozen=True)
class TrialSpec:
    """One trial of the map, resolved: its files, records, channels and events.

    ``events`` are ``(t_s, event, text)`` in source time; ``clock_zero_ns`` is the lab
    clock (ns since the epoch) of source time zero. ``where`` names the trial in error
    messages (``[[trials]] 3 (03-el-centro.csv)``).
    """

    index: int
    where: str
    files: Mapping[str, str]
    out: str
    records: Mapping[str, Mapping[str, str]]
    channels: tuple[ChannelSpec, ...]
    clock_zero_ns: int
    events: tuple[tuple[float, str, str], ...]
    end_status: str
    end_reason: str
    #: aliases of files named by the map's ``sources`` template whose channels are all
    #: optional: a trial without such a file (an uncontrolled trial's controller log)
    #: imports without it
    optional_files: frozenset[str] = frozenset()
    #: the window of the files' time that is this trial (``crop_s``), or the marker
    crop_s: tuple[float, float] | None = None
    marker: MarkerCrop | None = None

    @property
    def trial_id(self) -> str:
        return self.records[META_TRIAL]["trial_id"]


@dataclass(frozen=True)
class ChannelMap:
    """A validated channel map (:func:`load_channel_map`)."""

    path: Path
    encoding: str
    block_s: float
    csv: CsvOptions
    trials: tuple[TrialSpec, ...]


# ------------------------------------------------------------------ helpers


def _table(value: Any, where: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected a table, got {value!r}")
    return value


def _entry(table: Any, where: str, topic: bool = False) -> ChannelEntry:
    data = _table(table, where)
    if topic:
        bad = sorted(set(data) - _TOPIC_KEYS)
        if bad:
            raise ConfigError(
                f"{where}: key {bad[0]!r} does not apply to a controller or table topic "
                f"(engineering units; valid keys: {', '.join(sorted(_TOPIC_KEYS))})"
            )
    return from_dict(ChannelEntry, data, where)


def _merge(*entries: ChannelEntry) -> ChannelEntry:
    """Later entries' keys win; ``extra`` tables are merged key by key."""
    out: dict[str, Any] = {}
    extra: dict[str, Any] = {}
    for e in entries:
        for f in dataclasses.fields(e):
            v = getattr(e, f.name)
            if v is None:
                continue
            if f.name == "extra":
                extra.update(v)
            else:
                out[f.name] = v
    return ChannelEntry(**out, extra=extra or None)


# ------------------------------------------------------------------ channels


def _time_base(e: ChannelEntry, where: str) -> TimeBase:
    if e.rate_hz is not None and e.time is not None:
        raise ConfigError(f"{where}: give rate_hz or time, not both")
    if e.rate_hz is not None and not (math.isfinite(e.rate_hz) and e.rate_hz > 0):
        raise ConfigError(f"{where} rate_hz: must be > 0, got {e.rate_hz}")
    if e.time is not None and e.t0_s is not None:
        raise ConfigError(f"{where} t0_s: only with rate_hz (a time array states its own)")
    t0 = 0.0 if e.t0_s is None else e.t0_s
    if not math.isfinite(t0):
        raise ConfigError(f"{where} t0_s: must be finite, got {t0}")
    if e.time_unit is not None and e.time is None:
        raise ConfigError(f"{where} time_unit: only with time (the unit of the time array)")
    named = _NAMED_TIME_UNIT.search(e.time or "")
    if named:
        said = (named.group(1) or named.group(2)).replace("µs", "us")
        if e.time_unit is None and said != "s":
            raise ConfigError(
                f"{where} time: {e.time!r} is named in {said}, but times are read as seconds: "
                f'give time_unit = "{said}"'
            )
        if e.time_unit is not None and said != e.time_unit:
            raise ConfigError(
                f"{where} time_unit: {e.time_unit!r}, but the time array {e.time!r} is named "
                f"in {said}"
            )
    unit_s = TIME_UNITS[e.time_unit or "s"]
    return TimeBase(rate_hz=e.rate_hz, time=e.time, t0_s=t0, time_unit_s=unit_s)


def _require(e: ChannelEntry, where: str, *keys: str) -> None:
    for key in keys:
        if getattr(e, key) is None:
            raise ConfigError(f"{where}: missing key {key!r}")


def _daq_metadata(e: ChannelEntry, where: str) -> dict[str, str]:
    """The channel metadata (raw-format order) of a DAQ channel; checks the keys the
    ingest does not (quantity, location, frame, the filter given whole)."""
    _require(e, where, "quantity", "location", "frame", "unit", "sensitivity")
    if e.zero is None:
        _require(e, where, "offset_v")
    _require(e, where, "range_v")
    if e.quantity not in DAQ_QUANTITIES:
        raise ConfigError(f"{where} quantity: {e.quantity!r} is not one of {DAQ_QUANTITIES}")
    if e.frame not in _FRAMES:
        raise ConfigError(f"{where} frame: {e.frame!r} is not one of {_FRAMES}")
    if not _LOCATION.match(e.location or ""):
        raise ConfigError(
            f"{where} location: {e.location!r} is not base, actuator, floor<i> or tendon<j>"
        )
    if (e.lowpass_hz is None) != (e.lowpass_order is None):
        raise ConfigError(f"{where}: give lowpass_hz and lowpass_order together (or neither)")
    md = {
        "quantity": str(e.quantity),
        "location": str(e.location),
        "frame": str(e.frame),
        "unit": str(e.unit),
        "sensitivity": repr(float(e.sensitivity or 0.0)),
        "offset_v": repr(float(e.offset_v or 0.0)),
        "range_v": repr(float(e.range_v or 0.0)),
    }
    if e.lowpass_hz is not None:
        md["lowpass_hz"] = repr(float(e.lowpass_hz))
        md["lowpass_order"] = str(e.lowpass_order)
    if e.adc_bits is not None:
        md[ADC_BITS_KEY] = str(e.adc_bits)
    if e.direction is not None:
        d = str(e.direction).strip()
        md["direction"] = {"1": "+1", "+1": "+1", "-1": "-1"}.get(d, d)
    return md


def _check_with_ingest(
    map_path: Path, topic: str, md: Mapping[str, str], rate_hz: float | None, where: str
) -> None:
    """The ingest's own channel-metadata checks, on what the file will hold."""
    from pipeline.ingest.errors import IngestError
    from pipeline.ingest.metadata import checked_channel_info

    probe = dict(md)
    probe["sample_rate_hz"] = repr(rate_hz or 1.0)
    try:
        checked_channel_info(map_path, topic, probe)
    except IngestError as exc:
        raise ConfigError(f"{where}: {exc.problem}") from None


def _resolve_channel(
    map_path: Path, name: str, topic: str, e: ChannelEntry, where: str
) -> ChannelSpec:
    _require(e, where, "source", "unit")
    daq = topic.startswith(DAQ_PREFIX)
    if daq:
        md = _daq_metadata(e, where)
    else:
        md = {"unit": str(e.unit)}
        if e.source_units == "volts":
            raise ConfigError(f"{where} source_units: a {topic} topic is in engineering units")
    if e.unit not in UNIT_TO_SI and topic != SWITCHING_TOPIC:
        raise ConfigError(f"{where} unit: {e.unit!r} is not one of {sorted(UNIT_TO_SI)}")
    for key, value in (e.extra or {}).items():
        if key in md or key == "sample_rate_hz":
            raise ConfigError(f"{where} extra.{key}: is a key of its own (give it as {key})")
        md[str(key)] = value_string(value)
    _check_with_ingest(map_path, topic, md, e.rate_hz, where)
    units = e.source_units or ("volts" if daq else "engineering")
    scale = 1.0 if e.source_scale is None else e.source_scale
    if not (math.isfinite(scale) and scale != 0.0):
        raise ConfigError(f"{where} source_scale: must be finite and non-zero, got {scale}")
    if e.column is not None and e.column < 0:
        raise ConfigError(f"{where} column: must be >= 0, got {e.column}")
    return ChannelSpec(
        name=name,
        topic=topic,
        table=where,
        source=str(e.source),
        file=e.file or "",
        column=e.column,
        source_units=units,
        source_scale=scale,
        time=_time_base(e, where),
        optional=bool(e.optional),
        metadata=md,
        sensitivity=float(e.sensitivity or 1.0) if daq else 1.0,
        offset_v=float(e.offset_v or 0.0) if daq else 0.0,
        range_v=float(e.range_v or 0.0) if daq else 0.0,
        adc_bits=e.adc_bits if daq else None,
        zero_from_quiet=_quiet_zero(e, daq, units, where),
    )


def _quiet_zero(e: ChannelEntry, daq: bool, units: str, where: str) -> bool:
    """Whether the channel's offset comes from the quiet window (``zero = "quiet"``):
    DAQ channels in volts only, and no load cell (its rest reading holds the tendon's
    pretension, not its zero)."""
    if e.zero is None:
        return False
    if not daq or units != "volts":
        raise ConfigError(f'{where} zero: "quiet" only for DAQ channels in volts')
    if e.quantity == "force":
        raise ConfigError(
            f'{where} zero: "quiet" does not apply to a load cell: at rest it reads the '
            "tendon's pretension, which the pipeline needs (give offset_v, the unloaded zero)"
        )
    if e.offset_v is not None:
        raise ConfigError(f'{where}: give offset_v or zero = "quiet", not both')
    return True


def _channel_entries(
    mf: _MapFile, trial: TrialEntry, twhere: str, calibrated: Callable[[str], dict[str, Any]]
) -> list[tuple[str, str, ChannelEntry, str]]:
    """``(name, topic, merged entry, table)`` of every channel and topic of a trial: what
    the name says, ``[channel_defaults]``, ``[channels.<name>]``, the calibrations
    (``calibrated(name)``), the trial's override, later ones winning key by key."""
    defaults = _entry(mf.channel_defaults, "[channel_defaults]")
    channels = _table(mf.channels, "[channels]")
    topics = _table(mf.topics, "[topics]")
    over_ch = _table(trial.channels, f"{twhere} [trials.channels]")
    over_tp = _table(trial.topics, f"{twhere} [trials.topics]")
    for name in over_ch:
        if name not in channels:
            raise ConfigError(
                f"{twhere} [trials.channels.{name}]: no [channels.{name}] to override"
            )
    for topic in over_tp:
        if topic not in topics:
            raise ConfigError(f"{twhere} [trials.topics.{topic!r}]: no such [topics] entry")
    out = []
    for name, table in channels.items():
        where = f"[channels.{name}]"
        if not _CHANNEL_NAME.match(name):
            raise ConfigError(f"{where}: a channel name is lower case letters, digits and _")
        if not DAQ_NAME.match(name):
            raise ConfigError(f"{where}: {unknown_channel(name)}")
        cal = _entry(calibrated(name), f"{where} (calibration)")
        entry = _merge(_entry(name_metadata(name), where), defaults, _entry(table, where), cal)
        if name in over_ch:
            entry = _merge(entry, _entry(over_ch[name], f"{twhere} [trials.channels.{name}]"))
        out.append((name, DAQ_PREFIX + name, entry, where))
    for topic, table in topics.items():
        where = f'[topics."{topic}"]'
        if topic not in NON_DAQ_TOPICS:
            raise ConfigError(f"{where}: not one of {NON_DAQ_TOPICS} (DAQ channels: [channels])")
        entry = _entry(table, where, topic=True)
        if topic in over_tp:
            tw = f'{twhere} [trials.topics."{topic}"]'
            entry = _merge(entry, _entry(over_tp[topic], tw, topic=True))
        out.append((topic.rsplit("/", 1)[-1], topic, entry, where))
    return out


# ------------------------------------------------------------------ trials


def _records(map_path: Path, mf: _MapFile, t: TrialEntry, twhere: str) -> dict[str, dict[str, str]]:
    """The trial, rig and controller records, checked as the ingest checks them."""
    # imported here: the ingest package imports scipy.signal (seconds), and a map
    # refused before these checks is refused at once
    from pipeline.ingest.errors import IngestError
    from pipeline.ingest.metadata import parse_controller, parse_rig, parse_trial

    trial_md = {"format_version": FORMAT_VERSION, **record_strings(_table(mf.trial, "[trial]"))}
    trial_md.update(record_strings(_table(t.trial, f"{twhere} [trials.trial]")))
    rig_md = record_strings(_table(mf.rig, "[rig]"))
    rig_md.update(record_strings(_table(t.rig, f"{twhere} [trials.rig]")))
    try:
        meta = parse_trial(map_path, trial_md)
    except IngestError as exc:
        raise ConfigError(f"{twhere} [trials.trial] (with [trial]): {exc.problem}") from None
    try:
        rig = parse_rig(map_path, rig_md)
    except IngestError as exc:
        raise ConfigError(f"{twhere} [trials.rig] (with [rig]): {exc.problem}") from None
    records = {META_TRIAL: trial_md, META_RIG: rig_md}
    if meta.control_law == "none":
        if t.controller:
            raise ConfigError(f"{twhere} [trials.controller]: the trial's control_law is none")
        return records
    ctrl_md = {"law": meta.control_law, **record_strings(_table(mf.controller, "[controller]"))}
    ctrl_md.update(record_strings(_table(t.controller, f"{twhere} [trials.controller]")))
    try:
        parse_controller(map_path, ctrl_md, meta, rig.n_stories)
    except IngestError as exc:
        raise ConfigError(
            f"{twhere} [trials.controller] (with [controller]): {exc.problem}"
        ) from None
    records[META_CONTROLLER] = ctrl_md
    return records


def _events(t: TrialEntry, twhere: str) -> tuple[tuple[float, str, str], ...]:
    listed = [(e.t_s, e.event, e.text) for e in t.events]
    events: list[tuple[float, str, str]] = []
    if t.start_s is not None:
        events.append((t.start_s, "start", ""))
    elif not any(e[1] == "start" for e in listed) and t.marker is None:
        raise ConfigError(f"{twhere}: missing key 'start_s' (source time of the start event)")
    if t.stop_s is not None:
        if t.start_s is not None and t.stop_s <= t.start_s:
            raise ConfigError(f"{twhere} stop_s: {t.stop_s} is not after start_s {t.start_s}")
        events.append((t.stop_s, "stop", ""))
    events += listed
    for ts, _, _ in events:
        if not math.isfinite(ts):
            raise ConfigError(f"{twhere}: event times must be finite, got {ts}")
    return tuple(sorted(events, key=lambda e: e[0]))


def _files(t: TrialEntry, twhere: str) -> dict[str, str]:
    files = {"": t.source} if t.source else {}
    for alias, name in (t.sources or {}).items():
        if not isinstance(name, str) or not alias:
            raise ConfigError(f"{twhere} sources.{alias}: expected a file name, got {name!r}")
        files[alias] = name
    if not files:
        raise ConfigError(f"{twhere}: missing key 'source' (the DAQ file of this trial)")
    for alias, name in files.items():
        if Path(name).name != name or name in ("", ".", ".."):
            key = f"sources.{alias}" if alias else "source"
            raise ConfigError(f"{twhere} {key}: {name!r} must be a file name, not a path")
        if Path(name).suffix.lower() not in SOURCE_SUFFIXES:
            key = f"sources.{alias}" if alias else "source"
            raise ConfigError(
                f"{twhere} {key}: {name!r}: no reader for {Path(name).suffix or 'no suffix'!r} "
                f"files (readers: {', '.join(SOURCE_SUFFIXES)})"
            )
    return files


def _out_name(
    t: TrialEntry, files: Mapping[str, str], sequence: str, twhere: str, trial: str | None
) -> str:
    if t.out is not None:
        name = t.out
    elif trial is not None:  # the source from the map's template, or cut: NN-name.mcap
        name = f"{trial}.mcap"
    else:
        stem = re.sub(r"[^A-Za-z0-9._-]", "-", Path(next(iter(files.values()))).stem)
        numbered = re.match(r"^[0-9]{2,}-", stem)
        name = f"{stem}.mcap" if numbered else f"{int(sequence):02d}-{stem}.mcap"
    if not _OUT_NAME.match(name):
        raise ConfigError(
            f"{twhere} out: {name!r} is not a raw file name NN-name.mcap "
            "(docs/raw-format.md: letters, digits, . _ -)"
        )
    return name


def _clock_zero(t: TrialEntry, trial_md: Mapping[str, str], twhere: str) -> int:
    if isinstance(t.clock_zero, int):
        return t.clock_zero
    text, key = (
        (t.clock_zero, "clock_zero")
        if t.clock_zero is not None
        else (trial_md["started_at"], "[trials.trial] started_at (the default clock_zero)")
    )
    try:
        return parse_iso_ns(text)
    except ValueError as exc:
        raise ConfigError(f"{twhere} {key}: {exc}") from None


def _resolve_trial(
    map_path: Path, mf: _MapFile, index: int, table: Any, rows: Sequence[CalibrationRow]
) -> TrialSpec:
    probe = _table(table, f"[[trials]] {index + 1}")
    named = probe.get("trial", {}).get("name") if isinstance(probe.get("trial"), dict) else None
    label = probe.get("source") or probe.get("out") or named or ""
    twhere = f"[[trials]] {index + 1}" + (f" ({label})" if isinstance(label, str) and label else "")
    t = from_dict(TrialEntry, probe, twhere)
    records = _records(map_path, mf, t, twhere)
    trial_md = records[META_TRIAL]
    t, filled, main = fill_templates(mf.source, mf.sources, t, trial_md, twhere)
    files = _files(t, twhere)
    seq = int(trial_md["sequence"])
    ids = (str(seq), f"{seq:02d}", trial_md["trial_id"], trial_md.get("name", ""))
    date = trial_md.get("started_at", "")[:10]
    channels = []
    entries = _channel_entries(mf, t, twhere, lambda n: calibration_for(rows, n, ids, date))
    for name, topic, entry, where in entries:
        spec = _resolve_channel(map_path, name, topic, entry, where)
        if spec.file not in files and spec.optional:
            continue  # an optional channel from a file this trial does not have
        if spec.file not in files:
            raise ConfigError(
                f"{where} file: {spec.file!r} is not one of {twhere}'s sources "
                f"({', '.join(repr(a) for a in files if a) or 'none'})"
            )
        channels.append(spec)
    names = {c.name for c in channels if c.daq and not c.optional}
    n_stories = int(records[META_RIG]["n_stories"])
    for req in required_daq_channels(n_stories):
        if req not in names:
            raise ConfigError(
                f"[channels.{req}]: required for a {n_stories}-story rig (docs/raw-format.md)"
                f"{' and may not be optional' if any(c.name == req for c in channels) else ''}"
                f" ({twhere})"
            )
    optional_files = frozenset(
        a for a in filled if all(c.optional for c in channels if c.file == a)
    )
    return TrialSpec(
        index=index,
        where=twhere,
        files=files,
        out=_out_name(
            t,
            files,
            trial_md["sequence"],
            twhere,
            main or cut_name(t.crop_s, t.marker, trial_md, twhere),
        ),
        records=records,
        channels=tuple(channels),
        clock_zero_ns=_clock_zero(t, trial_md, twhere),
        events=_events(t, twhere),
        end_status=t.end_status,
        end_reason=t.end_reason,
        optional_files=optional_files,
        crop_s=t.crop_s,
        marker=t.marker,
    )


def _check_unique(trials: Sequence[TrialSpec]) -> None:
    seen_id: dict[str, str] = {}
    seen_out: dict[str, str] = {}
    for t in trials:
        if t.trial_id in seen_id:
            raise ConfigError(
                f"{t.where} [trials.trial] trial_id: {t.trial_id!r} is also {seen_id[t.trial_id]}'s"
            )
        if t.out in seen_out:
            raise ConfigError(f"{t.where} out: {t.out!r} is also {seen_out[t.out]}'s")
        seen_id[t.trial_id] = seen_out[t.out] = t.where


def _calibrations(map_path: Path, mf: _MapFile) -> tuple[CalibrationRow, ...]:
    """The rows of ``calibration_from`` (an earlier raw day) and then of the
    ``calibration`` sheet (so that the sheet's win), paths relative to the map."""
    rows: tuple[CalibrationRow, ...] = ()
    if mf.calibration_from is not None:
        rows += raw_day_calibrations(map_path.parent / mf.calibration_from)
    if mf.calibration is not None:
        rows += read_calibration_sheet(map_path.parent / mf.calibration)
    return rows


def load_channel_map(path: str | Path) -> ChannelMap:
    """Read and validate a channel map; :class:`ConfigError` names the file, the
    table (channel or trial) and the key."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"channel map not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"channel map {p} cannot be read: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    try:
        todo = todo_keys(data)
        if todo:
            raise ConfigError(
                f"{len(todo)} TODO left, first {todo[0]} (shaketable import --check "
                f"{p} lists them all)"
            )
        mf = from_dict(_MapFile, data, "[top level]")
        checked_csv_options(mf.csv)
        rows = _calibrations(p, mf)
        if not mf.channels:
            raise ConfigError("[channels]: the map has no DAQ channels")
        if not mf.trials:
            raise ConfigError("[[trials]]: the map has no trials")
        trials = tuple(_resolve_trial(p, mf, i, t, rows) for i, t in enumerate(mf.trials))
        _check_unique(trials)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    return ChannelMap(path=p, encoding=mf.encoding, block_s=mf.block_s, csv=mf.csv, trials=trials)
