"""``shaketable import --init``: a channel map drafted from the DAQ's files themselves
(docs/import.md), and ``import --check``: the ``TODO`` markers a map still holds.

:func:`inventory` lists a file's arrays with what the file says of them (TDMS
``NI_ChannelName``, ``unit_string``, ``wf_increment``, ``wf_start_time``; a MAT
struct's fields and a ``names`` cell for a matrix's columns; CSV headers and a units
row; HDF5 datasets and a ``names`` attribute; Parquet columns). :func:`draft_map` groups
the files into trials (by a leading number in their names, else one a file, in
order), guesses the raw channel each array is (:func:`~pipeline.importers.names.
guess_channel`: ``"ACC 3F"`` -> ``floor3_acc``) and writes the map's TOML text, with a
``TODO`` for what the files cannot know: the calibration, the rig record, the trials'
start and stop, excitation and controller records.
"""

from __future__ import annotations

import datetime as dt
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.formats.raw import FORCE_CMD_TOPIC, SWITCHING_TOPIC, TABLE_DRIVE_TOPIC
from pipeline.importers.csv_text import CsvOptions, csv_lines, split_cells
from pipeline.importers.errors import SourceError
from pipeline.importers.names import guess_channel, guess_time_unit, guess_topic
from pipeline.importers.readers import FORMATS, source_format
from pipeline.physics.control import COMMAND_FORMULATIONS

__all__ = ["ArrayInfo", "draft_map", "inventory", "sniff_csv", "source_files"]

#: Keys each control law's controller record needs (pipeline.ingest.metadata).
_LAW_KEYS = {
    "lqr": ("u_max_kN", "gain_K"),
    "bang_bang": ("u_max_kN", "switching_row"),
    "modified_bang_bang": ("u_max_kN", "switching_row", "order", "alpha"),
}
_UNITS = {FORCE_CMD_TOPIC: "kN", TABLE_DRIVE_TOPIC: "g", SWITCHING_TOPIC: "m"}


@dataclass(frozen=True)
class ArrayInfo:
    """One array of a source file: ``source`` (the map's name for it), ``label`` (the
    DAQ's own name), ``column`` (of a 2-D array), ``unit``, ``rate_hz`` and ``start_ns``
    (a TDMS waveform's), ``time_unit`` (``s``/``ms``/... if it is a time array), and
    ``timestamps`` (an array of lab-clock instants)."""

    source: str
    label: str
    column: int | None = None
    unit: str | None = None
    rate_hz: float | None = None
    start_ns: int | None = None
    time_unit: str | None = None
    timestamps: bool = False


def source_files(sources: Iterable[Path]) -> list[Path]:
    """The files named, and the files of a reader's suffix in the folders named, in
    order (a folder's sorted by name)."""
    out: list[Path] = []
    for p in sources:
        if p.is_dir():
            out += sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in FORMATS)
        elif p.is_file():
            source_format(p)  # an unknown suffix: refused
            out.append(p)
        else:
            raise FileNotFoundError(f"{p}: no such file or folder")
    if not out:
        raise FileNotFoundError("no source files (readers: " + ", ".join(FORMATS) + ")")
    return list(dict.fromkeys(out))


def _unit_of(label: str) -> str | None:
    m = re.search(r"[\[(]\s*([^\])]+?)\s*[\])]\s*$", label)
    return m.group(1) if m else None


def _tdms(path: Path) -> list[ArrayInfo]:
    from nptdms import TdmsFile

    from pipeline.importers.readers import tdms_start_ns

    out = []
    with TdmsFile.open(path, raw_timestamps=True) as f:
        for g in f.groups():
            for c in g.channels():
                p = c.properties
                inc = p.get("wf_increment")
                ts = c.data_type is not None and "Timestamp" in c.data_type.__name__
                out.append(ArrayInfo(
                    source=f"{g.name}/{c.name}", label=str(p.get("NI_ChannelName", c.name)),
                    unit=p.get("unit_string") or None, rate_hz=1.0 / inc if inc else None,
                    start_ns=tdms_start_ns(p.get("wf_start_time")),
                    time_unit=guess_time_unit(c.name) if not inc else None, timestamps=ts,
                ))  # fmt: skip
    return out


_NAMES_KEYS = ("names", "channel_names", "labels")


def _mdf(path: Path) -> list[ArrayInfo]:
    from asammdf import MDF

    from pipeline.importers.readers import read_mdf

    with MDF(path) as mdf:
        masters = set(mdf.masters_db.items())
        units = {
            n: mdf.get(n).unit or None
            for n, where in mdf.channels_db.items() if not set(where) <= masters
        }  # fmt: skip
    arrays = read_mdf(path, list(units))
    return [
        ArrayInfo(n, n, unit=units[n], rate_hz=1.0 / a.waveform[1] if a.waveform else None,
                  start_ns=a.start_ns)
        for n, a in arrays.items()
    ]  # fmt: skip


