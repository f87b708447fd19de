"""The stage jobs of a day, each through the stage cache.

Per trial, in the workers (a top-level function of one frozen, picklable job each):
:func:`read_and_reconstruct` (ingest + reconstruct: a :class:`ReconstructedTrial`),
:func:`resimulate_and_write` (re-simulate, and write the trial's parquet files),
:func:`write_rrd` (the trial's Rerun recording). For the day, in the main process:
:func:`identify_model`, then per controlled trial :func:`trial_loop_health` (fast: the
margins of a small loop). Every cache key holds the code version
(:func:`pipeline.run.cache.code_version`), the stage's config and the keys of the stage
outputs it consumes, so a changed trial re-runs only its own stages (and, for an
identification run, identification and every re-simulation).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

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
from pipeline.io import (
    atomic_write_parquet_columns,
    folder_syncs_deferred,
    safe_join,
)
from pipeline.memory import release_freed_memory
from pipeline.run.cache import StageCache, code_version, make_key
from pipeline.run.executors import Executor, Pending

if TYPE_CHECKING:
    from pipeline.identify.model_choice import StartItems
    from pipeline.report.html import TemplateCode

log = logging.getLogger(__name__)

__all__ = [
    "FIRST_STAGE_MODULES",
    "STAGE_MODULES",
    "ReconstructJob",
    "ReconstructedTrial",
    "ResimulateJob",
    "RrdJob",
    "executor_start",
    "generated_templates",
    "identify_model",
    "loop_health_key",
    "read_and_reconstruct",
    "reconstruct_key",
    "recorded_part",
    "resimulate_and_write",
    "resimulate_key",
    "start_templates",
    "trial_loop_health",
    "write_rrd",
]

#: The modules of the stages the jobs run (with their packages), and the Parquet writer
#: their tables go through (:func:`pipeline.io.atomic_write_parquet_columns` imports it on
#: first use) with its pandas conversion: imported before local workers are forked, so
#: that each starts with them.
STAGE_MODULES = (
    "pipeline.ingest.trial",
    "pipeline.reconstruct.trial",
    "pipeline.identify.day",
    "pipeline.resimulate",
    "pipeline.compare",
    "pipeline.report.html",
    "pipeline.report.rerun_export",
    "pyarrow.parquet",
    "pyarrow.pandas_compat",
)

#: Of :data:`STAGE_MODULES`, those of a day's first work, ingest and reconstruction:
#: a day's local workers are forked with these, the others imported meanwhile
#: (:func:`pipeline.run.executors.make_executor`'s ``later_modules``).
FIRST_STAGE_MODULES = ("pipeline.ingest.trial", "pipeline.reconstruct.trial")


# ------------------------------------------------------------- ingest + reconstruct


@dataclass(frozen=True)
class ReconstructJob:
    """Ingest and reconstruct the file ``path`` (:func:`read_and_reconstruct`), cached
    under ``key``."""

    path: Path
    config: PipelineConfig
    cache_root: Path | None
    key: str


@dataclass(frozen=True)
class ReconstructedTrial:
    """A trial as read, and its kinematics (None, with the reason, when reconstruction
    failed)."""

    trial: Trial
    kinematics: Kinematics | None
    reconstruct_error: str = ""


def reconstruct_key(cfg: PipelineConfig, path: Path, sha256: str) -> str:
    """The key of a file's :class:`ReconstructedTrial`."""
    # the file name is part of the key: the stem names the trial's outputs
    return make_key(
        "reconstruct", code_version(), cfg.hash("ingest", "reconstruct"), path.name, sha256
    )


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


