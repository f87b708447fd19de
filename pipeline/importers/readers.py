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
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.importers.channel_map import CsvOptions
from pipeline.importers.errors import SourceError

__all__ = [
    "FORMATS",
    "SourceArray",
    "read_arrays",
    "read_csv",
    "read_mat_v5",
    "read_mat_v73",
    "read_tdms",
    "source_format",
]

#: File suffix -> format.
FORMATS: Mapping[str, str] = {
    ".csv": "csv",
    ".tsv": "tsv",
    ".tab": "tsv",
    ".txt": "tsv",
    ".tdms": "tdms",
    ".mat": "mat",
}


_DEFAULT_CSV = CsvOptions()


def _exact_floats() -> dict[str, str]:
    """pandas < 3 parses floats exactly only with ``float_precision="round_trip"``; from
    3.0 on that is the default and the argument is deprecated."""
    import pandas as pd

    return {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}


_EXACT_FLOATS = _exact_floats()


@dataclass(frozen=True)
class SourceArray:
    """One array of a source file.

    ``values``: 1-D, or 2-D with the samples down the rows (MATLAB's orientation), as
    stored (float64, or datetime64 for timestamps). ``waveform``: ``(t0_s, period_s)``
    of the first sample and the sample period when the file states them (a TDMS
    waveform channel), else None.
    """

    values: np.ndarray
    waveform: tuple[float, float] | None = None


def source_format(path: Path) -> str:
    """``csv``, ``tsv``, ``tdms`` or ``mat``, from the file's suffix."""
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
    """Columns ``names`` of a CSV/TSV file (``options.delimiter`` overrides ``sep``);
    a column in ``optional`` the file does not have is left out."""
    import pandas as pd

    kw: dict[str, Any] = {
        "sep": options.delimiter or sep,
        "header": options.header_row,
        "comment": options.comment,
    }
    try:
        header = pd.read_csv(path, nrows=0, **kw)
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise SourceError(path, f"cannot read the header line: {exc}") from None
    columns = [str(c) for c in header.columns]
    for name in names:
        if name not in columns and name not in optional:
            raise _missing(path, "column", name, columns, name)
    wanted = sorted({n for n in names if n in columns}, key=columns.index)
    if not wanted:
        return {}
    try:
        df = pd.read_csv(path, usecols=wanted, **kw, **_EXACT_FLOATS)
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise SourceError(path, f"cannot be read as {kw['sep']!r}-separated text: {exc}") from None
    out = {}
    for name in wanted:
        col = df[name]
        if col.dtype == object or pd.api.types.is_string_dtype(col.dtype):
            num = pd.to_numeric(col, errors="coerce")
            bad = np.flatnonzero(num.isna().to_numpy() & col.notna().to_numpy())
            if bad.size:
                row = int(bad[0]) + options.header_row + 2
                raise SourceError(
                    path,
                    f"column {name!r} line {row}: {col.iloc[bad[0]]!r} is not a number",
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


def read_tdms(
    path: Path, names: Sequence[str], *, optional: Collection[str] = ()
) -> dict[str, SourceArray]:
    """Channels ``group/channel`` of an NI TDMS file, with their waveform time base; a
    channel in ``optional`` the file does not have is left out."""
    from nptdms import TdmsFile
    from nptdms.timestamp import TimestampArray

    out: dict[str, SourceArray] = {}
    try:
        f = TdmsFile.open(path, raw_timestamps=True)  # timestamps to the ns, not the us
    except Exception as exc:  # npTDMS raises plain ValueError/KeyError/struct.error
        raise SourceError(path, f"not a readable TDMS file: {exc}") from None
    with f:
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
            out[name] = SourceArray(values, wf)
    return out


# -------------------------------------------------------------------------- MAT


def _mat_version(path: Path) -> int:
    """7 for an HDF5-based v7.3 file, 5 for v4/v5/v7 (what :func:`loadmat` reads)."""
    import h5py
    from scipy.io.matlab import matfile_version

    try:
        major, _ = matfile_version(str(path), appendmat=False)
    except (ValueError, OSError, TypeError):
        major = None
    if major == 2 or (major is None and h5py.is_hdf5(str(path))):
        return 7
    if major is None:
        raise SourceError(path, "not a MATLAB .mat file (no v4/v5/v7.3 header)")
    return 5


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
    if _mat_version(path) == 7:
        return read_mat_v73(path, names, optional=optional)
    return read_mat_v5(path, names, optional=optional)
