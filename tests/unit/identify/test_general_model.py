"""The general structural model: a known non-tridiagonal K and a non-proportional C
recovered from synthetic white-noise runs, and the BIC choosing the shear building on a
shear building and the general model on a frame."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pipeline.config import IdentifyConfig
from pipeline.identify import IdentificationRun, identify_structure
from pipeline.identify.general_model import complex_modes, general_frf
from pipeline.identify.structure import StructureID
from pipeline.physics.structure import StructuralModel, modal_damping_matrix, shear_stiffness_matrix
from tests.unit.identify.test_identify import (
    ACC_NOISE,
    DISP_NOISE,
    FS,
    K_TESTED,
    MASSES,
    _base_response,
    _noisy,
    _three_story,
)

#: A frame: the shear building with 4 % coupling between floors 1 and 3 (K[0, 2]).
K_FRAME_TRUE = shear_stiffness_matrix(K_TESTED)
K_FRAME_TRUE[0, 2] = K_FRAME_TRUE[2, 0] = 0.04 * K_TESTED[1]
#: Classical 0.8 % damping plus a 1500 N s/m dashpot at floor 1 (non-proportional).
DASHPOT = 1500.0
C_TRUE = modal_damping_matrix(np.diag(MASSES), K_FRAME_TRUE, 0.008)
C_TRUE[0, 0] += DASHPOT
FAST = IdentifyConfig(n_bootstrap=5)


@cache
def _frame_run() -> IdentificationRun:
    model = StructuralModel(M=np.diag(MASSES), K=K_FRAME_TRUE, C=C_TRUE, control_floor=1)
    w, x, a = _base_response(model, 200.0, 0.03 * 9.80665 * 1.5, 21)
    rng = np.random.default_rng(22)
    return IdentificationRun(
        label="frame",
        fs_hz=FS,
        base_acc_m_s2=_noisy(w, ACC_NOISE, rng),
        abs_acc_m_s2=_noisy(a, ACC_NOISE, rng),
        rel_disp_m=_noisy(x, DISP_NOISE, rng),
    )


@cache
def _frame_fit() -> StructureID:
    return identify_structure([_frame_run()], MASSES, config=FAST)


def test_general_frf_modal_sum_equals_direct_solution() -> None:
    """The complex-mode residues reproduce -(K - w^2 M + i w C)^-1 M 1."""
    from pipeline.identify.general_model import GeneralStructureProblem

    f = np.linspace(0.5, 20.0, 200)
    Ha, Hx = general_frf(f, np.diag(MASSES), K_FRAME_TRUE, C_TRUE)
    kinds = ("abs_acc",) * 3 + ("rel_disp",) * 3
    prob = GeneralStructureProblem(
        MASSES, np.zeros((3, 3)), kinds, np.array([0, 1, 2, 0, 1, 2]), f,
        np.ones((f.size, 6), bool), None, 1, k_scale=1e6, c_scale=1e3,
    )  # fmt: skip
    zeta = np.full(3, 0.008)
    theta = prob.theta_from(K_FRAME_TRUE, zeta, DASHPOT)
    K, C, _, c_d = prob.matrices(theta)
    assert_allclose(K, K_FRAME_TRUE, rtol=1e-12)
    assert_allclose(C, C_TRUE, rtol=1e-12)
    assert c_d == DASHPOT
    H = prob.model(theta, f)
    assert_allclose(H[:, :3], Ha, rtol=1e-9, atol=1e-12)
    assert_allclose(H[:, 3:], Hx, rtol=1e-9, atol=1e-15)


def test_general_model_recovers_a_frame_and_is_chosen() -> None:
    sid = _frame_fit()
    sel = sid.fit["model_selection"]
    assert sid.structure_model == "general" == sel["chosen"]
    assert sel["general"]["bic"] < sel["shear"]["bic"]
    assert not sel["shear_suffices"] and sel["shear"]["reduced_chi2"] > 3.0
    assert sid.stiffness_K_N_per_m is not None
    K = np.asarray(sid.stiffness_K_N_per_m)
    # every entry within 1 % of the largest, the coupling term within 10 % of itself
    assert np.max(np.abs(K - K_FRAME_TRUE)) < 0.01 * np.max(np.abs(K_FRAME_TRUE))
    assert_allclose(K[0, 2], K_FRAME_TRUE[0, 2], rtol=0.10)
    f_true, z_true, _ = complex_modes(np.diag(MASSES), K_FRAME_TRUE, C_TRUE)
    assert_allclose(sid.frequencies_hz, f_true, rtol=1e-3)
    assert_allclose(sid.damping_ratios, z_true, rtol=0.10)
    assert_allclose(sid.fit["dashpot_N_s_per_m"], DASHPOT, rtol=0.15)
    assert_allclose(np.asarray(sid.damping_C)[0, 0], C_TRUE[0, 0], rtol=0.10)
    assert sid.fit["reduced_chi2"] < 1.5


def test_bic_keeps_the_shear_building_on_a_shear_building() -> None:
    sid = identify_structure([_three_story()], MASSES, config=FAST)
    sel = sid.fit["model_selection"]
    assert sid.structure_model == "shear" == sel["chosen"]
    assert sel["shear_suffices"] and sel["shear"]["reduced_chi2"] <= 3.0
    assert sel["shear"]["bic"] < sel["general"]["bic"]
    # the general model cannot do much better than the true model class
    assert sel["shear"]["chi2"] - sel["general"]["chi2"] < 4 * np.log(sel["n_residuals"])
    off = IdentifyConfig(n_bootstrap=5, general_model=False)
    assert "model_selection" not in identify_structure([_three_story()], MASSES, config=off).fit


def test_bic_estimates_the_noise_scale() -> None:
    """The criterion is N ln(chi2 / N) + p ln N. Numbers of a clean 1 kHz shear-rig day
    (984 residuals; chi2 1305.0 with 6 parameters, 1270.8 with 10): the 2.6 % drop
    of chi2 is what four parameters fit of noise whose scale the H1 errors understate
    (reduced chi-square 1.3), so the shear building stays (with the scale taken as known,
    chi2 + p ln N, the general model won by 6.6). A frame day (reduced chi-square 43.6
    against 1.0) chooses the general model by far."""
    from types import SimpleNamespace

    from pipeline.identify.model_choice import CandidateFit

    def bic(chi2_total: float, p: int, n: int = 984) -> float:
        fit = SimpleNamespace(chi2_total=chi2_total, n_params=p, n_residuals=n)
        return float(CandidateFit.bic.fget(fit))  # type: ignore[attr-defined]

    shear, general = bic(1304.9691594817211, 6), bic(1270.8334281033353, 10)
    assert shear == pytest.approx(984 * math.log(1304.9691594817211 / 984) + 6 * math.log(984))
    assert shear < general
    assert general - shear == pytest.approx(1.484, abs=1e-3)
    assert bic(43.6 * 978, 6) - bic(1.0 * 974, 10) > 3000


@pytest.mark.parametrize("control_floor", [1, 2])
def test_frame_stiffness_takes_the_brace_off_the_control_floor(control_floor: int) -> None:
    """A shear building as tested (the brace on the control floor): the general branch
    gives back the frame's K and, its equivalent shear building being itself, its story
    stiffnesses; the shear branch takes the brace off story 1 only where the tendons
    act on floor 1 (elsewhere the shear fit holds it apart)."""
    from pipeline.identify.model_choice import frame_stiffness

    m = np.array([1000.0, 990.0, 1010.0])
    k = np.array([1.5e6, 1.3e6, 1.1e6])
    brace = 5.0e5
    c = control_floor - 1
    K_t = shear_stiffness_matrix(k)
    K_t[c, c] += brace
    frame_K, story = frame_stiffness(m, brace, control_floor, tested_K=K_t)
    assert frame_K is not None
    assert_allclose(frame_K, shear_stiffness_matrix(k), rtol=1e-12)
    assert_allclose(story, k, rtol=1e-9)
    tested = k.copy()
    tested[0] += brace if control_floor == 1 else 0.0
    none, story = frame_stiffness(m, brace, control_floor, tested_story_N_per_m=tested)
    assert none is None
    assert_allclose(story, k, rtol=1e-12)
    with pytest.raises(ValueError, match="tested_K or tested_story"):
        frame_stiffness(m, brace, control_floor)