def read_and_reconstruct(
    job: ReconstructJob,
) -> tuple[ReconstructedTrial, bool, dict[str, float]]:
    """Ingest and reconstruct one file (cached). Returns ``(reconstructed, computed,
    seconds)``: ``seconds`` the wall time of ``"ingest"`` and ``"reconstruct"`` in the
    process that ran them (s; empty from the cache), for the run's phase timings."""
    cache = StageCache(job.cache_root)
    hit = cache.get("reconstruct", job.key)
    if isinstance(hit, ReconstructedTrial):
        if hit.trial.path != job.path:  # the same file, now in another folder
            hit = dataclasses.replace(hit, trial=dataclasses.replace(hit.trial, path=job.path))
        return hit, False, {}
    from pipeline.ingest import read_trial
    from pipeline.reconstruct import reconstruct

    t0 = time.perf_counter()
    trial = read_trial(job.path, pre_start_required_s=job.config.ingest.pre_start_required_s)
    t1 = time.perf_counter()
    try:
        kin = reconstruct(trial, job.config.reconstruct)
        reconstructed = ReconstructedTrial(without_native_samples(trial, reconstructed=True), kin)
    except Exception as exc:  # the trial fails, the day goes on
        log.warning("%s: reconstruction failed: %s", job.path.name, exc)
        reconstructed = ReconstructedTrial(
            trial, None, f"reconstruction failed: {type(exc).__name__}: {exc}"
        )
    seconds = {"ingest": t1 - t0, "reconstruct": time.perf_counter() - t1}
    cache.put("reconstruct", job.key, reconstructed)
    del trial
    release_freed_memory()
    return reconstructed, True, seconds


# ------------------------------------------------------------------------- identify


def identify_model(
    trials: dict[str, ReconstructedTrial],
    config: PipelineConfig,
    cache: StageCache,
    reconstruct_keys: dict[str, str],
    ex: Executor | None = None,
) -> tuple[IdentifiedModel, dict[str, Any], str, bool]:
    """The day's model (cached): ``(model, frfs by stem, key, computed)``; the
    actuator path's fit and the structure fit's independent refits run on ``ex``
    (default: here, in order).

    The key holds the reconstruction keys of the identification runs only: a changed
    earthquake trial does not re-identify the day.
    """
    from pipeline.identify import identify_day

    usable = {s: f for s, f in sorted(trials.items()) if f.kinematics is not None}
    id_stems = sorted(
        s
        for s, f in usable.items()
        if f.trial.meta.kind in ("identification", "actuator_identification")
    )
    key = make_key(
        "identify", code_version(), config.hash("identify"), [reconstruct_keys[s] for s in id_stems]
    )
    hit = cache.get("identify", key)
    if isinstance(hit, tuple) and len(hit) == 2:
        return hit[0], hit[1], key, False
    kins = {s: f.kinematics for s, f in usable.items() if f.kinematics is not None}
    trials_used = [f.trial for f in usable.values()]
    if ex is None:
        model, frfs = identify_day(trials_used, kins, config.identify)
    else:
        model, frfs = identify_day(trials_used, kins, config.identify, executor_start(ex))
    cache.put("identify", key, (model, frfs))
    release_freed_memory()
    return model, frfs, key, True


def executor_start(ex: Executor) -> StartItems:
    """``start_items(fn, items)`` on ``ex`` (a :data:`pipeline.identify.model_choice.
    StartItems`): ``[fn(x) for x in items]`` started on its workers, in order, and a
    function that waits for the list; it raises RuntimeError with the first failed
    item's error."""

    def start_items(fn: Callable[[Any], Any], items: Sequence[Any]) -> Callable[[], list[Any]]:
        pending = ex.start(fn, items)

        def wait() -> list[Any]:
            outcomes = pending.results()
            failed = next((o for o in outcomes if not o.ok), None)
            if failed is not None:
                raise RuntimeError(failed.error)
            return [o.value for o in outcomes]

        return wait

    return start_items


# ------------------------------------------------------ floors without a transducer


def with_model_estimate(
    reconstructed: ReconstructedTrial,
    model: IdentifiedModel,
    cfg: PipelineConfig,
    piston_force: bool = False,
) -> ReconstructedTrial:
    """The reconstructed trial with its floors without a displacement transducer estimated
    through the identified model (:mod:`pipeline.reconstruct.unmeasured_floors`), its
    load cells checked against the identified k_h
    (:func:`pipeline.reconstruct.checks.tendon_stiffness_check`), and with
    ``piston_force`` the piston's force ``k_h x_a`` from the identified tendon stiffness
    (:func:`pipeline.reconstruct.forces.with_piston_force`, on the estimated floors)."""
    kin = reconstructed.kinematics
    if kin is None:
        return reconstructed
    from pipeline.reconstruct.checks import tendon_stiffness_check

    if kin.needs_model_estimate:
        from pipeline.reconstruct.unmeasured_floors import estimate_unmeasured_floors

        kin = estimate_unmeasured_floors(reconstructed.trial, kin, model, cfg.reconstruct)
    kin = tendon_stiffness_check(kin, model, cfg.reconstruct)  # the load cells against k_h
    if piston_force:
        from pipeline.reconstruct.forces import with_piston_force

        kin = with_piston_force(kin, model.tendon_horizontal_stiffness_N_per_m, model.control_floor)
    if kin is reconstructed.kinematics:
        return reconstructed
    return dataclasses.replace(reconstructed, kinematics=kin)


