"""Readers of the files DAQ software writes: one per format, each returning the named
arrays asked for and the time base the file states for them (docs/import.md).

- CSV/TSV (:func:`read_csv`, pandas): a column per name, floats parsed exactly
  (pandas' round-trip parser); an empty cell is NaN (columns of different
  lengths are padded with empty cells).
- NI TDMS (:func:`read_tdms`, npTDMS): ``group/channel``; the time base is the
  channel's ``wf_start_offset`` and ``wf_increment`` properties, where it has them.
- MATLAB ``.mat`` v4/v5/v7 (:func:`read_mat_v5`, :func:`scipy.io.loadmat`) and v7.3
  (:func:`read_mat_v73`, HDF5 through h5py): a variable or a struct field path
  ``daq.floor1_acc``; arrays in MATLAB's orientation (samples down the rows).

:func:`read_arrays` picks the reader from the file's suffix (and, for ``.mat``, its
header). Every problem is a :class:`~pipeline.importers.errors.SourceError` naming the
file and the array; the converter adds the channel and the map key.
"""

from __future__ import annotations

import difflib
import logging
from collections.abc import Collection, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.importers.channel_map import SOURCE_SUFFIXES
from pipeline.importers.csv_text import CsvOptions, csv_lines
from pipeline.importers.errors import SourceError
from pipeline.importers.timebase import TIME_JITTER_FRACTION, uniform_time_base

log = logging.getLogger(__name__)

__all__ = [
    "FORMATS",
    "SourceArray",
    "datetime_ns",
    "mat_version",
    "read_arrays",
    "read_csv",
    "read_hdf5",
    "read_mat_v5",
    "read_mat_v73",
    "read_mdf",
    "read_parquet",
    "read_tdms",
    "source_format",
    "tdms_start_ns",
]

#: File suffix -> format (the channel map's ``SOURCE_SUFFIXES``).
FORMATS: Mapping[str, str] = SOURCE_SUFFIXES


_DEFAULT_CSV = CsvOptions()


@cache
def _exact_floats() -> dict[str, str]:
    """pandas < 3 parses floats exactly only with ``float_precision="round_trip"``; from
    3.0 on that is the default and the argument is deprecated."""
    import pandas as pd

    return {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}


@dataclass(frozen=True)
class SourceArray:
    """One array of a source file.

    ``values``: 1-D, or 2-D with the samples down the rows (MATLAB's orientation), as
    stored (float64, or datetime64 for timestamps). ``waveform``: ``(t0_s, period_s)``
    of the first sample and the sample period when the file states them (a TDMS
    waveform channel), else None. ``start_ns``: the lab clock (ns since the epoch) of
    the waveform's time zero when the file states it (TDMS ``wf_start_time``), else None.
    """

    values: np.ndarray
    waveform: tuple[float, float] | None = None
    start_ns: int | None = None


def source_format(path: Path) -> str:
    """``csv``, ``tsv``, ``tdms``, ``mat``, ``hdf5``, ``parquet`` or ``mdf``, from the
    file's suffix."""
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise SourceError(
            path, f"unknown file type {path.suffix!r} (readers: {', '.join(sorted(FORMATS))})"
        )
    return fmt


class _Missing(SourceError):
    """An array the file does not have (skipped when the channel is optional)."""


def _missing(path: Path, what: str, part: str, available: Sequence[str], array: str) -> SourceError:
    same_case = [a for a in available if a.lower() == part.lower()]
    close = same_case or difflib.get_close_matches(part, list(available), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    shown = ", ".join(repr(a) for a in list(available)[:40])
    more = f", ... ({len(available)} in all)" if len(available) > 40 else ""
    return _Missing(
        path, f"no {what} {part!r}{hint}; the file has: {shown or 'none'}{more}", array=array
    )


def _as_float(path: Path, name: str, values: Any) -> np.ndarray:
    arr = np.asarray(values)
    if np.issubdtype(arr.dtype, np.datetime64):
        return arr.astype("datetime64[ns]")
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.bool_)
    ):
        raise SourceError(path, f"{name!r} is not numeric (dtype {arr.dtype})", array=name)
    if np.iscomplexobj(arr):
        raise SourceError(path, f"{name!r} is complex", array=name)
    return arr.astype(np.float64, copy=False)


# --------------------------------------------------------------------- CSV / TSV


