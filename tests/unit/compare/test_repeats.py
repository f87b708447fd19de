"""Repeat groups in Table 1, the criteria and the margin over LQR (issue 22), on
synthetic days whose peaks are known exactly (tests/builders/results.py).

The El Centro block of the default day, with its uncontrolled trial run three times at
1, 1.1 and 0.9 times its amplitudes (mean: the single run's) and its LQR trial at 1,
5/6 and 7/6 times (top floor 1.2, 1.0, 1.4 cm: mean 1.2, s.d. 0.2; reductions against
the 2.0 cm mean baseline 40, 50, 30 %: mean 40, s.d. 10).
"""

from __future__ import annotations

import dataclasses
import math

import pandas as pd
import pytest

from pipeline.compare import (
    REPEAT_COLUMNS,
    CellMark,
    benchmark_criteria,
    modified_law_advantage,
    peaks_table,
    repeat_marks,
    table1,
    table1_groups,
    table1_marks,
)
from pipeline.compare.advantage_over_lqr import is_significant, margin_uncertainty
from pipeline.compare.peaks import reference_group, repeat_groups, repeat_key
from pipeline.report.latex import table1_tex
from pipeline.report.layout import table1_layout
from tests.builders.results import DEFAULT_SPECS, TrialSpec, make_day_input

NONE, LQR = DEFAULT_SPECS[1], DEFAULT_SPECS[2]


def _run(spec: TrialSpec, k: int, factor: float, group: str, **kw: object) -> TrialSpec:
    return dataclasses.replace(
        spec,
        stem=f"{spec.stem}_r{k}",
        trial_id=f"{spec.trial_id}r{k}",
        name=f"unrelated name {k}",  # names are never read
        disp_cm=tuple(x * factor for x in spec.disp_cm),
        acc_g=tuple(x * factor for x in spec.acc_g),
        repeat_of=group,
        repeat_index=k,
        **kw,  # type: ignore[arg-type]
    )


def _repeat_day():
    first_none = dataclasses.replace(NONE, repeat_of="none-g", repeat_index=1)
    first_lqr = dataclasses.replace(LQR, repeat_of="lqr-g", repeat_index=1)
    specs = [
        DEFAULT_SPECS[0],
        first_none,
        first_lqr,
        *DEFAULT_SPECS[3:],
        _run(NONE, 2, 1.1, "none-g"),
        _run(LQR, 2, 5 / 6, "lqr-g", flags=()),
        _run(NONE, 3, 0.9, "none-g"),
        _run(LQR, 3, 7 / 6, "lqr-g", flags=()),
    ]
    return make_day_input(specs).day


def _top(t1: pd.DataFrame, stem: str, source: str) -> pd.Series:
    rows = t1[(t1["stem"] == stem) & (t1["source"] == source)]
    return rows[rows["floor"] == rows["floor"].max()].iloc[0]


def test_table1_has_one_row_per_group_with_mean_and_sample_sd() -> None:
    day = _repeat_day()
    t1 = table1(day)
    assert list(t1.columns[-len(REPEAT_COLUMNS) :]) == list(REPEAT_COLUMNS)
    assert t1["stem"].nunique() == len(DEFAULT_SPECS) - 1  # 3 + 3 runs -> 2 rows' groups
    lqr = _top(t1, LQR.stem, "exp")
    assert lqr["n_runs"] == 3
    assert lqr["run_stems"] == f"{LQR.stem};{LQR.stem}_r2;{LQR.stem}_r3"
    assert lqr["peak_rel_disp_cm"] == pytest.approx(1.2, rel=1e-12)
    assert lqr["peak_rel_disp_cm_sd"] == pytest.approx(0.2, rel=1e-9)
    assert lqr["disp_reduction_pct"] == pytest.approx(40.0, rel=1e-12)
    assert lqr["disp_reduction_pct_sd"] == pytest.approx(10.0, rel=1e-9)
    # the simulation: 1.0 x the LQR sine, 1.1 x the uncontrolled one (baseline 2.2 cm)
    sim = _top(t1, LQR.stem, "sim")
    assert sim["disp_reduction_pct"] == pytest.approx(100 / 2.2, rel=1e-9)
    assert sim["disp_reduction_pct_sd"] == pytest.approx(0.2 / 2.2 * 100, rel=1e-9)
    none = _top(t1, NONE.stem, "exp")
    assert (none["n_runs"], none["peak_rel_disp_cm"]) == (3, pytest.approx(2.0, rel=1e-12))
    assert none["peak_rel_disp_cm_sd"] == pytest.approx(0.2, rel=1e-9)
    assert math.isnan(none["disp_reduction_pct"])
    mbb = _top(t1, DEFAULT_SPECS[3].stem, "exp")
    assert (mbb["n_runs"], mbb["run_stems"]) == (1, DEFAULT_SPECS[3].stem)
    assert math.isnan(mbb["peak_rel_disp_cm_sd"])
    # the per-trial columns keep their types: the order an integer with gaps (table1.csv
    # "3", not "3.0")
    assert str(t1["order"].dtype) == "Int64"
    assert t1.to_csv(index=False).count(",3.0,") == 0
    assert mbb["order"] == DEFAULT_SPECS[3].order


