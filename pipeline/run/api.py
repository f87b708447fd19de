"""The public API: :func:`process_day`, :func:`process_days` and their :class:`DayResult`.

Only light modules are imported here at import time (``import pipeline`` stays cheap);
the stages, the executors and pandas are imported when a day is processed or a table
read. An unchanged day (its manifest current, :mod:`pipeline.run.manifest`) returns
without loading the stages.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from pipeline.config import PipelineConfig
    from pipeline.run.executors import Executor

log = logging.getLogger(__name__)

__all__ = ["DayOutcome", "DayResult", "check_jobs", "process_day", "process_days", "run_days"]


@dataclass
class DayResult:
    """What :func:`process_day` returns: the day's numbers as pandas DataFrames, and
    where its files are (the same files the CLI writes).

    The tables are read from the output folder on first use (``table1.csv``,
    ``errors.csv``), so an unchanged day returns without loading pandas.
    ``computed`` names, per stage (``reconstruct`` = ingest + reconstruct, ``identify``,
    ``resimulate``), the trials this run computed rather than took from the cache.
    ``timings_s``: ``total`` (s, from the call), ``imports`` (importing the day's
    processing, :mod:`pipeline.run.day`, and the modules it imports: one process, before
    any worker), ``workers`` (making the executor: importing the first stages' modules
    and starting local workers; the other stage modules are imported while they ingest)
    and the day's phases
    (:class:`pipeline.run.day.DayRun`); an unchanged day only ``total``.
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
        """Table 1 (``table1.csv``): peaks per trial (a repeat group: its runs' mean and
        spread), floor and source, reductions."""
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


@dataclass(frozen=True)
class _DayJob:
    day: Path
    out: Path | None
    config: PipelineConfig | str | Path | None
    use_cache: bool


def _current(
    day_dir: Path, out_dir: Path, config: PipelineConfig | str | Path | None
) -> tuple[str, DayResult | None]:
    """``(source key, result if the outputs are current)`` for a day."""
    from pipeline.run.manifest import is_current, source_key

    key = source_key(day_dir, config, out_dir)
    if is_current(out_dir, key):
        return key, DayResult.load(out_dir)
    return key, None


@contextmanager
def _executor(
    executor: Executor | None, jobs: int, scheduler: str | None, day_dir: Path
) -> Iterator[Executor]:
    if executor is not None:
        yield executor
        return
    from pipeline.run.executors import make_executor
    from pipeline.run.jobs import FIRST_STAGE_MODULES, STAGE_MODULES

    later = (*(m for m in STAGE_MODULES if m not in FIRST_STAGE_MODULES), *_MAIN_MODULES)
    with make_executor(
        jobs, scheduler, preload=FIRST_STAGE_MODULES, days=[day_dir], later_modules=later
    ) as ex:
        yield ex


#: What this process alone imports during a day's run (after the stage modules): with
#: local workers, imported while they ingest (:func:`_executor`).
_MAIN_MODULES = ("pipeline.loop_health", "pipeline.validate", "pandas.io.formats.csvs")


def _absolute_config(
    config: PipelineConfig | str | Path | None,
) -> PipelineConfig | str | Path | None:
    """A config file's path made absolute (a worker may load it: several days)."""
    from pipeline.run.folders import absolute

    return absolute(config) if isinstance(config, str | os.PathLike) else config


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
    wait_s: float = 0.0,
) -> DayResult:
    """Process one raw day folder into a report folder.

    Every stage is cached by content hash in ``<out>/.cache`` (a changed trial re-runs
    its own stages only); a day whose inputs, config and code are those of the last
    run, with its outputs as that run wrote them, returns at once. A trial that fails
    at any stage is reported as failed with its reason; the others go on. One run at a
    time writes an output folder (a lock on ``<out>/.lock``): another run into it fails
    at once, or after waiting ``wait_s`` seconds for the first to finish.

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
        The paths (``day``, ``out``, a config file) are made absolute here, so a
        cluster's workers, each in a working folder of its own, read and write the
        same files; before any work is sent every worker must list the day's
        ``.mcap`` files as this process does (the same folders at the same paths).
    use_cache
        Reuse cached stage outputs and return an unchanged day at once; False
        empties ``<out>/.cache`` and recomputes everything.
    progress
        Show a progress bar (on a terminal).
    executor
        An executor to use instead of making one (``jobs`` and ``scheduler`` are
        then ignored).
    wait_s
        How long to wait for another run writing ``out`` to finish (default 0: fail
        at once with :class:`~pipeline.run.manifest.OutputLocked`).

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
        ``out`` inside ``day``; ``jobs`` < 1; ``wait_s`` < 0; an unreachable
        scheduler.
    pipeline.errors.UsageError
        A worker of the cluster does not see the day's files (the message names the
        worker and the folder; no trial is run), or no worker answers.
    pipeline.run.manifest.OutputLocked
        Another run is writing ``out`` (still, after ``wait_s``).
    pipeline.run.manifest.OutputNotWritable
        ``out`` cannot be written (read-only, no permission) and its outputs are not
        current (current ones are returned as they are).
    pipeline.errors.OutputWriteFailed
        The disk filled (or went read-only) during the run.
    """
    from pipeline.run.folders import absolute, check_out_dir, day_files
    from pipeline.run.manifest import OutputNotWritable, output_lock

    t_start = time.perf_counter()
    day_dir = absolute(day)
    out_dir = absolute(out if out is not None else Path("reports") / day_dir.name)
    config = _absolute_config(config)
    files = day_files(day_dir)
    check_out_dir(day_dir, out_dir)
    if executor is None and not scheduler:
        check_jobs(jobs)
    # a bad config is an error before the output folder is touched; the defaults (None)
    # cannot be bad: loaded only if the day is not current (the warm path stays fast)
    cfg = _load(config) if config is not None else None
    with ExitStack() as stack:
        try:
            stack.enter_context(output_lock(out_dir, wait_s))
        except OutputNotWritable:
            current = _current(day_dir, out_dir, config)[1] if use_cache else None
            if current is None:
                raise
            log.info("%s: %s is read-only, and its outputs are current", day_dir.name, out_dir)
            current.timings_s = {"total": time.perf_counter() - t_start}
            return current
        return _process_locked(
            _DayJob(day_dir, out_dir, config, use_cache),
            files,
            t_start,
            cfg=cfg,
            executor=executor,
            jobs=jobs,
            scheduler=scheduler,
            progress=progress,
        )
    raise AssertionError("unreachable")  # pragma: no cover


