"""The channel map: a valid map resolves to exactly the records and channel metadata
the raw file will hold; every invalid one is a ConfigError naming the map file, the
table (channel or trial) and the key."""

from __future__ import annotations

import copy
import datetime as dt
import re
from pathlib import Path
from typing import Any

import pytest
import tomli_w

from pipeline.config import ConfigError
from pipeline.importers.channel_map import load_channel_map, parse_iso_ns, record_strings

ROOT = Path(__file__).resolve().parents[3]


def _daq(source: str, quantity: str, location: str, unit: str, sens: float) -> dict[str, Any]:
    return {
        "source": source,
        "quantity": quantity,
        "location": location,
        "frame": "absolute",
        "unit": unit,
        "sensitivity": sens,
        "offset_v": 0.01,
    }


def base_map() -> dict[str, Any]:
    """A valid map: one story, one uncontrolled trial and one LQR trial."""
    return {
        "rig": {
            "n_stories": 1,
            "floor_masses_kg": [2942.0],
            "n_tendons": 2,
            "tendon_angle_deg": 36.0,
            "tendon_stiffness_kN_per_m": 438.0,
            "control_floor": 1,
        },
        "controller": {"sample_rate_hz": 500.0, "delay_samples": 1},
        "channel_defaults": {
            "time": "t",
            "range_v": 10.0,
            "lowpass_hz": 100.0,
            "lowpass_order": 4,
            "adc_bits": 16,
        },
        "channels": {
            "base_disp": _daq("bd", "displacement", "base", "cm", 1.5),
            "base_acc": _daq("ba", "acceleration", "base", "g", 0.25),
            "floor1_disp": _daq("d1", "displacement", "floor1", "cm", 1.5),
            "floor1_acc": _daq("a1", "acceleration", "floor1", "g", 0.25),
            "tendon1_force": {**_daq("f1", "force", "tendon1", "kN", 1.0), "direction": 1},
        },
        "topics": {
            "/controller/force_cmd": {"source": "u", "unit": "kN", "time": "t", "optional": True}
        },
        "trials": [
            {
                "source": "01-wn.csv",
                "start_s": 1.0,
                "stop_s": 9.0,
                "clock_zero": "2027-01-15T09:00:00.123456789Z",
                "trial": {
                    "trial_id": "d/01",
                    "sequence": 1,
                    "name": "wn",
                    "started_at": "2027-01-15T09:00:01Z",
                    "kind": "identification",
                    "excitation": "white noise",
                    "excitation_scale": 1.0,
                    "control_law": "none",
                },
            },
            {
                "source": "lqr.csv",
                "start_s": 1.0,
                "trial": {
                    "trial_id": "d/02",
                    "sequence": 2,
                    "name": "lqr",
                    "started_at": "2027-01-15T09:10:00.5Z",
                    "kind": "earthquake",
                    "excitation": "El Centro",
                    "excitation_scale": 0.25,
                    "control_law": "lqr",
                },
                "controller": {"u_max_kN": 4.0, "gain_K": [1.0, 2.0]},
                "channels": {"floor1_acc": {"sensitivity": 0.2502}},
            },
        ],
    }


def write(tmp_path: Path, data: dict[str, Any]) -> Path:
    p = tmp_path / "map.toml"
    p.write_text(tomli_w.dumps(data), encoding="utf-8")
    return p


