"""One command for a day: every stage, cached, in parallel, nothing lost.

``process_day`` runs, for one raw day folder::

    per trial (parallel)   ingest -> reconstruct         key: file name + content hash
                                                              + [ingest], [reconstruct] + code
    day                    identify (identification runs) key: their front keys + [identify]
                                                              + code
    per trial (parallel)   resimulate -> parquet          key: front key + model key
                                                              + [resimulate] + code
    per trial (parallel)   Rerun recording                skipped when unchanged
    day                    compare -> report (HTML, CSV, LaTeX, errors.csv, summary.json,
                           day.rrd); validation against truth/ (virtual-lab days only;
                           the only step that reads truth)

"code" is :func:`pipeline.cache.code_version` (the package's sources and the versions
of the numerical libraries). Stage outputs live in ``<out>/.cache``; a changed trial
re-runs its own front and back stages (and, for an identification run, identification
and every back stage), never the others'.

``<out>/manifest.json`` records the day's keys (the raw files' and truth files'
hashes, the config, the code version) and every output file written with its size and
modification time. A run whose keys match and whose outputs are all as recorded
returns at once. The manifest is removed before a run writes anything and written
last, so a run killed at any point (SIGKILL included) leaves no manifest, and the next
run redoes the day from the stage cache; cache entries and outputs are written
atomically. Files a previous run wrote that this run does not (a trial removed from
the day) are deleted.

A trial that fails at any stage is reported as failed with its reason; the others go
on. Output paths come from the raw files' names, never from metadata text.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pipeline
from pipeline.cache import StageCache, code_version, make_key
from pipeline.config import PipelineConfig, load_config
from pipeline.data import (
    DayReportInput,
    IdentifiedModel,
    Kinematics,
    ProcessingStep,
    SimulationResult,
    Trial,
    TrialOutcome,
    TrialResult,
)
from pipeline.executors import Executor, make_executor
from pipeline.io import atomic_write_json, atomic_write_parquet, safe_join, sha256_file

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

log = logging.getLogger(__name__)

__all__ = [
    "DayResult",
    "cli_run",
    "cli_sweep",
    "day_model_and_records",
    "process_day",
    "process_days",
]

MANIFEST = "manifest.json"

#: Imported before local workers are forked, so that each starts with them.
STAGE_MODULES = (
    "pipeline.ingest",
    "pipeline.reconstruct",
    "pipeline.identify",
    "pipeline.resimulate",
    "pipeline.compare",
    "pipeline.report.html",
    "pipeline.report.rerun_export",
)
MANIFEST_FORMAT = 2
CACHE_DIR = ".cache"

ConfigSpec = PipelineConfig | str | Path | None


# ----------------------------------------------------------------------------- result


@dataclass
class DayResult:
    """What :func:`process_day` returns: the day's numbers as pandas DataFrames, and
    where its files are (the same files the CLI writes).

    The tables are read from the output folder on first use (``table1.csv``,
    ``errors.csv``), so an unchanged day returns without loading pandas.
    ``computed`` names, per stage (``front`` = ingest + reconstruct, ``identify``,
    ``resimulate``), the trials this run computed rather than took from the cache.
    """

    day: str
    out_dir: Path
    summary: dict[str, Any]
    from_cache: bool = False
    timings_s: dict[str, float] = field(default_factory=dict)
    computed: dict[str, tuple[str, ...]] = field(default_factory=dict)
    _frames: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def _csv(self, name: str) -> pd.DataFrame:
        if name not in self._frames:
            import pandas as pd

            p = self.out_dir / name
            self._frames[name] = pd.read_csv(p) if p.exists() else pd.DataFrame()
        return self._frames[name]

    @property
    def table1(self) -> pd.DataFrame:
        """Table 1 (``table1.csv``): peaks per trial, floor and source, reductions."""
        return self._csv("table1.csv")

    @property
    def peaks(self) -> pd.DataFrame:
        """Peak responses per trial, floor and source (``table1.csv``)."""
        return self.table1

    @property
    def errors(self) -> pd.DataFrame:
        """Experiment-versus-simulation errors per trial and floor (``errors.csv``)."""
        return self._csv("errors.csv")

    @property
    def model(self) -> pd.DataFrame:
        """The identified model: one row per floor (masses, story stiffnesses of the
        frame) and mode (frequencies and damping as tested); empty without a model."""
        import pandas as pd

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
        import pandas as pd

        return pd.DataFrame(self.summary.get("trials", []))

    @property
    def validation(self) -> dict[str, Any]:
        return dict(self.summary.get("validation") or {})

    @property
    def failed(self) -> list[dict[str, Any]]:
        """The ``summary.json`` entries of the trials that did not get through."""
        return [t for t in self.summary.get("trials", []) if t.get("status") != "processed"]

    @classmethod
    def load(cls, out_dir: Path, *, from_cache: bool = True) -> DayResult:
        """The result of a processed day from its output folder."""
        out_dir = Path(out_dir)
        summary = json.loads((out_dir / "summary.json").read_text(encoding="utf-8"))
        return cls(summary["day"], out_dir, summary, from_cache=from_cache)


# ------------------------------------------------------------------- per-trial workers


@dataclass(frozen=True)
class _FrontJob:
    path: Path
    config: PipelineConfig
    cache_root: Path | None
    key: str


@dataclass(frozen=True)
class _Front:
    trial: Trial
    kinematics: Kinematics | None
    reconstruct_error: str = ""


def _without_native_samples(trial: Trial) -> Trial:
    """The trial without its topics' native samples (metadata kept).

    Later stages use the DAQ-base signals (``Trial.daq`` and the aligned controller
    and table signals) and the channel metadata only; the native copies would double
    what the cache stores and what workers send back.
    """
    import numpy as np

    empty = np.zeros(0)
    channels = {
        topic: dataclasses.replace(ch, t_s=empty, values_si=empty, valid=np.zeros(0, bool))
        for topic, ch in trial.channels.items()
    }
    step = ProcessingStep("drop_native_samples", {"kept": "channel metadata, DAQ-base signals"})
    return dataclasses.replace(trial, channels=channels, steps=(*trial.steps, step))


def _front(job: _FrontJob) -> tuple[_Front, bool]:
    """Ingest and reconstruct one file (cached). Returns ``(front, computed)``."""
    cache = StageCache(job.cache_root)
    hit = cache.get("front", job.key)
    if isinstance(hit, _Front):
        if hit.trial.path != job.path:  # the same file, now in another folder
            hit = dataclasses.replace(hit, trial=dataclasses.replace(hit.trial, path=job.path))
        return hit, False
    from pipeline.ingest import read_trial
    from pipeline.reconstruct import reconstruct

    trial = read_trial(job.path, pre_start_required_s=job.config.ingest.pre_start_required_s)
    try:
        kin = reconstruct(trial, job.config.reconstruct)
        front = _Front(_without_native_samples(trial), kin)
    except Exception as exc:  # the trial fails, the day goes on
        log.warning("%s: reconstruction failed: %s", job.path.name, exc)
        front = _Front(trial, None, f"reconstruction failed: {type(exc).__name__}: {exc}")
    cache.put("front", job.key, front)
    return front, True


@dataclass(frozen=True)
class _BackJob:
    trial: Trial
    kinematics: Kinematics
    model: IdentifiedModel
    config: PipelineConfig
    out_dir: Path
    cache_root: Path | None
    key: str
    write_kinematics: bool = True
    write_simulation: bool = True


def _back(job: _BackJob) -> tuple[SimulationResult, bool]:
    """Re-simulate one trial (cached) and write its parquet files (unless unchanged).
    Returns ``(simulation, computed)``."""
    from pipeline.formats.outputs import simulation_frame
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
        from pipeline.formats.outputs import kinematics_frame

        atomic_write_parquet(tdir / "kinematics.parquet", kinematics_frame(job.kinematics))
    if job.write_simulation:
        atomic_write_parquet(tdir / "simulation.parquet", simulation_frame(sim))
    return sim, computed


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


# --------------------------------------------------------------------------- helpers


def _stem(path: Path) -> str:
    return path.name[: -len(".mcap")] if path.name.endswith(".mcap") else path.stem


def _day_files(day_dir: Path) -> list[Path]:
    if not day_dir.is_dir():
        raise FileNotFoundError(f"raw day folder not found: {day_dir}")
    files = sorted(p for p in day_dir.glob("*.mcap") if p.is_file())
    if not files:
        raise FileNotFoundError(f"no .mcap files in {day_dir}")
    return files


def _check_out_dir(day_dir: Path, out_dir: Path) -> None:
    raw, out = day_dir.resolve(), out_dir.resolve()
    if out == raw or out.is_relative_to(raw):
        raise ValueError(f"output folder {out_dir} is inside the raw day folder {day_dir}")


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


def _front_key(cfg: PipelineConfig, path: Path, sha256: str) -> str:
    # the file name is part of the key: the stem names the trial's outputs
    return make_key("front", code_version(), cfg.hash("ingest", "reconstruct"), path.name, sha256)


def _identify(
    fronts: dict[str, _Front], config: PipelineConfig, cache: StageCache, front_keys: dict[str, str]
) -> tuple[IdentifiedModel, dict[str, Any], str, bool]:
    """The day's model (cached): ``(model, frfs by stem, key, computed)``."""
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
    return model, frfs, key, True


