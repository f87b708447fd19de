"""The modified laws' reductions against their order, read off a Table 1 built by hand."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from pipeline.compare import ORDER_TREND_COLUMNS, reduction_by_order
from pipeline.compare.order_trend import unstable_marked
from pipeline.report.order_trend import order_trend_blocks
from tests.builders.table1_rows import table1_row


def _rows(stem: str, law: str, order: float, source: str, d: tuple[float, float, float],
          a: tuple[float, float, float], force: float, flags: str = "",
          exc: str = "EC") -> list[dict]:  # fmt: skip
    """A trial's three floors; the force on floor 1 (the control floor) only."""
    return [
        table1_row(
            exc,
            law,
            order,
            floor,
            source,
            d[floor - 1],
            a[floor - 1],
            flags if floor == 3 else "",
            stem=stem,
            peak_control_force_kN=force if floor == 1 else math.nan,
        )
        for floor in (1, 2, 3)
    ]


NAN3 = (math.nan, math.nan, math.nan)


#: (stem, law, order, source, disp. reductions floors 1-3, acc. reductions, peak force kN,
#: flags on the top floor); the modified trials out of order: the trend sorts them
MBB = "modified_bang_bang"
UNSTABLE_MARKS = "peak_rel_disp_cm=unstable_loop;peak_abs_acc_g=limit_cycle"
TRIALS = [
    ("03-none", "none", math.nan, "exp", NAN3, NAN3, 0.2, ""),
    ("04-lqr", "lqr", math.nan, "exp", (43.0, 36.0, 35.5), (11.0, 20.0, 30.5), 0.85, ""),
    ("06-mbb2", MBB, 2, "exp", (46.4, 40.0, 39.4), (-2.3, 0.0, 30.9), 0.871, ""),
    (
        "05-mbb1",
        MBB,
        1,
        "exp",
        (45.7, 39.0, 38.7),
        (-4.7, 0.0, 32.1),
        0.870,
        "peak_abs_acc_g=clipped",
    ),
    ("07-mbb4", MBB, 4, "exp", (46.8, 40.0, 39.9), (-0.9, 0.0, 29.9), 0.872, UNSTABLE_MARKS),
    ("04-lqr", "lqr", math.nan, "sim", (43.2, 36.0, 35.4), (9.8, 20.0, 30.3), 0.84, ""),
    ("06-mbb2", MBB, 2, "sim", (46.0, 40.0, 39.0), (-2.5, 0.0, 30.5), 0.861, ""),
    ("05-mbb1", MBB, 1, "sim", (45.4, 39.0, 38.3), (-5.2, 0.0, 31.4), 0.861, ""),
    ("07-mbb4", MBB, 4, "sim", (46.4, 40.0, 39.5), (-1.3, 0.0, 29.2), 0.861, ""),
]


def _table1() -> pd.DataFrame:
    rows = [r for t in TRIALS for r in _rows(*t[:7], flags=t[7])]
    # a block with one order only: no rows
    rows += _rows("09-x-mbb3", MBB, 3, "exp", (1.0,) * 3, (1.0,) * 3, 1.0, exc="XX")
    return pd.DataFrame(rows)


def test_rows_by_block_source_floor_and_order_with_lqr_first() -> None:
    t = reduction_by_order(_table1())
    assert list(t.columns) == list(ORDER_TREND_COLUMNS)
    assert set(t["excitation"]) == {"EC"}  # XX has a single order
    exp_top = t[(t["source"] == "exp") & (t["floor"] == 3)]
    assert list(exp_top["stem"]) == ["04-lqr", "05-mbb1", "06-mbb2", "07-mbb4"]
    assert exp_top["order"].isna().iloc[0] and list(exp_top["order"].iloc[1:]) == [1, 2, 4]
    assert list(exp_top["disp_reduction_pct"]) == pytest.approx([35.5, 38.7, 39.4, 39.9])
    assert list(exp_top["acc_reduction_pct"]) == pytest.approx([30.5, 32.1, 30.9, 29.9])
    # each row's force is its trial's (the control floor's row), LQR's the reference
    assert list(exp_top["peak_control_force_kN"]) == pytest.approx([0.85, 0.87, 0.871, 0.872])
    assert set(exp_top["lqr_peak_control_force_kN"]) == {0.85}
    assert set(exp_top["lqr_disp_reduction_pct"]) == {35.5}
    sim_f1 = t[(t["source"] == "sim") & (t["floor"] == 1)]
    assert list(sim_f1["disp_reduction_pct"]) == pytest.approx([43.2, 45.4, 46.0, 46.4])
    assert set(sim_f1["lqr_acc_reduction_pct"]) == {9.8}
    assert len(t) == 2 * 2 * 4  # sources x floors (3 and 1) x trials


def test_unstable_from_the_marks_of_any_cell_of_the_trial() -> None:
    t = reduction_by_order(_table1())
    by_stem = t.groupby("stem")["unstable"].agg(set)
    assert by_stem["07-mbb4"] == {True}  # its exp cells are marked; every row of it says so
    assert by_stem["05-mbb1"] == {False} and by_stem["04-lqr"] == {False}
    flagged = t[(t["source"] == "exp") & (t["floor"] == 3)].set_index("stem")["flagged"]
    assert flagged["05-mbb1"] and not flagged["06-mbb2"]  # clipped: flagged, not unstable
    assert unstable_marked(pd.DataFrame({"flags": ["peak_rel_disp_cm=limit_cycle"]}))
    assert not unstable_marked(pd.DataFrame({"flags": [math.nan, "", "x=low_margin"]}))


def test_empty_and_page_blocks() -> None:
    assert list(reduction_by_order(pd.DataFrame()).columns) == list(ORDER_TREND_COLUMNS)
    blocks = order_trend_blocks(_table1(), {"07-mbb4": "0.93"})
    assert len(blocks) == 1 and blocks[0]["floors"] == [3, 1]
    rows = blocks[0]["rows"]
    assert isinstance(rows, list)
    assert [r["law"] for r in rows] == [
        "LQR (reference)",
        "modified, order 1",
        "modified, order 2",
        "modified, order 4",
    ]
    assert rows[1]["cells"][:2] == ["38.7 / 38.3", "32.1 / 31.4"]  # top floor, exp / sim
    assert rows[1]["force"] == "0.870 / 0.861"
    assert rows[3]["unstable"] and rows[3]["status"] == "unstable (from the data)"
    assert rows[3]["gain_margin"] == "0.93" and rows[1]["gain_margin"] == "-"
