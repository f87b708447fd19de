"""The stage jobs of a day, each through the stage cache.

Per trial, in the workers (a top-level function of one frozen, picklable job each):
:func:`run_front` (ingest + reconstruct), :func:`run_back` (re-simulate, and write the
trial's parquet files), :func:`write_rrd` (the trial's Rerun recording). For the day,
in the main process: :func:`identify_model`, then per controlled trial
:func:`trial_loop_health` (fast: the margins of a small loop). Every cache key holds
the code version (:func:`pipeline.run.cache.code_version`), the stage's config and the keys of the
stage outputs it consumes, so a changed trial re-runs only its own stages (and, for an
identification run, identification and every back stage).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.config import PipelineConfig
from pipeline.data import (
    IdentifiedModel,
    Kinematics,
    LoopHealth,
    ProcessingStep,
    SimulationResult,
    Trial,
    TrialResult,
)
from pipeline.io import atomic_write_parquet, atomic_write_parquet_columns, safe_join
from pipeline.run.cache import StageCache, code_version, make_key

log = logging.getLogger(__name__)

__all__ = [
    "STAGE_MODULES",
    "BackJob",
    "Front",
    "FrontJob",
    "RrdJob",
    "back_key",
    "front_key",
    "identify_model",
    "loop_health_key",
    "run_back",
    "run_front",
    "trial_loop_health",
    "write_rrd",
]

#: The modules of the stages the jobs run (with their packages): imported before local
#: workers are forked, so that each starts with them.
STAGE_MODULES = (
    "pipeline.ingest.trial",
    "pipeline.reconstruct.trial",
    "pipeline.identify.day",
    "pipeline.resimulate",
    "pipeline.compare",
    "pipeline.report.html",
    "pipeline.report.rerun_export",
)


# ------------------------------------------------------------- ingest + reconstruct


@dataclass(frozen=True)
class FrontJob:
    path: Path
    config: PipelineConfig
    cache_root: Path | None
    key: str


@dataclass(frozen=True)
class Front:
    """A trial as read, and its kinematics (None, with the reason, when reconstruction
    failed)."""

    trial: Trial
    kinematics: Kinematics | None
    reconstruct_error: str = ""


def front_key(cfg: PipelineConfig, path: Path, sha256: str) -> str:
    """The key of a file's :class:`Front`."""
    # the file name is part of the key: the stem names the trial's outputs
    return make_key("front", code_version(), cfg.hash("ingest", "reconstruct"), path.name, sha256)


#: The DAQ channels the stages after reconstruction read from ``Trial.daq``: the
#: actuator run's command and piston (identification, re-simulation of that run).
DAQ_KEPT_AFTER_RECONSTRUCT = ("actuator_cmd", "actuator_disp")


def without_native_samples(trial: Trial, reconstructed: bool = False) -> Trial:
    """The trial without its topics' native samples (metadata kept) and, once
    ``reconstructed``, without the DAQ-base channels no later stage reads (all but
    :data:`DAQ_KEPT_AFTER_RECONSTRUCT`: the motion sensors, load cells and velocity
    channels live on in the kinematics).

    Later stages use the DAQ-base signals (``Trial.daq`` and the aligned controller
    and table signals) and the channel metadata only; the native copies, and the
    reconstructed channels, would double what the cache stores, what workers send back
    and what a long run holds in memory (docs/long-runs.md).
    """
    import numpy as np

    empty = np.zeros(0)
    channels = {
        topic: dataclasses.replace(ch, t_s=empty, values_si=empty, valid=np.zeros(0, bool))
        for topic, ch in trial.channels.items()
    }
    kept = "channel metadata, DAQ-base signals"
    daq = trial.daq
    if reconstructed:
        daq = {k: v for k, v in trial.daq.items() if k in DAQ_KEPT_AFTER_RECONSTRUCT}
        kept = f"channel metadata, DAQ-base {', '.join(daq) or 'none'}, controller and table"
    step = ProcessingStep("drop_native_samples", {"kept": kept})
    return dataclasses.replace(trial, channels=channels, daq=daq, steps=(*trial.steps, step))


