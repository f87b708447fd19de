"""The identified parameters' covariance and the models drawn from it: the stated
covariance, the draws' sample covariance against the stored one, a drawn model rebuilt
as identification assembles the central one, and the fits' residual spectrum."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pipeline.data import ActuatorModel, IdentifiedModel, ParameterCovariance
from pipeline.identify import identify_structure
from pipeline.identify.model_draws import (
    draw_models,
    draw_parameters,
    joint_covariance,
    model_with_parameters,
    scalar_covariance,
)
from pipeline.identify.spectra import (
    delta_method_covariance,
    delta_method_stderr,
    residual_spectrum,
    stated_covariance,
)
from pipeline.physics.structure import modal_damping_matrix, shear_stiffness_matrix
from tests.unit.identify.test_identify import MASSES, _three_story

K_FIT = np.array([1880e3, 910e3, 1345e3])
ZETA = np.array([0.009, 0.0075, 0.0078])
K_H = 565e3


def _cov_3() -> ParameterCovariance:
    sd = np.array([2.0, 0.5, 3.0])
    corr = np.array([[1.0, 0.6, -0.3], [0.6, 1.0, 0.2], [-0.3, 0.2, 1.0]])
    return ParameterCovariance(
        ("a", "b", "c"), np.array([10.0, 5.0, 20.0]), corr * np.outer(sd, sd)
    )


def test_draws_have_the_stored_covariance() -> None:
    """4000 seeded draws: every entry of the sample covariance within 4 of its standard
    errors, sqrt((S_ii S_jj + S_ij^2) / N) (normal draws), of the stored one; the mean
    within 4 standard errors; the same seed gives the same draws."""
    cov = _cov_3()
    n = 4000
    x = draw_parameters(cov, n, seed=7)
    S = cov.covariance
    se = np.sqrt((np.outer(np.diag(S), np.diag(S)) + S**2) / n)
    assert np.all(np.abs(np.cov(x.T, ddof=1) - S) < 4 * se)
    assert np.all(np.abs(x.mean(axis=0) - cov.values) < 4 * np.sqrt(np.diag(S) / n))
    assert_allclose(draw_parameters(cov, 16, seed=7), x[:16])


def test_stated_covariance_keeps_correlations_and_sets_stated_sd() -> None:
    """Jacobian covariance (chi2_red = 4, so the Birge factor is 2 and the stated scale
    of the Jacobian covariance is 4 / 4 = 1): the standard deviations become the stated
    ones where finite, the Jacobian's where the stated one is NaN; the correlations
    stay."""
    sd_j = np.array([1.0, 2.0, 4.0])
    corr = np.array([[1.0, 0.5, 0.1], [0.5, 1.0, -0.4], [0.1, -0.4, 1.0]])
    cov_j = corr * np.outer(sd_j, sd_j)
    out = stated_covariance(cov_j, 4.0, np.array([3.0, np.nan, 0.5]))
    assert_allclose(np.sqrt(np.diag(out)), [3.0, 2.0, 0.5])
    assert_allclose(out / np.outer(np.sqrt(np.diag(out)), np.sqrt(np.diag(out))), corr)
    # a fit better than its noise (chi2_red 0.25): the Jacobian's taken back, x 1 / 0.25
    out = stated_covariance(cov_j, 0.25, np.full(3, np.nan))
    assert_allclose(out, cov_j / 0.25)


def test_delta_method_covariance_of_a_linear_map() -> None:
    """For ``g(t) = A t`` the delta method is exact: ``A cov A^T``; its diagonal is the
    square of :func:`delta_method_stderr`."""
    A = np.array([[1.0, 2.0], [0.5, -1.0], [3.0, 0.0]])
    cov = np.array([[0.04, 0.01], [0.01, 0.09]])
    out = delta_method_covariance(lambda t: A @ t, np.array([1.0, 2.0]), cov)
    assert_allclose(out, A @ cov @ A.T, rtol=1e-8)
    se = delta_method_stderr(lambda t: A @ t, np.array([1.0, 2.0]), cov)
    assert_allclose(se**2, np.diag(out), rtol=1e-8)


def _shear_model(brace: float | None = None) -> IdentifiedModel:
    """A shear model as identify_day assembles it (control floor 1): the fit's tested
    story stiffnesses, story 1 of the frame less the locked brace."""
    locked = K_H if brace is None else brace
    story = K_FIT.copy()
    story[0] -= locked
    K_t = shear_stiffness_matrix(K_FIT)
    C = modal_damping_matrix(np.diag(MASSES), K_t, ZETA)
    names = (
        *(f"tested_story_stiffness_N_per_m[{i}]" for i in range(3)),
        *(f"damping_ratios[{r}]" for r in range(3)),
    )
    structure = ParameterCovariance(
        names,
        np.concatenate([K_FIT, ZETA]),
        np.diag(np.concatenate([K_FIT * 1e-3, ZETA * 0.05]) ** 2),
    )
    act = ActuatorModel(bandwidth_hz=59.0, delay_s=0.00225, gain=1.025)
    act_cov = ParameterCovariance(
        ("actuator.bandwidth_hz", "actuator.delay_s", "actuator.gain"),
        np.array([59.0, 0.00225, 1.025]),
        np.diag([0.1, 1e-5, 1e-3]) ** 2,
    )
    cov = joint_covariance(
        [
            structure,
            scalar_covariance("tendon_horizontal_stiffness_N_per_m", K_H, 500.0),
            None
            if brace is None
            else scalar_covariance("locked_brace_stiffness_N_per_m", brace, 800.0),
            act_cov,
        ]
    )
    return IdentifiedModel(
        masses_kg=np.asarray(MASSES, float),
        story_stiffness_N_per_m=story,
        tendon_horizontal_stiffness_N_per_m=K_H,
        damping_C=C,
        frequencies_hz=np.zeros(3),
        damping_ratios=ZETA,
        mode_shapes=np.eye(3),
        actuator=act,
        covariance=cov,
        locked_brace_stiffness_N_per_m=brace,
    )


def test_joint_covariance_is_block_diagonal() -> None:
    m = _shear_model(brace=500e3)
    cov = m.covariance
    assert cov is not None
    assert len(cov.names) == 6 + 1 + 1 + 3
    assert cov.names[6:8] == (
        "tendon_horizontal_stiffness_N_per_m",
        "locked_brace_stiffness_N_per_m",
    )
    assert_allclose(cov.covariance[6, 6], 500.0**2)
    assert_allclose(cov.covariance[:6, 6:], 0.0)
    assert joint_covariance([None, None]) is None
    assert scalar_covariance("x", 1.0, math.nan) is None


@pytest.mark.parametrize("brace", [None, 500e3])
def test_model_with_parameters_rebuilds_the_model(brace: float | None) -> None:
    """The central values give back the model (stiffness, damping matrix); a draw with
    another locked brace moves the frame's story 1 by it and leaves the structure as
    tested; the actuator fields and k_h are set."""
    m = _shear_model(brace)
    cov = m.covariance
    assert cov is not None
    same = model_with_parameters(m, cov.values)
    assert_allclose(same.story_stiffness_N_per_m, m.story_stiffness_N_per_m, rtol=1e-14)
    assert_allclose(same.damping_C, m.damping_C, rtol=1e-12, atol=1e-9)
    assert same.covariance is None
    values = np.array(cov.values, float)
    i_lock = cov.names.index(
        "tendon_horizontal_stiffness_N_per_m" if brace is None else "locked_brace_stiffness_N_per_m"
    )
    values[i_lock] += 1000.0
    values[cov.names.index("actuator.delay_s")] = 0.0025
    drawn = model_with_parameters(m, values)
    assert_allclose(drawn.story_stiffness_N_per_m[0], m.story_stiffness_N_per_m[0] - 1000.0)
    assert_allclose(drawn.story_stiffness_N_per_m[1:], m.story_stiffness_N_per_m[1:])
    tested = shear_stiffness_matrix(drawn.story_stiffness_N_per_m)
    tested[0, 0] += drawn.locked_brace_N_per_m
    assert_allclose(tested, shear_stiffness_matrix(K_FIT), rtol=1e-12)
    assert drawn.actuator.delay_s == 0.0025
    w = np.sqrt(np.linalg.eigvalsh(np.linalg.solve(np.diag(MASSES), tested)))
    assert_allclose(np.sort(drawn.frequencies_hz), np.sort(w) / (2 * np.pi), rtol=1e-6)


def test_draw_models_seeded_and_varied() -> None:
    m = _shear_model()
    a, b = draw_models(m, 8, seed=3), draw_models(m, 8, seed=3)
    assert len(a) == 8
    k_a = np.array([x.tendon_horizontal_stiffness_N_per_m for x in a])
    assert_allclose(k_a, [x.tendon_horizontal_stiffness_N_per_m for x in b])
    assert np.std(k_a) > 0
    assert draw_models(dataclasses.replace(m, covariance=None), 8, seed=3) == []


def test_residual_spectrum_numbers() -> None:
    """Band means of |r|^2 / 2 over the fitted bins: r = 1 + 1j in band 1 (|r|^2/2 = 1),
    r = 2 in band 2 (2); a band without fitted bins is None; outputs and combined."""
    f = np.array([0.25, 0.75, 1.25, 1.75, 2.5])
    r = np.array([[1 + 1j, 1 + 1j], [1 + 1j, 1 + 1j], [2, 2], [2, 2], [5, 5]], complex)
    fitted = np.ones((5, 2), bool)
    fitted[4] = False
    out = residual_spectrum(f, r, fitted, (0.0, 3.0), ["a", "b"], n_bands=3)
    assert out["band_edges_hz"] == [0.0, 1.0, 2.0, 3.0]
    assert out["combined"][2] is None and out["outputs"]["a"][2] is None
    assert_allclose(out["combined"][:2], [1.0, 2.0], rtol=1e-14)
    assert_allclose(out["outputs"]["a"][:2], [1.0, 2.0], rtol=1e-14)
    assert out["n_values"] == [4, 4, 0]


def test_identified_structure_covariance_matches_stated_errors() -> None:
    """On a white-noise run inside the model class: the covariance's standard
    deviations are the stated errors of the tested story stiffnesses and damping ratios,
    the values are the fitted ones, and the residual spectrum's bands are near 1 (the
    model explains the data to its noise)."""
    sid = identify_structure([_three_story()], MASSES)
    cov = sid.covariance
    assert cov is not None
    assert cov.names[0] == "tested_story_stiffness_N_per_m[0]"
    sd = np.sqrt(np.diag(cov.covariance))
    assert_allclose(cov.values[:3], sid.story_stiffness_N_per_m, rtol=1e-12)
    assert_allclose(cov.values[3:], sid.damping_ratios, rtol=1e-12)
    assert_allclose(sd[:3], sid.stderr["story_stiffness_N_per_m"], rtol=1e-9)
    resolved = np.isfinite(sid.stderr["damping_ratios"])
    assert_allclose(sd[3:][resolved], sid.stderr["damping_ratios"][resolved], rtol=1e-9)
    assert np.all(np.linalg.eigvalsh(cov.covariance) > 0)
    combined = [x for x in sid.residual_spectrum["combined"] if x is not None]
    assert combined and 0.5 < float(np.median(combined)) < 2.0
