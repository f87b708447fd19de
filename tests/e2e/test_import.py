"""End to end: ``shaketable import``.

* The command on files a DAQ would write (a synthetic trial exported as CSV): exit
  code 0 and the ingest's verdict per file; an existing raw file is not replaced
  without ``--force`` (exit 2); a bad map is exit 2 naming the file, the table and the
  key, nothing written; a trial whose file lacks a channel is exit 1 naming the file,
  the channel and the key, while the other trials are written.
* Issue 13's round trip (slow): trials of the virtual lab's day (white noise, actuator
  test, El Centro uncontrolled and modified bang-bang) written out as CSV, TDMS, MAT
  v5 and MAT v7.3 by those formats' own libraries (pandas, npTDMS, scipy.io, h5py),
  in volts or in engineering units, imported with a channel map, and each day
  processed: ``table1.csv`` has the same rows and, in every number, the original's
  values to within the ADC's quantization (one code of the channel behind the
  column). The original is processed on a copy of the session's processed subset's
  stage cache (``processed_subset_day``, which holds these trials: their reconstruction
  and the model are served from it). From volts (CSV, MAT v5) the raw files are byte
  for byte the lab's (asserted: their days are processed on the original's stage cache,
  which serves exactly the stages of byte-identical files) and Table 1 is identical;
  from engineering units (TDMS, MAT v7.3; files without ``adc_bits``, so not
  re-quantized, asserted to differ from the lab's: processed from scratch) every number
  is within 1e-8 of the original's (one ADC code: 4.6e-4 cm, 7.6e-5 g).
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.data import UNIT_TO_SI
from pipeline.formats.raw import adc_lsb_v
from pipeline.importers import load_channel_map
from pipeline.ingest import read_trial
from tests.builders.daq_files import (
    channel_map,
    export_day,
    export_trial,
    read_raw_recording,
    write_channel_map,
    write_csv_for_map,
)
from tests.builders.outputs import numbers_only_config
from tests.builders.raw_files import write_raw_trial

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def daq_day(tmp_path: Path) -> tuple[Path, list[Path]]:
    raw = tmp_path / "raw"
    raw.mkdir()
    write_raw_trial(raw / "01-syn.mcap", control_law="none", seed=3)
    write_raw_trial(raw / "02-syn.mcap", trial_id="2026-12-12/02", sequence=2, seed=4)
    return export_day(sorted(raw.glob("*.mcap")), tmp_path / "daq", "csv", "volts")


def test_the_command_writes_raw_files_the_ingest_reads_clean(
    daq_day: tuple[Path, list[Path]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    map_path, files = daq_day
    out = tmp_path / "raw-out"
    assert main(["import", str(map_path), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("01-syn.mcap <- 01-syn.csv: ") and lines[0].endswith(
        "ingest: no flags"
    )
    assert lines[-1] == f"wrote 2 of 2 trials to {out}"
    assert sorted(p.name for p in out.iterdir()) == ["01-syn.mcap", "02-syn.mcap"]
    assert all(read_trial(p).flags == () for p in out.iterdir())
    before = (out / "02-syn.mcap").stat().st_mtime_ns
    assert main(["import", str(map_path), str(files[1]), "--out", str(out)]) == 2
    assert (out / "02-syn.mcap").stat().st_mtime_ns == before
    assert main(["import", str(map_path), str(files[1]), "--out", str(out), "--force"]) == 0
    assert "02-syn.mcap <- 02-syn.csv" in capsys.readouterr().out


def test_a_bad_map_writes_nothing_and_names_the_key(
    daq_day: tuple[Path, list[Path]], tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    map_path, _ = daq_day
    text = map_path.read_text(encoding="utf-8")
    map_path.write_text(text.replace('unit = "g"', 'unit = "gee"', 1), encoding="utf-8")
    out = tmp_path / "raw-out"
    with caplog.at_level(logging.ERROR):
        assert main(["import", str(map_path), "--out", str(out)]) == 2
    assert f"{map_path}: [channels.base_acc] unit: 'gee' is not one of" in caplog.text
    assert not out.exists()


def test_a_trial_whose_file_lacks_a_channel_fails_alone(
    daq_day: tuple[Path, list[Path]],
    tmp_path: Path,
    caplog: pytest.LogCaptureFixture,
    capsys: pytest.CaptureFixture[str],
) -> None:
    map_path, files = daq_day
    df = pd.read_csv(files[0])
    df.drop(columns=["floor2_disp [V]"]).to_csv(files[0], index=False)
    out = tmp_path / "raw-out"
    with caplog.at_level(logging.ERROR):
        assert main(["import", str(map_path), "--out", str(out)]) == 1
    assert (
        f"{files[0]}: channel floor2_disp ([channels.floor2_disp] source): no column "
        "'floor2_disp [V]'" in caplog.text
    )
    assert [p.name for p in out.iterdir()] == ["02-syn.mcap"]
    assert "failed: 01-syn.mcap" in capsys.readouterr().err


def test_the_worked_example_imports_the_lab_day(
    committed_day: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # configs/import-example.toml (docs/import.md) on CSV files holding the committed
    # day's earthquake trials 03-05 under the example's column names, chosen by file
    example = ROOT / "configs" / "import-example.toml"
    cmap = load_channel_map(example)
    daq = tmp_path / "daq"
    daq.mkdir()
    specs = cmap.trials[2:5]
    recs = [read_raw_recording(committed_day / spec.out) for spec in specs]
    files = [
        p for rec, spec in zip(recs, specs, strict=True) for p in write_csv_for_map(rec, spec, daq)
    ]
    assert len(files) == 8  # each trial has a table file, the controlled ones a controller file
    out = tmp_path / "raw" / "2027-01-15"
    assert main(["import", str(example), *map(str, files), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("ingest: no flags") == 3, printed
    assert "04-el-centro-lqr-table.csv: 17 topics (left out: switching)" in printed
    for spec, rec in zip(specs, recs, strict=True):
        new = read_raw_recording(out / spec.out)
        assert new.records["trial"]["trial_id"] == spec.trial_id
        vel = "/daq/floor1_vel"  # its analog chain, as the lab's file says
        assert new.topics[vel].metadata == rec.topics[vel].metadata
        assert new.topics[vel].metadata["differentiator_hz"] == "100.0"
        if "controller" in rec.records:
            assert new.records["controller"]["command_formulation"] == "paper"
        for topic, t in new.topics.items():  # the volts as the DAQ read them
            assert np.array_equal(t.values, rec.topics[topic].values), (spec.out, topic)
            assert t.t_ns[0] - new.start_ns == rec.topics[topic].t0_ns - rec.start_ns


# ------------------------------------------------------------------ the round trip

#: The trials of the virtual lab's day taken: the identification runs the day needs,
#: and an uncontrolled and a controlled earthquake trial (Table 1 with reductions, the
#: controller's force command and switching function).
ROUND_TRIP_TRIALS = (
    "01-white-noise-id",
    "02-actuator-id",
    "03-el-centro-none",
    "05-el-centro-mbb3",
)
#: Each format, with the units its file holds.
FORMATS = (("csv", "volts"), ("tdms", "engineering"), ("mat5", "volts"), ("mat73", "engineering"))


def _table1(raw_day: Path, out: Path, cache_from: Path | None = None) -> pd.DataFrame:
    """Table 1 of ``raw_day`` processed (numbers only) into the new folder ``out``: from
    scratch (an empty stage cache, which the run fills), or on a copy of the stage cache
    of ``cache_from`` (an output folder), which serves the stages of the trials whose
    files are byte for byte those it was made from (the cache is keyed by content)."""
    from pipeline import process_day

    assert not out.exists(), out
    config = numbers_only_config(out.parent)
    if cache_from is not None:
        shutil.copytree(cache_from / ".cache", out / ".cache")
    result = process_day(raw_day, out, config=config, use_cache=True)
    assert not result.failed, result.failed
    return pd.read_csv(out / "table1.csv")


def _quantum(raw_files: list[Path]) -> dict[str, float]:
    """One ADC code, in each Table 1 column's unit, of the coarsest channel behind it
    (16 bits when a file does not state its ADC)."""
    rec = read_raw_recording(raw_files[0])
    step: dict[str, float] = {}
    for t in rec.topics.values():
        if t.daq:
            md = t.metadata
            lsb = adc_lsb_v(float(md["range_v"]), int(md.get("adc_bits", "16")))
            step[t.name] = lsb * abs(float(md["sensitivity"]))
    disp = max(v for k, v in step.items() if k.endswith("_disp") and k != "actuator_disp")
    acc = max(v for k, v in step.items() if k.endswith("_acc"))
    force = max(v for k, v in step.items() if k.endswith("_force"))
    return {
        "peak_rel_disp_cm": 2 * disp,  # floor minus base: two codes
        "peak_abs_acc_g": acc,
        "peak_control_force_kN": 2 * force,  # two load cells
        "disp_reduction_pct": 0.01,
        "acc_reduction_pct": 0.01,
    }


@pytest.mark.slow
def test_round_trip_through_every_format_gives_the_same_table1(
    committed_day: Path, processed_subset_day: Any, tmp_path: Path
) -> None:
    raw = tmp_path / "raw" / committed_day.name
    raw.mkdir(parents=True)
    for stem in ROUND_TRIP_TRIALS:
        shutil.copy(committed_day / f"{stem}.mcap", raw)
    raw_files = sorted(raw.glob("*.mcap"))
    # the original's reconstruction and model from the session's processed subset (the
    # same files: ROUND_TRIP_TRIALS are among SUBSET_STEMS); its re-simulations, loop
    # health and tables are this numbers-only run's own
    assert set(ROUND_TRIP_TRIALS) < set(processed_subset_day.trials["stem"])
    reference = _table1(raw, tmp_path / "reports" / "original", processed_subset_day.out_dir)
    quantum = _quantum(raw_files)
    assert len(reference) == 12 and set(reference["law"]) == {"none", "modified_bang_bang"}
    for fmt, units in FORMATS:
        map_path, _ = export_day(raw_files, tmp_path / fmt, fmt, units)
        day = tmp_path / f"imported-{fmt}" / committed_day.name
        assert main(["import", str(map_path), "--out", str(day)]) == 0
        same_bytes = [(day / p.name).read_bytes() == p.read_bytes() for p in raw_files]
        assert all(same_bytes) if units == "volts" else not any(same_bytes), (fmt, same_bytes)
        # the volts files, the lab's byte for byte, reuse the original's stages
        cache_from = tmp_path / "reports" / "original" if units == "volts" else None
        table = _table1(day, tmp_path / "reports" / fmt, cache_from)
        text = [c for c in reference.columns if c not in quantum]
        pd.testing.assert_frame_equal(table[text], reference[text])
        for col, q in quantum.items():
            a, b = reference[col].to_numpy(float), table[col].to_numpy(float)
            assert np.array_equal(np.isnan(a), np.isnan(b)), (fmt, col)
            worst = float(np.nanmax(np.abs(a - b), initial=0.0))
            assert worst <= q, (fmt, units, col, worst, q)


def test_the_lab_trial_round_trips_through_csv_in_engineering_units(
    committed_day: Path, tmp_path: Path
) -> None:
    # one trial of the lab's, through the command: the ingest reads the same trial
    rec = read_raw_recording(committed_day / "03-el-centro-none.mcap")
    src = export_trial(rec, tmp_path / "03-el-centro-none.csv", "csv", "engineering")
    m = write_channel_map(
        tmp_path / "map.toml", channel_map([rec], "csv", "engineering", [src.name])
    )
    assert main(["import", str(m), str(src), "--out", str(tmp_path / "raw")]) == 0
    a = read_trial(committed_day / "03-el-centro-none.mcap")
    b = read_trial(tmp_path / "raw" / "03-el-centro-none.mcap")
    assert b.flags == () and np.array_equal(a.t_s, b.t_s)
    for name, values in a.daq.items():
        info = a.info(name)
        lsb = adc_lsb_v(info.range_v or 0.0, int(info.extra.get("adc_bits", "16")))
        half_code_si = 0.5 * lsb * abs(info.sensitivity or 0.0) * UNIT_TO_SI[info.unit]
        assert np.max(np.abs(values - b.daq[name])) <= half_code_si, name
