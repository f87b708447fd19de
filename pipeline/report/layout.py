"""The paper's Table 1 layout, built once from :func:`pipeline.compare.table1` and
rendered by both the HTML templates and :mod:`pipeline.report.latex`.

Layout (Wu & Soong, Table 1): one block per excitation and scale; in a block one group
of rows per trial (uncontrolled, LQR, bang-bang, modified bang-bang by order), one row
per floor. Columns: relative displacement values (cm) Simu./Exp., its reduction (%)
Simu./Exp. on every floor's row (the paper's experiment discussion reads every floor,
not only the top), absolute acceleration values (g) Simu./Exp., its reduction (every
floor), the maximum actuator force (kN) Simu./Exp. shown on the control floor's row.

Cell texts are formatted here and nowhere else, so the HTML and the LaTeX show the
same digits: displacements, accelerations and forces with 3 decimals, reductions with
1. A value that should be shown but does not exist (no simulation, no uncontrolled
reference) is :data:`MISSING`; positions the layout leaves empty are ``""``. A simulated
value with an interval from the model draws carries its half-width (``Cell.interval``,
``± h``, with the cell's decimals or more, to one significant digit). A repeat group's
row (``n_runs`` > 1, :mod:`pipeline.compare.repeats`) shows the means, its label says
how many runs, and each value carries its sample standard deviation over the runs
(``Cell.spread``, ``s = x``, :func:`spread_text`).

Marks (:func:`pipeline.compare.table1_marks`): a shown cell computed from flagged data,
or without a value for a reason, carries :class:`Note` letters (``a``, ``b``, ...,
``z``, ``aa``, ...), one per distinct flag (or reason) in the order they first appear;
:func:`table_notes` lists them for the text under the table.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import pandas as pd

from pipeline.compare import LAW_ZERO, CellMark
from pipeline.formats.outputs import NO_DATA

#: Text of a value that should be shown but does not exist.
MISSING = "–"

#: The ten numeric columns, in order: (quantity, source, decimals).
COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("peak_rel_disp_cm", "sim", 3),
    ("peak_rel_disp_cm", "exp", 3),
    ("disp_reduction_pct", "sim", 1),
    ("disp_reduction_pct", "exp", 1),
    ("peak_abs_acc_g", "sim", 3),
    ("peak_abs_acc_g", "exp", 3),
    ("acc_reduction_pct", "sim", 1),
    ("acc_reduction_pct", "exp", 1),
    ("peak_control_force_kN", "sim", 3),
    ("peak_control_force_kN", "exp", 3),
)

DECIMALS: dict[str, int] = {q: d for q, _, d in COLUMNS}

LAW_LABELS: dict[str, str] = {
    "none": "Without control",
    "lqr": "Linear control (LQR)",
    "bang_bang": "Bang-bang control",
    "modified_bang_bang": "Modified B-B control",
    LAW_ZERO: "Controller on, law output zero (simulated reference)",
}


def ordinal(n: int) -> str:
    """``1st``, ``2nd``, ``3rd``, ``4th``, ... ``11th``, ``21st``."""
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def law_label(law: str, order: int | None = None) -> str:
    """The paper's name of a control law (``Modified B-B control, 3rd order``)."""
    label = LAW_LABELS.get(law, law)
    if law == "modified_bang_bang" and order is not None:
        label = f"{label}, {ordinal(int(order))} order"
    return label


def scale_label(scale: float) -> str:
    """``0.25`` -> ``1/4``, ``0.5`` -> ``1/2``, ``1.0`` -> ``1``, ``0.37`` -> ``0.37``."""
    frac = Fraction(scale).limit_denominator(16)
    if math.isclose(float(frac), scale, rel_tol=1e-9, abs_tol=1e-12):
        return str(frac)
    return f"{scale:g}"


def block_title(excitation: str, scale: float) -> str:
    """The title of an excitation block, e.g. ``1/4-scaled El Centro 1940 N-S input``."""
    return f"{scale_label(scale)}-scaled {excitation} input"


def fmt(value: object, decimals: int) -> str:
    """A number with a fixed number of decimals; :data:`MISSING` for NaN / None."""
    if value is None or value is pd.NA:
        return MISSING
    v = float(value)  # type: ignore[arg-type]
    if not math.isfinite(v):
        return MISSING
    return f"{v:.{decimals}f}"


def error_decimals(err: float, decimals: int, max_decimals: int = 6) -> int:
    """At least ``decimals``, more where needed to show one significant digit of ``err``
    (an uncertainty written as ``± 0.000`` says nothing)."""
    if not (math.isfinite(err) and err > 0):
        return decimals
    needed = -math.floor(math.log10(err))
    return int(min(max(decimals, needed), max_decimals))


