"""The sweep's page: ``sweep.html`` beside ``sweep.csv`` (:mod:`pipeline.sweep`).

One table of the design points (margins, the limit-cycle test, reductions, the margins
over LQR; rows below the minimum gain margin or that limit-cycle marked) and, per
excitation, a plot of the modified laws' reduction margin over LQR (displacement and
acceleration, percentage points) against their small-signal gain margin: the price of
a stable loop. Self-contained (inline CSS, interactive plots with the plotting scripts
in the sweep folder's ``assets/``), every text cell escaped (excitation names come
from metadata), written atomically.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.io import atomic_write_text
from pipeline.physics.loop import below_margin
from pipeline.report import interactive as iplot
from pipeline.report.html import environment
from pipeline.version import __version__

__all__ = ["SWEEP_PAGE", "TABLE_COLUMNS", "margin_figure", "write_sweep_page"]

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

_SYMBOLS = {1: "circle", 2: "square", 3: "triangle-up", 4: "diamond"}


def margin_figure(df: pd.DataFrame, excitation: str, min_gain_margin: float) -> dict | None:
    """Reduction margin over LQR against gain margin for the modified laws under one
    excitation, as an interactive plot (:mod:`pipeline.report.interactive`): both
    peaks side by side, one marker per order, hollow red where the design
    limit-cycles; None without such rows."""
    need = {"law", "gain_margin", "disp_margin_over_lqr_pts", "acc_margin_over_lqr_pts"}
    if not need <= set(df.columns):
        return None
    rows = df[(df["excitation"] == excitation) & (df["law"] == "modified_bang_bang")]
    rows = rows[np.isfinite(rows["gain_margin"].astype(float))]
    if rows.empty:
        return None
    lc = rows["limit_cycle"].astype(bool) if "limit_cycle" in rows else pd.Series(False, rows.index)
    gm = rows["gain_margin"].astype(float)
    x_lo, x_hi = float(min(gm.min(), min_gain_margin)), float(gm.max())
    data: list[dict] = []
    layout: dict = {
        "hovermode": "closest",
        "title": {
            "text": "modified bang-bang over LQR at equal peak applied force",
            "font": {"size": 11},
        },
    }
    for k, (col, what) in enumerate(
        (("disp_margin_over_lqr_pts", "displacement"), ("acc_margin_over_lqr_pts", "acceleration"))
    ):
        sx = "" if k == 0 else "2"
        layout[f"xaxis{sx}"] = iplot.axis_layout(
            "small-signal gain margin",
            anchor=f"y{sx}",
            domain=[0.0, 0.46] if k == 0 else [0.54, 1.0],
        )
        layout[f"yaxis{sx}"] = iplot.axis_layout(
            f"top-floor {what} reduction minus LQR's (points)", anchor=f"x{sx}"
        )
        for order, g in rows.groupby("order"):
            cyc = lc.loc[g.index]
            for sel, suffix, marker in (
                (~cyc, "", {}),
                (
                    cyc,
                    ", limit cycle",
                    {"color": "rgba(0,0,0,0)", "line": {"color": "#d62728", "width": 1.5}},
                ),
            ):
                if not sel.any():
                    continue
                name = f"order {int(order)}{suffix}"
                data.append(
                    {
                        "type": "scatter",
                        "mode": "markers",
                        "name": name,
                        "legendgroup": name,
                        "showlegend": k == 0,
                        "x": iplot.f4(g["gain_margin"][sel]),
                        "y": iplot.f4(g[col][sel]),
                        "xaxis": f"x{sx}",
                        "yaxis": f"y{sx}",
                        "marker": {"symbol": _SYMBOLS.get(int(order), "x"), "size": 8, **marker},
                    }
                )
        data.append(
            iplot.line_trace(
                [x_lo, x_hi],
                [0.0, 0.0],
                "0: as LQR",
                "#808080",
                xaxis=f"x{sx}",
                yaxis=f"y{sx}",
                showlegend=False,
            )
        )
        if min_gain_margin > 0:
            span = [float(rows[col].min()), float(rows[col].max())]
            data.append(
                iplot.line_trace(
                    [min_gain_margin] * 2,
                    span,
                    "minimum gain margin",
                    "#d62728",
                    line={"dash": "dash"},
                    xaxis=f"x{sx}",
                    yaxis=f"y{sx}",
                    legendgroup="min",
                    showlegend=k == 0,
                )
            )
    return iplot.figure_spec(data, layout, 380)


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
    """Render ``sweep.html`` for the sweep table ``df`` into ``out_dir`` (and the
    plotting scripts into ``out_dir/assets/``)."""
    env = environment()
    figures = []
    for k, exc in enumerate(dict.fromkeys(df["excitation"].astype(str))):
        spec = margin_figure(df, exc, min_gain_margin)
        if spec is not None:
            figures.append(
                {"excitation": exc, "plot": iplot.plot_block(spec, f"plot-sweep-{k + 1}", "value")}
            )
    iplot.write_assets(Path(out_dir))
    html = env.get_template("sweep.html.jinja").render(
        version=__version__,
        title=title,
        columns=[c for c in TABLE_COLUMNS if c in df.columns],
        rows=_rows(df, min_gain_margin),
        figures=figures,
        min_gain_margin=min_gain_margin,
        limit_cycle_fraction=limit_cycle_fraction,
        scripts=iplot.script_tags(),
    )
    path = Path(out_dir) / SWEEP_PAGE
    atomic_write_text(path, html)
    return path
