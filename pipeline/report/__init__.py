"""Report stage: the day's HTML report, Table 1 as CSV and LaTeX, Rerun recordings.

* :func:`write_day_report` (:mod:`pipeline.report.html`): ``index.html``,
  ``table1.csv``, ``table1.tex``, ``trials/<stem>.html``;
* :func:`write_trial_rrd`, :func:`write_day_rrd` (:mod:`pipeline.report.rerun_export`):
  ``trials/<stem>.rrd`` and a whole-day recording.

Submodules are imported on first use, so importing one part does not load the others
(matplotlib, rerun).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from pipeline.report.html import write_day_report
    from pipeline.report.rerun_export import write_day_rrd, write_trial_rrd

_LAZY = {
    "write_day_report": "pipeline.report.html",
    "write_trial_rrd": "pipeline.report.rerun_export",
    "write_day_rrd": "pipeline.report.rerun_export",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'pipeline.report' has no attribute {name!r}")


__all__ = ["write_day_report", "write_day_rrd", "write_trial_rrd"]
