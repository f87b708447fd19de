"""The analog velocity chain identified from the data (pipeline.identify.velocity_chain):
the fit on synthetic spectra whose chain is built with scipy.signal (independent of the
fit's own model), a chain other than the lab's (25 Hz, order 2) included; the committed
day's chain against its truth; the chain's response against its state space."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sig

from pipeline.config import IdentifyConfig
from pipeline.identify.spectra import WelchFRF
from pipeline.identify.velocity_chain import (
    ChainSpectrum,
    chain_phase_stderr_deg,
    fit_velocity_chain,
    identify_velocity_chain,
)
from pipeline.physics.simulate import VelocityChain, analog_velocity_filter

COMMITTED = Path(__file__).resolve().parents[3] / "raw" / "2026-12-12"


def _scipy_chain(f_hz: np.ndarray, lowpass_hz: float, order: int, diff_hz: float) -> np.ndarray:
    """The chain's response built with scipy.signal alone: Butterworth times the
    band-limited differentiator ``s / (1 + s / wd)``."""
    wd = 2 * np.pi * diff_hz
    b, a = sig.butter(order, 2 * np.pi * lowpass_hz, analog=True)
    num, den = np.polymul(b, [wd, 0.0]), np.polymul(a, [1.0, wd])
    return sig.freqs(num, den, worN=2 * np.pi * f_hz)[1]


def _synthetic_spectrum(
    lowpass_hz: float, order: int, diff_hz: float, *, gain: float = 1.0, seed: int = 7
) -> ChainSpectrum:
    """Per-segment spectra of a reference to ``[floor displacement, velocity]``:
    the displacement's response a lightly damped mode, the velocity the scipy chain on
    it, each segment with 1 % complex noise on both outputs (seeded)."""
    rng = np.random.default_rng(seed)
    fs, nper, n_seg = 1000.0, 4000, 24
    f = np.arange(2, 241) * fs / nper  # 0.5-60 Hz
    Hd = 1.0 / (1.0 - (f / 8.0) ** 2 + 2j * 0.05 * f / 8.0)
    Hv = gain * _scipy_chain(f, lowpass_hz, order, diff_hz) * Hd

    def noisy(H: np.ndarray) -> np.ndarray:
        e = rng.normal(size=(n_seg, f.size)) + 1j * rng.normal(size=(n_seg, f.size))
        return H[None, :] * (1.0 + 0.01 * e)

    sxy = np.stack([noisy(Hd), noisy(Hv)], axis=2)
    syy = np.abs(sxy) ** 2 / 0.999
    welch = WelchFRF(
        f_hz=f, Sxx_seg=np.ones((n_seg, f.size)), Sxy_seg=sxy, Syy_seg=syy, fs_hz=fs,
        nperseg=nper, overlap=0.5, window=sig.get_window("hann", nper),
        run_of_segment=np.zeros(n_seg, int),
    )  # fmt: skip
    return ChainSpectrum("synthetic", (1,), welch, np.ones((f.size, 2), complex))


@pytest.mark.parametrize(
    ("lowpass_hz", "order", "diff_hz"), [(25.0, 2, 100.0), (50.0, 2, 100.0), (30.0, 3, 80.0)]
)
def test_the_fit_recovers_a_chain_built_with_scipy(
    lowpass_hz: float, order: int, diff_hz: float
) -> None:
    """The low-pass within 1 %, the order exactly, every parameter within 3 of its
    stated errors; the gain 1."""
    est, record = fit_velocity_chain(
        [_synthetic_spectrum(lowpass_hz, order, diff_hz)], IdentifyConfig()
    )
    assert est.lowpass_order == order
    assert est.lowpass_hz == pytest.approx(lowpass_hz, rel=0.01)
    for value, true, se in (
        (est.lowpass_hz, lowpass_hz, est.lowpass_hz_stderr),
        (est.differentiator_hz, diff_hz, est.differentiator_hz_stderr),
        (est.gain, 1.0, est.gain_stderr),
    ):
        assert se > 0 and abs(value - true) <= 3 * se
    assert est.gain == pytest.approx(1.0, abs=0.005)
    assert est.reduced_chi2 < 3.0 and est.band_hz == pytest.approx((0.5, 60.0))
    chosen = [sel["chosen"] for sel in record["order_selection"]]  # type: ignore[attr-defined]
    assert chosen[-1] == f"order_{order}"


def test_a_wrong_sensitivity_is_the_gain_not_the_chain() -> None:
    """A velocity channel 3 % too sensitive: the gain says so, the chain is unmoved."""
    est, _ = fit_velocity_chain([_synthetic_spectrum(25.0, 2, 100.0, gain=1.03)], IdentifyConfig())
    assert (
        est.gain == pytest.approx(1.03, abs=0.005) and abs(est.gain - 1.03) <= 3 * est.gain_stderr
    )
    assert est.lowpass_order == 2 and est.lowpass_hz == pytest.approx(25.0, rel=0.01)


def test_too_few_coherent_bins_are_refused() -> None:
    sp = _synthetic_spectrum(25.0, 2, 100.0)
    cfg = IdentifyConfig(coherence_min=0.9999)
    with pytest.raises(ValueError, match=r"only 0 bins with coherence >= 0\.9999 in synthetic"):
        fit_velocity_chain([sp], cfg)


def test_the_chain_response_is_its_state_space() -> None:
    """:meth:`VelocityChain.frequency_response` against the state space the simulations
    run (``analog_velocity_filter``), and the phase's delta-method error against a
    Monte Carlo of the covariance."""
    f = np.array([1.0, 13.0, 40.0, 120.0])
    for order in (1, 2, 3, 4):
        a, b, c, d = analog_velocity_filter(37.0, order, 90.0)
        s = 2j * np.pi * f
        ss = np.array([c @ np.linalg.solve(si * np.eye(a.shape[0]) - a, b) + d[0] for si in s])
        chain = VelocityChain(37.0, order, 90.0)
        np.testing.assert_allclose(chain.frequency_response(f), ss, rtol=1e-10)
        np.testing.assert_allclose(chain.frequency_response(f), _scipy_chain(f, 37.0, order, 90.0),
                                   rtol=1e-12)  # fmt: skip
    est, _ = fit_velocity_chain([_synthetic_spectrum(25.0, 2, 100.0)], IdentifyConfig())
    rng = np.random.default_rng(11)
    draws = rng.multivariate_normal([est.lowpass_hz, est.differentiator_hz, est.gain],
                                    est.covariance, 1000)  # fmt: skip
    phases = [VelocityChain(lp, 2, fd).phase_deg(13.0) for lp, fd, _g in draws]
    assert chain_phase_stderr_deg(est, 13.0) == pytest.approx(np.std(phases), rel=0.1)


def test_the_committed_day_chain_within_three_sigma_of_truth() -> None:
    """The committed (frame) day's runs 01 and 02: the true chain (truth/rig.toml, 50 Hz
    order 2, 100 Hz differentiator) within 3 stated errors."""
    import tomllib

    from pipeline.ingest import read_trial
    from pipeline.reconstruct import reconstruct
    from pipeline.run.jobs import without_native_samples

    trials = [read_trial(COMMITTED / f"{s}.mcap") for s in ("01-white-noise-id", "02-actuator-id")]
    kinematics = {t.stem: reconstruct(t) for t in trials}
    # as the day command hands them on: the DAQ's motion and velocity channels dropped
    trials = [without_native_samples(t, reconstructed=True) for t in trials]
    true = tomllib.loads((COMMITTED / "truth" / "rig.toml").read_text())["velocity_chain"]
    est, step, frfs = identify_velocity_chain(trials, kinematics, IdentifyConfig())
    assert est is not None and est.lowpass_order == true["lowpass_order"] == 2
    assert abs(est.lowpass_hz - true["lowpass_hz"]) <= 3 * est.lowpass_hz_stderr
    assert (
        abs(est.differentiator_hz - true["differentiator_hz"]) <= 3 * est.differentiator_hz_stderr
    )
    assert est.lowpass_hz_stderr < 0.05 * est.lowpass_hz
    assert est.floors == (1, 2, 3) and set(frfs) == {"01-white-noise-id", "02-actuator-id"}
    assert step.params["lowpass_order"] == 2 and math.isfinite(est.reduced_chi2)
    per_floor = step.params["per_floor"]  # the floors share the chain: each alone agrees
    assert set(per_floor) == {"floor1", "floor2", "floor3"}
    for fit in per_floor.values():
        assert abs(fit["lowpass_hz"] - est.lowpass_hz) <= 3 * fit["lowpass_hz_stderr"]


def test_a_gain_off_one_is_a_fit_quality_flag() -> None:
    """The gain is reported, not absorbed: 3 % off 1 (beyond 2 % and 3 sigma) is a
    ``fit_quality`` flag on ``/model/velocity_chain``; 0.3 % is not."""
    import dataclasses

    from pipeline.data import ActuatorModel, IdentifiedModel, ProcessingStep
    from pipeline.identify.quality import fit_flags

    est, _record = fit_velocity_chain([_synthetic_spectrum(25.0, 2, 100.0)], IdentifyConfig())
    step = ProcessingStep("identify_velocity_chain", {"reduced_chi2": est.reduced_chi2})
    model = IdentifiedModel(
        masses_kg=np.ones(3), story_stiffness_N_per_m=np.ones(3),
        tendon_horizontal_stiffness_N_per_m=1.0, damping_C=np.eye(3),
        frequencies_hz=np.ones(3), damping_ratios=np.ones(3), mode_shapes=np.eye(3),
        actuator=ActuatorModel(50.0, 0.002), steps=(step,),
        velocity_chain=dataclasses.replace(est, gain=1.003),
    )  # fmt: skip
    assert fit_flags(model) == ()
    off = dataclasses.replace(model, velocity_chain=dataclasses.replace(est, gain=1.03))
    (flag,) = fit_flags(off)
    assert flag.kind == "fit_quality" and flag.topic == "/model/velocity_chain"
    assert dict(flag.values) == {"gain": 1.03, "limit": max(3 * est.gain_stderr, 0.02)}
