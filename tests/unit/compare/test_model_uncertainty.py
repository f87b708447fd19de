"""The identified model's uncertainty carried into Table 1: the interval of a linear
SDOF trial's simulated peak against the delta method, the intervals of the reductions
(each draw paired with itself), and the summary of the propagation."""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pipeline.compare import propagated_uncertainty, table1
from pipeline.compare.peaks import INTERVAL_SIGMAS, interval_records
from pipeline.config import ResimulateConfig
from pipeline.data import (
    ActuatorModel,
    IdentifiedModel,
    Kinematics,
    ModelDrawPeaks,
    ParameterCovariance,
    Trial,
)
from pipeline.identify.model_draws import model_with_parameters
from pipeline.physics.structure import modal_damping_matrix
from pipeline.reconstruct import reconstruct
from pipeline.resimulate import day_model_draws, model_draw_peaks, resimulate
from tests.builders.results import make_day_input
from tests.builders.trials import SyntheticSpec, make_trial_and_truth

MASS_KG = 981.0
K_TESTED = 1.5e6
ZETA = 0.02
K_H = 573e3


@cache
def _sdof() -> tuple[Trial, Kinematics]:
    spec = SyntheticSpec(
        masses_kg=(MASS_KG,),
        story_stiffness_N_per_m=(K_TESTED,),
        damping_ratio=ZETA,
        duration_s=8.0,
        excitation_s=6.0,
    )
    trial, _ = make_trial_and_truth(spec)
    return trial, reconstruct(trial)


def _sdof_model() -> IdentifiedModel:
    """The SDOF as identified: tested stiffness, damping ratio and k_h, the first two
    correlated; errors small enough for the peak to be linear in them (the peak of a
    random response is not smooth over larger changes: at 10 % on the damping ratio
    its slope halves over one standard deviation)."""
    sd = np.array([0.002 * K_TESTED, 0.01 * ZETA, 0.005 * K_H])
    corr = np.array([[1.0, 0.4, 0.0], [0.4, 1.0, 0.0], [0.0, 0.0, 1.0]])
    cov = ParameterCovariance(
        (
            "tested_story_stiffness_N_per_m[0]",
            "damping_ratios[0]",
            "tendon_horizontal_stiffness_N_per_m",
        ),
        np.array([K_TESTED, ZETA, K_H]),
        corr * np.outer(sd, sd),
    )
    M, K = np.array([[MASS_KG]]), np.array([[K_TESTED]])
    return IdentifiedModel(
        masses_kg=np.array([MASS_KG]),
        story_stiffness_N_per_m=np.array([K_TESTED - K_H]),
        tendon_horizontal_stiffness_N_per_m=K_H,
        damping_C=modal_damping_matrix(M, K, [ZETA]),
        frequencies_hz=np.array([np.sqrt(K_TESTED / MASS_KG) / (2 * np.pi)]),
        damping_ratios=np.array([ZETA]),
        mode_shapes=np.eye(1),
        actuator=ActuatorModel(bandwidth_hz=60.0, delay_s=0.002),
        covariance=cov,
    )


def test_sdof_interval_matches_the_delta_method() -> None:
    """A linear SDOF, uncontrolled: the standard deviation of the peak displacement
    and of the passive tendon force over 96 seeded draws equals the delta method's
    ``sqrt(g^T S g)`` (``g`` the central-difference gradient of the re-simulated peak
    in the three parameters, re-simulated by :func:`resimulate`, an independent path)
    within 3 standard errors of a sample standard deviation, 1 / sqrt(2 (N - 1)); the
    draws' mean is the central value within 4 of its standard errors."""
    trial, kin = _sdof()
    model = _sdof_model()
    n = 96
    cfg = ResimulateConfig(n_model_draws=n, model_draw_seed=5)
    draws = model_draw_peaks(trial, kin, day_model_draws(model, cfg), cfg)
    assert draws is not None and draws.rel_disp_m.shape == (n, 1)
    cov = model.covariance
    assert cov is not None

    def peaks(values: np.ndarray) -> np.ndarray:
        sim = resimulate(trial, kin, model_with_parameters(model, values))
        return np.array(
            [np.max(np.abs(sim.rel_disp_m[:, 0])), np.max(np.abs(sim.control_force_N))], float
        )

    steps = 0.5 * np.sqrt(np.diag(cov.covariance))
    grad = np.column_stack(
        [
            (peaks(cov.values + h * e) - peaks(cov.values - h * e)) / (2 * h)
            for h, e in zip(steps, np.eye(3), strict=True)
        ]
    )
    sigma_delta = np.sqrt(np.einsum("ij,jk,ik->i", grad, cov.covariance, grad))
    sample = np.array([draws.rel_disp_m[:, 0].std(ddof=1), draws.control_force_N.std(ddof=1)])
    tol = 3.0 / np.sqrt(2 * (n - 1))
    assert np.all(np.abs(sample / sigma_delta - 1.0) < tol), (sample, sigma_delta)
    central = peaks(cov.values)
    mean = np.array([draws.rel_disp_m[:, 0].mean(), draws.control_force_N.mean()])
    # the draws' peaks are on the simulation grid, the central one on the DAQ's
    assert np.all(np.abs(mean - central) < 4 * sigma_delta / np.sqrt(n) + 1e-3 * central)
    # stiffness and damping both matter: the interval is not the k_h term alone
    assert abs(grad[0, 1]) * np.sqrt(cov.covariance[1, 1]) > 0.2 * sigma_delta[0]