def kinematics_key(kin: Kinematics, reconstruct_key: str, model_key: str) -> str:
    """What a trial's ``kinematics.parquet`` is made from: its reconstructed, and the model
    too when floors were estimated through it or it has the piston force."""
    if not kin.model_estimated_floors and kin.piston_force_N is None:
        return reconstruct_key
    return make_key("kinematics", code_version(), reconstruct_key, model_key)


# ----------------------------------------------------------------------- resimulate


@dataclass(frozen=True)
class ResimulateJob:
    """Re-simulate a trial and write its parquet files (:func:`resimulate_and_write`),
    cached under ``key``."""

    trial: Trial
    kinematics: Kinematics
    model: IdentifiedModel
    config: PipelineConfig
    out_dir: Path
    cache_root: Path | None
    key: str
    write_kinematics: bool = True
    write_simulation: bool = True
    #: The day's models drawn from the covariance (earthquake trials' intervals).
    drawn_models: tuple[IdentifiedModel, ...] = ()


def resimulate_key(
    cfg: PipelineConfig, reconstruct_key: str, model_key: str, piston_force: bool = False
) -> str:
    """The key of a trial's re-simulation (the reconstruction config it also reads is
    in ``reconstruct_key``; ``piston_force``: it gives the piston's force too, which
    the day's other records decide for an uncontrolled trial)."""
    parts = [cfg.hash("resimulate"), reconstruct_key, model_key]
    return make_key("resim", code_version(), *parts, *(["piston_force"] if piston_force else []))


def resimulate_and_write(job: ResimulateJob) -> tuple[SimulationResult, bool]:
    """Re-simulate one trial (cached) and write its parquet files (unless unchanged).
    Returns ``(simulation, computed)``."""
    from pipeline.formats.outputs import simulation_columns
    from pipeline.resimulate import model_draw_peaks, resimulate

    cache = StageCache(job.cache_root)
    hit = cache.get("resimulate", job.key)
    computed = not isinstance(hit, SimulationResult)
    if isinstance(hit, SimulationResult):
        sim = hit
    else:
        cfg = job.config
        sim = resimulate(job.trial, job.kinematics, job.model, cfg.resimulate, cfg.reconstruct)
        if job.trial.meta.kind == "earthquake":
            # Table 1's trials: the peaks with models drawn from the covariance too
            draws = model_draw_peaks(
                job.trial, job.kinematics, job.drawn_models, cfg.resimulate, cfg.reconstruct
            )
            sim = dataclasses.replace(sim, model_draws=draws)
        cache.put("resimulate", job.key, sim)
    tdir = safe_join(job.out_dir, "trials", job.trial.stem)
    with folder_syncs_deferred():  # the first table's fsync while the second is encoded
        if job.write_kinematics:
            from pipeline.formats.outputs import kinematics_columns

            _write_table(tdir / "kinematics.parquet", kinematics_columns, job.kinematics)
        if job.write_simulation:
            _write_table(tdir / "simulation.parquet", simulation_columns, sim)
    release_freed_memory()
    return sim, computed


def write_measured_only(out_dir: Path, good: Mapping[str, ReconstructedTrial]) -> None:
    """Each trial's ``kinematics.parquet`` on a day without a model (nothing is
    re-simulated, so :func:`resimulate_and_write` does not write it)."""
    from pipeline.formats.outputs import kinematics_columns

    for s, f in good.items():
        if f.kinematics is not None:
            path = safe_join(out_dir, "trials", s, "kinematics.parquet")
            _write_table(path, kinematics_columns, f.kinematics)


#: A table of more rows than this is written in row groups of this many rows, one in
#: memory at a time (a long run; docs/long-runs.md); a shorter one as one row group.
PARQUET_CHUNK_ROWS = 500_000


