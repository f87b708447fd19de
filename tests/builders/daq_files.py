"""DAQ files for the importer's tests: a raw trial written out the way other DAQ
software writes it, by those formats' own libraries, and the channel map that imports it.

- :func:`read_raw_recording` reads a raw ``.mcap`` file exactly (every topic's blocks,
  decoded with the protobuf library's own message class or :mod:`json`, not with the
  ingest): records, channel metadata, values as stored, events.
- :func:`export_trial` writes one recording as CSV/TSV (``pandas.DataFrame.to_csv``),
  NI TDMS (``nptdms.TdmsWriter``, waveform channels), MATLAB v5
  (``scipy.io.savemat``, structs of vectors) or MATLAB v7.3 (an HDF5 file laid out as
  MATLAB writes one: the 512-byte MAT header in the user block, ``MATLAB_class``
  attributes, structs as groups with ``MATLAB_fields``, arrays column-major), with
  values in volts or in engineering units.
- :func:`export_devices_tdms` writes one recording as DAQmx writes a test: a TDMS
  file a device (DAQ, controller, table), each with its own ``wf_start_time``.
- :func:`export_csv_daq` (``;``, decimal commas, a units row) and
  :func:`export_mat73_daq` (a struct a device, fields named from the DAQ's labels)
  write one recording as commercial DAQ software exports a test.
- :func:`channel_map` builds the TOML map (a dict, :func:`write_channel_map`) that
  imports those files back, from the recordings' own metadata.

Names in the files differ from the raw format's on purpose (``"floor1_acc [V]"``,
``DAQ/floor1_acc``, ``daq.data`` column 3, ...): the map does the naming.

Usage::

    rec = read_raw_recording(raw / "03-el-centro-none.mcap")
    src = export_trial(rec, tmp / "03-el-centro-none.csv", "csv", "engineering")
    write_channel_map(tmp / "map.toml", channel_map([rec], "csv", "engineering", [src.name]))
"""

from __future__ import annotations

import datetime as dt
import json
import re
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.formats.raw import (
    DAQ_PREFIX,
    ENCODING_PROTOBUF,
    EVENTS_TOPIC,
    FORCE_CMD_TOPIC,
    SWITCHING_TOPIC,
    TABLE_DRIVE_TOPIC,
    sample_block_message_class,
)

#: Export formats and their file suffixes.
SUFFIX = {"csv": ".csv", "tsv": ".tsv", "tdms": ".tdms", "mat5": ".mat", "mat73": ".mat"}

_NON_DAQ_NAME = {
    FORCE_CMD_TOPIC: "force_cmd",
    SWITCHING_TOPIC: "switching",
    TABLE_DRIVE_TOPIC: "drive",
}
_DEVICE = {FORCE_CMD_TOPIC: "controller", SWITCHING_TOPIC: "controller", TABLE_DRIVE_TOPIC: "table"}


@dataclass(frozen=True)
class RecordedTopic:
    """One sample-block topic as stored: values at ``t0_ns + k period_ns``."""

    topic: str
    metadata: Mapping[str, str]
    t0_ns: int
    period_ns: int
    values: np.ndarray

    @property
    def name(self) -> str:
        if self.topic.startswith(DAQ_PREFIX):
            return self.topic[len(DAQ_PREFIX) :]
        return _NON_DAQ_NAME[self.topic]

    @property
    def daq(self) -> bool:
        return self.topic.startswith(DAQ_PREFIX)

    @property
    def t_ns(self) -> np.ndarray:
        return self.t0_ns + self.period_ns * np.arange(self.values.size, dtype=np.int64)

    def engineering(self) -> np.ndarray:
        """DAQ: ``(volts - offset_v) sensitivity``; other topics: as stored."""
        if not self.daq:
            return self.values
        return (self.values - float(self.metadata["offset_v"])) * float(
            self.metadata["sensitivity"]
        )