def error(tmp_path: Path, data: dict[str, Any]) -> str:
    p = write(tmp_path, data)
    with pytest.raises(ConfigError) as exc:
        load_channel_map(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: "), msg  # every error names the map file first
    return msg


def test_a_valid_map_resolves_to_the_raw_files_records_and_metadata(tmp_path: Path) -> None:
    m = load_channel_map(write(tmp_path, base_map()))
    t1, t2 = m.trials
    assert (t1.out, t2.out) == ("01-wn.mcap", "02-lqr.mcap")  # sequence prefix when none
    assert t1.records["trial"]["format_version"] == "1"
    assert t1.records["trial"]["excitation_scale"] == "1.0"
    assert t1.records["rig"]["floor_masses_kg"] == "[2942.0]"
    assert "controller" not in t1.records
    assert t2.records["controller"] == {
        "law": "lqr", "sample_rate_hz": "500.0", "delay_samples": "1", "u_max_kN": "4.0",
        "gain_K": "[1.0, 2.0]",
    }  # fmt: skip
    acc = {c.name: c for c in t1.channels}["floor1_acc"]
    assert dict(acc.metadata) == {
        "quantity": "acceleration", "location": "floor1", "frame": "absolute", "unit": "g",
        "sensitivity": "0.25", "offset_v": "0.01", "range_v": "10.0", "lowpass_hz": "100.0",
        "lowpass_order": "4", "adc_bits": "16",
    }  # fmt: skip
    assert (acc.source, acc.time.time, acc.source_units, acc.adc_bits) == ("a1", "t", "volts", 16)
    assert {c.name: c for c in t2.channels}["floor1_acc"].metadata["sensitivity"] == "0.2502"
    assert {c.name: c for c in t1.channels}["tendon1_force"].metadata["direction"] == "+1"
    assert t1.clock_zero_ns == parse_iso_ns("2027-01-15T09:00:00Z") + 123_456_789
    assert t2.clock_zero_ns == parse_iso_ns("2027-01-15T09:10:00Z") + 500_000_000  # started_at
    assert t1.events == ((1.0, "start", ""), (9.0, "stop", ""))
    force = {c.name: c for c in t2.channels}["force_cmd"]
    assert (force.topic, force.daq, force.source_units, force.optional) == (
        "/controller/force_cmd", False, "engineering", True,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda m: m["channels"]["floor1_acc"].update(sensitivty=1.0),
         r"\[channels.floor1_acc\]: unknown key 'sensitivty' \(did you mean 'sensitivity'\?\)"),
        (lambda m: m["channels"]["floor1_acc"].update(sensitivity="abc"),
         r"\[channels.floor1_acc\] sensitivity: expected a number, got 'abc'"),
        (lambda m: m["channels"]["floor1_acc"].update(range_v=-1.0),
         r"\[channels.floor1_acc\]: /daq/floor1_acc: channel metadata key 'range_v' = '-1.0' "
         r"must be > 0"),
        (lambda m: m["channels"]["floor1_acc"].update(offset_v=12.0),
         r"\[channels.floor1_acc\]: .*'offset_v' = '12.0' lies beyond the range"),
        (lambda m: m["channels"]["floor1_acc"].update(adc_bits=40),
         r"\[channels.floor1_acc\]: .*'adc_bits' = '40' is not an integer in 2..32"),
        (lambda m: m["channels"]["floor1_acc"].update(quantity="accel"),
         r"\[channels.floor1_acc\] quantity: 'accel' is not one of"),
        (lambda m: m["channels"]["floor1_acc"].update(location="roof"),
         r"\[channels.floor1_acc\] location: 'roof' is not base, actuator"),
        (lambda m: m["channels"]["floor1_acc"].update(unit="furlong"),
         r"\[channels.floor1_acc\] unit: 'furlong' is not one of"),
        (lambda m: m["channels"]["floor1_acc"].update(rate_hz=1000.0),
         r"\[channels.floor1_acc\]: give rate_hz or time, not both"),
        (lambda m: m["channels"]["floor1_acc"].pop("source"),
         r"\[channels.floor1_acc\]: missing key 'source'"),
        (lambda m: m["channels"]["tendon1_force"].update(direction=2),
         r"\[channels.tendon1_force\]: .*'direction' = '2' is not \+1 or -1"),
        (lambda m: m["channels"]["floor1_acc"].update(extra={"unit": "g"}),
         r"\[channels.floor1_acc\] extra.unit: is a key of its own"),
        (lambda m: m["channels"].pop("floor1_acc"),
         r"\[channels.floor1_acc\]: required for a 1-story rig"),
        (lambda m: m["channels"]["floor1_acc"].update(optional=True),
         r"\[channels.floor1_acc\]: required for a 1-story rig .*and may not be optional"),
        (lambda m: m.update(channel_default={}),
         r"unknown key 'channel_default' \(did you mean 'channel_defaults'\?\)"),
        (lambda m: m["topics"]["/controller/force_cmd"].update(sensitivity=1.0),
         r"\[topics.\"/controller/force_cmd\"\]: key 'sensitivity' does not apply"),
        (lambda m: m["topics"].update({"/daq/x": {"source": "x", "unit": "g"}}),
         r"\[topics.\"/daq/x\"\]: not one of"),
        (lambda m: m["trials"][0]["trial"].update(kind="quake"),
         r"\[\[trials\]\] 1 \(01-wn.csv\) \[trials.trial\] .*key 'kind': 'quake' is not one of"),
        (lambda m: m["trials"][0]["trial"].pop("trial_id"),
         r"\[\[trials\]\] 1 \(01-wn.csv\) \[trials.trial\] .*has no key 'trial_id'"),
        (lambda m: m["trials"][0]["trial"].update(format_version="2"),
         r"\[trials.trial\] .*format_version '2' is not supported"),
        (lambda m: m["trials"][1]["controller"].pop("gain_K"),
         r"\[\[trials\]\] 2 \(lqr.csv\) \[trials.controller\] .*no key 'gain_K'"),
        (lambda m: m["trials"][1]["controller"].update(gain_K=[1.0]),
         r"\[trials.controller\] .*key 'gain_K': 1 entries, expected 2 n_stories = 2"),
        (lambda m: m["rig"].update(floor_masses_kg=[1.0, 2.0]),
         r"\[trials.rig\] \(with \[rig\]\): .*'floor_masses_kg': need 1 positive masses"),
        (lambda m: m["trials"][0].update(controller={"u_max_kN": 1.0}),
         r"\[\[trials\]\] 1 .*\[trials.controller\]: the trial's control_law is none"),
        (lambda m: m["trials"][0].pop("start_s"), r"\[\[trials\]\] 1 .*missing key 'start_s'"),
        (lambda m: m["trials"][0].update(stop_s=0.5), r"stop_s: 0.5 is not after start_s 1.0"),
        (lambda m: m["trials"][0].update(out="../escape.mcap"),
         r"\[\[trials\]\] 1 .* out: '../escape.mcap' is not a raw file name"),
        (lambda m: m["trials"][0].update(source="daq/01.csv"),
         r"source: 'daq/01.csv' must be a file name, not a path"),
        (lambda m: m["trials"][0].update(clock_zero="yesterday"),
         r"clock_zero: 'yesterday' is not an ISO 8601 time"),
        (lambda m: m["trials"][1]["trial"].update(trial_id="d/01"),
         r"\[\[trials\]\] 2 .*trial_id: 'd/01' is also \[\[trials\]\] 1"),
        (lambda m: m["channels"]["floor1_acc"].update(file="ctrl"),
         r"\[channels.floor1_acc\] file: 'ctrl' is not one of"),
        (lambda m: m["trials"][1]["channels"].update(floor9_acc={}),
         r"\[trials.channels.floor9_acc\]: no \[channels.floor9_acc\] to override"),
        (lambda m: m["trials"][1]["channels"]["floor1_acc"].update(sensitivity=0.0),
         r"\[channels.floor1_acc\]: .*'sensitivity' = '0.0' is zero"),
        (lambda m: m.update(block_s=0.0), r"block_s must lie within"),
        (lambda m: m.update(encoding="xml"), r"encoding: expected one of 'protobuf', 'json'"),
    ],
)  # fmt: skip
def test_errors_name_the_file_the_table_and_the_key(tmp_path: Path, edit, expected) -> None:
    data = copy.deepcopy(base_map())
    edit(data)
    msg = error(tmp_path, data)
    assert re.search(expected, msg), msg


