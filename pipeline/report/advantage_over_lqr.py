"""The day page's section on the modified laws' advantage over LQR (their reductions
minus LQR's, in points; the page calls it their margin over LQR).

Two tables: the day's own (:func:`pipeline.compare.modified_law_advantage` of its
Table 1) and, beside it, why the paper's simulated margin is larger: the design study
of ``scripts/why_margin.py`` (docs/virtual-lab.md, "Why the paper's margin is larger"),
which the script writes to ``pipeline/data/why_margin.json`` (``--path``: the stages
added in one order) and ``pipeline/data/why_margin_shapley.json`` (the change from
the paper's idealisation to the lab's design attributed to the stages by Shapley
values), and this module reads. The study is of the nominal rig and does not change
from day to day.
"""

from __future__ import annotations

import json
import math
from functools import cache
from importlib import resources
from typing import Any

import pandas as pd

__all__ = ["day_advantage_rows", "design_study", "shapley_study", "study_cell"]

STUDY_FILE = "why_margin.json"
SHAPLEY_FILE = "why_margin_shapley.json"
#: The study's record keys (configs/lab-2026-12-12.toml excitations) as the page names them.
RECORD_LABELS = {"el_centro": "El Centro x 1/4", "corralitos": "stand-in (Corralitos x 0.14)"}


def _pts(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:+.1f}"


def _with_unc(margin: float, unc: float) -> str:
    """``+1.2 ± 0.4`` (points), the margin alone where its uncertainty is not known."""
    text = _pts(margin)
    return f"{text} ± {unc:.1f}" if math.isfinite(margin) and math.isfinite(unc) else text


def _significant(flag: object, unc: float) -> str:
    return "no repeats" if not math.isfinite(unc) else ("yes" if bool(flag) else "no")


def _runs(n: float) -> str:
    return str(int(n)) if math.isfinite(n) else "-"


def day_advantage_rows(advantage: pd.DataFrame) -> list[dict[str, str]]:
    """The day's margins with their uncertainties (``advantage``, the day's
    :func:`pipeline.compare.day_law_advantage`), formatted for the page (one row per
    block and source)."""
    rows = []
    for r in advantage.itertuples(index=False):
        ud, ua = float(r.disp_margin_unc_pts), float(r.acc_margin_unc_pts)
        rows.append(
            {
                "excitation": str(r.excitation),
                "scale": f"{float(r.excitation_scale):g}",
                "source": "Simu." if r.source == "sim" else "Exp.",
                "lqr": f"{r.lqr_disp_reduction_pct:.1f} / {r.lqr_acc_reduction_pct:.1f}",
                "runs": f"{_runs(float(r.lqr_n_runs))} / {_runs(float(r.mbb_n_runs))}",
                "disp": _with_unc(float(r.disp_margin_pts), ud),
                "disp_order": "-" if r.best_disp_order is None else str(r.best_disp_order),
                "disp_significant": _significant(r.disp_margin_significant, ud),
                "acc": _with_unc(float(r.acc_margin_pts), ua),
                "acc_order": "-" if r.best_acc_order is None else str(r.best_acc_order),
                "acc_significant": _significant(r.acc_margin_significant, ua),
                "flagged": "yes" if r.flagged else "",
            }
        )
    return rows


def study_cell(row: dict[str, Any]) -> str:
    """One study row as ``"+d / +a (gain margin)"``: the modified law's reductions minus
    LQR's, in points, and its small-signal gain margin (``inf`` without one)."""
    dd = float(row["mbb_disp"]) - float(row["lqr_disp"])
    da = float(row["mbb_acc"]) - float(row["lqr_acc"])
    gm = float(row["gain_margin"])
    return (
        f"{dd:+.1f} / {da:+.1f} ({gm:.2f})" if math.isfinite(gm) else f"{dd:+.1f} / {da:+.1f} (inf)"
    )


@cache
def _study(name: str = STUDY_FILE) -> dict[str, Any] | None:
    try:
        text = resources.files("pipeline").joinpath("data", name).read_text("utf-8")
    except (FileNotFoundError, OSError):
        return None
    return dict(json.loads(text))


def _pair(values: list[float]) -> str:
    return f"{float(values[0]):+.1f} / {float(values[1]):+.1f}"


def shapley_study() -> dict[str, Any] | None:
    """The Shapley attribution for the page: ``{"stages", "rows", "order"}``, a row per
    (record, weight) with the paper's idealisation, each stage's Shapley value and the
    lab's design as ``"d / a"`` points; ``None`` when the package carries none."""
    doc = _study(SHAPLEY_FILE)
    if doc is None:
        return None
    stages = [str(s) for s in doc["stages"]]
    rows = [
        {
            "record": RECORD_LABELS.get(str(r["record"]), str(r["record"])),
            "weight": str(r["weight"]),
            "cells": [
                _pair(r["paper_idealisation"]),
                *(_pair(r["shapley"][s]) for s in stages),
                _pair(r["lab_design"]),
            ],
        }
        for r in doc["rows"]
    ]
    return {"stages": stages, "rows": rows, "order": int(doc.get("order", 3))}


def design_study() -> dict[str, Any] | None:
    """The design study's ladder for the page: ``{"weights", "rows", "paper", "order"}``,
    a row per (record, loop stage) with ``"d / a (gain margin)"`` per weight; ``None``
    when the package carries no study."""
    doc = _study()
    if doc is None:
        return None
    weights = list(dict.fromkeys(str(r["weight"]) for r in doc["rows"]))
    records = list(dict.fromkeys(str(r["record"]) for r in doc["rows"]))
    stages = list(dict.fromkeys(str(r["stage"]) for r in doc["rows"]))  # the script's order
    by_key = {(r["record"], r["stage"], r["weight"]): r for r in doc["rows"]}
    out = []
    for rec in records:
        for stage in stages:
            cells = [
                study_cell(by_key[(rec, stage, w)]) if (rec, stage, w) in by_key else ""
                for w in weights
            ]
            out.append({"record": RECORD_LABELS.get(rec, rec), "stage": stage, "cells": cells})
    paper = doc.get("paper_el_centro_pts") or [math.nan, math.nan]
    return {
        "weights": weights,
        "rows": out,
        "paper": f"{float(paper[0]):+.1f} / {float(paper[1]):+.1f}",
        "order": int(doc.get("order", 3)),
    }
