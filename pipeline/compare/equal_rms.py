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

import numpy as np

from pipeline.compare.law_zero import identified_loop_case, measured_ground, resimulated_chain
from pipeline.compare.peaks import earthquake_trials, find_reference, same_block
from pipeline.data import DayReportInput, TrialResult, shown_control_force_N
from pipeline.physics.control import PAPER_FORMULATION
from pipeline.physics.design import tune_lqr
from pipeline.physics.recorded_controller import command_formulation
from pipeline.response import response_rows

log = logging.getLogger(__name__)

__all__ = ["EqualRmsPair", "equal_rms_pairs", "lqr_at_rms_force"]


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


def lqr_at_rms_force(day: DayReportInput, modified: TrialResult, lqr: TrialResult) -> EqualRmsPair:
    """LQR re-tuned (its R) to the modified trial's simulated RMS control force (the
    force Table 1 shows, over the response window), simulated in the modified trial's
    identified loop (module docstring). ``ValueError`` when a record is missing."""
    model, c, q = day.model, modified.controller, lqr.controller
    kin, sim = modified.kinematics, modified.simulation
    if model is None or c is None or q is None or kin is None or sim is None:
        raise ValueError("equal RMS force needs the model, both controller records and "
                         "the modified trial's kinematics and simulation")  # fmt: skip
    if q.Q is None:
        raise ValueError(f"{lqr.outcome.stem}: the LQR record has no weight Q to re-tune with")
    target = _response_rms(shown_control_force_N(sim), sim.t_s)
    k_h = float(model.tendon_horizontal_stiffness_N_per_m)
    formulation = command_formulation(c)
    case = identified_loop_case(day, measured_ground(modified), modified, resimulated_chain(sim))
    law = tune_lqr(case, np.asarray(q.Q, float), target, u_max_N=q.u_max_N, statistic="rms")
    run = case.run(law)
    cf = model.control_floor - 1
    if formulation == PAPER_FORMULATION:  # the run gives the piston's force; keep both
        piston = np.asarray(run.control_force_N, float)
        tendon = piston - k_h * np.asarray(run.rel_disp_m)[:, cf]
        run = dataclasses.replace(run, control_force_N=tendon, piston_force_N=piston)
    run = dataclasses.replace(run, stem=lqr.outcome.stem)
    result = TrialResult(outcome=lqr.outcome, meta=lqr.meta, controller=lqr.controller,
                         simulation=run, rig=lqr.rig)  # fmt: skip
    return EqualRmsPair(modified, lqr, result, target)


def equal_rms_pairs(day: DayReportInput) -> list[EqualRmsPair]:
    """:func:`lqr_at_rms_force` for every modified bang-bang trial (simulated, with an
    uncontrolled reference) and the first LQR trial of its block, in Table 1's order;
    a trial whose LQR cannot be re-tuned is left out (logged)."""
    if day.model is None:
        return []
    trials = earthquake_trials(day)
    out = []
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
            out.append(lqr_at_rms_force(day, r, lqr))
        except (ValueError, RuntimeError) as exc:
            log.warning("%s: no LQR at its RMS force: %s", r.outcome.stem, exc)
    return out
