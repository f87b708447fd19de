"""A day's ``manifest.json``: what made its outputs, and the outputs as they were written.

The manifest records the day's keys (the raw files' and truth files' hashes, the
config, the code version) and every output file written with its size and
modification time. A run whose keys match and whose outputs are all as recorded
returns at once (:func:`is_current`). The manifest is removed before a run writes
anything (:func:`open_outputs`) and written last (:func:`record_outputs`), so a run
killed at any point (SIGKILL included) leaves no manifest, and the next run redoes the
day from the stage cache. Files a previous run wrote that this run does not (a trial
removed from the day) are deleted (:func:`remove_stale`).
"""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path
from typing import Any

from pipeline.config import PipelineConfig
from pipeline.io import atomic_write_json, safe_join, sha256_file
from pipeline.run.cache import code_version, make_key
from pipeline.run.folders import CACHE_DIR, day_files, input_hashes

log = logging.getLogger(__name__)

__all__ = [
    "MANIFEST",
    "MANIFEST_FORMAT",
    "is_current",
    "open_outputs",
    "read_manifest",
    "record_outputs",
    "remove_stale",
    "remove_temporaries",
    "source_key",
    "unchanged",
]

MANIFEST = "manifest.json"
MANIFEST_FORMAT = 2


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
    if isinstance(config, PipelineConfig):
        return "typed:" + config.hash()
    try:
        return "toml:" + sha256_file(config)
    except OSError:
        return f"unreadable:{config}"  # load_config reports it


def source_key(day_dir: Path, config: PipelineConfig | str | Path | None) -> str:
    """The key of what a day's outputs are made from: its raw and truth files, the
    config (as given, not loaded) and the code version."""
    files = day_files(day_dir)
    hashes, truth = input_hashes(day_dir, files)
    return make_key("day-source", code_version(), _config_fingerprint(config), hashes, truth)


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
) -> None:
    """Write the manifest of the outputs this run wrote (relative path -> the key it
    was made from), after removing those of the previous run it did not write."""
    outputs = {rel: _stat_record(out_dir / rel, key) for rel, key in sorted(written.items())}
    remove_stale(out_dir, previous, set(outputs))
    atomic_write_json(
        out_dir / MANIFEST,
        {
            "format": MANIFEST_FORMAT,
            "source_key": source_key,
            "day_key": day_key,
            "outputs": outputs,
        },
    )