@dataclass(frozen=True)
class RawRecording:
    """A raw trial file, read exactly: records, topics in channel order, events."""

    path: Path
    records: Mapping[str, Mapping[str, str]]
    topics: Mapping[str, RecordedTopic]
    events: tuple[tuple[int, str, str], ...]

    @property
    def start_ns(self) -> int:
        return next(t for t, ev, _ in self.events if ev == "start")

    def device(self, topic: str) -> str:
        """The time group of a topic: ``daq`` (the grid most DAQ channels share),
        ``controller``, ``table``, or the DAQ channel's own name."""
        if topic in _DEVICE:
            return _DEVICE[topic]
        grids = Counter(
            (t.t0_ns, t.period_ns, t.values.size) for t in self.topics.values() if t.daq
        )
        main = grids.most_common(1)[0][0]
        t = self.topics[topic]
        return "daq" if (t.t0_ns, t.period_ns, t.values.size) == main else t.name


def read_raw_recording(path: Path) -> RawRecording:
    """Every record, topic and event of a raw file (no lost or repeated blocks)."""
    from mcap.reader import make_reader

    cls = sample_block_message_class()
    blocks: dict[str, list[tuple[int, int, int, np.ndarray]]] = {}
    events: list[tuple[int, str, str]] = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        channels = {c.topic: dict(c.metadata) for c in summary.channels.values()}
        records = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for _, channel, msg in reader.iter_messages(log_time_order=False):
            if channel.topic == EVENTS_TOPIC:
                d = json.loads(msg.data)
                events.append((msg.log_time, d["event"], d["text"]))
                continue
            if channel.message_encoding == ENCODING_PROTOBUF:
                m = cls.FromString(msg.data)
                t0, per, seq, vals = m.t0_ns, m.period_ns, m.seq, np.array(m.values, float)
            else:
                d = json.loads(msg.data)
                t0, per, seq = d["t0_ns"], d["period_ns"], d["seq"]
                vals = np.array(d["values"], float)
            blocks.setdefault(channel.topic, []).append((seq, t0, per, vals))
    topics = {}
    for topic, md in channels.items():
        if topic == EVENTS_TOPIC:
            continue
        bl = sorted(blocks[topic], key=lambda b: b[0])
        assert [b[0] for b in bl] == list(range(len(bl))), f"{path}: {topic} lost blocks"
        topics[topic] = RecordedTopic(
            topic, md, bl[0][1], bl[0][2], np.concatenate([b[3] for b in bl])
        )
    return RawRecording(Path(path), records, topics, tuple(sorted(events)))


# ------------------------------------------------------------------ naming


def iso_ns(t_ns: int) -> str:
    """ISO 8601 UTC with 9 decimals of a lab-clock instant."""
    s, ns = divmod(int(t_ns), 1_000_000_000)
    base = dt.datetime.fromtimestamp(s, tz=dt.UTC).strftime("%Y-%m-%dT%H:%M:%S")
    return f"{base}.{ns:09d}Z"


def _rel_s(rec: RawRecording, t: RecordedTopic) -> np.ndarray:
    return (t.t_ns - rec.start_ns) / 1e9


def _unit_label(t: RecordedTopic, units: str) -> str:
    return "V" if (t.daq and units == "volts") else t.metadata["unit"]


def _values(t: RecordedTopic, units: str) -> np.ndarray:
    return t.values if units == "volts" else t.engineering()


