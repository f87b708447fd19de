"""The sweep's page: ``sweep.html`` beside ``sweep.csv`` (:mod:`pipeline.sweep`).

One table of the design points (margins, the limit-cycle test, reductions, the margins
over LQR; rows below the minimum gain margin or that limit-cycle marked) and, per
excitation, a plot of the modified laws' reduction margin over LQR (displacement and
acceleration, percentage points) against their small-signal gain margin: the price of
a stable loop. Self-contained (inline CSS, the figure as a base64 PNG), every text cell
escaped (excitation names come from metadata), written atomically.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pipeline.io import atomic_write_text
from pipeline.physics.loop import below_margin
from pipeline.report.html import environment
from pipeline.report.plots import figure_png_b64
from pipeline.version import __version__

__all__ = ["SWEEP_PAGE", "TABLE_COLUMNS", "margin_plot_png", "write_sweep_page"]

#: The page's file name.
SWEEP_PAGE = "sweep.html"

#: The table's columns (those present), in order, with their decimals.
TABLE_COLUMNS: dict[str, int] = {
    "design_peak_force_kN": 3,
    "design_min_gain_margin": 2,
    "gain_margin": 2,
    "phase_margin_deg": 1,
    "crossover_hz": 2,
    "critical_hz": 2,
    "quiet_force_rms_N": 1,
    "quiet_force_rms_frac": 3,
    "peak_control_force_kN": 3,
    "disp_reduction_pct": 1,
    "acc_reduction_pct": 1,
    "disp_margin_over_lqr_pts": 1,
    "acc_margin_over_lqr_pts": 1,
}

_MARKERS = {1: "o", 2: "s", 3: "^", 4: "D"}


def margin_plot_png(df: pd.DataFrame, excitation: str, min_gain_margin: float) -> str | None:
    """Reduction margin over LQR against gain margin for the modified laws under one
    excitation (both peaks; one marker per order, hollow where the design
    limit-cycles); None without such rows."""
    need = {"law", "gain_margin", "disp_margin_over_lqr_pts", "acc_margin_over_lqr_pts"}
    if not need <= set(df.columns):
        return None
    rows = df[(df["excitation"] == excitation) & (df["law"] == "modified_bang_bang")]
    rows = rows[np.isfinite(rows["gain_margin"].astype(float))]
    if rows.empty:
        return None
    fig = Figure(figsize=(9.0, 3.6))
    axes = fig.subplots(1, 2, sharex=True)
    lc = rows["limit_cycle"].astype(bool) if "limit_cycle" in rows else pd.Series(False, rows.index)
    for ax, col, what in zip(axes, ("disp_margin_over_lqr_pts", "acc_margin_over_lqr_pts"),
                             ("displacement", "acceleration"), strict=True):  # fmt: skip
        for order, g in rows.groupby("order"):
            mk = _MARKERS.get(int(order), "x")
            cyc = lc.loc[g.index]
            ax.scatter(g["gain_margin"][~cyc], g[col][~cyc], marker=mk, label=f"order {int(order)}")
            if cyc.any():
                ax.scatter(
                    g["gain_margin"][cyc], g[col][cyc], marker=mk, facecolors="none",
                    edgecolors="tab:red", label=f"order {int(order)}, limit cycle",
                )  # fmt: skip
        ax.axhline(0.0, color="0.5", linewidth=0.8)
        if min_gain_margin > 0:
            ax.axvline(min_gain_margin, color="tab:red", linewidth=0.8, linestyle="--")
        ax.set_xlabel("small-signal gain margin")
        ax.set_ylabel(f"top-floor {what} reduction\nminus LQR's (points)")
        ax.grid(True, linewidth=0.3)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle("modified bang-bang over LQR at equal peak applied force", fontsize=9)
    fig.tight_layout()
    return figure_png_b64(fig)


def _cell(v: Any, decimals: int) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "inf" if isinstance(v, float) and math.isinf(v) else ""
    return f"{float(v):.{decimals}f}"


def _rows(df: pd.DataFrame, min_gain_margin: float) -> list[dict[str, Any]]:
    cols = [c for c in TABLE_COLUMNS if c in df.columns]
    out = []
    for _, r in df.iterrows():
        order = r.get("order")
        law = str(r.get("law", ""))
        if order is not None and not (isinstance(order, float) and math.isnan(order)):
            law += f" {int(order)}"
        gm = float(r.get("gain_margin", math.nan))
        out.append({
            "excitation": str(r.get("excitation", "")),
            "law": law,
            "cells": [_cell(r.get(c), TABLE_COLUMNS[c]) for c in cols],
            "low_margin": below_margin(gm, min_gain_margin),  # NaN: no margin computed
            "limit_cycle": bool(r.get("limit_cycle", False) is True),
            "error": "" if pd.isna(r.get("error", math.nan)) else str(r.get("error")),
        })  # fmt: skip
    return out


def write_sweep_page(
    df: pd.DataFrame, out_dir: str | Path, *, title: str, min_gain_margin: float,
    limit_cycle_fraction: float,
) -> Path:  # fmt: skip
    """Render ``sweep.html`` for the sweep table ``df`` into ``out_dir``."""
    env = environment()
    figures = []
    for exc in dict.fromkeys(df["excitation"].astype(str)):
        png = margin_plot_png(df, exc, min_gain_margin)
        if png is not None:
            figures.append({"excitation": exc, "png": png})
    html = env.get_template("sweep.html.jinja").render(
        version=__version__,
        title=title,
        columns=[c for c in TABLE_COLUMNS if c in df.columns],
        rows=_rows(df, min_gain_margin),
        figures=figures,
        min_gain_margin=min_gain_margin,
        limit_cycle_fraction=limit_cycle_fraction,
    )
    path = Path(out_dir) / SWEEP_PAGE
    atomic_write_text(path, html)
    return path
