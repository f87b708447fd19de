"""Statistics of one trial's signals, the order of Table 1's trials, references.

Also what makes a day's comparisons once: the per-day memo :func:`last_day_cached`, a
trial's peaks kept while its result lives (:func:`trial_peaks`), and the report's
simulations started ahead on a run's workers (:func:`start_day_jobs`) and collected
by the report (:func:`day_job_values`). See :mod:`pipeline.compare` for the
definitions.
"""

from __future__ import annotations

import functools
import logging
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
import pandas as pd

from pipeline.data import G_M_S2, DayReportInput, TrialResult, shown_control_force_N
from pipeline.formats.outputs import TABLE1_FLAGS_COLUMN
from pipeline.memory import row_selection
from pipeline.response import j_rms_and_peak, response_rows, response_samples

if TYPE_CHECKING:
    from pipeline.identify.model_choice import StartItems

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
TABLE1_EXTRA_COLUMNS: tuple[str, ...] = ("stem", "name", TABLE1_FLAGS_COLUMN)
FLAGS_COLUMN = TABLE1_FLAGS_COLUMN

#: The simulated values of Table 1 that carry an interval from the model draws, and
#: the interval's columns (``<value>_lo``, ``<value>_hi``), appended after
#: :data:`TABLE1_EXTRA_COLUMNS` (docs/outputs.md).
INTERVAL_VALUES: tuple[str, ...] = (
    "peak_rel_disp_cm",
    "peak_abs_acc_g",
    "peak_control_force_kN",
    "disp_reduction_pct",
    "acc_reduction_pct",
)
TABLE1_INTERVAL_COLUMNS: tuple[str, ...] = tuple(
    f"{v}_{end}" for v in INTERVAL_VALUES for end in ("lo", "hi")
)
#: The interval is the central value +- this many standard deviations of the draws.
INTERVAL_SIGMAS = 2.0

#: Display order of the control laws (the paper's Table 1 order).
LAW_ORDER: tuple[str, ...] = ("none", "lqr", "bang_bang", "modified_bang_bang")

SOURCES: tuple[str, ...] = ("exp", "sim")


def any_marked(rows: pd.DataFrame) -> bool:
    """Whether any of Table 1's ``rows`` carries a mark in its flags column (NaN, as read
    back from CSV, or ``""`` when clean)."""
    return any(not pd.isna(x) and str(x) != "" for x in rows[FLAGS_COLUMN].tolist())


_R = TypeVar("_R")


def last_day_cached(fn: Callable[[DayReportInput], _R]) -> Callable[[DayReportInput], _R]:
    """``fn(day)`` computed once for the last day asked (the report and ``summary.json``
    ask several times for a day's Table 1, its marks, peaks, errors, law-zero
    references, margin costs and propagated uncertainty): held by a weak reference, so
    the day is not kept alive; a pandas result or a dict is handed out as a (shallow)
    copy."""
    last: list[tuple[weakref.ref, _R]] = []

    @functools.wraps(fn)
    def cached(day: DayReportInput) -> _R:
        if not (last and last[0][0]() is day):
            last[:] = [(weakref.ref(day), fn(day))]
        out = last[0][1]
        if isinstance(out, dict):
            return dict(out)  # type: ignore[return-value]
        return out.copy() if isinstance(out, pd.DataFrame) else out

    return cached


@dataclass(frozen=True)
class _StartedJobs:
    """Jobs started for a day: weak references to its model and trials (the day they
    were planned from), its settings, and the callable that waits for the values."""

    refs: tuple[weakref.ref, ...]
    settings: dict[str, Any]
    values: Callable[[], list[Any]]

    def of(self, day: DayReportInput) -> bool:
        """Whether ``day`` has the planning day's model, trials (the same objects, in
        order) and settings: the jobs' inputs are then ``day``'s."""
        now = (day.model, *day.trials)
        return (
            len(now) == len(self.refs)
            and all(ref() is x for ref, x in zip(self.refs, now, strict=True))
            and dict(day.settings) == self.settings
        )


_STARTED: dict[str, _StartedJobs] = {}


def start_day_jobs(
    day: DayReportInput, kind: str, fn: Callable[[Any], Any], jobs: Sequence[Any], start: StartItems
) -> None:
    """Start ``fn`` over ``jobs`` (the day's jobs of one ``kind``, planned from ``day``)
    with ``start``, for :func:`day_job_values` to collect (the last day's of each kind
    are kept: weak references to the day's objects, the pending values)."""
    _STARTED.pop(kind, None)
    if day.model is None or not jobs:
        return
    refs = tuple(weakref.ref(x) for x in (day.model, *day.trials))
    _STARTED[kind] = _StartedJobs(refs, dict(day.settings), start(fn, list(jobs)))


