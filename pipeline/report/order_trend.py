"""The day page's section on the reduction against the modified law's order.

One table per excitation block with modified bang-bang trials of two or more orders
(:func:`pipeline.compare.reduction_by_order` of the day's Table 1): LQR's row first,
the reference line, then each order, with the top floor's and floor 1's reductions,
experiment / simulation, and the peak control force; an order whose loop was found
unstable from its data (Table 1 marks ``limit_cycle`` or ``unstable_loop``) says so.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import pandas as pd

from pipeline.compare import reduction_by_order

__all__ = ["order_trend_blocks"]


def _pair(rows: pd.DataFrame, column: str) -> str:
    """``"exp / sim"`` of one column (``-`` where a source has no value)."""
    out = []
    for source in ("exp", "sim"):
        v = pd.to_numeric(rows.loc[rows["source"] == source, column], errors="coerce").dropna()
        out.append(f"{float(v.iloc[0]):.1f}" if not v.empty and math.isfinite(v.iloc[0]) else "-")
    return " / ".join(out)


def _force_pair(rows: pd.DataFrame) -> str:
    out = []
    for source in ("exp", "sim"):
        v = pd.to_numeric(rows.loc[rows["source"] == source, "peak_control_force_kN"],
                          errors="coerce").dropna()  # fmt: skip
        out.append(f"{float(v.iloc[0]):.3f}" if not v.empty else "-")
    return " / ".join(out)


def order_trend_blocks(
    table1: pd.DataFrame,
    gain_margins: Mapping[str, str] | None = None,
    trend: pd.DataFrame | None = None,
) -> list[dict[str, object]]:
    """The section's tables, formatted for the page: per block its ``excitation``,
    ``scale``, the floors shown (top first) and ``rows`` (law label, per floor the
    displacement and acceleration reductions ``"exp / sim"``, the peak force, the
    trial's identified gain margin as loop health gives it, ``gain_margins`` by stem,
    and the status text). ``trend``: ``reduction_by_order(table1)`` if made already."""
    if trend is None:
        trend = reduction_by_order(table1)
    blocks: list[dict[str, object]] = []
    for (exc, scale), block in trend.groupby(["excitation", "excitation_scale"], sort=False):
        floors = list(dict.fromkeys(int(f) for f in block["floor"]))
        rows = []
        for stem, trial in block.groupby("stem", sort=False):
            order = trial["order"].iloc[0]
            law = "LQR (reference)" if pd.isna(order) else f"modified, order {int(order)}"
            cells = []
            for floor in floors:
                on = trial[trial["floor"] == floor]
                cells += [_pair(on, "disp_reduction_pct"), _pair(on, "acc_reduction_pct")]
            status = []
            if bool(trial["unstable"].any()):
                status.append("unstable (from the data)")
            elif bool(trial["flagged"].any()):
                status.append("flagged")
            rows.append({"stem": str(stem), "law": law, "cells": cells,
                         "force": _force_pair(trial[trial["floor"] == floors[0]]),
                         "gain_margin": (gain_margins or {}).get(str(stem), "-"),
                         "status": ", ".join(status),
                         "unstable": bool(trial["unstable"].any())})  # fmt: skip
        blocks.append({"excitation": str(exc), "scale": f"{float(scale):g}", "floors": floors,
                       "rows": rows})  # fmt: skip
    return blocks
