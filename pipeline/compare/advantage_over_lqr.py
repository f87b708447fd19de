"""The modified laws' advantage over LQR, read off Table 1 (not a stability margin).

The paper's claim is an advantage: at equal peak control force the modified bang-bang law
reduces the top-floor peaks by more than LQR. :func:`modified_law_advantage` gives it per
excitation block (excitation and scale) and source, in percentage points, from the
day's own Table 1, so the day's page can set it beside the paper's, with its
uncertainty (docs/outputs.md, "Repeats"):

* the standard error of the mean difference over the repeats,
  ``se = sqrt(s_m^2 / n_m + s_l^2 / n_l)`` (``s`` the sample standard deviations of the
  two groups' reductions, ``n`` their runs; Table 1's ``<value>_sd`` and ``n_runs``),
  known only where both laws have at least two runs;
* on ``sim`` rows also the model's: ``sigma_model = sqrt(sigma_m^2 + sigma_l^2)``, each
  ``sigma`` the half-width of the value's interval over
  :data:`~pipeline.compare.peaks.INTERVAL_SIGMAS` (conservative: the two laws'
  draws are of the same models, and their positive correlation is ignored);

``u = sqrt(se^2 + sigma_model^2)`` (``se`` alone on ``exp`` rows; NaN where ``se`` is
not known), and the margin is *significant* only where ``|margin| > 2 u``.
"""

from __future__ import annotations

import math

import pandas as pd

from pipeline.compare.peaks import INTERVAL_SIGMAS, any_marked

__all__ = [
    "ADVANTAGE_COLUMNS",
    "SIGNIFICANCE_FACTOR",
    "is_significant",
    "margin_uncertainty",
    "modified_law_advantage",
]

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
    "lqr_n_runs",
    "mbb_n_runs",
    "disp_margin_unc_pts",
    "disp_margin_significant",
    "acc_margin_unc_pts",
    "acc_margin_significant",
)
#: A margin is significant where it exceeds this many times its uncertainty.
SIGNIFICANCE_FACTOR = 2.0


def _value(row: pd.Series | None, column: str) -> float:
    """A number of a Table 1 row (NaN where the row or the column is missing)."""
    if row is None or column not in row.index:
        return math.nan
    v = pd.to_numeric(pd.Series([row[column]]), errors="coerce").iloc[0]
    return float(v) if pd.notna(v) else math.nan


def margin_uncertainty(lqr: pd.Series, mbb: pd.Series | None, column: str, source: str
                       ) -> float:  # fmt: skip
    """The uncertainty (points) of the margin of ``mbb``'s reduction ``column`` over
    ``lqr``'s, two Table 1 rows (module docstring); NaN where it is not known."""
    if mbb is None:
        return math.nan
    n_l, n_m = _value(lqr, "n_runs"), _value(mbb, "n_runs")
    s_l, s_m = _value(lqr, f"{column}_sd"), _value(mbb, f"{column}_sd")
    if not (n_l >= 2 and n_m >= 2 and math.isfinite(s_l) and math.isfinite(s_m)):
        return math.nan
    var = s_m**2 / n_m + s_l**2 / n_l
    if source == "sim":
        for row in (lqr, mbb):
            half = (_value(row, f"{column}_hi") - _value(row, f"{column}_lo")) / 2.0
            var += (half / INTERVAL_SIGMAS) ** 2 if math.isfinite(half) else math.nan
    return math.sqrt(var) if math.isfinite(var) else math.nan


def is_significant(margin: float, uncertainty: float) -> bool:
    """Whether a margin exceeds :data:`SIGNIFICANCE_FACTOR` times its uncertainty (False
    where either is not known)."""
    return bool(
        math.isfinite(margin)
        and math.isfinite(uncertainty)
        and abs(margin) > SIGNIFICANCE_FACTOR * uncertainty
    )


def _best(rows: pd.DataFrame, column: str) -> tuple[int | None, float, pd.Series | None]:
    values = pd.to_numeric(rows[column], errors="coerce")
    if not values.notna().any():
        return None, math.nan, None
    i = values.idxmax()
    order = rows.loc[i, "order"]
    return (None if pd.isna(order) else int(order)), float(values.loc[i]), rows.loc[i]


def modified_law_advantage(table1: pd.DataFrame) -> pd.DataFrame:
    """Best modified bang-bang reduction minus LQR's, top floor, per block and source, from
    the day's :func:`pipeline.compare.table1`.

    Columns :data:`ADVANTAGE_COLUMNS`: LQR's top-floor reductions, and for displacement and
    acceleration separately the order of the modified law with the largest reduction and
    its margin over LQR (points; NaN where the block has no LQR or no modified trial with
    a value). ``flagged`` is true when any cell used is marked in Table 1. Then the runs
    of the LQR and the best modified law's (displacement's) groups, and per margin its
    uncertainty (points, :func:`margin_uncertainty`) and whether it is significant
    (:func:`is_significant`). One row per (excitation, scale, source) that has an LQR
    trial, in Table 1's order; the values are the repeat groups' means.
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
        first = lqr.iloc[0]
        ld = _value(first, "disp_reduction_pct")
        la = _value(first, "acc_reduction_pct")
        od, bd, rd = _best(mbb, "disp_reduction_pct") if not mbb.empty else (None, math.nan, None)
        oa, ba, ra = _best(mbb, "acc_reduction_pct") if not mbb.empty else (None, math.nan, None)
        flagged = any_marked(pd.concat([lqr, mbb]))
        source = str(key[2])
        ud = margin_uncertainty(first, rd, "disp_reduction_pct", source)
        ua = margin_uncertainty(first, ra, "acc_reduction_pct", source)
        n_mbb = _value(rd, "n_runs") if rd is not None else math.nan
        rows.append((*key, ld, la, od, bd - ld, oa, ba - la, flagged, _value(first, "n_runs"),
                     n_mbb, ud, is_significant(bd - ld, ud), ua,
                     is_significant(ba - la, ua)))  # fmt: skip
    return pd.DataFrame(rows, columns=list(ADVANTAGE_COLUMNS))
