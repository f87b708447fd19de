"""End to end (issue 23): a day's DAQ files -> ``shaketable import --init`` -> the TODOs
filled in as the lab engineer would (the rig and controller records, the trials'
start and stop, excitation), calibrations in a sheet -> ``import --check`` -> ``import``
-> ``shaketable run``: Table 1 and loop health as the original day's.

The committed day is written out three ways, each by its format's own writer: TDMS a
file a device as DAQmx writes them (npTDMS; each device's ``wf_start_time``, the
controller 0.25-0.5 ms before the DAQ), CSV as a commercial DAQ exports it (pandas;
``;``, decimal commas, a units row) and MATLAB v7.3 (h5py, a struct a device). CSV
writes the whole day (16 trials), TDMS and MAT its six-trial subset (:data:`DAYS`; the
session's ``subset_day``: both identification runs, El Centro uncontrolled, with LQR,
with the modified law and a repeat of the LQR run, so that its Table 1 has a repeat
group too), each compared with that day as the session processed it. Measured on the
committed day (10 trials): the filled maps are 74 (TDMS), 77 (CSV) and 73 (MAT) lines;
on the subset 59, 62 and 58 (so CSV's, over the bound of 36 + 4 a trial, writes the
whole day); every ``table1.csv`` number equals the original's, and every trial's
loop-health command-to-force lag too (the bound is 0.1 ms).
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.importers.records import parse_iso_ns
from tests.builders.daq_files import (
    RawRecording,
    export_csv_daq,
    export_devices_tdms,
    export_mat73_daq,
    iso_ns,
    read_raw_recording,
)
from tests.builders.outputs import numbers_only_config

WRITERS: dict[str, Callable[[RawRecording, Path], Any]] = {
    "tdms": export_devices_tdms,
    "csv": lambda rec, folder: export_csv_daq(rec, folder / f"{rec.path.stem}.csv"),
    "mat73": lambda rec, folder: export_mat73_daq(rec, folder / f"{rec.path.stem}.mat"),
}
#: The day each format writes (the raw day's fixture, its processed fixture): the whole
#: committed day once, the six-trial subset otherwise (about 40 % of its processing).
DAYS: dict[str, tuple[str, str]] = {
    "tdms": ("subset_day", "processed_subset_day"),
    "csv": ("committed_day", "processed_day"),
    "mat73": ("subset_day", "processed_subset_day"),
}
CAL_KEYS = ("unit", "sensitivity", "offset_v", "range_v", "adc_bits", "lowpass_hz",
            "lowpass_order", "direction", "chain_lowpass_hz", "chain_lowpass_order",
            "differentiator_hz")  # fmt: skip


def write_calibration_sheet(rec: RawRecording, path: Path) -> Path:
    """The calibration sheet of the recording's DAQ channels (channel, unit, ...)."""
    rows = [
        {"channel": t.name, **{k: t.metadata.get(k, "") for k in CAL_KEYS}}
        for t in rec.topics.values()
        if t.daq
    ]
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def _value(text: str) -> str:
    """A record string as TOML: numbers and JSON arrays as they are, else a string."""
    try:
        json.loads(text)
        return text
    except ValueError:
        return json.dumps(text)


def _fill(pattern: str, values: dict[str, str], line: str) -> str:
    return re.sub(pattern, lambda m: f"{m.group(1)} = {_value(values[m.group(1)])}", line)


