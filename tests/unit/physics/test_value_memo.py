"""The one value memo (pipeline.physics.value_memo): hits, its count and byte bounds."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pytest

from pipeline.physics.value_memo import ValueMemo


def _counting(memo: ValueMemo, calls: list[object]):  # type: ignore[no-untyped-def]
    def get(*args: object) -> object:
        def compute() -> object:
            calls.append(args)
            return np.full(int(args[0]), float(args[0]))

        return memo.get(args, compute)

    return get


def test_a_hit_is_the_kept_result_and_equal_values_hit() -> None:
    calls: list[object] = []
    get = _counting(ValueMemo(), calls)
    first = get(3, np.array([1.0, 2.0]))
    assert get(3, np.array([1.0, 2.0])) is first  # a new array of the same value
    assert get(3, np.array([1.0, 2.5])) is not first
    assert len(calls) == 2


def test_the_count_bound_drops_the_least_recently_used() -> None:
    memo = ValueMemo(2)
    calls: list[object] = []
    get = _counting(memo, calls)
    get(1), get(2), get(1)  # 1 used last
    get(3)  # drops 2
    assert len(memo.results) == 2
    get(1)
    assert len(calls) == 3
    get(2)
    assert len(calls) == 4 and len(memo.results) == 2


def test_the_byte_bound_keeps_the_latest_results_and_the_newest_whatever_its_size() -> None:
    memo = ValueMemo(max_bytes=100, nbytes=lambda a: a.nbytes)
    calls: list[object] = []
    get = _counting(memo, calls)
    get(5), get(6)  # 40 + 48 bytes
    assert memo.kept_bytes == 88 and len(memo.results) == 2
    get(4)  # 120 bytes: the oldest (5, 40 bytes) goes
    assert memo.kept_bytes == 80 and len(memo.results) == 2
    get(6)  # kept
    assert len(calls) == 3
    get(20)  # 160 bytes alone: kept, every other dropped
    assert memo.kept_bytes == 160 and len(memo.results) == 1
    get(20)
    assert len(calls) == 4
    memo.clear()
    assert memo.kept_bytes == 0 and not memo.results


@dataclass(frozen=True)
class _Value:
    x: float
    memo: dict[str, int] = field(default_factory=dict, compare=False)

    @cached_property
    def doubled(self) -> float:
        return 2 * self.x


def test_a_dataclass_is_keyed_by_its_compared_fields_and_unpicklable_arguments_are_not_kept() -> (
    None
):
    memo = ValueMemo()
    first = memo.get((_Value(1.5),), lambda: object())
    seen = _Value(1.5, memo={"a": 1})
    assert seen.doubled == 3.0  # a cached_property stored on the object
    assert memo.get((seen,), lambda: object()) is first
    calls: list[int] = []
    for _ in range(2):
        memo.get((lambda: 0,), lambda: calls.append(1))
    assert calls == [1, 1] and len(memo.results) == 1


def test_bad_bounds_are_refused() -> None:
    with pytest.raises(ValueError, match="size must be >= 1 or None, got 0"):
        ValueMemo(0)
    with pytest.raises(ValueError, match="max_bytes and nbytes go together"):
        ValueMemo(max_bytes=10)
