"""The stacked Jacobian of the least-squares fits (pipeline.identify.stacked_fit): the
order-2 actuator fit through it is the default path's (scipy's 2-point Jacobian, one
point a call, on the actuator's own frequency response) to the bit."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import scipy.optimize as so

from pipeline.identify.actuator import ORDER2_BOUNDS, _fit_order2, _order2_responses
from pipeline.identify.stacked_fit import (
    LEAST_SQUARES_TAKES_WORKERS,
    StackedPoints,
    least_squares_stacked,
)
from pipeline.physics.actuator import ORDER2_FIELDS, ActuatorDynamics, order2_frequency_responses
from tests.builders.actuators import SERVO_ORDER2

F_HZ = np.linspace(2.0, 150.0, 207)


def _measured(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The order-2 servo's FRF at ``F_HZ`` with seeded 1 % complex noise, its errors and
    a control floor's FRF."""
    rng = np.random.default_rng(seed)
    Hc = 0.2 * np.exp(-1j * F_HZ / 30.0) / (1.0 + 1j * F_HZ / 80.0)
    H = SERVO_ORDER2.frequency_response(F_HZ, Hc)
    noise = 0.01 * np.abs(H) * (rng.standard_normal(H.size) + 1j * rng.standard_normal(H.size))
    return H + noise, 0.01 * np.abs(H) + 1e-4, Hc


def _one_actuator_residual(theta: np.ndarray, H: np.ndarray, sigma: np.ndarray,
                           Hc: np.ndarray, r: float) -> np.ndarray:  # fmt: skip
    """The fit's residual as before the stacking: an ActuatorDynamics a point."""
    g, fb, fv, zv, fo, zo = np.exp(theta[:6])
    act = ActuatorDynamics(bandwidth_hz=float(fb), delay_s=float(theta[6]), gain=float(g),
                           servo_order=2, valve_natural_hz=float(fv),
                           valve_damping_ratio=float(zv), oil_column_hz=float(fo),
                           oil_column_damping_ratio=float(zo),
                           series_compliance_ratio=r)  # fmt: skip
    res = (act.frequency_response(F_HZ, Hc) - H) / sigma
    return np.concatenate([res.real, res.imag])


def _theta0() -> np.ndarray:
    """A start like the pipeline's: 20-40 % off the true servo."""
    a = SERVO_ORDER2
    assert a.bandwidth_hz and a.valve_natural_hz and a.valve_damping_ratio
    assert a.oil_column_hz and a.oil_column_damping_ratio
    return np.array([*np.log([a.gain * 1.1, 0.7 * a.bandwidth_hz, 1.3 * a.valve_natural_hz,
                              0.6, 1.2 * a.oil_column_hz, 0.4]), 0.0008])  # fmt: skip


def _same(a: Any, b: Any) -> bool:
    return bool(np.array_equal(np.asarray(a), np.asarray(b)))


def test_stacked_responses_are_each_actuators_bits() -> None:
    """Each row of order2_frequency_responses is its actuator's frequency_response."""
    rng = np.random.default_rng(7)
    _H, _s, Hc = _measured(1)
    thetas = _theta0() + 0.3 * rng.standard_normal((9, 7)) * np.array([1.0] * 6 + [1e-3])
    thetas[:, 6] = np.abs(thetas[:, 6])
    for floor in (None, Hc):
        stacked = _order2_responses(thetas, F_HZ, floor, 0.11)
        for theta, row in zip(thetas, stacked, strict=True):
            g, fb, fv, zv, fo, zo = np.exp(theta[:6])
            one = ActuatorDynamics(bandwidth_hz=fb, delay_s=theta[6], gain=g, servo_order=2,
                                   valve_natural_hz=fv, valve_damping_ratio=zv,
                                   oil_column_hz=fo, oil_column_damping_ratio=zo,
                                   series_compliance_ratio=0.11)  # fmt: skip
            assert _same(row, one.frequency_response(F_HZ, floor))
    # the actuator's own row, twice: its bits twice
    row = np.array([getattr(SERVO_ORDER2, name) for name in ORDER2_FIELDS])
    both = order2_frequency_responses(F_HZ, np.stack([row, row]), series_compliance_ratio=0.11)
    assert _same(both[0], SERVO_ORDER2.frequency_response(F_HZ)) and _same(both[1], both[0])


def test_stacked_points_map_is_the_functions_map() -> None:
    """StackedPoints hands least_squares the rows of one stacked evaluation."""
    calls: list[int] = []

    def stacked(X: np.ndarray) -> np.ndarray:
        calls.append(X.shape[0])
        return np.column_stack([np.sin(X[:, 0]) * X[:, 1], X[:, 0] ** 2 - X[:, 1]])

    pts = [np.array([0.5, 2.0]), np.array([1.5, -1.0]), np.array([-0.2, 0.3])]
    out = StackedPoints(stacked)(lambda x: stacked(x[None])[0], iter(pts))
    assert calls == [3]
    for p, row in zip(pts, out, strict=True):
        assert _same(row, [math.sin(p[0]) * p[1], p[0] ** 2 - p[1]])


@pytest.mark.skipif(not LEAST_SQUARES_TAKES_WORKERS, reason="scipy < 1.16: no workers")
@pytest.mark.parametrize("seed", [3, 11])
def test_order2_fit_is_the_default_paths_to_the_bit(seed: int) -> None:
    """The order-2 fit, its Jacobian's points stacked, against scipy's default 2-point
    Jacobian on the one-actuator residual of before: the same result in every field,
    the same evaluations; and it finds the true servo within its noise."""
    H, sigma, Hc = _measured(seed)
    new = _fit_order2(_theta0(), F_HZ, H, sigma, Hc, 0.11)
    old = so.least_squares(
        _one_actuator_residual,
        np.clip(_theta0(), ORDER2_BOUNDS[0] + 1e-9, ORDER2_BOUNDS[1] - 1e-9),
        args=(H, sigma, Hc, 0.11),
        bounds=ORDER2_BOUNDS,
        method="trf",
        x_scale=np.array([1.0] * 6 + [1e-3]),
    )
    assert old.nfev > 20 and old.success
    for name in ("x", "cost", "fun", "jac", "grad", "optimality", "active_mask", "nfev",
                 "njev", "status"):  # fmt: skip
        assert _same(getattr(new, name), getattr(old, name)), name
    assert abs(math.exp(new.x[1]) / SERVO_ORDER2.bandwidth_hz - 1.0) < 0.05


def test_least_squares_stacked_one_point_is_the_stacked_row() -> None:
    """The fitted residual is the stacked one's row: a linear fit's answer exactly."""
    A = np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 2.0], [1.0, 3.0]])
    y = A @ np.array([0.5, -2.0])
    res = least_squares_stacked(lambda X: X @ A.T - y, np.zeros(2), method="trf")
    np.testing.assert_allclose(res.x, [0.5, -2.0], atol=1e-9)