def run_front(job: FrontJob) -> tuple[Front, bool]:
    """Ingest and reconstruct one file (cached). Returns ``(front, computed)``."""
    cache = StageCache(job.cache_root)
    hit = cache.get("front", job.key)
    if isinstance(hit, Front):
        if hit.trial.path != job.path:  # the same file, now in another folder
            hit = dataclasses.replace(hit, trial=dataclasses.replace(hit.trial, path=job.path))
        return hit, False
    from pipeline.ingest import read_trial
    from pipeline.reconstruct import reconstruct

    trial = read_trial(job.path, pre_start_required_s=job.config.ingest.pre_start_required_s)
    try:
        kin = reconstruct(trial, job.config.reconstruct)
        front = Front(without_native_samples(trial, reconstructed=True), kin)
    except Exception as exc:  # the trial fails, the day goes on
        log.warning("%s: reconstruction failed: %s", job.path.name, exc)
        front = Front(trial, None, f"reconstruction failed: {type(exc).__name__}: {exc}")
    cache.put("front", job.key, front)
    del trial
    release_freed_memory()
    return front, True


# ------------------------------------------------------------------------- identify


def identify_model(
    fronts: dict[str, Front], config: PipelineConfig, cache: StageCache, front_keys: dict[str, str]
) -> tuple[IdentifiedModel, dict[str, Any], str, bool]:
    """The day's model (cached): ``(model, frfs by stem, key, computed)``.

    The key holds the front keys of the identification runs only: a changed
    earthquake trial does not re-identify the day.
    """
    from pipeline.identify import identify_day

    usable = {s: f for s, f in sorted(fronts.items()) if f.kinematics is not None}
    id_stems = sorted(
        s
        for s, f in usable.items()
        if f.trial.meta.kind in ("identification", "actuator_identification")
    )
    key = make_key(
        "identify", code_version(), config.hash("identify"), [front_keys[s] for s in id_stems]
    )
    hit = cache.get("identify", key)
    if isinstance(hit, tuple) and len(hit) == 2:
        return hit[0], hit[1], key, False
    trials = [f.trial for f in usable.values()]
    kins = {s: f.kinematics for s, f in usable.items() if f.kinematics is not None}
    model, frfs = identify_day(trials, kins, config.identify)
    cache.put("identify", key, (model, frfs))
    release_freed_memory()
    return model, frfs, key, True


# ------------------------------------------------------ floors without a transducer


def with_model_estimate(front: Front, model: IdentifiedModel, cfg: PipelineConfig) -> Front:
    """The front with its floors without a displacement transducer estimated through
    the identified model (:mod:`pipeline.reconstruct.unmeasured_floors`); unchanged when
    every floor has one."""
    kin = front.kinematics
    if kin is None or not kin.needs_model_estimate:
        return front
    from pipeline.reconstruct.unmeasured_floors import estimate_unmeasured_floors

    est = estimate_unmeasured_floors(front.trial, kin, model, cfg.reconstruct)
    return dataclasses.replace(front, kinematics=est)


def kinematics_key(kin: Kinematics, front_key: str, model_key: str) -> str:
    """What a trial's ``kinematics.parquet`` is made from: its front, and the model
    too when floors were estimated through it."""
    if not kin.model_estimated_floors:
        return front_key
    return make_key("kinematics", code_version(), front_key, model_key)


# ----------------------------------------------------------------------- resimulate


@dataclass(frozen=True)
class BackJob:
    trial: Trial
    kinematics: Kinematics
    model: IdentifiedModel
    config: PipelineConfig
    out_dir: Path
    cache_root: Path | None
    key: str
    write_kinematics: bool = True
    write_simulation: bool = True


def back_key(cfg: PipelineConfig, front_key: str, model_key: str) -> str:
    """The key of a trial's re-simulation."""
    return make_key("resim", code_version(), cfg.hash("resimulate"), front_key, model_key)


