"""A day's ``manifest.json``: what made its outputs, and the outputs as they were written.

The manifest records the day's keys (the raw files' and truth files' hashes, the
config, the code version), every output file written with its size and
modification time, and the input files' hashes with the files' identities (inode,
size, modification and status-change times: :func:`pipeline.run.folders.file_sha256`),
so that the next run reads an unchanged raw file only to process it. A run whose keys
match and whose outputs are all as recorded returns at once (:func:`is_current`). The
manifest is removed before a run writes anything (:func:`open_outputs`) and written
last (:func:`record_outputs`), so a run killed at any point (SIGKILL included) leaves
no manifest, and the next run redoes the day from the stage cache. Files a previous
run wrote that this run does not (a trial removed from the day) are deleted
(:func:`remove_stale`).

One run at a time writes an output folder: :func:`output_lock` holds an exclusive
``flock`` on ``<out>/.lock`` while a run (or ``shaketable cache prune``) works in it.
A second run into the same folder fails at once with :class:`OutputLocked` (exit code
2), or waits up to ``wait_s`` for the first to finish. The kernel releases the lock
when its holder ends, however it ends (SIGKILL included), so a killed run never leaves
a folder locked. The manifest also lists the stage-cache entries its outputs were made
from (:func:`cache_references`), which ``shaketable cache prune`` keeps longest.
"""

from __future__ import annotations

import fcntl
import json
import logging
import os
import shutil
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.errors import UsageError
from pipeline.io import atomic_write_json, safe_join, sha256_file
from pipeline.run.cache import PruneResult, code_version, make_key, prune
from pipeline.run.folders import CACHE_DIR, day_files, input_hashes, remember_input_hashes

if TYPE_CHECKING:
    from pipeline.config import PipelineConfig

log = logging.getLogger(__name__)

__all__ = [
    "LOCK",
    "MANIFEST",
    "MANIFEST_FORMAT",
    "OutputLocked",
    "OutputNotWritable",
    "cache_references",
    "is_current",
    "open_outputs",
    "output_lock",
    "prune_cache",
    "read_manifest",
    "record_outputs",
    "remove_stale",
    "remove_temporaries",
    "source_key",
    "unchanged",
]

MANIFEST = "manifest.json"
MANIFEST_FORMAT = 2

#: The lock file of an output folder (empty unless a run holds it: then its holder).
LOCK = ".lock"

#: How often a run waiting for an output folder tries its lock again, s.
LOCK_POLL_S = 0.1


def read_manifest(path: Path) -> dict[str, Any]:
    """The manifest at ``path``; ``{}`` when missing, unreadable or of another format."""
    try:
        m = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as exc:
        log.warning("ignoring unreadable manifest %s: %s", path, exc)
        return {}
    if not isinstance(m, dict) or m.get("format") != MANIFEST_FORMAT:
        return {}
    if not isinstance(m.get("outputs"), dict):
        return {}
    return m


