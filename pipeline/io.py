"""File helpers shared by the stages: hashing, atomic writes, safe paths, JSON.

Every writer here is atomic: the data goes to a temporary file in the target's own
folder, is flushed and ``fsync``-ed, and replaces the target with :func:`os.replace`,
so a reader never sees a half-written file and a crash leaves either the old file or
the new one (plus, at worst, a stray ``.<name>.*.tmp`` file); the folder is then
``fsync``-ed (once per folder for the writes of a :func:`folder_syncs_deferred` block,
whose files are fsync-ed and renamed on a background thread while the writer goes on).
Parent folders are created as needed.

:func:`safe_join` keeps untrusted text (trial metadata, record names) from ever
becoming a path outside the output folder; :func:`csv_text` keeps it from becoming a
spreadsheet formula.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import logging
import math
import os
import threading
from collections.abc import Iterator, Mapping
from functools import cache
from pathlib import Path, PurePath
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np
    import pyarrow as pa

logger = logging.getLogger(__name__)

__all__ = [
    "PARQUET_WRITE_OPTIONS",
    "atomic_target",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_parquet_columns",
    "atomic_write_text",
    "csv_text",
    "folder_syncs_deferred",
    "parquet_write_options",
    "safe_join",
    "sha256_file",
    "to_jsonable",
]

_CHUNK_BYTES = 1 << 20

# --------------------------------------------------------------------------- hashing


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 digest of the file at ``path``, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK_BYTES):
            h.update(chunk)
    return h.hexdigest()


# --------------------------------------------------------------------- atomic writes


@cache
def _default_mode() -> int:
    """File mode for new files: 0o666 minus the process umask (read once)."""
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


def _fsync_dir(folder: Path) -> None:
    """Flush a folder's entry table (POSIX); a no-op where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - Windows
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some filesystems refuse
        pass
    finally:
        os.close(fd)


#: This thread's :func:`folder_syncs_deferred` block: ``.folders``, the folders to fsync
#: at its end; ``.finishing``, the writes handed to its finisher thread (their futures,
#: in order); ``.finisher``, that thread (made at the block's first write).
_deferred = threading.local()


@contextlib.contextmanager
def folder_syncs_deferred() -> Iterator[None]:
    """Within the block, this thread's atomic writes are finished on one background
    thread, in the order written: each file fsync-ed, then renamed over its target, as
    always (the data is written here, before the write returns); and each folder's
    entry table is fsync-ed once, when the block ends (also when it raises), instead of
    after every rename: one folder fsync makes every rename in it so far durable. The
    block's end waits for every write to be finished, so that its files are then as
    durable as if written outside it, and raises the first error of a write finished
    in the background (its temporary file removed, its target untouched). While the
    block runs, a target may still show its old content (this thread computes on
    meanwhile: a file's fsync waits on the disk). Nested blocks finish at the end of the
    outermost."""
    if getattr(_deferred, "folders", None) is not None:
        yield
        return
    _deferred.folders, _deferred.finishing, _deferred.finisher = {}, [], None
    try:
        yield
    except BaseException:
        _end_deferred_block()  # the block's own error is the one raised
        raise
    errors = _end_deferred_block()
    if errors:
        raise errors[0]


def _end_deferred_block() -> list[BaseException]:
    """The end of this thread's :func:`folder_syncs_deferred` block: its writes waited
    for, its folders fsync-ed; returns the errors of the writes that failed, in order."""
    folders, _deferred.folders = _deferred.folders, None
    finishing, finisher = _deferred.finishing, _deferred.finisher
    _deferred.finishing, _deferred.finisher = [], None
    errors = [exc for f in finishing if (exc := f.exception()) is not None]
    if finisher is not None:
        finisher.shutdown()
    for folder in folders:
        _fsync_dir(folder)
    return errors


#: The longest file name (bytes) the usual file systems take (ext4, xfs, btrfs, tmpfs).
NAME_MAX_BYTES = 255
#: What ``tempfile.mkstemp`` adds to a prefix: 8 random characters, then ``.tmp``.
_TMP_TAIL_BYTES = 8 + len(".tmp")


def tmp_prefix(name: str, tail_bytes: int = _TMP_TAIL_BYTES) -> str:
    """``.<name>.``, the target's name cut (at a character boundary) so that the
    temporary name, this prefix and ``tail_bytes`` more, stays within
    :data:`NAME_MAX_BYTES` (default tail: ``tempfile.mkstemp``'s, then ``.tmp``)."""
    room = NAME_MAX_BYTES - tail_bytes - 2
    raw = os.fsencode(name)
    if len(raw) > room:
        raw = raw[:room]
        while raw:
            try:
                name = raw.decode("utf-8")
                break
            except UnicodeDecodeError:  # a multi-byte character cut: drop its bytes
                raw = raw[:-1]
    return f".{name}."