def _sources(rec: RawRecording, fmt: str, units: str) -> dict[str, dict[str, Any]]:
    """topic -> the map keys naming its array and time in a ``fmt`` export."""
    out: dict[str, dict[str, Any]] = {}
    daq_main = [t for t in rec.topics.values() if t.daq and rec.device(t.topic) == "daq"]
    for t in rec.topics.values():
        dev = rec.device(t.topic)
        if fmt in ("csv", "tsv"):
            out[t.topic] = {"source": f"{t.name} [{_unit_label(t, units)}]", "time": f"t_{dev} [s]"}
        elif fmt == "tdms":
            group = "DAQ" if t.daq else dev.capitalize()
            out[t.topic] = {"source": f"{group}/{t.name}"}
        elif fmt == "mat5":
            out[t.topic] = {"source": f"{'daq' if t.daq else dev}.{t.name}", "time": f"time.{dev}"}
        elif dev == "daq":  # mat73: the DAQ's matrix, one column a channel
            out[t.topic] = {"source": "daq.data", "column": daq_main.index(t), "time": "daq.t"}
        elif t.daq:  # a DAQ channel on a grid of its own: a one-column matrix
            var = f"daq_{t.name}"
            out[t.topic] = {"source": f"{var}.values", "column": 0, "time": f"{var}.t"}
        else:
            out[t.topic] = {"source": f"{dev}.{t.name}", "time": f"{dev}.t"}
    return out


# ------------------------------------------------------------------ writers


