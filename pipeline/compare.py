"""Compare stage: peak tables, reductions and experiment-versus-simulation errors.

Every number the report shows (HTML, CSV, LaTeX) comes from the DataFrames built here;
the report only formats them.

Definitions (all over the trial's own time base, ``t >= 0`` only: the quiet pre-start
samples are not part of the response):

* peak relative displacement (cm) per floor: ``max |x_i(t)|``;
* peak absolute acceleration (g) per floor: ``max |x_i''(t) + x_g''(t)| / g``;
* peak control force (kN): ``max |u(t)|`` of the control force, which acts on the
  control floor (``IdentifiedModel.control_floor``, default 1); it is reported on the
  control floor's rows only (the paper's Table 1 layout) and is NaN on the others;
* RMS values: ``sqrt(mean(s(t)^2))`` over the same samples;
* reduction (%) = ``(r_ref - r) / r_ref * 100``, with ``r_ref`` the same peak of the
  uncontrolled trial (law ``none``, kind ``earthquake``) of the same excitation and
  excitation scale, same source (``exp`` or ``sim``), same floor. When several such
  trials exist the first one (with kinematics) in the day's order is the reference. An
  uncontrolled trial has no reduction (NaN), nor has a trial with no reference;
* experiment-versus-simulation difference (%) = ``(sim - exp) / exp * 100``;
* the normalised time-history errors of the real-time hybrid simulation benchmark, per
  floor and signal ``s`` (displacement, acceleration), with the simulation interpolated
  linearly onto the experiment's time base where the two differ (experiment samples
  outside the simulated time span are left out)::

      J_rms  = RMS(s_sim - s_exp) / RMS(s_exp)
      J_peak = max |s_sim - s_exp| / max |s_exp|

Non-finite samples (lost data) are left out of every statistic.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.data import G_M_S2, DayReportInput, TrialResult

log = logging.getLogger(__name__)

#: The columns of ``table1.csv`` (docs/outputs.md), in order.
TABLE1_COLUMNS: tuple[str, ...] = (
    "trial_id",
    "excitation",
    "excitation_scale",
    "law",
    "order",
    "floor",
    "source",
    "peak_rel_disp_cm",
    "peak_abs_acc_g",
    "peak_control_force_kN",
    "disp_reduction_pct",
    "acc_reduction_pct",
)
#: Extra identification columns appended after :data:`TABLE1_COLUMNS`.
TABLE1_EXTRA_COLUMNS: tuple[str, ...] = ("stem", "name")

#: Display order of the control laws (the paper's Table 1 order).
LAW_ORDER: tuple[str, ...] = ("none", "lqr", "bang_bang", "modified_bang_bang")

SOURCES: tuple[str, ...] = ("exp", "sim")


@dataclass(frozen=True)
class SignalStats:
    """Peak and RMS of one floor's (or the control force's) signal over ``t >= 0``."""

    peak: float
    rms: float


def _stats(values: np.ndarray) -> SignalStats:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return SignalStats(peak=float("nan"), rms=float("nan"))
    return SignalStats(peak=float(np.max(np.abs(v))), rms=float(np.sqrt(np.mean(v * v))))


def _response_mask(t_s: np.ndarray) -> np.ndarray:
    return np.asarray(t_s, dtype=float) >= 0.0


def _pct_diff(sim: float, exp: float) -> float:
    if not (np.isfinite(sim) and np.isfinite(exp)) or exp == 0.0:
        return float("nan")
    return (sim - exp) / exp * 100.0


def _reduction(value: float, ref: float) -> float:
    if not (np.isfinite(value) and np.isfinite(ref)) or ref == 0.0:
        return float("nan")
    return (ref - value) / ref * 100.0


def normalised_errors(
    t_exp_s: np.ndarray, exp: np.ndarray, t_sim_s: np.ndarray, sim: np.ndarray
) -> tuple[float, float]:
    """The benchmark's normalised errors ``(J_rms, J_peak)`` of one signal.

    Parameters
    ----------
    t_exp_s, exp
        The experiment's time base (s) and signal.
    t_sim_s, sim
        The simulation's time base (s) and signal; interpolated linearly onto
        ``t_exp_s`` when the time bases differ.

    Returns
    -------
    tuple of float
        ``J_rms = RMS(sim - exp) / RMS(exp)`` and ``J_peak = max|sim - exp| / max|exp|``
        over the experiment samples with ``t >= 0`` inside the simulated span; NaN when
        there are none or the experiment's signal is zero.
    """
    t_exp_s = np.asarray(t_exp_s, dtype=float)
    exp = np.asarray(exp, dtype=float)
    t_sim_s = np.asarray(t_sim_s, dtype=float)
    sim = np.asarray(sim, dtype=float)
    if t_exp_s.shape != exp.shape or t_sim_s.shape != sim.shape:
        raise ValueError(
            f"normalised_errors: time base and signal shapes differ "
            f"(exp {t_exp_s.shape} vs {exp.shape}, sim {t_sim_s.shape} vs {sim.shape})"
        )
    if t_sim_s.shape == t_exp_s.shape and np.array_equal(t_sim_s, t_exp_s):
        sim_on_exp = sim
        inside = np.ones(t_exp_s.shape, dtype=bool)
    else:
        ok = np.isfinite(t_sim_s) & np.isfinite(sim)
        if ok.sum() < 2:
            return float("nan"), float("nan")
        ts, ss = t_sim_s[ok], sim[ok]
        order = np.argsort(ts, kind="stable")
        ts, ss = ts[order], ss[order]
        sim_on_exp = np.interp(t_exp_s, ts, ss)
        inside = (t_exp_s >= ts[0]) & (t_exp_s <= ts[-1])
    keep = inside & (t_exp_s >= 0.0) & np.isfinite(exp) & np.isfinite(sim_on_exp)
    if not keep.any():
        return float("nan"), float("nan")
    e = exp[keep]
    d = sim_on_exp[keep] - e
    rms_e = float(np.sqrt(np.mean(e * e)))
    peak_e = float(np.max(np.abs(e)))
    j_rms = float(np.sqrt(np.mean(d * d))) / rms_e if rms_e > 0 else float("nan")
    j_peak = float(np.max(np.abs(d))) / peak_e if peak_e > 0 else float("nan")
    return j_rms, j_peak


def _control_floor(day: DayReportInput) -> int:
    if day.model is not None:
        return int(day.model.control_floor)
    return int(day.settings.get("control_floor", 1))


def _order(result: TrialResult) -> int | None:
    if result.controller is not None and result.controller.order is not None:
        return int(result.controller.order)
    return None


def _law(result: TrialResult) -> str:
    if result.meta is not None:
        return result.meta.control_law
    return result.outcome.law


def _signals(result: TrialResult, source: str) -> tuple[np.ndarray, ...] | None:
    """``(t_s, rel_disp_m, abs_acc_m_s2, control_force_N)`` of one source, or None."""
    obj = result.kinematics if source == "exp" else result.simulation
    if obj is None:
        return None
    return obj.t_s, obj.rel_disp_m, obj.abs_acc_m_s2, obj.control_force_N


def trial_peaks(result: TrialResult, control_floor: int = 1) -> pd.DataFrame:
    """Peaks and RMS values of one trial, one row per (floor, source).

    Parameters
    ----------
    result
        The trial; a source without data (no kinematics, no simulation) has no rows.
    control_floor
        1-based floor the control force acts on; the force columns are NaN elsewhere.

    Returns
    -------
    pandas.DataFrame
        Columns ``floor, source, peak_rel_disp_cm, peak_abs_acc_g,
        peak_control_force_kN, rms_rel_disp_cm, rms_abs_acc_g, rms_control_force_kN``.
    """
    rows: list[dict[str, object]] = []
    for source in SOURCES:
        sig = _signals(result, source)
        if sig is None:
            continue
        t_s, disp_m, acc_m_s2, force_n = sig
        mask = _response_mask(t_s)
        disp = np.asarray(disp_m, dtype=float)
        acc = np.asarray(acc_m_s2, dtype=float)
        if disp.ndim != 2 or disp.shape[0] != t_s.shape[0] or acc.shape != disp.shape:
            raise ValueError(
                f"trial {result.outcome.stem!r} ({source}): rel_disp_m {disp.shape} and "
                f"abs_acc_m_s2 {acc.shape} must be (n_samples={t_s.shape[0]}, n_stories)"
            )
        f_stats = _stats(np.asarray(force_n, dtype=float)[mask])
        for i in range(disp.shape[1]):
            floor = i + 1
            d = _stats(disp[mask, i])
            a = _stats(acc[mask, i])
            on_cf = floor == control_floor
            rows.append(
                {
                    "floor": floor,
                    "source": source,
                    "peak_rel_disp_cm": d.peak * 100.0,
                    "peak_abs_acc_g": a.peak / G_M_S2,
                    "peak_control_force_kN": f_stats.peak / 1000.0 if on_cf else np.nan,
                    "rms_rel_disp_cm": d.rms * 100.0,
                    "rms_abs_acc_g": a.rms / G_M_S2,
                    "rms_control_force_kN": f_stats.rms / 1000.0 if on_cf else np.nan,
                }
            )
    return pd.DataFrame(
        rows,
        columns=[
            "floor",
            "source",
            "peak_rel_disp_cm",
            "peak_abs_acc_g",
            "peak_control_force_kN",
            "rms_rel_disp_cm",
            "rms_abs_acc_g",
            "rms_control_force_kN",
        ],
    )


def _is_earthquake(result: TrialResult) -> bool:
    """An earthquake trial with kinematics (a trial whose later stages failed still has
    its experiment's peaks; its ``sim`` rows are missing)."""
    return (
        result.meta is not None
        and result.meta.kind == "earthquake"
        and result.kinematics is not None
    )


def _law_rank(law: str) -> int:
    return LAW_ORDER.index(law) if law in LAW_ORDER else len(LAW_ORDER)


def earthquake_trials(day: DayReportInput) -> list[TrialResult]:
    """The day's earthquake trials with kinematics in the paper's Table 1 order.

    Blocks of excitation (in order of first appearance) and scale (in order of first
    appearance), then law (none, LQR, bang-bang, modified bang-bang by order), then
    the day's order.
    """
    trials = [r for r in day.trials if _is_earthquake(r)]
    block_keys: list[tuple[str, float]] = []
    for r in trials:
        assert r.meta is not None
        key = (r.meta.excitation, float(r.meta.excitation_scale))
        if key not in block_keys:
            block_keys.append(key)

    def sort_key(item: tuple[int, TrialResult]) -> tuple[int, int, int, int]:
        pos, r = item
        assert r.meta is not None
        block = block_keys.index((r.meta.excitation, float(r.meta.excitation_scale)))
        order = _order(r)
        return (block, _law_rank(r.meta.control_law), order if order is not None else -1, pos)

    return [r for _, r in sorted(enumerate(trials), key=sort_key)]


def find_reference(day: DayReportInput, result: TrialResult) -> TrialResult | None:
    """The uncontrolled trial the reductions of ``result`` are measured against.

    The first earthquake trial with kinematics and law ``none`` of the same excitation and
    excitation scale; ``None`` for an uncontrolled trial itself or when there is none.
    """
    if result.meta is None or result.meta.control_law == "none":
        return None
    for r in day.trials:
        if not _is_earthquake(r) or r is result:
            continue
        assert r.meta is not None
        if (
            r.meta.control_law == "none"
            and r.meta.excitation == result.meta.excitation
            and np.isclose(r.meta.excitation_scale, result.meta.excitation_scale, rtol=1e-9)
        ):
            return r
    return None


def peaks_table(day: DayReportInput) -> pd.DataFrame:
    """Peaks, RMS values and reductions of every earthquake trial, floor and source.

    The columns of :func:`table1` followed by ``stem, name``, the RMS values
    (``rms_rel_disp_cm, rms_abs_acc_g, rms_control_force_kN``) and ``reference_stem``
    (the uncontrolled trial used for the reductions, empty where none).
    """
    control_floor = _control_floor(day)
    peaks = {id(r): trial_peaks(r, control_floor) for r in day.trials if _is_earthquake(r)}
    rows: list[dict[str, object]] = []
    for r in earthquake_trials(day):
        assert r.meta is not None
        ref = find_reference(day, r)
        ref_df = peaks[id(ref)] if ref is not None else None
        for rec in peaks[id(r)].to_dict("records"):
            ref_disp = ref_acc = float("nan")
            if ref_df is not None:
                m = ref_df[(ref_df["floor"] == rec["floor"]) & (ref_df["source"] == rec["source"])]
                if len(m):
                    ref_disp = float(m["peak_rel_disp_cm"].iloc[0])
                    ref_acc = float(m["peak_abs_acc_g"].iloc[0])
            rows.append(
                {
                    "trial_id": r.meta.trial_id,
                    "excitation": r.meta.excitation,
                    "excitation_scale": float(r.meta.excitation_scale),
                    "law": r.meta.control_law,
                    "order": _order(r),
                    "floor": int(rec["floor"]),
                    "source": rec["source"],
                    "peak_rel_disp_cm": rec["peak_rel_disp_cm"],
                    "peak_abs_acc_g": rec["peak_abs_acc_g"],
                    "peak_control_force_kN": rec["peak_control_force_kN"],
                    "disp_reduction_pct": _reduction(float(rec["peak_rel_disp_cm"]), ref_disp),
                    "acc_reduction_pct": _reduction(float(rec["peak_abs_acc_g"]), ref_acc),
                    "stem": r.outcome.stem,
                    "name": r.meta.name,
                    "rms_rel_disp_cm": rec["rms_rel_disp_cm"],
                    "rms_abs_acc_g": rec["rms_abs_acc_g"],
                    "rms_control_force_kN": rec["rms_control_force_kN"],
                    "reference_stem": ref.outcome.stem if ref is not None else "",
                }
            )
    columns = [
        *TABLE1_COLUMNS,
        *TABLE1_EXTRA_COLUMNS,
        "rms_rel_disp_cm",
        "rms_abs_acc_g",
        "rms_control_force_kN",
        "reference_stem",
    ]
    df = pd.DataFrame(rows, columns=columns)
    df["order"] = df["order"].astype("Int64")
    df["floor"] = df["floor"].astype("int64")
    for c in columns:
        if c.endswith(("_cm", "_g", "_kN", "_pct")) or c == "excitation_scale":
            df[c] = df[c].astype("float64")
    return df.reset_index(drop=True)


def table1(day: DayReportInput) -> pd.DataFrame:
    """The day's Table 1: one row per (earthquake trial, floor, source).

    Parameters
    ----------
    day
        The processed day. Only earthquake trials with kinematics appear (also one
        whose later stages failed); the ``sim`` rows only where it was re-simulated.

    Returns
    -------
    pandas.DataFrame
        Columns ``trial_id, excitation, excitation_scale, law, order, floor, source,
        peak_rel_disp_cm, peak_abs_acc_g, peak_control_force_kN, disp_reduction_pct,
        acc_reduction_pct, stem, name`` (``order`` nullable integer, NaN where a
        value does not exist), rows in the paper's order (see
        :func:`earthquake_trials`), then ``exp`` before ``sim``, floors ascending.
    """
    df = peaks_table(day)
    return df[[*TABLE1_COLUMNS, *TABLE1_EXTRA_COLUMNS]].copy()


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


def errors_table(day: DayReportInput) -> pd.DataFrame:
    """Experiment-versus-simulation errors per trial and floor.

    Every trial (any kind) with both kinematics and a simulation has one row per floor.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`ERRORS_COLUMNS`: the peaks of both sources, their differences
        ``(sim - exp) / exp * 100`` (the force on the control floor's row only), RMS
        values, and the normalised errors ``J_rms``, ``J_peak`` of the displacement and
        acceleration histories (see the module docstring).
    """
    control_floor = _control_floor(day)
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
                    "law": _law(r),
                    "order": _order(r),
                    "floor": floor,
                    "exp_peak_rel_disp_cm": pe["peak_rel_disp_cm"],
                    "sim_peak_rel_disp_cm": ps["peak_rel_disp_cm"],
                    "peak_disp_diff_pct": _pct_diff(
                        float(ps["peak_rel_disp_cm"]), float(pe["peak_rel_disp_cm"])
                    ),
                    "exp_peak_abs_acc_g": pe["peak_abs_acc_g"],
                    "sim_peak_abs_acc_g": ps["peak_abs_acc_g"],
                    "peak_acc_diff_pct": _pct_diff(
                        float(ps["peak_abs_acc_g"]), float(pe["peak_abs_acc_g"])
                    ),
                    "exp_peak_control_force_kN": pe["peak_control_force_kN"],
                    "sim_peak_control_force_kN": ps["peak_control_force_kN"],
                    "peak_force_diff_pct": _pct_diff(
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


def trial_rows(df: pd.DataFrame, stems: Sequence[str]) -> pd.DataFrame:
    """The rows of a table built here that belong to the given trial stems."""
    return df[df["stem"].isin(list(stems))]
