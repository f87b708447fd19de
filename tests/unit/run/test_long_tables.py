"""A long trial's parquet tables are written in row groups (pipeline.run.jobs; long-runs.md)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from pipeline.config import load_config
from pipeline.formats.outputs import kinematics_frame
from pipeline.reconstruct import reconstruct
from pipeline.run import jobs
from tests.builders.trials import SyntheticSpec, make_trial_and_truth


def test_a_table_written_in_row_groups_reads_back_as_the_whole_frame(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    trial, _ = make_trial_and_truth(SyntheticSpec(duration_s=2.0))
    kin = reconstruct(trial, load_config(None).reconstruct)
    whole = kinematics_frame(kin)
    monkeypatch.setattr(jobs, "PARQUET_CHUNK_ROWS", 777)
    jobs._write_table(tmp_path / "k.parquet", kinematics_frame, kin)
    meta = pq.ParquetFile(tmp_path / "k.parquet").metadata
    assert meta.num_row_groups == -(-len(whole) // 777) and meta.num_rows == len(whole)
    back = pd.read_parquet(tmp_path / "k.parquet")
    pd.testing.assert_frame_equal(back, whole)  # same columns, order, dtypes, values
    # a short table is one frame, as before
    monkeypatch.setattr(jobs, "PARQUET_CHUNK_ROWS", len(whole))
    jobs._write_table(tmp_path / "one.parquet", kinematics_frame, kin)
    assert pq.ParquetFile(tmp_path / "one.parquet").metadata.num_row_groups == 1
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "one.parquet"), whole)


def test_release_freed_memory_is_safe_to_call() -> None:
    jobs.release_freed_memory()
    jobs.release_freed_memory()