def tdms_timestamps(t_ns: np.ndarray) -> Any:
    """Lab-clock instants (ns since the Unix epoch) as a TDMS timestamp array (seconds
    since 1904 and 2**-64 fractions, each the smallest at or after the instant), for
    ``nptdms.ChannelObject``: its writer truncates datetime64 data to microseconds."""
    from nptdms.timestamp import TimestampArray

    arr = np.zeros(len(t_ns), dtype=[("second_fractions", "<u8"), ("seconds", "<i8")])
    for i, n in enumerate(int(v) for v in t_ns):
        s, r = divmod(n, 1_000_000_000)
        arr[i] = (-((-r << 64) // 1_000_000_000), s + 2_082_844_800)
    return TimestampArray(arr)


def tdms_timestamp(t_ns: int) -> Any:
    """One lab-clock instant as a TDMS timestamp property value (``wf_start_time``),
    the smallest at or after the instant (read back to the ns)."""
    from nptdms.timestamp import TdmsTimestamp

    arr = tdms_timestamps(np.array([t_ns], dtype=np.int64))
    return TdmsTimestamp(int(arr["seconds"][0]), int(arr["second_fractions"][0]))


#: What a DAQ engineer calls the raw format's channels in the DAQ software.
DAQ_LABELS = {
    "base_disp": "LVDT base", "base_acc": "ACC base", "actuator_disp": "LVDT actuator",
    "actuator_cmd": "Actuator command", "tendon1_force": "Load cell T1",
    "tendon2_force": "Load cell T2",
    **{f"floor{i}_{q}": f"{label} {i}F" for i in range(1, 10)
       for q, label in (("disp", "LVDT"), ("acc", "ACC"), ("vel", "VEL"))},
}  # fmt: skip
#: Device -> (TDMS group, channel labels of its topics).
DEVICE_LABELS = {
    "controller": ("Controller", {FORCE_CMD_TOPIC: "u_cmd", SWITCHING_TOPIC: "v"}),
    "table": ("Table", {TABLE_DRIVE_TOPIC: "drive"}),
}


def export_devices_tdms(rec: RawRecording, folder: Path) -> list[Path]:
    """Write ``rec`` as DAQmx writes a test: one TDMS file a device
    (``<stem>-daq.tdms``, ``-controller``, ``-table``), a group per device, waveform
    channels with the device's own ``wf_start_time`` (lab clock, to the ns),
    ``wf_start_offset = 0``, ``wf_increment``, ``wf_samples``, ``unit_string`` (DAQ
    channels in volts) and ``NI_ChannelName``; channel names as :data:`DAQ_LABELS`."""
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    by_device: dict[str, list[Any]] = {}
    for t in rec.topics.values():
        device = "daq" if t.daq else _DEVICE[t.topic]
        group, label = ("DAQ", DAQ_LABELS[t.name]) if t.daq else (
            DEVICE_LABELS[device][0], DEVICE_LABELS[device][1][t.topic]
        )  # fmt: skip
        props = {
            "wf_start_time": tdms_timestamp(t.t0_ns),
            "wf_start_offset": 0.0,
            "wf_increment": t.period_ns / 1e9,
            "wf_samples": int(t.values.size),
            "unit_string": "V" if t.daq else t.metadata["unit"],
            "NI_ChannelName": label,
        }
        objs = by_device.setdefault(device, [GroupObject(group)])
        objs.append(ChannelObject(group, label, t.values, properties=props))
    paths = []
    for device, objs in by_device.items():
        path = Path(folder) / f"{rec.path.stem}-{device}.tdms"
        with TdmsWriter(path) as w:
            w.write_segment([RootObject(properties={"name": path.stem}), *objs])
        paths.append(path)
    return paths


def _by_device(rec: RawRecording) -> dict[str, list[RecordedTopic]]:
    out: dict[str, list[RecordedTopic]] = {}
    for t in rec.topics.values():
        out.setdefault(rec.device(t.topic), []).append(t)
    return out


def _label(t: RecordedTopic) -> str:
    if t.daq:
        return DAQ_LABELS[t.name]
    return DEVICE_LABELS[_DEVICE[t.topic]][1][t.topic]


def export_mdf4(rec: RawRecording, path: Path) -> Path:
    """Write ``rec`` as an ASAM MDF4 file (asammdf's writer): a channel group a device
    (DAQ, controller, table), each channel named as :data:`DAQ_LABELS` with its unit
    (``V`` for DAQ channels, in volts), timestamps in seconds from the measurement's
    start time, which is the DAQ's first sample (to the us, as MDF headers are read)."""
    from asammdf import MDF, Signal

    start_ns = min(t.t0_ns for t in rec.topics.values()) // 1000 * 1000
    mdf = MDF(version="4.10")
    mdf.header.start_time = dt.datetime.fromtimestamp(start_ns // 10**9, tz=dt.UTC).replace(
        microsecond=(start_ns % 10**9) // 1000
    )
    for device, topics in _by_device(rec).items():
        stamps = (topics[0].t_ns - start_ns) / 1e9
        signals = [
            Signal(t.values, stamps, name=_label(t), unit="V" if t.daq else t.metadata["unit"])
            for t in topics
        ]
        mdf.append(signals, comment=device)
    mdf.save(path, overwrite=True)
    mdf.close()
    return Path(path)


def export_csv_daq(rec: RawRecording, path: Path, *, sep: str = ";", decimal: str = ",") -> Path:
    """Write ``rec`` as a commercial DAQ exports a test to CSV (``pandas.to_csv``):
    ``;``-separated with decimal commas, a units row under the names, each device's
    time column (seconds from the start event) before its channels, DAQ labels as
    :data:`DAQ_LABELS`, DAQ channels in volts; shorter devices padded with empty cells."""
    import pandas as pd

    cols: dict[str, pd.Series] = {}
    units: list[str] = []
    for device, topics in _by_device(rec).items():
        cols[f"Time {device}"] = pd.Series(_rel_s(rec, topics[0]))
        units.append("s")
        for t in topics:
            cols[_label(t)] = pd.Series(t.values)
            units.append("V" if t.daq else t.metadata["unit"])
    lines = pd.DataFrame(cols).to_csv(sep=sep, decimal=decimal, index=False).splitlines()
    lines.insert(1, sep.join(units))
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return Path(path)


def export_mat73_daq(rec: RawRecording, path: Path) -> Path:
    """Write ``rec`` as a MATLAB v7.3 file a test (:func:`write_mat73`): a struct a
    device (``daq``, ``controller``, ``table``) with its time vector ``t`` (seconds from
    the start event) and a field a channel, named from the DAQ's label (``ACC_3F``),
    DAQ channels in volts."""
    variables: dict[str, dict[str, np.ndarray]] = {}
    for device, topics in _by_device(rec).items():
        fields = variables.setdefault(device, {"t": _rel_s(rec, topics[0])})
        for t in topics:
            fields[re.sub(r"\W+", "_", _label(t))] = t.values
    write_mat73(path, variables)
    return Path(path)


def export_trial(rec: RawRecording, path: Path, fmt: str, units: str = "volts") -> Path:
    """Write ``rec`` as a ``fmt`` file (``csv``, ``tsv``, ``tdms``, ``mat5``,
    ``mat73``), DAQ values in ``units`` (``volts`` or ``engineering``); times in
    seconds from the start event."""
    path = Path(path)
    if fmt in ("csv", "tsv"):
        _write_csv(rec, path, units, "," if fmt == "csv" else "\t")
    elif fmt == "tdms":
        _write_tdms(rec, path, units)
    elif fmt == "mat5":
        _write_mat5(rec, path, units)
    elif fmt == "mat73":
        _write_mat73(rec, path, units)
    else:
        raise ValueError(f"unknown format {fmt!r}")
    return path


def _write_csv(rec: RawRecording, path: Path, units: str, sep: str) -> None:
    import pandas as pd

    src = _sources(rec, "csv", units)
    cols: dict[str, pd.Series] = {}
    for t in rec.topics.values():
        tcol = src[t.topic]["time"]
        if tcol not in cols:
            cols[tcol] = pd.Series(_rel_s(rec, t))
        cols[src[t.topic]["source"]] = pd.Series(_values(t, units))
    pd.DataFrame(cols).to_csv(path, sep=sep, index=False)


def _write_tdms(rec: RawRecording, path: Path, units: str) -> None:
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    src = _sources(rec, "tdms", units)
    objects: list[Any] = [RootObject(properties={"name": rec.path.stem})]
    groups: list[str] = []
    for t in rec.topics.values():
        group, channel = src[t.topic]["source"].split("/", 1)
        if group not in groups:
            groups.append(group)
            objects.append(GroupObject(group))
        props = {
            "wf_start_offset": float((t.t0_ns - rec.start_ns) / 1e9),
            "wf_increment": t.period_ns / 1e9,
            "wf_samples": int(t.values.size),
            "unit_string": _unit_label(t, units),
        }
        objects.append(ChannelObject(group, channel, _values(t, units), properties=props))
    with TdmsWriter(path) as w:
        w.write_segment(objects)


def _write_mat5(rec: RawRecording, path: Path, units: str) -> None:
    from scipy.io import savemat

    src = _sources(rec, "mat5", units)
    variables: dict[str, dict[str, np.ndarray]] = {}
    for t in rec.topics.values():
        var, field = src[t.topic]["source"].split(".")
        variables.setdefault(var, {})[field] = _values(t, units)
        tvar, tfield = src[t.topic]["time"].split(".")
        variables.setdefault(tvar, {}).setdefault(tfield, _rel_s(rec, t))
    savemat(path, variables, oned_as="column")


def _write_mat73(rec: RawRecording, path: Path, units: str) -> None:
    src = _sources(rec, "mat73", units)
    variables: dict[str, dict[str, np.ndarray]] = {}
    daq_cols: list[np.ndarray] = []
    for t in rec.topics.values():
        s = src[t.topic]
        var, field = s["source"].split(".")
        if s["source"] == "daq.data":
            daq_cols.append(_values(t, units))
        elif "column" in s:
            variables.setdefault(var, {})[field] = _values(t, units).reshape(-1, 1)
        else:
            variables.setdefault(var, {})[field] = _values(t, units)
        tvar, tfield = s["time"].split(".")
        variables.setdefault(tvar, {}).setdefault(tfield, _rel_s(rec, t))
    if daq_cols:
        variables["daq"]["data"] = np.column_stack(daq_cols)  # samples x channels
    write_mat73(path, variables)


def write_mat73(path: Path, variables: Mapping[str, Any]) -> None:
    """An HDF5 file laid out as MATLAB's ``save -v7.3`` writes it: the MAT header in a
    512-byte user block (text, subsystem offset, version 0x0200, ``IM``), doubles with
    ``MATLAB_class = "double"`` stored column-major (a MATLAB ``m x n`` array is an
    ``n x m`` dataset; a vector is a column, ``m x 1``), structs as groups with
    ``MATLAB_class = "struct"`` and ``MATLAB_fields``."""
    import h5py

    def put(parent: Any, name: str, value: Any) -> None:
        if isinstance(value, Mapping):
            g = parent.create_group(name)
            g.attrs.create("MATLAB_class", np.bytes_("struct"))
            fields = np.empty(len(value), dtype=object)
            for i, k in enumerate(value):
                fields[i] = np.array(list(k), dtype="S1")
            g.attrs.create("MATLAB_fields", fields, dtype=h5py.vlen_dtype(np.dtype("S1")))
            for k, v in value.items():
                put(g, k, v)
            return
        a = np.asarray(value, dtype=np.float64)
        a = a.reshape(-1, 1) if a.ndim == 1 else a  # MATLAB's column vector
        ds = parent.create_dataset(name, data=a.T)  # column-major
        ds.attrs.create("MATLAB_class", np.bytes_("double"))

    with h5py.File(path, "w", userblock_size=512) as f:
        for name, value in variables.items():
            put(f, name, value)
    text = (
        b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: "
        b"Sat Dec 12 10:00:00 2026 HDF5 schema 1.00 ."
    )
    header = text.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    with open(path, "r+b") as f:
        f.write(header.ljust(512, b"\x00"))


# ------------------------------------------------------------------ the map

_CAL_KEYS = ("quantity", "location", "frame", "unit", "sensitivity", "offset_v", "range_v")
_NUMBER_KEYS = ("sensitivity", "offset_v", "range_v", "lowpass_hz")


_DAQ_KEYS = (*_CAL_KEYS, "lowpass_hz", "lowpass_order", "adc_bits", "direction")


def _channel_table(t: RecordedTopic, src: Mapping[str, Any], units: str) -> dict[str, Any]:
    md = t.metadata
    table: dict[str, Any] = dict(src)
    own = ("unit",)
    if t.daq:
        table["source_units"] = units
        own = _DAQ_KEYS
    for k in own:
        if k not in md:
            continue
        v = md[k]
        table[k] = (
            float(v) if k in _NUMBER_KEYS else int(v) if k in ("lowpass_order", "adc_bits") else v
        )
    # the keys the map has no key of its own for (the velocity channels' chain_* ones),
    # as the file holds them, in its order
    extra = {k: v for k, v in md.items() if k not in own and k != "sample_rate_hz"}
    if extra:
        table["extra"] = extra
    return table


def channel_map(
    recordings: Sequence[RawRecording],
    fmt: str,
    units: str,
    file_names: Sequence[str],
    *,
    shared_rig: bool = True,
) -> dict[str, Any]:
    """The channel map importing ``recordings`` exported as ``fmt`` files named
    ``file_names`` (one a recording). Channels come from the first recording that has
    them; a trial whose channel metadata differs gets a ``[trials.channels]`` override;
    a topic some trial lacks is optional."""
    tables: dict[str, dict[str, Any]] = {}
    topics: dict[str, dict[str, Any]] = {}
    sources = [_sources(r, fmt, units) for r in recordings]
    for r, src in zip(recordings, sources, strict=True):
        for t in r.topics.values():
            target = tables if t.daq else topics
            key = t.name if t.daq else t.topic
            if key not in target:
                target[key] = _channel_table(t, src[t.topic], units)
    for key, table in [*tables.items(), *topics.items()]:
        topic = DAQ_PREFIX + key if key in tables else key
        if any(topic not in r.topics for r in recordings):
            table["optional"] = True
    rig = dict(recordings[0].records["rig"])
    same_rig = shared_rig and all(dict(r.records["rig"]) == rig for r in recordings)
    trials = []
    for r, src, name in zip(recordings, sources, file_names, strict=True):
        trial: dict[str, Any] = {
            "source": name,
            "out": r.path.name,
            "clock_zero": iso_ns(r.start_ns),
            "events": [
                {"t_s": (t - r.start_ns) / 1e9, "event": ev, "text": text}
                for t, ev, text in r.events
            ],
            "end_status": r.records.get("trial_end", {}).get("status", "completed"),
            "end_reason": r.records.get("trial_end", {}).get("reason", ""),
            "trial": dict(r.records["trial"]),
        }
        if not same_rig:
            trial["rig"] = dict(r.records["rig"])
        if "controller" in r.records:
            trial["controller"] = dict(r.records["controller"])
        overrides: dict[str, Any] = {}
        for t in r.topics.values():
            if t.daq:
                mine = _channel_table(t, src[t.topic], units)
                diff = {k: v for k, v in mine.items() if tables[t.name].get(k) != v}
                if diff:
                    overrides[t.name] = diff
        if overrides:
            trial["channels"] = overrides
        trials.append(trial)
    out: dict[str, Any] = {"encoding": "protobuf", "block_s": 0.25}
    if same_rig:
        out["rig"] = rig
    out["channels"] = tables
    if topics:  # in the lab's order: controller, then table
        order = list(_NON_DAQ_NAME)
        out["topics"] = {k: topics[k] for k in sorted(topics, key=order.index)}
    out["trials"] = trials
    return out


def write_csv_for_map(rec: RawRecording, spec: Any, folder: Path) -> list[Path]:
    """Write the CSV files a map's trial (a ``TrialSpec``) names, from ``rec``: each of
    its channels under the map's column names, volts or engineering units as the map
    says, times in the files' time (the map's start event at the recording's)."""
    import pandas as pd

    start_s = next(t for t, ev, _ in spec.events if ev == "start")
    cols: dict[str, dict[str, pd.Series]] = {alias: {} for alias in spec.files}
    for c in spec.channels:
        t = rec.topics.get(c.topic)
        if t is None:
            continue
        frame = cols[c.file]
        if c.time.time and c.time.time not in frame:
            frame[c.time.time] = pd.Series((t.t_ns - rec.start_ns) / 1e9 + start_s)
        values = t.engineering() if c.source_units == "engineering" else t.values
        frame[c.source] = pd.Series(values / c.source_scale)
    paths = []
    for alias, frame in cols.items():
        if frame:
            path = folder / spec.files[alias]
            pd.DataFrame(frame).to_csv(path, index=False)
            paths.append(path)
    return paths


def csv_day(
    raw_file: Path,
    folder: Path,
    edit_df: Callable[[Any], Any] | None = None,
    edit_map: Callable[[dict[str, Any]], None] | None = None,
    name: str = "01-none.csv",
) -> tuple[Path, Path]:
    """One raw trial exported as a CSV file in volts (``folder/name``, edited by
    ``edit_df`` on its DataFrame) and its channel map (``folder/map.toml``, edited by
    ``edit_map``); returns the map and the CSV file."""
    import pandas as pd

    rec = read_raw_recording(raw_file)
    src = export_trial(rec, Path(folder) / name, "csv", "volts")
    if edit_df is not None:
        edit_df(pd.read_csv(src)).to_csv(src, index=False)
    m = channel_map([rec], "csv", "volts", [src.name])
    if edit_map is not None:
        edit_map(m)
    return write_channel_map(Path(folder) / "map.toml", m), src


def write_channel_map(path: Path, data: Mapping[str, Any]) -> Path:
    """Write a channel map dict as TOML (tomli_w)."""
    import tomli_w

    Path(path).write_text(tomli_w.dumps(dict(data)), encoding="utf-8")
    return Path(path)


def export_day(
    raw_files: Sequence[Path], folder: Path, fmt: str, units: str = "volts"
) -> tuple[Path, list[Path]]:
    """Export every raw file as ``fmt`` into ``folder`` and write ``folder/map.toml``;
    returns the map and the source files."""
    folder.mkdir(parents=True, exist_ok=True)
    recs = [read_raw_recording(p) for p in raw_files]
    files = [export_trial(r, folder / (r.path.stem + SUFFIX[fmt]), fmt, units) for r in recs]
    m = write_channel_map(
        folder / "map.toml", channel_map(recs, fmt, units, [f.name for f in files])
    )
    return m, files
