"""Honest uncertainty: Birge inflation of the statistical standard errors, and the
damping of a mode the record cannot resolve flagged and published without a sigma."""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_allclose

from pipeline.config import IdentifyConfig
from pipeline.identify import identify_structure, welch_frf
from pipeline.identify.spectra import (
    LEAKAGE_CORRECTED_MIN_FRACTION,
    birge_ratio,
    damping_resolution,
    stated_and_statistical,
)
from tests.unit.identify.test_identify import MASSES, _three_story


def test_birge_ratio_inflates_only_a_misfit() -> None:
    assert birge_ratio(4.0) == 2.0
    assert birge_ratio(0.64) == 1.0  # a fit better than its data keeps its errors
    assert math.isnan(birge_ratio(math.nan))
    boot = {"a": np.array([1.0, 2.0])}
    jac = {"a": np.array([3.0, 6.0])}  # Jacobian errors carry sqrt(chi2) already
    stated, statistical, b = stated_and_statistical(boot, jac, 9.0)
    assert b == 3.0
    assert_allclose(statistical["a"], [1.0, 2.0])
    assert_allclose(stated["a"], [3.0, 6.0])
    # without a bootstrap: the Jacobian's taken back to the data's scatter, then inflated
    stated, statistical, _ = stated_and_statistical({}, jac, 9.0)
    assert_allclose(statistical["a"], [1.0, 2.0])
    assert_allclose(stated["a"], [3.0, 6.0])
    stated, statistical, _ = stated_and_statistical({}, jac, 0.25)
    assert_allclose(statistical["a"], [6.0, 12.0])
    assert_allclose(stated["a"], [6.0, 12.0])


def test_damping_resolution_numbers() -> None:
    """40 s of data: Welch segments cut to 10 s (a quarter), 0.1 Hz bins, Hann ENBW 1.5
    bins: 0.15 Hz resolution. A 2.5 Hz mode at 0.8 % (0.04 Hz band) is not resolved
    (it needs 1.5 / 0.04 = 37.5 s segments: the record is too short); a 10 Hz mode at
    5 % (1.0 Hz) is."""
    fs = 200.0
    rng = np.random.default_rng(3)
    x = rng.standard_normal(int(40 * fs))
    wf = welch_frf([x], [x[:, None]], fs, segment_s=20.0)
    assert wf.df_hz == 0.1
    res = damping_resolution(np.array([2.5, 10.0]), np.array([0.008, 0.05]), wf, 40.0, 20.0)
    assert_allclose(res["enbw_bins"], 1.5, rtol=1e-3)
    assert_allclose(res["resolution_hz"], 0.15, rtol=1e-3)
    m1, m2 = res["modes"]
    assert not m1["resolved"] and m2["resolved"]
    assert_allclose(m1["half_power_bandwidth_hz"], 0.04)
    assert_allclose(m1["segment_needed_s"], 37.5, rtol=1e-3)
    assert m1["reason"].startswith("record too short")
    # a long record with a short configured segment: the segment is to blame
    res = damping_resolution(np.array([2.5]), np.array([0.008]), wf, 400.0, 10.0)
    assert res["modes"][0]["reason"].startswith("Welch segment too short")
    # a fit that models the window's leakage resolves down to a quarter cell (0.0375 Hz):
    # the 0.04 Hz band is resolved, a 0.5 % mode (0.025 Hz) is not
    res = damping_resolution(np.array([2.5, 2.5]), np.array([0.008, 0.005]), wf, 40.0, 20.0,
                             leakage_corrected=True)  # fmt: skip
    assert_allclose(res["resolution_hz"], 0.15 * LEAKAGE_CORRECTED_MIN_FRACTION, rtol=1e-3)
    assert [m["resolved"] for m in res["modes"]] == [True, False]
    assert_allclose(res["modes"][1]["segment_needed_s"], 0.25 * 1.5 / 0.025, rtol=1e-3)


def test_short_record_flags_unresolved_damping_with_nan_sigma() -> None:
    """On a 40 s record the 0.8 % first mode (about 0.04 Hz wide) is below the 0.15 Hz
    resolution of 10 s segments (without the leakage correction, which would resolve it):
    NaN sigma for its damping, the others keep theirs."""
    cfg = IdentifyConfig(n_bootstrap=5, leakage_correction=False)
    sid = identify_structure([_three_story(40.0)], MASSES, config=cfg)
    modes = sid.damping_resolution["modes"]
    unresolved = [m["mode"] for m in modes if not m["resolved"]]
    assert 1 in unresolved
    se = np.asarray(sid.stderr["damping_ratios"])
    for r in range(3):
        assert math.isnan(se[r]) == (r + 1 in unresolved)
    assert np.all(np.isfinite(sid.stderr_statistical["damping_ratios"]))
    # stated = statistical x the larger of the Birge ratio and the mode's local one
    b = sid.fit["birge_ratio"]
    local = np.asarray(sid.fit["local_birge_ratios"])
    assert b >= 1.0 and local.shape == (3,) and np.all(local >= 1.0)
    assert_allclose(
        sid.stderr["frequencies_hz"],
        np.maximum(b, local) * np.asarray(sid.stderr_statistical["frequencies_hz"]),
    )
    assert_allclose(
        sid.stderr["story_stiffness_N_per_m"],
        b * np.asarray(sid.stderr_statistical["story_stiffness_N_per_m"]),
    )


def test_band_consistency_is_the_sub_band_estimates_error_of_their_mean() -> None:
    from pipeline.identify.spectra import band_consistency_stderr

    seen = []

    def refit(bins: slice) -> np.ndarray:
        seen.append((bins.start, bins.stop))
        return np.array([1.0, 10.0]) + (bins.start / 30.0) * np.array([0.3, 0.0])

    sd = band_consistency_stderr(refit, 90, n_bands=3)
    assert seen == [(0, 30), (30, 60), (60, 90)]
    # estimates 1.0, 1.3, 1.6: sample sd 0.3, over sqrt(3); a band-independent one: 0
    assert_allclose(sd, [0.3 / math.sqrt(3.0), 0.0], atol=1e-15)


def test_local_birge_ratio_sees_a_misfit_at_one_resonance_only() -> None:
    from pipeline.identify.spectra import local_birge_ratios

    f = np.arange(0.0, 20.0, 0.05)
    resid = np.full((f.size, 2), 1.0 + 1.0j)  # Re and Im each 1 sigma: chi2_red 1
    near5 = np.abs(f - 5.0) <= 0.4
    resid[near5] *= 3.0  # the model misses the 5 Hz peak: local chi2_red 9
    mask = np.ones_like(resid, dtype=bool)
    ratios = local_birge_ratios(f, resid, mask, np.array([2.0, 5.0]), np.array([0.01, 0.01]))
    # within 2 x 2 zeta f = 0.2 Hz (at least 3 bins, 0.15 Hz) of each mode
    assert_allclose(ratios, [1.0, 3.0], rtol=1e-12)
    ratios = local_birge_ratios(f, resid, np.zeros_like(mask), np.array([5.0]), np.array([0.01]))
    assert_allclose(ratios, [1.0])
