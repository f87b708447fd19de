"""The cost of the gain-margin design (pipeline.compare.margin_cost): a synthetic day whose
modified law is designed, on its own identified loop, for a known gain margin (the
margin alpha of Eq. 17's small-signal gain, in closed form), against an independent
Eq. 17 design (design_equal_applied_peak, tuned from the wide bracket) and the loop's
margins computed directly."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from pipeline.compare.law_zero import identified_loop_case, measured_ground
from pipeline.compare.margin_cost import U_MAX_RTOL, margin_design_cost
from pipeline.compare.peaks import peak_records, reduction_pct
from pipeline.data import G_M_S2, LoopHealth
from pipeline.physics.control import ModifiedBangBang, design_lyapunov
from pipeline.physics.design import (
    LawSpec,
    design_alpha,
    design_equal_applied_peak,
    energy_Q,
    loop_spec,
    margin_alpha,
    row_gain_margin,
    tune_u_max,
)
from pipeline.physics.loop import law_margins, series_at_minus_one
from pipeline.report.margin_cost import margin_cost_rows
from tests.builders.results import DEFAULT_SPECS, make_day_input

ORDER = 3
MARGIN = 2.5
U_MAX_N = 1000.0
EQ = [s for s in DEFAULT_SPECS if s.kind == "earthquake" and s.status == "processed"]
MBB = "2026-12-12_05_el_mbb3"
UNCONTROLLED = "2026-12-12_02_el_none"


def _loop_health(stem: str, gain_margin: float) -> LoopHealth:
    return LoopHealth(stem=stem, law="modified_bang_bang", u_max_N=U_MAX_N, windows=(),
                      saturated_fraction=0.0, force_cmd_rms_N=0.0, force_rms_error_N=0.0,
                      force_lag_s=0.0, gain_margin=gain_margin, phase_margin_deg=math.nan,
                      crossover_hz=math.nan, critical_hz=math.nan, f_hz=np.zeros(0),
                      loop_response=np.zeros(0, complex), design_gain_margin=MARGIN)  # fmt: skip


@pytest.fixture(scope="module")
def designed():
    """The synthetic day with its El Centro order-3 trial's law designed for a gain
    margin of MARGIN on its own identified loop (its re-simulation: that loop's run; its
    loop health: that loop's gain margin), the other modified trial without a margin."""
    day = make_day_input(EQ).day
    r = next(t for t in day.trials if t.outcome.stem == MBB)
    case = identified_loop_case(day, measured_ground(r), r)
    Q = energy_Q(case.law_model)
    ss = case.law_model.state_space()
    b = design_lyapunov(ss.A, Q) @ ss.B
    row_margin = row_gain_margin(case, b)
    a_eq17 = design_alpha(case, b, U_MAX_N, ORDER)
    a_margin = margin_alpha(U_MAX_N, ORDER, MARGIN, row_margin)
    assert a_margin > 1.2 * a_eq17  # the margin raises alpha: there is a cost to find
    law = ModifiedBangBang(b=b, u_max_N=U_MAX_N, alpha=a_margin, order=ORDER, Q=Q)
    gm = law_margins(loop_spec(case), law).gain_margin
    controller = dataclasses.replace(
        r.controller, u_max_N=U_MAX_N, alpha=a_margin, switching_row=b, order=ORDER,
        extra={**r.controller.extra, "design_gain_margin": f"{MARGIN:g}"},
    )  # fmt: skip
    trial = dataclasses.replace(r, controller=controller, simulation=case.run(law),
                                loop_health=_loop_health(MBB, gm))  # fmt: skip
    day = dataclasses.replace(day, trials=tuple(trial if t is r else t for t in day.trials))
    return {"day": day, "case": case, "law": law, "row_margin": row_margin, "gm": gm, "Q": Q}


def test_the_margin_alpha_is_the_closed_form_and_gives_the_margin(designed) -> None:
    """alpha = u_max m / (S_N(-1) m_b) and the designed law's margin on its loop is m."""
    law, m_b = designed["law"], designed["row_margin"]
    assert law.alpha == pytest.approx(U_MAX_N * MARGIN / (series_at_minus_one(law) * m_b))
    assert designed["gm"] == pytest.approx(MARGIN, rel=1e-6)


def test_cost_against_an_independent_eq17_design(designed) -> None:
    day, case, law = designed["day"], designed["case"], designed["law"]
    df = margin_design_cost(day)
    assert list(dict.fromkeys(df["stem"])) == [MBB]  # the other modified trial: no margin
    assert list(df["floor"]) == [3, 1]
    row = df.iloc[0]
    assert row["design_gain_margin"] == MARGIN and row["n_runs"] == 1 and row["error"] == ""
    assert row["alpha_design"] == pytest.approx(law.alpha)
    assert row["u_max_design_kN"] == pytest.approx(U_MAX_N / 1e3)
    target_kN = float(np.max(np.abs(case.run(law).control_force_N))) / 1e3
    assert row["resim_peak_force_kN"] == pytest.approx(target_kN, rel=1e-6)
    assert row["design_peak_force_kN"] == pytest.approx(target_kN, rel=1e-9)
    # Eq. 17's design made independently: the wide bracket, Brent to 1e-6
    spec = LawSpec("modified_bang_bang", ORDER)
    ref = design_equal_applied_peak(case, target_kN * 1e3, [spec], Q=designed["Q"])[spec.label]
    assert isinstance(ref, ModifiedBangBang)
    assert row["u_max_eq17_kN"] == pytest.approx(ref.u_max_N / 1e3, rel=3 * U_MAX_RTOL)
    assert row["alpha_eq17"] == pytest.approx(ref.alpha, rel=3 * U_MAX_RTOL)
    assert row["alpha_eq17"] < row["alpha_design"]
    assert row["eq17_peak_force_kN"] == pytest.approx(target_kN, rel=3 * U_MAX_RTOL)
    # the gain margin at Eq. 17's design, from the loop itself
    gm17 = law_margins(loop_spec(case), ref).gain_margin
    assert row["gain_margin_eq17"] == pytest.approx(gm17, rel=5 * U_MAX_RTOL)
    assert bool(row["eq17_unstable"]) == (gm17 < 1.0)
    # reductions against the uncontrolled trial's simulated peaks, the two runs' own
    unc = next(t for t in day.trials if t.outcome.stem == UNCONTROLLED)
    base = {x["floor"]: x for x in peak_records(day, unc, 1) if x["source"] == "sim"}
    ran = {"design": case.run(law), "eq17": case.run(ref)}
    for _, rec in df.iterrows():
        f = int(rec["floor"])
        for which, sim in ran.items():
            d = float(np.max(np.abs(sim.rel_disp_m[:, f - 1]))) * 100.0
            a = float(np.max(np.abs(sim.abs_acc_m_s2[:, f - 1]))) / G_M_S2
            tol = 1e-9 if which == "design" else 0.05
            assert rec[f"disp_reduction_{which}_pct"] == pytest.approx(
                reduction_pct(d, base[f]["peak_rel_disp_cm"]), abs=tol)  # fmt: skip
            assert rec[f"acc_reduction_{which}_pct"] == pytest.approx(
                reduction_pct(a, base[f]["peak_abs_acc_g"]), abs=tol)  # fmt: skip
        assert rec["disp_cost_pts"] == pytest.approx(
            rec["disp_reduction_eq17_pct"] - rec["disp_reduction_design_pct"])  # fmt: skip
        assert rec["acc_cost_pts"] == pytest.approx(
            rec["acc_reduction_eq17_pct"] - rec["acc_reduction_design_pct"])  # fmt: skip


def test_the_page_rows(designed) -> None:
    rows = margin_cost_rows(designed["day"])
    assert [r["floor"] for r in rows] == [3, 1]
    row = margin_design_cost(designed["day"]).iloc[0]
    assert rows[0]["alpha"] == f"{row['alpha_design']:.4g} / {row['alpha_eq17']:.4g}"
    assert rows[0]["disp_cost"] == f"{row['disp_cost_pts']:+.1f}"
    assert rows[0]["target"] == "2.5"


def test_a_day_without_margins_has_no_rows() -> None:
    assert margin_design_cost(make_day_input(EQ).day).empty


def test_tune_u_max_from_a_guess_agrees_with_the_wide_bracket(designed) -> None:
    """The guess only shortens the search: the same u_max (within the tolerances)."""
    case, law = designed["case"], designed["law"]
    target = 0.8 * float(np.max(np.abs(case.run(law).control_force_N)))
    wide = tune_u_max(case, law, target)
    for guess in (0.5 * wide.u_max_N, 1.7 * wide.u_max_N):
        near = tune_u_max(case, law, target, u_max_guess_N=guess, rtol=1e-5)
        assert near.u_max_N == pytest.approx(wide.u_max_N, rel=3e-5)


def test_the_report_option_turns_it_off(designed, tmp_path) -> None:
    """``[report] margin_cost = false`` reaches the day's settings and empties the table."""
    from pipeline.config import load_config
    from pipeline.run.day import _report_settings

    (tmp_path / "c.toml").write_text("[report]\nmargin_cost = false\n")
    cfg = load_config(tmp_path / "c.toml")
    day = dataclasses.replace(designed["day"], settings=_report_settings(cfg))
    assert day.settings["margin_cost"] is False
    assert margin_design_cost(day).empty


def _lazy_start(calls: list[str]):
    """A run's ``start`` done lazily in this process, recording each started item and
    each wait (``"start"``, ``"values"``)."""

    def start(fn, items):
        calls.extend("start" for _ in items)

        def values():
            calls.append("values")
            return [fn(x) for x in items]

        return values

    return start


def test_started_simulations_are_collected_once(designed) -> None:
    """The groups' simulations started for a day (on a run's workers) are the report's:
    the report's day (the same model, trials and settings; another validation) collects
    them instead of running them again, and the table is the one computed here."""
    from pipeline.compare.margin_cost import start_margin_cost

    day = designed["day"]
    here = margin_design_cost(dataclasses.replace(day))
    calls: list[str] = []
    start_margin_cost(dataclasses.replace(day), _lazy_start(calls))
    got = margin_design_cost(dataclasses.replace(day, validation={"notes": []}))
    assert calls == ["start", "values"]  # one group, one simulation job, collected
    pd.testing.assert_frame_equal(got, here, check_exact=True)


def test_started_simulations_of_other_inputs_or_failed_are_not_used(designed) -> None:
    from pipeline.compare.margin_cost import start_margin_cost

    day = designed["day"]
    here = margin_design_cost(dataclasses.replace(day))
    calls: list[str] = []
    start_margin_cost(day, _lazy_start(calls))
    other = dataclasses.replace(day, trials=tuple(dataclasses.replace(t) for t in day.trials))
    pd.testing.assert_frame_equal(margin_design_cost(other), here, check_exact=True)
    assert calls == ["start"]  # planned, never waited for: other trial objects

    def failing(fn, items):
        def values():
            raise RuntimeError("worker failed: BrokenProcessPool")

        return values

    start_margin_cost(day, failing)
    fresh = dataclasses.replace(day, validation={"x": 1})
    pd.testing.assert_frame_equal(margin_design_cost(fresh), here, check_exact=True)


def test_started_on_a_worker_process_the_same_bits(designed) -> None:
    """Sent to a worker process (pickled there and back), the same table to the bit."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from pipeline.compare.margin_cost import start_margin_cost
    from pipeline.run.executors import ProcessExecutor
    from pipeline.run.jobs import executor_start

    day = designed["day"]
    here = margin_design_cost(dataclasses.replace(day))
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")) as pool:
        start_margin_cost(day, executor_start(ProcessExecutor(pool, 1)))
        got = margin_design_cost(dataclasses.replace(day, validation={"x": 2}))
    pd.testing.assert_frame_equal(got, here, check_exact=True)
