"""The day page's section on the law-zero reference (:mod:`pipeline.compare.law_zero`):
every controlled trial's reductions against the uncontrolled trial and against the
simulated controller-on, law-output-zero loop, the cells whose sign flips marked; or,
under the paper's command formulation, why there is no such reference."""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from pipeline.compare import law_zero_comparison
from pipeline.data import DayReportInput
from pipeline.physics.control import PAPER_FORMULATION
from pipeline.physics.recorded_controller import command_formulation
from pipeline.report.layout import law_label

__all__ = ["law_zero_context"]


def _pct(x: object) -> str:
    v = float(x)  # type: ignore[arg-type]
    return f"{v:.1f}" if math.isfinite(v) else "–"


def law_zero_context(day: DayReportInput, comparison: pd.DataFrame | None = None) -> dict[str, Any]:
    """``{"rows", "paper", "cancelling"}``: the comparison's rows formatted for the page
    (a row per controlled trial, floor and source), whether some controller is under
    the paper's formulation (its reference is the uncontrolled structure) and whether
    some is brace-cancelling."""
    formulations = {command_formulation(r.controller) for r in day.trials if r.controller}
    df = law_zero_comparison(day) if comparison is None else comparison
    rows = []
    for r in df.to_dict("records"):
        flips = str(r["sign_flips"]).split()
        order = None if pd.isna(r["order"]) else int(r["order"])
        rows.append({
            "stem": str(r["stem"]), "trial_id": str(r["trial_id"]),
            "law": law_label(str(r["law"]), order), "floor": int(r["floor"]),
            "source": "Simu." if r["source"] == "sim" else "Exp.",
            "disp": _pct(r["disp_reduction_pct"]),
            "disp_zero": _pct(r["disp_reduction_vs_law_zero_pct"]),
            "acc": _pct(r["acc_reduction_pct"]),
            "acc_zero": _pct(r["acc_reduction_vs_law_zero_pct"]),
            "disp_flip": "disp" in flips, "acc_flip": "acc" in flips,
        })  # fmt: skip
    return {
        "rows": rows,
        "paper": PAPER_FORMULATION in formulations,
        "cancelling": any(f != PAPER_FORMULATION for f in formulations),
    }
