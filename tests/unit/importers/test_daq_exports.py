"""Files as real DAQ software writes them (issue 23): TDMS a file a device with each
device's ``wf_start_time``, time columns in milliseconds, CSV with comment lines, a
``#`` in a name, decimal commas, another encoding and a units row, a cut-off TDMS
file, HDF5 without MATLAB's header, Parquet; and the map's mistakes refused when it is
loaded (an unknown suffix, a mistyped channel table), in the lab's words."""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.config import ConfigError
from pipeline.importers import SourceError, import_trial, load_channel_map, select_trials
from pipeline.importers.csv_text import CsvOptions
from pipeline.importers.readers import read_arrays
from pipeline.ingest import read_trial
from tests.builders.daq_files import (
    DAQ_LABELS,
    DEVICE_LABELS,
    channel_map,
    export_devices_tdms,
    export_mdf4,
    export_trial,
    read_raw_recording,
    write_channel_map,
)
from tests.builders.raw_files import write_raw_trial

ROOT = Path(__file__).resolve().parents[3]
RNG = np.random.default_rng(23)
A = RNG.standard_normal(40) * 3.7  # full mantissas


@pytest.fixture(scope="module")
def syn_trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A synthetic uncontrolled trial: DAQ channels at 1 kHz (lowpass 50 Hz), a table
    drive at 200 Hz on a clock of its own."""
    p = tmp_path_factory.mktemp("raw") / "01-none.mcap"
    write_raw_trial(p, control_law="none", seed=1)
    return p


def _import(map_path: Path, out: Path) -> list[Path]:
    cmap = load_channel_map(map_path)
    return [import_trial(cmap, t, f, out).path for t, f in select_trials(cmap, [])]


def devices_map(rec: Any, files: list[Path]) -> dict[str, Any]:
    """The map of :func:`export_devices_tdms`'s files: the DAQ file the trial's source,
    the controller's and the table's by alias; no time keys (the waveforms')."""
    m = channel_map([rec], "tdms", "volts", [files[0].name])
    for name, table in m["channels"].items():
        table["source"] = f"DAQ/{DAQ_LABELS[name]}"
    for topic, table in m.get("topics", {}).items():
        device = next(d for d, (_, labels) in DEVICE_LABELS.items() if topic in labels)
        table["source"] = f"{DEVICE_LABELS[device][0]}/{DEVICE_LABELS[device][1][topic]}"
        table["file"] = device
    m["trials"][0]["sources"] = {f.stem.rsplit("-", 1)[1]: f.name for f in files[1:]}
    return m


# ------------------------------------------------------------------ TDMS clocks


def test_tdms_devices_start_times_are_honoured(committed_day: Path, tmp_path: Path) -> None:
    # DAQmx: a file a device, wf_start_offset = 0 and each device's wf_start_time; the
    # controller started 0.25 ms before the DAQ. The import is the lab's file, byte
    # for byte: every topic at its own device's instants.
    lab = committed_day / "05-el-centro-mbb3.mcap"
    rec = read_raw_recording(lab)
    files = export_devices_tdms(rec, tmp_path)
    assert [f.name for f in files] == [
        "05-el-centro-mbb3-daq.tdms", "05-el-centro-mbb3-controller.tdms",
        "05-el-centro-mbb3-table.tdms",
    ]  # fmt: skip
    cmap = load_channel_map(write_channel_map(tmp_path / "map.toml", devices_map(rec, files)))
    ((spec, found),) = select_trials(cmap, [])
    res = import_trial(cmap, spec, found, tmp_path / "out")
    assert res.path.read_bytes() == lab.read_bytes()
    daq_s = (rec.topics["/daq/base_acc"].t0_ns - rec.start_ns) / 1e9
    ctrl_s = (rec.topics["/controller/force_cmd"].t0_ns - rec.start_ns) / 1e9
    assert res.file_starts_s["05-el-centro-mbb3-daq.tdms"] == pytest.approx(daq_s, abs=1e-12)
    assert res.file_starts_s["05-el-centro-mbb3-controller.tdms"] == pytest.approx(
        ctrl_s, abs=1e-12
    )
    assert round((ctrl_s - daq_s) * 1e3, 6) == -0.25


def test_a_cut_off_tdms_file_is_refused_once_in_the_labs_words(
    syn_trial: Path, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    rec = read_raw_recording(syn_trial)
    (daq, _table) = export_devices_tdms(rec, tmp_path)
    data = daq.read_bytes()
    daq.write_bytes(data[: len(data) * 2 // 3])  # the DAQ stopped mid-write
    with pytest.raises(SourceError, match=r"01-none-daq.tdms: the file is cut off: its last "
                       r"segment holds less data than its header states \(npTDMS: "):  # fmt: skip
        read_arrays(daq, ["DAQ/ACC 3F"])
    assert capfd.readouterr().err == ""  # npTDMS's own console output is not printed


# ------------------------------------------------------------------ time units


def _ms_csv(rec: Any, path: Path, name: str) -> None:
    export_trial(rec, path, "csv", "volts")
    df = pd.read_csv(path)
    for col in [c for c in df.columns if c.startswith("t_")]:
        df[col.replace("[s]", "[ms]") if name == "named" else col] = df.pop(col) * 1e3
    df.to_csv(path, index=False)


def test_a_millisecond_time_column_is_read_right_or_refused(
    syn_trial: Path, tmp_path: Path
) -> None:
    rec = read_raw_recording(syn_trial)
    src = tmp_path / "01-none.csv"
    _ms_csv(rec, src, "named")
    m = channel_map([rec], "csv", "volts", [src.name])
    for table in [*m["channels"].values(), *m["topics"].values()]:
        table["time"] = table["time"].replace("[s]", "[ms]")
    map_path = write_channel_map(tmp_path / "map.toml", m)
    expected = (
        r"\[channels.base_disp\] time: 't_daq \[ms\]' is named in ms, but times are read as "
        r"seconds: give time_unit = \"ms\""
    )
    with pytest.raises(ConfigError, match=expected):
        load_channel_map(map_path)
    for table in [*m["channels"].values(), *m["topics"].values()]:
        table["time_unit"] = "ms"
    (new,) = _import(write_channel_map(tmp_path / "map.toml", m), tmp_path / "out")
    a, b = read_trial(syn_trial), read_trial(new)
    assert b.flags == () and np.array_equal(a.t_s, b.t_s)
    assert np.array_equal(a.daq["floor2_acc"], b.daq["floor2_acc"])
    # a column that does not say its unit, in ms, read as seconds: 1 Hz, refused
    _ms_csv(rec, src, "unnamed")
    m = channel_map([rec], "csv", "volts", [src.name])
    with pytest.raises(SourceError, match=r"channel base_disp \(\[channels.base_disp\] "
                       r"time_unit\): sampled at 1 Hz \(time 't_daq \[s\]' read in seconds\), "
                       r"below twice its anti-alias corner lowpass_hz = 50"):  # fmt: skip
        _import(write_channel_map(tmp_path / "map.toml", m), tmp_path / "out2")


def test_a_recording_much_longer_than_its_trial_is_refused(syn_trial: Path, tmp_path: Path) -> None:
    rec = read_raw_recording(syn_trial)
    src = export_trial(rec, tmp_path / "01-none.csv", "csv", "volts")
    m = channel_map([rec], "csv", "volts", [src.name])
    # start and stop typed 200 s early: the samples lie 200 s after the stop event
    m["trials"][0]["events"] = [{"t_s": -200.0, "event": "start"}, {"t_s": -199.0, "event": "stop"}]
    with pytest.raises(SourceError, match=r"far beyond the trial's 1 s to its stop event"):
        _import(write_channel_map(tmp_path / "map.toml", m), tmp_path / "out")


# ------------------------------------------------------------------ CSV as DAQs write it


def test_header_row_counts_comment_lines_and_names_are_read_whole(tmp_path: Path) -> None:
    p = tmp_path / "x.csv"
    body = pd.DataFrame({"Time (s)": np.arange(A.size) / 1e3, "Load cell #1 [V]": A}).to_csv(
        index=False
    )
    lines = body.splitlines()
    text = "# DAQ export\n# 1 kHz\nRun 4\n" + lines[0] + "\n# paused\n" + "\n".join(lines[1:])
    p.write_text(text + "\n", encoding="utf-8")
    got = read_arrays(p, ["Load cell #1 [V]", "Time (s)"], CsvOptions(header_row=3, comment="#"))
    assert np.array_equal(got["Load cell #1 [V]"].values, A)  # exactly, the comment skipped
    assert np.array_equal(got["Time (s)"].values, np.arange(A.size) / 1e3)


def test_decimal_commas_an_encoding_a_units_row_and_per_file_options(tmp_path: Path) -> None:
    p = tmp_path / "run-04.csv"
    rows = [f"{i / 1000!r};{float(v)!r}".replace(".", ",") for i, v in enumerate(A)]
    text = "Zeit;Beschleunigung 3.OG\ns;µV\n--- Start ---\n" + "\n".join(rows) + "\n"
    p.write_bytes(text.encode("cp1252"))
    opts = CsvOptions(files={"run-*.csv": {"delimiter": ";", "decimal": ",", "encoding": "cp1252",
                                           "units_row": 1, "skip_rows": 1}})  # fmt: skip
    got = read_arrays(p, ["Beschleunigung 3.OG", "Zeit"], opts)
    assert np.array_equal(got["Beschleunigung 3.OG"].values, A)
    assert np.array_equal(got["Zeit"].values, np.arange(A.size) / 1000)
    with pytest.raises(SourceError, match=r"run-04.csv: is not utf-8 text \(byte \d+: .*\); "
                       r"give \[csv\] encoding"):  # fmt: skip
        read_arrays(p, ["Zeit"])
    ascii_p = tmp_path / "other.csv"
    ascii_p.write_text(text.replace("µ", "u"), encoding="utf-8")
    with pytest.raises(SourceError, match=r"no column 'Zeit'"):  # not run-*: the defaults
        read_arrays(ascii_p, ["Zeit"], opts)
    with pytest.raises(SourceError, match=r"column 'Zeit' line 4: '0,0' is not a number \(a "
                       r"decimal comma\? give \[csv\] decimal = \",\"\)"):  # fmt: skip
        read_arrays(ascii_p, ["Zeit"], CsvOptions(delimiter=";", units_row=1, skip_rows=1))


# ------------------------------------------------------------------ HDF5 and Parquet


def test_row_major_hdf5_files_are_read_as_stored(tmp_path: Path) -> None:
    data = np.column_stack([np.arange(25) / 1e3, A[:25], -A[:25]])  # samples x channels
    for name in ("daq.mat", "daq.h5"):  # .mat without MATLAB's header: plain HDF5
        with h5py.File(tmp_path / name, "w") as f:
            f.create_dataset("daq/data", data=data)
            f["daq/data"].attrs["names"] = ["t", "acc", "neg"]
            f.create_dataset("daq/t", data=data[:, 0])
        got = read_arrays(tmp_path / name, ["daq/data", "daq/t"])
        assert np.array_equal(got["daq/data"].values, data)  # not transposed
        assert np.array_equal(got["daq/t"].values, data[:, 0])
        with pytest.raises(SourceError, match=r"no dataset 'daq/dat' \(did you mean 'daq/data'"):
            read_arrays(tmp_path / name, ["daq/dat"])


def test_parquet_columns_and_timestamps(tmp_path: Path) -> None:
    p = tmp_path / "x.parquet"
    t = np.datetime64("2026-12-12T10:00:00.000000001", "ns") + np.arange(A.size) * 1_000_000
    pd.DataFrame({"time": t, "ACC 1F": A}).to_parquet(p)
    got = read_arrays(p, ["ACC 1F", "time"])
    assert np.array_equal(got["ACC 1F"].values, A)
    assert np.array_equal(got["time"].values, t)  # to the ns


# ------------------------------------------------------------------ the map's mistakes


def _csv_map(syn_trial: Path, tmp_path: Path) -> dict[str, Any]:
    rec = read_raw_recording(syn_trial)
    src = export_trial(rec, tmp_path / "01-none.csv", "csv", "volts")
    return channel_map([rec], "csv", "volts", [src.name])


def test_an_unknown_suffix_and_a_mistyped_channel_are_refused_at_load(
    syn_trial: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    m = _csv_map(syn_trial, tmp_path)
    m["trials"][0]["source"] = "01-none.xlsx"
    map_path = write_channel_map(tmp_path / "map.toml", m)
    with caplog.at_level(logging.ERROR):
        assert main(["import", str(map_path), "--out", str(tmp_path / "out")]) == 2
    assert (
        f"{map_path}: [[trials]] 1 (01-none.xlsx) source: '01-none.xlsx': no reader for "
        "'.xlsx' files (readers: .csv, .tsv" in caplog.text
    )
    m = _csv_map(syn_trial, tmp_path)
    m["channels"]["flor1_acc"] = m["channels"].pop("floor1_acc")
    expected = (
        r"\[channels.flor1_acc\]: 'flor1_acc' is not a channel name of the raw format "
        r"\(did you mean \[channels.floor1_acc\]\?\)"
    )
    with pytest.raises(ConfigError, match=expected):
        load_channel_map(write_channel_map(tmp_path / "map.toml", m))


def test_messages_have_no_python_class_names(
    syn_trial: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    map_path = write_channel_map(tmp_path / "map.toml", _csv_map(syn_trial, tmp_path))
    with caplog.at_level(logging.ERROR):
        assert main(["import", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")]) == 2
        assert main(["import", str(map_path), str(tmp_path / "x.csv"), "--out", "o"]) == 2
    assert caplog.messages == [
        f"channel map not found: {tmp_path / 'none.toml'}",
        f"{tmp_path / 'x.csv'}: no such file or folder",
    ]


def test_the_import_command_does_not_import_the_ingest_before_the_map_is_read() -> None:
    # the ingest imports scipy.signal (seconds): a bad map is reported without it
    code = (
        "import sys; from pipeline.importers import load_channel_map\n"
        "try: load_channel_map('none.toml')\nexcept ValueError: pass\n"
        "heavy = ('scipy.signal', 'pipeline.ingest', 'pandas')\n"
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.stdout.strip() == "[]", out.stderr


def test_an_mdf4_file_imports_to_the_labs_file(committed_day: Path, tmp_path: Path) -> None:
    # asammdf's writer: a channel group a device, timestamps from the header's start
    lab = committed_day / "05-el-centro-mbb3.mcap"
    rec = read_raw_recording(lab)
    src = export_mdf4(rec, tmp_path / "05-el-centro-mbb3.mf4")
    m = channel_map([rec], "tdms", "volts", [src.name])
    for name, table in m["channels"].items():
        table["source"] = DAQ_LABELS[name]
    for topic, table in m["topics"].items():
        table["source"] = next(lab for _, labels in DEVICE_LABELS.values()
                               for t, lab in labels.items() if t == topic)  # fmt: skip
    cmap = load_channel_map(write_channel_map(tmp_path / "map.toml", m))
    ((spec, found),) = select_trials(cmap, [])
    assert import_trial(cmap, spec, found, tmp_path / "out").path.read_bytes() == lab.read_bytes()
    draft = tmp_path / "draft.toml"
    assert main(["import", "--init", str(src), "--out", str(draft)]) == 0
    text = draft.read_text(encoding="utf-8")
    assert 'floor3_acc = { source = "ACC 3F" }  # ACC 3F, V' in text
    assert '"/controller/force_cmd" = { source = "u_cmd", unit = "kN" }' in text
