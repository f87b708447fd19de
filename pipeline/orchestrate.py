"""One command for a day: every stage, cached, in parallel, nothing lost.

``process_day`` runs, for one raw day folder::

    per trial (parallel)   ingest -> reconstruct             cache key: file hash + config + code
    day                    identify (identification runs)    key: their keys + config + code
    per trial (parallel)   resimulate -> parquet, .rrd      key: trial key + model key + config
    day                    compare -> report (HTML, CSV, LaTeX, summary.json, day .rrd)
    day                    validation against truth/ (virtual-lab days only; the only
                           step that reads truth)

An unchanged day is recognised by its day key (inputs, config and code) in
``<out>/manifest.json`` and is not processed again. A trial that fails at any stage is
reported as failed with its reason; the others go on. Output paths come from the raw
files' names, never from metadata text; every file is written atomically.
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

import pipeline
from pipeline.cache import StageCache, code_version, make_key
from pipeline.config import PipelineConfig, load_config
from pipeline.data import (
    DayReportInput,
    IdentifiedModel,
    Kinematics,
    SimulationResult,
    Trial,
    TrialOutcome,
    TrialResult,
)
from pipeline.executors import Executor, make_executor
from pipeline.io import atomic_write_json, atomic_write_parquet, safe_join, sha256_file

log = logging.getLogger(__name__)

__all__ = ["DayResult", "cli_run", "cli_sweep", "process_day", "process_days"]

MANIFEST = "manifest.json"


# ----------------------------------------------------------------------------- result


@dataclass
class DayResult:
    """What :func:`process_day` returns: the day's numbers as pandas DataFrames, and
    where its files are. The same files the CLI writes."""

    day: str
    out_dir: Path
    summary: dict[str, Any]
    table1: pd.DataFrame
    errors: pd.DataFrame
    from_cache: bool = False
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def peaks(self) -> pd.DataFrame:
        """Peak responses per trial, floor and source (``table1.csv``)."""
        return self.table1

    @property
    def model(self) -> pd.DataFrame:
        """The identified model: one row per floor/mode."""
        m = self.summary.get("model") or {}
        if not m:
            return pd.DataFrame()
        n = len(m.get("masses_kg", []))
        return pd.DataFrame(
            {
                "floor_or_mode": range(1, n + 1),
                "mass_kg": m.get("masses_kg"),
                "story_stiffness_N_per_m": m.get("story_stiffness_N_per_m"),
                "frequency_hz": m.get("frequencies_hz"),
                "damping_ratio": m.get("damping_ratios"),
            }
        )

    @property
    def trials(self) -> pd.DataFrame:
        """One row per raw file: trial id, kind, law, status, flags, error."""
        return pd.DataFrame(self.summary.get("trials", []))

    @property
    def validation(self) -> dict[str, Any]:
        return dict(self.summary.get("validation") or {})

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [t for t in self.summary.get("trials", []) if t.get("status") != "processed"]

    @classmethod
    def load(cls, out_dir: Path, *, from_cache: bool = True) -> DayResult:
        summary = json.loads((out_dir / "summary.json").read_text(encoding="utf-8"))
        table1 = pd.read_csv(out_dir / "table1.csv")
        errs = out_dir / "errors.csv"
        errors = pd.read_csv(errs) if errs.exists() else pd.DataFrame()
        return cls(summary["day"], out_dir, summary, table1, errors, from_cache=from_cache)


# ------------------------------------------------------------------- per-trial workers


@dataclass(frozen=True)
class _FrontJob:
    path: Path
    file_sha256: str
    config: PipelineConfig
    cache_root: Path | None
    key: str


@dataclass(frozen=True)
class _Front:
    trial: Trial
    kinematics: Kinematics | None
    reconstruct_error: str = ""


def _front(job: _FrontJob) -> _Front:
    """Ingest and reconstruct one file (cached)."""
    cache = StageCache(job.cache_root)
    hit = cache.get("front", job.key)
    if hit is not None:
        return hit
    from pipeline.ingest import read_trial
    from pipeline.reconstruct import reconstruct

    trial = read_trial(job.path, pre_start_required_s=job.config.ingest.pre_start_required_s)
    try:
        kin = reconstruct(trial, job.config.reconstruct)
        front = _Front(trial, kin)
    except Exception as exc:
        log.warning("%s: reconstruction failed: %s", job.path.name, exc)
        front = _Front(trial, None, f"{type(exc).__name__}: {exc}")
    cache.put("front", job.key, front)
    return front


@dataclass(frozen=True)
class _BackJob:
    trial: Trial
    kinematics: Kinematics
    model: IdentifiedModel
    config: PipelineConfig
    out_dir: Path
    cache_root: Path | None
    key: str


def _back(job: _BackJob) -> SimulationResult:
    """Re-simulate one trial and write its parquet files (cached)."""
    from pipeline.reconstruct import kinematics_frame
    from pipeline.resimulate import resimulate, simulation_frame

    cache = StageCache(job.cache_root)
    sim = cache.get("resimulate", job.key)
    if sim is None:
        sim = resimulate(job.trial, job.kinematics, job.model, job.config.resimulate)
        cache.put("resimulate", job.key, sim)
    tdir = safe_join(job.out_dir, "trials", job.trial.stem)
    atomic_write_parquet(tdir / "kinematics.parquet", kinematics_frame(job.kinematics))
    atomic_write_parquet(tdir / "simulation.parquet", simulation_frame(sim))
    return sim


@dataclass(frozen=True)
class _RrdJob:
    result: TrialResult
    path: Path
    exaggeration: float
    n_stories: int
    story_height_m: float


def _rrd(job: _RrdJob) -> Path:
    from pipeline.report.rerun_export import write_trial_rrd

    write_trial_rrd(
        job.path,
        job.result,
        exaggeration=job.exaggeration,
        n_stories=job.n_stories,
        story_height_m=job.story_height_m,
    )
    return job.path


# ---------------------------------------------------------------------------- the day


def _stem(path: Path) -> str:
    return path.name[: -len(".mcap")] if path.name.endswith(".mcap") else path.stem


def _outcome(
    path: Path, trial: Trial | None, status: str, error: str = "", extra_flags: Sequence[str] = ()
) -> TrialOutcome:
    flags = tuple(str(f) for f in trial.flags) if trial is not None else ()
    return TrialOutcome(
        stem=_stem(path),
        file=path.name,
        trial_id=trial.meta.trial_id if trial is not None else "",
        kind=trial.meta.kind if trial is not None else "",
        law=trial.meta.control_law if trial is not None else "",
        status=status,
        flags=flags + tuple(extra_flags),
        error=error,
    )


def _duplicate_ids(trials: dict[str, Trial]) -> dict[str, tuple[str, bool]]:
    """stem -> (message, is_first) for trials whose trial_id another file also uses.

    The first file of a group (in run order) is processed and flagged; the others
    fail: which of them is right cannot be known from the files.
    """
    groups: dict[str, list[str]] = {}
    for stem in sorted(trials):
        groups.setdefault(trials[stem].meta.trial_id, []).append(stem)
    out = {}
    for tid, stems in groups.items():
        if len(stems) > 1:
            for i, s in enumerate(stems):
                others = ", ".join(f"{o}.mcap" for o in stems if o != s)
                out[s] = (f"duplicate_trial_id {tid!r} also in {others}", i == 0)
    return out


def _identify(
    fronts: dict[str, _Front], config: PipelineConfig, cache: StageCache, front_keys: dict[str, str]
):  # -> (model, frfs, key)
    from pipeline.identify import identify_day

    trials = [f.trial for f in fronts.values() if f.kinematics is not None]
    kins = {f.trial.stem: f.kinematics for f in fronts.values() if f.kinematics is not None}
    id_stems = sorted(
        t.stem for t in trials if t.meta.kind in ("identification", "actuator_identification")
    )
    key = make_key(
        "identify", code_version(), config.hash("identify"), [front_keys[s] for s in id_stems]
    )
    hit = cache.get("identify", key)
    if hit is not None:
        return (*hit, key)
    model, frfs = identify_day(trials, kins, config.identify)
    cache.put("identify", key, (model, frfs))
    return model, frfs, key


def process_day(
    day: str | Path,
    out: str | Path | None = None,
    *,
    config: PipelineConfig | str | Path | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
    use_cache: bool = True,
    progress: bool = False,
    executor: Executor | None = None,
) -> DayResult:
    """Process one raw day folder into a report folder.

    Parameters
    ----------
    day
        The raw day folder (``raw/2026-12-12``): ``*.mcap`` files, one per trial.
    out
        Output folder; default ``reports/<day folder name>``.
    config
        A :class:`PipelineConfig`, a TOML path, or None for the defaults.
    jobs, scheduler
        Local worker processes, or a Dask scheduler address.
    use_cache
        Reuse cached stage outputs and skip an unchanged day.
    """
    day_dir = Path(day)
    if not day_dir.is_dir():
        raise FileNotFoundError(f"raw day folder not found: {day_dir}")
    files = sorted(p for p in day_dir.glob("*.mcap") if p.is_file())
    if not files:
        raise FileNotFoundError(f"no .mcap files in {day_dir}")
    cfg = config if isinstance(config, PipelineConfig) else load_config(config)
    out_dir = Path(out) if out is not None else Path("reports") / day_dir.name
    t_start = time.perf_counter()
    timings: dict[str, float] = {}

    hashes = {p.name: sha256_file(p) for p in files}
    truth_dir = day_dir / "truth"
    truth_hashes = (
        {p.name: sha256_file(p) for p in sorted(truth_dir.iterdir()) if p.is_file()}
        if truth_dir.is_dir()
        else {}
    )
    day_key = make_key("day", code_version(), cfg.as_dict(), hashes, truth_hashes)
    manifest_path = out_dir / MANIFEST
    if use_cache and manifest_path.exists():
        try:
            manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
            if manifest.get("day_key") == day_key and all(
                (out_dir / rel).exists() for rel in manifest.get("outputs", [])
            ):
                log.info("%s: unchanged since the last run; outputs are current", day_dir.name)
                res = DayResult.load(out_dir)
                res.timings_s = {"total": time.perf_counter() - t_start}
                return res
        except (OSError, ValueError, KeyError) as exc:
            log.warning("ignoring unreadable manifest %s: %s", manifest_path, exc)
    out_dir.mkdir(parents=True, exist_ok=True)
    cache = StageCache(out_dir / ".cache" if use_cache else None)
    if not use_cache:
        shutil.rmtree(out_dir / ".cache", ignore_errors=True)

    bar = _progress(progress, total=2 * len(files) + 3, desc=day_dir.name)
    front_keys = {
        _stem(p): make_key(
            "front", code_version(), cfg.hash("ingest", "reconstruct"), hashes[p.name]
        )
        for p in files
    }
    jobs_front = [
        _FrontJob(p, hashes[p.name], cfg, cache.root, front_keys[_stem(p)]) for p in files
    ]
    outcomes: dict[str, TrialOutcome] = {}
    fronts: dict[str, _Front] = {}
    with _executor(executor, jobs, scheduler) as ex:
        t0 = time.perf_counter()
        for p, res in zip(files, ex.map(_front, jobs_front, bar.update), strict=True):
            stem = _stem(p)
            if not res.ok:
                outcomes[stem] = _outcome(p, None, "failed", res.error or "")
                log.error("%s: %s", p.name, res.error)
                continue
            front = res.value
            assert front is not None
            fronts[stem] = front
            if front.kinematics is None:
                outcomes[stem] = _outcome(p, front.trial, "failed", front.reconstruct_error)
        timings["ingest_reconstruct"] = time.perf_counter() - t0

        dup = _duplicate_ids({s: f.trial for s, f in fronts.items()})
        for stem, (msg, first) in dup.items():
            if not first:
                outcomes[stem] = _outcome(
                    day_dir / f"{stem}.mcap", fronts[stem].trial, "failed", msg, (msg,)
                )
        good = {s: f for s, f in fronts.items() if s not in outcomes}

        t0 = time.perf_counter()
        model: IdentifiedModel | None = None
        frfs: dict[str, Any] = {}
        model_key = ""
        try:
            model, frfs, model_key = _identify(good, cfg, cache, front_keys)
        except Exception as exc:
            log.error("%s: identification failed: %s", day_dir.name, exc)
            for stem, f in good.items():
                outcomes[stem] = _outcome(
                    day_dir / f"{stem}.mcap",
                    f.trial,
                    "failed",
                    f"identification of the day failed: {type(exc).__name__}: {exc}",
                )
        bar.update(1)
        timings["identify"] = time.perf_counter() - t0

        sims: dict[str, SimulationResult] = {}
        if model is not None:
            t0 = time.perf_counter()
            back_stems = [s for s in good if s not in outcomes]
            back_jobs = [
                _BackJob(
                    good[s].trial,
                    good[s].kinematics,
                    model,
                    cfg,
                    out_dir,
                    cache.root,  # type: ignore[arg-type]
                    make_key(
                        "resim", code_version(), cfg.hash("resimulate"), front_keys[s], model_key
                    ),
                )
                for s in back_stems
            ]
            for s, res in zip(back_stems, ex.map(_back, back_jobs, bar.update), strict=True):
                if res.ok and res.value is not None:
                    sims[s] = res.value
                else:
                    outcomes[s] = _outcome(
                        day_dir / f"{s}.mcap",
                        good[s].trial,
                        "failed",
                        f"re-simulation failed: {res.error}",
                    )
                    log.error("%s: re-simulation failed: %s", s, res.error)
            timings["resimulate"] = time.perf_counter() - t0

        for stem, f in fronts.items():
            if stem not in outcomes:
                extra = (dup[stem][0],) if stem in dup else ()
                outcomes[stem] = _outcome(
                    day_dir / f"{stem}.mcap", f.trial, "processed", extra_flags=extra
                )

        results = []
        for p in files:
            stem = _stem(p)
            fr = fronts.get(stem)
            results.append(
                TrialResult(
                    outcome=outcomes[stem],
                    meta=fr.trial.meta if fr else None,
                    controller=fr.trial.controller if fr else None,
                    kinematics=fr.kinematics
                    if fr and outcomes[stem].status == "processed"
                    else None,
                    simulation=sims.get(stem),
                    frf=tuple(frfs.get(stem, ())),
                    flags=fr.trial.flags if fr else (),
                )
            )

        # validation against truth (virtual-lab days only; the only reader of truth/)
        t0 = time.perf_counter()
        validation: dict[str, Any] = {}
        if truth_dir.is_dir():
            try:
                from pipeline.validate import validate_day

                validation = validate_day(day_dir, results, model)
            except Exception as exc:
                log.error("validation against truth failed: %s", exc)
                validation = {"error": f"{type(exc).__name__}: {exc}"}
        timings["validate"] = time.perf_counter() - t0

        provenance = {
            "package": "shaketable-pipeline",
            "version": pipeline.__version__,
            "code_version": code_version(),
            "config_hash": cfg.hash(),
            "config": cfg.as_dict(),
            "input_files": hashes,
            "truth_files": truth_hashes,
            "day_key": day_key,
            "executor": ex.name,
            "generated_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        settings = {
            "feedback": cfg.resimulate.feedback,
            "rerun_exaggeration": cfg.report.rerun_exaggeration,
            "story_height_m": cfg.report.story_height_m,
        }
        report_in = DayReportInput(
            day=day_dir.name,
            trials=tuple(results),
            model=model,
            validation=validation,
            provenance=provenance,
            settings=settings,
        )

        t0 = time.perf_counter()
        written = _write_report(out_dir, report_in, cfg, ex, bar)
        timings["report"] = time.perf_counter() - t0

    summary = _summary(report_in)
    atomic_write_json(out_dir / "summary.json", summary)
    written.append(out_dir / "summary.json")
    rel = sorted({str(p.relative_to(out_dir)) for p in written})
    atomic_write_json(manifest_path, {"day_key": day_key, "outputs": rel})
    bar.close()
    res = DayResult.load(out_dir, from_cache=False)
    timings["total"] = time.perf_counter() - t_start
    res.timings_s = timings
    return res


def _write_report(
    out_dir: Path, day: DayReportInput, cfg: PipelineConfig, ex: Executor, bar: Any
) -> list[Path]:
    from pipeline.compare import errors_table
    from pipeline.report import write_day_report

    written = list(write_day_report(out_dir, day))
    errors_path = out_dir / "errors.csv"
    from pipeline.io import atomic_write_text

    atomic_write_text(errors_path, errors_table(day).to_csv(index=False))
    written.append(errors_path)
    for r in day.trials:
        if r.outcome.status == "processed":
            tdir = out_dir / "trials" / r.outcome.stem
            written += [tdir / "kinematics.parquet", tdir / "simulation.parquet"]
    bar.update(1)
    if cfg.report.rerun:
        n = day.model.masses_kg.size if day.model is not None else 3
        jobs = [
            _RrdJob(
                r,
                safe_join(out_dir, "trials", f"{r.outcome.stem}.rrd"),
                cfg.report.rerun_exaggeration,
                n,
                cfg.report.story_height_m,
            )
            for r in day.trials
            if r.outcome.status == "processed" and r.kinematics is not None
        ]
        for job, res in zip(jobs, ex.map(_rrd, jobs), strict=True):
            if res.ok:
                written.append(job.path)
            else:
                log.error("%s: Rerun recording failed: %s", job.path.name, res.error)
        from pipeline.report.rerun_export import write_day_rrd

        write_day_rrd(out_dir / "day.rrd", day)
        written.append(out_dir / "day.rrd")
    bar.update(1)
    return written


def _summary(day: DayReportInput) -> dict[str, Any]:
    trials = []
    for r in day.trials:
        o = r.outcome
        entry: dict[str, Any] = {
            "trial_id": o.trial_id,
            "file": o.file,
            "stem": o.stem,
            "kind": o.kind,
            "law": o.law,
            "status": o.status,
            "flags": list(o.flags),
        }
        if r.controller is not None and r.controller.order is not None:
            entry["order"] = r.controller.order
        if o.error:
            entry["error"] = o.error
        trials.append(entry)
    model_block: dict[str, Any] = {}
    if day.model is not None:
        from pipeline.identify import model_summary

        model_block = model_summary(day.model)
    return {
        "day": day.day,
        "trials": trials,
        "model": model_block,
        "validation": dict(day.validation),
        "provenance": dict(day.provenance),
    }


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(enabled: bool, total: int, desc: str) -> Any:
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", leave=False)


class _given:
    def __init__(self, ex: Executor) -> None:
        self.ex = ex

    def __enter__(self) -> Executor:
        return self.ex

    def __exit__(self, *a: object) -> None:
        return None


def _executor(executor: Executor | None, jobs: int, scheduler: str | None) -> Any:
    return _given(executor) if executor is not None else make_executor(jobs, scheduler)


# ------------------------------------------------------------------------- many days


@dataclass(frozen=True)
class _DayJob:
    day: Path
    out: Path | None
    config: PipelineConfig
    use_cache: bool


def _day_worker(job: _DayJob) -> DayResult:
    return process_day(job.day, job.out, config=job.config, use_cache=job.use_cache)


def process_days(
    days: Sequence[str | Path],
    out_root: str | Path | None = None,
    *,
    config: PipelineConfig | str | Path | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
    use_cache: bool = True,
    progress: bool = False,
) -> list[tuple[Path, DayResult | None, str]]:
    """Process several days (a campaign). With one day, trials run in parallel; with
    several, whole days do. Returns ``(day, result or None, error)`` per day."""
    cfg = config if isinstance(config, PipelineConfig) else load_config(config)
    paths = [Path(d) for d in days]
    if len(paths) == 1:
        out = Path(out_root) / paths[0].name if out_root is not None else None
        r = process_day(
            paths[0],
            out,
            config=cfg,
            jobs=jobs,
            scheduler=scheduler,
            use_cache=use_cache,
            progress=progress,
        )
        return [(paths[0], r, "")]
    djobs = [
        _DayJob(p, Path(out_root) / p.name if out_root is not None else None, cfg, use_cache)
        for p in paths
    ]
    bar = _progress(progress, total=len(djobs), desc="days")
    with make_executor(jobs, scheduler) as ex:
        outs = ex.map(_day_worker, djobs, bar.update)
    bar.close()
    return [(p, o.value, o.error or "") for p, o in zip(paths, outs, strict=True)]


# ------------------------------------------------------------------------------- CLI


def cli_run(args: Any) -> int:
    from pipeline.cli import EXIT_OK, EXIT_TRIALS_FAILED, EXIT_USAGE

    days = [Path(d) for d in args.days]
    missing = [str(d) for d in days if not d.is_dir()]
    if missing:
        log.error("not a raw day folder: %s", ", ".join(missing))
        return EXIT_USAGE
    if args.out is not None and len(days) > 1:
        out_root: Path | None = Path(args.out)
    else:
        out_root = None
    if len(days) == 1 and args.out is not None:
        results: list[tuple[Path, DayResult | None, str]] = [
            (
                days[0],
                process_day(
                    days[0],
                    args.out,
                    config=args.config,
                    jobs=args.jobs,
                    scheduler=args.scheduler,
                    use_cache=not args.no_cache,
                    progress=not args.no_progress,
                ),
                "",
            )
        ]
    else:
        results = process_days(
            days,
            out_root,
            config=args.config,
            jobs=args.jobs,
            scheduler=args.scheduler,
            use_cache=not args.no_cache,
            progress=not args.no_progress,
        )
    code = EXIT_OK
    for day, res, err in results:
        if res is None:
            print(f"{day}: FAILED: {err}")
            code = EXIT_TRIALS_FAILED
            continue
        n = len(res.summary["trials"])
        bad = res.failed
        state = "unchanged (cached)" if res.from_cache else f"{res.timings_s.get('total', 0):.1f} s"
        print(
            f"{day}: {n - len(bad)}/{n} trials processed -> {res.out_dir / 'index.html'} [{state}]"
        )
        for t in bad:
            print(f"  failed: {t['file']}: {t.get('error', '')}")
        if bad:
            code = EXIT_TRIALS_FAILED
    return code


def cli_sweep(args: Any) -> int:
    from pipeline.sweep import cli_sweep as _cli

    return _cli(args)


def day_model_and_records(
    day: Path, cfg: PipelineConfig, ex: Executor, out_dir: Path | None = None
) -> tuple[IdentifiedModel, dict[str, Any], float]:
    """The day's identified model, its measured earthquake records (the uncontrolled
    trials' table acceleration) and the controller's command stiffness (nominal k_h).

    Uses (and fills) the same stage cache as :func:`process_day`.
    """
    import numpy as np

    from pipeline.physics.ground_motion import GroundMotion

    files = sorted(p for p in Path(day).glob("*.mcap") if p.is_file())
    if not files:
        raise FileNotFoundError(f"no .mcap files in {day}")
    out = out_dir if out_dir is not None else Path("reports") / Path(day).name
    cache = StageCache(out / ".cache")
    keys = {
        _stem(p): make_key(
            "front", code_version(), cfg.hash("ingest", "reconstruct"), sha256_file(p)
        )
        for p in files
    }
    jobs = [_FrontJob(p, "", cfg, cache.root, keys[_stem(p)]) for p in files]
    fronts: dict[str, _Front] = {}
    for p, res in zip(files, ex.map(_front, jobs), strict=True):
        if res.ok and res.value is not None and res.value.kinematics is not None:
            fronts[_stem(p)] = res.value
        else:
            log.warning("%s: left out of the sweep: %s", p.name, res.error)
    model, _, _ = _identify(fronts, cfg, cache, keys)
    records: dict[str, Any] = {}
    k_cmd = 0.0
    for f in fronts.values():
        t = f.trial
        k_cmd = t.rig.tendon_horizontal_stiffness_N_per_m
        if t.meta.kind == "earthquake" and t.meta.control_law == "none":
            kin = f.kinematics
            assert kin is not None
            keep = kin.t_s >= 0
            acc = np.nan_to_num(kin.base_acc_m_s2[keep])
            name = f"{t.meta.excitation} x {t.meta.excitation_scale:g}"
            dt = float(np.median(np.diff(kin.t_s[keep])))
            records[name] = GroundMotion(
                name=name, dt_s=dt, acc_m_s2=acc, source=f"measured table acceleration, {t.stem}"
            )
    if not records:
        raise ValueError(f"{day}: no uncontrolled earthquake trial to take a record from")
    return model, records, k_cmd
