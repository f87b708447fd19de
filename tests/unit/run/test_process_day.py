"""Processing a day (pipeline.run): one call for a day, cached, parallel, nothing lost.

Fast tests use synthetic trials (tests/builders/raw_files.py); the whole-day tests
(marked slow) process the committed day, or its six-trial subset where the question is
not the whole day (a rerun after a kill, a Dask cluster, what a changed trial reruns),
reusing the session's processed copies (tests/conftest.py) and their stage cache where
they can.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from pipeline import DayResult, process_day, process_days
from pipeline.cli import main
from pipeline.data import FlagKind
from pipeline.errors import EXIT_OK, EXIT_TRIALS_FAILED, EXIT_USAGE
from pipeline.run.day import duplicate_ids
from pipeline.run.executors import PARENT_POLL_S
from pipeline.run.manifest import MANIFEST
from tests.builders.outputs import rewrite_trial
from tests.builders.raw_files import (
    copy_day,
    corrupt_chunk,
    tree_sha256,
    truncate_file,
    write_raw_trial,
)

ROOT = Path(__file__).resolve().parents[3]


# ------------------------------------------------------------------------- helpers


def comparable_summary(path: Path) -> dict[str, Any]:
    s = json.loads(path.read_text(encoding="utf-8"))
    for k in ("generated_at", "executor", "timings_s"):
        s["provenance"].pop(k, None)
    return s


def files_outside(root: Path, inside: Path) -> set[str]:
    return {
        str(p.relative_to(root))
        for p in root.rglob("*")
        if p.is_file() and not p.resolve().is_relative_to(inside.resolve())
    }


def assert_same_outputs(a: Path, b: Path) -> None:
    assert (a / "table1.csv").read_bytes() == (b / "table1.csv").read_bytes()
    assert comparable_summary(a / "summary.json") == comparable_summary(b / "summary.json")
    for name in ("kinematics.parquet", "simulation.parquet"):
        pa = sorted((a / "trials").glob(f"*/{name}"))
        pb = sorted((b / "trials").glob(f"*/{name}"))
        assert [p.parent.name for p in pa] == [p.parent.name for p in pb]
        assert pa, f"no {name} in {a}"
        for x, y in zip(pa, pb, strict=True):
            pd.testing.assert_frame_equal(pd.read_parquet(x), pd.read_parquet(y))


def synthetic_day(folder: Path, names: dict[str, dict[str, Any]]) -> Path:
    """A small day of synthetic trials: file name -> write_raw_trial kwargs."""
    folder.mkdir(parents=True)
    for i, (fname, kw) in enumerate(names.items(), start=1):
        kw = {"trial_id": f"2026-12-12/{i:02d}", "sequence": i, **kw}
        write_raw_trial(folder / fname, **kw)
    return folder


# --------------------------------------------------------------------- helpers


def test_duplicate_ids_first_processed_others_fail() -> None:
    class T:
        def __init__(self, tid: str) -> None:
            self.meta = type("M", (), {"trial_id": tid})()

    dup = duplicate_ids({"01-a": T("d/1"), "02-b": T("d/1"), "03-c": T("d/3")})  # type: ignore[dict-item]
    assert set(dup) == {"01-a", "02-b"}
    assert str(dup["01-a"].flag) == "duplicate_trial_id - trial_id 'd/1' also in 02-b.mcap"
    assert dup["01-a"].first is True and dup["02-b"].first is False
    assert dup["01-a"].flag.kind == FlagKind.DUPLICATE_TRIAL_ID


# --------------------------------------------------------------- synthetic days


def test_metadata_name_never_becomes_a_path(tmp_path: Path) -> None:
    day = synthetic_day(
        tmp_path / "raw" / "2026-12-12",
        {
            "01-noise.mcap": {"kind": "identification", "control_law": "none"},
            "02-evil.mcap": {"trial_overrides": {"name": "../../x", "notes": "<b>../../y</b>"}},
        },
    )
    raw_before = tree_sha256(day)
    out = tmp_path / "reports" / "deep" / "out"
    before = files_outside(tmp_path, out)
    code = main(["-q", "run", str(day), "--out", str(out), "--no-progress"])
    assert code in (EXIT_OK, EXIT_TRIALS_FAILED)
    assert files_outside(tmp_path, out) == before  # nothing written outside the output
    assert tree_sha256(day) == raw_before  # raw files untouched
    assert not (tmp_path / "x").exists() and not (tmp_path / "reports" / "x").exists()
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert [t["stem"] for t in summary["trials"]] == ["01-noise", "02-evil"]
    assert (out / "trials" / "02-evil.html").is_file()
    for t in summary["trials"]:
        assert t["status"] == "processed" or t["error"]


def test_timings_name_every_phase_within_the_total(tmp_path: Path) -> None:
    """``--timings FILE``: the run's phases (s), each >= 0 and together within ``total``
    (the serial ``imports`` and ``workers`` are what benchmarks/bench_day.py's 2-core
    bound adds to the rest of the work split over the cores)."""
    day = synthetic_day(
        tmp_path / "raw" / "2026-12-12",
        {
            "01-noise.mcap": {"kind": "identification", "control_law": "none"},
            "02-lqr.mcap": {"control_law": "lqr"},
        },
    )
    out, timings = tmp_path / "out", tmp_path / "timings.json"
    args = ["-q", "run", str(day), "--out", str(out), "--no-progress", "--jobs", "1"]
    code = main([*args, "--timings", str(timings)])
    assert code in (EXIT_OK, EXIT_TRIALS_FAILED)
    (t,) = json.loads(timings.read_text(encoding="utf-8")).values()
    serial = ("imports", "workers")
    always = ("ingest_reconstruct", "identify", "validate", "report")  # with a model also:
    with_model = ("resimulate", "loop_health")  # (this day's two trials identify none)
    assert {*serial, *always, "total", "ingest", "reconstruct"} <= set(t), sorted(t)
    assert all(t[k] >= 0.0 for k in t), t
    assert t["imports"] > 0.0 and t["ingest_reconstruct"] > 0.0
    assert sum(t.get(k, 0.0) for k in (*serial, *always, *with_model)) <= t["total"]


def test_duplicate_trial_ids_and_a_non_mcap_file(tmp_path: Path) -> None:
    day = synthetic_day(
        tmp_path / "day",
        {
            "01-a.mcap": {"trial_id": "2026-12-12/07"},
            "02-b.mcap": {"trial_id": "2026-12-12/07", "seed": 1},
        },
    )
    (day / "03-junk.mcap").write_bytes(b"this is not an MCAP file\n" * 10)
    out = tmp_path / "out"
    code = main(["-q", "run", str(day), "--out", str(out), "--no-progress"])
    assert code == EXIT_TRIALS_FAILED
    s = {t["stem"]: t for t in json.loads((out / "summary.json").read_text())["trials"]}
    first = "duplicate_trial_id - trial_id '2026-12-12/07' also in 02-b.mcap"
    assert first in s["01-a"]["flags"]
    (q,) = [f for f in s["01-a"]["quality_flags"] if f["kind"] == "duplicate_trial_id"]
    assert q == {
        "kind": "duplicate_trial_id",
        "topic": None,
        "t_start_s": None,
        "t_end_s": None,
        "count": 0,
        "detail": "trial_id '2026-12-12/07' also in 02-b.mcap",
        "values": {},
        "text": first,
    }
    assert s["02-b"]["status"] == "failed"
    second = "duplicate_trial_id - trial_id '2026-12-12/07' also in 01-a.mcap"
    assert s["02-b"]["error"] == second and second in s["02-b"]["flags"]
    assert s["03-junk"]["status"] == "failed"
    assert "03-junk.mcap" in s["03-junk"]["error"]
    assert s["03-junk"]["file"] == "03-junk.mcap" and s["03-junk"]["trial_id"] == ""


def test_cli_usage_errors(tmp_path: Path, committed_day: Path) -> None:
    assert main(["-q", "run", str(tmp_path / "nope")]) == EXIT_USAGE
    (tmp_path / "empty").mkdir()
    assert main(["-q", "run", str(tmp_path / "empty")]) == EXIT_USAGE
    out = tmp_path / "o"
    assert main(["-q", "run", str(committed_day), "--out", str(out), "-j", "0"]) == EXIT_USAGE
    assert not (out / MANIFEST).exists()
    inside = committed_day / "reports"
    assert main(["-q", "run", str(committed_day), "--out", str(inside)]) == EXIT_USAGE
    assert not inside.exists()
    with pytest.raises(ValueError, match="would both be written"):
        process_days([committed_day, committed_day], tmp_path / "two")


# ------------------------------------------------------------------ whole days


@pytest.mark.slow
def test_api_returns_dataframes(processed_day: DayResult) -> None:
    r = processed_day
    assert r.failed == []
    assert isinstance(r.peaks, pd.DataFrame)
    assert set(r.peaks["source"]) == {"exp", "sim"}
    assert len(r.peaks) == 8 * 3 * 2  # earthquake repeat groups x floors x sources
    assert {"trial_id", "floor", "peak_rel_disp_cm", "disp_reduction_pct"} <= set(r.peaks.columns)
    assert len(r.errors) > 0
    assert list(r.model["floor_or_mode"]) == [1, 2, 3]
    f1 = float(r.model["frequency_hz"].iloc[0])
    assert 2.3 < f1 < 2.9  # nominal rig as tested: about 2.6 Hz
    assert len(r.trials) == 16 and set(r.trials["status"]) == {"processed"}
    for name in ("index.html", "table1.csv", "table1.tex", "summary.json", "errors.csv"):
        assert (r.out_dir / name).is_file()
    for stem in r.trials["stem"]:
        assert (r.out_dir / "trials" / stem / "kinematics.parquet").is_file()
        assert (r.out_dir / "trials" / f"{stem}.rrd").is_file()


@pytest.mark.slow
def test_summary_says_how_good_the_model_is(processed_day: DayResult) -> None:
    """summary.json's model block: the parameter covariance (positive definite, its
    standard deviations the stated errors), both fits' residual spectra, and the
    propagated uncertainty (12 draws; every simulated peak of Table 1 with a finite
    interval around it, the same numbers as table1.csv's columns)."""
    model = processed_day.summary["model"]
    pc = model["parameter_covariance"]
    import numpy as np

    cov = np.array(pc["covariance"], float)
    assert len(pc["names"]) == len(pc["values"]) == cov.shape[0]
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    i = pc["names"].index("tendon_horizontal_stiffness_N_per_m")
    se = model["stderr"]["tendon_horizontal_stiffness_N_per_m"]
    assert np.sqrt(cov[i, i]) == pytest.approx(se, rel=1e-9)
    assert set(model["residual_spectrum"]) == {"structure", "actuator"}
    rs = model["residual_spectrum"]["structure"]
    assert len(rs["band_edges_hz"]) == len(rs["combined"]) + 1
    pu = model["propagated_uncertainty"]
    assert pu["n_draws"] == 12
    t1 = processed_day.table1
    sim = t1[t1["source"] == "sim"]
    assert (sim["peak_rel_disp_cm_lo"] < sim["peak_rel_disp_cm"]).all()
    assert (sim["peak_rel_disp_cm"] < sim["peak_rel_disp_cm_hi"]).all()
    assert pu["expected_agreement"]["peak_rel_disp_cm"]["n_cells"] == len(sim)
    cell = pu["cells"][0]
    row = sim[(sim["stem"] == cell["stem"]) & (sim["floor"] == cell["floor"])].iloc[0]
    assert cell["peak_rel_disp_cm"]["lo"] == pytest.approx(row["peak_rel_disp_cm_lo"], rel=1e-12)


@pytest.mark.slow
def test_unchanged_day_comes_from_cache(processed_day: DayResult, committed_day: Path) -> None:
    again = process_day(committed_day, processed_day.out_dir)
    assert again.from_cache
    assert again.summary == processed_day.summary
    pd.testing.assert_frame_equal(again.table1, processed_day.table1)


@pytest.mark.slow
def test_changed_trial_reruns_only_what_depends_on_it(
    processed_subset_day: DayResult, subset_day: Path, tmp_path: Path
) -> None:
    day = copy_day(subset_day, tmp_path / "raw" / subset_day.name)
    out = tmp_path / "out"
    shutil.copytree(processed_subset_day.out_dir, out)  # outputs, manifest and stage cache
    r0 = process_day(day, out)
    assert r0.from_cache  # same contents, another folder

    os.utime(day / "04-el-centro-lqr.mcap")  # touched, not changed
    assert process_day(day, out).from_cache

    src = subset_day / "04-el-centro-lqr.mcap"
    (day / "04-el-centro-lqr.mcap").unlink()  # the writer makes a new file, never overwrites
    rewrite_trial(src, day / "04-el-centro-lqr.mcap", {"notes": "re-logged"})
    r1 = process_day(day, out)
    assert not r1.from_cache
    assert r1.computed == {
        "reconstruct": ("04-el-centro-lqr",),
        "identify": (),
        "resimulate": ("04-el-centro-lqr",),
        "loop_health": ("04-el-centro-lqr",),
    }
    table1 = (processed_subset_day.out_dir / "table1.csv").read_bytes()
    assert (out / "table1.csv").read_bytes() == table1

    (day / "02-actuator-id.mcap").unlink()
    rewrite_trial(subset_day / "02-actuator-id.mcap", day / "02-actuator-id.mcap", {"notes": "x"})
    r2 = process_day(day, out)
    assert r2.computed["reconstruct"] == ("02-actuator-id",)
    assert r2.computed["identify"] == (day.name,)  # the model depends on it
    resimulated = r2.computed["resimulate"]  # and every re-simulation on the model
    assert len(resimulated) == len(list(day.glob("*.mcap"))) == 6

    (day / "05-el-centro-mbb3.mcap").unlink()  # a trial removed: its outputs go
    r3 = process_day(day, out)
    assert r3.computed["reconstruct"] == ()
    assert not (out / "trials" / "05-el-centro-mbb3").exists()
    assert not (out / "trials" / "05-el-centro-mbb3.rrd").exists()
    assert len(r3.summary["trials"]) == len(list(day.glob("*.mcap")))  # one fewer


def _stat(pid: int) -> list[str] | None:
    """Fields of /proc/<pid>/stat after the command name (state, ppid, ...)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return text[text.rindex(")") + 2 :].split()


def _live_children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and (st := _stat(int(d.name))) and int(st[1]) == pid:
            out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] not in ("Z", "X")


@pytest.mark.slow
def test_killed_run_then_rerun_gives_the_same_reports(
    processed_subset_day: DayResult, subset_day: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "pipeline", "-q", "run", str(subset_day), "--out", str(out)]
    cmd += ["--no-progress", "--jobs", "2"]
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    try:
        while not list((out / ".cache" / "reconstruct").glob("*.pkl")):
            assert proc.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.02)
        workers = _live_children(proc.pid)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / MANIFEST).exists()
    # the killed run's two worker processes do not linger (holding ~300 MB each)
    assert len(workers) == 2, workers
    deadline = time.monotonic() + 10 * PARENT_POLL_S + 5
    while (alive := [p for p in workers if _alive(p)]) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive, f"worker processes {alive} outlived the killed run"
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == EXIT_OK, done.stderr
    assert_same_outputs(out, processed_subset_day.out_dir)
    assert not list(out.rglob(".*.tmp"))  # no stray temporary files left visible to users


# Two worker processes, no cache, another folder: tests/e2e/test_reproducible.py.


# A Dask cluster (separate scheduler and worker processes, the command from another
# folder) processing the subset with every output equal to the local run's, table1.csv
# byte for byte: tests/e2e/test_dask_cluster.py.


@pytest.mark.slow
def test_a_failed_resimulation_keeps_no_loop_health(
    processed_subset_day: DayResult, subset_day: Path, tmp_path: Path, monkeypatch: Any
) -> None:
    """A trial whose re-simulation fails has no loop health in the day's outputs (nor its
    loop's flags), nor in the manifest's cache entries, wherever the loop health is
    computed; the others keep theirs."""
    import pipeline.run.day as run_day

    resimulate = run_day.resimulate_and_write

    def failing(job: Any) -> Any:
        if job.trial.stem == "04-el-centro-lqr":
            raise RuntimeError("the re-simulation broke")
        return resimulate(job)

    monkeypatch.setattr(run_day, "resimulate_and_write", failing)
    out = tmp_path / "out"
    shutil.copytree(processed_subset_day.out_dir / ".cache", out / ".cache")  # the stages
    code = main(["-q", "run", str(subset_day), "--out", str(out), "--no-progress", "--jobs", "1"])
    assert code == EXIT_TRIALS_FAILED
    ref_dir = processed_subset_day.out_dir
    ref = {t["stem"]: t for t in json.loads((ref_dir / "summary.json").read_text())["trials"]}
    got = {t["stem"]: t for t in json.loads((out / "summary.json").read_text())["trials"]}
    broken = got["04-el-centro-lqr"]
    assert broken["status"] == "failed"
    assert broken["error"] == "re-simulation failed: RuntimeError: the re-simulation broke"
    assert ref["04-el-centro-lqr"]["loop_health"] and not broken.get("loop_health")
    assert any(f.startswith("low_margin") for f in ref["04-el-centro-lqr"]["flags"])
    assert not any(f.startswith("low_margin") for f in broken["flags"])  # its loop's flags
    for s in ("05-el-centro-mbb3", "12-el-centro-lqr-r2"):
        assert got[s]["loop_health"] == ref[s]["loop_health"] and got[s]["loop_health"]

    def loop_entries(folder: Path) -> set[str]:
        cache = json.loads((folder / MANIFEST).read_text())["cache"]
        return {c for c in cache if c.startswith("loop_health/")}

    assert len(loop_entries(ref_dir)) == 3 and len(loop_entries(out)) == 2
    assert loop_entries(out) < loop_entries(ref_dir)


def test_bad_trials_are_listed_the_good_ones_reported(
    processed_day: DayResult, committed_day: Path, tmp_path: Path
) -> None:
    day = copy_day(committed_day, tmp_path / "raw" / "2026-12-12")
    truncate_file(day / "03-el-centro-none.mcap", 0.5)
    corrupt_chunk(day / "07-corralitos-lqr.mcap", index=0)
    (day / "11-not-mcap.mcap").write_text("timestamp,acc\n0.0,0.1\n", encoding="utf-8")
    out = tmp_path / "out"
    shutil.copytree(processed_day.out_dir / ".cache", out / ".cache")  # the good trials
    code = main(["-q", "run", str(day), "--out", str(out), "--no-progress"])
    assert code == EXIT_TRIALS_FAILED
    s = {t["file"]: t for t in json.loads((out / "summary.json").read_text())["trials"]}
    assert len(s) == len(list(committed_day.glob("*.mcap"))) + 1  # and the junk file
    junk = s["11-not-mcap.mcap"]
    assert junk["status"] == "failed" and "11-not-mcap.mcap" in junk["error"]
    cut = s["03-el-centro-none.mcap"]
    assert cut["status"] == "failed" or any(f.startswith("cut_off") for f in cut["flags"])
    bad = s["07-corralitos-lqr.mcap"]
    assert bad["status"] == "failed" or any(f.startswith("decode_error") for f in bad["flags"])
    for f in ("01-white-noise-id", "04-el-centro-lqr", "05-el-centro-mbb3", "10-corralitos-mbb3"):
        assert s[f"{f}.mcap"]["status"] == "processed"
    t1 = pd.read_csv(out / "table1.csv")
    assert {"2026-12-12/04", "2026-12-12/05", "2026-12-12/10"} <= set(t1["trial_id"])
    assert "11-not-mcap.mcap" in (out / "index.html").read_text(encoding="utf-8")
