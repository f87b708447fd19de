"""Processing one day, as a sequence of named phases.

:func:`process` runs, for one raw day folder::

    per trial (parallel)   ingest -> reconstruct          ingest_and_reconstruct
    day                    duplicate trial ids             duplicate_failures
    day                    identify (identification runs)  identify
    per trial (parallel)   resimulate -> parquet           _resimulate
    day (on a worker)      the pages' templates' code      jobs.start_templates
    per controlled trial   loop health (quiet-window       _loop_health
                           force, margins; flags)
    day (on the workers)   the report's simulations        _start_report_simulations
                           started (margin cost, equal RMS)
    day                    validation against truth/       _validate
                           (virtual-lab days only; the only step that reads truth)
    per trial (parallel)   Rerun recordings, day.rrd       plan_recordings, _report
    day                    compare -> report (HTML, CSV,   _report
                           LaTeX, errors.csv)
    day                    summary.json, manifest.json     _write_summary, record_outputs

Each phase returns what it made (a frozen record, or plain values); the trials that
fail in a phase come back as its ``failed`` outcomes, and the others go on. The stage
jobs and their cache keys are in :mod:`pipeline.run.jobs`, the first three phases in
:mod:`pipeline.run.reconstruct_identify`, the manifest in :mod:`pipeline.run.manifest`.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.config import PipelineConfig
from pipeline.data import (
    DayReportInput,
    IdentifiedModel,
    LoopHealth,
    QualityFlag,
    SimulationResult,
    Trial,
    TrialMeta,
    TrialOutcome,
    TrialResult,
    find_step,
)
from pipeline.io import atomic_write_json, folder_syncs_deferred, to_jsonable
from pipeline.physics.recorded_controller import shows_piston_force
from pipeline.run.cache import StageCache, code_version, make_key
from pipeline.run.executors import WRITE_FAULT_ERRNOS, Executor, raise_write_fault
from pipeline.run.folders import CACHE_DIR, input_hash_records, input_hashes, stem
from pipeline.run.jobs import (
    ReconstructedTrial,
    ResimulateJob,
    RrdJob,
    executor_start,
    generated_templates,
    kinematics_key,
    loop_health_key,
    resimulate_and_write,
    resimulate_key,
    start_templates,
    trial_loop_health,
    with_model_estimate,
    write_measured_only,
    write_rrd,
)
from pipeline.run.manifest import open_outputs, record_outputs, unchanged
from pipeline.run.progress import progress_bar
from pipeline.run.reconstruct_identify import (
    DaySetting,
    Identified,
    Reconstructions,
    duplicate_failures,
    identify,
    ingest_and_reconstruct,
    outcome,
)
from pipeline.run.record_checks import (
    DuplicateId,
    duplicate_ids,
    rig_record_flags,
    with_flags,
    with_model_rig_flags,
    with_reference_notes,
)
from pipeline.run.recordings import plan_recordings
from pipeline.version import __version__

if TYPE_CHECKING:
    from pipeline.report.html import TemplateCode
    from pipeline.run.executors import Pending

log = logging.getLogger(__name__)

__all__ = ["DayRun", "DuplicateId", "duplicate_ids", "process"]


@dataclass(frozen=True)
class DayRun:
    """What processing a day computed; its outputs are in the output folder.

    ``computed`` names, per stage (``reconstruct`` = ingest + reconstruct, ``identify``,
    ``resimulate``, ``loop_health``), what this run computed rather than took from the
    cache. ``timings_s``: the phases' wall times (s), and ``ingest``, ``reconstruct``
    summed over the trials (in the workers with ``--jobs N``).
    """

    timings_s: dict[str, float]
    computed: dict[str, tuple[str, ...]]


def _estimate_floors(
    day: DaySetting,
    recon: Reconstructions,
    good: dict[str, ReconstructedTrial],
    failed: Mapping[str, TrialOutcome],
    model: IdentifiedModel,
) -> dict[str, TrialOutcome]:
    """Floors without a displacement transducer estimated through the day's model, and
    the piston's force where the tables show it (``shows_piston_force``), in ``good`` and
    ``recon.trials``; a trial whose estimate fails fails."""
    now_failed = {}
    day_trials = [f.trial for f in good.values()]
    for s, reconstructed in good.items():
        if s in failed:
            continue
        try:
            piston = shows_piston_force(reconstructed.trial, day_trials)
            good[s] = recon.trials[s] = with_model_estimate(reconstructed, model, day.cfg, piston)
        except Exception as exc:  # the trial fails, the day goes on
            why = f"model-based estimate failed: {type(exc).__name__}: {exc}"
            log.error("%s: %s", s, why)
            now_failed[s] = outcome(day.by_stem[s], reconstructed.trial, "failed", why)
    return now_failed


# ----------------------------------------------------------------------- resimulate


@dataclass(frozen=True)
class _Resimulated:
    sims: dict[str, SimulationResult]
    out_keys: dict[str, str]  # output rel path -> the key it was made from
    computed: tuple[str, ...]
    failed: dict[str, TrialOutcome]


_NOT_RESIMULATED = _Resimulated({}, {}, (), {})


def _resimulate(
    day: DaySetting,
    good: dict[str, ReconstructedTrial],
    failed: Mapping[str, TrialOutcome],
    ident: Identified,
    reconstruct_keys: dict[str, str],
) -> _Resimulated:
    """Every good trial re-simulated with the day's model; its parquet files written
    unless they are as the previous run wrote them from the same keys."""
    assert ident.model is not None
    stems = [s for s in good if s not in failed]
    from pipeline.resimulate import day_model_draws

    drawn = day_model_draws(ident.model, day.cfg.resimulate)
    jobs: list[ResimulateJob] = []
    out_keys: dict[str, str] = {}
    for s in stems:
        kin = good[s].kinematics
        assert kin is not None
        piston = kin.piston_force_N is not None
        key = resimulate_key(day.cfg, reconstruct_keys[s], ident.key, piston)
        k_key = kinematics_key(kin, reconstruct_keys[s], ident.key)
        k_rel, s_rel = f"trials/{s}/kinematics.parquet", f"trials/{s}/simulation.parquet"
        out_keys[k_rel], out_keys[s_rel] = k_key, key
        jobs.append(
            ResimulateJob(
                good[s].trial,
                kin,
                ident.model,
                day.cfg,
                day.out_dir,
                day.cache.root,
                key,
                write_kinematics=not unchanged(day.out_dir, k_rel, day.recorded.get(k_rel), k_key),
                write_simulation=not unchanged(day.out_dir, s_rel, day.recorded.get(s_rel), key),
                drawn_models=drawn,
            )
        )
    sims: dict[str, SimulationResult] = {}
    computed: list[str] = []
    now_failed: dict[str, TrialOutcome] = {}
    for s, res in zip(stems, day.ex.map(resimulate_and_write, jobs, day.bar.update), strict=True):
        raise_write_fault(res)
        if res.ok and res.value is not None:
            sims[s], was_computed = res.value
            if was_computed:
                computed.append(s)
        else:
            now_failed[s] = outcome(
                day.by_stem[s], good[s].trial, "failed", f"re-simulation failed: {res.error}"
            )
            log.error("%s: re-simulation failed: %s", s, res.error)
    return _Resimulated(sims, out_keys, tuple(computed), now_failed)


# ---------------------------------------------------------------------- loop health


@dataclass(frozen=True)
class _Health:
    health: dict[str, LoopHealth]  # stem -> loop health, of the controlled trials
    computed: tuple[str, ...]
    keys: tuple[str, ...] = ()  # the cache keys of the loop healths


def _loop_health(
    day: DaySetting,
    good: dict[str, ReconstructedTrial],
    failed: Mapping[str, TrialOutcome],
    ident: Identified,
    reconstruct_keys: dict[str, str],
) -> _Health:
    """Every good controlled trial's loop health (:mod:`pipeline.loop_health`); a trial
    whose loop health cannot be computed keeps going without it (logged)."""
    assert ident.model is not None
    health: dict[str, LoopHealth] = {}
    computed: list[str] = []
    keys: list[str] = []
    for s, reconstructed in good.items():
        if (
            s in failed
            or reconstructed.kinematics is None
            or reconstructed.trial.meta.control_law == "none"
        ):
            continue
        key = loop_health_key(day.cfg, reconstruct_keys[s], ident.key)
        try:
            h, was_computed = trial_loop_health(reconstructed, ident.model, day.cfg, day.cache, key)
        except Exception as exc:  # the trial goes on without it (not the disk)
            if isinstance(exc, OSError) and exc.errno in WRITE_FAULT_ERRNOS:
                raise
            log.error("%s: loop health failed: %s: %s", s, type(exc).__name__, exc)
            continue
        keys.append(key)
        if h is not None:
            health[s] = h
        if was_computed:
            computed.append(s)
    return _Health(health, tuple(computed), tuple(keys))


# ------------------------------------------------------------------------- outcomes


def _model_flags_of(trial: Trial, model: IdentifiedModel | None) -> tuple[QualityFlag, ...]:
    """The model's ``fit_quality`` flags that belong to ``trial``: the structure's to
    the identification runs it was fitted to, the actuator's and tendons' to the
    actuator run (to the identification runs when there is none), the velocity chain's
    to both."""
    if model is None or trial.stem not in model.source_trials:
        return ()
    here = ("/model/structure", "/model/velocity_chain")
    act = find_step(model.steps, "identify_actuator")
    has_actuator_run = act is not None and "source" in act.params
    if trial.meta.kind == "identification":
        return tuple(f for f in model.flags if f.topic in here or not has_actuator_run)
    structure = here[0]
    return tuple(f for f in model.flags if f.topic != structure)


def stage_flags(
    reconstructed: ReconstructedTrial | None,
    sim: SimulationResult | None,
    model: IdentifiedModel | None,
) -> tuple[QualityFlag, ...]:
    """The cross-check flags of one trial's stages after ingest: reconstruction's
    (:attr:`Kinematics.flags`), re-simulation's (:attr:`SimulationResult.flags`) and
    the model's fit flags that belong to the trial (:func:`_model_flags_of`)."""
    if reconstructed is None:
        return ()
    kin = reconstructed.kinematics.flags if reconstructed.kinematics is not None else ()
    return (
        *kin,
        *(sim.flags if sim is not None else ()),
        *_model_flags_of(reconstructed.trial, model),
    )


