"""The readers, on files written by each format's own library: the arrays come back
bit for bit, with the time base the file states; a missing or unusable array is a
SourceError naming the file and the array."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
import scipy.io
from nptdms import ChannelObject, TdmsWriter
from scipy.io.matlab import matfile_version

from pipeline.importers.channel_map import CsvOptions
from pipeline.importers.errors import SourceError
from pipeline.importers.readers import read_arrays
from tests.builders.daq_files import write_mat73

RNG = np.random.default_rng(7)
A = RNG.standard_normal(50) * 3.7  # floats with full mantissas
B = RNG.standard_normal(20) * 1e-5


def test_csv_columns_are_exact_and_padding_is_nan(tmp_path: Path) -> None:
    p = tmp_path / "x.csv"
    pd.DataFrame({"t (s)": pd.Series(np.arange(50) / 1e3), "a [V]": pd.Series(A),
                  "b [V]": pd.Series(B)}).to_csv(p, index=False)  # fmt: skip
    got = read_arrays(p, ["a [V]", "b [V]", "t (s)"])
    assert np.array_equal(got["a [V]"].values, A)  # round-trip exact
    assert np.array_equal(got["b [V]"].values[:20], B)
    assert np.isnan(got["b [V]"].values[20:]).all() and got["b [V]"].values.size == 50
    assert got["a [V]"].waveform is None


def test_tsv_and_a_header_below_a_preamble(tmp_path: Path) -> None:
    p = tmp_path / "x.tsv"
    body = pd.DataFrame({"a": A[:5], "b": B[:5]}).to_csv(sep="\t", index=False)
    p.write_text("DAQ export v2\nsampled 1 kHz\n" + body, encoding="utf-8")
    got = read_arrays(p, ["b"], CsvOptions(header_row=2))
    assert np.array_equal(got["b"].values, B[:5])


def test_csv_errors_name_the_column_and_line(tmp_path: Path) -> None:
    p = tmp_path / "x.csv"
    p.write_text("time,Floor 1 acc\n0.0,1.5\n0.001,oops\n", encoding="utf-8")
    expected = r"x.csv: no column 'Floor 1 ac' \(did you mean 'Floor 1 acc'\?\); the file has: "
    with pytest.raises(SourceError, match=expected + r"'time', 'Floor 1 acc'") as exc:
        read_arrays(p, ["Floor 1 ac"])
    assert exc.value.array == "Floor 1 ac"
    with pytest.raises(SourceError, match=r"column 'Floor 1 acc' line 3: 'oops' is not a number"):
        read_arrays(p, ["Floor 1 acc"])
    assert read_arrays(p, ["time", "nope"], optional={"nope"}).keys() == {"time"}
    with pytest.raises(SourceError, match=r"unknown file type '.xls'"):
        (tmp_path / "x.xls").write_text("", encoding="utf-8")
        read_arrays(tmp_path / "x.xls", ["a"])
    with pytest.raises(SourceError, match=r"no such file"):
        read_arrays(tmp_path / "none.csv", ["a"])


def test_tdms_channels_and_their_waveform_time_base(tmp_path: Path) -> None:
    p = tmp_path / "x.tdms"
    with TdmsWriter(p) as w:
        w.write_segment([
            ChannelObject("DAQ", "a", A, properties={"wf_start_offset": -0.5,
                                                     "wf_increment": 0.001}),
            ChannelObject("DAQ", "b", B),
        ])  # fmt: skip
    got = read_arrays(p, ["DAQ/a", "DAQ/b"])
    assert np.array_equal(got["DAQ/a"].values, A) and got["DAQ/a"].waveform == (-0.5, 0.001)
    assert np.array_equal(got["DAQ/b"].values, B) and got["DAQ/b"].waveform is None
    with pytest.raises(SourceError, match=r"no group 'Daq' \(did you mean 'DAQ'\?\)"):
        read_arrays(p, ["Daq/a"])
    with pytest.raises(SourceError, match=r"no channel in group 'DAQ': 'c'; the file has: 'a', "):
        read_arrays(p, ["DAQ/c"])
    with pytest.raises(SourceError, match=r"a TDMS source is 'group/channel'"):
        read_arrays(p, ["a"])
    assert read_arrays(p, ["DAQ/a", "DAQ/c"], optional={"DAQ/c"}).keys() == {"DAQ/a"}


def test_mat_v5_variables_struct_paths_and_matrices(tmp_path: Path) -> None:
    p = tmp_path / "x.mat"
    m = np.column_stack([A, 2 * A, 3 * A])  # 50 samples x 3 channels
    scipy.io.savemat(p, {"daq": {"a": A, "sub": {"m": m}}, "b": B})
    assert matfile_version(str(p))[0] == 1
    got = read_arrays(p, ["daq.a", "daq.sub.m", "b"])
    assert np.array_equal(got["daq.a"].values.ravel(), A)
    assert np.array_equal(got["daq.sub.m"].values, m)  # samples down the rows
    assert np.array_equal(got["b"].values.ravel(), B)
    with pytest.raises(SourceError, match=r"no field of 'daq': 'x'; the file has: 'a', 'sub'"):
        read_arrays(p, ["daq.x"])
    with pytest.raises(SourceError, match=r"no variable 'dac' \(did you mean 'daq'\?\)"):
        read_arrays(p, ["dac.a"])
    with pytest.raises(SourceError, match=r"'daq' is a struct, not a numeric array"):
        read_arrays(p, ["daq"])
    with pytest.raises(SourceError, match=r"'b' is not a struct \(in 'b.x'\)"):
        read_arrays(p, ["b.x"])


def test_mat_v73_is_read_in_matlabs_orientation(tmp_path: Path) -> None:
    p = tmp_path / "x.mat"
    m = np.column_stack([A, 2 * A, 3 * A])
    write_mat73(p, {"daq": {"data": m, "t": np.arange(50) / 1e3}, "b": B})
    assert matfile_version(str(p)) == (2, 0)  # MATLAB's v7.3 header, as scipy reads it
    with pytest.raises(NotImplementedError):  # ... and scipy's loadmat refuses it
        scipy.io.loadmat(p)
    with h5py.File(p, "r") as f:  # column-major: MATLAB's 50 x 3 is a 3 x 50 dataset
        assert f["daq/data"].shape == (3, 50) and f["daq/t"].shape == (1, 50)
        assert f["daq"].attrs["MATLAB_class"] == b"struct"
    got = read_arrays(p, ["daq.data", "daq.t", "b"])
    assert np.array_equal(got["daq.data"].values, m)
    assert np.array_equal(got["daq.t"].values.ravel(), np.arange(50) / 1e3)
    assert np.array_equal(got["b"].values.ravel(), B)
    with pytest.raises(SourceError, match=r"no field of 'daq': 'x'; the file has: 'data', 't'"):
        read_arrays(p, ["daq.x"])
    with h5py.File(p, "r+") as f:
        f["daq/t"].attrs["MATLAB_class"] = np.bytes_("cell")
    with pytest.raises(SourceError, match=r"'daq.t' is a MATLAB cell, not a numeric array"):
        read_arrays(p, ["daq.t"])
    plain = tmp_path / "plain.mat"  # an HDF5 file without the MAT header
    with h5py.File(plain, "w") as f:
        f["v"] = B.reshape(1, -1)
    assert np.array_equal(read_arrays(plain, ["v"])["v"].values.ravel(), B)