def _walk_mat(node: Any, prefix: str, out: list[ArrayInfo]) -> None:
    """The numeric arrays of a loaded MAT file (struct fields as paths); a matrix's
    columns named by a ``names`` cell beside it, else ``<field> <j>``."""
    if isinstance(node, Mapping):
        names = next((node[k] for k in _NAMES_KEYS if k in node), None)
        labels = [str(n) for n in np.atleast_1d(names)] if names is not None else []
        for key, value in node.items():
            if str(key).startswith("__") or key in _NAMES_KEYS:
                continue
            path = f"{prefix}.{key}" if prefix else str(key)
            arr = np.asarray(value) if not isinstance(value, Mapping) else None
            if arr is not None and arr.ndim == 2 and 1 not in arr.shape:
                cols = labels if len(labels) == arr.shape[1] else [
                    f"{key} {j}" for j in range(arr.shape[1])
                ]  # fmt: skip
                out.extend(ArrayInfo(path, n, column=j) for j, n in enumerate(cols))
            else:
                _walk_mat(value, path, out)
        return
    arr = np.asarray(node)
    if arr.dtype.kind in "fiub" and arr.size > 1:
        leaf = prefix.rsplit(".", 1)[-1]
        out.append(ArrayInfo(prefix, leaf, time_unit=guess_time_unit(leaf)))


def _hdf5(path: Path, version: str) -> list[ArrayInfo]:
    import h5py

    out: list[ArrayInfo] = []
    sep = "." if version == "7.3" else "/"

    def visit(name: str, obj: Any) -> None:
        if (
            not isinstance(obj, h5py.Dataset)
            or obj.dtype.kind not in "fiub"
            or name.startswith("#")
        ):
            return  # fmt: skip
        source = name.replace("/", sep)
        leaf = name.rsplit("/", 1)[-1]
        shape = obj.shape[::-1] if version == "7.3" else obj.shape
        names = obj.attrs.get("names", obj.attrs.get("channel_names"))
        if len(shape) == 2 and 1 not in shape:
            given = [] if names is None else list(names)
            labels = [n.decode() if isinstance(n, bytes) else str(n) for n in given]
            if len(labels) != shape[1]:
                labels = [f"{leaf} {j}" for j in range(shape[1])]
            out.extend(ArrayInfo(source, n, column=j) for j, n in enumerate(labels))
        else:
            unit, time_unit = _attr(obj, "unit"), guess_time_unit(leaf)
            out.append(ArrayInfo(source, leaf, unit=unit, time_unit=time_unit))

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return out


def _attr(obj: Any, key: str) -> str | None:
    v = obj.attrs.get(key, obj.attrs.get(key + "s"))
    return None if v is None else (v.decode() if isinstance(v, bytes) else str(v))


_NUMBER = re.compile(r"^[-+]?(\d+([.,]\d*)?|[.,]\d+)([eE][-+]?\d+)?$")