def _final_outcomes(
    day: DaySetting,
    trials: dict[str, ReconstructedTrial],
    failed: Mapping[str, TrialOutcome],
    dup: dict[str, DuplicateId],
    sims: Mapping[str, SimulationResult],
    health: Mapping[str, LoopHealth],
    model: IdentifiedModel | None,
) -> dict[str, TrialOutcome]:
    """Every file's outcome: the failed ones, the others processed; each with every
    flag of its trial (:class:`~pipeline.data.TrialFlags`): the ingest's, the duplicate
    trial id (every file of the group), the stages' cross-checks
    (:func:`stage_flags`) and the loop health's."""
    outcomes = dict(failed)
    for s, f in trials.items():
        if s not in outcomes:
            outcomes[s] = outcome(day.by_stem[s], f.trial, "processed")
    for s, o in outcomes.items():
        flags = o.flags.merged(
            (dup[s].flag,) if s in dup else (),
            stage_flags(trials.get(s), sims.get(s), model),
            health[s].flags if s in health else (),
        )
        outcomes[s] = dataclasses.replace(o, flags=flags)
    return outcomes


@dataclass(frozen=True)
class _Products:
    """What the stages made of the day's files, for the report."""

    files: tuple[Path, ...]
    trials: dict[str, ReconstructedTrial]
    sims: dict[str, SimulationResult]
    frfs: dict[str, Any]
    health: Mapping[str, LoopHealth] = dataclasses.field(default_factory=dict)
    model: IdentifiedModel | None = None
    failed_meta: Mapping[str, TrialMeta] = dataclasses.field(default_factory=dict)

    def results(self, outcomes: Mapping[str, TrialOutcome]) -> list[TrialResult]:
        """One result per file, in file order; a failed trial without its data."""
        out = []
        for p in self.files:
            s = stem(p)
            fr = self.trials.get(s)
            ok = outcomes[s].status == "processed"
            health = self.health.get(s) if ok else None
            out.append(
                TrialResult(
                    outcome=outcomes[s],
                    meta=fr.trial.meta if fr else self.failed_meta.get(s),
                    controller=fr.trial.controller if fr else None,
                    kinematics=fr.kinematics if fr and ok else None,
                    simulation=self.sims.get(s) if ok else None,
                    frf=tuple(self.frfs.get(s, ())),
                    loop_health=health,
                    rig=fr.trial.rig if fr else None,
                )
            )
        return out


