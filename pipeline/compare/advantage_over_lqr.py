"""The modified laws' advantage over LQR, read off Table 1 (not a stability margin).

The paper's claim is an advantage: at equal peak control force the modified bang-bang law
reduces the top-floor peaks by more than LQR. :func:`modified_law_advantage` gives it per
excitation block (excitation and scale) and source, in percentage points, from the
day's own Table 1, so the day's page can set it beside the paper's.
"""

from __future__ import annotations

import math

import pandas as pd

from pipeline.compare.peaks import any_marked

__all__ = ["ADVANTAGE_COLUMNS", "modified_law_advantage"]

#: The columns of :func:`modified_law_advantage`.
ADVANTAGE_COLUMNS: tuple[str, ...] = (
    "excitation",
    "excitation_scale",
    "source",
    "lqr_disp_reduction_pct",
    "lqr_acc_reduction_pct",
    "best_disp_order",
    "disp_margin_pts",
    "best_acc_order",
    "acc_margin_pts",
    "flagged",
)


def _best(rows: pd.DataFrame, column: str) -> tuple[int | None, float]:
    values = pd.to_numeric(rows[column], errors="coerce")
    if not values.notna().any():
        return None, math.nan
    i = values.idxmax()
    order = rows.loc[i, "order"]
    return (None if pd.isna(order) else int(order)), float(values.loc[i])


def modified_law_advantage(table1: pd.DataFrame) -> pd.DataFrame:
    """Best modified bang-bang reduction minus LQR's, top floor, per block and source, from
    the day's :func:`pipeline.compare.table1`.

    Columns :data:`ADVANTAGE_COLUMNS`: LQR's top-floor reductions, and for displacement and
    acceleration separately the order of the modified law with the largest reduction and
    its margin over LQR (points; NaN where the block has no LQR or no modified trial with
    a value). ``flagged`` is true when any cell used is marked in Table 1. One row per
    (excitation, scale, source) that has an LQR trial, in Table 1's order.
    """
    if table1.empty:
        return pd.DataFrame(columns=list(ADVANTAGE_COLUMNS))
    top = table1[table1["floor"] == table1["floor"].max()]
    rows = []
    keys = ["excitation", "excitation_scale", "source"]
    for key, block in top.groupby(keys, sort=False, dropna=False):
        lqr = block[block["law"] == "lqr"]
        mbb = block[block["law"] == "modified_bang_bang"]
        if lqr.empty:
            continue
        ld = float(pd.to_numeric(lqr["disp_reduction_pct"], errors="coerce").iloc[0])
        la = float(pd.to_numeric(lqr["acc_reduction_pct"], errors="coerce").iloc[0])
        od, bd = _best(mbb, "disp_reduction_pct") if not mbb.empty else (None, math.nan)
        oa, ba = _best(mbb, "acc_reduction_pct") if not mbb.empty else (None, math.nan)
        flagged = any_marked(pd.concat([lqr, mbb]))
        rows.append((*key, ld, la, od, bd - ld, oa, ba - la, flagged))
    return pd.DataFrame(rows, columns=list(ADVANTAGE_COLUMNS))
