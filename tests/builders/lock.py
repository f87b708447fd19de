"""Whether this environment runs the locked dependency set (``requirements-lock.txt``).

Some results are reproducible to the bit only with the versions they were made with:
the committed embedded day is byte-identical to a rebuild under the lock, and close
(within stated tolerances) under any other release. :func:`lock_mismatches` tells the
tests which case they are in.
"""

from __future__ import annotations

import os
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

LOCK_FILE = Path(__file__).resolve().parents[2] / "requirements-lock.txt"


def locked_versions(path: Path = LOCK_FILE) -> dict[str, str]:
    """The pinned version of every package the lock gives this environment (markers
    evaluated here), by canonical name."""
    pins: dict[str, str] = {}
    for raw in path.read_text(encoding="utf-8").splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        req = Requirement(line)
        if req.marker is not None and not req.marker.evaluate():
            continue
        (spec,) = req.specifier
        if spec.operator != "==":
            raise ValueError(f"{path.name}: {line!r} is not an exact pin")
        pins[canonicalize_name(req.name)] = spec.version
    return pins


def lock_mismatches(path: Path = LOCK_FILE) -> dict[str, tuple[str, str | None]]:
    """Packages whose installed version is not the locked one: name -> (locked,
    installed or None when not installed). Empty under the lock."""
    out: dict[str, tuple[str, str | None]] = {}
    for name, locked in locked_versions(path).items():
        try:
            installed: str | None = metadata.version(name)
        except metadata.PackageNotFoundError:
            installed = None
        if installed != locked:
            out[name] = (locked, installed)
    return out


def require_lock_or_skip() -> None:
    """Skip the calling test unless the locked versions are installed; in CI (``CI``
    set) fail instead, since CI installs from the lock and must run every test."""
    import pytest

    diffs = lock_mismatches()
    if not diffs:
        return
    listed = ", ".join(f"{n} {i} (lock {lk})" for n, (lk, i) in sorted(diffs.items()))
    if os.environ.get("CI"):
        pytest.fail(f"CI must install from requirements-lock.txt; differs: {listed}")
    pytest.skip(f"needs the locked versions; installed differ: {listed}")