def read_csv(
    path: Path,
    names: Sequence[str],
    options: CsvOptions = _DEFAULT_CSV,
    *,
    sep: str = ",",
    optional: Collection[str] = (),
) -> dict[str, SourceArray]:
    """Columns ``names`` of a CSV/TSV file (``options``, with its ``[csv.files]`` entry
    for this file; its ``delimiter`` overrides ``sep``); a column in ``optional`` the
    file does not have is left out. Names are compared stripped of surrounding spaces."""
    import io

    import pandas as pd

    opts = options.for_file(path.name)
    sep = opts.delimiter or sep
    table = csv_lines(path, opts, sep)
    columns = list(table.names)
    for name in names:
        if name.strip() not in columns and name not in optional:
            raise _missing(path, "column", name, columns, name)
    wanted = [n for n in dict.fromkeys(names) if n.strip() in columns]
    if not wanted:
        return {}
    index = {n: columns.index(n.strip()) for n in wanted}
    try:
        df = pd.read_csv(
            io.StringIO("\n".join(table.data)),
            sep=sep,
            header=None,
            names=list(range(len(columns))),
            usecols=sorted(set(index.values())),
            decimal=opts.decimal,
            **_exact_floats(),
        )
    except pd.errors.EmptyDataError:
        df = pd.DataFrame({i: pd.Series(dtype=float) for i in index.values()})
    except (ValueError, pd.errors.ParserError) as exc:
        raise SourceError(path, f"cannot be read as {sep!r}-separated text: {exc}") from None
    out = {}
    for name, i in index.items():
        col = df[i]
        if col.dtype == object or pd.api.types.is_string_dtype(col.dtype):
            num = pd.to_numeric(col, errors="coerce")
            bad = np.flatnonzero(num.isna().to_numpy() & col.notna().to_numpy())
            if bad.size:
                hint = (
                    ' (a decimal comma? give [csv] decimal = ",")'
                    if "," in str(col.iloc[bad[0]]) and opts.decimal == "."
                    else ""
                )
                raise SourceError(
                    path,
                    f"column {name!r} line {table.line_no[bad[0]]}: {col.iloc[bad[0]]!r} is "
                    f"not a number{hint}",
                    array=name,
                )
            col = num
        out[name] = SourceArray(col.to_numpy(dtype=np.float64, na_value=np.nan))
    return out


# ------------------------------------------------------------------------- TDMS


#: Seconds from the TDMS epoch (1904-01-01 UTC) to the Unix epoch.
_TDMS_EPOCH_S = 2_082_844_800


def _tdms_timestamps_ns(ts: Any) -> np.ndarray:
    """TDMS timestamps (seconds since 1904 and 2**-64 fractions) as datetime64[ns],
    rounded to the nearest ns in integer arithmetic (npTDMS's own conversion goes
    through floats)."""
    frac = np.asarray(ts["second_fractions"], dtype=np.uint64)
    hi, lo = frac >> np.uint64(32), frac & np.uint64(0xFFFFFFFF)
    g, half = np.uint64(1_000_000_000), np.uint64(1 << 31)
    ns = (hi * g + ((lo * g + half) >> np.uint64(32)) + half) >> np.uint64(32)
    sec = np.asarray(ts["seconds"], dtype=np.int64) - _TDMS_EPOCH_S
    return (sec * 1_000_000_000 + ns.astype(np.int64)).astype("datetime64[ns]")


def tdms_start_ns(value: Any) -> int | None:
    """A TDMS timestamp property (``wf_start_time``) as ns since the Unix epoch; None
    for the zero timestamp (1904-01-01, what writers put when they know no time)."""
    if not hasattr(value, "seconds") or (value.seconds == 0 and value.second_fractions == 0):
        return None
    ts = np.array(
        [(value.second_fractions, value.seconds)],
        dtype=[("second_fractions", "<u8"), ("seconds", "<i8")],
    )
    return int(_tdms_timestamps_ns(ts).astype(np.int64)[0])


@contextmanager
def _nptdms_messages() -> Iterator[list[str]]:
    """npTDMS's log messages while reading, collected (it prints each twice: its own
    console handler and the root logger's) to be reported once, in the lab's words."""
    from nptdms.log import log_manager

    messages: list[str] = []

    class _Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            messages.append(record.getMessage())

    collect = _Collect(logging.WARNING)
    saved = {name: (lg.handlers[:], lg.propagate) for name, lg in log_manager.loggers.items()}
    for lg in log_manager.loggers.values():
        lg.handlers, lg.propagate = [collect], False
    try:
        yield messages
    finally:
        for name, (handlers, propagate) in saved.items():
            log_manager.loggers[name].handlers = handlers
            log_manager.loggers[name].propagate = propagate