def day_job_values(
    day: DayReportInput, kind: str, fn: Callable[[Any], Any], jobs: Sequence[Any]
) -> list[Any]:
    """``[fn(job) for job in jobs]``: the values :func:`start_day_jobs` started for
    ``day``'s inputs (the same model and trial objects, the same settings), else (none
    started, another day's, or one failed) computed here. The started values are handed
    out once."""
    started = _STARTED.pop(kind, None)
    if started is not None and started.of(day):
        try:
            values = started.values()
        except Exception as exc:  # a lost worker: the same work here
            log.warning("%s: the started jobs failed (%s); computing them here", kind, exc)
        else:
            if len(values) == len(jobs):
                return values
    return [fn(job) for job in jobs]


@dataclass(frozen=True)
class SignalStats:
    """Peak and RMS of one floor's (or the control force's) signal over ``t >= 0``."""

    peak: float
    rms: float


def finite_samples(values: np.ndarray) -> np.ndarray:
    """The finite samples of ``values``: the array itself where all are (no copy)."""
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v)
    return v if bool(ok.all()) else v[ok]


def _stats(values: np.ndarray) -> SignalStats:
    v = finite_samples(values)
    if v.size == 0:
        return SignalStats(peak=float("nan"), rms=float("nan"))
    return SignalStats(peak=float(np.max(np.abs(v))), rms=float(np.sqrt(np.mean(v * v))))


def pct_difference(sim: float, exp: float) -> float:
    """``(sim - exp) / exp`` in %; NaN when either is not finite or ``exp`` is 0."""
    if not (np.isfinite(sim) and np.isfinite(exp)) or exp == 0.0:
        return float("nan")
    return (sim - exp) / exp * 100.0


def reduction_pct(value: float, ref: float) -> float:
    """The reduction of ``value`` against the reference ``ref`` in %, ``(ref - value) /
    ref``; NaN when either is not finite or ``ref`` is 0."""
    if not (np.isfinite(value) and np.isfinite(ref)) or ref == 0.0:
        return float("nan")
    return (ref - value) / ref * 100.0


#: Samples per block of :func:`_interp`.
_INTERP_BLOCK = 1 << 16