@contextlib.contextmanager
def atomic_target(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success fsync it and replace ``path``
    (within a :func:`folder_syncs_deferred` block: on its thread, by the block's end).

    On any exception the temporary file is removed and the target is untouched.
    """
    target = Path(path)
    if target.name in ("", ".", ".."):
        raise ValueError(f"cannot write to {target}: not a file name")
    folder = target.parent
    folder.mkdir(parents=True, exist_ok=True)
    import tempfile  # here: an unchanged day's run writes nothing

    fd, tmp_name = tempfile.mkstemp(dir=folder, prefix=tmp_prefix(target.name), suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp_name)
    handed_over = False
    try:
        yield tmp
        mode = target.stat().st_mode & 0o777 if target.exists() else _default_mode()
        if getattr(_deferred, "folders", None) is not None:  # in a folder_syncs_deferred block
            if _deferred.finisher is None:
                from concurrent.futures import ThreadPoolExecutor

                _deferred.finisher = ThreadPoolExecutor(1, thread_name_prefix="atomic-write")
            _deferred.finishing.append(_deferred.finisher.submit(_finish, tmp, target, mode))
            _deferred.folders[folder] = None
            handed_over = True
            return
        _finish(tmp, target, mode)
        handed_over = True
    finally:
        if not handed_over:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
    _fsync_dir(folder)


def _finish(tmp: Path, target: Path, mode: int) -> None:
    """A written temporary file given ``mode``, fsync-ed and renamed over ``target``
    (removed instead if one of these fails: the target is untouched)."""
    try:
        os.chmod(tmp, mode)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes | bytearray | memoryview) -> None:
    """Write ``data`` to ``path`` atomically (see the module docstring)."""
    with atomic_target(path) as tmp, open(tmp, "wb") as f:
        f.write(data)
        f.flush()


def atomic_write_text(path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically, encoded with ``encoding``.

    Line endings are written as given (no newline translation).
    """
    atomic_write_bytes(path, text.encode(encoding))


#: The options of every Parquet file written here (pyarrow's writer), beside the
#: byte-stream-split encoding of its floating-point columns
#: (:func:`parquet_write_options`): no dictionary encoding, which the signals' float
#: columns (nearly every value distinct) never fill but pyarrow tries first: the same
#: data, 2.5x faster to write and a fifth smaller (a 20 000-row kinematics table: 26 ms
#: and 4.1 MB instead of 65 ms and 5.3 MB).
PARQUET_WRITE_OPTIONS: dict[str, Any] = {"use_dictionary": False}


def parquet_write_options(schema: pa.Schema) -> dict[str, Any]:
    """The writer options of a Parquet file of arrow ``schema``:
    :data:`PARQUET_WRITE_OPTIONS`, and its floating-point columns byte-stream-split
    (each value's bytes stored by byte position, which Snappy then compresses: a
    signal's doubles share their sign and exponent bytes). Lossless, as plain encoding
    is: the columns read back bit for bit; a 65 000 x 35 kinematics table is written in
    44 ms instead of 68 (CPU), is 8.2 MB instead of 13.4 and reads back in 26 ms instead
    of 46. Other columns (integers, strings, booleans) are encoded as before."""
    import pyarrow as pa

    floats = [f.name for f in schema if pa.types.is_floating(f.type)]
    return {**PARQUET_WRITE_OPTIONS, "use_byte_stream_split": floats}


def atomic_write_parquet_columns(
    path: str | os.PathLike[str],
    columns: Mapping[str, np.ndarray],
    *,
    chunk_rows: int,
    dtype: np.dtype | None = None,
) -> None:
    """Write equal-length 1-D columns as the row groups of ``chunk_rows`` rows of one
    Parquet file, atomically, without the index: only one row group's columns are
    copied at a time, never a whole table (a long run's; docs/long-runs.md), and no
    pandas frame is made.

    The file is the one pyarrow's writer makes (with :func:`parquet_write_options`)
    from the frame of these columns cut into the same row chunks
    (``tests/builders/parquet_reference.py``): the schema (with its pandas metadata) of
    that frame, NaN written as null. ``dtype``: every column
    converted to it, a row group at a time (the file is then that of the frame of the
    converted columns).
    """
    import numpy as np
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    sizes = {len(v) for v in columns.values()}
    if len(sizes) != 1 or chunk_rows < 1:
        raise ValueError(f"{path}: give columns of one length and chunk_rows >= 1")
    n = sizes.pop()
    if n == 0:
        raise ValueError(f"{path}: no rows to write")
    empty = pd.DataFrame({k: np.asarray(v[:0], dtype=dtype) for k, v in columns.items()})
    schema = pa.Table.from_pandas(empty, preserve_index=False).schema
    with (
        atomic_target(path) as tmp,
        pq.ParquetWriter(tmp, schema, **parquet_write_options(schema)) as writer,
    ):
        for a in range(0, n, chunk_rows):
            arrays = [
                pa.array(np.ascontiguousarray(v[a : a + chunk_rows], dtype=dtype), from_pandas=True)
                for v in columns.values()
            ]
            writer.write_table(pa.Table.from_arrays(arrays, schema=schema))
            del arrays


# ---------------------------------------------------------------------------- JSON


def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` to plain JSON types, recursively.

    Non-finite floats become ``None`` (JSON ``null``); NumPy scalars become Python
    scalars and arrays become nested lists; tuples become lists; paths become strings;
    dataclass instances become dicts of their fields. Mapping keys that are not
    strings (ints, floats, bools, ``None``, NumPy scalars) become strings as
    :mod:`json` would write them.

    Raises
    ------
    TypeError
        For an object of another type, naming the type and where it is.
    """
    return _to_jsonable(obj, "$")


def _plain(obj: Any) -> tuple[bool, Any]:
    """``(True, obj as JSON)`` for an object of exactly a plain JSON type (a float made
    ``None`` where not finite), else ``(False, None)``: the common case, done without
    the place's name :func:`_to_jsonable` formats for its errors."""
    t = type(obj)
    if t is float:
        return True, obj if math.isfinite(obj) else None
    if t is str or t is int or t is bool or obj is None:
        return True, obj
    return False, None


def _to_jsonable(obj: Any, where: str) -> Any:
    if obj is None or isinstance(obj, bool | str):
        return obj
    import numpy as np  # here, not at the top: an unchanged day's run never loads it

    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in "biuf":
            raise TypeError(f"{where}: cannot write a numpy array of dtype {obj.dtype} as JSON")
        if obj.dtype.kind != "f" or np.isfinite(obj).all():
            return obj.tolist()  # nested lists of Python bools, ints or finite floats
        return _to_jsonable(obj.tolist(), where)
    if isinstance(obj, Mapping):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            key = _json_key(k, where)
            if key in out:
                raise TypeError(f"{where}: two keys map to the JSON key {key!r}")
            done, value = _plain(v)
            out[key] = value if done else _to_jsonable(v, f"{where}.{key}")
        return out
    if isinstance(obj, list | tuple):
        items = []
        for i, v in enumerate(obj):
            done, value = _plain(v)
            items.append(value if done else _to_jsonable(v, f"{where}[{i}]"))
        return items
    if isinstance(obj, PurePath):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return _to_jsonable(
            {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)},
            where,
        )
    raise TypeError(f"{where}: cannot write an object of type {type(obj).__name__} as JSON")


def _json_key(k: Any, where: str) -> str:
    if isinstance(k, str):
        return k
    import numpy as np

    if k is None or isinstance(k, bool | np.bool_ | int | np.integer | float | np.floating):
        scalar = _to_jsonable(k, where)
        if scalar is None and k is not None:  # a non-finite float key
            return str(float(k))  # "nan", "inf", "-inf"
        return json.dumps(scalar)  # as json writes keys: "1", "1.5", "true", "null"
    raise TypeError(f"{where}: cannot use a key of type {type(k).__name__} in JSON")


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as JSON to ``path`` atomically.

    Keys sorted, indent 2, UTF-8, a final newline; converted by :func:`to_jsonable`
    first, so NaN and infinities are written as ``null`` and NumPy types are accepted.
    """
    text = json.dumps(to_jsonable(obj), sort_keys=True, indent=2, allow_nan=False)
    atomic_write_text(path, text + "\n")


# ---------------------------------------------------------------------------- paths


def safe_join(root: str | os.PathLike[str], *parts: str | os.PathLike[str]) -> Path:
    """Join ``parts`` (untrusted relative path components) under ``root`` and refuse any
    result outside ``root``: the joined path, resolved (symlinks followed, ``..`` removed).

    A part that is absolute or holds a NUL character, or a resolved result that is not
    ``root`` or inside it (``..``, or a symlink pointing out), is a ValueError.
    """
    root_resolved = Path(root).resolve()
    for part in parts:
        s = os.fspath(part)
        if "\x00" in s:
            raise ValueError(f"path part {s!r} contains a NUL character")
        if PurePath(s).is_absolute() or s.startswith(("/", "\\")):
            raise ValueError(f"path part {s!r} is absolute; only relative parts may be joined")
    candidate = root_resolved.joinpath(*(os.fspath(p) for p in parts)).resolve()
    if not candidate.is_relative_to(root_resolved):
        raise ValueError(f"path {'/'.join(os.fspath(p) for p in parts)!r} escapes {root_resolved}")
    return candidate


#: A spreadsheet reads a cell that starts with one of these as a formula (OWASP,
#: "CSV injection").
_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def csv_text(df: Any) -> str:
    """``df`` as CSV text (no index, ``\n`` line ends), safe to open in a spreadsheet.

    Text cells (trial names, excitation labels: untrusted metadata) that start with
    ``= + - @``, a tab or a carriage return get a leading ``'``, so a spreadsheet shows
    them as text instead of evaluating them; numeric columns are written as they are.
    """
    import pandas as pd

    out = df.copy()
    for col in out.columns:
        s = out[col]
        if pd.api.types.is_object_dtype(s.dtype) or pd.api.types.is_string_dtype(s.dtype):
            out[col] = s.map(
                lambda v: "'" + v if isinstance(v, str) and v.startswith(_FORMULA_START) else v
            )
    return str(out.to_csv(index=False, lineterminator="\n"))