#: npTDMS's words for a file whose last segment was cut off (a DAQ stopped mid-write).
_TDMS_CUT = ("less data than expected", "not a multiple of the chunk size", "unknown size")


def read_tdms(
    path: Path, names: Sequence[str], *, optional: Collection[str] = ()
) -> dict[str, SourceArray]:
    """Channels ``group/channel`` of an NI TDMS file, with their waveform time base
    (``wf_start_offset``, ``wf_increment``) and ``wf_start_time``; a channel in
    ``optional`` the file does not have is left out. A file cut off mid-write is
    refused (npTDMS reads what is there; the channels would end at different samples)."""
    from nptdms import TdmsFile

    with _nptdms_messages() as messages:
        try:
            f = TdmsFile.open(path, raw_timestamps=True)  # timestamps to the ns, not the us
        except Exception as exc:  # npTDMS raises plain ValueError/KeyError/struct.error
            raise SourceError(path, f"not a readable TDMS file ({exc})") from None
        with f:
            out = _tdms_channels(path, f, names, optional)
    cut = [m for m in messages if any(w in m for w in _TDMS_CUT)]
    if cut:
        raise SourceError(
            path,
            "the file is cut off: its last segment holds less data than its header states "
            f"(npTDMS: {'; '.join(dict.fromkeys(cut))}); an interrupted recording cannot "
            "be imported as a trial",
        )
    for m in dict.fromkeys(messages):
        log.warning("%s: npTDMS: %s", path, m)
    return out


def _tdms_channels(
    path: Path, f: Any, names: Sequence[str], optional: Collection[str]
) -> dict[str, SourceArray]:
    from nptdms.timestamp import TimestampArray

    out: dict[str, SourceArray] = {}
    groups = {g.name: g for g in f.groups()}
    for name in names:
        group, sep, channel = name.partition("/")
        if not sep:
            raise SourceError(path, f"{name!r}: a TDMS source is 'group/channel'", array=name)
        chans = {c.name: c for c in groups[group].channels()} if group in groups else {}
        if channel not in chans and name in optional:
            continue
        if group not in groups:
            raise _missing(path, "group", group, list(groups), name)
        if channel not in chans:
            raise _missing(path, f"channel in group {group!r}:", channel, list(chans), name)
        ch = chans[channel]
        data = ch[:]
        if isinstance(data, TimestampArray):
            data = _tdms_timestamps_ns(data)
        values = _as_float(path, name, data)
        props = ch.properties
        wf = None
        if "wf_increment" in props:
            inc = float(props["wf_increment"])
            wf = (float(props.get("wf_start_offset", 0.0)), inc)
        out[name] = SourceArray(values, wf, tdms_start_ns(props.get("wf_start_time")))
    return out


# -------------------------------------------------------------------------- MAT


def mat_version(path: Path) -> str:
    """``"7.3"`` for an HDF5 file with MATLAB's header (column-major), ``"hdf5"`` for an
    HDF5 file without it (row-major, as h5py and most tools write), ``"5"`` for
    v4/v5/v7 (what :func:`scipy.io.loadmat` reads)."""
    import h5py
    from scipy.io.matlab import matfile_version

    if h5py.is_hdf5(str(path)):
        with open(path, "rb") as f:
            head = f.read(116)
        return "7.3" if head.startswith(b"MATLAB 7.3 MAT-file") else "hdf5"
    try:
        matfile_version(str(path), appendmat=False)
    except (ValueError, OSError, TypeError):
        raise SourceError(path, "not a MATLAB .mat file (no v4/v5/v7.3 header)") from None
    return "5"


def _struct_path(path: Path, root: Any, name: str, is_struct: Any, hidden: str) -> Any:
    """The node at the struct path ``name`` (``a.b.c``) under ``root``."""
    node: Any = root
    walked: list[str] = []
    for part in name.split("."):
        if not is_struct(node):
            raise SourceError(
                path, f"{'.'.join(walked)!r} is not a struct (in {name!r})", array=name
            )
        if part not in node:
            what = "variable" if not walked else f"field of {'.'.join(walked)!r}:"
            keys = [str(k) for k in node if not str(k).startswith(hidden)]
            raise _missing(path, what, part, keys, name)
        node = node[part]
        walked.append(part)
    return node