def _warn_other_day(out_dir: Path, day: str) -> None:
    """Say so when ``out_dir`` holds another day's report, which this run replaces."""
    try:
        previous = json.loads((out_dir / "summary.json").read_text(encoding="utf-8"))["day"]
    except (OSError, ValueError, KeyError, TypeError):
        return
    if previous != day:
        log.warning("%s: replacing the report of day %r in %s", day, previous, out_dir)


def _load(config: PipelineConfig | str | Path | None) -> PipelineConfig:
    from pipeline.config import PipelineConfig, load_config

    return config if isinstance(config, PipelineConfig) else load_config(config)


def check_jobs(jobs: Any) -> None:
    """Raise ValueError unless ``jobs`` is an integer >= 1 (``--jobs``)."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"--jobs must be an integer >= 1, got {jobs!r}")


def _process_locked(
    job: _DayJob,
    files: Sequence[Path],
    t_start: float,
    *,
    cfg: PipelineConfig | None = None,
    executor: Executor | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
    progress: bool = False,
) -> DayResult:
    """:func:`process_day` once the arguments are checked and the output folder is
    locked (by this call's caller: :func:`process_day`, or :func:`run_days` for a
    day that runs in a worker); ``cfg`` is ``job.config`` loaded (None: load it)."""
    day_dir, config = job.day, job.config
    out_dir = job.out if job.out is not None else Path("reports") / day_dir.name
    if job.use_cache:
        source_key, current = _current(day_dir, out_dir, config)
        if current is not None:
            log.info("%s: unchanged since the last run; outputs are current", day_dir.name)
            current.timings_s = {"total": time.perf_counter() - t_start}
            return current
    else:
        source_key = ""
    _warn_other_day(out_dir, day_dir.name)
    from pipeline.run.executors import long_lived_imports

    t_imports = time.perf_counter()
    with long_lived_imports():  # the stages: 2.5 s of imports, without collections
        from pipeline.run.day import process

        t_imports = time.perf_counter() - t_imports
        if cfg is None:
            cfg = _load(config)
    from threadpoolctl import threadpool_limits

    t_workers = time.perf_counter()
    try:
        # one BLAS/OpenMP thread here too, as in every worker (executors._worker_init):
        # the numbers then do not depend on --jobs or on the machine's core count, and
        # this process's serial stages do not oversubscribe the cores the workers use
        with threadpool_limits(limits=1), _executor(executor, jobs, scheduler, day_dir) as ex:
            t_workers = time.perf_counter() - t_workers
            run = process(day_dir, files, out_dir, cfg, source_key, ex, job.use_cache, progress)
    except OSError as exc:
        from pipeline.errors import OutputWriteFailed
        from pipeline.run.executors import WRITE_FAULT_ERRNOS

        if exc.errno not in WRITE_FAULT_ERRNOS:
            raise
        raise OutputWriteFailed(
            f"{day_dir.name}: cannot write {exc.filename or out_dir}: {exc.strerror}; the run "
            "stopped (the files written are whole; the manifest still names the last "
            "complete run's outputs)"
        ) from None
    res = DayResult.load(out_dir, from_cache=False)
    res.timings_s = {"imports": t_imports, "workers": t_workers, **run.timings_s}
    res.computed = run.computed
    res.timings_s["total"] = time.perf_counter() - t_start
    return res


# ------------------------------------------------------------------------- many days


def _day_worker(job: _DayJob) -> DayResult:
    """One whole day in a worker; :func:`run_days` holds its output folder's lock."""
    from pipeline.run.folders import day_files

    return _process_locked(job, day_files(job.day), time.perf_counter())


