"""The converter: a synthetic raw trial, written out by each format's own library and
imported back with its channel map, is the same trial to the ingest (every sample, its
instant, the records and events, no flags); values in engineering units come back on
the ADC's codes; the faults a DAQ file can carry are either errors naming the file,
the channel and the map key, or the ingest's flags on the imported file."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from pipeline.data import FlagKind, QualityFlag
from pipeline.formats.raw import adc_code_limits_v, adc_lsb_v
from pipeline.importers import SourceError, import_trial, load_channel_map, select_trials
from pipeline.importers.channel_map import ChannelSpec, TimeBase
from pipeline.importers.convert import file_values, uniform_time_base
from pipeline.ingest import read_trial
from tests.builders.daq_files import (
    channel_map,
    csv_day,
    export_day,
    export_trial,
    read_raw_recording,
    tdms_timestamps,
    write_channel_map,
)
from tests.builders.raw_files import write_raw_trial

ROOT = Path(__file__).resolve().parents[3]

#: A map without its ``topics`` table imports the DAQ channels only: the trial has no
#: table drive, which the ingest says (pipeline.ingest.record_checks).
NO_DRIVE = (
    QualityFlag(
        FlagKind.MISSING_TOPIC,
        "/table/drive",
        detail="not in the file: the record's end is not checked against the drive",
    ),
)


@pytest.fixture(scope="module")
def raw_day(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Two synthetic trials: an uncontrolled one and a modified bang-bang one (force
    command and switching topics, a DAQ channel at its own rate)."""
    d = tmp_path_factory.mktemp("raw")
    write_raw_trial(d / "01-none.mcap", control_law="none", seed=1)
    write_raw_trial(d / "02-mbb.mcap", trial_id="2026-12-12/02", sequence=2, seed=2,
                    block_size=250, daq_rate_overrides={"actuator_cmd": 500.0})  # fmt: skip
    return sorted(d.glob("*.mcap"))


def _import_all(map_path: Path, out: Path) -> list[Path]:
    cmap = load_channel_map(map_path)
    return [import_trial(cmap, t, f, out).path for t, f in select_trials(cmap, [])]


def assert_same_trial(a: Path, b: Path) -> None:
    ta, tb = read_trial(a), read_trial(b)
    assert tb.flags == ()
    assert (ta.meta, ta.rig, ta.status, ta.events) == (tb.meta, tb.rig, tb.status, tb.events)
    assert (ta.controller is None) == (tb.controller is None)
    if ta.controller is not None:
        for f in dataclasses.fields(ta.controller):
            va, vb = getattr(ta.controller, f.name), getattr(tb.controller, f.name)
            assert np.array_equal(va, vb) if isinstance(va, np.ndarray) else va == vb, f.name
    assert ta.start_time_ns == tb.start_time_ns
    assert list(ta.channels) == list(tb.channels)
    for topic, ca in ta.channels.items():
        cb = tb.channels[topic]
        assert ca.info == cb.info, topic
        assert np.array_equal(ca.t_s, cb.t_s), topic
        assert np.array_equal(ca.values_si, cb.values_si, equal_nan=True), topic
    assert np.array_equal(ta.t_s, tb.t_s)


@pytest.mark.parametrize("fmt", ["csv", "tsv", "tdms", "mat5", "mat73"])
@pytest.mark.parametrize("units", ["volts", "engineering"])
def test_round_trip_through_every_format(
    raw_day: list[Path], tmp_path: Path, fmt: str, units: str
) -> None:
    map_path, _ = export_day(raw_day, tmp_path / "src", fmt, units)
    written = _import_all(map_path, tmp_path / "out")
    assert [p.name for p in written] == [p.name for p in raw_day]
    for orig, new in zip(raw_day, written, strict=True):
        assert_same_trial(orig, new)


def test_volts_through_csv_give_the_lab_writers_bytes(tmp_path: Path) -> None:
    # a trial of the virtual lab: its map mirrors the file, the blocks are its 0.25 s
    # ones, the records, channels and events come in its order: not a byte differs
    lab_trial = ROOT / "raw" / "2026-12-12" / "03-el-centro-none.mcap"
    map_path, _ = export_day([lab_trial], tmp_path / "src", "csv", "volts")
    (new,) = _import_all(map_path, tmp_path / "out")
    assert new.read_bytes() == lab_trial.read_bytes()


