"""The compare stage against the analytic answers of the synthetic day (builders/results)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from pipeline.compare import (
    ERRORS_COLUMNS,
    REPEAT_COLUMNS,
    TABLE1_COLUMNS,
    TABLE1_INTERVAL_COLUMNS,
    errors_table,
    normalised_errors,
    table1,
)
from tests.builders.results import DEFAULT_SPECS, make_day_input, with_specs

SPECS = {s.stem: s for s in DEFAULT_SPECS}
REF = {  # the uncontrolled reference of each (excitation, scale) block
    "2026-12-12_03_el_lqr": "2026-12-12_02_el_none",
    "2026-12-12_04_el_mbb1": "2026-12-12_02_el_none",
    "2026-12-12_05_el_mbb3": "2026-12-12_02_el_none",
    "2026-12-12_07_nr_lqr": "2026-12-12_06_nr_none",
}


@pytest.fixture(scope="module")
def t1() -> pd.DataFrame:
    return table1(make_day_input().day)


@pytest.fixture(scope="module")
def err() -> pd.DataFrame:
    return errors_table(make_day_input().day)


def _row(df: pd.DataFrame, stem: str, floor: int, source: str) -> pd.Series:
    m = df[(df["stem"] == stem) & (df["floor"] == floor) & (df["source"] == source)]
    assert len(m) == 1, (stem, floor, source)
    return m.iloc[0]


def test_table1_columns_are_the_contract(t1: pd.DataFrame) -> None:
    assert tuple(t1.columns[: len(TABLE1_COLUMNS)]) == TABLE1_COLUMNS
    assert list(t1.columns[len(TABLE1_COLUMNS) :]) == [
        "stem",
        "name",
        "flags",
        *TABLE1_INTERVAL_COLUMNS,
        *REPEAT_COLUMNS,
    ]
    assert (t1["n_runs"] == 1).all()  # no repeats: every trial a group of one
    assert (t1["run_stems"] == t1["stem"]).all()
    assert TABLE1_INTERVAL_COLUMNS[:2] == ("peak_rel_disp_cm_lo", "peak_rel_disp_cm_hi")
    assert t1[list(TABLE1_INTERVAL_COLUMNS)].isna().all().all()  # no model draws here


def test_table1_rows_every_earthquake_trial(t1: pd.DataFrame) -> None:
    # the identification run (T01) is not in Table 1; the failed T09 is, without values
    assert set(t1["trial_id"]) == {"T02", "T03", "T04", "T05", "T06", "T07", "T08", "T09"}
    counts = t1.groupby(["stem", "source"]).size()
    assert (counts == 3).all()
    assert len(t1) == 8 * 3 * 2
    # T08 was not re-simulated: its sim rows have no values, and say why
    sim = t1[(t1["trial_id"] == "T08") & (t1["source"] == "sim")]
    assert sim[["peak_rel_disp_cm", "peak_abs_acc_g"]].isna().all().all()
    assert all("peak_rel_disp_cm=no_data:not re-simulated" in f for f in sim["flags"])
    failed = t1[t1["trial_id"] == "T09"]
    assert failed[["peak_rel_disp_cm", "peak_abs_acc_g"]].isna().all().all()
    assert all("peak_abs_acc_g=no_data:trial failed (decode_error)" in f for f in failed["flags"])


def test_table1_paper_order(t1: pd.DataFrame) -> None:
    order = list(dict.fromkeys(t1["trial_id"]))
    assert order == ["T02", "T03", "T09", "T04", "T05", "T06", "T07", "T08"]
    r = t1[t1["stem"] == "2026-12-12_05_el_mbb3"]
    assert list(r["order"]) == [3] * 6
    assert t1[t1["law"] == "lqr"]["order"].isna().all()


@pytest.mark.parametrize("stem", [s.stem for s in DEFAULT_SPECS[1:8]])
def test_table1_peaks_as_constructed(t1: pd.DataFrame, stem: str) -> None:
    spec = SPECS[stem]
    for source in ("exp", "sim") if spec.simulate else ("exp",):
        k = 1.0 if source == "exp" else spec.sim_factor
        for floor in (1, 2, 3):
            r = _row(t1, stem, floor, source)
            assert_allclose(r["peak_rel_disp_cm"], k * spec.disp_cm[floor - 1], rtol=1e-12)
            assert_allclose(r["peak_abs_acc_g"], k * spec.acc_g[floor - 1], rtol=1e-12)
            if floor == 1:  # the control floor
                assert_allclose(r["peak_control_force_kN"], k * spec.force_kN, rtol=1e-12)
            else:
                assert np.isnan(r["peak_control_force_kN"])


def test_table1_reductions_as_constructed(t1: pd.DataFrame) -> None:
    for stem, ref_stem in REF.items():
        spec, ref = SPECS[stem], SPECS[ref_stem]
        for source in ("exp", "sim"):
            k = 1.0 if source == "exp" else spec.sim_factor
            kr = 1.0 if source == "exp" else ref.sim_factor
            for floor in (1, 2, 3):
                i = floor - 1
                r = _row(t1, stem, floor, source)
                want_d = (1 - k * spec.disp_cm[i] / (kr * ref.disp_cm[i])) * 100
                want_a = (1 - k * spec.acc_g[i] / (kr * ref.acc_g[i])) * 100
                assert_allclose(r["disp_reduction_pct"], want_d, rtol=1e-10)
                assert_allclose(r["acc_reduction_pct"], want_a, rtol=1e-10)


def test_table1_reductions_spot_values(t1: pd.DataFrame) -> None:
    # top floor of LQR under El Centro: 1.2 cm against 2.0 cm -> 40 %
    assert_allclose(_row(t1, "2026-12-12_03_el_lqr", 3, "exp")["disp_reduction_pct"], 40.0)
    # sim: 1.0 * 1.2 against 1.1 * 2.0 -> 45.45 %
    assert_allclose(
        _row(t1, "2026-12-12_03_el_lqr", 3, "sim")["disp_reduction_pct"], (1 - 1.2 / 2.2) * 100
    )
    # order 1: 1.0 cm against 2.0 cm -> 50 %, both sources (same sim factor 1.1)
    for src in ("exp", "sim"):
        assert_allclose(_row(t1, "2026-12-12_04_el_mbb1", 3, src)["disp_reduction_pct"], 50.0)


def test_table1_no_reduction_without_reference(t1: pd.DataFrame) -> None:
    # uncontrolled trials themselves, and T08 (no uncontrolled trial at scale 0.25)
    for stem in ("2026-12-12_02_el_none", "2026-12-12_06_nr_none", "2026-12-12_08_nr_lqr_quarter"):
        r = t1[t1["stem"] == stem]
        assert r["disp_reduction_pct"].isna().all()
        assert r["acc_reduction_pct"].isna().all()


def test_pre_start_samples_are_ignored(t1: pd.DataFrame) -> None:
    # before t = 0 the synthetic signals are 10x their amplitude
    assert t1["peak_rel_disp_cm"].max() <= 2.2 + 1e-12


def test_errors_table_analytic(err: pd.DataFrame) -> None:
    assert tuple(err.columns) == ERRORS_COLUMNS
    # T08 has no simulation, T09 failed; T01 (identification) is included
    assert set(err["trial_id"]) == {"T01", "T02", "T03", "T04", "T05", "T06", "T07"}
    for stem in err["stem"].unique():
        spec = SPECS[stem]
        for floor in (1, 2, 3):
            r = err[(err["stem"] == stem) & (err["floor"] == floor)].iloc[0]
            i = floor - 1
            assert_allclose(r["exp_peak_rel_disp_cm"], spec.disp_cm[i], rtol=1e-12)
            assert_allclose(r["sim_peak_rel_disp_cm"], spec.sim_factor * spec.disp_cm[i])
            assert_allclose(r["peak_disp_diff_pct"], (spec.sim_factor - 1) * 100, atol=1e-9)
            assert_allclose(r["peak_acc_diff_pct"], (spec.sim_factor - 1) * 100, atol=1e-9)
            assert_allclose(r["exp_rms_rel_disp_cm"], spec.disp_cm[i] / np.sqrt(2), rtol=1e-12)
            assert_allclose(
                r["sim_rms_abs_acc_g"], spec.sim_factor * spec.acc_g[i] / np.sqrt(2), rtol=1e-9
            )
            if floor == 1:
                assert_allclose(r["peak_force_diff_pct"], (spec.sim_factor - 1) * 100, atol=1e-9)
            else:
                assert np.isnan(r["peak_force_diff_pct"])
            if spec.sim_phase_rad == 0.0:
                want = abs(spec.sim_factor - 1)
            else:
                assert spec.sim_factor == 1.0
                want = 2 * np.sin(spec.sim_phase_rad / 2)
            for col in ("J_rms_disp", "J_peak_disp", "J_rms_acc", "J_peak_acc"):
                assert_allclose(r[col], want, rtol=1e-9, atol=1e-12, err_msg=f"{stem} {col}")


def test_errors_spot_values(err: pd.DataFrame) -> None:
    r = err[(err["stem"] == "2026-12-12_02_el_none") & (err["floor"] == 3)].iloc[0]
    assert_allclose(r["peak_disp_diff_pct"], 10.0)  # 2.2 cm against 2.0 cm
    assert_allclose(r["J_rms_disp"], 0.1)
    r = err[(err["stem"] == "2026-12-12_03_el_lqr") & (err["floor"] == 3)].iloc[0]
    assert_allclose(r["peak_disp_diff_pct"], 0.0, atol=1e-9)  # a phase shift only
    assert_allclose(r["J_rms_disp"], 2 * np.sin(np.pi / 20))
    assert_allclose(r["J_peak_disp"], 2 * np.sin(np.pi / 20))


def test_normalised_errors_interpolates_sim_onto_exp() -> None:
    t_exp = np.arange(0, 400) / 200.0
    t_sim = np.arange(0, 1000) / 250.0  # not a multiple: linear interpolation error
    exp = np.sin(2 * np.pi * t_exp)
    sim = 1.2 * np.sin(2 * np.pi * t_sim)
    j_rms, j_peak = normalised_errors(t_exp, exp, t_sim, sim)
    assert_allclose(j_rms, 0.2, rtol=2e-3)
    assert_allclose(j_peak, 0.2, rtol=5e-3)
    # an independent check: the same with the sim evaluated on the exp base
    j2 = normalised_errors(t_exp, exp, t_exp, 1.2 * exp)
    assert_allclose(j2, (0.2, 0.2), rtol=1e-12)


def test_normalised_errors_outside_sim_span_left_out() -> None:
    t = np.arange(0, 400) / 200.0
    exp = np.sin(2 * np.pi * t)
    sim = exp.copy()
    exp_bad = exp.copy()
    exp_bad[300:] = 5.0  # the sim does not cover t >= 1.5 s
    j = normalised_errors(t, exp_bad, t[:300], sim[:300])
    assert_allclose(j, (0.0, 0.0), atol=1e-12)


def test_normalised_errors_bad_shapes() -> None:
    with pytest.raises(ValueError, match="shapes differ"):
        normalised_errors(np.arange(3.0), np.arange(4.0), np.arange(3.0), np.arange(3.0))


def test_nonfinite_samples_ignored() -> None:
    day = make_day_input(with_specs(("2026-12-12_02_el_none", {"sim_factor": 1.0}))).day
    tr = day.trials[1]
    assert tr.kinematics is not None
    disp = tr.kinematics.rel_disp_m.copy()
    disp[500:520, 2] = np.nan  # lost samples
    k = replace(tr.kinematics, rel_disp_m=disp)
    day2 = replace(day, trials=(replace(tr, kinematics=k),))
    df = table1(day2)
    r = _row(df, tr.outcome.stem, 3, "exp")
    assert_allclose(r["peak_rel_disp_cm"], 2.0)


def test_bad_kinematics_shape_names_trial() -> None:
    day = make_day_input().day
    tr = day.trials[1]
    assert tr.kinematics is not None
    k = replace(tr.kinematics, rel_disp_m=tr.kinematics.rel_disp_m[:-5])
    day2 = replace(day, trials=(replace(tr, kinematics=k),))
    with pytest.raises(ValueError, match=r"2026-12-12_02_el_none.*rel_disp_m"):
        table1(day2)


def test_control_floor_from_model() -> None:
    day = make_day_input().day
    assert day.model is not None
    day2 = replace(day, model=replace(day.model, control_floor=2))
    df = table1(day2)
    r1 = _row(df, "2026-12-12_03_el_lqr", 1, "exp")
    r2 = _row(df, "2026-12-12_03_el_lqr", 2, "exp")
    assert np.isnan(r1["peak_control_force_kN"])
    assert_allclose(r2["peak_control_force_kN"], 1.0)


def test_empty_day() -> None:
    day = make_day_input(specs=()).day
    assert len(table1(day)) == 0
    assert tuple(table1(day).columns[:12]) == TABLE1_COLUMNS
    assert len(errors_table(day)) == 0


def test_failed_after_reconstruction_keeps_experiment_rows() -> None:
    day = make_day_input().day
    trials = list(day.trials)
    i = next(j for j, t in enumerate(trials) if t.outcome.stem == "2026-12-12_03_el_lqr")
    t = trials[i]
    trials[i] = replace(
        t,
        outcome=replace(t.outcome, status="failed", error="resimulate: diverged"),
        simulation=None,
    )
    df = table1(replace(day, trials=tuple(trials)))
    rows = df[df["stem"] == "2026-12-12_03_el_lqr"]
    assert len(rows[rows["source"] == "exp"]) == 3
    assert_allclose(_row(df, "2026-12-12_03_el_lqr", 3, "exp")["disp_reduction_pct"], 40.0)
    assert _row(df, "2026-12-12_03_el_lqr", 3, "exp")["flags"] == ""
    sim = _row(df, "2026-12-12_03_el_lqr", 3, "sim")
    assert np.isnan(sim["peak_rel_disp_cm"]) and np.isnan(sim["disp_reduction_pct"])
    assert "peak_rel_disp_cm=no_data:trial failed (resimulate)" in sim["flags"]
    assert "2026-12-12_03_el_lqr" not in set(
        errors_table(replace(day, trials=tuple(trials)))["stem"]
    )


def _normalised_errors_copies(
    t_exp: np.ndarray, exp: np.ndarray, t_sim: np.ndarray, sim: np.ndarray
) -> tuple[float, float]:
    """The former computation, on masked copies."""
    if t_sim.shape == t_exp.shape and np.array_equal(t_sim, t_exp):
        sim_on_exp, inside = sim, np.ones(t_exp.shape, dtype=bool)
    else:
        ok = np.isfinite(t_sim) & np.isfinite(sim)
        ts, ss = t_sim[ok], sim[ok]
        order = np.argsort(ts, kind="stable")
        ts, ss = ts[order], ss[order]
        sim_on_exp = np.interp(t_exp, ts, ss)
        inside = (t_exp >= ts[0]) & (t_exp <= ts[-1])
    keep = inside & (t_exp >= 0.0) & np.isfinite(exp) & np.isfinite(sim_on_exp)
    e = exp[keep]
    d = sim_on_exp[keep] - e
    rms_e = float(np.sqrt(np.mean(e * e)))
    return (float(np.sqrt(np.mean(d * d))) / rms_e,
            float(np.max(np.abs(d))) / float(np.max(np.abs(e))))  # fmt: skip


def test_normalised_errors_same_bits_as_on_copies(monkeypatch: pytest.MonkeyPatch) -> None:
    import pipeline.compare.peaks as peaks

    monkeypatch.setattr(peaks, "_INTERP_BLOCK", 777)
    rng = np.random.default_rng(4)
    t = (np.arange(50_000) - 2_000) * 1e-3
    x = rng.standard_normal((t.size, 3))
    exp, sim = x[:, 1], x[:, 1] + 0.01 * x[:, 2]  # strided views, as a floor's column
    t_shift = t + 0.4e-3
    unsorted = t_shift.copy()
    unsorted[[10, 11]] = unsorted[[11, 10]]
    with_nan = sim.copy()
    with_nan[[100, 30_000]] = np.nan
    for ts, s in ((t, sim), (t, with_nan), (t_shift, sim), (unsorted, sim), (t_shift, with_nan)):
        assert normalised_errors(t, exp, ts, s) == _normalised_errors_copies(t, exp, ts, s)
    gappy = exp.copy()
    gappy[40_000] = np.nan  # the compared samples are not one run
    assert normalised_errors(t, gappy, t_shift, sim) == _normalised_errors_copies(
        t, gappy, t_shift, sim
    )
