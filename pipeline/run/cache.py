"""Content-addressed cache of stage outputs.

A stage's output is stored under the hash of everything it depends on: the input
files' content hashes, the stage's config, the keys of the stage outputs it consumes
and the code version (:func:`code_version`, a hash of the package's source and
templates). Entries are pickles written atomically (temporary file + ``os.replace``),
so a run killed at any point leaves either a whole entry or none. Reading an entry
touches its modification time, so "oldest" means least recently used.

The cache grows by one entry a changed input, config or code version; :func:`prune`
removes entries (``shaketable cache prune``): those no current output was made from
first, least recently used first, down to a size (or all of them).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import re
import sys
from collections.abc import Collection
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from pipeline.version import __version__

log = logging.getLogger(__name__)

__all__ = [
    "CacheEntry",
    "PruneResult",
    "StageCache",
    "cache_entries",
    "code_version",
    "make_key",
    "prune",
]


#: Libraries whose version can change a stage's numbers; part of :func:`code_version`.
_DEPENDENCIES = ("numpy", "scipy", "pandas", "pyarrow", "numba", "matplotlib", "rerun-sdk", "mcap")


def _normalised(name: str) -> str:
    """A distribution's name as its ``.dist-info`` folder spells it (PEP 503, PEP 427)."""
    return re.sub(r"[-_.]+", "_", name).lower()


def _dependency_versions() -> list[str]:
    """``name==version`` of each of :data:`_DEPENDENCIES`, as the first
    ``<name>-<version>.dist-info`` (or ``.egg-info``) folder on ``sys.path`` names it:
    the distribution ``importlib.metadata`` would find, read from one directory listing
    a path entry instead of its metadata files (the warm path stays fast)."""
    wanted = {_normalised(name): name for name in _DEPENDENCIES}
    found: dict[str, str] = {}
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for folder in names:
            stem, dot, suffix = folder.rpartition(".")
            if not dot or suffix not in ("dist-info", "egg-info"):
                continue
            name, dash, version = stem.partition("-")
            key = _normalised(name)
            if dash and key in wanted and key not in found:
                found[key] = version.partition("-")[0]  # an egg-info's "-py3.11" goes
    return [f"{wanted[key]}=={found.get(key, 'absent')}" for key in wanted]


def _source_files(root: Path) -> list[tuple[str, str]]:
    """``(path relative to root, absolute path)`` of the package's sources and
    templates (``.py``, ``.jinja``, ``.css``), sorted by relative path."""
    out = []
    for folder, dirs, files in os.walk(root):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        rel_folder = os.path.relpath(folder, root)
        for name in files:
            if name.endswith((".py", ".jinja", ".css")):
                rel = name if rel_folder == "." else os.path.join(rel_folder, name)
                out.append((rel, os.path.join(folder, name)))
    return sorted(out, key=lambda pair: Path(pair[0]).parts)


@lru_cache(maxsize=1)
def code_version() -> str:
    """Hash of the package's Python sources and templates and of the versions of the
    libraries the stages compute with (an upgrade of scipy invalidates the cache)."""
    root = Path(__file__).parent.parent  # the package folder, pipeline/
    h = hashlib.sha256(__version__.encode())
    h.update("\n".join(_dependency_versions()).encode())
    for rel, path in _source_files(root):
        h.update(rel.encode())
        with open(path, "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:16]


def make_key(*parts: Any) -> str:
    """A stable key from JSON-able parts."""
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:32]


class StageCache:
    """Pickled stage outputs under ``root/<stage>/<key>.pkl``; ``root=None`` disables."""

    def __init__(self, root: Path | None) -> None:
        self.root = root

    def _path(self, stage: str, key: str) -> Path:
        assert self.root is not None
        return self.root / stage / f"{key}.pkl"

    def get(self, stage: str, key: str) -> Any | None:
        if self.root is None:
            return None
        import pickle  # here: an unchanged day's run reads no entry

        p = self._path(stage, key)
        try:
            with p.open("rb") as f:
                value = pickle.load(f)
        except FileNotFoundError:
            return None
        except Exception as exc:  # a damaged entry is rebuilt, never trusted
            log.warning("cache entry %s unreadable (%s): rebuilding", p, exc)
            return None
        with contextlib.suppress(OSError):  # a read-only cache still serves
            os.utime(p)  # used now: the last to be pruned
        return value

    def put(self, stage: str, key: str, value: Any) -> None:
        if self.root is None:
            return
        import pickle
        import tempfile

        p = self._path(stage, key)
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=".tmp-", suffix=".pkl")
        try:
            with os.fdopen(fd, "wb") as f:
                pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, p)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


# ----------------------------------------------------------------------- pruning


@dataclass(frozen=True)
class CacheEntry:
    """One stored stage output: ``<root>/<stage>/<key>.pkl``."""

    stage: str
    key: str
    path: Path
    size: int  # bytes
    mtime_ns: int  # last written or read

    @property
    def name(self) -> str:
        """``<stage>/<key>``, as the manifest lists it."""
        return f"{self.stage}/{self.key}"


def cache_entries(root: Path) -> list[CacheEntry]:
    """Every entry under ``root`` (temporary files of unfinished writes excluded),
    sorted by name."""
    out: list[CacheEntry] = []
    if not root.is_dir():
        return out
    for stage_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        for p in sorted(stage_dir.glob("*.pkl")):
            if p.name.startswith(".") or not p.is_file():
                continue
            st = p.stat()
            out.append(CacheEntry(stage_dir.name, p.stem, p, st.st_size, st.st_mtime_ns))
    return out


@dataclass(frozen=True)
class PruneResult:
    """What :func:`prune` removed and kept."""

    removed: tuple[CacheEntry, ...]
    kept: tuple[CacheEntry, ...]

    @property
    def removed_bytes(self) -> int:
        return sum(e.size for e in self.removed)

    @property
    def kept_bytes(self) -> int:
        return sum(e.size for e in self.kept)


def prune(
    root: Path,
    referenced: Collection[str] = (),
    *,
    max_bytes: int | None = None,
    remove_all: bool = False,
) -> PruneResult:
    """Remove cache entries under ``root``.

    ``referenced`` names (``<stage>/<key>``) the entries the current outputs were made
    from. Candidates are taken in order: unreferenced entries, least recently used
    first, then referenced ones, least recently used first. Without ``max_bytes`` every
    unreferenced entry goes; with it, candidates go in that order until the cache holds
    at most ``max_bytes``; ``remove_all`` removes every entry. The caller holds the
    output folder's lock (:func:`pipeline.run.manifest.output_lock`).
    """
    if max_bytes is not None and max_bytes < 0:
        raise ValueError(f"max_bytes must be >= 0, got {max_bytes}")
    refs = set(referenced)
    entries = cache_entries(root)
    order = sorted(entries, key=lambda e: (e.name in refs, e.mtime_ns, e.name))
    total = sum(e.size for e in entries)
    removed: list[CacheEntry] = []
    for e in order:
        if not remove_all and (e.name in refs if max_bytes is None else total <= max_bytes):
            break
        e.path.unlink(missing_ok=True)
        removed.append(e)
        total -= e.size
    gone = {e.name for e in removed}
    kept = tuple(e for e in entries if e.name not in gone)
    return PruneResult(tuple(sorted(removed, key=lambda e: e.name)), kept)
