"""Where stage work runs: in this process, in local worker processes, or on Dask.

Every executor has two methods. :meth:`Executor.map` runs a picklable top-level
function over items and returns one :class:`Outcome` per item, in order: an exception
in one item (or a worker that dies under it) never stops the others.
:meth:`Executor.start` submits the same work and returns a :class:`Pending` whose
:meth:`Pending.results` waits for it, so the caller can do other work meanwhile (the
serial executor runs the items when ``results`` is called).

Local processes are forked (POSIX): workers inherit the imported modules and the
logging set-up, and are started when the executor is made, before the main process
starts threads of its own (with ``later_modules``, forked again once this process has
imported those in a thread meanwhile, the thread and the first workers done). A local
worker exits by itself within :data:`PARENT_POLL_S` when the main process dies without
closing the pool (SIGKILL).
On Dask the workers must see the raw and output folders at the same absolute paths as
the client (a shared file system, mounted alike), and have the package installed: the
callers send absolute paths only (:func:`pipeline.run.folders.absolute`), and
:func:`make_executor` checks that every worker lists each day folder's ``.mcap`` files
as this process does before it hands the executor out (:meth:`DaskExecutor.check_days`).
"""

from __future__ import annotations

import errno
import logging
import multiprocessing as mp
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar

from pipeline.errors import UsageError
from pipeline.run.folders import day_files

log = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

__all__ = [
    "WRITE_FAULT_ERRNOS",
    "DaskExecutor",
    "Executor",
    "Outcome",
    "Pending",
    "ProcessExecutor",
    "SerialExecutor",
    "day_listing",
    "listing_mismatch",
    "long_lived_imports",
    "make_executor",
    "preload_for_workers",
    "raise_write_fault",
]

#: The errors of the machine, not of a trial: the disk is full (or over quota), the file
#: system read-only. An item that stops on one of these stops the day (one message, the
#: day's exit code 3), instead of being blamed on its trial.
WRITE_FAULT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS})

Progress = Callable[[int], None] | None


@dataclass(frozen=True)
class Outcome(Generic[R]):
    """A result or the error that stopped it (``"TypeName: message"``)."""

    value: R | None = None
    error: str | None = None
    traceback: str | None = None
    #: The ``OSError`` behind ``error`` (its errno and file name), if it was one.
    os_error: tuple[int, str] | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def raise_write_fault(outcome: Outcome[Any]) -> None:
    """Raise the item's ``OSError`` again when it is one of :data:`WRITE_FAULT_ERRNOS`."""
    if outcome.os_error is not None and outcome.os_error[0] in WRITE_FAULT_ERRNOS:
        code, filename = outcome.os_error
        raise OSError(code, os.strerror(code), filename or None)


def _call(fn: Callable[[Any], R], item: Any) -> Outcome[R]:
    try:
        return Outcome(value=fn(item))
    except Exception as exc:  # one bad item must not stop the others
        os_error = (
            (int(exc.errno), str(exc.filename or ""))
            if isinstance(exc, OSError) and exc.errno is not None
            else None
        )
        error = f"{type(exc).__name__}: {exc}"
        return Outcome(error=error, traceback=traceback.format_exc(), os_error=os_error)


def _lost(exc: BaseException) -> Outcome[Any]:
    """The outcome of an item whose worker failed under it (killed, out of memory)."""
    return Outcome(error=f"worker failed: {type(exc).__name__}: {exc}")


class Pending(Protocol):
    """Work started by :meth:`Executor.start`; ``results`` waits for its outcomes."""

    def results(self, progress: Progress = None) -> list[Outcome[Any]]: ...


