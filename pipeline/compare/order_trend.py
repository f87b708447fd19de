"""The modified laws' reductions against their series order, read off Table 1.

The paper: "the higher the series order in the modified bang-bang control law, the
better the control performance", and "once the series order is higher than four, the
hydraulic actuator control system may become unstable". :func:`reduction_by_order`
sets the day's modified bang-bang trials of one excitation block (excitation and
scale) side by side by order, at the block's equal peak force: the top floor's and
floor 1's reductions, experiment and simulation, the peak control force of each, LQR's
the reference, and whether the trial's loop was found unstable from its data (Table 1
marks ``limit_cycle`` or ``unstable_loop``). Only blocks with two or more orders have
rows. docs/outputs.md ("Reduction against order") has the columns.
"""

from __future__ import annotations

import math

import pandas as pd

from pipeline.compare.peaks import FLAGS_COLUMN, any_marked, last_day_cached
from pipeline.compare.tables import table1
from pipeline.data import DayReportInput, FlagKind
from pipeline.formats.outputs import parse_cell_flags

__all__ = [
    "ORDER_TREND_COLUMNS",
    "UNSTABLE_KINDS",
    "day_order_trend",
    "reduction_by_order",
    "unstable_marked",
]

#: The columns of :func:`reduction_by_order`.
ORDER_TREND_COLUMNS: tuple[str, ...] = (
    "excitation",
    "excitation_scale",
    "source",
    "floor",
    "law",
    "order",
    "stem",
    "disp_reduction_pct",
    "acc_reduction_pct",
    "peak_control_force_kN",
    "lqr_disp_reduction_pct",
    "lqr_acc_reduction_pct",
    "lqr_peak_control_force_kN",
    "unstable",
    "flagged",
)
#: The flag kinds that say a trial's loop was unstable, from its data: the loop's own
#: oscillation in a quiet window, or an unstable identified small-signal loop.
UNSTABLE_KINDS: frozenset[str] = frozenset({str(FlagKind.LIMIT_CYCLE), str(FlagKind.UNSTABLE_LOOP)})


def unstable_marked(rows: pd.DataFrame) -> bool:
    """Whether any of Table 1's ``rows`` carries a mark of :data:`UNSTABLE_KINDS`."""
    return any(
        kind in UNSTABLE_KINDS
        for text in rows[FLAGS_COLUMN]
        for _col, kind in parse_cell_flags(text)
    )


def _value(rows: pd.DataFrame, column: str) -> float:
    values = pd.to_numeric(rows[column], errors="coerce").dropna()
    return float(values.iloc[0]) if not values.empty else math.nan


def _trial_row(
    key: tuple, floor: int, trial: pd.DataFrame, force_rows: pd.DataFrame, lqr: dict[str, float],
    unstable: bool,
) -> tuple:  # fmt: skip
    on_floor = trial[trial["floor"] == floor]
    order = trial["order"].iloc[0]
    return (
        *key,
        floor,
        str(trial["law"].iloc[0]),
        None if pd.isna(order) else int(order),
        str(trial["stem"].iloc[0]),
        _value(on_floor, "disp_reduction_pct"),
        _value(on_floor, "acc_reduction_pct"),
        _value(force_rows, "peak_control_force_kN"),
        lqr.get(f"disp{floor}", math.nan),
        lqr.get(f"acc{floor}", math.nan),
        lqr.get("force", math.nan),
        unstable,
        any_marked(on_floor) or any_marked(force_rows),
    )


def reduction_by_order(table1: pd.DataFrame) -> pd.DataFrame:
    """Reductions of the modified bang-bang trials against their order, per block, source
    and floor (the top floor and floor 1), from the day's
    :func:`pipeline.compare.table1`.

    Columns :data:`ORDER_TREND_COLUMNS`: a row per (block, source, floor, trial), the
    block's LQR trial first (``order`` None: the reference line), then the modified
    trials by order; ``peak_control_force_kN`` the trial's (control floor row),
    ``lqr_*`` the block's first LQR trial's (NaN without one); ``unstable`` whether any
    of the trial's cells (either source) is marked :data:`UNSTABLE_KINDS`, ``flagged`` whether the
    row's cells (its floor's reductions, its force) are marked at all. Only blocks with
    modified trials of two or more orders. A day's is :func:`day_order_trend`.
    """
    if table1.empty:
        return pd.DataFrame(columns=list(ORDER_TREND_COLUMNS))
    rows = []
    unstable = {str(stem) for stem, t in table1.groupby("stem") if unstable_marked(t)}
    top = int(table1["floor"].max())
    floors = sorted({top, 1}, reverse=True)
    keys = ["excitation", "excitation_scale", "source"]
    for key, block in table1.groupby(keys, sort=False, dropna=False):
        mbb = block[block["law"] == "modified_bang_bang"]
        if pd.to_numeric(mbb["order"], errors="coerce").dropna().nunique() < 2:
            continue
        force_floor = block[pd.to_numeric(block["peak_control_force_kN"], errors="coerce").notna()]
        lqr_stems = list(dict.fromkeys(block.loc[block["law"] == "lqr", "stem"]))
        lqr: dict[str, float] = {}
        if lqr_stems:
            first = block[block["stem"] == lqr_stems[0]]
            for floor in floors:
                lqr[f"disp{floor}"] = _value(first[first["floor"] == floor], "disp_reduction_pct")
                lqr[f"acc{floor}"] = _value(first[first["floor"] == floor], "acc_reduction_pct")
            lqr["force"] = _value(force_floor[force_floor["stem"] == lqr_stems[0]],
                                  "peak_control_force_kN")  # fmt: skip
        ordered = mbb.assign(_o=pd.to_numeric(mbb["order"], errors="coerce"))
        stems = lqr_stems[:1] + list(
            dict.fromkeys(ordered.sort_values("_o", kind="stable")["stem"])
        )
        for stem in stems:
            trial = block[block["stem"] == stem]
            force_rows = force_floor[force_floor["stem"] == stem]
            for floor in floors:
                rows.append(_trial_row(tuple(key), floor, trial, force_rows, lqr, stem in unstable))
    out = pd.DataFrame(rows, columns=list(ORDER_TREND_COLUMNS))
    out["order"] = out["order"].astype("Int64")
    return out


@last_day_cached
def day_order_trend(day: DayReportInput) -> pd.DataFrame:
    """:func:`reduction_by_order` of the day's Table 1, made once per day (the page,
    ``order_trend.csv`` and ``summary.json`` all ask:
    :func:`~pipeline.compare.peaks.last_day_cached`)."""
    return reduction_by_order(table1(day))