def _matlab_array(path: Path, name: str, value: Any) -> np.ndarray:
    if isinstance(value, Mapping):
        raise SourceError(path, f"{name!r} is a struct, not a numeric array", array=name)
    arr = np.asarray(value)
    if arr.dtype == object:
        raise SourceError(path, f"{name!r} is a cell array, not a numeric array", array=name)
    arr = _as_float(path, name, arr)
    if arr.ndim > 2:
        raise SourceError(path, f"{name!r} has {arr.ndim} dimensions (at most 2)", array=name)
    return arr


def _present(names: Sequence[str], optional: Collection[str], read: Any) -> dict[str, Any]:
    out = {}
    for n in names:
        try:
            out[n] = read(n)
        except _Missing:
            if n not in optional:
                raise
    return out


def read_mat_v5(
    path: Path, names: Sequence[str], *, optional: Collection[str] = ()
) -> dict[str, SourceArray]:
    """Variables or struct field paths of a v4/v5/v7 .mat file (scipy.io.loadmat); a
    name in ``optional`` the file does not have is left out."""
    from scipy.io import loadmat, whosmat

    tops = sorted({n.split(".", 1)[0] for n in names})
    try:
        data = loadmat(str(path), variable_names=tops, simplify_cells=True, appendmat=False)
    except (ValueError, OSError, TypeError, NotImplementedError) as exc:
        raise SourceError(path, f"cannot be read as a MATLAB v5 file: {exc}") from None

    def read(n: str) -> SourceArray:
        top = n.split(".", 1)[0]
        if top not in data:  # loaded were only the names asked for: list the file's
            listed = [w[0] for w in whosmat(str(path), appendmat=False)]
            raise _missing(path, "variable", top, listed, n)
        node = _struct_path(path, data, n, lambda x: isinstance(x, Mapping), "__")
        return SourceArray(_matlab_array(path, n, node))

    return _present(names, optional, read)


def read_mat_v73(
    path: Path, names: Sequence[str], *, optional: Collection[str] = ()
) -> dict[str, SourceArray]:
    """Variables or struct field paths of a v7.3 (HDF5) .mat file; a name in
    ``optional`` the file does not have is left out. MATLAB stores arrays column-major,
    so each dataset is transposed back to MATLAB's orientation."""
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise SourceError(path, f"cannot be read as HDF5 (MATLAB v7.3): {exc}") from None

    def read(name: str) -> SourceArray:
        node = _struct_path(path, f, name, lambda x: isinstance(x, h5py.Group), "#")
        if not isinstance(node, h5py.Dataset):
            raise SourceError(path, f"{name!r} is a struct, not a numeric array", array=name)
        cls = node.attrs.get("MATLAB_class", b"double")
        cls = cls.decode() if isinstance(cls, bytes) else str(cls)
        if cls in ("cell", "char", "struct") or node.dtype.kind in "OV":
            raise SourceError(path, f"{name!r} is a MATLAB {cls}, not a numeric array", array=name)
        return SourceArray(_matlab_array(path, name, np.asarray(node[()]).T))

    with f:
        return _present(names, optional, read)


def read_hdf5(
    path: Path, names: Sequence[str], *, optional: Collection[str] = ()
) -> dict[str, SourceArray]:
    """Datasets ``group/dataset`` of a plain HDF5 file (``.h5``, ``.hdf5``, or a
    ``.mat`` without MATLAB's header), row-major as stored: samples down the first
    axis, one column a channel. A name in ``optional`` the file does not have is left
    out."""
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise SourceError(path, f"cannot be read as HDF5 ({exc})") from None

    def read(name: str) -> SourceArray:
        node = f.get(name.strip("/"))
        if node is None:
            found: list[str] = []
            f.visititems(lambda n, o: found.append(n) if isinstance(o, h5py.Dataset) else None)
            raise _missing(path, "dataset", name, found, name)
        if not isinstance(node, h5py.Dataset):
            raise SourceError(path, f"{name!r} is a group, not a dataset", array=name)
        if node.dtype.kind in "OVS":
            raise SourceError(path, f"{name!r} holds {node.dtype}, not numbers", array=name)
        return SourceArray(_matlab_array(path, name, np.asarray(node[()])))

    with f:
        return _present(names, optional, read)