def interval_text(lo: object, hi: object, decimals: int) -> str:
    """The half-width of the interval ``[lo, hi]`` as ``± h`` (decimals as
    :func:`error_decimals`); ``""`` where either end is missing."""
    try:
        a, b = float(lo), float(hi)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return ""
    if not (math.isfinite(a) and math.isfinite(b)):
        return ""
    half = (b - a) / 2.0
    return f"± {half:.{error_decimals(half, decimals)}f}"


def spread_text(sd: object, decimals: int) -> str:
    """A repeat group's sample standard deviation as ``s = x`` (decimals as
    :func:`error_decimals`); ``""`` where it is missing."""
    try:
        v = float(sd)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return ""
    if not math.isfinite(v):
        return ""
    return f"s = {v:.{error_decimals(v, decimals)}f}"


def runs_label(n_runs: object) -> str:
    """``" (mean of 3 runs)"`` for a repeat group of 3, ``""`` for one trial."""
    try:
        n = int(n_runs)  # type: ignore[call-overload]
    except (TypeError, ValueError):
        return ""
    return f" (mean of {n} runs)" if n > 1 else ""


@dataclass(frozen=True)
class Note:
    """One mark of Table 1: its letter and what it says.

    ``trial`` is the stem of the trial the flag belongs to (``""``: the day's model),
    ``trial_id`` its id, ``kind`` the flag's kind (:data:`NO_DATA` for a cell without a
    value), ``text`` the flag's text (or the reason).
    """

    letter: str
    kind: str
    text: str
    trial: str
    trial_id: str

    @property
    def no_data(self) -> bool:
        return self.kind == NO_DATA

    @property
    def label(self) -> str:
        """The note as the text under the table shows it."""
        who = f"{self.trial_id} ({self.trial})" if self.trial else "identified model"
        what = f"no value: {self.text}" if self.no_data else self.text
        return f"{who}: {what}"


@dataclass(frozen=True)
class Cell:
    """One numeric cell: its text and what it is (for data attributes and tests), its
    marks (:class:`Note`, only on shown cells), and for a simulated value the half-width
    of its interval from the model draws (``± h``, :func:`interval_text`; ``""``:
    none); for a repeat group's mean the runs' standard deviation (``spread``,
    :func:`spread_text`)."""

    text: str
    quantity: str
    source: str
    shown: bool
    notes: tuple[Note, ...] = ()
    interval: str = ""
    spread: str = ""

    @property
    def kinds(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(n.kind for n in self.notes))


@dataclass(frozen=True)
class Row:
    """One floor of one trial."""

    stem: str
    trial_id: str
    floor: int
    first: bool  # the trial's first row (carries the label)
    n_rows: int  # the trial's number of rows (rowspan)
    label: str
    cells: tuple[Cell, ...]
    #: the row's trial has a page (the law-zero reference, a simulation, has none)
    has_page: bool = True


@dataclass(frozen=True)
class Block:
    """One excitation block."""

    title: str
    excitation: str
    excitation_scale: float
    rows: tuple[Row, ...]


def letter(i: int) -> str:
    """The ``i``-th (0-based) note letter: ``a`` ... ``z``, ``aa``, ``ab``, ..."""
    out = ""
    i += 1
    while i > 0:
        i, r = divmod(i - 1, 26)
        out = chr(ord("a") + r) + out
    return out


def _letter_key(n: Note) -> tuple[int, str]:
    return len(n.letter), n.letter


class _Letters:
    """Note letters handed out in order of first use, one per distinct mark."""

    def __init__(self, trial_ids: Mapping[str, str]) -> None:
        self.notes: dict[tuple[str, str, str], Note] = {}
        self.trial_ids = trial_ids

    def note(self, m: CellMark) -> Note:
        key = (m.trial, m.kind, m.text)
        if key not in self.notes:
            tid = self.trial_ids.get(m.trial, m.trial)
            self.notes[key] = Note(letter(len(self.notes)), m.kind, m.text, m.trial, tid)
        return self.notes[key]


