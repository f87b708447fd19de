"""Structural models (paper Eq. 1-3) against closed forms and independent eigen solutions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla
from numpy.testing import assert_allclose

from pipeline.physics.structure import (
    NOMINAL_RIG,
    RigParameters,
    StructuralModel,
    Tendons,
    shear_building,
    shear_stiffness_matrix,
)

M_KG, F_HZ, ZETA = 2942.0, 4.1, 0.0262


def sdof() -> StructuralModel:
    k = M_KG * (2 * math.pi * F_HZ) ** 2
    return shear_building([M_KG], [k], damping_ratios=ZETA)


def test_sdof_state_space_closed_form() -> None:
    w = 2 * math.pi * F_HZ
    ss = sdof().state_space()
    assert_allclose(ss.A, [[0.0, 1.0], [-(w**2), -2 * ZETA * w]], rtol=1e-12)
    assert_allclose(ss.B, [0.0, 1.0 / M_KG], rtol=1e-15)
    assert_allclose(ss.E, [0.0, -1.0])


def test_sdof_modal_frequency_and_damping() -> None:
    modal = sdof().modal()
    assert_allclose(modal.frequencies_hz, [F_HZ], rtol=1e-12)
    assert_allclose(modal.damping_ratios, [ZETA], rtol=1e-10)


def test_shear_stiffness_matrix() -> None:
    K = shear_stiffness_matrix([3.0, 2.0, 1.0])
    assert_allclose(K, [[5.0, -2.0, 0.0], [-2.0, 3.0, -1.0], [0.0, -1.0, 1.0]])


def test_nominal_rig_tested_frequencies_match_eigh() -> None:
    model = NOMINAL_RIG.tested_model()
    w2 = sla.eigh(model.K, model.M, eigvals_only=True)
    f_ref = np.sqrt(w2) / (2 * math.pi)
    modal = model.modal()
    assert_allclose(modal.frequencies_hz, f_ref, rtol=1e-9)
    # classical damping: every mode has the damping ratio it was built with
    assert_allclose(modal.damping_ratios, NOMINAL_RIG.damping_ratios_tested, rtol=1e-8)
    # mode shapes satisfy K phi = w^2 M phi
    for i in range(model.n):
        phi = modal.shapes[:, i]
        assert_allclose(
            model.K @ phi, w2[i] * model.M @ phi, rtol=1e-7, atol=1e-9 * np.abs(model.K @ phi).max()
        )


def test_nominal_rig_tendons_and_tested_stiffness() -> None:
    kh = 2 * 438e3 * math.cos(math.radians(36.0)) ** 2
    assert_allclose(NOMINAL_RIG.tendons.horizontal_stiffness_N_per_m, kh, rtol=1e-12)
    assert_allclose(
        NOMINAL_RIG.tested_story_stiffness_N_per_m, [1307e3 + kh, 910e3, 1345e3], rtol=1e-12
    )
    assert abs(kh - 573e3) < 1e3
    Kt = NOMINAL_RIG.tested_model().K
    Kf = NOMINAL_RIG.frame_model().K
    assert_allclose(Kt - Kf, np.diag([kh, 0.0, 0.0]), atol=1e-6)


def test_abs_acc_output_map_cancels_ground() -> None:
    # x'' + xg'' = -M^-1 (K x + C x') + M^-1 d u
    model = NOMINAL_RIG.frame_model()
    rng = np.random.default_rng(1)
    z = rng.normal(size=6)
    u = 123.0
    Cz, Du, _ = model.output_map("abs_acc")
    ss = model.state_space()
    xg = 0.7
    xdd = (ss.A @ z + ss.B * u + ss.E * xg)[3:]
    assert_allclose(Cz @ z + Du * u, xdd + xg, rtol=1e-12)


@pytest.mark.parametrize(
    ("masses", "stiff", "match"),
    [
        ([-1.0], [1.0], "masses_kg must be positive: entry 1"),
        ([0.0, 1.0], [1.0, 1.0], "masses_kg must be positive: entry 1"),
        ([1.0], [0.0], "story_stiffness_N_per_m must be positive: entry 1"),
        ([1.0, 1.0], [1.0, -5.0], "story_stiffness_N_per_m must be positive: entry 2"),
        ([1.0, 1.0], [1.0], "masses_kg has 2 entries but story_stiffness_N_per_m has 1"),
    ],
)
def test_bad_parameters_name_the_parameter(masses, stiff, match) -> None:
    with pytest.raises(ValueError, match=match):
        shear_building(masses, stiff, damping_ratios=0.02)


def test_bad_rig_and_tendon_parameters() -> None:
    with pytest.raises(ValueError, match="frame_story_stiffness_N_per_m must be positive"):
        RigParameters(frame_story_stiffness_N_per_m=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="tendon stiffness_N_per_m must be > 0"):
        Tendons(stiffness_N_per_m=0.0)
    with pytest.raises(ValueError, match="tendon angle_deg"):
        Tendons(angle_deg=90.0)
    with pytest.raises(ValueError, match="damping_ratios must be finite and >= 0"):
        shear_building([1.0], [1.0], damping_ratios=-0.1)
    with pytest.raises(ValueError, match=r"control_floor must be in 1\.\.1"):
        shear_building([1.0], [1.0], damping_ratios=0.0, control_floor=2)
