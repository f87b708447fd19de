"""Signal errors against truth read column by column (pipeline.validate_signals): the
same numbers, to the bit, as the whole-table computation they replace."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import pipeline.validate_signals as vs
from pipeline.data import Kinematics
from pipeline.formats.truth import read_trial_truth, write_trial_truth
from pipeline.validate import validate_kinematics

FS = 1000.0
T = (np.arange(4000) - 300) / FS
OMEGA = 2 * np.pi * np.array([1.0, 2.0, 3.0])


def _truth_df(t: np.ndarray = T) -> pd.DataFrame:
    on = (t >= 0).astype(float)
    cols: dict[str, np.ndarray] = {"t_s": t}
    for q, s in (("rel_disp_m", 0.01), ("rel_vel_m_s", 0.05), ("abs_acc_m_s2", -0.3)):
        for i, w in enumerate(OMEGA):
            cols[f"floor{i + 1}_{q}"] = on * s * (i + 1) * np.sin(w * t + i)
    cols["control_force_N"] = on * 500.0 * np.sin(OMEGA[0] * t)
    cols["base_acc_m_s2"] = on * 0.3 * np.cos(5.0 * t)
    cols["actuator_disp_m"] = on * 0.001 * np.sin(t)
    return pd.DataFrame(cols)


def _kin(t: np.ndarray, nan_at: int | None = None) -> Kinematics:
    rng = np.random.default_rng(3)
    df = _truth_df(t)

    def stack(q: str) -> np.ndarray:
        x = np.column_stack([df[f"floor{i + 1}_{q}"].to_numpy() for i in range(3)])
        return x * (1.0 + 0.01 * rng.standard_normal(x.shape))

    disp = stack("rel_disp_m")
    if nan_at is not None:
        disp[nan_at, 1] = np.nan
    vel = stack("rel_vel_m_s")
    return Kinematics(
        stem="01-x",
        t_s=t,
        rel_disp_m=disp,
        rel_vel_m_s=vel,
        abs_acc_m_s2=stack("abs_acc_m_s2"),
        control_force_N=df["control_force_N"].to_numpy() + 3.0,
        base_acc_m_s2=df["base_acc_m_s2"].to_numpy(),
        velocity_estimates_m_s={"kalman_smoothed": vel, "analog": 1.01 * vel},
        displacement_estimates_m={"kalman_smoothed": disp, "integrated": 0.99 * disp},
    )


def _error_stats_copies(estimate: np.ndarray, true: np.ndarray) -> dict[str, Any]:
    """The former computation, on copies of the compared samples."""
    e, t = np.asarray(estimate, float), np.asarray(true, float)
    ok = np.isfinite(e) & np.isfinite(t)
    n_missing = int(np.sum(np.isfinite(t) & ~np.isfinite(e)))
    if not ok.any():
        return {"n_samples": 0, "n_missing": n_missing}
    d = e[ok] - t[ok]
    true_rms = float(np.sqrt(np.mean(t[ok] ** 2)))
    true_peak = float(np.max(np.abs(t[ok])))
    est_peak = float(np.max(np.abs(e[ok])))
    rms_err = float(np.sqrt(np.mean(d**2)))
    return {
        "rms_err": rms_err,
        "peak_err": float(np.max(np.abs(d))),
        "bias": float(np.mean(d)),
        "true_rms": true_rms,
        "true_peak": true_peak,
        "est_peak": est_peak,
        "rms_err_pct": 100.0 * rms_err / true_rms if true_rms > 0 else math.nan,
        "peak_value_err_pct": 100.0 * (est_peak - true_peak) / true_peak
        if true_peak > 0
        else math.nan,
        "n_samples": int(ok.sum()),
        "n_missing": n_missing,
    }


def test_error_stats_same_bits_as_on_copies() -> None:
    rng = np.random.default_rng(1)
    true = rng.standard_normal((100_003, 2))[:, 1]  # a strided view, like a floor's column
    est = true + 1e-3 * rng.standard_normal(true.size)
    assert vs.error_stats(est, true) == _error_stats_copies(est, true)
    est[[5, 999]] = np.nan
    true = true.copy()
    true[7] = np.inf
    assert vs.error_stats(est, true) == _error_stats_copies(est, true)
    nan = np.full(3, np.nan)
    assert vs.error_stats(nan, np.ones(3)) == {"n_samples": 0, "n_missing": 3}


def test_parquet_table_reads_the_columns_as_the_dataframe(tmp_path: Path) -> None:
    df = _truth_df()
    path = tmp_path / "01-x.parquet"
    write_trial_truth(path, df)
    whole = read_trial_truth(path)
    table = vs.ParquetTruthTable(path, "t_s")
    assert table.columns == tuple(whole.columns)
    for c in whole.columns:
        got = table.column(c)
        assert got.dtype == np.float64
        assert np.array_equal(got, np.asarray(whole[c], dtype=float))
    # several row groups: one array, in order
    pq.write_table(pa.Table.from_pandas(whole, preserve_index=False), path, row_group_size=999)
    assert pq.ParquetFile(path).num_row_groups > 1
    assert np.array_equal(vs.ParquetTruthTable(path, "t_s").column("floor2_rel_vel_m_s"),
                          np.asarray(whole["floor2_rel_vel_m_s"], float))  # fmt: skip
    with pytest.raises(KeyError):
        table.column("nope")


def test_a_small_table_is_read_once_a_long_one_a_column_at_a_time(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A table within HELD_TABLE_BYTES: one read for all its columns, held read-only; a
    larger one: one read per column asked for, each a new writable array; both the
    DataFrame's values."""
    df = _truth_df()
    path = tmp_path / "01-x.parquet"
    write_trial_truth(path, df)
    whole = read_trial_truth(path)
    reads: list[object] = []
    read_row_group = pq.ParquetFile.read_row_group

    def counted(self: pq.ParquetFile, i: int, columns: list[str]) -> pa.Table:
        reads.append(tuple(columns))
        return read_row_group(self, i, columns=columns)

    monkeypatch.setattr(pq.ParquetFile, "read_row_group", counted)
    small = vs.ParquetTruthTable(path, "t_s")
    for _ in range(2):
        for c in whole.columns:
            got = small.column(c)
            assert np.array_equal(got, np.asarray(whole[c], dtype=float))
            assert not got.flags.writeable
    assert reads == [tuple(whole.columns)]
    reads.clear()
    monkeypatch.setattr(vs, "HELD_TABLE_BYTES", 8 * len(whole.columns) * len(whole) - 1)
    large = vs.ParquetTruthTable(path, "t_s")
    for c in ("t_s", "floor1_rel_disp_m", "t_s"):
        got = large.column(c)
        assert np.array_equal(got, np.asarray(whole[c], dtype=float))
        assert got.flags.writeable
    assert reads == [("t_s",), ("floor1_rel_disp_m",), ("t_s",)]


