"""Shaking-table active-tendon control pipeline (Wu & Soong, modified bang-bang control).

Stages, in the order data flows: :mod:`pipeline.ingest`, :mod:`pipeline.reconstruct`,
:mod:`pipeline.identify`, :mod:`pipeline.resimulate`, :mod:`pipeline.compare`,
:mod:`pipeline.report`; physics in :mod:`pipeline.physics`; the virtual lab in
:mod:`pipeline.lab`; data objects in :mod:`pipeline.data`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

if TYPE_CHECKING:  # pragma: no cover
    from pipeline.orchestrate import DayResult


def process_day(path: Any, **kwargs: Any) -> DayResult:
    """Process one lab day; see :func:`pipeline.orchestrate.process_day`."""
    from pipeline.orchestrate import process_day as _process_day

    return _process_day(path, **kwargs)


__all__ = ["__version__", "process_day"]