def test_every_run_keeps_its_row_against_the_mean_baseline() -> None:
    day = _repeat_day()
    peaks = peaks_table(day)
    r2 = _top(peaks, f"{LQR.stem}_r2", "exp")
    assert r2["disp_reduction_pct"] == pytest.approx(50.0, rel=1e-12)
    assert r2["reference_stem"] == f"{NONE.stem};{NONE.stem}_r2;{NONE.stem}_r3"
    # the modified law, run once, is against the same mean baseline: 1 - 1.0 / 2.0
    assert _top(peaks, DEFAULT_SPECS[3].stem, "exp")["disp_reduction_pct"] == pytest.approx(50.0)


def test_groups_follow_repeat_of_only() -> None:
    day = _repeat_day()
    assert [len(g) for g in table1_groups(day)] == [3, 3, *[1] * (len(DEFAULT_SPECS) - 3)]
    lqr = next(r for r in day.trials if r.outcome.stem == f"{LQR.stem}_r2")
    assert [r.outcome.stem for r in reference_group(day, lqr)] == [
        NONE.stem, f"{NONE.stem}_r2", f"{NONE.stem}_r3"
    ]  # fmt: skip
    # unmarked trials are groups of their own, even with the same law and parameters
    # (a trial copied with a fault is not averaged with its original)
    twin = dataclasses.replace(LQR, stem="twin", trial_id="T99")
    plain = make_day_input((*DEFAULT_SPECS, twin)).day
    eq = [r for r in plain.trials if r.meta is not None and r.meta.kind == "earthquake"]
    stems = [[r.outcome.stem for r in g] for g in repeat_groups(eq)]
    assert [LQR.stem] in stems and ["twin"] in stems
    by_stem = {r.outcome.stem: r for r in plain.trials}
    assert repeat_key(by_stem["twin"]) != repeat_key(by_stem[LQR.stem])


def test_a_group_s_marks_are_every_run_s() -> None:
    a = CellMark("peak_abs_acc_g", "clipped", "clipped /daq/floor3_acc", "s1")
    b = CellMark("peak_abs_acc_g", "clipped", "clipped /daq/floor3_acc", "s2")
    c = CellMark("peak_rel_disp_cm", "spike", "spike /daq/floor3_disp", "s2")
    marks = {("s1", 3, "exp"): (a,), ("s2", 3, "exp"): (b, c, b), ("s3", 3, "exp"): (a,)}
    merged = repeat_marks(marks, [("s1", "s2"), ("s3",)])
    # the flag both runs carry once (as the first run has it), the second run's own too
    assert merged[("s1", 3, "exp")] == (a, c)
    assert merged[("s3", 3, "exp")] == (a,)


def test_the_criteria_are_group_means_against_the_mean_baseline() -> None:
    """The LQR runs scale by 1, 5/6, 7/6 (mean 1) and the baseline's by 1, 1.1, 0.9
    (mean 1): each response criterion's mean is the one-run day's."""
    one = benchmark_criteria(make_day_input().day)
    rep = benchmark_criteria(_repeat_day())
    for source in ("exp", "sim"):
        a = one[(one["stem"] == LQR.stem) & (one["source"] == source)].iloc[0]
        b = rep[(rep["stem"] == LQR.stem) & (rep["source"] == source)].iloc[0]
        assert b["n_runs"] == 3 and a["n_runs"] == 1
        for j in ("J1", "J2", "J3", "J4", "J7", "J8"):
            assert b[j] == pytest.approx(a[j], rel=1e-9), (source, j)
        assert b["reference_trial_id"] == "T02;T02r2;T02r3"


