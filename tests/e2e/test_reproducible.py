"""Processed outputs are reproducible: two runs of the same day give the same files.

The session's processed six-trial subset of the committed day (tests/conftest.py:
``processed_subset_day``, one process, stage cache from empty; the identification runs,
El Centro uncontrolled, LQR, modified law and an LQR repeat) is compared with a second
run of a copy of that day in another folder, with two worker processes and no cache.
Apart from the fields docs/outputs.md lists as run-specific, written here (not read
from the pipeline, so that growing that list fails here), ``summary.json`` must be
equal value for value, every CSV and TeX file byte for byte, every HTML page once those
values are masked, the parquet tables bit for bit, and the Rerun recordings hold the
same data (``rerun rrd compare``; their bytes hold a recording id and store times). No
output names the folder it was made in.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from pipeline import DayResult, process_day
from tests.conftest import SUBSET_STEMS

pytestmark = pytest.mark.slow

#: summary.json fields that differ between runs of the same day (docs/outputs.md).
RUN_SPECIFIC = (("provenance", "generated_at"), ("provenance", "executor"))
#: Files that are bookkeeping of one run (docs/outputs.md): output sizes and mtimes.
BOOKKEEPING = {"manifest.json"}


def _without_run_specific(summary: dict[str, Any]) -> dict[str, Any]:
    s = json.loads(json.dumps(summary))
    for block, key in RUN_SPECIFIC:
        s[block].pop(key)
    return s


def _run_specific_values(summary: dict[str, Any]) -> list[str]:
    return [str(summary[block][key]) for block, key in RUN_SPECIFIC]


def _files(root: Path) -> dict[str, Path]:
    return {
        str(p.relative_to(root)): p
        for p in sorted(root.rglob("*"))
        if p.is_file() and ".cache" not in p.relative_to(root).parts
    }


@pytest.fixture(scope="module")
def second_run(
    processed_subset_day: DayResult, subset_day: Path, tmp_path_factory: pytest.TempPathFactory
) -> DayResult:
    root = tmp_path_factory.mktemp("again")
    day = root / "elsewhere" / subset_day.name
    shutil.copytree(subset_day, day)
    return process_day(day, root / "out", jobs=2, use_cache=False)


def test_both_runs_processed_every_trial(
    processed_subset_day: DayResult, second_run: DayResult
) -> None:
    assert processed_subset_day.failed == [] and second_run.failed == []
    assert processed_subset_day.summary["provenance"]["executor"] == "serial"
    assert second_run.summary["provenance"]["executor"] == "processes:2"


def test_summary_equal_apart_from_run_specific_fields(
    processed_subset_day: DayResult, second_run: DayResult
) -> None:
    a = json.loads((processed_subset_day.out_dir / "summary.json").read_text(encoding="utf-8"))
    b = json.loads((second_run.out_dir / "summary.json").read_text(encoding="utf-8"))
    for block, key in RUN_SPECIFIC:
        assert key in a[block] and key in b[block]
    assert _without_run_specific(a) == _without_run_specific(b)


def test_same_files_and_csv_tex_html_parquet_identical(
    processed_subset_day: DayResult, second_run: DayResult
) -> None:
    fa, fb = _files(processed_subset_day.out_dir), _files(second_run.out_dir)
    assert set(fa) == set(fb)
    mask_a = _run_specific_values(processed_subset_day.summary)
    mask_b = _run_specific_values(second_run.summary)
    checked = {".csv": 0, ".tex": 0, ".html": 0, ".parquet": 0}
    for rel, pa in fa.items():
        pb, suffix = fb[rel], pa.suffix
        if rel in BOOKKEEPING or suffix in (".json", ".rrd"):
            continue
        if suffix in (".csv", ".tex"):
            assert pa.read_bytes() == pb.read_bytes(), f"{rel} differs"
        elif suffix == ".html":
            ta, tb = pa.read_text(encoding="utf-8"), pb.read_text(encoding="utf-8")
            for va, vb in zip(mask_a, mask_b, strict=True):
                ta, tb = ta.replace(va, "<run-specific>"), tb.replace(vb, "<run-specific>")
            assert ta == tb, f"{rel} differs beyond the run-specific fields"
        elif suffix == ".parquet":
            pd.testing.assert_frame_equal(pd.read_parquet(pa), pd.read_parquet(pb))
        else:
            assert pa.read_bytes() == pb.read_bytes(), f"{rel} differs"
        if suffix in checked:
            checked[suffix] += 1
    n_trials = len(processed_subset_day.summary["trials"])
    assert n_trials == len(SUBSET_STEMS)
    assert checked[".csv"] >= 2 and checked[".tex"] >= 1  # table1.csv, errors.csv, table1.tex
    # index.html and a page a trial; kinematics and simulation tables a trial
    assert checked[".html"] >= 1 + n_trials and checked[".parquet"] >= 2 * n_trials


def test_recordings_hold_the_same_data(
    processed_subset_day: DayResult, second_run: DayResult
) -> None:
    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    rrds = sorted(p for p in _files(processed_subset_day.out_dir) if p.endswith(".rrd"))
    assert len(rrds) == len(processed_subset_day.summary["trials"]) + 1  # day.rrd and one a trial
    for rel in rrds:
        r = subprocess.run(
            [rerun, "rrd", "compare", "--unordered", str(processed_subset_day.out_dir / rel),
             str(second_run.out_dir / rel)],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert r.returncode == 0, f"{rel}: {r.stdout}{r.stderr}"


def test_no_output_names_the_folder_it_was_made_in(second_run: DayResult) -> None:
    raw_root = str(second_run.out_dir.parent / "elsewhere")
    out_root = str(second_run.out_dir)
    for rel, p in _files(second_run.out_dir).items():
        if p.suffix in (".json", ".csv", ".tex", ".html"):
            text = p.read_text(encoding="utf-8")
            assert raw_root not in text and out_root not in text, f"{rel} names a folder"
