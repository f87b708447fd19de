"""Reference of ``pipeline.io.atomic_write_parquet_columns``: pandas frames written as
the row groups of one Parquet file by pyarrow's writer, and the frame a written table
reads back as, for the tests."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.io import parquet_write_options


def write_frames_as_row_groups(path: Path, frames: Iterable[pd.DataFrame]) -> None:
    """Write frames (the same columns, in order) as the row groups of one Parquet file,
    without the index, with the pipeline's writer options; read back, the file is the
    frames concatenated."""
    writer = None
    try:
        for df in frames:
            table = pa.Table.from_pandas(df, preserve_index=False)
            if writer is None:
                options = parquet_write_options(table.schema)
                writer = pq.ParquetWriter(path, table.schema, **options)
            writer.write_table(table)
    finally:
        if writer is not None:
            writer.close()


def double_frame(columns: Mapping[str, np.ndarray]) -> pd.DataFrame:
    """The frame a table the pipeline writes from ``columns`` (name -> column array, in
    order) reads back as: every column double (the Parquet tables hold doubles of the
    single-precision arrays)."""
    return pd.DataFrame({k: np.asarray(v, dtype=float) for k, v in columns.items()})