def _spec(**kw: Any) -> ChannelSpec:
    base: dict[str, Any] = dict(
        name="floor1_acc", topic="/daq/floor1_acc", table="[channels.floor1_acc]", source="a",
        file="", column=None, source_units="engineering", source_scale=1.0,
        time=TimeBase(rate_hz=1000.0), optional=False, metadata={}, sensitivity=0.25,
        offset_v=0.5, range_v=10.0, adc_bits=16,
    )  # fmt: skip
    base.update(kw)
    return ChannelSpec(**base)


def test_engineering_values_go_back_onto_the_adcs_codes() -> None:
    lsb = adc_lsb_v(10.0, 16)
    lo, hi = adc_code_limits_v(10.0, 16)
    codes = np.array([-40000, -32768, -5, 0, 1, 12345, 32767, 40000])
    volts = np.clip(codes, -32768, 32767) * lsb
    eng = (codes * lsb - 0.5) * 0.25  # what a DAQ writes in g (beyond range at the ends)
    out, full = file_values(_spec(), eng)
    assert np.array_equal(out, volts)  # exactly the codes
    assert full == 4 and out[0] == lo and out[-1] == hi
    out, full = file_values(_spec(adc_bits=None), eng)  # no ADC stated: clipped at range_v
    assert np.allclose(out[1:-1], codes[1:-1] * lsb, rtol=0, atol=1e-12)
    assert (out[0], out[1], out[-1], full) == (-10.0, -10.0, 10.0, 3)  # code -32768 is -10 V
    v, full = file_values(_spec(source_units="volts", source_scale=1e-3), codes * 1.0)
    assert np.array_equal(v, codes * 1e-3) and full == 0  # volts (here mV) as they are


def test_uniform_time_base() -> None:
    t = 1_000 + 1_000_000 * np.arange(1000, dtype=np.int64)
    assert uniform_time_base(t) == (1000, 1_000_000, 0.0)
    jitter = t + np.random.default_rng(0).integers(-20_000, 20_000, t.size)  # +-2 % periods
    _, period, worst = uniform_time_base(jitter)
    assert abs(period - 1_000_000) <= 100 and worst < 0.05
    with pytest.raises(ValueError, match="do not increase at sample 5"):
        uniform_time_base(np.r_[t[:5], t[4], t[6:]])


def _csv_day(raw_day: list[Path], tmp: Path, edit_df=None, edit_map=None) -> tuple[Path, Path]:
    return csv_day(raw_day[0], tmp, edit_df, edit_map)


def test_a_nan_burst_in_the_file_becomes_the_ingests_flag(
    raw_day: list[Path], tmp_path: Path
) -> None:
    def burst(df: pd.DataFrame) -> pd.DataFrame:  # empty cells in the middle of a column
        df.loc[1500:1520, "floor2_acc [V]"] = np.nan
        return df

    map_path, _ = _csv_day(raw_day, tmp_path, edit_df=burst)
    (new,) = _import_all(map_path, tmp_path / "out")
    flags = read_trial(new).flags
    assert [f.kind for f in flags] == ["nonfinite"] and flags[0].topic == "/daq/floor2_acc"


def test_engineering_values_beyond_range_are_flagged_clipped(
    raw_day: list[Path], tmp_path: Path
) -> None:
    rec = read_raw_recording(raw_day[0])
    src = export_trial(rec, tmp_path / "01-none.csv", "csv", "engineering")
    df = pd.read_csv(src)
    df.loc[2000:2009, "floor3_disp [cm]"] = 50.0  # beyond +-10 V x 1 cm/V
    df.to_csv(src, index=False)
    map_path = write_channel_map(
        tmp_path / "map.toml", channel_map([rec], "csv", "engineering", [src.name])
    )
    cmap = load_channel_map(map_path)
    ((t, files),) = select_trials(cmap, [])
    res = import_trial(cmap, t, files, tmp_path / "out")
    assert res.full_scale == {"/daq/floor3_disp": 10}
    flags = read_trial(res.path).flags
    assert [(f.kind, f.topic) for f in flags] == [("clipped", "/daq/floor3_disp")]


