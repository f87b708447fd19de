"""The actuator model of servo order 1 and 2 (pipeline.physics.actuator): its frequency
response against the analytic formula, python-control and the virtual lab's own servo,
and its coupling to the structure in the tendon plant."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from pipeline.formats.truth import servo_order2_equivalents
from pipeline.lab.servo import ServoHydraulic
from pipeline.physics.actuator import ActuatorDynamics
from pipeline.physics.simulate import direct_force_plant, tendon_plant
from pipeline.physics.structure import NOMINAL_RIG, shear_building
from tests.builders.actuators import SERVO_ORDER2

F_HZ = np.linspace(0.5, 300.0, 120)
ORDER2 = SERVO_ORDER2


def _analytic(a: ActuatorDynamics, f_hz: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """``x_a (P + L) = gain L e^{-s tau} x_cmd + r x_c``, ``L = (1 - r) w_b V / s``."""
    assert a.valve_natural_hz and a.valve_damping_ratio and a.oil_column_hz
    assert a.oil_column_damping_ratio and a.bandwidth_hz
    s = 2j * np.pi * f_hz
    wv, wo = 2 * np.pi * a.valve_natural_hz, 2 * np.pi * a.oil_column_hz
    V = wv**2 / (s**2 + 2 * a.valve_damping_ratio * wv * s + wv**2)
    P = 1 + 2 * a.oil_column_damping_ratio * s / wo + (s / wo) ** 2
    r = a.series_compliance_ratio
    L = (1 - r) * 2 * np.pi * a.bandwidth_hz * V / s
    return (a.gain * L * np.exp(-s * a.delay_s) + r * floor) / (P + L)


def test_order2_response_is_the_analytic_formula() -> None:
    floor = 0.3 * np.exp(-1j * F_HZ / 20.0)
    assert_allclose(ORDER2.frequency_response(F_HZ), _analytic(ORDER2, F_HZ, 0 * F_HZ), rtol=1e-12)
    assert_allclose(ORDER2.frequency_response(F_HZ, floor), _analytic(ORDER2, F_HZ, floor),
                    rtol=1e-12)  # fmt: skip
    # steady state: the gain; the phase slope at low frequency: the delay plus the lags
    assert abs(ORDER2.frequency_response(np.array([1e-4]))[0] - ORDER2.gain) < 1e-5


def test_order2_response_equals_python_control() -> None:
    """Rigid floor: gain wb wv^2 / (s P (s^2 + 2 zv wv s + wv^2) + (1 - r) wb wv^2),
    times the delay, built as python-control transfer functions."""
    a = ORDER2
    assert a.valve_natural_hz and a.valve_damping_ratio and a.oil_column_hz
    assert a.oil_column_damping_ratio and a.bandwidth_hz
    s = control.tf("s")
    wv, wo = 2 * math.pi * a.valve_natural_hz, 2 * math.pi * a.oil_column_hz
    wb, r = 2 * math.pi * a.bandwidth_hz, a.series_compliance_ratio
    V = wv**2 / (s**2 + 2 * a.valve_damping_ratio * wv * s + wv**2)
    P = 1 + 2 * a.oil_column_damping_ratio * s / wo + s**2 / wo**2
    L = (1 - r) * wb * V / s
    G = control.minreal(a.gain * L / (P + L), verbose=False)
    ref = np.array([complex(G(2j * math.pi * f)) for f in F_HZ])
    ref *= np.exp(-2j * np.pi * F_HZ * a.delay_s)
    assert_allclose(a.frequency_response(F_HZ), ref, rtol=1e-9)


def test_order1_response_is_the_first_order_lag() -> None:
    a = ActuatorDynamics(bandwidth_hz=60.0, delay_s=0.002, gain=1.03)
    ref = 1.03 * np.exp(-2j * np.pi * F_HZ * 0.002) / (1 + 1j * F_HZ / 60.0)
    assert_allclose(a.frequency_response(F_HZ), ref, rtol=1e-14)


def test_order2_with_the_true_equivalents_is_the_lab_servo() -> None:
    """The frame rig's servo (written independently, pipeline.lab.servo) in the
    order-2 parametrisation of the truth: the same stroke response (rigid structure)."""
    servo = ServoHydraulic(valve_natural_hz=176.7, valve_damping_ratio=0.735,
                           loop_gain_1_per_s=288.3, feedback_gain=0.965,
                           oil_stiffness_N_per_m=4.53e6, piston_mass_kg=3.79,
                           piston_damping_N_s_per_m=2477.0, command_delay_s=0.0)  # fmt: skip
    kh = 558.8e3
    truth = servo_order2_equivalents(servo.truth_dict(kh), kh)
    a = ActuatorDynamics(servo_order=2, **truth)
    assert_allclose(a.frequency_response(F_HZ), servo.stroke_response(F_HZ, kh), rtol=1e-12)
    assert truth["series_compliance_ratio"] == pytest.approx(kh / (kh + 4.53e6), rel=1e-12)
    assert truth["bandwidth_hz"] == pytest.approx(288.3 * 0.965 / (2 * math.pi), rel=1e-12)


def test_tendon_plant_couples_the_floor_into_the_stroke() -> None:
    """In the tendon plant the stroke is the order-2 actuator's response to the command
    and to the floor's own motion (control-structure interaction)."""
    frame = shear_building(np.array([981.0] * 3), np.array([1.3e6, 0.93e6, 1.36e6]),
                           damping_ratios=np.array([0.01, 0.01, 0.01]))  # fmt: skip
    kh = NOMINAL_RIG.tendons.horizontal_stiffness_N_per_m
    act = ActuatorDynamics(**{**ORDER2.__dict__, "delay_s": 0.0})
    p = tendon_plant(frame, tendon_horizontal_stiffness_N_per_m=kh,
                     command_stiffness_N_per_m=kh, actuator=act)  # fmt: skip
    ia, ic = p.state_names.index("actuator_disp"), 0
    f = np.linspace(0.5, 60.0, 40)
    H = np.array([np.linalg.solve(2j * np.pi * fi * np.eye(p.n_states) - p.A, p.b_cmd) for fi in f])
    assert_allclose(H[:, ia], act.frequency_response(f, H[:, ic]), rtol=1e-9)
    # the floor moves the stroke: a rigid-floor model would be off by percents at mode 1
    assert np.max(np.abs(H[:, ia] / act.frequency_response(f) - 1)) > 0.01
    # the force on the floor is k_h (x_a - x_c)
    assert p.force_from_state[ia] == kh and p.force_from_state[ic] == -kh


def test_direct_force_plant_with_order2_follows_the_command_path() -> None:
    frame = shear_building(np.array([981.0]), np.array([1.3e6]), damping_ratios=np.array([0.02]))
    p = direct_force_plant(frame, ORDER2)
    i = p.state_names.index("force")
    f = np.array([1.0, 10.0, 50.0])
    H = np.array([np.linalg.solve(2j * np.pi * fi * np.eye(p.n_states) - p.A, p.b_cmd) for fi in f])
    no_delay = ActuatorDynamics(**{**ORDER2.__dict__, "delay_s": 0.0})  # the floor held still
    assert_allclose(H[:, i], no_delay.frequency_response(f), rtol=1e-9)


def test_order2_needs_its_parameters() -> None:
    with pytest.raises(ValueError, match="servo_order must be 1 or 2"):
        ActuatorDynamics(bandwidth_hz=60.0, servo_order=3)
    with pytest.raises(ValueError, match="order 2 needs actuator valve_natural_hz"):
        ActuatorDynamics(bandwidth_hz=60.0, servo_order=2)
    with pytest.raises(ValueError, match="series_compliance_ratio must be in"):
        ActuatorDynamics(**{**ORDER2.__dict__, "series_compliance_ratio": 1.0})
