"""Shaking-table active-tendon control pipeline (Wu & Soong, modified bang-bang control).

Stages, in the order data flows: :mod:`pipeline.ingest`, :mod:`pipeline.reconstruct`,
:mod:`pipeline.identify`, :mod:`pipeline.resimulate`, :mod:`pipeline.compare`,
:mod:`pipeline.report`; run together, cached and in parallel, by :mod:`pipeline.run`
(:func:`process_day`, :func:`process_days`, :class:`DayResult`); physics in
:mod:`pipeline.physics`; the virtual lab in :mod:`pipeline.lab`; data objects in
:mod:`pipeline.data`.

``import pipeline`` is cheap: the run API (:mod:`pipeline.run.api`) is imported on
first use of one of its names, and the stages only when a day is processed. It makes
scipy's later import cheaper (:mod:`pipeline.scipy_docs`: scipy's functions keep their
docstrings without the array-API notes scipy would parse and write into each).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pipeline import scipy_docs
from pipeline.version import __version__

if TYPE_CHECKING:  # pragma: no cover
    from pipeline.run.api import DayResult, process_day, process_days

__all__ = ["DayResult", "__version__", "process_day", "process_days"]

_RUN_API = ("DayResult", "process_day", "process_days")

scipy_docs.install()


def __getattr__(name: str) -> Any:
    """``pipeline.process_day`` and the other run API names, imported on first use."""
    if name in _RUN_API:
        from pipeline.run import api

        value = getattr(api, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_RUN_API})