def _config_fingerprint(config: ConfigSpec) -> str:
    """What the config is, without loading it (the warm path must stay fast)."""
    if config is None:
        return "defaults"  # the defaults live in the code: code_version covers them
    if isinstance(config, PipelineConfig):
        return "typed:" + config.hash()
    try:
        return "toml:" + sha256_file(config)
    except OSError:
        return f"unreadable:{config}"  # load_config reports it


def _input_hashes(day_dir: Path, files: Sequence[Path]) -> tuple[dict[str, str], dict[str, str]]:
    hashes = {p.name: sha256_file(p) for p in files}
    truth_dir = day_dir / "truth"
    truth = (
        {p.name: sha256_file(p) for p in sorted(truth_dir.iterdir()) if p.is_file()}
        if truth_dir.is_dir()
        else {}
    )
    return hashes, truth


def _read_manifest(path: Path) -> dict[str, Any]:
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


def _unchanged(out_dir: Path, rel: str, rec: Any, key: str | None = None) -> bool:
    """Output ``rel`` is as a previous run recorded it (and was made from ``key``)."""
    if not isinstance(rec, dict) or (key is not None and (not key or rec.get("key") != key)):
        return False
    try:
        st = (out_dir / rel).stat()
    except OSError:
        return False
    return bool(st.st_size == rec.get("size") and st.st_mtime_ns == rec.get("mtime_ns"))


