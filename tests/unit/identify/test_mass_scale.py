"""The masses from the measured control force: the force-to-acceleration FRF against
its analytic values, the mass scale recovered from a synthetic actuator run of a known
structure (simulated here by an independent state-space discretisation), and the
general model's mass ratios recovered from base excitation."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
import scipy.signal as sig

from pipeline.identify import identify_structure
from pipeline.identify.mass_scale import (
    MASS_SCALE_MIN_Z,
    MassScale,
    force_accelerance,
    identify_mass_scale,
)
from pipeline.identify.structure import IdentificationRun
from pipeline.physics.structure import StructuralModel, modal_damping_matrix, shear_stiffness_matrix
from tests.unit.identify.test_general_model import C_TRUE, FAST, K_FRAME_TRUE
from tests.unit.identify.test_identify import (
    ACC_NOISE,
    DISP_NOISE,
    FORCE_NOISE,
    FS,
    K_FRAME,
    K_H,
    MASSES,
    _base_response,
    _noisy,
)

ZETA = 0.008


def test_force_accelerance_of_one_floor_is_the_analytic_one() -> None:
    """One floor: -w^2 / (k - w^2 m + i w c); far above resonance the mass line 1/m."""
    m, k, c = 1000.0, 4.0e6, 800.0
    f = np.array([1.0, 10.0, 2000.0])
    w = 2 * np.pi * f
    H = force_accelerance(f, np.array([m]), np.array([[k]]), np.array([[c]]), 1)
    np.testing.assert_allclose(H[:, 0], -(w**2) / (k - w**2 * m + 1j * w * c), rtol=1e-12)
    assert abs(H[2, 0]) == pytest.approx(1.0 / m, rel=1e-3)


def _force_run(masses: np.ndarray, seed: int, duration_s: float = 30.0) -> tuple[np.ndarray, ...]:
    """Force (N) on floor 1 and the floors' accelerations of the frame
    ``(masses, K_FRAME, C)`` on a table at rest: band-limited noise held over each
    sample, the exact zero-order-hold discretisation (``scipy.signal.cont2discrete``),
    load-cell and accelerometer noise added. Returns ``(force, acc, K, C)``."""
    K = shear_stiffness_matrix(K_FRAME)
    C = modal_damping_matrix(np.diag(masses), K, np.full(3, ZETA))
    Minv = np.diag(1.0 / masses)
    n = masses.size
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    B = np.concatenate([np.zeros(n), Minv[:, 0]])[:, None]
    Cy = np.hstack([-Minv @ K, -Minv @ C])
    discrete = sig.cont2discrete((A, B, Cy, Minv[:, :1]), 1.0 / FS, method="zoh")
    rng = np.random.default_rng(seed)
    N = int(duration_s * FS)
    F = sig.sosfilt(sig.butter(4, 50.0, fs=FS, output="sos"), rng.standard_normal(N))
    F *= 400.0 / np.std(F)
    _t, acc, _x = sig.dlsim(discrete, F)
    return _noisy(F, FORCE_NOISE, rng), _noisy(acc, ACC_NOISE, rng), K, C


@pytest.mark.parametrize("scale", [1.025, 1.0])
def test_mass_scale_recovered_from_a_synthetic_force_run(scale: float) -> None:
    """Dynamic masses ``scale`` x the weighed ones; the structure fit's (weighed) K and C
    are the true ones over ``scale`` (what base excitation gives), the tendons' brace in
    N/m: the fitted scale is the true one within 0.2 % and 3 of its standard errors, and
    it is used only where it differs from 1."""
    true_masses = scale * MASSES
    F, acc, K_frame, C = _force_run(true_masses, seed=31)
    K_tested = K_frame.copy()
    K_tested[0, 0] += K_H
    ms = identify_mass_scale(
        F, acc, FS, masses_kg=MASSES, tested_K_N_per_m=K_tested / scale,
        damping_C=C / scale, locked_brace_N_per_m=K_H, control_floor=1,
    )  # fmt: skip
    assert isinstance(ms, MassScale)
    assert ms.scale == pytest.approx(scale, rel=2e-3)
    assert abs(ms.scale - scale) <= 3.0 * ms.stderr, (ms.scale, ms.stderr)
    assert 0 < ms.stderr < 2e-3
    assert ms.used == (scale != 1.0)
    if scale == 1.0:
        assert abs(ms.z) < MASS_SCALE_MIN_Z and ms.applied == 1.0
        assert "weighed masses" in ms.reason
    else:
        assert ms.applied == ms.scale
        assert ms.applied_rel_stderr == pytest.approx(ms.stderr / ms.scale)
    assert ms.record()["used"] == ms.used


@cache
def _frame_with_heavier_floors() -> IdentificationRun:
    """The general model's frame of ``test_general_model`` with dynamic masses 1 %, 2 %
    above the weighed ones on floors 2 and 3 (K and C those of the frame)."""
    masses = MASSES * np.array([1.0, 1.01, 1.02])
    model = StructuralModel(M=np.diag(masses), K=K_FRAME_TRUE, C=C_TRUE, control_floor=1)
    w, x, a = _base_response(model, 200.0, 0.03 * 9.80665 * 1.5, 41)
    rng = np.random.default_rng(42)
    return IdentificationRun(
        label="frame", fs_hz=FS, base_acc_m_s2=_noisy(w, ACC_NOISE, rng),
        abs_acc_m_s2=_noisy(a, ACC_NOISE, rng), rel_disp_m=_noisy(x, DISP_NOISE, rng),
    )  # fmt: skip


def test_general_model_recovers_the_mass_ratios_from_base_excitation() -> None:
    """With K symmetric, M^-1 K fixes the mass ratios: floors 2 and 3 come out 1 % and
    2 % above the weighed masses, within 0.3 % and 3 stated standard errors; floor 1 (the
    control floor) keeps the weighed mass."""
    sid = identify_structure([_frame_with_heavier_floors()], MASSES, config=FAST)
    assert sid.structure_model == "general"
    ratio = sid.masses_kg / MASSES
    se = np.asarray(sid.stderr["masses_kg"]) / MASSES
    assert ratio[0] == 1.0 and se[0] == 0.0
    np.testing.assert_allclose(ratio[1:], [1.01, 1.02], atol=3e-3)
    assert np.all(np.abs(ratio[1:] - [1.01, 1.02]) <= 3.0 * se[1:]), (ratio, se)
    assert math.isfinite(se[1]) and 0 < se[1] < 3e-3
