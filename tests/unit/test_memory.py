"""The memory helpers (pipeline.memory): views where the rows are one run, the same
numbers as the direct selection, shared arrays read-only."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.memory import finite_pair, freed, row_selection, same_samples, shared_all_true


def test_row_selection_is_a_view_for_one_run_of_rows() -> None:
    x = np.arange(10.0)
    one_run = row_selection(x >= 3)
    assert one_run == slice(3, 10) and np.shares_memory(x[one_run], x)
    gaps = (x < 2) | (x > 7)
    assert np.array_equal(x[row_selection(gaps)], x[gaps])
    assert np.array_equal(x[row_selection(x > 99)], np.zeros(0))


def test_finite_pair_copies_only_when_a_sample_is_missing() -> None:
    a = np.array([1.0, 2.0, 3.0, 4.0], np.float32)
    b = np.array([0.5, np.nan, 1.5, 2.0])
    ea, eb, ok = finite_pair(a, b)
    assert np.array_equal(ok, [True, False, True, True])
    assert np.array_equal(ea, [1.0, 3.0, 4.0]) and np.array_equal(eb, [0.5, 1.5, 2.0])
    full = np.array([1.0, 2.0])
    fa, fb, none = finite_pair(full, full * 2)
    assert none is None and fa is full and fb.dtype == np.float64


def test_shared_arrays_and_stand_ins() -> None:
    shared: dict[int, np.ndarray] = {}
    first = shared_all_true(np.ones(5, bool), shared)
    assert shared_all_true(np.ones(5, bool), shared) is first
    with pytest.raises(ValueError, match="read-only"):
        first[0] = False
    partly = np.array([True, False])
    assert shared_all_true(partly, shared) is partly
    stand_in = freed((1_000_000,), np.float64(np.nan))
    assert stand_in.shape == (1_000_000,) and stand_in.strides == (0,)
    assert same_samples(np.array([1.0, np.nan]), np.array([1.0, np.nan]))
    assert not same_samples(np.array([1.0, 2.0]), np.array([1.0, 3.0]))
