"""The day page's section on what the gain-margin design costs in reduction
(:func:`pipeline.compare.margin_cost.margin_design_cost`): per modified-law repeat group
designed with a gain margin, alpha and ``u_max`` as designed and with Eq. 17's alpha
at the same simulated peak force, the simulated reductions (top floor and floor 1) of
both, their difference in points, and the identified loop's gain margin of each."""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from pipeline.compare.margin_cost import margin_design_cost
from pipeline.data import DayReportInput

__all__ = ["margin_cost_rows"]


def _num(x: object, fmt: str) -> str:
    v = float(x)  # type: ignore[arg-type]
    return format(v, fmt) if math.isfinite(v) else "–"


def _pair(a: object, b: object, fmt: str) -> str:
    """``"design / Eq. 17"``."""
    return f"{_num(a, fmt)} / {_num(b, fmt)}"


def margin_cost_rows(
    day: DayReportInput, table: pd.DataFrame | None = None
) -> list[dict[str, Any]]:
    """The section's rows formatted for the page, one per group and floor (the table of
    :func:`~pipeline.compare.margin_cost.margin_design_cost`): excitation, order, the
    designed-for margin, alpha, ``u_max`` (kN) and the identified gain margin as
    ``"design / Eq. 17"``, the floor's displacement and acceleration reductions the same
    way with their cost (points, Eq. 17's minus the design's), whether Eq. 17's loop is
    unstable (gain margin below 1) and why Eq. 17's design failed where it did (on the
    group's first row only)."""
    df = margin_design_cost(day) if table is None else table
    rows = []
    seen: set[str] = set()
    for r in df.to_dict("records"):
        first = str(r["stem"]) not in seen
        seen.add(str(r["stem"]))
        rows.append({
            "stem": str(r["stem"]), "excitation": str(r["excitation"]),
            "scale": f"{float(r['excitation_scale']):g}", "order": int(r["order"]),
            "runs": int(r["n_runs"]), "floor": int(r["floor"]),
            "target": _num(r["design_gain_margin"], "g"),
            "alpha": _pair(r["alpha_design"], r["alpha_eq17"], ".4g"),
            "u_max": _pair(r["u_max_design_kN"], r["u_max_eq17_kN"], ".3f"),
            "force": _pair(r["design_peak_force_kN"], r["eq17_peak_force_kN"], ".3f"),
            "gain_margin": _pair(r["gain_margin_design"], r["gain_margin_eq17"], ".2f"),
            "disp": _pair(r["disp_reduction_design_pct"], r["disp_reduction_eq17_pct"], ".1f"),
            "disp_cost": _num(r["disp_cost_pts"], "+.1f"),
            "acc": _pair(r["acc_reduction_design_pct"], r["acc_reduction_eq17_pct"], ".1f"),
            "acc_cost": _num(r["acc_cost_pts"], "+.1f"),
            "unstable": bool(r["eq17_unstable"]), "error": str(r["error"] or "") if first else "",
        })  # fmt: skip
    return rows
