"""The public API: real signatures in help(), and ``import pipeline`` stays cheap."""

from __future__ import annotations

import inspect
import subprocess
import sys
from pathlib import Path

import pipeline
from pipeline.run import api


def test_top_level_names_are_the_run_api() -> None:
    assert pipeline.process_day is api.process_day
    assert pipeline.process_days is api.process_days
    assert pipeline.DayResult is api.DayResult


def test_process_day_shows_its_signature_and_docstring() -> None:
    params = inspect.signature(pipeline.process_day).parameters
    assert list(params) == [
        "day",
        "out",
        "config",
        "jobs",
        "scheduler",
        "use_cache",
        "progress",
        "executor",
        "wait_s",
    ]
    assert params["jobs"].default == 1 and params["use_cache"].default is True
    assert params["wait_s"].default == 0.0
    assert "Process one raw day folder into a report folder." in (
        pipeline.process_day.__doc__ or ""
    )
    days_params = inspect.signature(pipeline.process_days).parameters
    assert list(days_params) == [
        "days",
        "out_root",
        "config",
        "jobs",
        "scheduler",
        "use_cache",
        "progress",
        "wait_s",
    ]


def test_import_pipeline_loads_no_stage_and_no_numpy() -> None:
    code = (
        "import sys, pipeline; "
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('numpy', 'pandas', 'scipy', 'numba', 'pyarrow') "
        "or m in ('pipeline.config', 'pipeline.data', 'pipeline.run.day', 'pipeline.run.jobs')); "
        "print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_stage_modules_exist() -> None:
    import importlib

    from pipeline.run.jobs import STAGE_MODULES

    for name in STAGE_MODULES:
        importlib.import_module(name)


def test_the_command_exits_with_its_code_and_its_output_flushed(tmp_path: Path) -> None:
    # python -m pipeline ends through cli.exit_process (no interpreter teardown): the
    # exit code is the command's and what it printed or logged reaches the pipes
    committed = Path(__file__).resolve().parents[3] / "raw" / "2026-12-12"
    cmd = [sys.executable, "-m", "pipeline", "inspect"]
    listed = subprocess.run([*cmd, str(committed)], capture_output=True, text=True, timeout=120)
    assert listed.returncode == 0, listed.stderr
    assert len([line for line in listed.stdout.splitlines() if ".mcap " in line]) == 16
    missing = subprocess.run([*cmd, str(tmp_path / "nope")], capture_output=True, text=True)
    assert missing.returncode == 2
    assert "nope" in missing.stderr
