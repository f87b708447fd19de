"""The structural-control benchmark's evaluation criteria, J1-J10, per trial and source.

The ASCE benchmark problems judge a control design by its responses and its control
effort normalised by the uncontrolled structure's (Spencer, Dyke and Deoskar 1998,
"Benchmark problems in structural control", Earthquake Engng Struct. Dyn. 27;
Ohtori, Christenson, Spencer and Dyke 2004, "Benchmark control problems for
seismically excited nonlinear buildings", J. Eng. Mech. 130(4), criteria J1-J14). The
lab's set keeps their normalisations for the linear lab structure, peak and RMS of
each of five quantities (docs/outputs.md, "Benchmark criteria"):

==== ============================== ==========================================
J1   peak story drift               ``max_i max_t |d_i| / max_i max_t |d_i^0|``
J2   RMS story drift                ``max_i ||d_i|| / max_i ||d_i^0||``
J3   peak absolute acceleration     ``max_i max_t |a_i| / max_i max_t |a_i^0|``
J4   RMS absolute acceleration      ``max_i ||a_i|| / max_i ||a_i^0||``
J5   peak control force             ``max_t |f| / W``
J6   RMS control force              ``||f|| / W``
J7   peak actuator stroke           ``max_t |y| / max_i max_t |x_i^0|``
J8   RMS actuator stroke            ``||y|| / max_i ||x_i^0||``
J9   peak control power             ``max_t |f dy/dt| / (max_i max_t |v_i^0| W)``
J10  RMS control power              ``||f dy/dt|| / (max_i ||v_i^0|| W)``
==== ============================== ==========================================

``d_i = x_i - x_(i-1)`` is story ``i``'s drift (``x_0 = 0``: displacements are relative
to the table; the rig record gives no story heights, so the drift is in metres and the
stories are taken as of equal height, which the ratio then does not depend on), ``a_i``
the absolute acceleration, ``x_i``/``v_i`` the relative displacement and velocity,
``f`` the control force, ``y`` the actuator's piston displacement, ``W`` the
structure's weight (the identified masses times g), ``||s||`` the RMS over the
response window (``t >= 0``). A superscript 0 marks the uncontrolled response of the
same excitation and scale (the mean statistics of its uncontrolled repeat group,
:func:`pipeline.compare.peaks.reference_group`; one trial's without repeats), of the same
source: the experiment's criteria are normalised by the measured uncontrolled trials,
the simulation's by the simulated ones. A repeat group's row is the mean of its trials'
criteria. The trials of a day are designed at equal peak
force (the applied tendon force; the piston's under the paper's command formulation),
so J5 is the same for every law of a record by design. At equal RMS force (J6) the
laws are compared in simulation, LQR re-tuned to each modified law's RMS force
(:mod:`pipeline.compare.equal_rms`; ``normalisation`` says which comparison a row
belongs to).

The piston displacement is the measured ``/actuator/disp`` where the trial has it; for
the simulation (and a trial without that channel) it is the displacement that gives
the applied tendon force through the identified tendons, ``y = x_c + F / k_h`` (``F``
the tendon force, ``x_c`` the control floor's displacement), with ``stroke_source``
saying which. Under the paper's command formulation ``f`` is the piston's force
``k_h x_a`` (:func:`pipeline.data.shown_control_force_N`), the force the laws are
designed at: an uncontrolled trial's is about 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from pipeline.compare.equal_rms import equal_rms_pairs
from pipeline.compare.peaks import (
    SOURCES,
    controller_order,
    day_control_floor,
    earthquake_trials,
    finite_samples,
    reference_group,
    repeat_groups,
    source_signals,
    trial_law_name,
)
from pipeline.data import G_M_S2, DayReportInput, TrialResult
from pipeline.response import response_rows

__all__ = [
    "CRITERIA",
    "CRITERIA_COLUMNS",
    "EQUAL_PEAK",
    "EQUAL_RMS",
    "benchmark_criteria",
    "trial_criteria_inputs",
]

#: The criteria (column name, what it is), in order (module docstring).
CRITERIA: tuple[tuple[str, str], ...] = (
    ("J1", "peak story drift"),
    ("J2", "RMS story drift"),
    ("J3", "peak absolute acceleration"),
    ("J4", "RMS absolute acceleration"),
    ("J5", "peak control force / W"),
    ("J6", "RMS control force / W"),
    ("J7", "peak actuator stroke"),
    ("J8", "RMS actuator stroke"),
    ("J9", "peak control power"),
    ("J10", "RMS control power"),
)

#: The columns of ``criteria.csv`` (docs/outputs.md), in order.
CRITERIA_COLUMNS: tuple[str, ...] = (
    "trial_id",
    "stem",
    "excitation",
    "excitation_scale",
    "law",
    "order",
    "source",
    "normalisation",
    "reference_trial_id",
    "force_matched_to",
    "stroke_source",
    *(name for name, _ in CRITERIA),
    "n_runs",
    "run_stems",
)
#: ``normalisation``: the day's trials as run (designed at equal peak force), or
#: LQR re-tuned to a modified law's RMS force (:mod:`pipeline.compare.equal_rms`).
EQUAL_PEAK, EQUAL_RMS = "equal_peak", "equal_rms"


def _peak(values: np.ndarray) -> float:
    v = finite_samples(np.asarray(values, dtype=float))
    return float(np.max(np.abs(v))) if v.size else float("nan")


def _rms(values: np.ndarray) -> float:
    v = finite_samples(np.asarray(values, dtype=float))
    return float(np.sqrt(np.mean(v * v))) if v.size else float("nan")


def _max_over_floors(stat, values_2d: np.ndarray) -> float:
    """``max_i stat(values[:, i])`` over the floors with a value (NaN if none)."""
    per_floor = np.array([stat(values_2d[:, i]) for i in range(values_2d.shape[1])])
    finite = per_floor[np.isfinite(per_floor)]
    return float(finite.max()) if finite.size else float("nan")


def trial_criteria_inputs(
    result: TrialResult, source: str, control_floor: int, k_h_N_per_m: float
) -> dict[str, float | str] | None:
    """The un-normalised statistics the criteria are made of, for one trial and source
    over its response window: ``drift_peak``/``drift_rms`` (m), ``acc_peak``/``acc_rms``
    (m/s^2), ``disp_peak``/``disp_rms`` (m), ``vel_peak``/``vel_rms`` (m/s),
    ``force_peak``/``force_rms`` (N), ``stroke_peak``/``stroke_rms`` (m),
    ``power_peak``/``power_rms`` (W), ``stroke_source`` (``measured`` or ``force/k_h``);
    None for a source without data."""
    sig = source_signals(result, source)
    if sig is None:
        return None
    t_s, disp_m, acc_m_s2, force_n = sig
    obj = result.kinematics if source == "exp" else result.simulation
    assert obj is not None
    mask = response_rows(t_s)
    t = np.asarray(t_s, dtype=float)[mask]
    x = np.asarray(disp_m, dtype=float)[mask]
    v = np.asarray(obj.rel_vel_m_s, dtype=float)[mask]
    a = np.asarray(acc_m_s2, dtype=float)[mask]
    f = np.asarray(force_n, dtype=float)[mask]
    drift = np.diff(np.concatenate([np.zeros((x.shape[0], 1)), x], axis=1), axis=1)
    k = result.kinematics
    measured = k.actuator_disp_m if source == "exp" and k is not None else None
    if measured is not None and np.asarray(measured).ndim == 1:
        stroke = np.asarray(measured, dtype=float)[mask]
        stroke_source = "measured"
    else:
        tendon_f = np.asarray(obj.control_force_N, dtype=float)[mask]
        stroke = x[:, control_floor - 1] + tendon_f / k_h_N_per_m
        stroke_source = "force/k_h"
    stroke_rate = np.gradient(stroke, t) if t.size > 1 else np.full_like(stroke, np.nan)
    power = f * stroke_rate
    return {
        "drift_peak": _max_over_floors(_peak, drift),
        "drift_rms": _max_over_floors(_rms, drift),
        "acc_peak": _max_over_floors(_peak, a),
        "acc_rms": _max_over_floors(_rms, a),
        "disp_peak": _max_over_floors(_peak, x),
        "disp_rms": _max_over_floors(_rms, x),
        "vel_peak": _max_over_floors(_peak, v),
        "vel_rms": _max_over_floors(_rms, v),
        "force_peak": _peak(f),
        "force_rms": _rms(f),
        "stroke_peak": _peak(stroke),
        "stroke_rms": _rms(stroke),
        "power_peak": _peak(power),
        "power_rms": _rms(power),
        "stroke_source": stroke_source,
    }


def _ratio(num: float, den: float) -> float:
    return float(num / den) if np.isfinite(num) and np.isfinite(den) and den > 0 else np.nan


def _criteria(s: dict, ref: dict, weight_N: float) -> dict[str, float]:
    """J1-J10 of one trial's statistics ``s`` against its reference's ``ref``."""
    return {
        "J1": _ratio(s["drift_peak"], ref["drift_peak"]),
        "J2": _ratio(s["drift_rms"], ref["drift_rms"]),
        "J3": _ratio(s["acc_peak"], ref["acc_peak"]),
        "J4": _ratio(s["acc_rms"], ref["acc_rms"]),
        "J5": _ratio(s["force_peak"], weight_N),
        "J6": _ratio(s["force_rms"], weight_N),
        "J7": _ratio(s["stroke_peak"], ref["disp_peak"]),
        "J8": _ratio(s["stroke_rms"], ref["disp_rms"]),
        "J9": _ratio(s["power_peak"], ref["vel_peak"] * weight_N),
        "J10": _ratio(s["power_rms"], ref["vel_rms"] * weight_N),
    }


def _row(r: TrialResult, refs: Sequence[TrialResult], source: str, normalisation: str,
         matched_to: str, s: dict, s0: dict, weight_N: float) -> dict[str, object]:  # fmt: skip
    """One trial's ``criteria.csv`` row: its criteria ``s`` normalised by the statistics
    ``s0`` of its reference group ``refs`` (their ids ``;``-separated)."""
    assert r.meta is not None
    return {
        "trial_id": r.meta.trial_id,
        "stem": r.outcome.stem,
        "excitation": r.meta.excitation,
        "excitation_scale": float(r.meta.excitation_scale),
        "law": trial_law_name(r),
        "order": controller_order(r),
        "source": source,
        "normalisation": normalisation,
        "reference_trial_id": ";".join(q.meta.trial_id for q in refs if q.meta is not None),
        "force_matched_to": matched_to,
        "stroke_source": s["stroke_source"],
        **_criteria(s, s0, weight_N),
    }


def _mean_stats(stats: list[dict[str, float | str]]) -> dict[str, float | str]:
    """The reference group's statistics (:func:`trial_criteria_inputs` of each trial):
    each number's mean over the trials (one trial's as it is)."""
    if len(stats) == 1:
        return stats[0]
    return {k: (float(np.mean([float(x[k]) for x in stats])) if k != "stroke_source"
                else str(stats[0][k])) for k in stats[0]}  # fmt: skip


def _group_row(rows: list[dict[str, object]]) -> dict[str, object]:
    """One repeat group's row of ``criteria.csv``: its first trial's columns, each
    criterion's mean over the trials (finite values), ``n_runs`` and ``run_stems``."""
    out = dict(rows[0])
    if len(rows) > 1:
        for name, _ in CRITERIA:
            v = np.array([float(x[name]) for x in rows])  # type: ignore[arg-type]
            v = v[np.isfinite(v)]
            out[name] = float(v.mean()) if v.size else float("nan")
    out["n_runs"] = len(rows)
    out["run_stems"] = ";".join(str(x["stem"]) for x in rows)
    return out