def fill_todos(draft: str, recs: list[RawRecording], sheet: str) -> str:
    """The draft with every TODO replaced as the engineer would, from the recordings'
    own records, line by line, keeping the draft's layout: the start and stop events
    in seconds after the trial's drafted ``started_at`` (the files' time zero), and the
    repeats (``repeat_of``, ``repeat_index``: no file says which runs repeat one test)
    added to their trials' records."""
    rig = recs[0].records["rig"]
    ctrl = next(r.records["controller"] for r in recs if "controller" in r.records)
    out, section, trial, zero = [], "", -1, 0
    for line in draft.splitlines():
        if line.startswith("["):
            section = line.split("]")[0] + "]"
            trial += section == "[[trials]"
        rec = recs[max(trial, 0)]
        key = r'(\w+) = "TODO[^"]*"'
        if line.startswith("trial = "):
            md = {**rec.records["trial"], "started_at": iso_ns(rec.start_ns)}
            line = _fill(key, md, line)
            zero = parse_iso_ns(re.findall(r'started_at = "([^"]*)"', line)[0])
            if "repeat_of" in md:  # which runs repeat one test: the lab's log says so
                extra = {k: md[k] for k in ("repeat_of", "repeat_index")}
                line = (
                    line[: line.rindex("}")].rstrip()
                    + ", "
                    + ", ".join(f"{k} = {json.dumps(v)}" for k, v in extra.items())
                    + " }"
                )
        elif line.startswith("events"):
            times = [(t - zero) / 1e9 for t, ev, _ in rec.events if ev in ("start", "stop")]
            parts = re.split(r'"TODO[^"]*"', line)
            line = parts[0] + "".join(repr(t) + p for t, p in zip(times, parts[1:], strict=True))
        elif line.startswith("controller = "):
            line = _fill(key, rec.records["controller"], line)
        else:
            values = {**{"[rig]": rig, "[controller]": ctrl}.get(section, {}),
                      "calibration": sheet, "source_units": "volts"}  # fmt: skip
            line = _fill("^" + key, values, line)
        out.append(line)
    return "\n".join(out) + "\n"


@pytest.mark.slow
@pytest.mark.parametrize("fmt", list(WRITERS))
def test_a_drafted_map_reproduces_the_days_table1_and_loop_health(
    fmt: str, request: pytest.FixtureRequest, tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    raw_day: Path = request.getfixturevalue(DAYS[fmt][0])
    processed_day = request.getfixturevalue(DAYS[fmt][1])
    recs = [read_raw_recording(p) for p in sorted(raw_day.glob("*.mcap"))]
    assert any("repeat_of" in r.records["trial"] for r in recs)  # Table 1 repeat groups
    daq = tmp_path / "daq"
    daq.mkdir()
    for rec in recs:
        WRITERS[fmt](rec, daq)
    map_path = tmp_path / "map.toml"
    assert main(["import", "--init", str(daq), "--out", str(map_path)]) == 0
    draft = map_path.read_text(encoding="utf-8")
    assert main(["import", "--check", str(map_path)]) == 2  # the TODOs listed
    assert "TODO rig.floor_masses_kg: TODO" in capsys.readouterr().out
    write_calibration_sheet(recs[0], tmp_path / "calibration.csv")
    filled = fill_todos(draft, recs, "calibration.csv")
    map_path.write_text(filled, encoding="utf-8")
    n_lines = len(filled.splitlines())
    # short: the day's channels, rig and controller once, then about four lines a trial
    # (the committed day: 73 lines for 10 trials, 96 for 16)
    assert n_lines <= 36 + 4 * len(recs), n_lines
    assert main(["import", "--check", str(map_path)]) == 0
    day = tmp_path / "raw" / raw_day.name
    assert main(["import", str(map_path), str(daq), "--out", str(day)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("ingest: no flags") == len(recs), printed
    from pipeline import process_day

    fast = numbers_only_config(tmp_path)
    result = process_day(day, tmp_path / "out", config=fast, use_cache=False)
    assert not result.failed, result.failed
    table = pd.read_csv(tmp_path / "out" / "table1.csv")
    reference = pd.read_csv(processed_day.out_dir / "table1.csv")
    # the numbers-only run draws no models: its interval columns are empty, every other
    # column (the identified model's central values and all that follows) must agree
    central = [c for c in reference.columns if not c.endswith(("_lo", "_hi"))]
    assert len(central) < len(reference.columns) and table[central[0]].notna().all()
    pd.testing.assert_frame_equal(
        table[central], reference[central], check_exact=False, rtol=0, atol=1e-9
    )
    lag = {t["stem"]: t["loop_health"] for t in result.summary["trials"] if t.get("loop_health")}
    ref = {t["stem"]: t["loop_health"] for t in processed_day.summary["trials"]
           if t.get("loop_health")}  # fmt: skip
    assert lag.keys() == ref.keys() and len(ref) == sum("controller" in r.records for r in recs)
    for stem, health in ref.items():
        assert abs(lag[stem]["force_lag_s"] - health["force_lag_s"]) <= 1e-4, stem
    assert np.isfinite([h["force_lag_s"] for h in lag.values()]).all()