#: ``(day folder, result or None, error)``: what :func:`run_days` says of one day.
DayOutcome = tuple[Path, DayResult | None, str]


def run_days(
    pairs: Sequence[tuple[Path, Path | None]],
    *,
    config: PipelineConfig | str | Path | None,
    jobs: int,
    scheduler: str | None,
    use_cache: bool,
    progress: bool,
    wait_s: float = 0.0,
) -> list[DayOutcome]:
    """Process ``(day folder, output folder or None for reports/<day>)`` pairs: one
    day with its trials in parallel, several as whole days in parallel (the current
    ones answer at once). Checks every pair (and ``jobs``) before anything runs, then
    locks every output folder (:func:`pipeline.run.manifest.output_lock`, waiting up
    to ``wait_s`` for each) until all the days are done. Every path is made absolute
    first (:func:`pipeline.run.folders.absolute`): a worker may be elsewhere."""
    from pipeline.run.folders import absolute, check_out_dir, day_files

    if not scheduler:
        check_jobs(jobs)
    pairs = [(absolute(d), o) for d, o in pairs]
    outs = [absolute(o if o is not None else Path("reports") / d.name) for d, o in pairs]
    config = _absolute_config(config)
    seen: dict[Path, Path] = {}
    for (d, _), o in zip(pairs, outs, strict=True):
        day_files(d)
        check_out_dir(d, o)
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
            wait_s=wait_s,
        )
        return [(day0, res, "")]
    from pipeline.run.manifest import output_lock

    _load(config)  # a bad config is an error before any output folder is touched
    with ExitStack() as locks:
        for o in outs:
            locks.enter_context(output_lock(o, wait_s))
        jobs_ = [_DayJob(d, o, config, use_cache) for (d, _), o in zip(pairs, outs, strict=True)]
        return _run_several(jobs_, jobs=jobs, scheduler=scheduler, progress=progress)


def _run_several(
    djobs: Sequence[_DayJob], *, jobs: int, scheduler: str | None, progress: bool
) -> list[DayOutcome]:
    """Several days, their output folders locked: the current ones answer at once,
    the others run as whole days in the workers."""
    done: dict[int, DayOutcome] = {}
    todo: list[int] = []
    for i, job in enumerate(djobs):
        assert job.out is not None
        current = _current(job.day, job.out, job.config)[1] if job.use_cache else None
        if current is not None:
            done[i] = (job.day, current, "")
        else:
            todo.append(i)
    if todo:
        from pipeline.run.executors import make_executor
        from pipeline.run.jobs import STAGE_MODULES
        from pipeline.run.progress import progress_bar

        bar = progress_bar(progress, total=len(todo), desc="days")
        days = [djobs[i].day for i in todo]
        with make_executor(jobs, scheduler, preload=STAGE_MODULES, days=days) as ex:
            results = ex.map(_day_worker, [djobs[i] for i in todo], bar.update)
        bar.close()
        for i, day_out in zip(todo, results, strict=True):
            if not day_out.ok:
                log.error("%s: %s", djobs[i].day, day_out.error)
            done[i] = (djobs[i].day, day_out.value, day_out.error or "")
    return [done[i] for i in range(len(djobs))]


def process_days(
    days: Sequence[str | Path],
    out_root: str | Path | None = None,
    *,
    config: PipelineConfig | str | Path | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
    use_cache: bool = True,
    progress: bool = False,
    wait_s: float = 0.0,
) -> list[tuple[Path, DayResult | None, str]]:
    """Process several days (a campaign) into ``<out_root>/<day name>`` each (default
    ``reports/<day name>``).

    With one day its trials run in parallel; with several, whole days do (each day's
    stages then run serially in its worker). Returns ``(day, result or None, error)``
    per day, in order; a day that could not be processed at all has ``None`` and the
    error. Every output folder is locked until all the days are done (``wait_s``: see
    :func:`process_day`).

    Raises
    ------
    FileNotFoundError
        A day folder is missing or has no ``.mcap`` file.
    ValueError
        Two days would write to the same folder; an output folder inside a raw one;
        ``jobs`` < 1.
    pipeline.config.ConfigError
        An invalid config.
    pipeline.run.manifest.OutputLocked
        Another run is writing one of the output folders.
    """
    pairs = [
        (Path(d), Path(out_root) / Path(d).name if out_root is not None else None) for d in days
    ]
    return run_days(
        pairs,
        config=config,
        jobs=jobs,
        scheduler=scheduler,
        use_cache=use_cache,
        progress=progress,
        wait_s=wait_s,
    )
