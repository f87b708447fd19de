"""Small lab days for the end-to-end tests: a committed schedule cut to some trials,
their excitations shortened."""

from __future__ import annotations

import copy
import json
import tomllib
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any


def cut_schedule(
    config: Path, trials: Collection[str], durations_s: Mapping[str, float]
) -> dict[str, Any]:
    """The schedule ``config`` (parsed TOML) with only the ``[[trials]]`` named in
    ``trials`` and the excitations named in ``durations_s``, each played for its
    duration (s)."""
    raw = copy.deepcopy(tomllib.loads(config.read_text(encoding="utf-8")))
    raw["trials"] = [t for t in raw["trials"] if t["name"] in trials]
    raw["excitations"] = {k: v for k, v in raw["excitations"].items() if k in durations_s}
    for key, duration in durations_s.items():
        raw["excitations"][key]["duration_s"] = duration
    return raw


def build_and_process(
    schedule: Mapping[str, Any], base: Path, date: str, config: Path | None = None
) -> dict[str, Any]:
    """Build the lab day ``schedule`` into ``base/raw/<date>`` and process it into
    ``base/out`` (no cache; ``config`` a pipeline TOML or the defaults): ``raw``,
    ``out``, ``summary`` (the parsed summary.json) and ``result`` (the DayResult)."""
    from pipeline import process_day
    from pipeline.lab.day import build_day

    raw_dir = base / "raw" / date
    build_day(schedule, raw_dir)
    result = process_day(raw_dir, base / "out", config=config, use_cache=False)
    summary = json.loads((base / "out" / "summary.json").read_text(encoding="utf-8"))
    return {"raw": raw_dir, "out": base / "out", "summary": summary, "result": result}