def test_a_file_that_is_not_toml_is_named(tmp_path: Path) -> None:
    p = tmp_path / "map.toml"
    p.write_text("[channels\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"map.toml: not valid TOML"):
        load_channel_map(p)
    with pytest.raises(ConfigError, match=r"channel map not found"):
        load_channel_map(tmp_path / "none.toml")


def test_iso_times_to_ns() -> None:
    assert parse_iso_ns("1970-01-01T00:00:01.000000001Z") == 1_000_000_001
    assert parse_iso_ns("1970-01-01T01:00:00+01:00") == 0
    assert parse_iso_ns("2026-12-12T10:00:00.123456789Z") == 1_797_069_600_123_456_789
    assert parse_iso_ns("2026-12-12T10:00:00.5Z") == 1_797_069_600_500_000_000
    with pytest.raises(ValueError, match="ISO 8601"):
        parse_iso_ns("2026-12-12T10:00:00")  # no zone: ambiguous


def test_records_are_strings_as_the_raw_format_wants() -> None:
    when = dt.datetime(2027, 1, 15, 9, 0, 1, tzinfo=dt.UTC)
    assert record_strings(
        {"a": 1, "b": 0.25, "c": [1.0, 2.5], "d": [[1, 0], [0, 1]], "e": True, "f": "x", "g": when}
    ) == {
        "a": "1", "b": "0.25", "c": "[1.0, 2.5]", "d": "[[1, 0], [0, 1]]", "e": "true",
        "f": "x", "g": "2027-01-15T09:00:01Z",
    }  # fmt: skip


def test_the_worked_example_loads_and_is_the_one_in_the_docs() -> None:
    example = ROOT / "configs" / "import-example.toml"
    m = load_channel_map(example)
    assert [t.out for t in m.trials] == [
        "01-white-noise-id.mcap", "02-actuator-id.mcap", "03-el-centro-none.mcap",
        "04-el-centro-lqr.mcap", "05-el-centro-mbb3.mcap",
    ]  # fmt: skip
    mbb = m.trials[4]
    assert mbb.records["controller"]["order"] == "3"
    assert {c.name: c for c in mbb.channels}["floor2_acc"].metadata["sensitivity"] == "0.2502"
    assert {c.name for c in m.trials[0].channels} >= {"base_disp", "floor3_acc"}
    assert all(not c.name.startswith(("force", "switch")) for c in m.trials[0].channels)
    docs = (ROOT / "docs" / "import.md").read_text(encoding="utf-8")
    block = re.search(r"```toml\n# Channel map for `shaketable import`.*?```", docs, re.S)
    assert block, "docs/import.md has no copy of configs/import-example.toml"
    assert block.group(0)[len("```toml\n") : -3] == example.read_text(encoding="utf-8")
