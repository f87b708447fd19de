"""The relative-displacement estimates against a synthetic trial's truth.

``rel_disp_m`` is the Kalman RTS-smoothed displacement (the filter also uses the
accelerometers, so the displacement transducers' noise is averaged out); the raw
difference of the floor and base transducers is kept as ``difference``. Truth comes
from tests/builders/trials.py (an exact shear-building response, seeded sensor noise).
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pipeline.formats.outputs import kinematics_columns
from pipeline.reconstruct import reconstruct
from tests.builders.trials import SyntheticSpec, make_trial_and_truth

#: The smoothed estimate's RMS error is at least this many times below the difference's.
RMS_RATIO_MIN = 3.0
#: Its peak value within this of the true peak (% of the true peak).
PEAK_PCT = 0.1


@pytest.fixture(scope="module")
def synthetic() -> tuple:
    trial, truth = make_trial_and_truth(SyntheticSpec(seed=0))
    return trial, truth, reconstruct(trial)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _peak_err_pct(est: np.ndarray, true: np.ndarray) -> float:
    return 100.0 * (np.max(np.abs(est)) - np.max(np.abs(true))) / np.max(np.abs(true))


def test_rel_disp_is_the_smoothed_estimate_and_beats_the_difference(synthetic: tuple) -> None:
    _, truth, kin = synthetic
    est = kin.displacement_estimates_m
    assert set(est) == {"kalman_smoothed", "difference"}
    assert np.array_equal(kin.rel_disp_m, est["kalman_smoothed"])
    sel = kin.t_s >= 0.0
    for i in range(3):
        d = truth[f"floor{i + 1}_rel_disp_m"].to_numpy()[sel]
        e_k = _rms(est["kalman_smoothed"][sel, i] - d)
        e_d = _rms(est["difference"][sel, i] - d)
        assert e_k * RMS_RATIO_MIN < e_d, (i + 1, e_k, e_d)
        assert abs(_peak_err_pct(est["kalman_smoothed"][sel, i], d)) < PEAK_PCT
        # the difference is the measurement: within a few transducer noise levels
        assert e_d < 1e-5


def test_displacement_gap_stays_a_gap() -> None:
    gaps = (("floor2_disp", 3.0, 3.3),)
    trial, truth = make_trial_and_truth(SyntheticSpec(seed=4, nan_gaps=gaps))
    kin = reconstruct(trial)
    gap = (kin.t_s >= 3.0) & (kin.t_s < 3.3)
    for m, d in kin.displacement_estimates_m.items():
        assert np.isnan(d[gap, 1]).all(), m  # no number where the measurement is missing
        assert np.isfinite(d[~gap, 1]).all(), m
        assert np.isfinite(d[:, [0, 2]]).all(), m
    # around the gap the smoothed estimate still beats the difference
    near = (kin.t_s >= 2.8) & (kin.t_s < 3.5) & ~gap
    d2 = truth["floor2_rel_disp_m"].to_numpy()[near]
    e_k = _rms(kin.rel_disp_m[near, 1] - d2)
    e_d = _rms(kin.displacement_estimates_m["difference"][near, 1] - d2)
    assert e_k * 2 < e_d


def test_the_kinematics_table_has_every_displacement_estimate(synthetic: tuple) -> None:
    _, _, kin = synthetic
    cols = kinematics_columns(kin)
    for i in (1, 2, 3):
        for m in ("kalman_smoothed", "difference"):
            assert_allclose(
                cols[f"floor{i}_rel_disp_{m}_m"], kin.displacement_estimates_m[m][:, i - 1]
            )
        assert_allclose(cols[f"floor{i}_rel_disp_m"], cols[f"floor{i}_rel_disp_kalman_smoothed_m"])
    step = next(s for s in kin.steps if s.name == "velocity_kalman")
    assert "smoothed state d" in step.params["displacement"]
