"""A long trial's parquet tables are written in row groups (pipeline.run.jobs; long-runs.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from pipeline.config import load_config
from pipeline.formats.outputs import kinematics_columns
from pipeline.reconstruct import reconstruct
from pipeline.run import jobs
from tests.builders.parquet_reference import double_frame, write_frames_as_row_groups
from tests.builders.trials import SyntheticSpec, make_trial_and_truth


def test_a_table_written_in_row_groups_reads_back_as_the_whole_frame(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    trial, _ = make_trial_and_truth(SyntheticSpec(duration_s=2.0))
    kin = reconstruct(trial, load_config(None).reconstruct)
    whole = double_frame(kinematics_columns(kin))
    monkeypatch.setattr(jobs, "PARQUET_CHUNK_ROWS", 777)
    jobs._write_table(tmp_path / "k.parquet", kinematics_columns, kin)
    meta = pq.ParquetFile(tmp_path / "k.parquet").metadata
    assert meta.num_row_groups == -(-len(whole) // 777) and meta.num_rows == len(whole)
    back = pd.read_parquet(tmp_path / "k.parquet")
    pd.testing.assert_frame_equal(back, whole)  # same columns, order, dtypes, values
    # a short table is one frame, as before
    monkeypatch.setattr(jobs, "PARQUET_CHUNK_ROWS", len(whole))
    jobs._write_table(tmp_path / "one.parquet", kinematics_columns, kin)
    assert pq.ParquetFile(tmp_path / "one.parquet").metadata.num_row_groups == 1
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "one.parquet"), whole)


def test_row_groups_from_the_arrays_are_the_file_of_the_frame_chunks(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The row groups built straight from the arrays (no frame) give the very file the
    frames of the row chunks gave: schema and pandas metadata, NaN as null, bytes."""
    trial, _ = make_trial_and_truth(SyntheticSpec(duration_s=2.0))
    kin = reconstruct(trial, load_config(None).reconstruct)
    kin.rel_disp_m[5:9, 1] = np.nan  # a gap reads back as null, as from a frame
    whole = double_frame(kinematics_columns(kin))
    monkeypatch.setattr(jobs, "PARQUET_CHUNK_ROWS", 500)
    jobs._write_table(tmp_path / "cols.parquet", kinematics_columns, kin)
    chunks = (whole.iloc[a : a + 500].reset_index(drop=True) for a in range(0, len(whole), 500))
    write_frames_as_row_groups(tmp_path / "frames.parquet", chunks)
    assert (tmp_path / "cols.parquet").read_bytes() == (tmp_path / "frames.parquet").read_bytes()
    a, b = pq.read_table(tmp_path / "cols.parquet"), pq.read_table(tmp_path / "frames.parquet")
    assert a.schema.equals(b.schema, check_metadata=True) and a.equals(b)
    assert a.column("floor2_rel_disp_m").null_count == 4


def test_release_freed_memory_is_safe_to_call() -> None:
    jobs.release_freed_memory()
    jobs.release_freed_memory()
