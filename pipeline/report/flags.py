"""Quality flags and Table 1's marks as the pages show them.

* :func:`flag_rows`: a trial's flags as rows of its page's flags table (kind, channel,
  time span, count, numbers, text; each with an anchor ``flag-<i>`` the day's Table 1
  notes link to, and the Table 1 cells it marks);
* :func:`mark_rows`: the marks on a trial's own Table 1 cells (with the reasons of the
  cells without a value);
* :func:`note_links`: where each note under the day's Table 1 links to.

Texts only; the templates escape them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from pipeline.compare import VALUE_COLUMNS, CellMark
from pipeline.data import IdentifiedModel, QualityFlag, TrialResult
from pipeline.formats.outputs import NO_DATA
from pipeline.report.layout import Note

__all__ = ["flag_anchor", "flag_rows", "mark_rows", "model_flag_rows", "note_links"]

Marks = Mapping[tuple[str, int, str], Sequence[CellMark]]

#: Anchor of the model's flags on the day's page.
MODEL_FLAGS_ANCHOR = "model-flags"
#: Anchor of a trial page's list of its marked Table 1 cells.
MARKS_ANCHOR = "section-table1-marks"


def _num(v: float | None, spec: str = ".4g") -> str:
    return "" if v is None or not math.isfinite(v) else format(v, spec)


def _span(f: QualityFlag) -> str:
    if f.t_start_s is None or f.t_end_s is None:
        return "whole trial" if not f.topic else ""
    return f"{_num(f.t_start_s, '.2f')}-{_num(f.t_end_s, '.2f')} s"


def _numbers(f: QualityFlag) -> str:
    return ", ".join(f"{k} {_num(v)}" for k, v in f.values)


def _cell_label(stem_ids: Mapping[str, str], key: tuple[str, int, str], column: str) -> str:
    stem, floor, source = key
    return f"{stem_ids.get(stem, stem)} floor {floor} {source} {column}"


def _cells_marked_by(marks: Marks, stem: str, text: str, stem_ids: Mapping[str, str]) -> list[str]:
    """Every Table 1 cell (any trial: a reference's flag marks the reductions of the
    trials measured against it) that a flag of trial ``stem`` with ``text`` marks."""
    out = []
    for key, ms in marks.items():
        for m in ms:
            if m.trial == stem and m.text == text and m.kind != NO_DATA:
                out.append(_cell_label(stem_ids, key, m.column))
    return list(dict.fromkeys(out))


def flag_anchor(r: TrialResult, text: str) -> str | None:
    """The anchor (``flag-<i>``) of the flag ``text`` on trial ``r``'s page, if it has it."""
    for i, f in enumerate(r.flags, start=1):
        if str(f) == text:
            return f"flag-{i}"
    return None


def flag_rows(r: TrialResult, marks: Marks, stem_ids: Mapping[str, str]) -> list[dict[str, Any]]:
    """The trial's flags (:class:`pipeline.data.TrialFlags`, in order) for its page."""
    rows = []
    for i, f in enumerate(r.flags, start=1):
        text = str(f)
        rows.append(
            {
                "id": f"flag-{i}",
                "kind": f.kind,
                "where": f.topic or "trial",
                "span": _span(f),
                "count": str(f.count) if f.count else "",
                "numbers": _numbers(f),
                "text": text,
                "cells": _cells_marked_by(marks, r.outcome.stem, text, stem_ids),
            }
        )
    return rows


def model_flag_rows(model: IdentifiedModel | None) -> list[dict[str, str]]:
    """The model's ``fit_quality`` flags for the day's page."""
    if model is None:
        return []
    return [
        {"kind": f.kind, "where": f.topic or "", "numbers": _numbers(f), "text": str(f)}
        for f in model.flags
    ]


def mark_rows(r: TrialResult, marks: Marks, stem_ids: Mapping[str, str]) -> list[dict[str, str]]:
    """The marks on trial ``r``'s Table 1 cells: floor, source, column, kind, what."""
    rows = []
    stem = r.outcome.stem
    for (s, floor, source), ms in marks.items():
        if s != stem:
            continue
        for column in VALUE_COLUMNS:
            for m in ms:
                if m.column != column:
                    continue
                if m.kind == NO_DATA:
                    what = f"no value: {m.text}"
                elif not m.trial:
                    what = f"identified model: {m.text}"
                elif m.trial != stem:
                    what = f"reference {stem_ids.get(m.trial, m.trial)}: {m.text}"
                else:
                    what = m.text
                rows.append(
                    {
                        "floor": str(floor),
                        "source": source,
                        "column": column,
                        "kind": m.kind,
                        "what": what,
                    }
                )
    return rows


def note_links(notes: Sequence[Note], trials: Sequence[TrialResult]) -> dict[str, str]:
    """Note letter -> link from the day's page: the flag on its trial's page, the
    trial's marked cells for a cell without a value, the model's flags."""
    by_stem = {r.outcome.stem: r for r in trials}
    out = {}
    for n in notes:
        r = by_stem.get(n.trial)
        if r is None:
            out[n.letter] = f"#{MODEL_FLAGS_ANCHOR}"
            continue
        anchor = None if n.no_data else flag_anchor(r, n.text)
        out[n.letter] = f"trials/{n.trial}.html#{anchor or MARKS_ANCHOR}"
    return out
