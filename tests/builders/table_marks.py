"""Table 1's marks as the outputs show them, and the fault suites' one assertion:
every cell of a faulty trial that moved from the clean run is marked, in
``table1.csv`` (its ``flags`` column, docs/outputs.md) and on the day's page
(``index.html``, the cell's ``data-flags``).
"""

from __future__ import annotations

import csv
import json
import math
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pandas as pd

from pipeline.data import FlagKind

#: table1.csv's numeric columns (a marked or empty one must not hold a wrong number).
NUMBERS = (
    "peak_rel_disp_cm",
    "peak_abs_acc_g",
    "peak_control_force_kN",
    "disp_reduction_pct",
    "acc_reduction_pct",
)


def summary_trials(out: Path) -> dict[str, dict[str, Any]]:
    """``summary.json``'s trial entries by stem."""
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    return {t["stem"]: t for t in summary["trials"]}


def table1_rows(out: Path, stem: str | None = None) -> list[dict[str, str]]:
    """``table1.csv``'s rows (of trial ``stem`` only, when given)."""
    with open(out / "table1.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return rows if stem is None else [r for r in rows if r["stem"] == stem]


def csv_marks(row: dict[str, str]) -> set[tuple[str, str]]:
    """The ``(column, kind)`` entries of a row's ``flags`` cell (docs/outputs.md)."""
    out = set()
    for entry in filter(None, (row.get("flags") or "").split(";")):
        col, _, kind = entry.partition("=")
        out.add((col, kind))
    return out


class Table1Cells(HTMLParser):
    """The day page's Table 1 cells: ``(stem, floor, column, source) -> flag kinds``."""

    def __init__(self) -> None:
        super().__init__()
        self.row: tuple[str, str] | None = None
        self.cells: dict[tuple[str, int, str, str], set[str]] = {}

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "tr" and "data-stem" in a:
            self.row = (a["data-stem"] or "", a.get("data-floor") or "")
        elif tag == "td" and self.row is not None and "data-q" in a:
            key = (self.row[0], int(self.row[1]), a["data-q"] or "", a.get("data-source") or "")
            self.cells[key] = set((a.get("data-flags") or "").split())


def page_cells(out: Path) -> dict[tuple[str, int, str, str], set[str]]:
    """:class:`Table1Cells` of the day's ``index.html``."""
    parser = Table1Cells()
    parser.feed((out / "index.html").read_text(encoding="utf-8"))
    return parser.cells


def _moved(value: str, clean: str, rel_tol: float) -> bool:
    if value == clean:
        return False
    if value == "" or clean == "":
        return True
    return not math.isclose(float(value), float(clean), rel_tol=rel_tol, abs_tol=0.0)


def assert_moved_cells_marked(
    clean_out: Path, clean_stem: str, out: Path, stem: str, rel_tol: float = 0.005
) -> list[tuple[str, str, str]]:
    """Every Table 1 number of trial ``stem`` in ``out`` that differs from trial
    ``clean_stem``'s in ``clean_out`` by more than ``rel_tol`` (relative; a reduction,
    in points, by more than ``rel_tol`` x 100 points) is marked in ``table1.csv`` and,
    where the page shows it (reductions on the top floor's row, the force on the
    control floor's, as the paper's Table 1), on ``index.html``, or has no value (a
    reason); returns the moved cells ``(floor, source, column)``."""
    clean = {(r["floor"], r["source"]): r for r in table1_rows(clean_out, clean_stem)}
    rows = table1_rows(out, stem)
    assert rows and len(rows) == len(clean), (stem, len(rows), len(clean))
    page = page_cells(out)
    moved = []
    for r in rows:
        c = clean[(r["floor"], r["source"])]
        marked = {col for col, _ in csv_marks(r)}
        for col in NUMBERS:
            if col.endswith("_pct"):
                diff = r[col] != c[col] and (
                    r[col] == ""
                    or c[col] == ""
                    or abs(float(r[col]) - float(c[col])) > rel_tol * 100
                )
            else:
                diff = _moved(r[col], c[col], rel_tol)
            if not diff:
                continue
            moved.append((r["floor"], r["source"], col))
            where = (stem, r["floor"], r["source"], col, r[col], c[col])
            assert col in marked, ("table1.csv", *where)
            key = (stem, int(r["floor"]), col, r["source"])
            if r[col] != "" and key in page:  # the page shows reductions on the top floor
                assert page[key], ("index.html", *where)
    return moved


def assert_only_low_margin_on_sim(table1: pd.DataFrame) -> None:
    """In ``table1`` (``table1.csv`` read by pandas) the cells the modified laws'
    advantage over LQR is computed from (top floor, LQR and modified laws) carry no mark
    but ``low_margin``, and that one only on the simulated rows (docs/outputs.md,
    "Marks": a loop with small margins marks its simulated cells)."""
    top = table1[(table1["floor"] == table1["floor"].max())]
    used = top[top["law"].isin(["lqr", "modified_bang_bang"])]
    assert not used.empty
    for r in used.to_dict("records"):
        flags = r["flags"] if isinstance(r["flags"], str) else ""
        kinds = {kind for _, kind in csv_marks({"flags": flags})}
        allowed = {FlagKind.LOW_MARGIN.value} if r["source"] == "sim" else set()
        assert kinds <= allowed, (r["trial_id"], r["source"], kinds)
