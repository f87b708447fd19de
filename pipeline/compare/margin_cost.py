r"""What the gain-margin design costs in reduction (issue 22).

A day's modified laws may be designed with a small-signal gain margin (the lab's
``[controller] min_gain_margin``; the ``controller`` record's ``design_gain_margin``):
alpha is raised above Eq. 17's bound (:func:`pipeline.physics.design.margin_alpha`),
which lowers the law's gain. :func:`margin_design_cost` says what that costs: per
modified-law repeat group (:func:`~pipeline.compare.peaks.repeat_groups`: one per
record, law and order, not per run) whose record has a ``design_gain_margin`` > 0, its
first trial's loop is rebuilt as re-simulation ran it (:func:`identified_loop_case`:
the identified model, the trial's controller timing, command formulation, command
stiffness and velocity chain, :func:`~pipeline.compare.law_zero.resimulated_chain`,
driven by its measured table acceleration), and the law is simulated twice there:

* as designed (the recorded alpha and ``u_max``);
* with Eq. 17's alpha, the fixed point :math:`\alpha = \max|v| / \sqrt 2` of
  :func:`~pipeline.physics.design.design_alpha`, and ``u_max`` re-tuned
  (:func:`~pipeline.physics.design.tune_u_max`, from a guess: a few Brent steps, to
  :data:`U_MAX_RTOL`) until the simulated peak control force (the one Table 1 shows:
  the piston's under the paper's formulation) equals the trial's re-simulated one.

Both runs' peaks give reductions against Table 1's simulated baseline (the mean of the
block's uncontrolled reference group, :func:`~pipeline.compare.peaks.reference_group`),
on the top floor and floor 1; the cost of the margin is the difference, in points
(Eq. 17's minus the design's: positive, the reduction the margin gives up). The
identified loop's gain margin at Eq. 17's design is loop health's at the recorded law
scaled by the ratio of the two laws' small-signal gains ``u_max / alpha`` (the loop is
linear in it, :func:`pipeline.physics.loop.small_signal_gain`): below 1, the margin is
what keeps the loop stable. docs/outputs.md, "The cost of the gain-margin design".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from pipeline.compare.law_zero import (
    identified_loop_case,
    loop_job_inputs,
    measured_ground,
    resimulated_chain,
)
from pipeline.compare.peaks import (
    day_control_floor,
    day_job_values,
    earthquake_trials,
    last_day_cached,
    peak_records,
    reduction_pct,
    reference_group,
    repeat_groups,
    start_day_jobs,
)
from pipeline.compare.repeats import baseline_records
from pipeline.data import G_M_S2, DayReportInput, SimulationResult, TrialResult
from pipeline.physics.control import ModifiedBangBang
from pipeline.physics.design import tune_u_max
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.recorded_controller import controller_law, design_gain_margin
from pipeline.physics.simulate import VelocityChain

if TYPE_CHECKING:
    from pipeline.identify.model_choice import StartItems

__all__ = [
    "ALPHA_XTOL",
    "MARGIN_COST_COLUMNS",
    "U_MAX_RTOL",
    "margin_design_cost",
    "start_margin_cost",
]

#: The relative tolerance of Eq. 17's re-tuned ``u_max`` (its peak force then meets
#: the target to about as much).
U_MAX_RTOL = 1e-3

#: The tolerance of Eq. 17's alpha at each step, in ``log10 alpha`` (2.3e-4 relative).
ALPHA_XTOL = 1e-4

#: The columns of :func:`margin_design_cost` (docs/outputs.md).
MARGIN_COST_COLUMNS: tuple[str, ...] = (
    "excitation",
    "excitation_scale",
    "order",
    "stem",
    "n_runs",
    "floor",
    "design_gain_margin",
    "alpha_design",
    "alpha_eq17",
    "u_max_design_kN",
    "u_max_eq17_kN",
    "resim_peak_force_kN",
    "design_peak_force_kN",
    "eq17_peak_force_kN",
    "gain_margin_design",
    "gain_margin_eq17",
    "eq17_unstable",
    "disp_reduction_design_pct",
    "disp_reduction_eq17_pct",
    "disp_cost_pts",
    "acc_reduction_design_pct",
    "acc_reduction_eq17_pct",
    "acc_cost_pts",
    "error",
)


def _peaks(sim: SimulationResult, floor: int) -> tuple[float, float]:
    """Peak relative displacement (cm) and absolute acceleration (g) of one floor."""
    i = floor - 1
    return (float(np.max(np.abs(sim.rel_disp_m[:, i]))) * 100.0,
            float(np.max(np.abs(sim.abs_acc_m_s2[:, i]))) / G_M_S2)  # fmt: skip


def _peak_force_kN(sim: SimulationResult) -> float:
    return float(np.max(np.abs(np.asarray(sim.control_force_N, float)))) / 1e3


def _wanted(day: DayReportInput, r: TrialResult) -> bool:
    """A modified-law trial with a design margin, a simulation and kinematics."""
    c = r.controller
    return (
        day.model is not None
        and c is not None
        and c.law == "modified_bang_bang"
        and r.simulation is not None
        and r.kinematics is not None
        and design_gain_margin(c) > 0
    )


@dataclass(frozen=True)
class _GroupJob:
    """The simulations of one repeat group (its first trial's loop), as sent to a
    worker: the day's model (:func:`loop_job_inputs`), the trial's records, its
    measured table acceleration and velocity chain, the target peak force (kN) and the
    floors whose peaks are wanted."""

    day: DayReportInput
    trial: TrialResult
    ground: GroundMotion
    chain: VelocityChain | None
    target_kN: float
    floors: tuple[int, ...]


def _group_job(day: DayReportInput, group: Sequence[TrialResult]) -> _GroupJob:
    r = group[0]
    assert r.simulation is not None
    cf = day_control_floor(day)
    sim_rows = [x for x in peak_records(day, r, cf) if x["source"] == "sim"]
    target_kN = next(float(x["peak_control_force_kN"]) for x in sim_rows if x["floor"] == cf)
    model_day, trial = loop_job_inputs(day, r)
    return _GroupJob(model_day, trial, measured_ground(r), resimulated_chain(r.simulation),
                     target_kN, tuple(dict.fromkeys((len(sim_rows), 1))))  # fmt: skip


def _group_simulations(job: _GroupJob) -> dict[str, Any]:
    """The group's loop run with the law as designed and with Eq. 17's alpha at the
    target force (module docstring): their peak forces (kN), the floors' peaks
    (:func:`_peaks`), Eq. 17's law, or ``error`` (why it could not be made)."""
    assert job.trial.controller is not None
    law = controller_law(job.trial.controller)
    assert isinstance(law, ModifiedBangBang)
    case = identified_loop_case(job.day, job.ground, job.trial, job.chain)
    designed = case.run(law)
    out: dict[str, Any] = {
        "design_peak_force_kN": _peak_force_kN(designed),
        "design_peaks": {f: _peaks(designed, f) for f in job.floors},
    }
    try:
        # at Eq. 17's alpha the law reaches about u_max: the target is the guess
        tuned = tune_u_max(
            case,
            law,
            job.target_kN * 1e3,
            u_max_guess_N=job.target_kN * 1e3,
            rtol=U_MAX_RTOL,
            alpha_xtol=ALPHA_XTOL,
        )
        assert isinstance(tuned, ModifiedBangBang)
        eq17 = case.run(tuned)
        out.update(tuned=tuned, eq17_peak_force_kN=_peak_force_kN(eq17),
                   eq17_peaks={f: _peaks(eq17, f) for f in job.floors})  # fmt: skip
    except ValueError as exc:
        out["error"] = str(exc)
    return out


def _group_rows(
    day: DayReportInput, group: Sequence[TrialResult], job: _GroupJob, sims: dict[str, Any]
) -> list[dict[str, object]]:
    """The rows (top floor, floor 1) of one repeat group, from its first trial and its
    simulations (:func:`_group_simulations` of ``job``)."""
    r = group[0]
    assert r.meta is not None and r.controller is not None
    cf = day_control_floor(day)
    law = controller_law(r.controller)
    assert isinstance(law, ModifiedBangBang)
    refs = baseline_records([peak_records(day, q, cf) for q in reference_group(day, r)])
    gm = math.nan if r.loop_health is None else float(r.loop_health.gain_margin)
    base: dict[str, object] = {
        "excitation": r.meta.excitation,
        "excitation_scale": float(r.meta.excitation_scale),
        "order": int(law.order),
        "stem": r.outcome.stem,
        "n_runs": len(group),
        "design_gain_margin": design_gain_margin(r.controller),
        "alpha_design": float(law.alpha),
        "u_max_design_kN": float(law.u_max_N) / 1e3,
        "resim_peak_force_kN": job.target_kN,
        "gain_margin_design": gm,
        "error": sims.get("error", ""),
        "design_peak_force_kN": sims["design_peak_force_kN"],
    }
    tuned = sims.get("tuned")
    if tuned is not None:
        base.update({
            "alpha_eq17": float(tuned.alpha), "u_max_eq17_kN": float(tuned.u_max_N) / 1e3,
            "eq17_peak_force_kN": sims["eq17_peak_force_kN"],
            # the loop is linear in the law's small-signal gain u_max / alpha
            "gain_margin_eq17": gm * (law.u_max_N / law.alpha) / (tuned.u_max_N / tuned.alpha),
        })  # fmt: skip
    for key in ("alpha_eq17", "u_max_eq17_kN", "eq17_peak_force_kN", "gain_margin_eq17"):
        base.setdefault(key, math.nan)
    g17 = float(base["gain_margin_eq17"])  # type: ignore[arg-type]
    base["eq17_unstable"] = bool(math.isfinite(g17) and g17 < 1.0)
    rows = []
    for floor in job.floors:
        ref = refs.get((floor, "sim"), {})
        ref_d, ref_a = ref.get("peak_rel_disp_cm", math.nan), ref.get("peak_abs_acc_g", math.nan)
        d_des, a_des = sims["design_peaks"][floor]
        d17, a17 = sims["eq17_peaks"][floor] if tuned is not None else (math.nan, math.nan)
        red = {
            "disp_reduction_design_pct": reduction_pct(d_des, ref_d),
            "disp_reduction_eq17_pct": reduction_pct(d17, ref_d),
            "acc_reduction_design_pct": reduction_pct(a_des, ref_a),
            "acc_reduction_eq17_pct": reduction_pct(a17, ref_a),
        }
        red["disp_cost_pts"] = red["disp_reduction_eq17_pct"] - red["disp_reduction_design_pct"]
        red["acc_cost_pts"] = red["acc_reduction_eq17_pct"] - red["acc_reduction_design_pct"]
        row = {**base, "floor": floor, **red}
        rows.append(row)
    return rows


def _groups(day: DayReportInput) -> list[tuple[TrialResult, ...]]:
    """The day's modified-law repeat groups with a design margin (none where the
    settings turn the cost off), in Table 1's order."""
    on = bool(day.settings.get("margin_cost", True))
    return repeat_groups([r for r in earthquake_trials(day) if on and _wanted(day, r)])


#: The kind of the margin cost's jobs (:func:`~pipeline.compare.peaks.start_day_jobs`).
_JOBS = "margin_cost"


def start_margin_cost(day: DayReportInput, start: StartItems) -> None:
    """Start the day's margin-cost simulations (one job per group) with ``start`` (on a
    run's workers), for :func:`margin_design_cost` to collect."""
    start_day_jobs(
        day, _JOBS, _group_simulations, [_group_job(day, g) for g in _groups(day)], start
    )


@last_day_cached
def margin_design_cost(day: DayReportInput) -> pd.DataFrame:
    """The cost of the gain-margin design (module docstring): columns
    :data:`MARGIN_COST_COLUMNS`, one row per modified-law repeat group with a
    ``design_gain_margin`` > 0 and floor (the top floor, then floor 1), groups in
    Table 1's order; ``error`` says why Eq. 17's design could not be made (its values
    NaN). Empty on a day without such groups (Eq. 17's alpha, or no model), and where
    the day's settings turn it off (``margin_cost`` false: ``[report] margin_cost``).
    The groups' simulations are those :func:`start_margin_cost` started for the day
    (on a run's workers), else run here. The last day's is kept (the page and
    ``summary.json`` both ask: :func:`~pipeline.compare.peaks.last_day_cached`)."""
    groups = _groups(day)
    jobs = [_group_job(day, g) for g in groups]
    sims = day_job_values(day, _JOBS, _group_simulations, jobs)
    rows = [
        row for g, j, s in zip(groups, jobs, sims, strict=True) for row in _group_rows(day, g, j, s)
    ]
    return pd.DataFrame(rows, columns=list(MARGIN_COST_COLUMNS))