class Executor(Protocol):
    """Runs a function over items (serial, local processes or Dask): one
    :class:`Outcome` per item, in order."""

    name: str

    def map(
        self, fn: Callable[[Any], R], items: Sequence[Any], progress: Progress = None
    ) -> list[Outcome[R]]: ...

    def start(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Pending: ...


@dataclass
class _Deferred:
    fn: Callable[[Any], Any]
    items: Sequence[Any]

    def results(self, progress: Progress = None) -> list[Outcome[Any]]:
        out = []
        for item in self.items:
            out.append(_call(self.fn, item))
            if progress:
                progress(1)
        return out


class _MapByStart:
    """:meth:`Executor.map` as :meth:`Executor.start`, then waiting for the results."""

    def start(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Pending:
        raise NotImplementedError

    def map(
        self, fn: Callable[[Any], R], items: Sequence[Any], progress: Progress = None
    ) -> list[Outcome[R]]:
        return self.start(fn, items).results(progress)


class SerialExecutor(_MapByStart):
    """Everything in this process, in order."""

    name = "serial"

    def start(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Pending:
        return _Deferred(fn, list(items))


def _gather(futures: list[Any], progress: Progress, result: Callable[[Any], Any]) -> list[Any]:
    """Results of ``futures`` in order; progress as each completes."""
    out: list[Any] = [None] * len(futures)
    index = {id(f): i for i, f in enumerate(futures)}
    remaining = set(futures)
    while remaining:
        done, remaining = wait(remaining, return_when=FIRST_COMPLETED)
        for f in done:
            out[index[id(f)]] = result(f)
            if progress:
                progress(1)
    return out


@dataclass
class _PoolPending:
    futures: list[Future[Any]]

    def results(self, progress: Progress = None) -> list[Outcome[Any]]:
        def one(f: Future[Any]) -> Outcome[Any]:
            try:
                return f.result()
            except Exception as exc:  # BrokenProcessPool: a worker died
                return _lost(exc)

        return _gather(self.futures, progress, one)


def _noop(_: Any) -> None:
    return None


#: The exit status of a worker that found itself orphaned (nobody reads it).
EXIT_ORPHANED = 1

#: How often a local worker checks that the process that started it is still alive, s.
PARENT_POLL_S = 0.5


def _exit_when_orphaned(parent_pid: int) -> None:
    """Exit this worker as soon as ``parent_pid`` is no longer its parent.

    A pool's workers block on its call queue, whose write end they inherited too, so
    when the main process dies without closing the pool (SIGKILL, the OOM killer) they
    would wait forever, holding their memory. An orphan is re-parented (to init or a
    subreaper), which ``os.getppid`` shows.
    """
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent_pid:
            os._exit(EXIT_ORPHANED)


def _worker_init(parent_pid: int) -> None:
    """Worker initializer: one BLAS/OpenMP thread per worker process, SIGTERM's default
    action, and exit when orphaned (:func:`_exit_when_orphaned`).

    The workers already use every core between them; a multi-threaded BLAS in each
    would oversubscribe the machine and slow all of them down.
    """
    import signal

    from threadpoolctl import threadpool_limits

    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the command's handler (pipeline.cli)
    threadpool_limits(limits=1)
    threading.Thread(
        target=_exit_when_orphaned, args=(parent_pid,), name="parent-watch", daemon=True
    ).start()


class ProcessExecutor(_MapByStart):
    """Local worker processes (``--jobs N``).

    Made with ``later`` (:class:`_LaterImports`, under way in this process), the first
    workers are forked before those imports; the first :meth:`start` after the first
    workers have finished all their work waits for the imports, closes those workers and
    forks new ones, which start with the modules loaded (:func:`make_executor`)."""

    def __init__(
        self,
        pool: ProcessPoolExecutor,
        jobs: int,
        fork: Callable[[], ProcessPoolExecutor] | None = None,
        later: _LaterImports | None = None,
    ) -> None:
        self.pool = pool
        self.jobs = jobs
        self.name = f"processes:{jobs}"
        self._fork = fork
        self._later = later
        self._submitted: list[Future[Any]] = []  # the first workers' work
        self._any_work = False  # work submitted to the first workers

    def _pool_for_next_work(self) -> ProcessPoolExecutor:
        """The pool to submit to: a fresh one once the later imports are wanted and the
        first workers are idle (forked with no other thread of this process alive)."""
        if self._later is None or self._fork is None:
            return self.pool
        self._submitted = [f for f in self._submitted if not f.done()]
        if self._submitted or not self._any_work:  # the first work, or it is running
            return self.pool
        t0 = time.perf_counter()
        self._later.wait()
        t1 = time.perf_counter()
        self._later = None
        self.pool.shutdown(wait=True)
        self.pool = self._fork()
        log.debug(
            "workers forked again with the later imports (waited %.3f s for them, %.3f s "
            "to close and fork)",
            t1 - t0,
            time.perf_counter() - t1,
        )
        return self.pool

    def start(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Pending:
        pool = self._pool_for_next_work()
        futures = []
        for item in items:
            try:
                futures.append(pool.submit(_call, fn, item))
            except Exception as exc:  # the pool broke earlier
                f: Future[Any] = Future()
                f.set_result(_lost(exc))
                futures.append(f)
        if self._later is not None:
            self._submitted.extend(futures)
            self._any_work = self._any_work or bool(futures)
        return _PoolPending(futures)

    def close(self) -> None:
        """Wait for the later imports (if any), then shut the workers down."""
        if self._later is not None:
            self._later.wait()
            self._later = None
        self.pool.shutdown(wait=True)

    def terminate(self) -> None:
        """Stop the workers at once (Ctrl-C, SIGTERM)."""
        for proc in list(getattr(self.pool, "_processes", {}).values()):
            proc.terminate()


@dataclass
class _DaskPending:
    futures: list[Any]

    def results(self, progress: Progress = None) -> list[Outcome[Any]]:
        from distributed import wait as dask_wait

        out: list[Outcome[Any]] = [_lost(RuntimeError("not run"))] * len(self.futures)
        index = {f.key: i for i, f in enumerate(self.futures)}
        remaining = list(self.futures)
        while remaining:
            done, not_done = dask_wait(remaining, return_when="FIRST_COMPLETED")
            for f in done:
                try:
                    out[index[f.key]] = f.result()
                except Exception as exc:  # KilledWorker, a lost connection
                    out[index[f.key]] = _lost(exc)
                if progress:
                    progress(1)
            remaining = list(not_done)
        return out


#: How long a cluster has for a first worker to join, and its workers to answer the
#: folder check (:meth:`DaskExecutor.check_days`), s.
WORKER_CHECK_TIMEOUT_S = 10.0

#: What a cluster's workers need of the folders (the folder check's messages say it).
SAME_FOLDERS = "the workers must mount the same folders at the same paths"


def day_listing(folder: str | Path) -> list[str] | None:
    """The names of the day folder's ``.mcap`` files as this process sees them
    (:func:`pipeline.run.folders.day_files`); None when it cannot list them."""
    try:
        return [p.name for p in day_files(Path(folder))]
    except OSError:  # no such folder (as this process sees it), no .mcap file, no access
        return None


def _day_listings(folders: Sequence[str]) -> dict[str, list[str] | None]:
    """The folder check's task, on a worker: :func:`day_listing` of each folder."""
    return {f: day_listing(f) for f in folders}


def listing_mismatch(
    worker: str,
    here: dict[str, list[str]],
    seen: dict[str, list[str] | None] | BaseException,
) -> str | None:
    """Why ``worker`` cannot work on the day folders ``here`` (folder -> its ``.mcap``
    names, as this process lists them), given what it listed (``seen``, or the error
    its check task raised); None when it sees the same files."""
    if isinstance(seen, BaseException):  # the task lists folders: its environment failed
        first_line = next(iter(str(seen).splitlines()), "")
        return (
            f"worker {worker} failed the folder check: {type(seen).__name__}: {first_line} "
            "(the scheduler and the workers must have this version of the package installed)"
        )
    for folder, names in here.items():
        theirs = seen.get(folder)
        if theirs is None:
            return f"worker {worker} cannot see {folder} ({SAME_FOLDERS})"
        missing, extra = sorted(set(names) - set(theirs)), sorted(set(theirs) - set(names))
        if missing or extra:
            first = f"no {missing[0]}" if missing else f"an extra {extra[0]}"
            return (
                f"worker {worker} sees other files in {folder} ({len(theirs)} .mcap files, "
                f"{first}; here {len(names)}) ({SAME_FOLDERS})"
            )
    return None


class DaskExecutor(_MapByStart):
    """A Dask distributed cluster (``--scheduler ADDRESS``)."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.name = f"dask:{client.scheduler.address}"

    def check_days(self, days: Sequence[Path]) -> None:
        """Raise :class:`~pipeline.errors.UsageError` unless every worker lists each
        day folder's ``.mcap`` files as this process does: one small task per worker,
        answered within :data:`WORKER_CHECK_TIMEOUT_S` (a worker that joins later is
        not checked). The message names the worker and the folder."""
        from distributed import wait as dask_wait

        address = self.client.scheduler.address
        here = {str(d): [p.name for p in day_files(d)] for d in days}
        try:
            self.client.wait_for_workers(1, timeout=WORKER_CHECK_TIMEOUT_S)
        except TimeoutError:
            raise UsageError(
                f"--scheduler {address}: no worker joined within {WORKER_CHECK_TIMEOUT_S:g} s"
            ) from None
        tasks = {
            w: self.client.submit(
                _day_listings, list(here), workers=[w], allow_other_workers=False, pure=False
            )
            for w in sorted(self.client.ncores())
        }
        with suppress(TimeoutError):  # the workers that did not answer are named below
            dask_wait(list(tasks.values()), timeout=WORKER_CHECK_TIMEOUT_S)
        for w, f in tasks.items():
            if not f.done():
                why: str | None = (
                    f"worker {w} did not answer the folder check within "
                    f"{WORKER_CHECK_TIMEOUT_S:g} s (busy or unreachable)"
                )
            else:
                why = listing_mismatch(w, here, f.exception() or f.result())
            if why:
                self.client.cancel(list(tasks.values()))
                raise UsageError(why)

    def start(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Pending:
        if not items:
            return _DaskPending([])
        # items (trials with their signals: megabytes) go to the workers directly,
        # not inside the task graph
        data = self.client.scatter(list(items), hash=False)
        return _DaskPending([self.client.submit(_call, fn, d, pure=False) for d in data])


#: What every local worker needs whatever it runs (its initializer's threadpoolctl).
WORKER_MODULES = ("threadpoolctl",)


@contextmanager
def long_lived_imports() -> Iterator[None]:
    """Import modules in the block without the cyclic garbage collector, then keep it
    off what they made.

    What imports make lives as long as the process (modules, classes, functions), yet
    every collection on the way walks it again: a day's stage modules cost 0.3 s of
    collections on top of 2.5 s of imports. The collector is off in the block; if the
    block imported anything, the objects alive at its end are then frozen
    (:func:`gc.freeze`: no later full collection of this process, or of a worker
    forked from it, walks them again, and the workers' copies of their pages stay
    shared). A block that imports nothing (the modules are loaded already) freezes
    nothing."""
    import gc

    enabled = gc.isenabled()
    loaded = len(sys.modules)
    gc.disable()
    try:
        yield
    finally:
        if len(sys.modules) > loaded:
            gc.freeze()
        if enabled:
            gc.enable()


def preload_for_workers(modules: Sequence[str]) -> None:
    """Make ready in this process, before local workers are forked, what they would
    otherwise each make ready on their own (:func:`long_lived_imports`): the
    ``modules`` and :data:`WORKER_MODULES` imported, and, when numba is loaded, its
    CPU target initialised (its typing and target contexts import some 70 modules of
    registrations on a process's first compiled call, about 0.2 s: done here once,
    not again in every worker)."""
    import importlib

    with long_lived_imports():
        for name in (*modules, *WORKER_MODULES):
            importlib.import_module(name)
        if "numba" in sys.modules:
            from numba.core.registry import cpu_target

            cpu_target.typing_context.refresh()
            cpu_target.target_context.refresh()


class _LaterImports:
    """Modules imported in a background thread of this process (:func:`long_lived_imports`),
    started at once; :meth:`wait` joins it.

    An import that fails here is left to fail again, with its own traceback, where the
    code that needs the module imports it (a failed import leaves no module behind)."""

    def __init__(self, modules: Sequence[str]) -> None:
        self.modules = tuple(modules)
        self._thread = threading.Thread(target=self._run, name="later-imports", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import importlib

        with long_lived_imports():
            for name in self.modules:
                try:
                    importlib.import_module(name)
                except Exception as exc:  # the module's user imports it again, and fails
                    log.debug("importing %s in the background failed: %s", name, exc)

    def wait(self) -> None:
        """Wait until the imports are done."""
        self._thread.join()


@contextmanager
def make_executor(
    jobs: int = 1,
    scheduler: str | None = None,
    preload: Sequence[str] = (),
    days: Sequence[Path] = (),
    later_modules: Sequence[str] = (),
) -> Iterator[Executor]:
    """An executor for ``--jobs`` / ``--scheduler``; closed on exit.

    ``preload``: modules imported in this process before local workers are forked,
    so every worker starts with them (instead of importing them on first use;
    :func:`preload_for_workers`).
    ``later_modules``: modules the work needs after its first part, imported in this
    process by a background thread (:class:`_LaterImports`) while the local workers,
    forked with ``preload`` alone, run that first part; the first submission after they
    have finished it waits for the imports and forks new workers with them (the first
    ones closed). Both cores are then busy while this process imports the rest, and
    every module is still imported once. Ignored serially and on a cluster.
    ``days``: the (absolute) day folders the work reads; on a cluster, every worker
    must list their ``.mcap`` files as this process does before any work is sent
    (:meth:`DaskExecutor.check_days`). Local workers share this process's view.

    Raises
    ------
    ValueError
        ``jobs`` < 1, or the scheduler cannot be reached (the message names it).
    pipeline.errors.UsageError
        A worker does not see a day folder's files, or no worker answers.
    """
    if scheduler:
        from distributed import Client

        try:
            client = Client(scheduler, timeout="10s")
        except OSError as exc:
            raise ValueError(f"--scheduler {scheduler}: cannot connect: {exc}") from exc
        try:
            ex = DaskExecutor(client)
            if days:
                ex.check_days(days)
            yield ex
        finally:
            client.close()
        return
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"--jobs must be an integer >= 1, got {jobs!r}")
    if jobs == 1:
        yield SerialExecutor()
        return
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    if ctx is not None:
        preload_for_workers(preload)

    def fork() -> ProcessPoolExecutor:
        pool = ProcessPoolExecutor(
            max_workers=jobs, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(),)
        )
        # start every worker now (a fork context forks them all at the first submission),
        # while this process has no threads of its own; not waited for: this process
        # goes on while the workers run their initializer
        for _ in range(jobs):
            pool.submit(_noop, None)
        return pool

    pool = fork()
    later = _LaterImports(later_modules) if ctx is not None and later_modules else None
    local = ProcessExecutor(pool, jobs, fork if later is not None else None, later)
    try:
        yield local
    except KeyboardInterrupt:  # SIGTERM too: the workers stop as after Ctrl-C
        local.terminate()
        raise
    finally:
        local.close()


def chunks(items: Iterable[T], n: int) -> list[list[T]]:
    """Split ``items`` in ``n`` nearly equal consecutive parts."""
    seq = list(items)
    k, m = divmod(len(seq), n)
    return [seq[i * k + min(i, m) : (i + 1) * k + min(i + 1, m)] for i in range(n)]
