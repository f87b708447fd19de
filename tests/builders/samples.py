"""Expected values of samples as the pipeline holds them (``pipeline.data.SAMPLE_DTYPE``).

The trial holds its measured samples in single precision and every stage computes in
float64; an expected value computed independently in float64 matches to the rounding
to single precision: half an ulp of the value for a sample converted once, and a few
ulps of the signal's full scale for one computed from already rounded samples (an
interpolation, a filter whose taps' absolute sum is a few).
"""

from __future__ import annotations

import numpy as np

from pipeline.data import SAMPLE_DTYPE

#: One ulp of single precision at 1.0 (2^-23).
ULP = float(np.finfo(SAMPLE_DTYPE).eps)


def assert_held(actual: np.ndarray, expected: np.ndarray, full_scale_ulps: float = 1.0) -> None:
    """``actual`` is held in :data:`SAMPLE_DTYPE` and equals the float64 ``expected`` to
    ``full_scale_ulps`` single-precision ulps of ``expected``'s largest magnitude (NaN
    where ``expected`` is NaN)."""
    actual = np.asarray(actual)
    expected = np.asarray(expected, dtype=np.float64)
    assert actual.dtype == SAMPLE_DTYPE, actual.dtype
    assert actual.shape == expected.shape
    np.testing.assert_array_equal(np.isnan(actual), np.isnan(expected))
    finite = np.isfinite(expected)
    scale = float(np.max(np.abs(expected[finite]))) if finite.any() else 0.0
    np.testing.assert_allclose(
        actual[finite], expected[finite], rtol=0, atol=full_scale_ulps * ULP * scale
    )