def _interp(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """``np.interp(x, xp, fp)`` block by block of ``x`` (the same values: each is
    interpolated on its own; no full-length temporaries beside the result)."""
    fp = np.ascontiguousarray(fp)
    out = np.empty(x.shape, dtype=float)
    for s in range(0, x.size, _INTERP_BLOCK):
        out[s : s + _INTERP_BLOCK] = np.interp(x[s : s + _INTERP_BLOCK], xp, fp)
    return out


def normalised_errors(
    t_exp_s: np.ndarray, exp: np.ndarray, t_sim_s: np.ndarray, sim: np.ndarray
) -> tuple[float, float]:
    """The benchmark's normalised errors ``(J_rms, J_peak)`` of one signal.

    ``J_rms = RMS(sim - exp) / RMS(exp)`` and ``J_peak = max|sim - exp| / max|exp|`` over
    the experiment samples with ``t >= 0`` inside the simulated span, the simulation
    interpolated linearly onto ``t_exp_s`` when the time bases differ; NaN when there are
    none or the experiment's signal is zero.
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
        inside = None
    else:
        ok = np.isfinite(t_sim_s) & np.isfinite(sim)
        n_ok = int(ok.sum())
        if n_ok < 2:
            return float("nan"), float("nan")
        # copies only where needed: all finite and in time order (the usual case) is
        # the simulation as it is (a stable sort of sorted times keeps their order)
        ts, ss = (t_sim_s, sim) if n_ok == ok.size else (t_sim_s[ok], sim[ok])
        del ok
        if not bool(np.all(ts[1:] >= ts[:-1])):
            order = np.argsort(ts, kind="stable")
            ts, ss = ts[order], ss[order]
            del order
        sim_on_exp = _interp(t_exp_s, ts, ss)
        inside = (t_exp_s >= ts[0]) & (t_exp_s <= ts[-1])
        del ts, ss
    keep = response_samples(t_exp_s) & np.isfinite(exp)
    keep &= np.isfinite(sim_on_exp)
    if inside is not None:
        keep &= inside
        del inside
    if not keep.any():
        return float("nan"), float("nan")
    sel = row_selection(keep)  # one run: views, no copies
    del keep
    return j_rms_and_peak(exp[sel], sim_on_exp[sel])


def day_control_floor(day: DayReportInput) -> int:
    """The day's control floor (1-based): the identified model's, else the settings'."""
    if day.model is not None:
        return int(day.model.control_floor)
    return int(day.settings.get("control_floor", 1))


def day_shows_piston_force(day: DayReportInput) -> bool:
    """Whether Table 1's control force is the piston's ``k_h x_a`` (the paper's command
    formulation): every earthquake trial with kinematics has it
    (:attr:`~pipeline.data.Kinematics.piston_force_N`), and there is one."""
    kins = [r.kinematics for r in earthquake_trials(day) if r.kinematics is not None]
    return bool(kins) and all(k.piston_force_N is not None for k in kins)


def controller_order(result: TrialResult) -> int | None:
    """The order of the trial's modified bang-bang law, None for other laws."""
    if result.controller is not None and result.controller.order is not None:
        return int(result.controller.order)
    return None


def trial_law_name(result: TrialResult) -> str:
    """The name of the trial's control law (``"none"`` uncontrolled), from its metadata
    or, for a trial that could not be read, its outcome."""
    if result.meta is not None:
        return result.meta.control_law
    return result.outcome.law


def source_signals(result: TrialResult, source: str) -> tuple[np.ndarray, ...] | None:
    """``(t_s, rel_disp_m, abs_acc_m_s2, control_force_N)`` of one source, or None; the
    force the tables show (:func:`~pipeline.data.shown_control_force_N`: the piston's
    ``k_h x_a`` under the paper's command formulation)."""
    obj = result.kinematics if source == "exp" else result.simulation
    if obj is None:
        return None
    return obj.t_s, obj.rel_disp_m, obj.abs_acc_m_s2, shown_control_force_N(obj)


PEAK_AND_RMS_COLUMNS = (
    "peak_rel_disp_cm",
    "peak_abs_acc_g",
    "peak_control_force_kN",
    "rms_rel_disp_cm",
    "rms_abs_acc_g",
    "rms_control_force_kN",
)


#: :func:`trial_peaks` by ``(id(result), control_floor)``: a weak reference to the
#: result (its entry dropped with it) and its table.
_TRIAL_PEAKS: dict[tuple[int, int], tuple[weakref.ref, pd.DataFrame]] = {}


def trial_peaks(result: TrialResult, control_floor: int = 1) -> pd.DataFrame:
    """Peaks and RMS values of one trial, one row per (floor, source): columns ``floor,
    source`` and :data:`PEAK_AND_RMS_COLUMNS`. A source without data (no kinematics, no
    simulation) has no rows; the force columns are NaN but on ``control_floor`` (1-based).
    Computed once per trial result (Table 1, the errors, the margin cost and the
    law-zero rows all ask; kept while the result lives) and handed out as a copy.
    """
    key = (id(result), int(control_floor))
    hit = _TRIAL_PEAKS.get(key)
    if hit is None or hit[0]() is not result:
        ref = weakref.ref(result, functools.partial(_drop_trial_peaks, key))
        hit = (ref, _trial_peaks(result, control_floor))
        _TRIAL_PEAKS[key] = hit
    return hit[1].copy()


def _drop_trial_peaks(key: tuple[int, int], dead: weakref.ref) -> None:
    """Forget a dead result's peaks (not a newer result's under the same id)."""
    hit = _TRIAL_PEAKS.get(key)
    if hit is not None and hit[0] is dead:
        del _TRIAL_PEAKS[key]


def _trial_peaks(result: TrialResult, control_floor: int) -> pd.DataFrame:
    rows: list[dict[str, object]] = []
    for source in SOURCES:
        sig = source_signals(result, source)
        if sig is None:
            continue
        t_s, disp_m, acc_m_s2, force_n = sig
        mask = response_rows(t_s)
        # in the dtype they are held in; each column converted by _stats (float64)
        disp, acc = np.asarray(disp_m), np.asarray(acc_m_s2)
        if disp.ndim != 2 or disp.shape[0] != t_s.shape[0] or acc.shape != disp.shape:
            raise ValueError(
                f"trial {result.outcome.stem!r} ({source}): rel_disp_m {disp.shape} and "
                f"abs_acc_m_s2 {acc.shape} must be (n_samples={t_s.shape[0]}, n_stories)"
            )
        f_stats = _stats(np.asarray(force_n)[mask])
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
    return pd.DataFrame(rows, columns=["floor", "source", *PEAK_AND_RMS_COLUMNS])


def _is_earthquake(result: TrialResult, with_failed: bool = False) -> bool:
    """An earthquake trial with kinematics (a trial whose later stages failed still has
    its experiment's peaks; its ``sim`` rows have no values); ``with_failed``: also one
    without (it failed before: every cell without a value)."""
    return (
        result.meta is not None
        and result.meta.kind == "earthquake"
        and (with_failed or result.kinematics is not None)
    )


def _law_rank(law: str) -> int:
    return LAW_ORDER.index(law) if law in LAW_ORDER else len(LAW_ORDER)


def earthquake_trials(day: DayReportInput, with_failed: bool = False) -> list[TrialResult]:
    """The day's earthquake trials with kinematics in the paper's Table 1 order
    (``with_failed``: those without kinematics too, as Table 1 lists them).

    Blocks of excitation (in order of first appearance) and scale (in order of first
    appearance), then law (none, LQR, bang-bang, modified bang-bang by order), then
    the day's order.
    """
    trials = [r for r in day.trials if _is_earthquake(r, with_failed)]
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
        order = controller_order(r)
        return (block, _law_rank(r.meta.control_law), order if order is not None else -1, pos)

    return [r for _, r in sorted(enumerate(trials), key=sort_key)]


def same_block(a: TrialResult, b: TrialResult) -> bool:
    """Whether two trials played the same record at the same scale (one block of Table 1)."""
    assert a.meta is not None and b.meta is not None
    return a.meta.excitation == b.meta.excitation and bool(
        np.isclose(a.meta.excitation_scale, b.meta.excitation_scale, rtol=1e-9)
    )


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
        if r.meta.control_law == "none" and same_block(r, result):
            return r
    return None


def repeat_key(r: TrialResult) -> tuple[object, ...]:
    """The repeat group of an earthquake trial with metadata: its block and its
    ``repeat_of``; a trial without the key is a group of its own (its stem): runs are
    grouped only where the records say so, never by their likeness (a fault's copy of
    a trial, or a rerun after a repair, is not silently averaged with it)."""
    assert r.meta is not None
    block = (r.meta.excitation, f"{float(r.meta.excitation_scale):.9g}")
    if r.meta.repeat_of:
        return (*block, "repeat_of", r.meta.repeat_of)
    return (*block, "trial", r.outcome.stem)


def repeat_groups(trials: Sequence[TrialResult]) -> list[tuple[TrialResult, ...]]:
    """The trials (with metadata) as repeat groups, each in the trials' order, the
    groups in the order of their first trial."""
    groups: dict[tuple[object, ...], list[TrialResult]] = {}
    for r in trials:
        if r.meta is not None:
            groups.setdefault(repeat_key(r), []).append(r)
    return [tuple(g) for g in groups.values()]


def reference_group(day: DayReportInput, result: TrialResult) -> tuple[TrialResult, ...]:
    """The uncontrolled trials whose mean response is the baseline of ``result``'s
    reductions: the first (in run order) repeat group of uncontrolled earthquake trials
    with kinematics of its block; ``()`` for an uncontrolled trial or when there is none.
    Its first trial is :func:`~pipeline.compare.peaks.find_reference`'s."""
    if result.meta is None or result.meta.control_law == "none":
        return ()
    candidates = [
        r
        for r in day.trials
        if r is not result
        and r.meta is not None
        and r.meta.kind == "earthquake"
        and r.kinematics is not None
        and r.meta.control_law == "none"
        and same_block(r, result)
    ]
    groups = repeat_groups(candidates)
    return groups[0] if groups else ()


def no_reference_reason(day: DayReportInput, result: TrialResult) -> str:
    """Why a controlled trial has no reference: none of its block, or it failed."""
    for r in day.trials:
        if r is not result and _is_earthquake(r, True) and same_block(r, result):
            assert r.meta is not None
            if r.meta.control_law == "none":
                return f"uncontrolled reference {r.meta.trial_id} failed"
    return "no uncontrolled trial of this excitation and scale"


def default_n_floors(day: DayReportInput) -> int:
    """Floors of a trial without kinematics: the model's, else the day's largest."""
    if day.model is not None:
        return int(np.asarray(day.model.masses_kg).size)
    n = [r.kinematics.n_stories for r in day.trials if r.kinematics is not None]
    return max(n) if n else 3


def peak_records(day: DayReportInput, r: TrialResult, control_floor: int) -> list[dict]:
    """One record per (floor, source) of a Table 1 trial: its peaks (NaN for a source
    without data)."""
    got = {
        (int(rec["floor"]), str(rec["source"])): rec
        for rec in trial_peaks(r, control_floor).to_dict("records")
    }
    n = r.kinematics.n_stories if r.kinematics is not None else default_n_floors(day)
    nan = {k: float("nan") for k in PEAK_AND_RMS_COLUMNS}
    return [
        {"floor": f, "source": src, **{k: got.get((f, src), nan)[k] for k in PEAK_AND_RMS_COLUMNS}}
        for src in SOURCES
        for f in range(1, n + 1)
    ]


def _draw_values(r: TrialResult, control_floor: int) -> dict[str, np.ndarray] | None:
    """A trial's peaks per model draw in Table 1's units: ``(n_draws, n_floors)`` for
    displacement (cm) and acceleration (g), ``(n_draws,)`` force (kN); None without
    draws."""
    sim = r.simulation
    d = None if sim is None else sim.model_draws
    if d is None:
        return None
    return {
        "peak_rel_disp_cm": np.asarray(d.rel_disp_m, float) * 100.0,
        "peak_abs_acc_g": np.asarray(d.abs_acc_m_s2, float) / G_M_S2,
        "peak_control_force_kN": np.asarray(d.control_force_N, float) / 1000.0,
    }


def _reduction_draws(value: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Per draw, the reduction in % of ``value`` against the same draw's ``ref``."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return (ref - value) / ref * 100.0


def _mean_draws(refs: Sequence[TrialResult], control_floor: int) -> dict[str, np.ndarray] | None:
    """The reference trials' peaks per model draw, averaged over the trials draw by draw
    (the baseline of a reduction, :func:`reference_group`); None unless every one has
    draws of one shape."""
    draws = [_draw_values(q, control_floor) for q in refs]
    if not draws or any(d is None for d in draws):
        return None
    first = draws[0]
    assert first is not None
    if any(d is None or d[k].shape != first[k].shape for d in draws for k in first):
        return None
    return {k: np.mean([d[k] for d in draws if d is not None], axis=0) for k in first}


def interval_records(
    r: TrialResult, refs: Sequence[TrialResult], central: dict, control_floor: int
) -> dict[str, float]:
    """The interval of one ``sim`` row's Table 1 values (``central``: the row, with its
    ``floor``): each value +- :data:`INTERVAL_SIGMAS` sample standard deviations of the
    same value over the model draws (:attr:`~pipeline.data.SimulationResult.model_draws`;
    a reduction pairs each draw of the trial with the same draw of its baseline, the
    mean of the reference trials ``refs``, :func:`reference_group`). NaN where the trial
    (or for a reduction a reference) has no draws, or the central value is NaN."""
    out = {c: float("nan") for c in TABLE1_INTERVAL_COLUMNS}
    draws = _draw_values(r, control_floor)
    if central.get("source") != "sim" or draws is None:
        return out
    i = int(central["floor"]) - 1
    per_value: dict[str, np.ndarray] = {
        "peak_rel_disp_cm": draws["peak_rel_disp_cm"][:, i],
        "peak_abs_acc_g": draws["peak_abs_acc_g"][:, i],
    }
    if int(central["floor"]) == control_floor:
        per_value["peak_control_force_kN"] = draws["peak_control_force_kN"]
    ref_draws = _mean_draws(refs, control_floor)
    if (
        ref_draws is not None
        and ref_draws["peak_rel_disp_cm"].shape == draws["peak_rel_disp_cm"].shape
    ):
        per_value["disp_reduction_pct"] = _reduction_draws(
            draws["peak_rel_disp_cm"][:, i], ref_draws["peak_rel_disp_cm"][:, i]
        )
        per_value["acc_reduction_pct"] = _reduction_draws(
            draws["peak_abs_acc_g"][:, i], ref_draws["peak_abs_acc_g"][:, i]
        )
    for name, vals in per_value.items():
        c = float(central.get(name, float("nan")))
        if not np.isfinite(c) or vals.size < 2 or not np.all(np.isfinite(vals)):
            continue
        half = INTERVAL_SIGMAS * float(np.std(vals, ddof=1))
        out[f"{name}_lo"], out[f"{name}_hi"] = c - half, c + half
    return out
