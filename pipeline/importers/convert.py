"""Arrays of a DAQ's files -> one raw trial file (docs/import.md, docs/raw-format.md).

:func:`import_trial` runs, for one :class:`~pipeline.importers.channel_map.TrialSpec`:

1. :func:`read_trial_sources`: every array the trial's channels name, file by file
   (:mod:`pipeline.importers.readers`);
2. the trial's window, if it is cut from a longer recording (``crop_s``, or a marker
   pulse, :mod:`pipeline.importers.crop`);
3. :func:`channel_samples` per channel: the values picked (a column of a 2-D array),
   their time base on the lab clock (integer ns: ``rate_hz`` and ``t0_s``; a time
   array in ``time_unit``, fitted as ``t0 + k period`` and checked to be uniform; or
   the file's own waveform, from its device's start time where the file states it),
   checked against the anti-alias corner, and the values the raw file holds
   (:func:`file_values`: volts as they are, or engineering units back to volts
   through the sensitivity and offset, quantized to the ADC's codes when
   ``adc_bits`` is given; ``zero = "quiet"``: the offset from before the start);
   then cut to the window and checked not to reach far beyond the trial's events;
4. :func:`write_raw`: the records, channels, blocks of ``block_s`` seconds (0.25 s, as
   the lab's devices write) merged in time order with the events, and ``trial_end``,
   through :class:`~pipeline.formats.raw.RawTrialWriter`, written to a temporary file
   and renamed (an interrupted import leaves no partial raw file).

Errors are :class:`~pipeline.importers.errors.SourceError` naming the source file, the
channel and the map key.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.formats.raw import (
    BlockStream,
    RawTrialWriter,
    adc_code_limits_v,
    adc_lsb_v,
)
from pipeline.importers.channel_map import ChannelMap, ChannelSpec, CsvOptions, TrialSpec
from pipeline.importers.crop import cropped_range, marker_edges
from pipeline.importers.errors import SourceError
from pipeline.importers.readers import SourceArray, read_arrays, source_format
from pipeline.importers.timebase import TIME_JITTER_FRACTION, uniform_time_base
from pipeline.io import atomic_target, safe_join

log = logging.getLogger(__name__)

__all__ = [
    "TIME_JITTER_FRACTION",
    "ImportedTrial",
    "TopicSamples",
    "channel_samples",
    "file_values",
    "import_trial",
    "read_trial_sources",
    "select_trials",
    "uniform_time_base",
    "write_raw",
]


@dataclass(frozen=True)
class TopicSamples:
    """One topic ready to be written: ``values`` (volts for a DAQ channel) at the lab
    clock instants ``t0_ns + k period_ns``; ``full_scale``: samples at the ADC's limits
    (a DAQ channel converted from engineering units; the ingest flags them)."""

    spec: ChannelSpec
    t0_ns: int
    period_ns: int
    values: np.ndarray
    full_scale: int = 0
    metadata: Mapping[str, str] | None = None  # the spec's, with this trial's offset_v

    @property
    def rate_hz(self) -> float:
        return 1e9 / self.period_ns


@dataclass(frozen=True)
class ImportedTrial:
    """What :func:`import_trial` wrote."""

    path: Path
    sources: tuple[Path, ...]
    topics: tuple[str, ...]
    skipped: tuple[str, ...]  # optional channels the source files do not have
    n_samples: Mapping[str, int]
    full_scale: Mapping[str, int]
    duration_s: float
    #: each source file's first sample, seconds from the start event (the devices'
    #: own start times, e.g. TDMS ``wf_start_time``)
    file_starts_s: Mapping[str, float] = field(default_factory=dict)


# ------------------------------------------------------------------ reading


def read_trial_sources(
    spec: TrialSpec, files: Mapping[str, Path], csv: CsvOptions
) -> tuple[dict[tuple[str, str], SourceArray], list[str]]:
    """Every array the trial's channels (and their time arrays) name, keyed by
    ``(file alias, name)``, each file read once; and the optional channels left out
    (their array is not in their file)."""
    arrays: dict[tuple[str, str], SourceArray] = {}
    skipped = [c.name for c in spec.channels if c.file not in files]  # optional_files
    for alias, path in files.items():
        chans = [c for c in spec.channels if c.file == alias]
        names = list(dict.fromkeys(n for c in chans for n in (c.source, c.time.time) if n))
        needed = {n for c in chans if not c.optional for n in (c.source, c.time.time) if n}
        if alias == "" and spec.marker is not None:  # the trigger line cutting the trial
            names.append(spec.marker.source)
            needed.add(spec.marker.source)
        try:
            got = read_arrays(path, names, csv, optional=set(names) - needed)
        except SourceError as exc:
            for c in chans:
                if exc.array in (c.source, c.time.time):
                    key = "source" if exc.array == c.source else "time"
                    raise exc.for_channel(c.name, f"{c.table} {key}") from None
            raise
        for c in chans:
            if c.source not in got or (c.time.time and c.time.time not in got):
                skipped.append(c.name)
                log.debug("%s: optional channel %s is not in the file: left out", path, c.name)
        arrays.update({(alias, n): a for n, a in got.items()})
    return arrays, skipped


# ------------------------------------------------------------------ time base


def _time_ns(
    c: ChannelSpec, arr: SourceArray, t_arr: SourceArray | None, clock_zero_ns: int, path: Path
) -> tuple[int, int, np.ndarray | None]:
    """``(t0_ns, period_ns, keep)`` of a channel; ``keep`` selects the samples that have
    a time (a CSV time column padded with empty cells), or None for all."""
    if c.time.rate_hz is not None:
        return clock_zero_ns + round(c.time.t0_s * 1e9), round(1e9 / c.time.rate_hz), None
    if t_arr is None:
        if arr.waveform is None:
            raise SourceError(
                path, "no time base: give rate_hz or time in the map (the file states none)",
                channel=c.name, key=f"{c.table} rate_hz",
            )  # fmt: skip
        t0_s, inc = arr.waveform
        if not (math.isfinite(inc) and inc > 0 and math.isfinite(t0_s)):
            raise SourceError(
                path, f"waveform time base wf_start_offset={t0_s}, wf_increment={inc} is "
                "not usable",
                channel=c.name, key=f"{c.table} rate_hz",
            )  # fmt: skip
        zero = clock_zero_ns if arr.start_ns is None else arr.start_ns  # wf_start_time
        return zero + round(t0_s * 1e9), round(inc * 1e9), None
    key = f"{c.table} time"
    t = t_arr.values.ravel() if t_arr.values.ndim == 2 and 1 in t_arr.values.shape else t_arr.values
    if t.ndim != 1:
        raise SourceError(path, f"time {c.time.time!r} is not a vector", channel=c.name, key=key)
    if np.issubdtype(t.dtype, np.datetime64):
        keep = ~np.isnat(t)
        t_ns = t[keep].astype(np.int64)  # timestamps: the lab clock itself
    else:
        keep = np.isfinite(t)
        t_ns = clock_zero_ns + np.round(t[keep] * (c.time.time_unit_s * 1e9)).astype(np.int64)
    try:
        t0, period, worst = uniform_time_base(t_ns)
    except ValueError as exc:
        raise SourceError(path, f"time {c.time.time!r}: {exc}", channel=c.name, key=key) from None
    if worst > TIME_JITTER_FRACTION:
        raise SourceError(
            path, f"time {c.time.time!r} is not uniformly sampled: a sample lies {worst:.2f} "
            f"periods off the grid t0 + k {period} ns (gaps or jitter; the raw format holds "
            "blocks of uniform samples)", channel=c.name, key=key,
        )  # fmt: skip
    return t0, period, None if keep.all() else keep


def _check_rate(c: ChannelSpec, period_ns: int, path: Path) -> None:
    """A DAQ channel sampled below twice its anti-alias corner is a time base misread
    (a time column in ms taken as seconds), not a DAQ setting."""
    corner = c.metadata.get("lowpass_hz")
    rate_hz = 1e9 / period_ns
    if corner is not None and rate_hz < 2.0 * float(corner):
        how = (
            f"time {c.time.time!r} read in {_unit_name(c.time.time_unit_s)}"
            if c.time.time
            else "the time base"
        )
        raise SourceError(
            path, f"sampled at {rate_hz:.6g} Hz ({how}), below twice its anti-alias corner "
            f"lowpass_hz = {float(corner):g}: the time base is misread (a time column in "
            "milliseconds? give time_unit)",
            channel=c.name, key=f"{c.table} {'time_unit' if c.time.time else 'rate_hz'}",
        )  # fmt: skip


def _unit_name(unit_s: float) -> str:
    return {1.0: "seconds", 1e-3: "ms", 1e-6: "us", 1e-9: "ns"}.get(unit_s, f"{unit_s} s")


def _picked(c: ChannelSpec, arr: SourceArray, path: Path) -> np.ndarray:
    v = arr.values
    key = f"{c.table} column"
    if v.ndim == 2:
        if c.column is not None:
            if c.column >= v.shape[1]:
                raise SourceError(
                    path, f"{c.source!r} has {v.shape[1]} columns, no column {c.column}",
                    channel=c.name, key=key,
                )  # fmt: skip
            return v[:, c.column]
        if 1 in v.shape:
            return v.ravel()
        raise SourceError(
            path, f"{c.source!r} is a {v.shape[0]} x {v.shape[1]} array: give its column",
            channel=c.name, key=key,
        )  # fmt: skip
    if c.column is not None and c.column != 0:
        raise SourceError(path, f"{c.source!r} is a vector: no column {c.column}", channel=c.name,
                          key=key)  # fmt: skip
    if np.issubdtype(v.dtype, np.datetime64):
        raise SourceError(path, f"{c.source!r} holds timestamps, not samples", channel=c.name,
                          key=f"{c.table} source")  # fmt: skip
    return v


# ------------------------------------------------------------------ values


def file_values(c: ChannelSpec, source: np.ndarray) -> tuple[np.ndarray, int]:
    """The values a raw file holds for channel ``c`` and how many sit at full scale.

    Volts (DAQ, ``source_units = "volts"``) and engineering topics are written as they
    are (times ``source_scale``). Engineering DAQ values go back to volts,
    ``eng / sensitivity + offset_v``; with ``adc_bits`` they are rounded to the ADC's
    codes (two's complement, ``2 range_v / 2**bits`` volts a code, saturating at the
    bottom and top codes), without it clipped at +-``range_v``.
    """
    v = np.asarray(source, dtype=np.float64) * c.source_scale
    if not c.daq or c.source_units == "volts":
        return v, 0
    volts = v / c.sensitivity + c.offset_v
    if c.adc_bits is not None:
        lsb = adc_lsb_v(c.range_v, c.adc_bits)
        lo, hi = adc_code_limits_v(c.range_v, c.adc_bits)
        code = np.round(volts / lsb)
        code = np.clip(code, round(lo / lsb), round(hi / lsb))
        out = code * lsb
        full = int(np.count_nonzero((out <= lo) | (out >= hi)))
        return out, full
    out = np.clip(volts, -c.range_v, c.range_v)
    return out, int(np.count_nonzero(np.abs(out) >= c.range_v))


def channel_samples(
    c: ChannelSpec,
    arrays: Mapping[tuple[str, str], SourceArray],
    files: Mapping[str, Path],
    clock_zero_ns: int,
    start_ns: int | None = None,
) -> TopicSamples:
    """One channel's samples on the lab clock, as the raw file will hold them (with
    ``zero = "quiet"``: the channel metadata's ``offset_v`` the mean before
    ``start_ns``)."""
    path = files[c.file]
    arr = arrays[(c.file, c.source)]
    t_arr = arrays[(c.file, c.time.time)] if c.time.time else None
    values = _picked(c, arr, path)
    t0, period, keep = _time_ns(c, arr, t_arr, clock_zero_ns, path)
    if t_arr is not None and (keep is not None or t_arr.values.size != values.size):
        n_t = t_arr.values.size
        if n_t != values.size:
            raise SourceError(
                path, f"{values.size} samples but time {c.time.time!r} has {n_t}",
                channel=c.name, key=f"{c.table} time",
            )  # fmt: skip
        values = values[keep]
    elif c.time.time is None and source_format(path) in ("csv", "tsv"):
        values = _without_padding(values)
    if values.size == 0:
        raise SourceError(path, f"{c.source!r} has no samples", channel=c.name,
                          key=f"{c.table} source")  # fmt: skip
    if c.daq:
        _check_rate(c, period, path)
    out, full = file_values(c, values)
    if full:
        log.warning("%s: channel %s: %d samples at full scale", path, c.name, full)
    md = _quiet_offset(c, out, t0, period, start_ns, path) if c.zero_from_quiet else None
    return TopicSamples(c, t0, period, out, full, md)


#: The fewest quiet samples an offset is taken from.
MIN_QUIET_SAMPLES = 10


def _quiet_offset(
    c: ChannelSpec, volts: np.ndarray, t0_ns: int, period_ns: int, start_ns: int | None,
    path: Path,
) -> dict[str, str]:  # fmt: skip
    """The channel metadata with ``offset_v`` the mean of the volts before the start."""
    n = 0 if start_ns is None else max(0, -(-(start_ns - t0_ns) // period_ns))
    quiet = volts[: min(n, volts.size)]
    quiet = quiet[np.isfinite(quiet)]
    key = f"{c.table} zero"
    if quiet.size < MIN_QUIET_SAMPLES:
        raise SourceError(path, f"{quiet.size} quiet samples before the start event: too "
                          f"few for an offset (zero = \"quiet\" needs {MIN_QUIET_SAMPLES})",
                          channel=c.name, key=key)  # fmt: skip
    offset = float(np.mean(quiet))
    if abs(offset) > c.range_v:
        raise SourceError(path, f"the quiet window's mean {offset:.6g} V is beyond range_v "
                          f"{c.range_v:g}", channel=c.name, key=key)  # fmt: skip
    return {**c.metadata, "offset_v": repr(offset)}


def _without_padding(values: np.ndarray) -> np.ndarray:
    """A CSV column without the empty cells after its last value (a shorter column)."""
    finite = np.flatnonzero(~np.isnan(values))
    return values[: int(finite[-1]) + 1] if finite.size else values[:0]


# ------------------------------------------------------------------ writing


def write_raw(
    path: Path,
    spec: TrialSpec,
    topics: Sequence[TopicSamples],
    *,
    encoding: str = "protobuf",
    block_s: float = 0.25,
    overwrite: bool = False,
) -> None:
    """Write the raw trial file: records, channels, blocks and events in time order,
    ``trial_end``. Written beside ``path`` under a temporary name and renamed."""
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists (use --force to replace it)")
    events = [(spec.clock_zero_ns + round(t * 1e9), ev, text) for t, ev, text in spec.events]
    with (
        atomic_target(path) as tmp,
        RawTrialWriter(tmp, encoding=encoding, overwrite=True) as w,
    ):
        for name, md in spec.records.items():
            w.add_metadata(name, dict(md))
        streams = []
        for ts in topics:
            rate = ts.spec.time.rate_hz if ts.spec.time.rate_hz is not None else ts.rate_hz
            md = dict(ts.metadata if ts.metadata is not None else ts.spec.metadata)
            w.add_channel(ts.spec.topic, _with_rate(md, rate, ts.spec.daq))
            block = max(1, round(block_s * 1e9 / ts.period_ns))
            streams.append(BlockStream(ts.spec.topic, ts.t0_ns, ts.period_ns, ts.values, block))
        w.write_interleaved(streams, events)
        w.end_trial(spec.end_status, spec.end_reason)


def _with_rate(md: dict[str, str], rate_hz: float, daq: bool) -> dict[str, str]:
    """``sample_rate_hz`` in its raw-format place (after ``range_v`` for a DAQ channel,
    after ``unit`` otherwise)."""
    after = "range_v" if daq else "unit"
    out: dict[str, str] = {}
    for k, v in md.items():
        out[k] = v
        if k == after:
            out["sample_rate_hz"] = repr(float(rate_hz))
    out.setdefault("sample_rate_hz", repr(float(rate_hz)))
    return out


def import_trial(
    cmap: ChannelMap,
    spec: TrialSpec,
    files: Mapping[str, Path],
    out_dir: Path,
    *,
    overwrite: bool = False,
) -> ImportedTrial:
    """Convert one trial's source files into ``out_dir/<spec.out>`` (the part of them
    its ``crop_s`` or ``marker`` says, if it says)."""
    arrays, skipped = read_trial_sources(spec, files, cmap.csv)
    spec, window = _trial_window(spec, arrays, files, skipped)
    topics = [
        channel_samples(c, arrays, files, spec.clock_zero_ns, _start_ns(spec))
        for c in spec.channels
        if c.name not in skipped
    ]
    if window is not None:
        topics = [_cropped(t, window, files) for t in topics]
    _check_span(spec, topics, files)
    path = safe_join(out_dir, spec.out)
    write_raw(path, spec, topics, encoding=cmap.encoding, block_s=cmap.block_s, overwrite=overwrite)
    t_first = min(t.t0_ns for t in topics)
    t_last = max(t.t0_ns + (t.values.size - 1) * t.period_ns for t in topics)
    return ImportedTrial(
        path=path,
        sources=tuple(dict.fromkeys(files.values())),
        topics=tuple(t.spec.topic for t in topics),
        skipped=tuple(skipped),
        n_samples={t.spec.topic: int(t.values.size) for t in topics},
        full_scale={t.spec.topic: t.full_scale for t in topics if t.full_scale},
        duration_s=(t_last - t_first) * 1e-9,
        file_starts_s=_file_starts_s(spec, topics, files),
    )


def _trial_window(
    spec: TrialSpec,
    arrays: Mapping[tuple[str, str], SourceArray],
    files: Mapping[str, Path],
    skipped: Sequence[str],
) -> tuple[TrialSpec, tuple[int, int] | None]:
    """The trial's window on the lab clock (``crop_s``, or the ``marker``'s pulse with
    its margins; None: the whole recording), and the trial with the marker's edges as
    its start and stop events where it gives none."""
    if spec.crop_s is not None:
        lo, hi = (spec.clock_zero_ns + round(v * 1e9) for v in spec.crop_s)
        return spec, (lo, hi)
    if spec.marker is None:
        return spec, None
    m = spec.marker
    ref = next((c for c in spec.channels if c.daq and c.file == "" and c.name not in skipped),
               None)  # fmt: skip
    key = f"{spec.where} marker"
    if ref is None:
        raise SourceError(files[""], "no DAQ channel in the trial's source file to time the "
                          "marker by", key=key)  # fmt: skip
    probe = dataclasses.replace(
        ref, name="marker", table=key, source=m.source, column=None, source_units="volts",
        source_scale=1.0, zero_from_quiet=False, metadata={},
    )  # fmt: skip
    samples = channel_samples(probe, arrays, files, spec.clock_zero_ns)
    try:
        rise, last = marker_edges(samples.values, m)
    except ValueError as exc:
        raise SourceError(files[""], f"marker {m.source!r}: {exc}", key=key) from None
    rise_ns = samples.t0_ns + rise * samples.period_ns
    fall_ns = samples.t0_ns + last * samples.period_ns
    events = list(spec.events)
    for ev, t_ns in (("start", rise_ns), ("stop", fall_ns)):
        if not any(e[1] == ev for e in events):
            events.append(((t_ns - spec.clock_zero_ns) / 1e9, ev, ""))
    spec = dataclasses.replace(spec, events=tuple(sorted(events, key=lambda e: e[0])))
    return spec, (rise_ns - round(m.before_s * 1e9), fall_ns + round(m.after_s * 1e9))


def _cropped(t: TopicSamples, window: tuple[int, int], files: Mapping[str, Path]) -> TopicSamples:
    sl = cropped_range(t.t0_ns, t.period_ns, t.values.size, *window)
    values = t.values[sl]
    if values.size == 0:
        raise SourceError(files[t.spec.file], "no samples within the trial's window",
                          channel=t.spec.name, key=f"{t.spec.table} source")  # fmt: skip
    return dataclasses.replace(t, t0_ns=t.t0_ns + sl.start * t.period_ns, values=values)


def _start_ns(spec: TrialSpec) -> int:
    t_s = next(t for t, ev, _ in spec.events if ev == "start")
    return spec.clock_zero_ns + round(t_s * 1e9)


def _file_starts_s(
    spec: TrialSpec, topics: Sequence[TopicSamples], files: Mapping[str, Path]
) -> dict[str, float]:
    firsts: dict[str, int] = {}
    for t in topics:
        name = files[t.spec.file].name
        firsts[name] = min(firsts.get(name, t.t0_ns), t.t0_ns)
    start = _start_ns(spec)
    return {name: (ns - start) * 1e-9 for name, ns in firsts.items()}


#: A recording may run this much longer than its trial (start to stop event), and at
#: least :data:`SPAN_MARGIN_S`, before and after, before it is refused as misread.
SPAN_FACTOR = 2.0
SPAN_MARGIN_S = 60.0


def _check_span(spec: TrialSpec, topics: Sequence[TopicSamples], files: Mapping[str, Path]) -> None:
    """A recording much longer than its trial is a misread time base (or a continuous
    recording not cut into trials): refused, naming the channel."""
    stop = [t for t, ev, _ in spec.events if ev == "stop"]
    if not stop:
        return
    start_ns = _start_ns(spec)
    stop_ns = spec.clock_zero_ns + round(stop[0] * 1e9)
    margin_ns = max(SPAN_MARGIN_S * 1e9, SPAN_FACTOR * (stop_ns - start_ns))
    for t in topics:
        last = t.t0_ns + (t.values.size - 1) * t.period_ns
        if last - stop_ns > margin_ns or start_ns - t.t0_ns > margin_ns:
            raise SourceError(
                files[t.spec.file],
                f"the samples span {(t.t0_ns - start_ns) * 1e-9:.6g} .. "
                f"{(last - start_ns) * 1e-9:.6g} s from the start event, far beyond the "
                f"trial's {(stop_ns - start_ns) * 1e-9:.6g} s to its stop event: a misread "
                "time base (time_unit, rate_hz) or the wrong start_s/stop_s",
                channel=t.spec.name,
                key=f"{t.spec.table} {'time' if t.spec.time.time else 'rate_hz'}",
            )


# ------------------------------------------------------------------ which trials


def select_trials(
    cmap: ChannelMap, sources: Sequence[Path]
) -> list[tuple[TrialSpec, dict[str, Path]]]:
    """The trials to import and their files.

    ``sources`` are files or folders. Without any, every trial's files are looked up
    in the map's folder. Folders: every trial's files are looked up in them (all must
    be found). Files select the trials whose files they are (by name); a file no trial
    names is an error, and so is a selected trial with a file missing.
    """
    files = [p for p in sources if not p.is_dir()]
    folders = [p for p in sources if p.is_dir()] or ([] if files else [cmap.path.parent])
    by_name: dict[str, Path] = {}
    for p in files:
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such file or folder")
        if p.name in by_name:
            raise ValueError(f"{p} and {by_name[p.name]}: two source files of one name")
        by_name[p.name] = p
    named = {name for t in cmap.trials for name in t.files.values()}
    unknown = sorted(set(by_name) - named)
    if unknown:
        raise ValueError(f"{cmap.path}: no [[trials]] entry has the source file {unknown[0]!r}")
    chosen = []
    for t in cmap.trials:
        found: dict[str, Path] = {}
        for alias, name in t.files.items():
            if name in by_name:
                found[alias] = by_name[name]
                continue
            for folder in folders:
                if (folder / name).is_file():
                    found[alias] = folder / name
                    break
        given = any(name in by_name for name in t.files.values())
        if (folders and not files) or given:
            missing = [
                n for a, n in t.files.items() if a not in found and a not in t.optional_files
            ]
            if missing:
                where = ", ".join(str(f) for f in folders) or "the files given"
                raise FileNotFoundError(f"{t.where}: source file {missing[0]!r} not in {where}")
            chosen.append((t, found))
    return chosen
