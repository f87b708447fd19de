"""Table 1, the peaks table and the experiment-versus-simulation errors.

See :mod:`pipeline.compare` for the definitions, :mod:`pipeline.compare.marks` for the
``flags`` column.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from pipeline.compare.advantage_over_lqr import modified_law_advantage
from pipeline.compare.law_zero import law_zero_table_rows, with_law_zero_rows, with_sign_marks
from pipeline.compare.marks import table1_marks
from pipeline.compare.peaks import (
    FLAGS_COLUMN,
    INTERVAL_SIGMAS,
    INTERVAL_VALUES,
    PEAK_AND_RMS_COLUMNS,
    TABLE1_COLUMNS,
    TABLE1_EXTRA_COLUMNS,
    TABLE1_INTERVAL_COLUMNS,
    controller_order,
    day_control_floor,
    earthquake_trials,
    interval_records,
    last_day_cached,
    normalised_errors,
    pct_difference,
    peak_records,
    reduction_pct,
    reference_group,
    trial_law_name,
    trial_peaks,
)
from pipeline.compare.repeats import baseline_records, repeat_means, table1_groups
from pipeline.data import DayReportInput
from pipeline.formats.outputs import NO_DATA, cell_flags_text


@last_day_cached
def peaks_table(day: DayReportInput) -> pd.DataFrame:
    """Peaks, RMS values and reductions of every earthquake trial, floor and source.

    One row per trial (no repeat groups): the columns of :func:`table1` up to ``flags``
    followed by the RMS values (``rms_rel_disp_cm, rms_abs_acc_g,
    rms_control_force_kN``), ``reference_stem`` (the uncontrolled trials whose mean is
    the reductions' baseline, ``;``-separated, empty where none) and the intervals. A cell that the
    data cannot support (:func:`table1_marks`, ``no_data``) is NaN. Computed once per
    day (:func:`~pipeline.compare.peaks.last_day_cached`).
    """
    control_floor = day_control_floor(day)
    trials = earthquake_trials(day, with_failed=True)
    records = {id(r): peak_records(day, r, control_floor) for r in trials}
    marks = with_sign_marks(table1_marks(day), day)
    rows: list[dict[str, object]] = []
    for r in trials:
        assert r.meta is not None
        refs = reference_group(day, r)
        ref_recs = baseline_records([records[id(q)] for q in refs])
        for rec in records[id(r)]:
            ref_rec = ref_recs.get((rec["floor"], rec["source"]), {})
            row = {
                "trial_id": r.meta.trial_id,
                "excitation": r.meta.excitation,
                "excitation_scale": float(r.meta.excitation_scale),
                "law": r.meta.control_law,
                "order": controller_order(r),
                "floor": int(rec["floor"]),
                "source": rec["source"],
                **{k: rec[k] for k in PEAK_AND_RMS_COLUMNS[:3]},
                "disp_reduction_pct": reduction_pct(
                    rec["peak_rel_disp_cm"], ref_rec.get("peak_rel_disp_cm", float("nan"))
                ),
                "acc_reduction_pct": reduction_pct(
                    rec["peak_abs_acc_g"], ref_rec.get("peak_abs_acc_g", float("nan"))
                ),
                "stem": r.outcome.stem,
                "name": r.meta.name,
                FLAGS_COLUMN: "",
                **{k: rec[k] for k in PEAK_AND_RMS_COLUMNS[3:]},
                "reference_stem": ";".join(q.outcome.stem for q in refs),
            }
            row.update(interval_records(r, refs, row, control_floor))
            cell_marks = marks.get((r.outcome.stem, int(rec["floor"]), str(rec["source"])), ())
            for m in cell_marks:
                if m.kind == NO_DATA:
                    row[m.column] = float("nan")
                    for end in ("lo", "hi"):
                        if f"{m.column}_{end}" in row:
                            row[f"{m.column}_{end}"] = float("nan")
            row[FLAGS_COLUMN] = cell_flags_text(m.entry for m in cell_marks)
            rows.append(row)
    columns = [
        *TABLE1_COLUMNS,
        *TABLE1_EXTRA_COLUMNS,
        "rms_rel_disp_cm",
        "rms_abs_acc_g",
        "rms_control_force_kN",
        "reference_stem",
        *TABLE1_INTERVAL_COLUMNS,
    ]
    df = pd.DataFrame(rows, columns=columns)
    df["order"] = df["order"].astype("Int64")
    df["floor"] = df["floor"].astype("int64")
    for c in columns:
        if c.endswith(("_cm", "_g", "_kN", "_pct")) or c == "excitation_scale":
            df[c] = df[c].astype("float64")
    return df.reset_index(drop=True)


@last_day_cached
def table1(day: DayReportInput) -> pd.DataFrame:
    """The day's Table 1: one row per (repeat group, floor, source), a group's row the
    mean over its trials (:mod:`pipeline.compare.repeats`; a trial not repeated is a
    group of one: its own row).

    Every earthquake trial whose metadata could be read appears, with both sources on
    every floor; a value the data cannot support (a failed stage, no simulation, a signal
    without valid samples) is NaN. Columns ``trial_id, excitation, excitation_scale, law,
    order, floor, source, peak_rel_disp_cm, peak_abs_acc_g, peak_control_force_kN,
    disp_reduction_pct, acc_reduction_pct, stem, name, flags``, then the simulated
    values' intervals (``<value>_lo``, ``<value>_hi``,
    :data:`~pipeline.compare.peaks.TABLE1_INTERVAL_COLUMNS`; NaN on ``exp`` rows), then
    :data:`~pipeline.compare.repeats.REPEAT_COLUMNS` (``order`` nullable integer;
    ``flags`` the row's marks, :func:`table1_marks`), rows in the paper's order
    (:func:`earthquake_trials`), then ``exp`` before ``sim``, floors ascending. Under the
    brace-cancelling command formulation each block's law-zero reference follows its
    uncontrolled trial (law ``law_zero``, simulated rows only:
    :mod:`pipeline.compare.law_zero`), and a reduction whose sign flips against it is
    marked. Computed once per day (the pages and ``summary.json`` both ask:
    :func:`~pipeline.compare.peaks.last_day_cached`).
    """
    df = peaks_table(day)
    per_trial = df[[*TABLE1_COLUMNS, *TABLE1_EXTRA_COLUMNS, *TABLE1_INTERVAL_COLUMNS]]
    return with_law_zero_rows(repeat_means(per_trial, table1_groups(day)), law_zero_table_rows(day))


ERRORS_COLUMNS: tuple[str, ...] = (
    "trial_id",
    "stem",
    "kind",
    "law",
    "order",
    "floor",
    "exp_peak_rel_disp_cm",
    "sim_peak_rel_disp_cm",
    "peak_disp_diff_pct",
    "exp_peak_abs_acc_g",
    "sim_peak_abs_acc_g",
    "peak_acc_diff_pct",
    "exp_peak_control_force_kN",
    "sim_peak_control_force_kN",
    "peak_force_diff_pct",
    "exp_rms_rel_disp_cm",
    "sim_rms_rel_disp_cm",
    "exp_rms_abs_acc_g",
    "sim_rms_abs_acc_g",
    "J_rms_disp",
    "J_peak_disp",
    "J_rms_acc",
    "J_peak_acc",
)


@last_day_cached
def errors_table(day: DayReportInput) -> pd.DataFrame:
    """Experiment-versus-simulation errors per trial and floor.

    Every trial (any kind) with both kinematics and a simulation has one row per floor.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`ERRORS_COLUMNS`: the peaks of both sources, their differences
        ``(sim - exp) / exp * 100`` (the force on the control floor's row only), RMS
        values, and the normalised errors ``J_rms``, ``J_peak`` of the displacement and
        acceleration histories (see the module docstring). Computed once per day (the
        pages and ``errors.csv`` both ask: :func:`~pipeline.compare.peaks.last_day_cached`).
    """
    control_floor = day_control_floor(day)
    eq = earthquake_trials(day)
    others = [r for r in day.trials if not any(r is e for e in eq)]
    rows: list[dict[str, object]] = []
    for r in [*eq, *others]:
        if r.kinematics is None or r.simulation is None:
            continue
        k, s = r.kinematics, r.simulation
        p = trial_peaks(r, control_floor)
        n = min(k.rel_disp_m.shape[1], s.rel_disp_m.shape[1])
        for i in range(n):
            floor = i + 1
            pe = p[(p["floor"] == floor) & (p["source"] == "exp")].iloc[0]
            ps = p[(p["floor"] == floor) & (p["source"] == "sim")].iloc[0]
            j_rms_d, j_peak_d = normalised_errors(
                k.t_s, k.rel_disp_m[:, i], s.t_s, s.rel_disp_m[:, i]
            )
            j_rms_a, j_peak_a = normalised_errors(
                k.t_s, k.abs_acc_m_s2[:, i], s.t_s, s.abs_acc_m_s2[:, i]
            )
            rows.append(
                {
                    "trial_id": r.meta.trial_id if r.meta is not None else r.outcome.trial_id,
                    "stem": r.outcome.stem,
                    "kind": r.meta.kind if r.meta is not None else r.outcome.kind,
                    "law": trial_law_name(r),
                    "order": controller_order(r),
                    "floor": floor,
                    "exp_peak_rel_disp_cm": pe["peak_rel_disp_cm"],
                    "sim_peak_rel_disp_cm": ps["peak_rel_disp_cm"],
                    "peak_disp_diff_pct": pct_difference(
                        float(ps["peak_rel_disp_cm"]), float(pe["peak_rel_disp_cm"])
                    ),
                    "exp_peak_abs_acc_g": pe["peak_abs_acc_g"],
                    "sim_peak_abs_acc_g": ps["peak_abs_acc_g"],
                    "peak_acc_diff_pct": pct_difference(
                        float(ps["peak_abs_acc_g"]), float(pe["peak_abs_acc_g"])
                    ),
                    "exp_peak_control_force_kN": pe["peak_control_force_kN"],
                    "sim_peak_control_force_kN": ps["peak_control_force_kN"],
                    "peak_force_diff_pct": pct_difference(
                        float(ps["peak_control_force_kN"]), float(pe["peak_control_force_kN"])
                    ),
                    "exp_rms_rel_disp_cm": pe["rms_rel_disp_cm"],
                    "sim_rms_rel_disp_cm": ps["rms_rel_disp_cm"],
                    "exp_rms_abs_acc_g": pe["rms_abs_acc_g"],
                    "sim_rms_abs_acc_g": ps["rms_abs_acc_g"],
                    "J_rms_disp": j_rms_d,
                    "J_peak_disp": j_peak_d,
                    "J_rms_acc": j_rms_a,
                    "J_peak_acc": j_peak_a,
                }
            )
    df = pd.DataFrame(rows, columns=list(ERRORS_COLUMNS))
    df["order"] = df["order"].astype("Int64")
    df["floor"] = df["floor"].astype("int64")
    for c in ERRORS_COLUMNS[6:]:
        df[c] = df[c].astype("float64")
    return df.reset_index(drop=True)


@last_day_cached
def day_law_advantage(day: DayReportInput) -> pd.DataFrame:
    """:func:`~pipeline.compare.advantage_over_lqr.modified_law_advantage` of the day's
    :func:`table1`, made once per day (``margin_over_lqr.csv``, the day page's rows and
    ``summary.json`` ask: :func:`~pipeline.compare.peaks.last_day_cached`)."""
    return modified_law_advantage(table1(day))


#: The peaks whose intervals give the expected agreement of experiment and simulation.
_AGREEMENT_VALUES = ("peak_rel_disp_cm", "peak_abs_acc_g", "peak_control_force_kN")


@last_day_cached
def propagated_uncertainty(day: DayReportInput) -> dict[str, Any]:
    """The identified model's uncertainty carried into Table 1 (``summary.json``
    ``model.propagated_uncertainty``, docs/outputs.md), JSON-ready: how the intervals
    are made (the draws, their seed, the interval), the expected exp-vs-sim agreement
    per peak (the intervals' half-widths in % of the simulated value: median and
    largest over the simulated cells), whether each experiment's value lies in its
    simulated interval (counts per value), and every simulated cell's interval.
    Made once per day (the index page and ``summary.json`` ask:
    :func:`~pipeline.compare.peaks.last_day_cached`; a shallow copy, not to be changed)."""
    t1 = table1(day)
    draws = [
        r.simulation.model_draws
        for r in day.trials
        if r.simulation is not None and r.simulation.model_draws is not None
    ]
    sim = t1[t1["source"] == "sim"]
    exp = t1[t1["source"] == "exp"].set_index(["stem", "floor"])
    agreement: dict[str, Any] = {}
    for v in _AGREEMENT_VALUES:
        half = ((sim[f"{v}_hi"] - sim[f"{v}_lo"]) / 2.0 / sim[v].abs() * 100.0).astype(float)
        half = half[np.isfinite(half)]
        agreement[v] = {
            "median_half_width_pct": float(half.median()) if len(half) else None,
            "max_half_width_pct": float(half.max()) if len(half) else None,
            "n_cells": len(half),
        }
    inside: dict[str, dict[str, int]] = {}
    cells = []
    for rec in sim.to_dict("records"):
        key = (rec["stem"], rec["floor"])
        cell: dict[str, Any] = {"stem": rec["stem"], "floor": int(rec["floor"])}
        for v in INTERVAL_VALUES:
            lo, hi = rec[f"{v}_lo"], rec[f"{v}_hi"]
            if not (np.isfinite(lo) and np.isfinite(hi)):
                continue
            cell[v] = {"sim": float(rec[v]), "lo": float(lo), "hi": float(hi)}
            e = float(exp.loc[key, v]) if key in exp.index else float("nan")
            if np.isfinite(e):
                cell[v]["exp"] = e
                count = inside.setdefault(v, {"inside": 0, "outside": 0})
                count["inside" if lo <= e <= hi else "outside"] += 1
        if len(cell) > 2:
            cells.append(cell)
    return {
        "method": "each earthquake trial re-simulated with models drawn from the identified "
        "parameters' covariance (model.parameter_covariance: correlated draws, seeded)",
        "n_draws": int(draws[0].rel_disp_m.shape[0]) if draws else 0,
        "seed": int(draws[0].seed) if draws else None,
        "interval": f"simulated value +- {INTERVAL_SIGMAS:g} sample standard deviations of "
        "the value over the draws",
        "expected_agreement": agreement,
        "exp_in_sim_interval": inside,
        "cells": cells,
    }
