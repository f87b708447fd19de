"""Which flag marks which Table 1 cell (pipeline.compare.marks), on the synthetic day.

The synthetic day (tests/builders/results.py): T02 is the uncontrolled El Centro
reference of T03 (LQR), T04 and T05 (modified bang-bang); T06 the reference of T07;
T08 has no reference and no simulation; T09 failed. T03 carries a ``lost_blocks``
flag on ``/daq/floor2_vel``, a channel no Table 1 value uses.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from pipeline.compare import (
    PEAK_COLUMNS,
    VALUE_COLUMNS,
    acc_feeds_disp,
    flag_cells,
    table1,
    table1_marks,
    topic_cells,
)
from pipeline.data import DayReportInput, FlagKind, QualityFlag
from pipeline.formats.outputs import cell_flags_text, parse_cell_flags
from tests.builders.results import DEFAULT_SPECS, make_day_input, with_flags, with_specs

EL_NONE, EL_LQR, EL_MBB1, EL_MBB3 = (s.stem for s in DEFAULT_SPECS[1:5])
NR_NONE, NR_LQR, NR_QUARTER, BROKEN = (s.stem for s in DEFAULT_SPECS[5:9])
EL_CONTROLLED = (EL_LQR, EL_MBB1, EL_MBB3)

#: The marks every synthetic day has whatever its flags: T08's (no simulation, no
#: reference) and the failed T09's.
BASELINE_STEMS = {NR_QUARTER, BROKEN}


def _flagged(stem: str, *flags: QualityFlag) -> DayReportInput:
    spec = next(s for s in DEFAULT_SPECS if s.stem == stem)
    return make_day_input(with_specs((stem, {"flags": (*spec.flags, *flags)}))).day


def marked(day: DayReportInput, kind: str) -> set[tuple[str, int, str, str]]:
    """``(stem, floor, source, column)`` of every cell carrying ``kind``."""
    return {
        (stem, floor, source, m.column)
        for (stem, floor, source), marks in table1_marks(day).items()
        for m in marks
        if m.kind == kind
    }


def _every(stems, floors, sources, columns) -> set[tuple[str, int, str, str]]:
    return {(s, f, src, c) for s in stems for f in floors for src in sources for c in columns}


# ------------------------------------------------------------------ topic -> cells


@pytest.mark.parametrize(
    ("topic", "kalman", "want"),
    [
        ("/daq/floor3_disp", False, {("exp", "peak_rel_disp_cm", 3)}),
        ("/daq/base_disp", False, {("exp", "peak_rel_disp_cm", None)}),
        ("/daq/floor2_acc", False, {("exp", "peak_abs_acc_g", 2)}),
        ("/daq/floor2_acc", True, {("exp", "peak_abs_acc_g", 2), ("exp", "peak_rel_disp_cm", 2)}),
        ("/daq/base_acc", False, {("sim", c, None) for c in PEAK_COLUMNS}),
        (
            "/daq/base_acc",
            True,
            {("sim", c, None) for c in PEAK_COLUMNS} | {("exp", "peak_rel_disp_cm", None)},
        ),
        ("/daq/tendon2_force", False, {("exp", "peak_control_force_kN", None)}),
        ("/daq/floor1_vel", False, set()),
        ("/daq/actuator_cmd", False, set()),
        ("/controller/force_cmd", False, set()),
        ("/sim/floor2/abs_acc_g", False, {("sim", "peak_abs_acc_g", 2)}),
        ("/sim/floor3/rel_disp_cm", False, {("sim", "peak_rel_disp_cm", 3)}),
        ("/sim/control_force_kN", False, {("sim", "peak_control_force_kN", None)}),
        ("/model/structure", False, {("sim", c, None) for c in PEAK_COLUMNS}),
    ],
)
def test_topic_cells(topic: str, kalman: bool, want: set) -> None:
    assert topic_cells(topic, kalman) == want


def test_unknown_topic_and_no_topic_mark_the_whole_trial() -> None:
    every = {(s, c, None) for s in ("exp", "sim") for c in PEAK_COLUMNS}
    assert topic_cells("/events") is None
    assert flag_cells(QualityFlag("decode_error", "/events")) == every
    assert flag_cells(QualityFlag("limit_cycle", None, -2.0, 0.0)) == every
    assert flag_cells(QualityFlag("cut_off")) == every


def test_resend_marks_nothing_consistency_marks_both_sensors() -> None:
    assert flag_cells(QualityFlag("duplicate_blocks", "/daq/floor3_acc")) == frozenset()
    assert flag_cells(QualityFlag("sensor_consistency", "/daq/floor3_acc")) == {
        ("exp", "peak_abs_acc_g", 3),
        ("exp", "peak_rel_disp_cm", 3),
    }


def test_acc_feeds_disp_from_the_estimates() -> None:
    r = make_day_input().day.trials[1]
    k = r.kinematics
    assert k is not None and not acc_feeds_disp(r)
    diff = {"difference": k.rel_disp_m + 1.0, "kalman_smoothed": k.rel_disp_m.copy()}
    k2 = replace(k, displacement_estimates_m=diff)
    assert acc_feeds_disp(replace(r, kinematics=k2))
    k3 = replace(k, displacement_estimates_m={"kalman_smoothed": k.rel_disp_m + 1e-9})
    assert not acc_feeds_disp(replace(r, kinematics=k3))


# ------------------------------------------------------------------ the day's marks


def test_clean_synthetic_day_marks_only_missing_values() -> None:
    day = make_day_input().day
    marks = table1_marks(day)
    assert {stem for (stem, _, _), ms in marks.items() if ms} == BASELINE_STEMS
    assert {m.kind for ms in marks.values() for m in ms} == {"no_data"}
    # T03's lost_blocks on /daq/floor2_vel marks nothing
    assert not any(marks[(EL_LQR, f, s)] for f in (1, 2, 3) for s in ("exp", "sim"))


def test_clipped_reference_accelerometer() -> None:
    """A clipped floor-3 accelerometer of the uncontrolled trial marks its floor-3
    acceleration and the floor-3 acceleration reductions of the trials measured
    against it: exactly those cells."""
    flag = QualityFlag("clipped", "/daq/floor3_acc", 1.0, 1.5, count=500)
    day = _flagged(EL_NONE, flag)
    got = marked(day, "clipped")
    want = {(EL_NONE, 3, "exp", "peak_abs_acc_g")}
    want |= {(s, 3, "exp", "acc_reduction_pct") for s in EL_CONTROLLED}
    assert got == want
    for s in EL_CONTROLLED:
        (m,) = [m for m in table1_marks(day)[(s, 3, "exp")] if m.kind == "clipped"]
        assert m.trial == EL_NONE and m.text == str(flag)  # the reference's flag, as it reads
    t1 = table1(day)
    row = t1[(t1["stem"] == EL_NONE) & (t1["floor"] == 3) & (t1["source"] == "exp")].iloc[0]
    assert row["flags"] == "peak_abs_acc_g=clipped"
    assert np.isfinite(row["peak_abs_acc_g"])  # a flagged value stays, marked
    row = t1[(t1["stem"] == EL_MBB1) & (t1["floor"] == 3) & (t1["source"] == "exp")].iloc[0]
    assert row["flags"] == "acc_reduction_pct=clipped"


def test_base_accelerometer_marks_the_simulation() -> None:
    day = _flagged(EL_LQR, QualityFlag("nonfinite", "/daq/base_acc", 2.0, 2.1, count=100))
    want = _every([EL_LQR], (1, 2, 3), ["sim"], ["peak_rel_disp_cm", "peak_abs_acc_g"])
    want |= _every([EL_LQR], (1, 2, 3), ["sim"], ["disp_reduction_pct", "acc_reduction_pct"])
    want.add((EL_LQR, 1, "sim", "peak_control_force_kN"))  # the control floor's row only
    assert marked(day, "nonfinite") == want


def test_trial_level_flag_marks_all_cells_of_that_trial_only() -> None:
    day = _flagged(EL_MBB3, QualityFlag("limit_cycle", None, -1.0, 0.0, detail="419 N RMS"))
    want = _every([EL_MBB3], (1, 2, 3), ["exp", "sim"], VALUE_COLUMNS)
    want -= _every([EL_MBB3], (2, 3), ["exp", "sim"], ["peak_control_force_kN"])
    assert marked(day, "limit_cycle") == want


def test_uncontrolled_trial_level_flag_reaches_its_dependents_reductions() -> None:
    day = _flagged(NR_NONE, QualityFlag("cut_off", detail="file ends inside a chunk"))
    want = _every([NR_NONE], (1, 2, 3), ["exp", "sim"], PEAK_COLUMNS)
    want -= _every([NR_NONE], (2, 3), ["exp", "sim"], ["peak_control_force_kN"])
    want |= _every([NR_LQR], (1, 2, 3), ["exp", "sim"], ["disp_reduction_pct", "acc_reduction_pct"])
    assert marked(day, "cut_off") == want


def test_duplicate_trial_id_flag_is_trial_level() -> None:
    day = make_day_input().day
    trials = list(day.trials)
    i = next(j for j, t in enumerate(trials) if t.outcome.stem == EL_MBB1)
    flag = QualityFlag(FlagKind.DUPLICATE_TRIAL_ID, detail="trial_id 'T04' also in x.mcap")
    trials[i] = with_flags(trials[i], flag)
    got = marked(replace(day, trials=tuple(trials)), "duplicate_trial_id")
    assert {(s, src) for s, _, src, _ in got} == {(EL_MBB1, "exp"), (EL_MBB1, "sim")}


def test_resimulation_flag_marks_its_simulated_signal_and_the_experiment_beside_it() -> None:
    day = _flagged(EL_LQR, QualityFlag("resim_error", "/sim/floor2/abs_acc_g", 3.0, 4.0))
    assert marked(day, "resim_error") == {
        (EL_LQR, 2, src, col)
        for src in ("sim", "exp")
        for col in ("peak_abs_acc_g", "acc_reduction_pct")
    }


def test_innovation_flag_marks_the_floors_accelerometer_too() -> None:
    day = _flagged(EL_LQR, QualityFlag("kalman_innovation", "/daq/floor3_disp", 3.0, 4.0))
    assert marked(day, "kalman_innovation") == {
        (EL_LQR, 3, "exp", col)
        for col in ("peak_rel_disp_cm", "disp_reduction_pct", "peak_abs_acc_g", "acc_reduction_pct")
    }


def test_model_flag_marks_every_simulated_cell() -> None:
    day = make_day_input().day
    assert day.model is not None
    flag = QualityFlag("fit_quality", "/model/structure", detail="reduced chi-square 9")
    day = replace(day, model=replace(day.model, flags=(flag,)))
    got = marked(day, "fit_quality")
    assert {src for _, _, src, _ in got} == {"sim"}
    # T08 (not re-simulated) and T09 (failed) have no simulated values to mark
    assert {s for s, _, _, _ in got} == {EL_NONE, EL_LQR, EL_MBB1, EL_MBB3, NR_NONE, NR_LQR}
    lqr = {(f, c) for s, f, _, c in got if s == EL_LQR}
    assert lqr == {(f, c) for f in (1, 2, 3) for c in VALUE_COLUMNS} - {
        (2, "peak_control_force_kN"),
        (3, "peak_control_force_kN"),
    }
    (m,) = [m for m in table1_marks(day)[(EL_LQR, 1, "sim")] if m.column == "peak_abs_acc_g"]
    assert m.trial == "" and m.text == f"model: {flag}"


# ------------------------------------------------------------------ no data


def _with_signal(day: DayReportInput, stem: str, floor: int, values: float) -> DayReportInput:
    trials = []
    for r in day.trials:
        if r.outcome.stem == stem:
            assert r.kinematics is not None
            acc = r.kinematics.abs_acc_m_s2.copy()
            acc[r.kinematics.t_s >= 0, floor - 1] = values
            r = replace(r, kinematics=replace(r.kinematics, abs_acc_m_s2=acc))
        trials.append(r)
    return replace(day, trials=tuple(trials))


def _exp_row(df: pd.DataFrame, stem: str, floor: int) -> pd.Series:
    return df[(df["stem"] == stem) & (df["floor"] == floor) & (df["source"] == "exp")].iloc[0]


def test_channel_without_valid_samples_has_no_value() -> None:
    day = _with_signal(make_day_input().day, EL_NONE, 2, np.nan)
    t1 = table1(day)
    row = _exp_row(t1, EL_NONE, 2)
    assert np.isnan(row["peak_abs_acc_g"])
    assert parse_cell_flags(row["flags"]) == [
        ("peak_abs_acc_g", "no_data:no valid samples after the start")
    ]
    for s in EL_CONTROLLED:  # their reduction has no value either, and says why
        r = _exp_row(t1, s, 2)
        assert np.isnan(r["acc_reduction_pct"]) and np.isfinite(r["disp_reduction_pct"])
        assert parse_cell_flags(r["flags"]) == [
            ("acc_reduction_pct", "no_data:reference T02: no valid samples after the start")
        ]


def test_constant_signal_is_no_value_not_zero() -> None:
    """A sensitivity-0 style fault: the accelerometer reads exactly 0 throughout."""
    t1 = table1(_with_signal(make_day_input().day, EL_MBB1, 3, 0.0))
    row = _exp_row(t1, EL_MBB1, 3)
    assert np.isnan(row["peak_abs_acc_g"]) and np.isnan(row["acc_reduction_pct"])
    assert ("peak_abs_acc_g", "no_data:constant signal (no sensor output)") in parse_cell_flags(
        row["flags"]
    )


def test_flags_cell_round_trip() -> None:
    entries = [("peak_abs_acc_g", "clipped"), ("acc_reduction_pct", "no_data:a; b\nc")]
    text = cell_flags_text([*entries, entries[0]])
    assert text == "peak_abs_acc_g=clipped;acc_reduction_pct=no_data:a, b c"
    assert parse_cell_flags(text) == [entries[0], ("acc_reduction_pct", "no_data:a, b c")]
    assert parse_cell_flags("") == [] and parse_cell_flags(float("nan")) == []


def test_marked_trial_results_are_untouched() -> None:
    """Marks never change a value that the data support."""
    clean = table1(make_day_input().day)
    flag = QualityFlag("clipped", "/daq/floor3_acc", 1.0, 1.5, count=500)
    flagged = table1(_flagged(EL_NONE, flag))
    cols = ["peak_rel_disp_cm", "peak_abs_acc_g", "peak_control_force_kN", "acc_reduction_pct"]
    np.testing.assert_array_equal(clean[cols].to_numpy(), flagged[cols].to_numpy())


# ------------------------------------------------------- records against the data


def _with_source_trials(day: DayReportInput, *stems: str) -> DayReportInput:
    assert day.model is not None
    return replace(day, model=replace(day.model, source_trials=stems))


def test_a_flag_on_an_identification_run_marks_every_simulated_cell_of_the_day() -> None:
    wn = DEFAULT_SPECS[0].stem
    flag = QualityFlag("clipped", "/daq/floor3_acc", 3.0, 4.2, 1250, detail="at the top code")
    day = _with_source_trials(_flagged(wn, flag), wn)
    got = marked(day, "clipped")
    assert {src for _, _, src, _ in got} == {"sim"}
    # every re-simulated earthquake trial: those the model's own flags mark
    assert {s for s, _, _, _ in got} == {EL_NONE, EL_LQR, EL_MBB1, EL_MBB3, NR_NONE, NR_LQR}
    (m,) = [m for m in table1_marks(day)[(EL_LQR, 3, "sim")] if m.column == "peak_abs_acc_g"]
    assert m.trial == wn and m.text == f"model from {wn}: {flag}"
    # not a trial the model came from: its flags stay on it (an identification run has
    # no Table 1 row)
    assert marked(_flagged(wn, flag), "clipped") == set()


def test_not_a_fault_on_an_identification_run_marks_nothing() -> None:
    wn = DEFAULT_SPECS[0].stem
    note = QualityFlag("model_estimate", "/daq/floor2_disp", detail="no transducer")
    model_own = QualityFlag("fit_quality", "/model/structure", detail="chi-square 9")
    day = _with_source_trials(_flagged(wn, note, model_own), wn)
    assert marked(day, "model_estimate") == set()
    assert marked(day, "fit_quality") == set()  # the model's flags are the model's


def test_controller_record_marks_the_simulated_cells_of_its_trial() -> None:
    flag = QualityFlag("controller_record", "/controller/force_cmd", detail="gains x0.77")
    assert flag_cells(flag) == {
        ("sim", c, None) for c in ("peak_rel_disp_cm", "peak_abs_acc_g", "peak_control_force_kN")
    }
    got = marked(_flagged(EL_LQR, flag), "controller_record")
    assert {(s, src) for s, _, src, _ in got} == {(EL_LQR, "sim")}
    assert (EL_LQR, 3, "sim", "acc_reduction_pct") in got


def test_notes_and_missing_controller_topics_mark_nothing() -> None:
    for flag in (
        QualityFlag("reference_choice", detail="reductions against T02"),
        QualityFlag("missing_topic", "/controller/force_cmd", detail="not in the file"),
        QualityFlag("missing_topic", "/table/drive", detail="not in the file"),
    ):
        assert flag_cells(flag) == frozenset(), flag
    every = {(s, c, None) for s in ("exp", "sim") for c in PEAK_COLUMNS}
    for flag in (
        QualityFlag("truncated", detail="the record ends at 0.5 s"),
        QualityFlag("event_order", "/events", detail="a stop event at -0.5 s"),
        QualityFlag("rig_record", detail="the rig record differs from the day's"),
    ):
        assert flag_cells(flag) == every, flag