def _outputs_current(out_dir: Path, outputs: dict[str, Any]) -> bool:
    return bool(outputs) and all(_unchanged(out_dir, rel, rec) for rel, rec in outputs.items())


def _current(day_dir: Path, out_dir: Path, config: ConfigSpec) -> tuple[str, DayResult | None]:
    """``(source key, result if the outputs are current)`` for a day."""
    files = _day_files(day_dir)
    hashes, truth = _input_hashes(day_dir, files)
    source_key = make_key("day-source", code_version(), _config_fingerprint(config), hashes, truth)
    m = _read_manifest(out_dir / MANIFEST)
    if (
        m.get("source_key") == source_key
        and (out_dir / "summary.json").is_file()
        and _outputs_current(out_dir, m["outputs"])
    ):
        return source_key, DayResult.load(out_dir)
    return source_key, None


def _remove_stale(out_dir: Path, previous: dict[str, Any], now: set[str]) -> None:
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


def _remove_temporaries(out_dir: Path) -> None:
    """Temporary files a killed run left behind (atomic writes that never finished)."""
    for pattern in (".*.tmp", ".tmp-*.pkl"):
        for p in out_dir.rglob(pattern):
            if p.is_file():
                p.unlink(missing_ok=True)


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(enabled: bool, total: int, desc: str) -> Any:
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    # disable=None: no bar when stderr is not a terminal (logs, CI)
    return tqdm(total=total, desc=desc, unit="step", leave=False, disable=None)


