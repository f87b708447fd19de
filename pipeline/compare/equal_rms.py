"""The benchmark criteria at equal RMS control force (simulation).

The day's trials are designed at equal *peak* force, so the criteria of
:mod:`pipeline.compare.benchmark_criteria` compare the laws at that force. At equal
*RMS* force (the benchmark's J6) they are compared here in simulation: for each
modified bang-bang trial with an LQR trial of the same record, LQR is re-tuned on the
identified loop until its RMS control force equals the modified law's simulated one
(:func:`pipeline.physics.design.tune_lqr` with ``statistic="rms"``, the same routine
the equal-peak design tunes R with; the LQR trial's recorded weight Q, its force
limit, the modified trial's controller timing, command formulation and velocity
chain), driven by the modified trial's measured table acceleration, and its criteria
are normalised by the same simulated uncontrolled trial as the modified law's
(docs/outputs.md, "Benchmark criteria").
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import TYPE_CHECKING

import numpy as np

from pipeline.compare.law_zero import (
    identified_loop_case,
    loop_job_inputs,
    measured_ground,
    resimulated_chain,
)
from pipeline.compare.peaks import (
    day_job_values,
    earthquake_trials,
    find_reference,
    same_block,
    start_day_jobs,
)
from pipeline.data import DayReportInput, SimulationResult, TrialResult, shown_control_force_N
from pipeline.physics.control import PAPER_FORMULATION
from pipeline.physics.design import tune_lqr
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.recorded_controller import command_formulation
from pipeline.physics.simulate import VelocityChain
from pipeline.response import response_rows

if TYPE_CHECKING:
    from pipeline.identify.model_choice import StartItems

log = logging.getLogger(__name__)

__all__ = ["EqualRmsPair", "equal_rms_pairs", "lqr_at_rms_force", "start_equal_rms"]


@dataclasses.dataclass(frozen=True)
class EqualRmsPair:
    """A modified-law trial, the LQR trial whose weight was re-tuned, and LQR's
    simulation at the modified law's RMS force (a :class:`TrialResult` of the LQR
    trial's metadata with that simulation and no kinematics)."""

    modified: TrialResult
    lqr: TrialResult
    lqr_at_rms: TrialResult
    target_rms_force_N: float


def _response_rms(values: np.ndarray, t_s: np.ndarray) -> float:
    v = np.asarray(values, dtype=float)[response_rows(t_s)]
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v * v))) if v.size else math.nan


@dataclasses.dataclass(frozen=True)
class _RmsJob:
    """One LQR search, as sent to a worker: the day's model
    (:func:`~pipeline.compare.law_zero.loop_job_inputs`), both trials' records, the
    modified trial's measured table acceleration and velocity chain, the target RMS
    force (N)."""

    day: DayReportInput
    modified: TrialResult
    lqr: TrialResult
    ground: GroundMotion
    chain: VelocityChain | None
    target_rms_force_N: float


def _rms_job(day: DayReportInput, modified: TrialResult, lqr: TrialResult) -> _RmsJob:
    """The inputs of :func:`lqr_at_rms_force`'s search; ``ValueError`` when a record is
    missing."""
    model, c, q = day.model, modified.controller, lqr.controller
    kin, sim = modified.kinematics, modified.simulation
    if model is None or c is None or q is None or kin is None or sim is None:
        raise ValueError("equal RMS force needs the model, both controller records and "
                         "the modified trial's kinematics and simulation")  # fmt: skip
    if q.Q is None:
        raise ValueError(f"{lqr.outcome.stem}: the LQR record has no weight Q to re-tune with")
    target = _response_rms(shown_control_force_N(sim), sim.t_s)
    model_day, records = loop_job_inputs(day, modified)
    return _RmsJob(model_day, records, loop_job_inputs(day, lqr)[1], measured_ground(modified),
                   resimulated_chain(sim), target)  # fmt: skip


