"""The benchmark criteria at equal RMS force (pipeline.compare.equal_rms): LQR re-tuned
to each modified law's simulated RMS force, J6 then equal by construction."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.compare import benchmark_criteria
from pipeline.compare.equal_rms import equal_rms_pairs
from pipeline.data import shown_control_force_N
from pipeline.physics.design import acceleration_Q
from pipeline.physics.models import frame_model
from pipeline.response import response_rows
from tests.builders.results import make_day_input


def _rms(sim) -> float:
    f = np.asarray(shown_control_force_N(sim), float)[response_rows(sim.t_s)]
    return float(np.sqrt(np.mean(f * f)))


@pytest.mark.parametrize("formulation", ["paper", "brace_cancelling"])
def test_lqr_at_each_modified_laws_rms_force(formulation: str) -> None:
    day = make_day_input().day
    Q = acceleration_Q(frame_model(day.model))
    trials = tuple(
        dataclasses.replace(r, controller=dataclasses.replace(
            r.controller, Q=Q, extra={"command_formulation": formulation}))
        if r.controller is not None else r
        for r in day.trials
    )  # fmt: skip
    day = dataclasses.replace(day, trials=trials)
    pairs = equal_rms_pairs(day)
    modified = [r for r in day.trials if r.meta.control_law == "modified_bang_bang"
                and r.simulation is not None]  # fmt: skip
    assert [p.modified.outcome.stem for p in pairs] == [r.outcome.stem for r in modified]
    for p in pairs:
        assert p.lqr.meta.control_law == "lqr" and p.lqr_at_rms.simulation is not None
        assert _rms(p.lqr_at_rms.simulation) == pytest.approx(p.target_rms_force_N, rel=1e-3)
        assert p.target_rms_force_N == pytest.approx(_rms(p.modified.simulation), rel=1e-12)
    crit = benchmark_criteria(day)
    rms_rows = crit[crit["normalisation"] == "equal_rms"]
    assert len(rms_rows) == 2 * len(pairs) and (rms_rows["source"] == "sim").all()
    for matched, rows in rms_rows.groupby("force_matched_to"):
        assert sorted(rows["law"]) == ["lqr", "modified_bang_bang"]
        j6 = rows["J6"].to_numpy()
        assert j6[0] == pytest.approx(j6[1], rel=1e-3)
        # the modified law's equal-RMS row is its equal-peak simulated row
        peak = crit[(crit["normalisation"] == "equal_peak") & (crit["trial_id"] == matched)
                    & (crit["source"] == "sim")]  # fmt: skip
        mine = rows[rows["law"] == "modified_bang_bang"]
        cols = [f"J{i}" for i in range(1, 11)]
        np.testing.assert_allclose(mine[cols].to_numpy(), peak[cols].to_numpy(), rtol=1e-12)
    assert (crit[crit["normalisation"] == "equal_peak"]["force_matched_to"] == "").all()


def test_no_pairs_without_an_lqr_weight() -> None:
    """The synthetic day's LQR records carry no Q: nothing to re-tune, no rows."""
    day = make_day_input().day
    assert equal_rms_pairs(day) == []
    assert (benchmark_criteria(day)["normalisation"] == "equal_peak").all()


def test_searches_started_on_a_worker_process_are_collected_with_the_same_bits() -> None:
    """The LQR searches started for a day on a worker process (pickled there and back)
    are the ones the report's day collects (the same model, trials and settings): the
    same pairs, their simulations equal to the bit to those computed here."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from pipeline.compare.equal_rms import start_equal_rms
    from pipeline.run.executors import ProcessExecutor
    from pipeline.run.jobs import executor_start

    day = make_day_input().day
    Q = acceleration_Q(frame_model(day.model))
    trials = tuple(
        dataclasses.replace(r, controller=dataclasses.replace(r.controller, Q=Q))
        if r.controller is not None else r
        for r in day.trials
    )  # fmt: skip
    day = dataclasses.replace(day, trials=trials)
    here = equal_rms_pairs(dataclasses.replace(day))
    waits: list[int] = []
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")) as pool:
        start = executor_start(ProcessExecutor(pool, 1))

        def counted(fn, items):
            values = start(fn, items)
            return lambda: waits.append(len(items)) or values()

        start_equal_rms(day, counted)
        got = equal_rms_pairs(dataclasses.replace(day, validation={"x": 1}))
    assert waits == [len(here)] and len(here) == 2
    for a, b in zip(got, here, strict=True):
        assert a.modified is b.modified and a.lqr is b.lqr
        assert a.target_rms_force_N == b.target_rms_force_N
        sa, sb = a.lqr_at_rms.simulation, b.lqr_at_rms.simulation
        for name in ("t_s", "rel_disp_m", "abs_acc_m_s2", "control_force_N"):
            np.testing.assert_array_equal(getattr(sa, name), getattr(sb, name))
