"""The law-zero reference (pipeline.compare.law_zero): the controller on, its law's output
zero, against the structures it must be, and how Table 1 carries it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from pipeline.compare import law_zero_comparison, table1
from pipeline.compare.law_zero import LAW_ZERO, law_zero_references, law_zero_sign_marks
from pipeline.data import ActuatorModel
from pipeline.physics.control import NoControl
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.models import frame_model
from pipeline.physics.models import tested_model as braced_model
from pipeline.physics.simulate import DigitalController, simulate
from tests.builders.results import DEFAULT_SPECS, make_day_input

EQ = [s for s in DEFAULT_SPECS if s.kind == "earthquake" and s.status == "processed"]


def _day(formulation: str, ideal: bool = True):
    """The synthetic day with its controllers under ``formulation``; ``ideal``: its
    model's actuator a 10 kHz lag without delay and its controllers at 20 kHz without
    a sample delay, so that the piston follows the floor at once (the law-zero loop's
    closed form)."""
    specs = [dataclasses.replace(s, command_formulation=formulation) for s in EQ]
    day = make_day_input(specs).day
    if ideal:
        fast = ActuatorModel(bandwidth_hz=1e4, delay_s=0.0)
        trials = tuple(
            dataclasses.replace(r, controller=dataclasses.replace(
                r.controller, sample_rate_hz=20_000.0, delay_samples=0))
            if r.controller is not None else r
            for r in day.trials
        )  # fmt: skip
        model = dataclasses.replace(day.model, actuator=fast)
        day = dataclasses.replace(day, model=model, trials=trials)
    return day


def _top_peak_cm(sim) -> float:
    return float(np.max(np.abs(sim.rel_disp_m[:, -1]))) * 100.0


def test_law_zero_under_brace_cancelling_is_the_bare_frame() -> None:
    """Brace-cancelling: the piston follows the floor, the tendons carry no force, the
    structure is the frame alone (simulated here as the frame without any actuator,
    an independent plant), not the braced one of the uncontrolled trials."""
    day = _day("brace_cancelling")
    refs = law_zero_references(day)
    assert len(refs) == 2  # one per excitation block with an uncontrolled trial
    for z in refs.values():
        kin = z.reference.kinematics
        keep = kin.t_s >= 0
        dt = float(np.median(np.diff(kin.t_s)))
        ground = GroundMotion("g", dt, kin.base_acc_m_s2[keep], source="test")
        ctrl = DigitalController(20_000.0, 0, 1)
        bare = simulate(frame_model(day.model), NoControl(), ground, controller=ctrl)
        braced = simulate(braced_model(day.model), NoControl(), ground, controller=ctrl)
        assert _top_peak_cm(z.simulation) == pytest.approx(_top_peak_cm(bare), rel=0.01)
        assert abs(_top_peak_cm(braced) / _top_peak_cm(bare) - 1) > 0.05
        # the tendons' force is what the lag leaves: small against the brace's
        brace_N = day.model.tendon_horizontal_stiffness_N_per_m * np.max(
            np.abs(bare.rel_disp_m[:, 0])
        )
        assert np.max(np.abs(z.simulation.control_force_N)) < 0.02 * brace_N


def test_table1_gains_the_reference_rows_and_the_reductions_against_them() -> None:
    day = _day("brace_cancelling", ideal=False)
    t1 = table1(day)
    refs = law_zero_references(day)
    stems = list(dict.fromkeys(t1["stem"]))
    for z in refs.values():
        i = stems.index(z.reference.outcome.stem)
        assert stems[i + 1] == z.stem  # right after the uncontrolled trial
        rows = t1[t1["stem"] == z.stem]
        assert (rows["law"] == LAW_ZERO).all() and len(rows) == 6
        assert rows[rows["source"] == "exp"]["peak_rel_disp_cm"].isna().all()
        sim = rows[rows["source"] == "sim"].set_index("floor")
        assert sim.loc[3, "peak_rel_disp_cm"] == pytest.approx(
            _top_peak_cm(z.simulation), rel=1e-12
        )
        unc = t1[(t1["stem"] == z.reference.outcome.stem) & (t1["source"] == "sim")].set_index(
            "floor"
        )
        want = 100 * (1 - sim.loc[3, "peak_rel_disp_cm"] / unc.loc[3, "peak_rel_disp_cm"])
        assert sim.loc[3, "disp_reduction_pct"] == pytest.approx(want, rel=1e-12)
    comp = law_zero_comparison(day)
    blocks = {
        (z.reference.meta.excitation, z.reference.meta.excitation_scale) for z in refs.values()
    }
    keys = zip(t1["excitation"], t1["excitation_scale"], strict=True)
    in_blocks = t1[[k in blocks for k in keys]]
    controlled = set(in_blocks[~in_blocks["law"].isin(["none", LAW_ZERO])]["stem"])
    assert set(comp["stem"]) == controlled and len(comp) == 6 * len(controlled)
    for rec in comp.to_dict("records"):
        z = next(z for z in refs.values() if z.reference.outcome.stem == rec["reference_stem"])
        row = t1[(t1["stem"] == rec["stem"]) & (t1["floor"] == rec["floor"])
                 & (t1["source"] == rec["source"])].iloc[0]  # fmt: skip
        zero = float(np.max(np.abs(z.simulation.rel_disp_m[:, rec["floor"] - 1]))) * 100
        if rec["source"] == "exp":  # the measured uncontrolled peak, scaled as simulated
            u = t1[(t1["stem"] == rec["reference_stem"]) & (t1["floor"] == rec["floor"])]
            u_exp, u_sim = (
                float(u[u["source"] == s]["peak_rel_disp_cm"].iloc[0]) for s in ("exp", "sim")
            )
            zero = u_exp * zero / u_sim
        assert rec["disp_reduction_pct"] == pytest.approx(row["disp_reduction_pct"], rel=1e-12)
        want = 100 * (1 - row["peak_rel_disp_cm"] / zero)
        assert rec["disp_reduction_vs_law_zero_pct"] == pytest.approx(want, rel=1e-9)
        flips = rec["disp_reduction_pct"] * rec["disp_reduction_vs_law_zero_pct"] < 0
        assert ("disp" in rec["sign_flips"].split()) == flips
    marks = law_zero_sign_marks(comp)
    flagged = {(k, m.column) for k, ms in marks.items() for m in ms}
    want_flagged = {((r["stem"], r["floor"], r["source"]), f"{q}_reduction_pct")
                    for r in comp.to_dict("records") for q in r["sign_flips"].split()}  # fmt: skip
    assert flagged == want_flagged
    for (stem, floor, source), col in flagged:
        cell = t1[(t1["stem"] == stem) & (t1["floor"] == floor) & (t1["source"] == source)]
        assert f"{col}=law_zero_sign_flip" in str(cell["flags"].iloc[0])


def test_sign_flip_marks_on_a_made_up_comparison() -> None:
    comp = pd.DataFrame([
        {"stem": "a", "floor": 1, "source": "sim", "sign_flips": "disp acc",
         "disp_reduction_vs_law_zero_pct": 5.0, "acc_reduction_vs_law_zero_pct": -1.0},
        {"stem": "a", "floor": 2, "source": "exp", "sign_flips": "",
         "disp_reduction_vs_law_zero_pct": 5.0, "acc_reduction_vs_law_zero_pct": 1.0},
    ])  # fmt: skip
    marks = law_zero_sign_marks(comp)
    assert list(marks) == [("a", 1, "sim")]
    assert [m.column for m in marks[("a", 1, "sim")]] == ["disp_reduction_pct", "acc_reduction_pct"]
    assert {m.kind for m in marks[("a", 1, "sim")]} == {"law_zero_sign_flip"}


def test_no_reference_under_the_paper_formulation() -> None:
    """A zero law output under the paper's formulation leaves the brace: no rows, no
    comparison, and the day page says why."""
    from pipeline.report.law_zero import law_zero_context

    day = _day("paper")
    assert law_zero_references(day) == {}
    assert not (table1(day)["law"] == LAW_ZERO).any()
    assert law_zero_comparison(day).empty
    ctx = law_zero_context(day)
    assert ctx["paper"] and not ctx["cancelling"] and ctx["rows"] == []


def test_html_and_latex_carry_the_reference(tmp_path) -> None:
    """The day page: Table 1's law-zero rows (linked to the section, no trial page), the
    section's table with a row per controlled trial, floor and source, the sign flips
    in bold; table1.tex has the rows too. Under the paper's formulation: the note."""
    from pipeline.report import write_day_report
    from tests.builders.outputs import table1_html_rows

    day = _day("brace_cancelling", ideal=False)
    out = tmp_path / "cancelling"
    write_day_report(out, day)
    html = (out / "index.html").read_text(encoding="utf-8")
    refs = law_zero_references(day)
    rows = table1_html_rows(html)
    for z in refs.values():
        assert sum(s == z.stem for s, _, _ in rows) == 3
        assert z.trial_id in html and z.trial_id in (out / "table1.tex").read_text("utf-8")
    assert 'href="#section-law-zero">Controller on, law output zero' in html
    comp = law_zero_comparison(day)
    assert html.count("<tr data-law-zero-of=") == len(comp)
    n_flips = sum(len(f.split()) for f in comp["sign_flips"])
    assert html.count('class="num flip"><strong>') == 2 * n_flips
    assert 'id="law-zero-paper-note"' not in html
    paper = tmp_path / "paper"
    write_day_report(paper, _day("paper", ideal=False))
    text = (paper / "index.html").read_text(encoding="utf-8")
    assert 'id="law-zero-paper-note"' in text and "<tr data-law-zero-of=" not in text