# ------------------------------------------------------------------------- validate


def _start_report_simulations(
    day: DaySetting, results: list[TrialResult], model: IdentifiedModel | None
) -> None:
    """The report's independent simulations (the margin cost's groups, the equal-RMS
    LQR searches) started on the workers, to run while validation runs here; the
    report collects them (:func:`pipeline.compare.peaks.day_job_values`). Serially, or
    where they cannot be planned, the report runs them itself."""
    if day.ex.name == "serial" or model is None:
        return
    from pipeline.compare import start_equal_rms, start_margin_cost

    day_in = DayReportInput(day.day_dir.name, tuple(results), model,
                            settings=_report_settings(day.cfg))  # fmt: skip
    start = executor_start(day.ex)
    try:
        start_equal_rms(day_in, start)
        start_margin_cost(day_in, start)
    except Exception as exc:  # the report meets it again, where it always did
        log.debug("the report's simulations not started: %s", exc)


def _validate(
    day_dir: Path, results: list[TrialResult], model: IdentifiedModel | None
) -> dict[str, Any]:
    """Errors against truth (virtual-lab days only; the only reader of truth/)."""
    if not (day_dir / "truth").is_dir():
        return {}
    try:
        from pipeline.validate import validate_day

        return validate_day(day_dir, results, model)
    except Exception as exc:  # the report goes on without it
        log.error("validation against truth failed: %s", exc)
        return {"error": f"{type(exc).__name__}: {exc}"}