def sniff_csv(path: Path) -> dict[str, Any]:
    """The ``[csv]`` options a CSV/TSV file's first lines suggest: ``delimiter`` (the one
    whose header line is as wide as the data lines), ``header_row`` (the first line that
    wide), ``units_row`` (a non-numeric line below it), ``decimal`` (``","`` when the
    numbers have decimal commas), ``encoding`` (``cp1252`` when it is not UTF-8)."""
    raw = path.read_bytes()[:262144]
    out: dict[str, Any] = {}
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(raw) - 4:  # not a character cut at the end of the sample
            out["encoding"] = "cp1252"
        text = raw[: exc.start].decode("utf-8") if "encoding" not in out else raw.decode("cp1252")
    lines = text.removeprefix("\ufeff").splitlines()[:200]
    if len(raw) == 262144:
        lines = lines[:-1]  # cut by the sample
    filled = [line for line in lines if line.strip()]
    sample = filled[-min(20, max(1, len(filled) // 2)) :]
    for sep in ("\t", ";", ","):
        widths = [len(split_cells(line, sep)) for line in sample]
        data = max(set(widths), key=widths.count)
        names = [
            i for i, line in enumerate(lines)
            if len(cells := split_cells(line, sep)) == data
            and not all(_NUMBER.match(c) or not c for c in cells)
        ]  # fmt: skip
        if data > 1 and names:
            header = names[0]
            break
    else:
        return out
    out["delimiter"] = sep
    if header:
        out["header_row"] = header
    below = split_cells(lines[header + 1], sep) if header + 1 < len(lines) else []
    if below and not any(_NUMBER.match(c) for c in below):
        out["units_row"] = header + 1
    first = split_cells(sample[0], sep) if sample else []
    if sep != "," and any(re.match(r"^[-+]?\d*,\d+", c) for c in first):
        out["decimal"] = ","
    return out


def inventory(path: Path, csv: CsvOptions | None = None) -> list[ArrayInfo]:
    """The arrays of one source file, with what the file says of them."""
    fmt = source_format(path)
    try:
        if fmt in ("csv", "tsv"):
            opts = (csv or CsvOptions()).for_file(path.name)
            lines = csv_lines(path, opts, opts.delimiter or ("," if fmt == "csv" else "\t"))
            units = lines.units or ()
            found = []
            for i, n in enumerate(lines.names):
                unit = units[i] if i < len(units) and units[i] else _unit_of(n)
                time_unit = guess_time_unit(n)
                if time_unit is not None and unit in ("s", "ms", "us", "ns"):
                    time_unit = unit  # a units row's word over the name's
                found.append(ArrayInfo(n, n, unit=unit, time_unit=time_unit))
            return found
        if fmt == "tdms":
            return _tdms(path)
        if fmt == "mdf":
            return _mdf(path)
        if fmt == "parquet":
            import pyarrow.parquet as pq

            schema = pq.read_schema(path)
            return [
                ArrayInfo(n, n, unit=_unit_of(n), time_unit=guess_time_unit(n),
                          timestamps=str(schema.field(n).type).startswith("timestamp"))
                for n in schema.names
            ]  # fmt: skip
        from pipeline.importers.readers import mat_version

        version = "hdf5" if fmt == "hdf5" else mat_version(path)
        if version != "5":
            return _hdf5(path, version)
        from scipy.io import loadmat

        out: list[ArrayInfo] = []
        _walk_mat(loadmat(str(path), simplify_cells=True, appendmat=False), "", out)
        return out
    except SourceError:
        raise
    except Exception as exc:  # the libraries' own errors: a file they cannot read
        raise SourceError(path, f"cannot be read ({exc})") from None


# ------------------------------------------------------------------ trials


@dataclass(frozen=True)
class _Trial:
    sequence: int
    name: str
    main: Path
    others: Mapping[str, Path]  # alias -> file


def _trials(files: Sequence[Path], arrays: Mapping[Path, list[ArrayInfo]]) -> list[_Trial]:
    groups: dict[str, list[Path]] = {}
    for f in files:
        m = re.match(r"^(\d+)[-_ ]", f.name)
        groups.setdefault(m.group(1) if m else f.stem, []).append(f)
    trials = []
    for i, (key, group) in enumerate(groups.items()):
        daq = {f: sum(guess_channel(a.label) is not None for a in arrays[f]) for f in group}
        main = max(group, key=lambda f: daq[f])
        stems = [f.stem for f in group]
        prefix = os.path.commonprefix(stems) if len(stems) > 1 else ""  # noqa: RUF071
        prefix = prefix[: max(prefix.rfind("-"), prefix.rfind("_")) + 1] if len(stems) > 1 else ""
        others: dict[str, Path] = {}
        for f in group:
            if f != main:
                alias = re.sub(r"[^a-z0-9_]", "_", f.stem[len(prefix) :].lower()).strip("_")
                others[alias or f"file{len(others) + 2}"] = f
        name = main.stem
        if prefix:
            name = prefix.rstrip("-_")
        name = re.sub(r"^\d+[-_ ]", "", name) or name
        seq = int(key) if key.isdigit() else i + 1
        trials.append(_Trial(seq, re.sub(r"[^A-Za-z0-9._-]", "-", name), main, others))
    return trials


def _guess_kind_law(name: str) -> tuple[str, str]:
    n = name.lower()
    kind = (
        "actuator_identification" if "actuator" in n and ("id" in n or "test" in n)
        else "identification" if "noise" in n or n.endswith("-id") or "sweep" in n
        else "earthquake" if re.search(r"centro|corralitos|kobe|northridge|quake|eq", n)
        else "TODO"
    )  # fmt: skip
    law = (
        "lqr" if re.search(r"\blqr\b|-lqr", n)
        else "modified_bang_bang" if re.search(r"mbb|modified", n)
        else "bang_bang" if re.search(r"\bbb\b|-bb|bang", n)
        else "none" if kind != "TODO" else "TODO"
    )  # fmt: skip
    return kind, law


def _toml(value: Any) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_toml(v)}" for k, v in value.items()) + " }"
    return str(value)


def _key(k: str) -> str:
    return k if re.match(r"^[A-Za-z0-9_-]+$", k) else _toml(k)


def _iso(ns: int) -> str:
    s, frac = divmod(ns, 1_000_000_000)
    base = dt.datetime.fromtimestamp(s, tz=dt.UTC).strftime("%Y-%m-%dT%H:%M:%S")
    return f"{base}.{frac:09d}Z"


def _channel_table(a: ArrayInfo, time: ArrayInfo | None) -> dict[str, Any]:
    t: dict[str, Any] = {"source": a.source}
    if a.column is not None:
        t["column"] = a.column
    if a.rate_hz is None and time is not None:
        t["time"] = time.source
        if time.time_unit not in (None, "s"):
            t["time_unit"] = time.time_unit
    return t


def _parent(source: str) -> str:
    return re.split(r"[./](?=[^./]*$)", source)[0] if re.search(r"[./]", source) else ""


def _time_array(arrays: Sequence[ArrayInfo], i: int) -> ArrayInfo | None:
    """The time array of the ``i``-th array: one in the same struct or group
    (``daq.t`` for ``daq.ACC_3F``), else the last one before it in the file
    (``t_table [s], drive [g]``), else the file's first."""
    times = [j for j, a in enumerate(arrays) if a.time_unit or a.timestamps]
    parent = _parent(arrays[i].source)
    same = [j for j in times if parent and _parent(arrays[j].source) == parent]
    before = [j for j in times if j < i]
    pick = same or before[-1:] or times[:1]
    return arrays[pick[0]] if pick else None


def draft_map(sources: Sequence[Path], csv: CsvOptions | None = None) -> str:
    """The TOML text of a channel map for ``sources`` (files or folders), with ``TODO``
    markers for what the files cannot know."""
    files = source_files(sources)
    texts = [f for f in files if source_format(f) in ("csv", "tsv")]
    sniffed = sniff_csv(texts[0]) if texts and csv is None else {}
    csv = csv or CsvOptions(**sniffed)
    arrays = {f: inventory(f, csv) for f in files}
    trials = _trials(files, arrays)
    channels: dict[str, tuple[dict[str, Any], str]] = {}
    topics: dict[str, dict[str, Any]] = {}
    volts: set[bool | None] = set()
    ctrl_rate: float | None = None
    for tr in trials:
        for alias, f in [("", tr.main), *tr.others.items()]:
            for i, a in enumerate(arrays[f]):
                if a.time_unit or a.timestamps:
                    continue
                time = _time_array(arrays[f], i)
                name, topic = guess_channel(a.label), guess_topic(a.label)
                if alias == "" and name and name not in channels:
                    channels[name] = (_channel_table(a, time), f"{a.label}, {a.unit or '?'}")
                    volts.add(_volts(a.unit))
                elif topic and not name and topic not in topics:
                    if topic == FORCE_CMD_TOPIC and a.rate_hz:
                        ctrl_rate = a.rate_hz
                    table = _channel_table(a, time)
                    table = ({"file": alias} if alias else {}) | table
                    topics[topic] = table | {"unit": a.unit or _UNITS[topic]}
    n_stories = max(
        (int(m.group(1)) for n in channels if (m := re.match(r"floor(\d+)_", n))), default=0
    )
    lines = [
        f"# Channel map drafted by `shaketable import --init` from {len(files)} files "
        "(docs/import.md). Fill in every TODO;",
        "# `shaketable import --check THIS.toml` lists the TODOs left.",
        'calibration = "TODO: the calibration sheet, a CSV of channel, sensitivity, '
        'offset_v, range_v, adc_bits, lowpass_hz, lowpass_order, unit[, direction]"',
    ]
    templated = _templates(trials)
    if templated:
        main, other = templated
        lines.append(f"source = {_toml(main)}")
        if other:
            lines.append(f"sources = {_toml(other)}")
    if sniffed:
        lines.append("[csv]")
        lines += [f"{k} = {_toml(v)}" for k, v in sniffed.items()]
    lines += ["[rig]", f"n_stories = {n_stories or _toml('TODO')}"]
    for k in ("floor_masses_kg", "n_tendons", "tendon_angle_deg", "tendon_stiffness_kN_per_m",
              "control_floor"):  # fmt: skip
        lines.append(f'{k} = "TODO"')
    laws = [_guess_kind_law(tr.name)[1] for tr in trials]
    if any(law not in ("none", "TODO") for law in laws):
        rate = f"{ctrl_rate!r}  # the force command's log rate" if ctrl_rate else '"TODO"'
        # how the controller turned the law's force into the actuator command: the files
        # cannot say, and re-simulation and loop health follow it (docs/raw-format.md)
        formulation = f'"TODO: {" or ".join(COMMAND_FORMULATIONS)}"'
        lines += ["[controller]", f"sample_rate_hz = {rate}", 'delay_samples = "TODO"',
                  f"command_formulation = {formulation}"]  # fmt: skip
    units = "volts" if volts == {True} else "engineering" if volts == {False} else (
        "TODO: volts or engineering (the files do not say)"
    )  # fmt: skip
    lines += ["[channel_defaults]", f'source_units = "{units}"']
    lines.append("[channels]")
    for name in sorted(channels, key=_channel_order):
        table, note = channels[name]
        table = table | ({"optional": True} if _missing_somewhere(table, trials, arrays) else {})
        lines.append(f"{name} = {_toml(table)}  # {note}")
    if topics:
        lines.append("[topics]")
        for topic, table in topics.items():
            optional = _missing_somewhere(table, trials, arrays)
            table = table | ({"optional": True} if optional else {})
            lines.append(f"{_toml(topic)} = {_toml(table)}")
    for tr, law in zip(trials, laws, strict=True):
        lines += _trial_lines(tr, arrays, law, templated is not None)
    return "\n".join(lines) + "\n"


def _missing_somewhere(
    table: Mapping[str, Any], trials: Sequence[_Trial], arrays: Mapping[Path, list[ArrayInfo]]
) -> bool:
    """Whether some trial's file lacks the table's array (or the file itself)."""
    alias = table.get("file", "")
    for tr in trials:
        f = tr.main if not alias else tr.others.get(alias)
        if f is None or not any(a.source == table["source"] for a in arrays[f]):
            return True
    return False


def _volts(unit: str | None) -> bool | None:
    if unit is None:
        return None
    return unit.strip().lower() in ("v", "volt", "volts")


def _channel_order(name: str) -> tuple[int, int, str]:
    m = re.match(r"^(base|floor(\d+)|actuator|tendon(\d+))_", name)
    group = {"base": 0, "actuator": 2, "tendon": 3}.get(m.group(1) if m else "", 1)
    if m and m.group(1).startswith("tendon"):
        group = 3
    return group, int((m.group(2) or m.group(3) or 0) if m else 0), name


def _templates(trials: Sequence[_Trial]) -> tuple[str, dict[str, str]] | None:
    """``source``/``sources`` templates if every trial's files are ``{trial}<suffix>``."""

    def pattern(tr: _Trial, f: Path) -> str | None:
        trial = f"{tr.sequence:02d}-{tr.name}"
        return "{trial}" + f.name[len(trial) :] if f.name.startswith(trial) else None

    mains = {pattern(tr, tr.main) for tr in trials}
    if len(trials) < 2 or None in mains or len(mains) != 1:
        return None
    others: dict[str, str] = {}
    for tr in trials:
        for alias, f in tr.others.items():
            p = pattern(tr, f)
            if p is None or others.setdefault(alias, p) != p:
                return None
    return next(iter(mains)) or "", others


def _trial_lines(
    tr: _Trial, arrays: Mapping[Path, list[ArrayInfo]], law: str, templated: bool
) -> list[str]:
    kind, _ = _guess_kind_law(tr.name)
    starts = [a.start_ns for a in arrays[tr.main] if a.start_ns is not None]
    started = _iso(min(starts)) if starts else "TODO: ISO 8601 UTC, the files' time zero"
    trial_id = f"{started[:10]}/{tr.sequence:02d}" if starts else "TODO"
    record = {
        "trial_id": trial_id, "sequence": tr.sequence, "name": tr.name, "started_at": started,
        "kind": kind, "control_law": law, "excitation": "TODO", "excitation_scale": "TODO",
    }  # fmt: skip
    files = ", ".join(f.name for f in (tr.main, *tr.others.values()))
    out = [f"[[trials]]  # {files}"]
    if not templated:
        out.append(f"source = {_toml(tr.main.name)}")
        if tr.others:
            out.append(f"sources = {_toml({a: f.name for a, f in tr.others.items()})}")
    zero = "the DAQ's wf_start_time" if starts else "started_at"
    out.append(f"trial = {_toml(record)}")
    out.append(
        'events = [{ t_s = "TODO: start, s after ' + zero + '", event = "start" }, '
        '{ t_s = "TODO: stop, s", event = "stop" }]'
    )
    if law in _LAW_KEYS:
        out.append(f"controller = {_toml(dict.fromkeys(_LAW_KEYS[law], 'TODO'))}")
    return out
