"""The modified laws' margin over LQR, from a Table 1 with known numbers."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from pipeline.compare import ADVANTAGE_COLUMNS, modified_law_advantage
from tests.builders.table1_rows import table1_row


def _row(exc: str, law: str, order: float, floor: int, source: str, d: float, a: float, flags=""):
    return table1_row(exc, law, order, floor, source, d, a, flags)


def test_best_order_and_points_per_block_and_source() -> None:
    rows = [
        _row("EC", "none", math.nan, 2, "exp", math.nan, math.nan),
        _row("EC", "lqr", math.nan, 1, "exp", 90.0, 90.0),  # not the top floor: ignored
        _row("EC", "lqr", math.nan, 2, "exp", 20.0, 30.0),
        _row("EC", "modified_bang_bang", 1, 2, "exp", 24.0, 37.5),
        _row("EC", "modified_bang_bang", 3, 2, "exp", 26.5, 33.0),
        _row("EC", "lqr", math.nan, 2, "sim", 21.0, 31.0, flags="peak_abs_acc_g=clipped"),
        _row("EC", "modified_bang_bang", 2, 2, "sim", 20.0, 35.0),
        _row("XX", "modified_bang_bang", 2, 2, "exp", 10.0, 10.0),  # no LQR: no row
    ]
    m = modified_law_advantage(pd.DataFrame(rows))
    assert list(m.columns) == list(ADVANTAGE_COLUMNS)
    assert len(m) == 2
    exp, sim = m.iloc[0], m.iloc[1]
    assert (exp.source, exp.best_disp_order, exp.best_acc_order) == ("exp", 3, 1)
    assert exp.disp_margin_pts == pytest.approx(6.5)
    assert exp.acc_margin_pts == pytest.approx(7.5)
    assert not exp.flagged
    assert sim.disp_margin_pts == pytest.approx(-1.0)  # the modified law can lose
    assert sim.acc_margin_pts == pytest.approx(4.0)
    assert sim.flagged  # the LQR cell used is marked in Table 1


def test_no_modified_trial_gives_nan() -> None:
    m = modified_law_advantage(pd.DataFrame([_row("EC", "lqr", math.nan, 3, "exp", 20.0, 30.0)]))
    assert len(m) == 1 and math.isnan(m.iloc[0].disp_margin_pts)
    assert m.iloc[0].best_disp_order is None


def test_flags_read_back_from_csv_as_nan_are_clean() -> None:
    """table1.csv read with pandas gives an all-NaN float ``flags`` column on a clean day."""
    rows = [
        _row("EC", "lqr", math.nan, 3, "exp", 20.0, 30.0, flags=math.nan),
        _row("EC", "modified_bang_bang", 3, 3, "exp", 25.0, 33.0, flags=math.nan),
    ]
    m = modified_law_advantage(pd.DataFrame(rows))
    assert not m.iloc[0].flagged and m.iloc[0].disp_margin_pts == pytest.approx(5.0)