def _stat_record(path: Path, key: str = "") -> dict[str, Any]:
    st = path.stat()
    return {"key": key, "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def unchanged(out_dir: Path, rel: str, rec: Any, key: str | None = None) -> bool:
    """Output ``rel`` is as a previous run recorded it (and was made from ``key``)."""
    if not isinstance(rec, dict) or (key is not None and (not key or rec.get("key") != key)):
        return False
    try:
        st = (out_dir / rel).stat()
    except OSError:
        return False
    return bool(st.st_size == rec.get("size") and st.st_mtime_ns == rec.get("mtime_ns"))


def _outputs_current(out_dir: Path, outputs: dict[str, Any]) -> bool:
    return bool(outputs) and all(unchanged(out_dir, rel, rec) for rel, rec in outputs.items())


def _config_fingerprint(config: PipelineConfig | str | Path | None) -> str:
    """What the config is, without loading it (the warm path must stay fast)."""
    if config is None:
        return "defaults"  # the defaults live in the code: code_version covers them
    if not isinstance(config, str | os.PathLike):  # a PipelineConfig (not imported here)
        return "typed:" + config.hash()
    try:
        return "toml:" + sha256_file(config)
    except OSError:
        return f"unreadable:{config}"  # load_config reports it


def source_key(
    day_dir: Path, config: PipelineConfig | str | Path | None, out_dir: Path | None = None
) -> str:
    """The key of what a day's outputs are made from: its name (the report says which
    day it is), raw and truth files, the config (as given, not loaded) and the code
    version. With ``out_dir``, the input hashes its manifest recorded are taken for
    the files still as they were then (:func:`pipeline.run.folders.file_sha256`): an
    unchanged day is recognised without reading its raw files."""
    if out_dir is not None:
        remember_input_hashes(day_dir, read_manifest(out_dir / MANIFEST).get("inputs"))
    files = day_files(day_dir)
    hashes, truth = input_hashes(day_dir, files)
    return make_key(
        "day-source", code_version(), day_dir.name, _config_fingerprint(config), hashes, truth
    )


def is_current(out_dir: Path, key: str) -> bool:
    """The outputs in ``out_dir`` were made from ``key`` and are all as written."""
    m = read_manifest(out_dir / MANIFEST)
    return bool(
        m.get("source_key") == key
        and (out_dir / "summary.json").is_file()
        and _outputs_current(out_dir, m["outputs"])
    )


def remove_stale(out_dir: Path, previous: dict[str, Any], now: set[str]) -> None:
    """Delete files a previous run wrote that this run did not."""
    for rel in sorted(set(previous) - now):
        try:
            p = safe_join(out_dir, rel)
        except ValueError:
            continue
        if p.is_file():
            log.info("removing %s: no longer an output of the day", p)
            p.unlink(missing_ok=True)
            parent = p.parent
            while parent != out_dir.resolve() and parent.is_dir() and not any(parent.iterdir()):
                parent.rmdir()
                parent = parent.parent


def remove_temporaries(out_dir: Path) -> None:
    """Temporary files a killed run left behind (atomic writes that never finished)."""
    for pattern in (".*.tmp", ".tmp-*.pkl"):
        for p in out_dir.rglob(pattern):
            if p.is_file():
                p.unlink(missing_ok=True)


def open_outputs(out_dir: Path, use_cache: bool) -> dict[str, Any]:
    """Make ready to write a day's outputs; returns the previous run's output records.

    Removes the manifest (from here on the outputs may be half old, half new), the
    stage cache when ``use_cache`` is False, and a killed run's temporary files.
    """
    manifest_path = out_dir / MANIFEST
    previous: dict[str, Any] = read_manifest(manifest_path).get("outputs", {})
    out_dir.mkdir(parents=True, exist_ok=True)
    # From here on the outputs may be half old, half new: no manifest until the end.
    manifest_path.unlink(missing_ok=True)
    if not use_cache:
        shutil.rmtree(out_dir / CACHE_DIR, ignore_errors=True)
    remove_temporaries(out_dir)
    return previous


def record_outputs(
    out_dir: Path,
    written: dict[str, str],
    previous: dict[str, Any],
    *,
    source_key: str,
    day_key: str,
    cache_entries: Sequence[str] = (),
    inputs: Mapping[str, Any] | None = None,
) -> None:
    """Write the manifest of the outputs this run wrote (relative path -> the key it
    was made from), after removing those of the previous run it did not write.
    ``cache_entries``: the stage-cache entries (``<stage>/<key>``) they came from;
    ``inputs``: the input files' hashes with their identities
    (:func:`pipeline.run.folders.input_hash_records`)."""
    outputs = {rel: _stat_record(out_dir / rel, key) for rel, key in sorted(written.items())}
    remove_stale(out_dir, previous, set(outputs))
    atomic_write_json(
        out_dir / MANIFEST,
        {
            "format": MANIFEST_FORMAT,
            "source_key": source_key,
            "day_key": day_key,
            "outputs": outputs,
            "cache": sorted(set(cache_entries)),
            "inputs": dict(inputs or {}),
        },
    )


def cache_references(out_dir: Path) -> set[str]:
    """The stage-cache entries (``<stage>/<key>``) the current manifest's outputs were
    made from; empty without a manifest."""
    refs = read_manifest(out_dir / MANIFEST).get("cache", [])
    return {str(r) for r in refs} if isinstance(refs, list) else set()


# ------------------------------------------------------------------- the folder lock


class OutputLocked(UsageError):
    """Another run is writing the output folder (exit code 2)."""


class OutputNotWritable(UsageError):
    """The output folder (or its ``.lock``) cannot be created or opened for writing: a
    read-only file system, no permission (exit code 2; nothing written)."""


def _holder(path: Path) -> str:
    """Who holds the lock at ``path``, as its holder wrote it (may be empty)."""
    try:
        info = json.loads(path.read_text(encoding="utf-8") or "{}")
    except (OSError, ValueError):
        return ""
    if not isinstance(info, dict) or "pid" not in info:
        return ""
    return (
        f" (pid {info.get('pid')} on {info.get('host', '?')}, since {info.get('since', '?')}:"
        f" {info.get('command', '')})"
    )


def _try_lock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


@contextmanager
def output_lock(out_dir: Path, wait_s: float = 0.0, command: str = "run") -> Iterator[Path]:
    """Hold ``<out_dir>/.lock`` exclusively (creating the folder) while the block runs.

    ``wait_s``: how long to wait for another holder to finish (0: not at all).
    ``command`` is written into the lock file for the message another run gets.

    Raises
    ------
    OutputLocked
        Another process holds the lock (after ``wait_s``); the message names it.
    OutputNotWritable
        The folder or its lock file cannot be made (read-only, no permission).
    """
    if not wait_s >= 0:
        raise ValueError(f"wait_s must be >= 0, got {wait_s!r}")
    path = out_dir / LOCK
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        raise OutputNotWritable(
            f"output folder {out_dir} cannot be written ({exc.strerror}: "
            f"{exc.filename or path}); nothing written; make it writable or pass another --out"
        ) from None
    try:
        deadline = time.monotonic() + wait_s
        waiting = False
        while not _try_lock(fd):
            if wait_s > 0 and not waiting:
                waiting = True
                log.warning(
                    "output folder %s is in use by another shaketable command%s: waiting "
                    "up to %g s for it to finish",
                    out_dir,
                    _holder(path),
                    wait_s,
                )
            if time.monotonic() >= deadline:
                waited = f" after waiting {wait_s:g} s" if wait_s > 0 else ""
                raise OutputLocked(
                    f"output folder {out_dir} is in use by another shaketable "
                    f"command{_holder(path)}{waited}; wait for it to finish (or pass "
                    "--wait SECONDS), or write to another --out"
                )
            time.sleep(LOCK_POLL_S)
        info = {
            "pid": os.getpid(),
            "host": os.uname().nodename,  # socket.gethostname(), without loading socket
            "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "command": command,
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)
        try:
            yield path
        finally:
            os.ftruncate(fd, 0)  # an idle folder's lock file is empty
    finally:
        os.close(fd)  # releases the lock


def prune_cache(
    out_dir: Path,
    *,
    max_bytes: int | None = None,
    remove_all: bool = False,
    wait_s: float = 0.0,
) -> PruneResult:
    """Prune the stage cache of the output folder ``out_dir`` (``shaketable cache
    prune``), holding its lock: the entries the current manifest does not list go
    first, least recently used first (:func:`pipeline.run.cache.prune`).

    Raises
    ------
    FileNotFoundError
        ``out_dir`` is not a folder.
    OutputLocked
        A run is writing ``out_dir``.
    """
    if not out_dir.is_dir():
        raise FileNotFoundError(f"output folder not found: {out_dir}")
    with output_lock(out_dir, wait_s, command="cache prune"):
        refs = cache_references(out_dir)
        if not refs:
            log.warning("%s: no manifest lists the cache: every entry counts as unused", out_dir)
        return prune(out_dir / CACHE_DIR, refs, max_bytes=max_bytes, remove_all=remove_all)
