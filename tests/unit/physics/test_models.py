"""Identified models as physics: conversions, the identified loops, the open-loop
actuator run."""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal

from pipeline.physics.models import (
    frame_model,
    identified_actuator,
    identified_tendon_plant,
    identified_tested_plant,
)
from pipeline.physics.models import tested_model as as_tested_model
from pipeline.physics.simulate import (
    ActuatorDynamics,
    DigitalController,
    LoopPlant,
    command_driven_plant,
    direct_force_plant,
    open_loop_command_on_grid,
    simulate_open_loop_command,
    tendon_plant,
)
from tests.builders.results import make_model


def _assert_same_plant(a: LoopPlant, b: LoopPlant) -> None:
    for name in ("A", "b_cmd", "e_ground", "C_fb", "cmd_from_fb", "force_from_state"):
        assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.cmd_from_u == b.cmd_from_u
    assert a.force_from_cmd == b.force_from_cmd
    assert a.state_names == b.state_names


def test_identified_actuator_is_the_identified_path() -> None:
    model = make_model()
    act = identified_actuator(model)
    assert act == ActuatorDynamics(bandwidth_hz=18.5, delay_s=0.004, gain=model.actuator.gain)


def test_identified_plants_are_the_loops_built_by_hand() -> None:
    model = make_model()
    k_cmd = 560e3
    _assert_same_plant(
        identified_tendon_plant(model, command_stiffness_N_per_m=k_cmd),
        tendon_plant(
            frame_model(model),
            tendon_horizontal_stiffness_N_per_m=model.tendon_horizontal_stiffness_N_per_m,
            command_stiffness_N_per_m=k_cmd,
            actuator=identified_actuator(model),
        ),
    )
    _assert_same_plant(identified_tested_plant(model), direct_force_plant(as_tested_model(model)))


def test_open_loop_command_is_taken_from_rest_and_delayed() -> None:
    t = np.arange(-1.0, 2.0, 0.01)
    cmd = 0.003 + np.where(t >= 0.5, 0.001, 0.0)  # an offset at rest, a step at 0.5 s
    grid = np.arange(0.0, 3.0, 0.005)
    w = open_loop_command_on_grid(t, cmd, grid, 0.1)
    assert_allclose(w[grid < 0.59 - 1e-9], 0.0, atol=1e-15)
    assert_allclose(w[(grid > 0.6 + 1e-9) & (grid < t[-1] + 0.1 - 1e-9)], 0.001, rtol=1e-12)
    assert_array_equal(w[grid > t[-1] + 0.1 + 1e-9], 0.0)  # zero beyond the record


def test_the_command_driven_plant_follows_its_command() -> None:
    model = dataclasses.replace(make_model(), damping_C=np.eye(3) * 5e4)  # settles fast
    plant = identified_tendon_plant(model, command_stiffness_N_per_m=573e3)
    driven = command_driven_plant(plant)
    assert_array_equal(driven.e_ground, plant.b_cmd)
    assert not driven.cmd_from_fb.any()
    # a held command: the actuator settles at gain x command, the tendons pulling the
    # standing frame with k_h (x_a - x_1)
    ctrl = DigitalController(rate_hz=500.0, delay_samples=1)
    t = np.arange(-0.5, 6.0, 0.002)
    cmd = np.where(t >= 0.0, 0.001, 0.0)
    grid = np.arange(0.0, 6.0, ctrl.sim_dt_s)
    sim = simulate_open_loop_command(plant, t, cmd, grid, ctrl, 0.004, stem="x")
    assert sim.stem == "x" and sim.feedback == "ideal"
    k = np.asarray(model.story_stiffness_N_per_m, float)
    k_h = model.tendon_horizontal_stiffness_N_per_m
    x_a = model.actuator.gain * 0.001
    # statics: k_h (x_a - x_1) = k_1 x_1 (the upper storeys carry no shear)
    x1 = k_h * x_a / (k[0] + k_h)
    assert_allclose(sim.rel_disp_m[-1], x1, rtol=1e-3)
    assert_allclose(sim.control_force_N[-1], k_h * (x_a - x1), rtol=1e-3)
