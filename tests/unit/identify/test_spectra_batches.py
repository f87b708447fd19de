"""Welch spectra of a long run are taken a batch of segments at a time
(pipeline.identify.spectra): the per-segment spectra are those of the one-shot
transform, and agree with scipy.signal.csd / welch summed over the segments."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig

import pipeline.identify.spectra as spectra


def _inputs(n: int = 60_000) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(11)
    x = rng.standard_normal(n)
    Y = np.column_stack([np.convolve(x, rng.standard_normal(30), "same") for _ in range(3)])
    return x, Y + 0.1 * rng.standard_normal(Y.shape)


def test_batches_give_the_one_shot_spectra(monkeypatch: pytest.MonkeyPatch) -> None:
    x, Y = _inputs()
    whole = spectra.welch_frf([x], [Y], 1000.0, segment_s=2.0, band_hz=(0.5, 100.0))
    # force batches of 3 segments (2000 samples x 4 series = 8000 a segment)
    monkeypatch.setattr(spectra, "_BATCH_SAMPLES", 3 * 2000 * 4)
    batched = spectra.welch_frf([x], [Y], 1000.0, segment_s=2.0, band_hz=(0.5, 100.0))
    assert batched.n_segments == whole.n_segments == 59
    for a, b in ((whole.Sxx_seg, batched.Sxx_seg), (whole.Sxy_seg, batched.Sxy_seg),
                 (whole.Syy_seg, batched.Syy_seg)):  # fmt: skip
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=0.0)


def test_spectra_match_scipy_welch_and_csd() -> None:
    x, Y = _inputs()
    w = spectra.welch_frf([x], [Y], 1000.0, segment_s=2.0, band_hz=(0.5, 100.0))
    f, Pxy = sig.csd(x, Y[:, 0], fs=1000.0, nperseg=2000, detrend="constant", average="mean")
    _, Pxx = sig.welch(x, fs=1000.0, nperseg=2000, detrend="constant", average="mean")
    keep = (f >= 0.5) & (f <= 100.0) & (f > 0)
    H, _ = w.estimate()
    np.testing.assert_allclose(H[:, 0], (Pxy / Pxx)[keep], rtol=1e-9)


@pytest.mark.parametrize("frequency_major", [True, False])
def test_sums_over_segments_do_not_depend_on_the_batches(
    monkeypatch: pytest.MonkeyPatch, frequency_major: bool
) -> None:
    """The estimates (sums over the kept segments) are the same bits whatever the batch;
    the per-segment layout (which sets the order of those sums) is the run's, by size."""
    x, Y = _inputs()
    if not frequency_major:
        monkeypatch.setattr(spectra, "_FREQUENCY_MAJOR_SAMPLES", 0)
    whole = spectra.welch_frf([x, x[:30_000]], [Y, Y[:30_000]], 1000.0, segment_s=2.0)
    monkeypatch.setattr(spectra, "_BATCH_SAMPLES", 3 * 2000 * 4)
    blocks = [(Y[:, :1], Y[:, 1:]), (Y[:30_000, :1], Y[:30_000, 1:])]
    batched = spectra.welch_frf([x, x[:30_000]], blocks, 1000.0, segment_s=2.0)
    assert whole.Sxy_seg.strides == batched.Sxy_seg.strides
    # frequency-major: a bin's segments side by side; segment-major: a segment's bins
    assert (whole.Sxy_seg.strides[1] > whole.Sxy_seg.strides[0]) == frequency_major
    for a, b in ((whole.Sxx_seg, batched.Sxx_seg), (whole.Sxy_seg, batched.Sxy_seg),
                 (whole.Syy_seg, batched.Syy_seg)):  # fmt: skip
        assert np.array_equal(a, b)
    segs = spectra.block_bootstrap(np.random.default_rng(1), whole.run_of_segment, 2)
    one = (batched.subset_runs(1).estimate(), whole.subset_runs(1).estimate())
    for got, want in ((batched.estimate(), whole.estimate()),
                      (batched.estimate(segs), whole.estimate(segs)), one):  # fmt: skip
        assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))