def read_parquet(
    path: Path, names: Sequence[str], *, optional: Collection[str] = ()
) -> dict[str, SourceArray]:
    """Columns of an Apache Parquet file (pandas with pyarrow); a column in
    ``optional`` the file does not have is left out. Timestamp columns are read to the
    ns (UTC)."""
    import pandas as pd
    import pyarrow.parquet as pq

    try:
        columns = [str(c) for c in pq.read_schema(path).names]
    except Exception as exc:  # pyarrow raises ArrowInvalid/OSError
        raise SourceError(path, f"not a readable Parquet file ({exc})") from None
    for name in names:
        if name not in columns and name not in optional:
            raise _missing(path, "column", name, columns, name)
    wanted = [n for n in dict.fromkeys(names) if n in columns]
    df = pd.read_parquet(path, columns=wanted) if wanted else pd.DataFrame()
    out = {}
    for name in wanted:
        col = df[name]
        if isinstance(col.dtype, pd.DatetimeTZDtype):
            col = col.dt.tz_convert("UTC").dt.tz_localize(None)
        values = col.to_numpy()
        if np.issubdtype(values.dtype, np.datetime64):
            out[name] = SourceArray(values.astype("datetime64[ns]"))
        else:
            out[name] = SourceArray(
                _as_float(
                    path,
                    name,
                    col.to_numpy(np.float64, na_value=np.nan)
                    if col.dtype.kind in "fiub"
                    else values,
                )
            )
    return out


def datetime_ns(value: Any) -> int:
    """ns since the Unix epoch of a timezone-aware datetime (a naive one is UTC)."""
    import datetime as dt

    if value.tzinfo is None:
        value = value.replace(tzinfo=dt.UTC)
    delta = value - dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
    return (delta // dt.timedelta(microseconds=1)) * 1000


def read_mdf(
    path: Path, names: Sequence[str], *, optional: Collection[str] = ()
) -> dict[str, SourceArray]:
    """Channels of an ASAM MDF4 file (asammdf) by name, each with its time base: its
    group's master timestamps, fitted as ``t0 + k period`` (uniform within 5 % of a
    period, as a time array), from the measurement's start time (the header's, to the
    us, the lab clock: ``start_ns``). A name in ``optional`` the file lacks is left out."""
    from asammdf import MDF

    try:
        mdf = MDF(path)
    except Exception as exc:  # asammdf raises plain Exception subclasses for bad files
        raise SourceError(path, f"not a readable MDF file ({exc})") from None
    try:
        start_ns = datetime_ns(mdf.header.start_time)
        masters = {(g, i) for g, i in mdf.masters_db.items()}
        listed = [n for n, where in mdf.channels_db.items() if not set(where) <= masters]
        out: dict[str, SourceArray] = {}
        for name in names:
            if name not in listed:
                if name in optional:
                    continue
                raise _missing(path, "channel", name, listed, name)
            if len(mdf.channels_db[name]) > 1:
                raise SourceError(path, f"channel {name!r} is in {len(mdf.channels_db[name])} "
                                  "groups: the name is ambiguous", array=name)  # fmt: skip
            sig = mdf.get(name)
            values = _as_float(path, name, sig.samples)
            try:
                t0, period, worst = uniform_time_base(
                    np.round(sig.timestamps * 1e9).astype(np.int64)
                )
            except ValueError as exc:
                raise SourceError(path, f"{name!r}: its timestamps: {exc}", array=name) from None
            if worst > TIME_JITTER_FRACTION:
                raise SourceError(path, f"{name!r} is not uniformly sampled (a sample "
                                  f"{worst:.2f} periods off its grid)", array=name)  # fmt: skip
            out[name] = SourceArray(values, (t0 / 1e9, period / 1e9), start_ns)
        return out
    finally:
        mdf.close()


def read_arrays(
    path: Path,
    names: Sequence[str],
    options: CsvOptions = _DEFAULT_CSV,
    *,
    optional: Collection[str] = (),
) -> dict[str, SourceArray]:
    """The arrays ``names`` of ``path``, by the reader its format needs; names in
    ``optional`` that the file does not have are left out of the result."""
    if not path.is_file():
        raise SourceError(path, "no such file")
    fmt = source_format(path)
    if fmt in ("csv", "tsv"):
        sep = "," if fmt == "csv" else "\t"
        return read_csv(path, names, options, sep=sep, optional=optional)
    if fmt == "tdms":
        return read_tdms(path, names, optional=optional)
    if fmt == "parquet":
        return read_parquet(path, names, optional=optional)
    if fmt == "mdf":
        return read_mdf(path, names, optional=optional)
    version = "hdf5" if fmt == "hdf5" else mat_version(path)
    if version == "hdf5":
        if fmt == "mat":
            log.info("%s: HDF5 without MATLAB's header: read row-major, as stored", path)
        return read_hdf5(path, names, optional=optional)
    if version == "7.3":
        return read_mat_v73(path, names, optional=optional)
    return read_mat_v5(path, names, optional=optional)