def test_parquet_table_errors_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "02-bad.parquet"
    bad.write_bytes(b"not parquet")
    with pytest.raises(ValueError, match=r"02-bad\.parquet: cannot read the truth table"):
        vs.ParquetTruthTable(bad, "t_s")
    pd.DataFrame({"x": [1.0]}).to_parquet(tmp_path / "03-a.parquet")
    with pytest.raises(ValueError, match=r"03-a\.parquet: truth table has no t_s"):
        vs.ParquetTruthTable(tmp_path / "03-a.parquet", "t_s")


def _dumps(v: dict[str, Any]) -> str:
    return json.dumps(v, sort_keys=False)


@pytest.mark.parametrize("case", ["exact", "gap", "shifted", "nan"])
def test_validate_kinematics_same_from_file_and_frame(
    tmp_path: Path, case: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(vs, "_BLOCK", 512)  # several blocks of the time matching
    t = T.copy()
    if case == "gap":  # estimate samples missing: the compared ones are not one run
        t = np.delete(t, np.arange(1500, 1600))
    elif case == "shifted":
        t = t + 0.3e-3
    df = _truth_df(T)
    path = tmp_path / "01-x.parquet"
    write_trial_truth(path, df)
    whole = read_trial_truth(path)
    kin = _kin(t, nan_at=2000 if case == "nan" else None)
    a = validate_kinematics(kin, whole)
    b = validate_kinematics(kin, vs.ParquetTruthTable(path, "t_s"))
    assert _dumps(a) == _dumps(b)
    assert a["time_match"] == ("interpolated" if case == "shifted" else "exact")


def test_nearest_matches_the_whole_array_computation(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(vs, "_BLOCK", 100)
    t_true = np.arange(1000) / FS
    for te in (t_true[50:900], np.delete(t_true, [10, 500]), t_true[::2] + 1e-4):
        j = np.clip(np.searchsorted(t_true, te), 1, t_true.size - 1)
        j = np.where(np.abs(t_true[j - 1] - te) <= np.abs(t_true[j] - te), j - 1, j)
        got, max_dt = vs._nearest(t_true, te)
        assert np.array_equal(np.arange(t_true.size)[got], j)
        assert max_dt == float(np.abs(t_true[j] - te).max())
    got, _ = vs._nearest(t_true, t_true[50:900])
    assert got == slice(50, 900)
