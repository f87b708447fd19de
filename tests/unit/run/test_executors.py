"""The executors: order kept, one bad item (or a dying worker) never stops the others."""

from __future__ import annotations

import os

import pytest

from pipeline.run.executors import make_executor


def _square(x: int) -> int:
    if x == 3:
        raise ValueError("three is bad")
    return x * x


def _die(x: int) -> int:
    if x == 1:
        os._exit(7)  # a worker killed under its item
    return x


@pytest.mark.parametrize("jobs", [1, 2])
def test_executor_map_keeps_order_and_isolates_errors(jobs: int) -> None:
    seen: list[int] = []
    with make_executor(jobs) as ex:
        outs = ex.map(_square, list(range(6)), seen.append)
    assert [o.value for o in outs] == [0, 1, 4, None, 16, 25]
    assert outs[3].error == "ValueError: three is bad"
    assert not outs[3].ok and outs[2].ok
    assert sum(seen) == 6


def test_process_executor_survives_a_dying_worker() -> None:
    with make_executor(2) as ex:
        outs = ex.map(_die, [0, 1, 2])
    assert not outs[1].ok
    assert "worker failed" in (outs[1].error or "")


def test_make_executor_rejects_bad_jobs() -> None:
    with (
        pytest.raises(ValueError, match="--jobs must be an integer >= 1, got 0"),
        make_executor(0),
    ):
        pass
