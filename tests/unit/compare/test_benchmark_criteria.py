"""The benchmark criteria J1-J10 (pipeline.compare.benchmark_criteria) against the
analytic answers of the synthetic day (tests/builders/results.py: in-phase 1 Hz sines
over four periods, so every peak and RMS ratio is a ratio of amplitudes)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pipeline.compare import CRITERIA_COLUMNS, benchmark_criteria
from pipeline.data import G_M_S2
from pipeline.report.html import criteria_blocks
from tests.builders.results import make_day_input, make_model

K_H = float(make_model().tendon_horizontal_stiffness_N_per_m)
W_N = 3 * 981.0 * G_M_S2


def _day():
    """The synthetic day, each velocity the derivative of its displacement over the
    response window (the builder's np.gradient also spans the pre-start step at t = 0,
    a velocity spike no physical record has)."""
    day = make_day_input().day

    def smooth(obj):
        if obj is None:
            return None
        t, x = obj.t_s, obj.rel_disp_m
        on = t >= 0
        vel = np.zeros_like(x)
        vel[on] = np.gradient(x[on], t[on], axis=0)
        return replace(obj, rel_vel_m_s=vel)

    trials = tuple(
        replace(r, kinematics=smooth(r.kinematics), simulation=smooth(r.simulation))
        for r in day.trials
    )
    return replace(day, trials=trials)


def _row(df, trial_id: str, source: str):
    rows = df[(df["trial_id"] == trial_id) & (df["source"] == source)]
    assert len(rows) == 1
    return rows.iloc[0]


def test_criteria_of_the_lqr_trial_are_the_amplitude_ratios():
    df = benchmark_criteria(_day())
    assert tuple(df.columns) == CRITERIA_COLUMNS
    r = _row(df, "T03", "exp")  # LQR (0.3, 0.6, 1.2) cm against T02 (0.5, 1.0, 2.0) cm
    assert r["reference_trial_id"] == "T02"
    # drifts (0.3, 0.3, 0.6) against (0.5, 0.5, 1.0) cm: peak and RMS ratios 0.6
    assert r["J1"] == pytest.approx(0.6, rel=1e-9)
    assert r["J2"] == pytest.approx(0.6, rel=1e-9)
    assert r["J3"] == pytest.approx(0.3 / 0.4, rel=1e-9)
    assert r["J4"] == pytest.approx(0.3 / 0.4, rel=1e-9)
    assert r["J5"] == pytest.approx(1000.0 / W_N, rel=1e-9)
    assert r["J6"] == pytest.approx(1000.0 / np.sqrt(2) / W_N, rel=1e-9)
    # no /actuator/disp: the piston's displacement through the tendons, x_1 + f / k_h
    assert r["stroke_source"] == "force/k_h"
    y_m = 0.003 + 1000.0 / K_H
    assert r["J7"] == pytest.approx(y_m / 0.02, rel=1e-9)
    assert r["J8"] == pytest.approx(y_m / 0.02, rel=1e-9)
    # power f dy/dt = (F Y w / 2) sin(2wt), against v0 = 0.02 w: F Y / (2 x 0.02 W);
    # np.gradient's central difference at 200 Hz is within 2e-4 of the derivative
    assert r["J9"] == pytest.approx(1000.0 * y_m / (2 * 0.02 * W_N), rel=1e-3)
    assert r["J10"] == pytest.approx(1000.0 * y_m / (2 * 0.02 * W_N), rel=1e-3)


def test_simulation_is_normalised_by_the_simulated_reference():
    df = benchmark_criteria(_day())
    # T03's simulation is the experiment shifted by pi/10 (factor 1), T02's is x 1.1
    r = _row(df, "T03", "sim")
    assert r["J3"] == pytest.approx(0.3 / (0.4 * 1.1), rel=1e-9)


def test_only_controlled_trials_with_a_reference_and_data():
    df = benchmark_criteria(_day())
    # T08 (scale 0.25 of the tricky record) has no uncontrolled trial; T09 failed;
    # T08 has no simulation either: none of them has rows; uncontrolled trials have none
    assert set(df["trial_id"]) == {"T03", "T04", "T05", "T07"}
    assert (df.groupby("trial_id").size() == 2).all()


def test_no_model_no_rows():
    df = benchmark_criteria(replace(_day(), model=None))
    assert df.empty and tuple(df.columns) == CRITERIA_COLUMNS


def test_day_page_blocks_one_table_per_record():
    blocks = criteria_blocks(benchmark_criteria(_day()))
    assert blocks[0]["record"] == "El Centro 1940 N-S x 0.25"
    assert len(blocks) == 2
    assert blocks[0]["frame"]["columns"][:4] == ["trial_id", "law", "order", "source"]
    assert len(blocks[0]["frame"]["rows"]) == 6  # T03, T04, T05 x exp, sim