def run_back(job: BackJob) -> tuple[SimulationResult, bool]:
    """Re-simulate one trial (cached) and write its parquet files (unless unchanged).
    Returns ``(simulation, computed)``."""
    from pipeline.formats.outputs import simulation_columns
    from pipeline.resimulate import resimulate

    cache = StageCache(job.cache_root)
    hit = cache.get("resimulate", job.key)
    computed = not isinstance(hit, SimulationResult)
    if isinstance(hit, SimulationResult):
        sim = hit
    else:
        sim = resimulate(job.trial, job.kinematics, job.model, job.config.resimulate)
        cache.put("resimulate", job.key, sim)
    tdir = safe_join(job.out_dir, "trials", job.trial.stem)
    if job.write_kinematics:
        from pipeline.formats.outputs import kinematics_columns

        _write_table(tdir / "kinematics.parquet", kinematics_columns, job.kinematics)
    if job.write_simulation:
        _write_table(tdir / "simulation.parquet", simulation_columns, sim)
    release_freed_memory()
    return sim, computed


#: A table of more rows than this is written in row groups of this many rows, one in
#: memory at a time (a long run; docs/long-runs.md); a shorter one as one frame.
PARQUET_CHUNK_ROWS = 500_000


def _write_table(path: Path, columns: Any, obj: Any) -> None:
    """The table of ``columns(obj)`` (the column arrays of the table, in order) to
    ``path``: as one frame, or when long by row groups built straight from the arrays
    (no frame of the whole table, one row group's columns copied at a time). Every
    column is written as double (the arrays are held in single precision,
    :data:`pipeline.data.SAMPLE_DTYPE`)."""
    import numpy as np

    from pipeline.formats.outputs import double_frame

    n = int(obj.t_s.size)
    if n <= PARQUET_CHUNK_ROWS:
        atomic_write_parquet(path, double_frame(columns(obj)))
        return
    atomic_write_parquet_columns(
        path, columns(obj), chunk_rows=PARQUET_CHUNK_ROWS, dtype=np.dtype(float)
    )


def release_freed_memory() -> None:
    """Give the memory freed by a stage back to the system (glibc's ``malloc_trim``;
    nothing elsewhere): freed blocks of a long run's arrays would otherwise stay in the
    process's heap and count in its resident size (docs/long-runs.md)."""
    import ctypes
    import ctypes.util

    global _LIBC
    if _LIBC is None:
        name = ctypes.util.find_library("c")
        try:
            lib = ctypes.CDLL(name) if name else False
            _LIBC = lib if lib and hasattr(lib, "malloc_trim") else False
        except OSError:
            _LIBC = False
    if _LIBC:
        _LIBC.malloc_trim(0)


_LIBC: Any = None


# ----------------------------------------------------------------------- loop health


def loop_health_key(cfg: PipelineConfig, front_key: str, model_key: str) -> str:
    """The key of a trial's loop health (its quiet window is reconstruction's, its
    velocity chain re-simulation's)."""
    return make_key(
        "loop_health", code_version(), cfg.hash("reconstruct", "resimulate"), front_key, model_key
    )


def trial_loop_health(
    front: Front, model: IdentifiedModel, config: PipelineConfig, cache: StageCache, key: str
) -> tuple[LoopHealth | None, bool]:
    """One trial's loop health (cached; ``None`` for a trial without a loop).
    Returns ``(health, computed)``."""
    hit = cache.get("loop_health", key)
    if isinstance(hit, tuple) and len(hit) == 1:
        return hit[0], False
    from pipeline.loop_health import loop_health

    assert front.kinematics is not None
    health = loop_health(
        front.trial, front.kinematics, model, config.reconstruct, config.resimulate
    )
    cache.put("loop_health", key, (health,))
    return health, True


# -------------------------------------------------------------------- Rerun records


@dataclass(frozen=True)
class RrdJob:
    result: TrialResult
    path: Path
    exaggeration: float
    n_stories: int
    story_height_m: float
    control_floor: int = 1


def write_rrd(job: RrdJob) -> Path:
    """Write one trial's Rerun recording."""
    from pipeline.report.rerun_export import write_trial_rrd

    write_trial_rrd(
        job.path,
        job.result,
        exaggeration=job.exaggeration,
        n_stories=job.n_stories,
        story_height_m=job.story_height_m,
        control_floor=job.control_floor,
    )
    release_freed_memory()
    return job.path
