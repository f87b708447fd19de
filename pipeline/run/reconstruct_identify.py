"""A day's first phases: every file ingested and reconstructed, the duplicate trial
ids' later files failed, and the day's model identified (:mod:`pipeline.run.day` runs
them, then the others).

:class:`DaySetting` is the fixed setting of one day's run that every phase shares.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.config import PipelineConfig
from pipeline.data import (
    FlagKind,
    IdentifiedModel,
    QualityFlag,
    Trial,
    TrialFlags,
    TrialMeta,
    TrialOutcome,
)
from pipeline.ingest.trial import read_trial_meta
from pipeline.run.cache import StageCache
from pipeline.run.executors import WRITE_FAULT_ERRNOS, Executor, SerialExecutor, raise_write_fault
from pipeline.run.folders import file_size, stem
from pipeline.run.jobs import (
    ReconstructedTrial,
    ReconstructJob,
    identify_model,
    read_and_reconstruct,
    reconstruct_key,
)
from pipeline.run.record_checks import DuplicateId

log = logging.getLogger(__name__)

__all__ = [
    "DaySetting",
    "Identified",
    "Reconstructions",
    "duplicate_failures",
    "identify",
    "ingest_and_reconstruct",
    "outcome",
]


@dataclass(frozen=True)
class DaySetting:
    """The fixed setting of one day's run, shared by its phases."""

    day_dir: Path
    files: tuple[Path, ...]
    out_dir: Path
    cfg: PipelineConfig
    ex: Executor
    cache: StageCache
    recorded: Mapping[str, Any]  # the previous run's output records ({} without cache)
    bar: Any
    by_stem: dict[str, Path]


def outcome(path: Path, trial: Trial | None, status: str, error: str = "") -> TrialOutcome:
    """What the run made of one raw file (the trial may be unreadable: None), with the
    ingest's flags."""
    return TrialOutcome(
        stem=stem(path),
        file=path.name,
        trial_id=trial.meta.trial_id if trial is not None else "",
        kind=trial.meta.kind if trial is not None else "",
        law=trial.meta.control_law if trial is not None else "",
        status=status,
        flags=TrialFlags(trial.flags) if trial is not None else TrialFlags(),
        error=error,
    )


# ------------------------------------------------------------- ingest + reconstruct


@dataclass(frozen=True)
class Reconstructions:
    """What :func:`ingest_and_reconstruct` made of the day's files."""

    trials: dict[str, ReconstructedTrial]  # stem -> trial and kinematics, of the files read
    keys: dict[str, str]  # stem -> reconstruction key, of every file
    failed: dict[str, TrialOutcome]
    computed: tuple[str, ...]
    seconds: dict[str, float]  # "ingest", "reconstruct": the trials' times summed, s
    failed_meta: dict[str, TrialMeta]  # stem -> the trial record of a file ingest refused


def ingest_and_reconstruct(day: DaySetting, hashes: Mapping[str, str]) -> Reconstructions:
    """Every file read and reconstructed, the longest files first (load balance)."""
    keys = {stem(p): reconstruct_key(day.cfg, p, hashes[p.name]) for p in day.files}
    order = sorted(day.files, key=lambda p: (-file_size(p), p.name))
    jobs = [ReconstructJob(p, day.cfg, day.cache.root, keys[stem(p)]) for p in order]
    failed: dict[str, TrialOutcome] = {}
    trials: dict[str, ReconstructedTrial] = {}
    computed: list[str] = []
    seconds = {"ingest": 0.0, "reconstruct": 0.0}
    failed_meta: dict[str, TrialMeta] = {}
    for p, res in zip(order, day.ex.map(read_and_reconstruct, jobs, day.bar.update), strict=True):
        s = stem(p)
        raise_write_fault(res)
        if not res.ok or res.value is None:
            failed[s] = outcome(p, None, "failed", res.error or "no result")
            if (meta := read_trial_meta(p)) is not None:
                failed_meta[s] = meta
            log.error("%s: %s", p.name, res.error)
            continue
        reconstructed, was_computed, trial_s = res.value
        seconds.update({k: seconds[k] + dt for k, dt in trial_s.items()})
        trials[s] = reconstructed
        if was_computed:
            computed.append(s)
        if reconstructed.kinematics is None:
            failed[s] = outcome(p, reconstructed.trial, "failed", reconstructed.reconstruct_error)
    return Reconstructions(trials, keys, failed, tuple(computed), seconds, failed_meta)


def duplicate_failures(
    day: DaySetting, recon: Reconstructions, dup: dict[str, DuplicateId]
) -> dict[str, TrialOutcome]:
    """The files of a duplicate-id group after its first fail (unless failed already)."""
    failed = {}
    for s, d in dup.items():
        if not d.first and s not in recon.failed:
            failed[s] = outcome(day.by_stem[s], recon.trials[s].trial, "failed", str(d.flag))
    return failed


# ------------------------------------------------------------------------- identify


@dataclass(frozen=True)
class Identified:
    """The day's model as :func:`identify` made it (or why it could not)."""

    model: IdentifiedModel | None  # None: identification failed
    frfs: dict[str, Any]
    key: str
    computed: bool
    no_model: dict[str, QualityFlag]  # every trial's no_model flag, when it failed


def identify(
    day: DaySetting, good: dict[str, ReconstructedTrial], reconstruct_keys: dict[str, str]
) -> Identified:
    """The day's model from the good trials; when it fails every trial is flagged
    ``no_model`` with the reason (its measured cells stand, the simulated ones are empty)."""
    try:
        ex = None if isinstance(day.ex, SerialExecutor) else day.ex  # the refits on workers
        model, frfs, key, computed = identify_model(good, day.cfg, day.cache, reconstruct_keys, ex)
    except Exception as exc:  # every trial then fails with the reason (not the disk)
        if isinstance(exc, OSError) and exc.errno in WRITE_FAULT_ERRNOS:
            raise
        log.error("%s: identification failed: %s", day.day_dir.name, exc)
        why = f"identification of the day failed: {type(exc).__name__}: {exc}; not re-simulated"
        flag = QualityFlag(FlagKind.NO_MODEL, "/model/structure", detail=why)
        return Identified(None, {}, "", False, dict.fromkeys(good, flag))
    return Identified(model, frfs, key, computed, {})
