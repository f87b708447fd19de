"""The one discretisation module against scipy's cont2discrete, closed forms of a double
integrator, and a direct numerical integral of the noise covariance."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal as sig
from numpy.testing import assert_allclose

from pipeline.physics.discretise import delayed_zoh, discretise, van_loan
from pipeline.physics.structure import NOMINAL_RIG

T = 0.004
DOUBLE_INTEGRATOR = np.array([[0.0, 1.0], [0.0, 0.0]])


def _rig() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 3-story frame's state space: ``A``, control input ``B``, ground input ``E``."""
    ss = NOMINAL_RIG.frame_model().state_space()
    return ss.A, ss.B, ss.E


def test_zero_order_hold_equals_cont2discrete() -> None:
    A, B, E = _rig()
    Bz = np.column_stack([B, E])
    C, D = np.eye(6), np.zeros((6, 2))
    ad, bd, *_ = sig.cont2discrete((A, Bz, C, D), T, method="zoh")
    held = discretise(A, T, zoh=Bz)
    assert_allclose(held.transition, ad, rtol=1e-12, atol=1e-15)
    assert_allclose(held.zoh_gain, bd, rtol=1e-12, atol=1e-15 * np.abs(bd).max())
    assert held.foh_gain_start.shape == held.foh_gain_end.shape == (6, 0)
    one = discretise(A, T, zoh=B)  # a vector: one input, the gain a vector
    assert one.zoh_gain.shape == (6,)
    assert_allclose(one.zoh_gain, bd[:, 0], rtol=1e-12, atol=1e-15 * np.abs(bd).max())


def test_first_order_hold_equals_cont2discrete() -> None:
    """scipy's ``foh`` is the same hold written for the state ``x - G_end w``: its
    ``bd = G_start + Phi G_end`` and ``dd = D + C G_end``."""
    A, B, E = _rig()
    C, D = np.eye(6)[:3], np.zeros((3, 1))
    ad, bd, _, dd, _ = sig.cont2discrete((A, E[:, None], C, D), T, method="foh")
    held = discretise(A, T, zoh=B, foh=E[:, None])
    assert_allclose(held.transition, ad, rtol=1e-12, atol=1e-15)
    scale = np.abs(bd).max()
    assert_allclose(
        held.foh_gain_start + ad @ held.foh_gain_end, bd, rtol=1e-12, atol=1e-15 * scale
    )
    assert_allclose(C @ held.foh_gain_end, dd, rtol=1e-12, atol=1e-15 * np.abs(dd).max())
    # the zero-order-hold input beside it is the plain zoh
    _, bz, *_ = sig.cont2discrete((A, B[:, None], C, D), T, method="zoh")
    assert_allclose(held.zoh_gain, bz[:, 0], rtol=1e-12, atol=1e-15 * np.abs(bz).max())


def test_double_integrator_closed_form() -> None:
    """``x'' = u``: ``Phi = [[1, T], [0, 1]]``; a constant input moves ``[T^2/2, T]``;
    a ramp from ``w0`` to ``w1`` moves ``T^2 (w0/3 + w1/6)`` and ``T (w0 + w1) / 2``."""
    b = np.array([0.0, 1.0])
    held = discretise(DOUBLE_INTEGRATOR, T, zoh=b, foh=b)
    assert_allclose(held.transition, [[1.0, T], [0.0, 1.0]], rtol=1e-15, atol=0)
    assert_allclose(held.zoh_gain, [T**2 / 2, T], rtol=1e-14)
    assert_allclose(held.foh_gain_start, [T**2 / 3, T / 2], rtol=1e-12)
    assert_allclose(held.foh_gain_end, [T**2 / 6, T / 2], rtol=1e-12)


@pytest.mark.parametrize("f", [0.0, 0.3, 0.9])
def test_delayed_zero_order_hold_closed_form(f: float) -> None:
    """A held input taking effect ``f T`` into the step: the current one over the last
    ``(1-f) T``, the previous one over the first ``f T`` (then carried along)."""
    b = np.array([0.0, 1.0])
    Phi, g_previous, g_current = delayed_zoh(DOUBLE_INTEGRATOR, b, T, f)
    late, early = (1.0 - f) * T, f * T
    assert_allclose(Phi, [[1.0, T], [0.0, 1.0]], rtol=1e-15, atol=0)
    assert_allclose(g_current, [late**2 / 2, late], rtol=1e-12)
    assert_allclose(g_previous, [early**2 / 2 + late * early, early], rtol=1e-12, atol=1e-22)
    assert_allclose(g_previous + g_current, [T**2 / 2, T], rtol=1e-12)


def test_van_loan_equals_the_integral() -> None:
    """``Q = int_0^T e^{A s} W e^{A^T s} ds``: the closed form of a double integrator
    driven on its velocity, and a numerical quadrature on the 3-story frame."""
    q = 2.5e-3
    Phi, Q = van_loan(DOUBLE_INTEGRATOR, np.diag([0.0, q]), T)
    assert_allclose(Phi, [[1.0, T], [0.0, 1.0]], rtol=1e-15, atol=0)
    assert_allclose(Q, q * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]]), rtol=1e-12)
    A, B, E = _rig()
    G = np.column_stack([E, B * 1e-3])
    W = G @ G.T
    Phi, Q = van_loan(A, W, T)

    def integrand(s: float) -> np.ndarray:
        eAs = scipy.linalg.expm(A * s)
        return eAs @ W @ eAs.T

    direct, _ = scipy.integrate.quad_vec(integrand, 0.0, T, epsabs=0.0, epsrel=1e-13)
    assert_allclose(Q, direct, rtol=1e-10, atol=1e-12 * np.abs(direct).max())
    assert_allclose(Q, Q.T, rtol=0, atol=0)
    assert_allclose(Phi, scipy.linalg.expm(A * T), rtol=1e-12, atol=1e-14)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="A must be square"):
        discretise(np.zeros((2, 3)), T)
    with pytest.raises(ValueError, match="dt_s must be > 0"):
        discretise(DOUBLE_INTEGRATOR, 0.0)
    with pytest.raises(ValueError, match=r"foh must have shape \(2,\) or \(2, m\)"):
        discretise(DOUBLE_INTEGRATOR, T, foh=np.zeros(3))
    with pytest.raises(ValueError, match="delay_fraction"):
        delayed_zoh(DOUBLE_INTEGRATOR, np.zeros(2), T, 1.0)
