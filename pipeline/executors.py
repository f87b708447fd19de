"""Where stage work runs: in this process, in local worker processes, or on Dask.

Every executor has one method, :meth:`Executor.map`, which runs a picklable
top-level function over items and returns one :class:`Outcome` per item, in order:
an exception in one item never stops the others.
"""

from __future__ import annotations

import logging
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Generic, Protocol, TypeVar

log = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

__all__ = ["Executor", "Outcome", "make_executor"]


@dataclass(frozen=True)
class Outcome(Generic[R]):
    """A result or the error that stopped it (``"TypeName: message"``)."""

    value: R | None = None
    error: str | None = None
    traceback: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def _call(fn: Callable[[Any], R], item: Any) -> Outcome[R]:
    try:
        return Outcome(value=fn(item))
    except Exception as exc:  # one bad item must not stop the others
        return Outcome(error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())


class Executor(Protocol):
    name: str

    def map(
        self,
        fn: Callable[[Any], R],
        items: Sequence[Any],
        progress: Callable[[int], None] | None = None,
    ) -> list[Outcome[R]]: ...


class SerialExecutor:
    name = "serial"

    def map(self, fn, items, progress=None):
        out = []
        for item in items:
            out.append(_call(fn, item))
            if progress:
                progress(1)
        return out


class ProcessExecutor:
    """Local worker processes (``--jobs N``)."""

    def __init__(self, pool: ProcessPoolExecutor, jobs: int) -> None:
        self.pool = pool
        self.name = f"processes:{jobs}"

    def map(self, fn, items, progress=None):
        futures = [self.pool.submit(_call, fn, item) for item in items]
        out = []
        for f in futures:
            out.append(f.result())
            if progress:
                progress(1)
        return out


class DaskExecutor:
    """A Dask distributed cluster (``--scheduler ADDRESS``)."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.name = f"dask:{client.scheduler.address}"

    def map(self, fn, items, progress=None):
        futures = [self.client.submit(_call, fn, item, pure=False) for item in items]
        out = []
        for f in futures:
            out.append(f.result())
            if progress:
                progress(1)
        return out


@contextmanager
def make_executor(jobs: int = 1, scheduler: str | None = None) -> Iterator[Executor]:
    """An executor for ``--jobs`` / ``--scheduler``; closed on exit."""
    if scheduler:
        from distributed import Client

        client = Client(scheduler, timeout="10s")
        try:
            yield DaskExecutor(client)
        finally:
            client.close()
        return
    if jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {jobs}")
    if jobs == 1:
        yield SerialExecutor()
        return
    import multiprocessing as mp

    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("fork")) as pool:
        yield ProcessExecutor(pool, jobs)


def chunks(items: Iterable[T], n: int) -> list[list[T]]:
    """Split ``items`` in ``n`` nearly equal consecutive parts."""
    seq = list(items)
    k, m = divmod(len(seq), n)
    return [seq[i * k + min(i, m) : (i + 1) * k + min(i + 1, m)] for i in range(n)]
