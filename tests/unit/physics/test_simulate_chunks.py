"""The loop simulated a chunk of steps at a time (pipeline.physics.simulate.ChunkedLoop)
and re-simulation's chunked interpolation onto the output instants
(pipeline.resimulate._on_output_grid) give the whole run's numbers bit for bit."""

from __future__ import annotations

import types

import numpy as np
import pytest

from pipeline import resimulate as rs
from pipeline.data import SAMPLE_DTYPE
from pipeline.physics.control import BangBang, LinearFeedback, NoControl, design_lqr
from pipeline.physics.design import energy_Q
from pipeline.physics.simulate import (
    ActuatorDynamics,
    ChunkedLoop,
    DigitalController,
    LoopPlant,
    direct_force_plant,
    held_control,
    physical_outputs,
    result_from_loop,
    simulate_loop,
    tendon_plant,
    with_analog_velocity,
)
from pipeline.physics.structure import NOMINAL_RIG

CTRL = DigitalController(rate_hz=500.0, delay_samples=1, substeps=2)


def _plants() -> list[tuple[LoopPlant, object, float]]:
    frame = NOMINAL_RIG.frame_model()
    ss = frame.state_space()
    kh = NOMINAL_RIG.tendons.horizontal_stiffness_N_per_m
    lqr = LinearFeedback(K=design_lqr(ss.A, ss.B, energy_Q(frame), 1e-6).K, u_max_N=400.0)
    tendon = tendon_plant(
        frame,
        tendon_horizontal_stiffness_N_per_m=kh,
        command_stiffness_N_per_m=1.05 * kh,
        actuator=ActuatorDynamics(bandwidth_hz=40.0, delay_s=0.004),
    )
    chain = with_analog_velocity(tendon, lowpass_hz=50.0, lowpass_order=2, differentiator_hz=100.0)
    bang = BangBang(b=np.linspace(0.2, 1.0, 6), u_max_N=300.0)
    return [
        (direct_force_plant(frame), NoControl(), 0.0),
        (tendon, lqr, 0.004),
        (chain, bang, 0.004),
    ]


@pytest.mark.parametrize("case", range(3))
@pytest.mark.parametrize("chunk_steps", [1, 7, 1000])
def test_chunks_are_the_rows_of_the_whole_run(case: int, chunk_steps: int) -> None:
    plant, law, delay = _plants()[case]
    w = np.random.default_rng(case).standard_normal(4001)
    whole = simulate_loop(plant, law, w, CTRL, actuator_delay_s=delay, t0_s=0.125)
    sim = result_from_loop(plant, whole)
    loop = ChunkedLoop(
        plant,
        law,
        lambda k0, k1: w[k0 : k1 + 1],
        w.size - 1,
        CTRL,
        actuator_delay_s=delay,
        t0_s=0.125,
        chunk_steps=chunk_steps,
    )
    covered = 0
    for ch in loop.chunks():
        rows = slice(ch.k0, ch.k0 + ch.t_s.size)
        assert ch.k0 == max(covered - 1, 0)
        covered = rows.stop
        for got, want in (
            (ch.t_s, whole.t_s),
            (ch.states, whole.states),
            (ch.cmd_applied, whole.cmd_applied),
            (ch.force_N, whole.force_N),
        ):
            assert np.array_equal(got, want[rows])
        outs = physical_outputs(plant, ch.states, ch.force_N)
        for got, want in zip(
            outs, (sim.rel_disp_m, sim.rel_vel_m_s, sim.abs_acc_m_s2), strict=True
        ):
            assert np.array_equal(got, want[rows])
    assert covered == w.size
    assert np.array_equal(loop.u_ctrl, whole.u_ctrl)
    assert np.array_equal(loop.t_ctrl_s, whole.t_ctrl_s)
    held = held_control(
        loop.t_grid(0, w.size - 1), loop.t_grid(0, 0)[0], loop.u_ctrl, loop.t_ctrl_s
    )
    assert sim.force_cmd_N is not None and np.array_equal(held, sim.force_cmd_N)


@pytest.mark.parametrize("passive", [False, True])
def test_chunked_output_grid_is_the_whole_runs_interpolation(passive: bool) -> None:
    plant, law, delay = _plants()[0 if passive else 1]
    rng = np.random.default_rng(3)
    t_out = np.cumsum(np.full(3001, 1e-3) + rng.uniform(-2e-4, 2e-4, 3001)) - 1e-3
    acc = rng.standard_normal(t_out.size)
    h = CTRL.sim_dt_s
    n_steps = int(np.floor((t_out[-1] - t_out[0]) / h + 1e-9))
    t_grid = t_out[0] + h * np.arange(n_steps + 1)
    whole = simulate_loop(
        plant, law, np.interp(t_grid, t_out, acc), CTRL, actuator_delay_s=delay, t0_s=t_grid[0]
    )
    sim = result_from_loop(plant, whole)
    timing = rs._LoopTiming(CTRL, 500.0, 1, 2, n_steps, float(t_out[0] + h * 0))
    loop = rs._loop(plant, law, timing, lambda t: np.interp(t, t_out, acc), delay)
    loop.chunk_steps = 97
    run = rs._Run(loop, "ideal", passive_force=(0, 1234.5) if passive else None)
    got = rs._on_output_grid(types.SimpleNamespace(stem="s"), t_out, run, ())  # type: ignore[arg-type]

    def on_out(x: np.ndarray) -> np.ndarray:
        if x.ndim == 1:
            return np.interp(t_out, sim.t_s, x)
        return np.column_stack([np.interp(t_out, sim.t_s, x[:, i]) for i in range(x.shape[1])])

    force = -1234.5 * sim.rel_disp_m[:, 0] if passive else sim.control_force_N
    assert sim.force_cmd_N is not None and got.force_cmd_N is not None
    for a, b in (
        (got.rel_disp_m, sim.rel_disp_m),
        (got.rel_vel_m_s, sim.rel_vel_m_s),
        (got.abs_acc_m_s2, sim.abs_acc_m_s2),
        (got.control_force_N, force),
        (got.force_cmd_N, sim.force_cmd_N),
    ):
        # the same float64 values, held in single precision (pipeline.data.SAMPLE_DTYPE)
        assert a.dtype == SAMPLE_DTYPE
        assert np.array_equal(a, on_out(b).astype(SAMPLE_DTYPE))
        assert a.flags.c_contiguous
    assert got.t_s is t_out
