"""The day's Rerun recordings plan: which processed trials' ``trials/STEM.rrd`` to
write, each with the cache key it is made from, and which the previous run wrote
from the same key (kept as they are). :mod:`pipeline.run.day` writes them on the
executor's workers (:func:`pipeline.run.jobs.write_rrd`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.config import PipelineConfig
from pipeline.data import IdentifiedModel, TrialResult
from pipeline.io import safe_join
from pipeline.run.cache import code_version, make_key
from pipeline.run.jobs import RrdJob, recorded_part
from pipeline.run.manifest import unchanged

__all__ = ["RecordingsPlan", "plan_recordings"]


@dataclass(frozen=True)
class RecordingsPlan:
    """The recordings to write (``jobs``), their keys (relative path -> key) and those
    unchanged since the last run (relative path -> key)."""

    jobs: tuple[RrdJob, ...]  # the recordings to write
    keys: dict[str, str]  # rel -> key, of the recordings to write
    unchanged: dict[str, str]  # rel -> key, of those as the previous run wrote them


def plan_recordings(
    cfg: PipelineConfig,
    out_dir: Path,
    recorded: Mapping[str, Any],
    results: Sequence[TrialResult],
    model: IdentifiedModel | None,
    model_key: str,
    out_keys: Mapping[str, str],
) -> RecordingsPlan:
    """The processed trials' Rerun recordings in ``out_dir``, those the previous run
    wrote from the same key (``recorded``, its output records) apart; none when
    ``cfg.report.rerun`` is off. ``out_keys`` are the keys of the trials' parquet
    files, ``model_key`` the day model's."""
    jobs: list[RrdJob] = []
    keys: dict[str, str] = {}
    kept: dict[str, str] = {}
    if not cfg.report.rerun:
        return RecordingsPlan((), keys, kept)
    for r in results:
        if r.outcome.status != "processed" or r.kinematics is None:
            continue
        n_st = model.masses_kg.size if model is not None else r.kinematics.n_stories
        s = r.outcome.stem
        rel = f"trials/{s}.rrd"
        key = make_key(
            "rrd",
            code_version(),
            cfg.hash("report"),
            out_keys.get(f"trials/{s}/kinematics.parquet", ""),
            out_keys.get(f"trials/{s}/simulation.parquet", ""),
            model_key,
            dataclasses.asdict(r.outcome),
        )
        if unchanged(out_dir, rel, recorded.get(rel), key):
            kept[rel] = key
            continue
        keys[rel] = key
        jobs.append(
            RrdJob(
                recorded_part(r),
                safe_join(out_dir, "trials", f"{s}.rrd"),
                cfg.report.rerun_exaggeration,
                n_st,
                cfg.report.story_height_m,
                model.control_floor if model is not None else 1,
            )
        )
    return RecordingsPlan(tuple(jobs), keys, kept)
