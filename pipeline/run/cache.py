"""Content-addressed cache of stage outputs.

A stage's output is stored under the hash of everything it depends on: the input
files' content hashes, the stage's config, the keys of the stage outputs it consumes
and the code version (:func:`code_version`, a hash of the package's source and
templates). Entries are pickles written atomically (temporary file + ``os.replace``),
so a run killed at any point leaves either a whole entry or none.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import pickle
import tempfile
from functools import lru_cache
from pathlib import Path
from typing import Any

from pipeline.version import __version__

log = logging.getLogger(__name__)

__all__ = ["StageCache", "code_version", "make_key"]


#: Libraries whose version can change a stage's numbers; part of :func:`code_version`.
_DEPENDENCIES = ("numpy", "scipy", "pandas", "pyarrow", "numba", "matplotlib", "rerun-sdk", "mcap")


def _dependency_versions() -> list[str]:
    from importlib import metadata

    out = []
    for name in _DEPENDENCIES:
        try:
            out.append(f"{name}=={metadata.version(name)}")
        except metadata.PackageNotFoundError:
            out.append(f"{name}==absent")
    return out


@lru_cache(maxsize=1)
def code_version() -> str:
    """Hash of the package's Python sources and templates and of the versions of the
    libraries the stages compute with (an upgrade of scipy invalidates the cache)."""
    root = Path(__file__).parent.parent  # the package folder, pipeline/
    h = hashlib.sha256(__version__.encode())
    h.update("\n".join(_dependency_versions()).encode())
    for p in sorted(root.rglob("*")):
        if p.suffix in (".py", ".jinja", ".css") and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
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
        p = self._path(stage, key)
        try:
            with p.open("rb") as f:
                return pickle.load(f)
        except FileNotFoundError:
            return None
        except Exception as exc:  # a damaged entry is rebuilt, never trusted
            log.warning("cache entry %s unreadable (%s): rebuilding", p, exc)
            return None

    def put(self, stage: str, key: str, value: Any) -> None:
        if self.root is None:
            return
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
