"""A day's folders: the raw files a day is made of, and where its outputs may go.

Output paths come from the raw files' names (:func:`stem`), never from metadata text.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from pipeline.io import sha256_file

__all__ = [
    "CACHE_DIR",
    "absolute",
    "check_out_dir",
    "day_files",
    "file_size",
    "input_hashes",
    "links_out",
    "stem",
]

#: The stage cache's folder inside a day's output folder.
CACHE_DIR = ".cache"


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


def input_hashes(day_dir: Path, files: Sequence[Path]) -> tuple[dict[str, str], dict[str, str]]:
    """``(raw file name -> SHA-256, truth file name -> SHA-256)``; no truth: ``{}``. A
    symbolic link out of the day folder is keyed by its text (its target is never read)."""
    hashes = {p.name: ("link:" + os.readlink(p)) if links_out(p) else sha256_file(p) for p in files}
    truth_dir = day_dir / "truth"
    truth = (
        {p.name: sha256_file(p) for p in sorted(truth_dir.iterdir()) if p.is_file()}
        if truth_dir.is_dir()
        else {}
    )
    return hashes, truth
