"""Every path sent to a worker is absolute: a cluster's workers each have a working
folder of their own (issue 25). The executors here record what they are sent."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from pipeline import process_day, process_days
from pipeline.run.executors import Outcome
from pipeline.run.jobs import ReconstructJob


class _Sent(Exception):
    """Raised by the recording executor once it has the first batch of work."""


class _Recording:
    name = "recording"

    def __init__(self, stop: bool) -> None:
        self.items: list[Any] = []
        self.stop = stop

    def map(
        self, fn: Callable[[Any], Any], items: Sequence[Any], progress: Any = None
    ) -> list[Outcome[Any]]:
        self.items.extend(items)
        if self.stop:
            raise _Sent
        return [Outcome(error="not run here") for _ in items]


def _dummy_day(folder: Path) -> Path:
    folder.mkdir(parents=True)
    for name in ("01-a.mcap", "02-b.mcap"):
        (folder / name).write_bytes(name.encode())  # never read: the work is not run
    return folder


def test_one_day_jobs_hold_absolute_paths(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _dummy_day(tmp_path / "raw" / "d1")
    monkeypatch.chdir(tmp_path)
    ex = _Recording(stop=True)
    with pytest.raises(_Sent):
        process_day("raw/d1", "reports/d1", executor=ex)
    assert [type(j) for j in ex.items] == [ReconstructJob, ReconstructJob]
    assert {j.path for j in ex.items} == {
        tmp_path / "raw" / "d1" / "01-a.mcap",
        tmp_path / "raw" / "d1" / "02-b.mcap",
    }
    assert {j.cache_root for j in ex.items} == {tmp_path / "reports" / "d1" / ".cache"}


def test_several_days_go_out_with_absolute_paths_after_the_folder_check(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for d in ("d1", "d2"):
        _dummy_day(tmp_path / "raw" / d)
    (tmp_path / "lab.toml").write_text("[report]\nplots = false\n")
    monkeypatch.chdir(tmp_path)
    ex = _Recording(stop=False)
    checked: list[Sequence[Path]] = []

    @contextmanager
    def recording_executor(
        jobs: int, scheduler: str | None, preload: Sequence[str] = (), days: Sequence[Path] = ()
    ) -> Iterator[_Recording]:
        checked.append(days)
        yield ex

    monkeypatch.setattr("pipeline.run.executors.make_executor", recording_executor)
    results = process_days(["raw/d1", "raw/d2"], "out", config="lab.toml", jobs=2)
    assert [err for _, _, err in results] == ["not run here", "not run here"]
    assert checked == [[tmp_path / "raw" / "d1", tmp_path / "raw" / "d2"]]
    assert [(j.day, j.out, j.config) for j in ex.items] == [
        (tmp_path / "raw" / d, tmp_path / "out" / d, tmp_path / "lab.toml") for d in ("d1", "d2")
    ]