def test_a_missing_column_names_the_file_the_channel_and_the_key(
    raw_day: list[Path], tmp_path: Path
) -> None:
    map_path, src = _csv_day(
        raw_day, tmp_path, edit_df=lambda df: df.drop(columns=["floor1_acc [V]"])
    )
    cmap = load_channel_map(map_path)
    ((t, files),) = select_trials(cmap, [])
    with pytest.raises(SourceError) as exc:
        import_trial(cmap, t, files, tmp_path / "out")
    msg = str(exc.value)
    assert msg.startswith(f"{src}: channel floor1_acc ([channels.floor1_acc] source): no column")
    assert "'floor1_acc [V]'" in msg
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_a_time_column_with_a_gap_is_refused(raw_day: list[Path], tmp_path: Path) -> None:
    map_path, _ = _csv_day(raw_day, tmp_path, edit_df=lambda df: df.drop(index=range(1000, 1010)))
    cmap = load_channel_map(map_path)
    ((t, files),) = select_trials(cmap, [])
    with pytest.raises(SourceError, match=r"channel base_disp \(\[channels.base_disp\] time\): "
                       r"time 't_daq \[s\]' is not uniformly sampled"):  # fmt: skip
        import_trial(cmap, t, files, tmp_path / "out")


def test_optional_channels_missing_from_a_file_are_left_out(
    raw_day: list[Path], tmp_path: Path
) -> None:
    def optional(m: dict[str, Any]) -> None:
        m["channels"]["floor2_vel"]["optional"] = True
        m["channels"]["floor9_vel"] = {**m["channels"]["floor2_vel"], "source": "nope",
                                       "location": "floor3"}  # fmt: skip

    map_path, _ = _csv_day(
        raw_day, tmp_path, edit_df=lambda df: df.drop(columns=["floor2_vel [V]"]),
        edit_map=optional,
    )  # fmt: skip
    cmap = load_channel_map(map_path)
    ((t, files),) = select_trials(cmap, [])
    res = import_trial(cmap, t, files, tmp_path / "out")
    assert res.skipped == ("floor2_vel", "floor9_vel")
    trial = read_trial(res.path)
    assert "/daq/floor2_vel" not in trial.channels and trial.flags == ()


def test_a_rate_instead_of_a_time_column(raw_day: list[Path], tmp_path: Path) -> None:
    rec = read_raw_recording(raw_day[0])
    t0_s = {n: (t.t0_ns - rec.start_ns) / 1e9 for n, t in rec.topics.items()}

    def by_rate(m: dict[str, Any]) -> None:
        for table in m["channels"].values():
            del table["time"]
            table["rate_hz"] = 1000.0
        m["trials"][0]["channels"] = {n: {"t0_s": t0_s["/daq/" + n]} for n in m["channels"]}
        del m["topics"]

    map_path, _ = _csv_day(
        raw_day, tmp_path, edit_map=by_rate,
        edit_df=lambda df: df.drop(columns=["t_daq [s]"]),
    )  # fmt: skip
    (new,) = _import_all(map_path, tmp_path / "out")
    a, b = read_trial(raw_day[0]), read_trial(new)
    assert b.flags == NO_DRIVE and np.array_equal(a.t_s, b.t_s)
    for name in a.daq:
        assert np.array_equal(a.daq[name], b.daq[name]), name


