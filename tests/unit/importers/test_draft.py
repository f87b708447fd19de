"""The map's shorthands and ``import --init``/``--check`` (issue 23): raw names guessed
from DAQ labels, what a raw name says, calibration sheets (per trial, by date, an
earlier raw day's), ``{trial}`` templates with a file a trial may lack, the CSV
options sniffed from the text, and a drafted map whose TODOs ``--check`` lists."""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.config import ConfigError
from pipeline.importers import SourceError, import_trial, load_channel_map, select_trials
from pipeline.importers.calibration import calibration_for, read_calibration_sheet
from pipeline.importers.draft import sniff_csv
from pipeline.importers.names import guess_channel, guess_time_unit, guess_topic, name_metadata
from pipeline.ingest import read_trial
from tests.builders.daq_files import (
    DAQ_LABELS,
    channel_map,
    csv_day,
    export_csv_daq,
    export_devices_tdms,
    export_trial,
    read_raw_recording,
    write_channel_map,
)
from tests.builders.raw_files import write_raw_trial


@pytest.fixture(scope="module")
def raw_day(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    d = tmp_path_factory.mktemp("raw")
    write_raw_trial(d / "01-none.mcap", control_law="none", seed=1)
    write_raw_trial(d / "02-mbb.mcap", trial_id="2026-12-12/02", sequence=2, seed=2)
    return sorted(d.glob("*.mcap"))


@pytest.mark.parametrize(
    ("label", "name"),
    [("ACC 3F", "floor3_acc"), ("LVDT base", "base_disp"), ("Load cell T2", "tendon2_force"),
     ("Load cell #1 [V]", "tendon1_force"), ("Actuator command", "actuator_cmd"),
     ("LVDT actuator", "actuator_disp"), ("VEL 1F (V)", "floor1_vel"), ("ACC_base", "base_acc"),
     ("Beschleunigung 3.OG", "floor3_acc"), ("floor2_disp [V]", "floor2_disp"),
     ("Accel floor 12", "floor12_acc"), ("u_cmd", None), ("Time (s)", None), ("ACC", None)],
)  # fmt: skip
def test_raw_names_are_guessed_from_daq_labels(label: str, name: str | None) -> None:
    assert guess_channel(label) == name


def test_topics_time_units_and_what_a_name_says() -> None:
    assert [guess_topic(x) for x in ("u_cmd (kN)", "v", "Switching function", "drive [g]")] == [
        "/controller/force_cmd", "/controller/switching", "/controller/switching",
        "/table/drive",
    ]  # fmt: skip
    assert [guess_time_unit(x) for x in ("Time (ms)", "t [us]", "time_ns", "Zeit", "ACC")] == [
        "ms", "us", "ns", "s", None,
    ]  # fmt: skip
    assert name_metadata("floor3_acc") == {
        "quantity": "acceleration", "location": "floor3", "frame": "absolute",
    }  # fmt: skip
    assert name_metadata("actuator_disp")["frame"] == "relative"
    assert name_metadata("floor2_vel")["frame"] == "relative"
    assert name_metadata("tendon1_force") == {
        "quantity": "force", "location": "tendon1", "frame": "absolute",
    }  # fmt: skip


def test_a_calibration_sheet_by_trial_and_date(tmp_path: Path) -> None:
    sheet = tmp_path / "cal.csv"
    sheet.write_text(
        "channel;trial;date;sensitivity;offset_v;range_v;adc_bits\n"
        "floor1_acc;;;0,25;0.015;10;16\n"
        "floor1_acc;;2026-12-10;0.2502;;;\n"
        "floor1_acc;;2026-12-20;0.2504;;;\n"
        "floor1_acc;3;;;0.0171;;\n",
        encoding="utf-8",
    )
    rows = read_calibration_sheet(sheet)
    assert calibration_for(rows, "floor1_acc", ("1", "01"), "2026-12-01") == {
        "sensitivity": 0.25, "offset_v": 0.015, "range_v": 10.0, "adc_bits": 16,
    }  # fmt: skip
    assert calibration_for(rows, "floor1_acc", ("2", "02"), "2026-12-12")["sensitivity"] == 0.2502
    third = calibration_for(rows, "floor1_acc", ("3", "03"), "2026-12-21")
    assert (third["sensitivity"], third["offset_v"]) == (0.2504, 0.0171)
    for text, expected in (
        ("channel,sensitivty\nfloor1_acc,1\n", r"cal.csv line 1: unknown column 'sensitivty'"),
        ("channel,adc_bits\nfloor1_acc,16.5\n", r"cal.csv line 2 adc_bits: '16.5' is not an int"),
    ):
        sheet.write_text(text, encoding="utf-8")
        with pytest.raises(ConfigError, match=expected):
            read_calibration_sheet(sheet)


def _strip_calibration(m: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Take every channel's calibration (and what its name says) out of the map."""
    cal = {}
    for name, table in m["channels"].items():
        cal[name] = {k: table.pop(k) for k in list(table)
                     if k in ("sensitivity", "offset_v", "range_v", "adc_bits", "lowpass_hz",
                              "lowpass_order", "unit", "direction")}  # fmt: skip
        for k in ("quantity", "location", "frame"):
            table.pop(k)
    return cal


def _import_one(m: dict[str, Any], folder: Path, out: str) -> bytes:
    return _import_path(m, folder, out).read_bytes()


def test_calibrations_from_a_sheet_or_an_earlier_raw_day(
    raw_day: list[Path], tmp_path: Path
) -> None:
    # the same raw file as from the map that states every calibration itself
    rec = read_raw_recording(raw_day[0])
    src = export_trial(rec, tmp_path / "01-none.csv", "csv", "volts")
    m = channel_map([rec], "csv", "volts", [src.name])
    expected = _import_one(m, tmp_path, "out0")
    cal = _strip_calibration(m)
    pd.DataFrame([{"channel": n, **c} for n, c in cal.items()]).to_csv(tmp_path / "cal.csv",
                                                                       index=False)  # fmt: skip
    m["calibration"] = "cal.csv"
    assert _import_one(m, tmp_path, "out1") == expected
    del m["calibration"]
    m["calibration_from"] = str(raw_day[0].parent)  # an earlier raw day's
    assert _import_one(m, tmp_path, "out2") == expected
    m["calibration_from"] = str(tmp_path / "nowhere")
    with pytest.raises(ConfigError, match=r"calibration_from: .*nowhere is not a raw day folder"):
        load_channel_map(write_channel_map(tmp_path / "map.toml", m))


def test_templates_name_each_trials_files_and_a_file_may_be_absent(
    raw_day: list[Path], tmp_path: Path
) -> None:
    recs = [read_raw_recording(p) for p in raw_day]
    for rec in recs:  # 01-none has no controller: no controller file
        export_devices_tdms(rec, tmp_path)
    m = channel_map(recs, "tdms", "volts", ["x.tdms", "y.tdms"])
    for name, table in m["channels"].items():
        table["source"] = f"DAQ/{DAQ_LABELS[name]}"
    m["topics"] = {
        "/table/drive": {"file": "table", "source": "Table/drive", "unit": "g"},
        "/controller/force_cmd": {"file": "controller", "source": "Controller/u_cmd",
                                  "unit": "kN", "optional": True},
        "/controller/switching": {"file": "controller", "source": "Controller/v",
                                  "unit": "m", "optional": True},
    }  # fmt: skip
    m["source"] = "{trial}-daq.tdms"
    m["sources"] = {
        "controller": "{trial}-controller.tdms", "table": "{sequence}-{name}-table.tdms",
    }  # fmt: skip
    for t, rec in zip(m["trials"], recs, strict=True):
        del t["source"], t["out"]
        t["trial"]["name"] = rec.path.stem[3:]  # none, mbb
    cmap = load_channel_map(write_channel_map(tmp_path / "map.toml", m))
    assert [t.files for t in cmap.trials] == [
        {"": "01-none-daq.tdms", "controller": "01-none-controller.tdms",
         "table": "01-none-table.tdms"},
        {"": "02-mbb-daq.tdms", "controller": "02-mbb-controller.tdms",
         "table": "02-mbb-table.tdms"},
    ]  # fmt: skip
    written = [import_trial(cmap, t, f, tmp_path / "out").path for t, f in select_trials(cmap, [])]
    assert [p.name for p in written] == ["01-none.mcap", "02-mbb.mcap"]
    for orig, new in zip(raw_day, written, strict=True):
        a, b = read_trial(orig), read_trial(new)
        assert b.flags == () and list(a.channels) == list(b.channels)
        assert np.array_equal(a.daq["floor1_acc"], b.daq["floor1_acc"])
    m["source"] = "{trail}-daq.tdms"
    with pytest.raises(ConfigError, match=r"source: '\{trail\}-daq.tdms': bad placeholder 'trail'"):
        load_channel_map(write_channel_map(tmp_path / "map.toml", m))


def test_csv_options_are_sniffed_from_the_text(raw_day: list[Path], tmp_path: Path) -> None:
    rec = read_raw_recording(raw_day[1])
    p = export_csv_daq(rec, tmp_path / "02-mbb.csv")
    assert sniff_csv(p) == {"delimiter": ";", "units_row": 1, "decimal": ","}
    q = tmp_path / "plain.csv"
    q.write_text("DAQ export\nt,a,b\n0.0,1.5,2\n0.001,1.25,3\n", encoding="utf-8")
    assert sniff_csv(q) == {"delimiter": ",", "header_row": 1}


def test_init_drafts_a_map_and_check_lists_its_todos(
    raw_day: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    daq = tmp_path / "daq"
    daq.mkdir()
    for p in raw_day:
        export_devices_tdms(read_raw_recording(p), daq)
    out = tmp_path / "map.toml"
    assert main(["import", "--init", str(daq), "--out", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert 'source = "{trial}-daq.tdms"' in text
    assert 'floor3_acc = { source = "DAQ/ACC 3F" }  # ACC 3F, V' in text
    assert '"/controller/force_cmd" = { file = "controller", source = "Controller/u_cmd", ' \
           'unit = "kN", optional = true }' in text  # fmt: skip
    assert 'name = "mbb", started_at = "2026-12-12T' in text
    assert main(["import", "--init", str(daq), "--out", str(out)]) == 2  # exists: no --force
    capsys.readouterr()
    assert main(["import", "--check", str(out)]) == 2
    listed = capsys.readouterr().out.splitlines()
    assert f"{out}: TODO rig.floor_masses_kg: TODO" in listed
    assert f"{out}: TODO trials 2.controller.switching_row: TODO" in listed
    assert listed[-1] == f"{len(listed) - 1} TODO left in {out}"
    with pytest.raises(
        ConfigError, match=r"TODO left, first calibration: TODO: the calibration sheet"
    ):
        load_channel_map(out)
    shutil.rmtree(daq)


def test_offsets_from_the_quiet_window(raw_day: list[Path], tmp_path: Path) -> None:
    rec = read_raw_recording(raw_day[0])
    src = export_trial(rec, tmp_path / "01-none.csv", "csv", "volts")
    m = channel_map([rec], "csv", "volts", [src.name])
    for name in ("floor1_acc", "base_disp"):
        del m["channels"][name]["offset_v"]
        m["channels"][name]["zero"] = "quiet"
    new = read_raw_recording(Path(_import_path(m, tmp_path)))
    for name in ("floor1_acc", "base_disp"):
        t = rec.topics[f"/daq/{name}"]
        expected = float(np.mean(t.values[t.t_ns < rec.start_ns]))  # 500 quiet samples
        assert float(new.topics[f"/daq/{name}"].metadata["offset_v"]) == expected
        assert np.array_equal(new.topics[f"/daq/{name}"].values, t.values)  # volts as read
    assert new.topics["/daq/floor2_acc"].metadata == rec.topics["/daq/floor2_acc"].metadata
    del m["channels"]["tendon1_force"]["offset_v"]
    m["channels"]["tendon1_force"]["zero"] = "quiet"
    expected = (
        r"\[channels.tendon1_force\] zero: \"quiet\" does not apply to a load cell: at rest "
        r"it reads the tendon's pretension"
    )
    with pytest.raises(ConfigError, match=expected):
        load_channel_map(write_channel_map(tmp_path / "map.toml", m))


def _import_path(m: dict[str, Any], folder: Path, out: str = "out") -> Path:
    """Import the one trial of map ``m`` (written to ``folder``) into ``folder/out``."""
    cmap = load_channel_map(write_channel_map(folder / "map.toml", m))
    ((spec, files),) = select_trials(cmap, [])
    return import_trial(cmap, spec, files, folder / out).path


def test_one_recording_cut_into_trials_by_a_marker_or_a_window(
    raw_day: list[Path], tmp_path: Path
) -> None:
    def trigger(df: pd.DataFrame) -> pd.DataFrame:  # a trigger line high twice
        t = df["t_daq [s]"].to_numpy()
        df["Trigger"] = np.where(((t >= 0.2) & (t < 1.0)) | ((t >= 1.5) & (t < 2.5)), 5.0, 0.0)
        return df

    def three_trials(m: dict[str, Any]) -> None:
        base = {k: v for k, v in m["trials"][0].items() if k not in ("out", "events")}
        m["trials"] = [
            {**base, **cut, "trial": {**base["trial"], "trial_id": f"2026-12-12/{seq:02d}",
                                      "sequence": seq, "name": f"part{seq}"}}
            for seq, cut in ((1, {"marker": {"source": "Trigger", "before_s": 0.1,
                                             "after_s": 0.05}}),
                             (2, {"marker": {"source": "Trigger", "pulse": 2}}),
                             (3, {"crop_s": [0.0, 1.0], "start_s": 0.1, "stop_s": 0.9}))
        ]  # fmt: skip

    map_path, src = csv_day(raw_day[0], tmp_path, trigger, three_trials, name="cont.csv")
    rec, df = read_raw_recording(raw_day[0]), pd.read_csv(src)
    t = df["t_daq [s]"].to_numpy()
    m = tomllib.loads(map_path.read_text(encoding="utf-8"))
    cmap = load_channel_map(write_channel_map(tmp_path / "map.toml", m))
    written = [import_trial(cmap, s, f, tmp_path / "out").path for s, f in select_trials(cmap, [])]
    assert [p.name for p in written] == ["01-part1.mcap", "02-part2.mcap", "03-part3.mcap"]
    orig = rec.topics["/daq/floor2_acc"]
    rel = (orig.t_ns - rec.start_ns) / 1e9  # the DAQ's grid: t = k ms - 0.123457 ms
    high = df["Trigger"].to_numpy() > 0
    pulses = [t[high & (t < 1.2)], t[high & (t > 1.2)]]  # the samples of each pulse
    expected = [
        ((pulses[0][0] - 0.1, pulses[0][-1] + 0.05), (pulses[0][0], pulses[0][-1])),
        ((pulses[1][0], pulses[1][-1]), (pulses[1][0], pulses[1][-1])),
        ((0.0, 1.0), (0.1, 0.9)),
    ]
    for path, ((lo, hi), (start, stop)) in zip(written, expected, strict=True):
        new = read_raw_recording(path)
        keep = (rel >= lo - 1e-9) & (rel <= hi + 1e-9)
        got = new.topics["/daq/floor2_acc"]
        assert np.array_equal(got.values, orig.values[keep]), path.name
        assert got.t0_ns == orig.t_ns[keep][0]  # on the recording's own grid
        events = {ev: (t_ns - rec.start_ns) / 1e9 for t_ns, ev, _ in new.events}
        assert events == pytest.approx({"start": start, "stop": stop}, abs=1e-9), path.name
    m["trials"][1]["marker"]["pulse"] = 3
    cmap = load_channel_map(write_channel_map(tmp_path / "map.toml", m))
    spec, files = select_trials(cmap, [])[1]
    with pytest.raises(SourceError, match=r"cont.csv: marker 'Trigger': the marker has 2 "
                       r"pulse\(s\) above 2.5, no pulse 3"):  # fmt: skip
        import_trial(cmap, spec, files, tmp_path / "out2")