def _with_draws(day, disp_m_by_stem: dict[str, np.ndarray]):  # type: ignore[no-untyped-def]
    """The synthetic day with model draws on the trials named (floors' peak
    displacements per draw; accelerations and force a fixed multiple)."""
    trials = []
    for r in day.trials:
        d = disp_m_by_stem.get(r.outcome.stem)
        if d is not None and r.simulation is not None:
            draws = ModelDrawPeaks(
                rel_disp_m=d, abs_acc_m_s2=d * 50.0, control_force_N=d[:, 0] * 1e5, seed=1
            )
            r = dataclasses.replace(
                r, simulation=dataclasses.replace(r.simulation, model_draws=draws)
            )
        trials.append(r)
    return dataclasses.replace(day, trials=tuple(trials))


def test_intervals_of_peaks_and_paired_reductions() -> None:
    """The peak's interval is the central value +- 2 sample standard deviations of
    the draws; the reduction's comes from the draws paired with their reference's: a
    controlled trial whose every draw is 60 % of the reference's same draw has a
    reduction interval of zero width, however much the draws scatter."""
    day = make_day_input().day
    t1 = table1(day)
    sim = t1[t1["source"] == "sim"]
    ref_stem = next(s for s, law in zip(sim["stem"], sim["law"], strict=True) if law == "none")
    block = t1[t1["stem"] == ref_stem]["excitation"].iloc[0]
    ctrl = next(
        s
        for s, law, ex in zip(sim["stem"], sim["law"], sim["excitation"], strict=True)
        if law != "none" and ex == block
    )
    rng = np.random.default_rng(2)
    ref_draws = 0.01 * (1.0 + 0.02 * rng.standard_normal((16, 3)))
    day = _with_draws(day, {ref_stem: ref_draws, ctrl: 0.6 * ref_draws})
    t1 = table1(day)
    row = t1[(t1["stem"] == ref_stem) & (t1["source"] == "sim") & (t1["floor"] == 2)].iloc[0]
    half = INTERVAL_SIGMAS * ref_draws[:, 1].std(ddof=1) * 100.0
    assert_allclose(row["peak_rel_disp_cm_hi"] - row["peak_rel_disp_cm"], half, rtol=1e-12)
    assert_allclose(row["peak_rel_disp_cm"] - row["peak_rel_disp_cm_lo"], half, rtol=1e-12)
    assert np.isnan(row["disp_reduction_pct_lo"])  # the reference has no reduction
    crow = t1[(t1["stem"] == ctrl) & (t1["source"] == "sim") & (t1["floor"] == 3)].iloc[0]
    assert_allclose(crow["disp_reduction_pct_hi"], crow["disp_reduction_pct"], atol=1e-9)
    assert_allclose(crow["acc_reduction_pct_lo"], crow["acc_reduction_pct"], atol=1e-9)
    exp_rows = t1[t1["source"] == "exp"]
    assert exp_rows["peak_rel_disp_cm_lo"].isna().all()
    # the summary: counts and the expected agreement in % of the simulated value
    pu = propagated_uncertainty(day)
    assert pu["n_draws"] == 16 and pu["seed"] == 1
    a = pu["expected_agreement"]["peak_rel_disp_cm"]
    assert a["n_cells"] == 6
    rel = INTERVAL_SIGMAS * ref_draws.std(axis=0, ddof=1) / ref_draws.mean(axis=0) * 100.0
    assert a["max_half_width_pct"] == pytest.approx(
        max(
            (r["peak_rel_disp_cm_hi"] - r["peak_rel_disp_cm_lo"]) / 2 / r["peak_rel_disp_cm"] * 100
            for r in t1[t1["source"] == "sim"]
            .dropna(subset=["peak_rel_disp_cm_lo"])
            .to_dict("records")
        )
    )
    assert a["max_half_width_pct"] > 0.5 * rel.min()
    counts = pu["exp_in_sim_interval"]["peak_rel_disp_cm"]
    assert counts["inside"] + counts["outside"] == 6
    assert len(pu["cells"]) == 6
    # made once per day: asked again (the index page, then summary.json), the same values
    again = propagated_uncertainty(day)
    assert again == pu and again is not pu and again["cells"] is pu["cells"]
    other = _with_draws(day, {ref_stem: 2.0 * ref_draws, ctrl: 1.2 * ref_draws})  # sd x 2
    wider = propagated_uncertainty(other)["expected_agreement"]["peak_rel_disp_cm"]
    assert wider["max_half_width_pct"] == pytest.approx(2.0 * a["max_half_width_pct"], rel=1e-9)


def test_interval_records_without_draws_are_nan() -> None:
    day = make_day_input().day
    r = next(x for x in day.trials if x.simulation is not None)
    out = interval_records(r, (), {"source": "sim", "floor": 1, "peak_rel_disp_cm": 1.0}, 1)
    assert all(np.isnan(v) for v in out.values())


def test_the_draws_column_peaks_are_numpys_max_of_abs() -> None:
    """The draws' peaks, a column at a time of a loop's strided rows, are
    ``np.max(np.abs(x), axis=0)`` exactly, a NaN included."""
    from pipeline.resimulate import _column_peaks

    rng = np.random.default_rng(3)
    states = rng.standard_normal((5001, 14))
    for x in (states[:, :3], states[:, 3:6], states[:, :1]):
        assert np.array_equal(_column_peaks(x), np.max(np.abs(x), axis=0))
    states[17, 1] = np.nan
    got, want = _column_peaks(states[:, :3]), np.max(np.abs(states[:, :3]), axis=0)
    assert np.isnan(got[1]) and np.array_equal(got, want, equal_nan=True)