def test_trials_are_chosen_by_their_files(raw_day: list[Path], tmp_path: Path) -> None:
    map_path, files = export_day(raw_day, tmp_path / "src", "csv", "volts")
    cmap = load_channel_map(map_path)
    assert [t.out for t, _ in select_trials(cmap, [])] == ["01-none.mcap", "02-mbb.mcap"]
    assert [t.out for t, _ in select_trials(cmap, [files[1]])] == ["02-mbb.mcap"]
    assert [t.out for t, _ in select_trials(cmap, [tmp_path / "src"])] == [
        "01-none.mcap", "02-mbb.mcap",
    ]  # fmt: skip
    stray = tmp_path / "other.csv"
    stray.write_text("x\n1\n", encoding="utf-8")
    with pytest.raises(
        ValueError, match=r"no \[\[trials\]\] entry has the source file 'other.csv'"
    ):
        select_trials(cmap, [stray])
    files[0].unlink()
    with pytest.raises(FileNotFoundError, match=r"source file '01-none.csv' not in"):
        select_trials(cmap, [])


def test_an_existing_raw_file_is_not_replaced(raw_day: list[Path], tmp_path: Path) -> None:
    map_path, _ = export_day(raw_day[:1], tmp_path / "src", "tdms", "volts")
    cmap = load_channel_map(map_path)
    ((t, files),) = select_trials(cmap, [])
    out = tmp_path / "out"
    first = import_trial(cmap, t, files, out).path
    with pytest.raises(FileExistsError):
        import_trial(cmap, t, files, out)
    import_trial(cmap, t, files, out, overwrite=True)
    assert [p.name for p in out.iterdir()] == [first.name]  # no temporary file left


def test_a_tdms_time_channel_of_timestamps(raw_day: list[Path], tmp_path: Path) -> None:
    from nptdms import ChannelObject, TdmsWriter

    rec = read_raw_recording(raw_day[0])
    m = channel_map([rec], "tdms", "volts", ["01-none.tdms"])
    objects = []
    for topic in rec.topics.values():
        if topic.daq:
            objects.append(ChannelObject("DAQ", topic.name, topic.values))
    daq = next(t for t in rec.topics.values() if t.daq)
    objects.append(ChannelObject("DAQ", "Time", tdms_timestamps(daq.t_ns)))
    with TdmsWriter(tmp_path / "01-none.tdms") as w:
        w.write_segment(objects)
    for table in m["channels"].values():
        table["time"] = "DAQ/Time"
    del m["topics"]
    (new,) = _import_all(write_channel_map(tmp_path / "map.toml", m), tmp_path / "out")
    a, b = read_trial(raw_day[0]), read_trial(new)
    assert b.flags == NO_DRIVE
    assert np.array_equal(a.t_s, b.t_s)  # TDMS timestamps are the lab clock, to the ns
    assert np.array_equal(a.daq["floor1_acc"], b.daq["floor1_acc"])


def test_json_blocks_and_a_per_trial_topic_override(raw_day: list[Path], tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from nptdms import ChannelObject, TdmsFile, TdmsWriter

    recs = [read_raw_recording(p) for p in raw_day]
    files = [export_trial(r, tmp_path / f"{r.path.stem}.tdms", "tdms", "volts") for r in recs]
    m = channel_map(recs, "tdms", "volts", [f.name for f in files])
    m["encoding"] = "json"
    # the second trial's table drive was logged in mg: the map scales it back to g
    m["trials"][1]["topics"] = {"/table/drive": {"source_scale": 1e-3}}
    with TdmsFile.open(files[1]) as f:
        chans = [
            (g.name, c.name, c[:], dict(c.properties)) for g in f.groups() for c in g.channels()
        ]
    with TdmsWriter(files[1]) as w:
        w.write_segment([
            ChannelObject(g, c, v * (1e3 if (g, c) == ("Table", "drive") else 1.0), properties=p)
            for g, c, v, p in chans
        ])  # fmt: skip
    written = _import_all(write_channel_map(tmp_path / "map.toml", m), tmp_path / "out")
    for orig, new in zip(raw_day, written, strict=True):
        with open(new, "rb") as f:
            summary = make_reader(f).get_summary()
        assert summary is not None
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        a, b = read_trial(orig), read_trial(new)
        assert b.flags == ()
        drive_a, drive_b = (t.channels["/table/drive"].values_si for t in (a, b))
        assert np.allclose(drive_a, drive_b, rtol=1e-15, atol=0)
        assert np.array_equal(a.daq["floor3_acc"], b.daq["floor3_acc"])