# --------------------------------------------------------------------------- report


@dataclass(frozen=True)
class _ReportFrame:
    """Everything in the report but the trials (which a failed recording changes)."""

    day: str
    model: IdentifiedModel | None
    validation: dict[str, Any]
    provenance: dict[str, Any]
    settings: dict[str, Any]

    def input(self, results: Sequence[TrialResult]) -> DayReportInput:
        return DayReportInput(
            day=self.day,
            trials=tuple(results),
            model=self.model,
            validation=self.validation,
            provenance=self.provenance,
            settings=self.settings,
        )


def _provenance(
    cfg: PipelineConfig,
    hashes: dict[str, str],
    truth_hashes: dict[str, str],
    day_key: str,
    ex: Executor,
) -> dict[str, Any]:
    return {
        "package": "shaketable-pipeline",
        "version": __version__,
        "code_version": code_version(),
        "config_hash": cfg.hash(),
        "config": cfg.as_dict(),
        "input_files": hashes,
        "truth_files": truth_hashes,
        "day_key": day_key,
        "executor": ex.name,
        "generated_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def _report_settings(cfg: PipelineConfig) -> dict[str, Any]:
    return {
        "feedback": cfg.resimulate.feedback,
        "rerun_exaggeration": cfg.report.rerun_exaggeration,
        "story_height_m": cfg.report.story_height_m,
        "margin_cost": cfg.report.margin_cost,
    }


def _write_pages(
    out_dir: Path, day: DayReportInput, plots: bool = True, templates: TemplateCode | None = None
) -> list[str]:
    """index.html, table1.csv/.tex, the trial pages and errors.csv; relative paths.
    ``templates``: their code generated ahead, if it was."""
    from pipeline.compare import errors_table
    from pipeline.io import atomic_write_text, csv_text
    from pipeline.report import write_day_report

    paths = list(write_day_report(out_dir, day, plots=plots, templates=templates))
    errors_path = out_dir / "errors.csv"
    atomic_write_text(errors_path, csv_text(errors_table(day)))
    paths.append(errors_path)
    root = out_dir.resolve()
    return [str(Path(p).resolve().relative_to(root)) for p in paths]


def _render(
    day: DaySetting,
    day_in: DayReportInput,
    rrd_jobs: Sequence[RrdJob],
    templates: TemplateCode | None,
) -> tuple[list[str], dict[str, str]]:
    """The pages, with the Rerun recordings made in the workers meanwhile (unless
    serial: here). Returns ``(pages, errors of the recordings that failed by stem)``."""
    pending = day.ex.start(write_rrd, list(rrd_jobs))
    pages = _write_pages(day.out_dir, day_in, bool(day.cfg.report.plots), templates)
    errors: dict[str, str] = {}
    for job, res in zip(rrd_jobs, pending.results(day.bar.update), strict=True):
        s = job.result.outcome.stem
        raise_write_fault(res)
        if not res.ok:
            log.error("%s: Rerun recording failed: %s", s, res.error)
            errors[s] = str(res.error)
    return pages, errors


def _report(
    day: DaySetting,
    products: _Products,
    outcomes: dict[str, TrialOutcome],
    results: list[TrialResult],
    frame: _ReportFrame,
    model_key: str,
    out_keys: Mapping[str, str],
    templates: Pending | None = None,
) -> tuple[DayReportInput, dict[str, str]]:
    """The report of ``results`` (``products`` with ``outcomes``): Rerun recordings,
    pages, tables, ``day.rrd``. Returns the report's input (a trial whose recording
    failed shown as failed) and the outputs written (relative path -> the key each was
    made from; ``""`` for day-wide files). The recordings are made on the workers
    (``day.rrd`` first, the longest), the pages here meanwhile, with the templates'
    code ``templates`` generated ahead (:func:`~pipeline.run.jobs.start_templates`)."""
    recordings = plan_recordings(
        day.cfg, day.out_dir, day.recorded, results, frame.model, model_key, out_keys
    )
    day_in = frame.input(results)
    day_rrd = None
    if day.cfg.report.rerun:
        from pipeline.report.rerun_export import day_recording, write_day_recording, write_day_rrd

        recording = day_recording(day.out_dir / "day.rrd", day_in)
        day_rrd = day.ex.start(write_day_recording, [recording])
    pages, rrd_errors = _render(day, day_in, recordings.jobs, generated_templates(templates))
    written = dict(recordings.unchanged)
    for job in recordings.jobs:
        s = job.result.outcome.stem
        if s not in rrd_errors:
            written[f"trials/{s}.rrd"] = recordings.keys[f"trials/{s}.rrd"]
    if rrd_errors:  # the pages must show those trials as failed
        outcomes = dict(outcomes)
        for s, error in rrd_errors.items():
            outcomes[s] = dataclasses.replace(
                outcomes[s], status="failed", error=f"Rerun recording failed: {error}"
            )
        day_in = frame.input(products.results(outcomes))
        pages = _write_pages(day.out_dir, day_in, plots=bool(day.cfg.report.plots))
    written.update({rel: "" for rel in pages})
    if day_rrd is not None:
        (res,) = day_rrd.results()
        raise_write_fault(res)
        if rrd_errors or not res.ok:  # of the trials as the pages show them; an error here
            write_day_rrd(day.out_dir / "day.rrd", day_in)
        written["day.rrd"] = ""
    for r in day_in.trials:
        if r.outcome.status == "processed":
            for name in ("kinematics.parquet", "simulation.parquet")[: 1 + bool(r.simulation)]:
                rel = f"trials/{r.outcome.stem}/{name}"
                written[rel] = out_keys.get(rel, "")
    return day_in, written


def _write_summary(out_dir: Path, day_in: DayReportInput) -> None:
    """``summary.json``."""
    from pipeline.compare import (
        day_law_advantage,
        day_order_trend,
        margin_design_cost,
        propagated_uncertainty,
    )
    from pipeline.formats.outputs import day_summary

    summary = day_summary(day_in)
    if summary["model"]:
        summary["model"]["propagated_uncertainty"] = to_jsonable(propagated_uncertainty(day_in))
    summary["margin_over_lqr"] = to_jsonable(day_law_advantage(day_in).to_dict("records"))
    trend = day_order_trend(day_in).astype(object)
    summary["order_trend"] = to_jsonable(trend.where(trend.notna(), None).to_dict("records"))
    cost = margin_design_cost(day_in).astype(object)
    summary["margin_design_cost"] = to_jsonable(cost.where(cost.notna(), None).to_dict("records"))
    atomic_write_json(out_dir / "summary.json", summary)


def _cache_used(recon: Reconstructions, ident: Identified, resim: _Resimulated) -> list[str]:
    """The stage-cache entries (``<stage>/<key>``) this run's outputs came from (listed
    in the manifest: ``shaketable cache prune`` removes the others first)."""
    used = {f"reconstruct/{k}" for k in recon.keys.values()}
    if ident.key:
        used.add(f"identify/{ident.key}")
    used |= {
        f"resimulate/{k}" for rel, k in resim.out_keys.items() if rel.endswith("simulation.parquet")
    }
    return sorted(used)


# ------------------------------------------------------------------------- the day


def process(
    day_dir: Path,
    files: Sequence[Path],
    out_dir: Path,
    cfg: PipelineConfig,
    source_key: str,
    ex: Executor,
    use_cache: bool,
    progress: bool,
) -> DayRun:
    """Process one day's files into ``out_dir`` (see the module docstring); the
    caller has checked the folders and that the day is not current already."""
    timings: dict[str, float] = {}
    hashes, truth_hashes = input_hashes(day_dir, files)
    day_key = make_key("day", code_version(), cfg.as_dict(), hashes, truth_hashes)
    previous = open_outputs(out_dir, use_cache)
    n = len(files)
    day = DaySetting(
        day_dir,
        tuple(files),
        out_dir,
        cfg,
        ex,
        StageCache(out_dir / CACHE_DIR if use_cache else None),
        previous if use_cache else {},
        progress_bar(progress, total=3 * n + 2, desc=day_dir.name),
        {stem(p): p for p in files},
    )

    t0 = time.perf_counter()
    recon = ingest_and_reconstruct(day, hashes)
    timings["ingest_reconstruct"] = time.perf_counter() - t0
    timings.update(recon.seconds)
    trials_read = {s: f.trial for s, f in recon.trials.items()}
    dup = duplicate_ids(trials_read)
    failed = {**recon.failed, **duplicate_failures(day, recon, dup)}
    good = {s: f for s, f in sorted(recon.trials.items()) if s not in failed}

    t0 = time.perf_counter()
    ident = identify(day, good, recon.keys)
    ident = dataclasses.replace(ident, model=with_model_rig_flags(ident.model, trials_read))
    day.bar.update(1)
    timings["identify"] = time.perf_counter() - t0

    resim = _NOT_RESIMULATED
    if ident.model is None:
        write_measured_only(out_dir, {s: f for s, f in good.items() if s not in failed})
    else:
        t0 = time.perf_counter()
        failed.update(_estimate_floors(day, recon, good, failed, ident.model))
        resim = _resimulate(day, good, failed, ident, recon.keys)
        timings["resimulate"] = time.perf_counter() - t0
    templates = start_templates(day.ex)  # on the workers while this process works alone
    health = _Health({}, ())
    if ident.model is not None:
        t0 = time.perf_counter()
        health = _loop_health(day, good, {**failed, **resim.failed}, ident, recon.keys)
        timings["loop_health"] = time.perf_counter() - t0
    outcomes = _final_outcomes(
        day, recon.trials, {**failed, **resim.failed}, dup, resim.sims, health.health, ident.model
    )
    outcomes = with_flags(outcomes, rig_record_flags(trials_read), ident.no_model)
    products = _Products(
        day.files, recon.trials, resim.sims, ident.frfs, health.health, ident.model,
        recon.failed_meta,
    )  # fmt: skip

    t0 = time.perf_counter()
    results, outcomes = with_reference_notes(products.results, outcomes, day_dir.name, ident.model)
    _start_report_simulations(day, results, ident.model)
    validation = _validate(day_dir, results, ident.model)
    timings["validate"] = time.perf_counter() - t0
    frame = _ReportFrame(
        day=day_dir.name,
        model=ident.model,
        validation=validation,
        provenance=_provenance(cfg, hashes, truth_hashes, day_key, ex),
        settings=_report_settings(cfg),
    )

    t0 = time.perf_counter()
    with folder_syncs_deferred():  # one fsync per folder of the report, not per file
        day_in, written = _report(
            day, products, outcomes, results, frame, ident.key, resim.out_keys, templates
        )
    day.bar.update(1)
    timings["report"] = time.perf_counter() - t0

    _write_summary(out_dir, day_in)
    written["summary.json"] = ""
    record_outputs(
        out_dir,
        written,
        previous,
        source_key=source_key,
        day_key=day_key,
        cache_entries=sorted(
            [*_cache_used(recon, ident, resim), *(f"loop_health/{k}" for k in health.keys)]
        ),
        inputs=input_hash_records(day_dir, files),
    )
    day.bar.close()
    computed = {
        "reconstruct": tuple(sorted(recon.computed)),
        "identify": (day_dir.name,) if ident.computed else (),
        "resimulate": tuple(sorted(resim.computed)),
        "loop_health": tuple(sorted(health.computed)),
    }
    log.info(
        "%s: %d trial(s) ingested and reconstructed, %d from the cache; %d re-simulated",
        day_dir.name,
        len(recon.computed),
        n - len(recon.computed),
        len(resim.computed),
    )
    return DayRun(timings, computed)