@contextmanager
def _executor(executor: Executor | None, jobs: int, scheduler: str | None) -> Iterator[Executor]:
    if executor is not None:
        yield executor
        return
    with make_executor(jobs, scheduler, preload=STAGE_MODULES) as ex:
        yield ex


# ---------------------------------------------------------------------------- the day


def process_day(
    day: str | Path,
    out: str | Path | None = None,
    *,
    config: ConfigSpec = None,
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
        Output folder; default ``reports/<day folder name>``. Must not be inside
        ``day``.
    config
        A :class:`PipelineConfig`, a TOML path, or None for the defaults. Validated
        before anything runs (:class:`pipeline.config.ConfigError` names the key).
    jobs, scheduler
        Local worker processes, or a Dask scheduler address (``tcp://host:8786``).
    use_cache
        Reuse cached stage outputs and return an unchanged day at once; False
        empties ``<out>/.cache`` and recomputes everything.
    progress
        Show a progress bar (on a terminal).
    executor
        An executor to use instead of making one (``jobs`` and ``scheduler`` are
        then ignored).

    Returns
    -------
    DayResult
        Tables (``peaks``/``table1``, ``errors``, ``model``, ``trials``), the
        summary, where the files are, timings and what was computed.

    Raises
    ------
    FileNotFoundError
        No such folder, or no ``.mcap`` file in it.
    pipeline.config.ConfigError
        An invalid config.
    ValueError
        ``out`` inside ``day``; ``jobs`` < 1; an unreachable scheduler.
    """
    t_start = time.perf_counter()
    day_dir = Path(day)
    out_dir = Path(out) if out is not None else Path("reports") / day_dir.name
    files = _day_files(day_dir)
    _check_out_dir(day_dir, out_dir)
    if use_cache:
        source_key, current = _current(day_dir, out_dir, config)
        if current is not None:
            log.info("%s: unchanged since the last run; outputs are current", day_dir.name)
            current.timings_s = {"total": time.perf_counter() - t_start}
            return current
    else:
        source_key = ""
    cfg = config if isinstance(config, PipelineConfig) else load_config(config)
    with _executor(executor, jobs, scheduler) as ex:
        res = _process(day_dir, files, out_dir, cfg, source_key, ex, use_cache, progress)
    res.timings_s["total"] = time.perf_counter() - t_start
    return res


def _process(
    day_dir: Path,
    files: list[Path],
    out_dir: Path,
    cfg: PipelineConfig,
    source_key: str,
    ex: Executor,
    use_cache: bool,
    progress: bool,
) -> DayResult:
    timings: dict[str, float] = {}
    hashes, truth_hashes = _input_hashes(day_dir, files)
    day_key = make_key("day", code_version(), cfg.as_dict(), hashes, truth_hashes)
    manifest_path = out_dir / MANIFEST
    previous = _read_manifest(manifest_path).get("outputs", {})
    out_dir.mkdir(parents=True, exist_ok=True)
    # From here on the outputs may be half old, half new: no manifest until the end.
    manifest_path.unlink(missing_ok=True)
    if not use_cache:
        shutil.rmtree(out_dir / CACHE_DIR, ignore_errors=True)
    _remove_temporaries(out_dir)
    recorded = previous if use_cache else {}
    cache = StageCache(out_dir / CACHE_DIR if use_cache else None)
    n = len(files)
    bar = _progress(progress, total=3 * n + 2, desc=day_dir.name)
    computed: dict[str, list[str]] = {"front": [], "identify": [], "resimulate": []}
    by_stem = {_stem(p): p for p in files}

    # ---- ingest + reconstruct, per trial; the longest files first (load balance)
    t0 = time.perf_counter()
    front_keys = {_stem(p): _front_key(cfg, p, hashes[p.name]) for p in files}
    order = sorted(files, key=lambda p: (-p.stat().st_size, p.name))
    jobs_front = [_FrontJob(p, cfg, cache.root, front_keys[_stem(p)]) for p in order]
    outcomes: dict[str, TrialOutcome] = {}
    fronts: dict[str, _Front] = {}
    for p, res in zip(order, ex.map(_front, jobs_front, bar.update), strict=True):
        stem = _stem(p)
        if not res.ok or res.value is None:
            outcomes[stem] = _outcome(p, None, "failed", res.error or "no result")
            log.error("%s: %s", p.name, res.error)
            continue
        front, was_computed = res.value
        fronts[stem] = front
        if was_computed:
            computed["front"].append(stem)
        if front.kinematics is None:
            outcomes[stem] = _outcome(p, front.trial, "failed", front.reconstruct_error)
    timings["ingest_reconstruct"] = time.perf_counter() - t0

    dup = _duplicate_ids({s: f.trial for s, f in fronts.items()})
    for stem, (msg, first) in dup.items():
        if not first and stem not in outcomes:
            outcomes[stem] = _outcome(by_stem[stem], fronts[stem].trial, "failed", msg, (msg,))
    good = {s: f for s, f in sorted(fronts.items()) if s not in outcomes}

    # ---- identify, for the day
    t0 = time.perf_counter()
    model: IdentifiedModel | None = None
    frfs: dict[str, Any] = {}
    model_key = ""
    try:
        model, frfs, model_key, id_computed = _identify(good, cfg, cache, front_keys)
        if id_computed:
            computed["identify"].append(day_dir.name)
    except Exception as exc:  # every trial then fails with the reason
        log.error("%s: identification failed: %s", day_dir.name, exc)
        for stem, f in good.items():
            outcomes[stem] = _outcome(
                by_stem[stem],
                f.trial,
                "failed",
                f"identification of the day failed: {type(exc).__name__}: {exc}",
            )
    bar.update(1)
    timings["identify"] = time.perf_counter() - t0

    # ---- re-simulate, per trial
    sims: dict[str, SimulationResult] = {}
    out_keys: dict[str, str] = {}  # output rel path -> the key it was made from
    if model is not None:
        t0 = time.perf_counter()
        back_stems = [s for s in good if s not in outcomes]
        back_jobs = []
        for s in back_stems:
            kin = good[s].kinematics
            assert kin is not None
            key = make_key(
                "resim", code_version(), cfg.hash("resimulate"), front_keys[s], model_key
            )
            k_rel, s_rel = f"trials/{s}/kinematics.parquet", f"trials/{s}/simulation.parquet"
            out_keys[k_rel], out_keys[s_rel] = front_keys[s], key
            back_jobs.append(
                _BackJob(
                    good[s].trial,
                    kin,
                    model,
                    cfg,
                    out_dir,
                    cache.root,
                    key,
                    write_kinematics=not _unchanged(
                        out_dir, k_rel, recorded.get(k_rel), front_keys[s]
                    ),
                    write_simulation=not _unchanged(out_dir, s_rel, recorded.get(s_rel), key),
                )
            )
        for s, back in zip(back_stems, ex.map(_back, back_jobs, bar.update), strict=True):
            if back.ok and back.value is not None:
                sims[s], was_computed = back.value
                if was_computed:
                    computed["resimulate"].append(s)
            else:
                outcomes[s] = _outcome(
                    by_stem[s], good[s].trial, "failed", f"re-simulation failed: {back.error}"
                )
                log.error("%s: re-simulation failed: %s", s, back.error)
        timings["resimulate"] = time.perf_counter() - t0

    for stem, f in fronts.items():
        if stem not in outcomes:
            outcomes[stem] = _outcome(by_stem[stem], f.trial, "processed")
    for stem, (msg, _) in dup.items():  # every file of a duplicate group says so
        if msg not in outcomes[stem].flags:
            o = outcomes[stem]
            outcomes[stem] = dataclasses.replace(o, flags=(*o.flags, msg))

    def results_now() -> list[TrialResult]:
        out = []
        for p in files:
            stem = _stem(p)
            fr = fronts.get(stem)
            ok = outcomes[stem].status == "processed"
            out.append(
                TrialResult(
                    outcome=outcomes[stem],
                    meta=fr.trial.meta if fr else None,
                    controller=fr.trial.controller if fr else None,
                    kinematics=fr.kinematics if fr and ok else None,
                    simulation=sims.get(stem) if ok else None,
                    frf=tuple(frfs.get(stem, ())),
                    flags=fr.trial.flags if fr else (),
                )
            )
        return out

    results = results_now()

    # ---- validation against truth (virtual-lab days only; the only reader of truth/)
    t0 = time.perf_counter()
    validation: dict[str, Any] = {}
    if (day_dir / "truth").is_dir():
        try:
            from pipeline.validate import validate_day

            validation = validate_day(day_dir, results, model)
        except Exception as exc:  # the report goes on without it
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

    def report_input() -> DayReportInput:
        return DayReportInput(
            day=day_dir.name,
            trials=tuple(results),
            model=model,
            validation=validation,
            provenance=provenance,
            settings=settings,
        )

    # ---- report: the Rerun recordings (in the workers) while the pages are written
    t0 = time.perf_counter()
    written: dict[str, str] = {}  # rel -> key
    rrd_jobs: list[_RrdJob] = []
    if cfg.report.rerun:
        n_st = model.masses_kg.size if model is not None else 3
        for r in results:
            if r.outcome.status != "processed" or r.kinematics is None:
                continue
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
            if _unchanged(out_dir, rel, recorded.get(rel), key):
                written[rel] = key
                continue
            out_keys[rel] = key
            rrd_jobs.append(
                _RrdJob(
                    r,
                    safe_join(out_dir, "trials", f"{s}.rrd"),
                    cfg.report.rerun_exaggeration,
                    n_st,
                    cfg.report.story_height_m,
                )
            )
    day_in = report_input()
    figures = None
    if ex.name != "serial":  # render the trial pages' figures in the workers too
        from pipeline.report.html import figure_jobs, render_trial_figures

        fig_jobs = figure_jobs(day_in)
        fig_pending = ex.start(render_trial_figures, fig_jobs)
    pending = ex.start(_rrd, rrd_jobs)
    if ex.name != "serial":
        figures = {
            job.result.outcome.stem: res.value
            for job, res in zip(fig_jobs, fig_pending.results(), strict=True)
            if res.ok and res.value is not None
        }
    pages = _write_pages(out_dir, day_in, figures)
    rrd_failed = False
    for job, res in zip(rrd_jobs, pending.results(bar.update), strict=True):
        s = job.result.outcome.stem
        if res.ok:
            written[f"trials/{s}.rrd"] = out_keys[f"trials/{s}.rrd"]
        else:
            log.error("%s: Rerun recording failed: %s", s, res.error)
            outcomes[s] = dataclasses.replace(
                outcomes[s], status="failed", error=f"Rerun recording failed: {res.error}"
            )
            rrd_failed = True
    if rrd_failed:  # the pages must show those trials as failed
        results = results_now()
        day_in = report_input()
        pages = _write_pages(out_dir, day_in)
    written.update({rel: "" for rel in pages})
    if cfg.report.rerun:
        from pipeline.report.rerun_export import write_day_rrd

        write_day_rrd(out_dir / "day.rrd", day_in)
        written["day.rrd"] = ""
    for r in day_in.trials:
        if r.outcome.status == "processed":
            for name in ("kinematics.parquet", "simulation.parquet"):
                rel = f"trials/{r.outcome.stem}/{name}"
                written[rel] = out_keys.get(rel, "")
    bar.update(1)
    timings["report"] = time.perf_counter() - t0

    atomic_write_json(out_dir / "summary.json", _summary(day_in))
    written["summary.json"] = ""
    outputs = {rel: _stat_record(out_dir / rel, key) for rel, key in sorted(written.items())}
    _remove_stale(out_dir, previous, set(outputs))
    atomic_write_json(
        manifest_path,
        {
            "format": MANIFEST_FORMAT,
            "source_key": source_key,
            "day_key": day_key,
            "outputs": outputs,
        },
    )
    bar.close()
    n_cached = n - len(computed["front"])
    log.info(
        "%s: %d trial(s) ingested and reconstructed, %d from the cache; %d re-simulated",
        day_dir.name,
        len(computed["front"]),
        n_cached,
        len(computed["resimulate"]),
    )
    result = DayResult.load(out_dir, from_cache=False)
    result.timings_s = timings
    result.computed = {k: tuple(sorted(v)) for k, v in computed.items()}
    return result


def _write_pages(
    out_dir: Path, day: DayReportInput, figures: dict[str, Any] | None = None
) -> list[str]:
    """index.html, table1.csv/.tex, the trial pages and errors.csv; relative paths."""
    from pipeline.compare import errors_table
    from pipeline.io import atomic_write_text, csv_text
    from pipeline.report import write_day_report

    paths = list(write_day_report(out_dir, day, figures))
    errors_path = out_dir / "errors.csv"
    atomic_write_text(errors_path, csv_text(errors_table(day)))
    paths.append(errors_path)
    root = out_dir.resolve()
    return [str(Path(p).resolve().relative_to(root)) for p in paths]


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
        from pipeline.formats.outputs import model_summary

        model_block = model_summary(day.model)
    return {
        "day": day.day,
        "trials": trials,
        "model": model_block,
        "validation": dict(day.validation),
        "provenance": dict(day.provenance),
    }


# ------------------------------------------------------------------------- many days


@dataclass(frozen=True)
class _DayJob:
    day: Path
    out: Path | None
    config: ConfigSpec
    use_cache: bool


def _day_worker(job: _DayJob) -> DayResult:
    return process_day(job.day, job.out, config=job.config, use_cache=job.use_cache)


DayOutcome = tuple[Path, DayResult | None, str]


def _run_days(
    pairs: Sequence[tuple[Path, Path | None]],
    *,
    config: ConfigSpec,
    jobs: int,
    scheduler: str | None,
    use_cache: bool,
    progress: bool,
) -> list[DayOutcome]:
    outs = [o if o is not None else Path("reports") / d.name for d, o in pairs]
    seen: dict[Path, Path] = {}
    for (d, _), o in zip(pairs, outs, strict=True):
        _day_files(d)
        _check_out_dir(d, o)
        r = o.resolve()
        if r in seen:
            raise ValueError(f"{seen[r]} and {d} would both be written to {o}")
        seen[r] = d
    if len(pairs) == 1:
        day0 = pairs[0][0]
        res = process_day(
            day0,
            outs[0],
            config=config,
            jobs=jobs,
            scheduler=scheduler,
            use_cache=use_cache,
            progress=progress,
        )
        return [(day0, res, "")]
    # Several days: the current ones answer at once, the others run as whole days.
    done: dict[int, DayOutcome] = {}
    todo: list[int] = []
    for i, ((d, _), o) in enumerate(zip(pairs, outs, strict=True)):
        current = _current(d, o, config)[1] if use_cache else None
        if current is not None:
            done[i] = (d, current, "")
        else:
            todo.append(i)
    if todo:
        if not isinstance(config, PipelineConfig):
            load_config(config)  # a bad config is an error before any day runs
        djobs = [_DayJob(pairs[i][0], outs[i], config, use_cache) for i in todo]
        bar = _progress(progress, total=len(djobs), desc="days")
        with make_executor(jobs, scheduler, preload=STAGE_MODULES) as ex:
            results = ex.map(_day_worker, djobs, bar.update)
        bar.close()
        for i, day_out in zip(todo, results, strict=True):
            if not day_out.ok:
                log.error("%s: %s", pairs[i][0], day_out.error)
            done[i] = (pairs[i][0], day_out.value, day_out.error or "")
    return [done[i] for i in range(len(pairs))]


def process_days(
    days: Sequence[str | Path],
    out_root: str | Path | None = None,
    *,
    config: ConfigSpec = None,
    jobs: int = 1,
    scheduler: str | None = None,
    use_cache: bool = True,
    progress: bool = False,
) -> list[tuple[Path, DayResult | None, str]]:
    """Process several days (a campaign) into ``<out_root>/<day name>`` each (default
    ``reports/<day name>``).

    With one day its trials run in parallel; with several, whole days do (each day's
    stages then run serially in its worker). Returns ``(day, result or None, error)``
    per day, in order; a day that could not be processed at all has ``None`` and the
    error.

    Raises
    ------
    FileNotFoundError
        A day folder is missing or has no ``.mcap`` file.
    ValueError
        Two days would write to the same folder; an output folder inside a raw one.
    pipeline.config.ConfigError
        An invalid config.
    """
    pairs = [
        (Path(d), Path(out_root) / Path(d).name if out_root is not None else None) for d in days
    ]
    return _run_days(
        pairs,
        config=config,
        jobs=jobs,
        scheduler=scheduler,
        use_cache=use_cache,
        progress=progress,
    )


# ------------------------------------------------------------------------------- CLI


def cli_run(args: Any) -> int:
    """``shaketable run DAY [DAY ...]``; exit codes in :mod:`pipeline.cli`."""
    from pipeline.errors import EXIT_INTERNAL, EXIT_OK, EXIT_TRIALS_FAILED, UsageError

    days = [Path(d) for d in args.days]
    for d in days:
        if not d.is_dir():
            raise UsageError(f"not a raw day folder: {d}")
        if not any(p.is_file() for p in d.glob("*.mcap")):
            raise UsageError(f"no .mcap files in {d}")
    if len(days) == 1:
        pairs: list[tuple[Path, Path | None]] = [
            (days[0], Path(args.out) if args.out is not None else None)
        ]
    else:
        pairs = [(d, Path(args.out) / d.name if args.out is not None else None) for d in days]
    results = _run_days(
        pairs,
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
            code = max(code, EXIT_INTERNAL)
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
            code = max(code, EXIT_TRIALS_FAILED)
    return code


def cli_sweep(args: Any) -> int:
    from pipeline.sweep import cli_sweep as _cli

    return _cli(args)


def day_model_and_records(
    day: Path,
    cfg: PipelineConfig,
    ex: Executor,
    out_dir: Path | None = None,
    *,
    cache_dir: Path | None = None,
) -> tuple[IdentifiedModel, dict[str, Any], float]:
    """The day's identified model, its measured earthquake records (the uncontrolled
    trials' table acceleration) and the controller's command stiffness (nominal k_h).

    Uses (and fills) the same stage cache as :func:`process_day`: ``cache_dir``, by
    default ``<out_dir>/.cache`` with ``out_dir`` by default ``reports/<day>``.

    Raises
    ------
    FileNotFoundError
        No ``.mcap`` file in ``day``.
    ValueError
        No identification could be made, or no uncontrolled earthquake trial.
    """
    import numpy as np

    from pipeline.physics.ground_motion import GroundMotion

    day = Path(day)
    files = _day_files(day)
    out = out_dir if out_dir is not None else Path("reports") / day.name
    cache = StageCache(cache_dir if cache_dir is not None else out / CACHE_DIR)
    keys = {_stem(p): _front_key(cfg, p, sha256_file(p)) for p in files}
    jobs = [_FrontJob(p, cfg, cache.root, keys[_stem(p)]) for p in files]
    fronts: dict[str, _Front] = {}
    for p, res in zip(files, ex.map(_front, jobs), strict=True):
        if res.ok and res.value is not None and res.value[0].kinematics is not None:
            fronts[_stem(p)] = res.value[0]
        else:
            why = res.error if not res.ok else res.value[0].reconstruct_error if res.value else ""
            log.warning("%s: left out of the sweep: %s", p.name, why)
    dup = _duplicate_ids({s: f.trial for s, f in fronts.items()})
    fronts = {s: f for s, f in fronts.items() if s not in dup or dup[s][1]}
    model, _, _, _ = _identify(fronts, cfg, cache, keys)
    records: dict[str, Any] = {}
    k_cmd = 0.0
    for _, f in sorted(fronts.items()):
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