def _lqr_run(job: _RmsJob) -> SimulationResult:
    """LQR re-tuned to the job's RMS force and simulated in the modified trial's
    identified loop (its control force the tendon's, the piston's beside it under the
    paper's formulation; the LQR trial's stem)."""
    model, c, q = job.day.model, job.modified.controller, job.lqr.controller
    assert model is not None and c is not None and q is not None and q.Q is not None
    k_h = float(model.tendon_horizontal_stiffness_N_per_m)
    formulation = command_formulation(c)
    case = identified_loop_case(job.day, job.ground, job.modified, job.chain)
    law = tune_lqr(
        case, np.asarray(q.Q, float), job.target_rms_force_N, u_max_N=q.u_max_N, statistic="rms"
    )
    run = case.run(law)
    cf = model.control_floor - 1
    if formulation == PAPER_FORMULATION:  # the run gives the piston's force; keep both
        piston = np.asarray(run.control_force_N, float)
        tendon = piston - k_h * np.asarray(run.rel_disp_m)[:, cf]
        run = dataclasses.replace(run, control_force_N=tendon, piston_force_N=piston)
    return dataclasses.replace(run, stem=job.lqr.outcome.stem)


def _lqr_run_or_error(job: _RmsJob) -> SimulationResult | str:
    """:func:`_lqr_run`, or why LQR could not be re-tuned (its error's text)."""
    try:
        return _lqr_run(job)
    except (ValueError, RuntimeError) as exc:
        return str(exc)


def _pair(
    modified: TrialResult, lqr: TrialResult, job: _RmsJob, run: SimulationResult
) -> EqualRmsPair:
    result = TrialResult(outcome=lqr.outcome, meta=lqr.meta, controller=lqr.controller,
                         simulation=run, rig=lqr.rig)  # fmt: skip
    return EqualRmsPair(modified, lqr, result, job.target_rms_force_N)


def lqr_at_rms_force(day: DayReportInput, modified: TrialResult, lqr: TrialResult) -> EqualRmsPair:
    """LQR re-tuned (its R) to the modified trial's simulated RMS control force (the
    force Table 1 shows, over the response window), simulated in the modified trial's
    identified loop (module docstring). ``ValueError`` when a record is missing."""
    job = _rms_job(day, modified, lqr)
    return _pair(modified, lqr, job, _lqr_run(job))


def _pairs_to_tune(day: DayReportInput) -> list[tuple[TrialResult, TrialResult, _RmsJob | str]]:
    """Every modified bang-bang trial (simulated, with an uncontrolled reference) with
    the first LQR trial of its block, in Table 1's order, and its search's inputs (or
    why there are none)."""
    if day.model is None:
        return []
    trials = earthquake_trials(day)
    out: list[tuple[TrialResult, TrialResult, _RmsJob | str]] = []
    for r in trials:
        if r.meta is None or r.meta.control_law != "modified_bang_bang":
            continue
        if r.simulation is None or find_reference(day, r) is None:
            continue
        lqr = next((x for x in trials if x.meta is not None and x.meta.control_law == "lqr"
                    and same_block(x, r) and x.controller is not None), None)  # fmt: skip
        if lqr is None:
            continue
        try:
            out.append((r, lqr, _rms_job(day, r, lqr)))
        except (ValueError, RuntimeError) as exc:
            out.append((r, lqr, str(exc)))
    return out


#: The kind of the equal-RMS searches' jobs (:func:`~pipeline.compare.peaks.start_day_jobs`).
_JOBS = "equal_rms"


def start_equal_rms(day: DayReportInput, start: StartItems) -> None:
    """Start the day's LQR searches (one job per modified trial) with ``start`` (on a
    run's workers), for :func:`equal_rms_pairs` to collect."""
    jobs = [job for _, _, job in _pairs_to_tune(day) if isinstance(job, _RmsJob)]
    start_day_jobs(day, _JOBS, _lqr_run_or_error, jobs, start)


def equal_rms_pairs(day: DayReportInput) -> list[EqualRmsPair]:
    """:func:`lqr_at_rms_force` for every modified bang-bang trial (simulated, with an
    uncontrolled reference) and the first LQR trial of its block, in Table 1's order;
    a trial whose LQR cannot be re-tuned is left out (logged). The searches are those
    :func:`start_equal_rms` started for the day (on a run's workers), else run here."""
    todo = _pairs_to_tune(day)
    jobs = [job for _, _, job in todo if isinstance(job, _RmsJob)]
    runs = iter(day_job_values(day, _JOBS, _lqr_run_or_error, jobs))
    out = []
    for r, lqr, job in todo:
        run = next(runs) if isinstance(job, _RmsJob) else job
        if isinstance(run, str):
            log.warning("%s: no LQR at its RMS force: %s", r.outcome.stem, run)
        else:
            assert isinstance(job, _RmsJob)
            out.append(_pair(r, lqr, job, run))
    return out