def _equal_rms_rows(day: DayReportInput, control_floor: int, k_h: float,
                    weight_N: float) -> list[dict[str, object]]:  # fmt: skip
    """Per modified-law trial, its simulated criteria and those of LQR re-tuned to its
    RMS force (:func:`pipeline.compare.equal_rms.equal_rms_pairs`), both against the
    simulated uncontrolled trial."""
    rows: list[dict[str, object]] = []
    for pair in equal_rms_pairs(day):
        refs = reference_group(day, pair.modified)
        assert refs and pair.modified.meta is not None
        s0 = [trial_criteria_inputs(q, "sim", control_floor, k_h) for q in refs]
        if any(x is None for x in s0):
            continue
        base = _mean_stats([x for x in s0 if x is not None])
        matched = pair.modified.meta.trial_id
        for r in (pair.modified, pair.lqr_at_rms):
            s = trial_criteria_inputs(r, "sim", control_floor, k_h)
            if s is not None:
                row = _row(r, refs, "sim", EQUAL_RMS, matched, s, base, weight_N)
                rows.append({**row, "n_runs": 1, "run_stems": r.outcome.stem})
    return rows


def benchmark_criteria(day: DayReportInput) -> pd.DataFrame:
    """J1-J10 (module docstring) of every controlled earthquake repeat group with an
    uncontrolled reference, per source (``normalisation`` :data:`EQUAL_PEAK`, the trials
    as designed and run), then the simulated ones at equal RMS force (:data:`EQUAL_RMS`:
    each modified law and LQR re-tuned to its RMS force, ``force_matched_to`` the
    modified trial): columns :data:`CRITERIA_COLUMNS`, rows in Table 1's order, ``exp``
    before ``sim``. A trial's criteria are normalised by the mean statistics of its
    reference group (:func:`~pipeline.compare.peaks.reference_group`;
    ``reference_trial_id``: their ids, ``;``-separated), and a group's row is the mean
    of its trials' (``n_runs``, ``run_stems``; a trial not repeated: its own). Empty
    (with the columns) without an identified model (``W`` and ``k_h`` come from it)."""
    rows: list[dict[str, object]] = []
    model = day.model
    if model is not None:
        weight_N = float(np.sum(np.asarray(model.masses_kg, dtype=float))) * G_M_S2
        k_h = float(model.tendon_horizontal_stiffness_N_per_m)
        control_floor = day_control_floor(day)
        memo: dict[tuple[str, str], dict[str, float | str] | None] = {}

        def inputs(q: TrialResult, source: str) -> dict[str, float | str] | None:
            key = (q.outcome.stem, source)
            if key not in memo:
                memo[key] = trial_criteria_inputs(q, source, control_floor, k_h)
            return memo[key]

        for group in repeat_groups(earthquake_trials(day)):
            per_source: dict[str, list[dict[str, object]]] = {src: [] for src in SOURCES}
            for r in group:
                refs = reference_group(day, r)
                if not refs or r.meta is None:
                    continue
                for source in SOURCES:
                    s = inputs(r, source)
                    s0 = [inputs(q, source) for q in refs]
                    if s is None or any(x is None for x in s0):
                        continue
                    base = _mean_stats([x for x in s0 if x is not None])
                    per_source[source].append(
                        _row(r, refs, source, EQUAL_PEAK, "", s, base, weight_N)
                    )
            rows += [_group_row(v) for v in per_source.values() if v]
        rows += _equal_rms_rows(day, control_floor, k_h, weight_N)
    df = pd.DataFrame(rows, columns=list(CRITERIA_COLUMNS))
    df["order"] = df["order"].astype("Int64")
    return df
