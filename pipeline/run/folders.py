"""A day's folders: the raw files a day is made of, and where its outputs may go.

Output paths come from the raw files' names (:func:`stem`), never from metadata text.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pipeline.io import sha256_file

__all__ = [
    "CACHE_DIR",
    "absolute",
    "check_out_dir",
    "day_files",
    "file_identity",
    "file_sha256",
    "file_size",
    "input_hash_records",
    "input_hashes",
    "links_out",
    "remember_input_hashes",
    "stem",
]

#: The stage cache's folder inside a day's output folder.
CACHE_DIR = ".cache"

#: The files hashed (or recorded hashed, :func:`remember_input_hashes`) in this
#: process: absolute path -> (:func:`file_identity` when hashed, hex SHA-256).
_SHA256_BY_PATH: dict[str, tuple[tuple[int, ...], str]] = {}


def absolute(path: str | os.PathLike[str]) -> Path:
    """``path`` made absolute against this process's working folder, nothing else
    changed (no link followed: a day keeps its folder's name). Every path sent to a
    worker is made so first: a Dask worker has a working folder of its own."""
    return Path(path).absolute()


def stem(path: Path) -> str:
    """The trial's name, from its file name: ``04-el-centro-lqr.mcap`` -> ``04-el-centro-lqr``."""
    return path.name[: -len(".mcap")] if path.name.endswith(".mcap") else path.stem


def links_out(path: Path) -> bool:
    """``path`` is a symbolic link whose target lies outside its folder, or does not
    exist (a dangling link): it is listed as a trial file (and fails as one: the
    ingest never follows a link out of the folder), never read."""
    if not path.is_symlink():
        return False
    return not path.exists() or not path.resolve().is_relative_to(path.parent.resolve())


def file_size(path: Path) -> int:
    """The file's size in bytes; 0 for a link that is not followed (:func:`links_out`)."""
    return 0 if links_out(path) else path.stat().st_size


def day_files(day_dir: Path) -> list[Path]:
    """The day's ``*.mcap`` files, sorted by name (a symbolic link out of the folder or
    to nothing included: it is reported as a failed trial, :func:`links_out`).

    Raises
    ------
    FileNotFoundError
        No such folder, or no ``.mcap`` file in it.
    """
    if not day_dir.is_dir():
        raise FileNotFoundError(f"raw day folder not found: {day_dir}")
    files = sorted(p for p in day_dir.glob("*.mcap") if p.is_file() or p.is_symlink())
    if not files:
        raise FileNotFoundError(f"no .mcap files in {day_dir}")
    return files


def check_out_dir(day_dir: Path, out_dir: Path) -> None:
    """Raise ValueError when ``out_dir`` is (inside) the raw day folder."""
    raw, out = day_dir.resolve(), out_dir.resolve()
    if out == raw or out.is_relative_to(raw):
        raise ValueError(f"output folder {out_dir} is inside the raw day folder {day_dir}")


def file_identity(path: str | os.PathLike[str]) -> tuple[int, ...]:
    """What changes whenever a file's content can have: its device, inode, size, and
    modification and status-change times in ns (a write, a rename onto it or a restored
    modification time all set the status-change time, which no program can set back)."""
    st = os.stat(path)
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of the file at ``path``, read once while its :func:`file_identity`
    stays what it was when it was hashed (in this process, or by the run whose
    manifest recorded it: :func:`remember_input_hashes`)."""
    key = os.path.abspath(path)
    identity = file_identity(key)
    known = _SHA256_BY_PATH.get(key)
    if known is not None and known[0] == identity:
        return known[1]
    digest = sha256_file(key)
    _SHA256_BY_PATH[key] = (identity, digest)
    return digest


def _truth_files(day_dir: Path) -> list[Path]:
    truth_dir = day_dir / "truth"
    return [p for p in sorted(truth_dir.iterdir()) if p.is_file()] if truth_dir.is_dir() else []


def input_hashes(day_dir: Path, files: Sequence[Path]) -> tuple[dict[str, str], dict[str, str]]:
    """``(raw file name -> SHA-256, truth file name -> SHA-256)``; no truth: ``{}``. A
    symbolic link out of the day folder is keyed by its text (its target is never read).
    A file is hashed once while it stays unchanged (:func:`file_sha256`)."""
    hashes = {p.name: ("link:" + os.readlink(p)) if links_out(p) else file_sha256(p) for p in files}
    truth = {p.name: file_sha256(p) for p in _truth_files(day_dir)}
    return hashes, truth


def input_hash_records(day_dir: Path, files: Sequence[Path]) -> dict[str, list[Any]]:
    """The day's input files hashed in this process, as a manifest records them: the
    path relative to the day folder (``01-x.mcap``, ``truth/rig.toml``; outputs never
    name the folders they were made in) -> ``[*file_identity, sha256]``."""
    root = os.path.abspath(day_dir)
    paths = [os.path.abspath(p) for p in [*files, *_truth_files(day_dir)] if not links_out(p)]
    known = _SHA256_BY_PATH
    return {
        os.path.relpath(p, root).replace(os.sep, "/"): [*known[p][0], known[p][1]]
        for p in paths
        if p in known
    }


def remember_input_hashes(day_dir: Path, records: Mapping[str, Any] | Any) -> None:
    """Take the hashes a manifest recorded (:func:`input_hash_records`, paths relative
    to ``day_dir``) as known: a file whose identity is still the recorded one is not
    read again. Malformed records, and paths that leave the day folder, are ignored."""
    if not isinstance(records, Mapping):
        return
    root = os.path.abspath(day_dir)
    for rel, rec in records.items():
        if not (
            isinstance(rel, str)
            and isinstance(rec, list)
            and len(rec) == 6
            and all(isinstance(v, int) and not isinstance(v, bool) for v in rec[:5])
            and isinstance(rec[5], str)
        ):
            continue
        path = os.path.abspath(os.path.join(root, rel))
        if os.path.isabs(rel) or os.path.commonpath([root, path]) != root:
            continue
        _SHA256_BY_PATH.setdefault(path, (tuple(rec[:5]), rec[5]))