def _write_table(path: Path, columns: Any, obj: Any) -> None:
    """The table of ``columns(obj)`` (the column arrays of the table, in order) to
    ``path``, in row groups of at most :data:`PARQUET_CHUNK_ROWS` rows built straight
    from the arrays (:func:`pipeline.io.atomic_write_parquet_columns`: no frame of the
    table, one row group's columns copied at a time). Every column is written as double
    (the arrays are held in single precision, :data:`pipeline.data.SAMPLE_DTYPE`)."""
    import numpy as np

    atomic_write_parquet_columns(
        path, columns(obj), chunk_rows=PARQUET_CHUNK_ROWS, dtype=np.dtype(float)
    )


# ----------------------------------------------------------------------- loop health


def loop_health_key(cfg: PipelineConfig, reconstruct_key: str, model_key: str) -> str:
    """The key of a trial's loop health (its quiet window is reconstruction's, its
    velocity chain re-simulation's)."""
    return make_key(
        "loop_health",
        code_version(),
        cfg.hash("reconstruct", "resimulate"),
        reconstruct_key,
        model_key,
    )


def trial_loop_health(
    reconstructed: ReconstructedTrial,
    model: IdentifiedModel,
    config: PipelineConfig,
    cache: StageCache,
    key: str,
) -> tuple[LoopHealth | None, bool]:
    """One trial's loop health (cached; ``None`` for a trial without a loop).
    Returns ``(health, computed)``."""
    hit = cache.get("loop_health", key)
    if isinstance(hit, tuple) and len(hit) == 1:
        return hit[0], False
    from pipeline.loop_health import loop_health

    assert reconstructed.kinematics is not None
    health = loop_health(
        reconstructed.trial, reconstructed.kinematics, model, config.reconstruct, config.resimulate
    )
    cache.put("loop_health", key, (health,))
    return health, True


# ------------------------------------------------------------------------ the report


def start_templates(ex: Executor) -> Pending | None:
    """The day pages' templates' code generated on a worker
    (:func:`pipeline.report.html.template_code`), started where the workers wait for
    the main process (its loop health and validation); None serially (the report
    compiles the templates itself, as it would)."""
    if ex.name == "serial":
        return None
    from pipeline.report.html import DAY_TEMPLATES, template_code

    return ex.start(template_code, [DAY_TEMPLATES])


def generated_templates(pending: Pending | None) -> TemplateCode | None:
    """The templates' code :func:`start_templates` started; None if it failed (the
    report then compiles the templates itself)."""
    if pending is None:
        return None
    (res,) = pending.results()
    if not res.ok:
        log.debug("the templates' code not generated ahead: %s", res.error)
        return None
    return res.value


# -------------------------------------------------------------------- Rerun records


@dataclass(frozen=True)
class RrdJob:
    """Write a trial's Rerun recording to ``path`` (:func:`write_rrd`); ``result``: its
    :func:`recorded_part`."""

    result: TrialResult
    path: Path
    exaggeration: float
    n_stories: int
    story_height_m: float
    control_floor: int = 1


def recorded_part(result: TrialResult) -> TrialResult:
    """``result`` with only what its Rerun recording reads
    (:func:`pipeline.report.rerun_export.write_trial_rrd`): the outcome, the metadata
    and, of the kinematics and the simulation, the time, the floors' relative
    displacement and absolute acceleration, the control and piston forces and the
    table's acceleration; the velocities (``rel_vel_m_s`` left with no rows), the other
    estimates, the simulation's command and drawn models, the FRFs and the loop health
    left out. An :class:`RrdJob`'s result, sent to a worker: about 40 % of the whole
    result's pickle (66 -> 27 MB for the committed day's 16 trials)."""
    k, s = result.kinematics, result.simulation
    if k is not None:
        k = dataclasses.replace(
            k,
            rel_vel_m_s=k.rel_vel_m_s[:0],
            velocity_estimates_m_s={},
            displacement_estimates_m={},
            actuator_disp_m=None,
            steps=(),
        )
    if s is not None:
        s = dataclasses.replace(
            s, rel_vel_m_s=s.rel_vel_m_s[:0], force_cmd_N=None, model_draws=None, steps=()
        )
    return dataclasses.replace(result, kinematics=k, simulation=s, frf=(), loop_health=None)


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
