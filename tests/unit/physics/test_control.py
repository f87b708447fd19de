"""Control laws and their designs against python-control and the binomial series."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from numpy.testing import assert_allclose

from pipeline.physics.control import (
    BangBang,
    LinearFeedback,
    ModifiedBangBang,
    NoControl,
    design_lqr,
    design_lyapunov,
    law_from_metadata,
    series_coefficients,
)
from pipeline.physics.design import energy_Q
from pipeline.physics.structure import NOMINAL_RIG, shear_building


def _sdof():
    m = 2942.0
    return shear_building([m], [m * (2 * math.pi * 4.1) ** 2], damping_ratios=0.0262)


@pytest.mark.parametrize("model", [_sdof(), NOMINAL_RIG.frame_model()], ids=["sdof", "rig"])
@pytest.mark.parametrize("R", [1e-5, 1e-3])
def test_lqr_matches_python_control(model, R: float) -> None:
    ss = model.state_space()
    Q = energy_Q(model)
    d = design_lqr(ss.A, ss.B, Q, R)
    K_ref, S_ref, E_ref = ct.lqr(ss.A, ss.B[:, None], Q, R)
    assert_allclose(d.K, np.ravel(K_ref), rtol=1e-8)
    assert_allclose(d.P, S_ref, rtol=1e-8, atol=1e-8 * np.abs(S_ref).max())
    assert_allclose(np.sort_complex(d.poles), np.sort_complex(E_ref), rtol=1e-8)


@pytest.mark.parametrize("model", [_sdof(), NOMINAL_RIG.frame_model()], ids=["sdof", "rig"])
def test_lyapunov_matches_python_control(model) -> None:
    ss = model.state_space()
    Q = energy_Q(model)
    S = design_lyapunov(ss.A, Q)
    # control.lyap(A, Q) solves A X + X A^T + Q = 0; ours is A^T S + S A + Q = 0
    S_ref = ct.lyap(ss.A.T, Q)
    assert_allclose(S, S_ref, rtol=1e-8, atol=1e-8 * np.abs(S_ref).max())
    assert_allclose(ss.A.T @ S + S @ ss.A, -Q, atol=1e-7 * np.abs(Q).max())
    assert np.all(np.linalg.eigvalsh(S) > 0)


def test_lyapunov_sdof_closed_form_switching_row() -> None:
    # Q = diag(k, m): for the SDOF, S = [[k(1 + ... )]]; check b = B^T S against the 2x2
    # Lyapunov solution written out by hand: with A = [[0,1],[-w2,-c]], Q = diag(q1,q2)
    model = _sdof()
    ss = model.state_space()
    w2, c = -ss.A[1, 0], -ss.A[1, 1]
    q1, q2 = model.K[0, 0], model.M[0, 0]
    s22 = (q1 / w2 + q2) / (2 * c)
    s12 = q1 / (2 * w2)
    b = design_lyapunov(ss.A, energy_Q(model)) @ ss.B
    assert_allclose(b, np.array([s12, s22]) / model.M[0, 0], rtol=1e-10)


def test_lyapunov_rejects_unstable_A() -> None:
    A = np.array([[0.0, 1.0], [-4.0, 0.1]])  # negative damping
    with pytest.raises(ValueError, match="A is not stable"):
        design_lyapunov(A, np.eye(2))
    with pytest.raises(ValueError, match="Q must be"):
        design_lyapunov(-np.eye(2), np.eye(3))


def test_lqr_rejects_bad_weights() -> None:
    A, B = np.array([[0.0, 1.0], [-4.0, -0.1]]), np.array([0.0, 1.0])
    with pytest.raises(ValueError, match="LQR weight R must be finite and > 0"):
        design_lqr(A, B, np.eye(2), 0.0)
    with pytest.raises(ValueError, match="Q must be positive semi-definite"):
        design_lqr(A, B, -np.eye(2), 1.0)


def test_series_coefficients() -> None:
    assert_allclose(series_coefficients(1), [1.0, 0.5])
    assert_allclose(series_coefficients(2), [1.0, 0.5, -1 / 8])
    assert_allclose(series_coefficients(3), [1.0, 0.5, -1 / 8, 1 / 16])
    assert_allclose(series_coefficients(4), [1.0, 0.5, -1 / 8, 1 / 16, -5 / 128])
    assert_allclose(series_coefficients(3, y3_coefficient=3 / 16), [1.0, 0.5, -1 / 8, 3 / 16])
    # they are the binomial coefficients of sqrt(1 + y) = sum binom(1/2, k) y^k
    binom = [math.prod(0.5 - j for j in range(k)) / math.factorial(k) for k in range(6)]
    assert_allclose(series_coefficients(4), binom[:5], rtol=1e-15)
    assert_allclose(series_coefficients(5), binom, rtol=1e-15)
    assert series_coefficients(5)[5] == 7.0 / 256.0
    # and Eq. 16's products: 1/2 * 1/4 * 3/6 = 1/16 (not Eq. 19's 3/16)
    assert series_coefficients(3)[3] == 0.5 * 0.25 * 3 / 6


@pytest.mark.parametrize("order", [0, 6, -1, 2.5])
def test_order_out_of_range(order) -> None:
    with pytest.raises(ValueError, match=r"modified bang-bang order must be an integer 1\.\.5"):
        series_coefficients(order)
    with pytest.raises(ValueError, match="order"):
        ModifiedBangBang(b=[1.0], u_max_N=1.0, alpha=1.0, order=order)


def _grid(alpha: float) -> tuple[np.ndarray, np.ndarray]:
    v = np.linspace(-math.sqrt(2) * alpha, math.sqrt(2) * alpha, 4001)[1:-1]
    v = v[v != 0]
    return v, (v * v - alpha * alpha) / alpha**2


def test_modified_approaches_bang_bang_where_series_converges() -> None:
    alpha, u_max = 0.3, 2.0
    v, y = _grid(alpha)
    z = v[:, None]
    u_bb = BangBang(b=[1.0], u_max_N=u_max).force(z)
    err = {
        n: np.abs(ModifiedBangBang(b=[1.0], u_max_N=u_max, alpha=alpha, order=n).force(z) - u_bb)
        for n in (1, 2, 3, 4, 5)
    }
    neg, pos = y < 0, y > 0
    # y < 0 (|v| < alpha): every term after the first is negative, p_N falls to sqrt(1+y)
    # from above, so the error falls strictly with every order, pointwise
    for n in (1, 2, 3):
        assert np.all(err[n + 1][neg] < err[n][neg])
    # (order 4 is exact to rounding just below y = 0, where its next term is 1e-20)
    resolved = neg & (err[4] > 1e-9 * u_max)
    assert np.all(err[5][resolved] < err[4][resolved]) and np.all(err[5][neg] <= err[4][neg])
    # y > 0: the series alternates; odd orders undershoot u_max (3rd closer than 1st),
    # even orders overshoot and are clipped to exactly u_max = bang-bang
    assert np.all(err[3][pos] < err[1][pos]) and np.all(err[5][pos] < err[3][pos])
    assert np.all(err[1][pos] > 0) and np.all(err[3][pos] > 0)
    assert np.max(err[2][pos]) == 0.0 and np.max(err[4][pos]) == 0.0
    # the mean error over the grid decreases with the order
    means = [float(np.mean(err[n])) for n in (1, 2, 3, 4, 5)]
    assert means == sorted(means, reverse=True)
    # towards |y| = 1 the odd-order errors reach 1 - sqrt(2)/p_N(1) (grid ends short of it)
    assert_allclose(np.max(err[1][pos]) / u_max, 1 - math.sqrt(2) / 1.5, rtol=5e-3)
    assert_allclose(np.max(err[3][pos]) / u_max, 1 - math.sqrt(2) / 1.4375, rtol=1e-2)
    # but no order is close near v = 0, where the modified law is linear and bang-bang is not
    assert all(np.max(err[n]) > 0.99 * u_max for n in (1, 2, 3, 4, 5))


@pytest.mark.parametrize(("order", "p_at_1"), [(2, 1.375), (4, 1.375 + 1 / 16 - 5 / 128)])
def test_even_orders_exceed_u_max_before_clipping(order: int, p_at_1: float) -> None:
    alpha, u_max = 0.5, 3.0
    v = math.sqrt(2) * alpha  # y = 1
    unclipped = u_max * v / (alpha * p_at_1)
    assert unclipped > u_max * 1.01
    law = ModifiedBangBang(b=[1.0], u_max_N=u_max, alpha=alpha, order=order)
    assert law.force(np.array([[v]]))[0] == -u_max
    assert law.force(np.array([[-v]]))[0] == u_max
    # odd orders stay below u_max there without clipping
    law3 = ModifiedBangBang(b=[1.0], u_max_N=u_max, alpha=alpha, order=3)
    assert_allclose(-law3.force(np.array([[v]]))[0], u_max * math.sqrt(2) / 1.4375, rtol=1e-12)


def test_law_forces() -> None:
    z = np.array([[0.01, -0.2], [-0.003, 0.05]])
    K = np.array([1e4, 2e3])
    assert_allclose(LinearFeedback(K=K).force(z), -(z @ K))
    assert_allclose(LinearFeedback(K=K, u_max_N=10.0).force(z), np.clip(-(z @ K), -10, 10))
    assert_allclose(BangBang(b=K, u_max_N=5.0).force(z), -5.0 * np.sign(z @ K))
    assert_allclose(NoControl().force(z), [0.0, 0.0])


def test_law_from_metadata_round_trip_and_errors() -> None:
    law = ModifiedBangBang(b=[1.0, 2.0], u_max_N=7.0, alpha=0.2, order=2)
    again = law_from_metadata(
        "modified_bang_bang", u_max_N=7.0, switching_row=law.b, order=2, alpha=0.2
    )
    z = np.random.default_rng(0).normal(size=(50, 2)) * 0.1
    assert_allclose(again.force(z), law.force(z))
    with pytest.raises(ValueError, match="unknown control law 'pid'"):
        law_from_metadata("pid", u_max_N=1.0)
    with pytest.raises(ValueError, match="needs gain_K"):
        law_from_metadata("lqr", u_max_N=1.0)
    with pytest.raises(ValueError, match="alpha must be finite and > 0"):
        ModifiedBangBang(b=[1.0], u_max_N=1.0, alpha=0.0)
    with pytest.raises(ValueError, match="u_max_N must be finite and > 0"):
        BangBang(b=[1.0], u_max_N=-1.0)