def _adv_row(law: str, source: str, red: float, sd: float, n: int, half: float = math.nan):
    return {
        "excitation": "EC", "excitation_scale": 0.25, "law": law,
        "order": 3 if law == "modified_bang_bang" else pd.NA, "floor": 3, "source": source,
        "disp_reduction_pct": red, "acc_reduction_pct": red, "flags": "",
        "n_runs": n, "disp_reduction_pct_sd": sd, "acc_reduction_pct_sd": sd,
        "disp_reduction_pct_lo": red - half, "disp_reduction_pct_hi": red + half,
        "acc_reduction_pct_lo": red - half, "acc_reduction_pct_hi": red + half,
    }  # fmt: skip


def test_the_margin_s_uncertainty_and_significance() -> None:
    """exp: se = sqrt(4^2 / 3 + 3^2 / 3) = 2.887, margin 6 > 2 se: significant; sim: the
    model's sigmas 1 and 2 (half-widths 2 and 4 over 2) added, u = sqrt(25/3 + 5) =
    3.651, 6 < 2 u: not significant; one run: unknown, not significant."""
    t1 = pd.DataFrame(
        [
            _adv_row("lqr", "exp", 30.0, 3.0, 3),
            _adv_row("modified_bang_bang", "exp", 36.0, 4.0, 3),
            _adv_row("lqr", "sim", 30.0, 3.0, 3, half=2.0),
            _adv_row("modified_bang_bang", "sim", 36.0, 4.0, 3, half=4.0),
        ]
    )
    m = modified_law_advantage(t1)
    exp, sim = m.iloc[0], m.iloc[1]
    assert exp.disp_margin_pts == pytest.approx(6.0)
    assert exp.disp_margin_unc_pts == pytest.approx(math.sqrt(25 / 3), rel=1e-12)
    assert exp.disp_margin_significant and exp.acc_margin_significant
    assert sim.disp_margin_unc_pts == pytest.approx(math.sqrt(25 / 3 + 5), rel=1e-12)
    assert not sim.disp_margin_significant
    assert (exp.lqr_n_runs, exp.mbb_n_runs) == (3, 3)
    once = t1.copy()
    once["n_runs"] = 1
    lqr, mbb = once.iloc[0], once.iloc[1]
    assert math.isnan(margin_uncertainty(lqr, mbb, "disp_reduction_pct", "exp"))
    assert not modified_law_advantage(once).disp_margin_significant.any()
    assert not is_significant(6.0, math.nan) and is_significant(-6.0, 2.9)
    assert not is_significant(5.8, 2.9)


def test_the_layout_and_latex_show_the_spread_and_the_runs() -> None:
    day = _repeat_day()
    t1 = table1(day)
    blocks = table1_layout(t1, 1, repeat_marks(table1_marks(day), table1_groups(day)))
    el = next(b for b in blocks if b.excitation == LQR.excitation)
    lqr_top = next(r for r in el.rows if r.stem == LQR.stem and r.floor == 3)
    assert "(mean of 3 runs)" in next(r for r in el.rows if r.stem == LQR.stem).label
    cell = next(c for c in lqr_top.cells if (c.quantity, c.source) == ("peak_rel_disp_cm", "exp"))
    assert (cell.text, cell.spread) == ("1.200", "s = 0.200")
    red = next(c for c in lqr_top.cells if (c.quantity, c.source) == ("disp_reduction_pct", "exp"))
    assert (red.text, red.spread) == ("40.0", "s = 10.0")
    tex = table1_tex(blocks)
    assert r"1.200\,($s$\,0.200)" in tex and "sample standard deviation" in tex
    single = table1_layout(table1(make_day_input().day))
    assert not any(c.spread for b in single for r in b.rows for c in r.cells)
    assert "sample standard deviation" not in table1_tex(single)