def table1_layout(
    df: pd.DataFrame,
    control_floor: int = 1,
    marks: Mapping[tuple[str, int, str], Sequence[CellMark]] | None = None,
    trial_ids: Mapping[str, str] | None = None,
) -> tuple[Block, ...]:
    """Blocks of rows of the paper's Table 1 from :func:`pipeline.compare.table1`.

    Parameters
    ----------
    df
        The Table 1 DataFrame, rows already in the paper's order.
    control_floor
        The floor whose row shows the actuator force.
    marks
        :func:`pipeline.compare.table1_marks` of the day (none: no marks).
    trial_ids
        Trial id by stem, for the notes (default: the ids in ``df``).
    """
    blocks: list[Block] = []
    if df.empty:
        return ()
    ids = dict(zip(df["stem"], df["trial_id"], strict=True))
    letters = _Letters({**ids, **(trial_ids or {})})
    marks = marks or {}
    block_keys: list[tuple[str, float]] = list(
        dict.fromkeys(zip(df["excitation"], df["excitation_scale"], strict=True))
    )
    for excitation, scale in block_keys:
        bdf = df[(df["excitation"] == excitation) & (df["excitation_scale"] == scale)]
        rows: list[Row] = []
        for stem in dict.fromkeys(bdf["stem"]):
            tdf = bdf[bdf["stem"] == stem]
            floors = sorted(int(f) for f in tdf["floor"].unique())
            first = tdf.iloc[0]
            order = first["order"]
            label = law_label(str(first["law"]), None if pd.isna(order) else int(order))
            label += runs_label(first["n_runs"]) if "n_runs" in tdf.columns else ""
            uncontrolled = first["law"] == "none"
            # the trial's first row of each (floor, source), by position in tdf
            at: dict[tuple[Any, Any], int] = {}
            for j, key in enumerate(zip(tdf["floor"], tdf["source"], strict=True)):
                at.setdefault(key, j)
            for i, floor in enumerate(floors):
                cells: list[Cell] = []
                for quantity, source, decimals in COLUMNS:
                    if quantity.endswith("_reduction_pct"):  # every floor (issue 22)
                        shown = not uncontrolled
                    elif quantity == "peak_control_force_kN":
                        shown = floor == control_floor
                    else:
                        shown = True
                    text = interval = spread = ""
                    notes: tuple[Note, ...] = ()
                    if shown:
                        k = at.get((floor, source))
                        text = fmt(tdf[quantity].iloc[k], decimals) if k is not None else MISSING
                        on = marks.get((str(stem), floor, source), ())
                        found = [letters.note(x) for x in on if x.column == quantity]
                        notes = tuple(sorted(set(found), key=_letter_key))
                        lo, hi = f"{quantity}_lo", f"{quantity}_hi"
                        if k is not None and lo in tdf.columns and text != MISSING:
                            interval = interval_text(tdf[lo].iloc[k], tdf[hi].iloc[k], decimals)
                        sd = f"{quantity}_sd"
                        if k is not None and sd in tdf.columns and text != MISSING:
                            spread = spread_text(tdf[sd].iloc[k], decimals)
                    cells.append(Cell(text, quantity, source, shown, notes, interval, spread))
                rows.append(
                    Row(
                        stem=str(stem),
                        trial_id=str(first["trial_id"]),
                        floor=floor,
                        first=i == 0,
                        n_rows=len(floors),
                        label=label,
                        cells=tuple(cells),
                        has_page=first["law"] != LAW_ZERO,
                    )
                )
        blocks.append(
            Block(
                title=block_title(str(excitation), float(scale)),
                excitation=str(excitation),
                excitation_scale=float(scale),
                rows=tuple(rows),
            )
        )
    return tuple(blocks)


def table_notes(blocks: Sequence[Block]) -> list[Note]:
    """Every note of the layout, once, in letter order."""
    seen: dict[str, Note] = {}
    for b in blocks:
        for r in b.rows:
            for c in r.cells:
                for n in c.notes:
                    seen.setdefault(n.letter, n)
    return sorted(seen.values(), key=_letter_key)


def format_frame(df: pd.DataFrame, decimals: dict[str, int], default: int = 3) -> list[list[str]]:
    """Rows of a DataFrame as texts: floats with fixed decimals (per column), else str."""
    out: list[list[str]] = []
    for rec in df.itertuples(index=False):
        row: list[str] = []
        for col, v in zip(df.columns, rec, strict=True):
            if v is None or v is pd.NA:
                row.append("")
            elif isinstance(v, float):
                row.append(fmt(v, decimals.get(col, default)))
            else:
                row.append(str(v))
        out.append(row)
    return out


def plain_rows(blocks: Sequence[Block]) -> list[list[str]]:
    """All numeric cell texts of the layout, row by row (for tests and checks)."""
    return [[c.text for c in r.cells] for b in blocks for r in b.rows]
