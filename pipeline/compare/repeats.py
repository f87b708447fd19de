"""Repeats: which earthquake trials are runs of one test, and Table 1's mean and spread.

A **repeat group** (docs/outputs.md, "Repeats") is the trials of one excitation block
(excitation and scale, :func:`~pipeline.compare.peaks.same_block`) that ran the same
test: those whose ``trial`` record carries ``repeat_of`` (docs/raw-format.md) are
grouped by its value; a trial without it is a group of its own
(:func:`~pipeline.compare.peaks.repeat_key`: runs are grouped only where the records say
so, never by their likeness). Names are never read.

The baseline of a block's reductions is the mean response of its uncontrolled group
(:func:`~pipeline.compare.peaks.reference_group`: the first in run order); Table 1's row of a group
(:func:`repeat_means`) holds each value's mean over the group's trials, its sample
standard deviation (``ddof = 1``, ``<value>_sd``) and ``n_runs``; a simulated value's
interval is the mean of the trials' interval ends (the model's error is common to the
repeats: they are re-simulated with the same model draws, so it does not average down).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from pipeline.compare.marks import CellMark
from pipeline.compare.peaks import (
    FLAGS_COLUMN,
    INTERVAL_VALUES,
    PEAK_AND_RMS_COLUMNS,
    TABLE1_INTERVAL_COLUMNS,
    earthquake_trials,
    repeat_groups,
)
from pipeline.data import DayReportInput
from pipeline.formats.outputs import cell_flags_text, parse_cell_flags

__all__ = ["REPEAT_COLUMNS", "baseline_records", "repeat_marks", "repeat_means", "table1_groups"]

#: The columns :func:`repeat_means` appends to Table 1 (docs/outputs.md): the group's
#: number of trials, their stems (``;``-separated, run order) and each value's sample
#: standard deviation over them.
REPEAT_COLUMNS: tuple[str, ...] = (
    "n_runs",
    "run_stems",
    *(f"{v}_sd" for v in INTERVAL_VALUES),
)


def baseline_records(
    records: Sequence[Sequence[Mapping[str, object]]],
) -> dict[tuple[object, object], dict[str, float]]:
    """The baseline of a block's reductions from its reference trials' peak records
    (:func:`~pipeline.compare.peaks.peak_records` of each): per ``(floor, source)`` the
    mean over the trials of each of :data:`~pipeline.compare.peaks.PEAK_AND_RMS_COLUMNS`
    (finite values only; one trial's values as they are)."""
    by_cell: dict[tuple[object, object], list[Mapping[str, object]]] = {}
    for recs in records:
        for rec in recs:
            by_cell.setdefault((rec["floor"], rec["source"]), []).append(rec)
    return {
        cell: {c: _mean_sd(np.array([x[c] for x in recs], dtype=float))[0]
               for c in PEAK_AND_RMS_COLUMNS}
        for cell, recs in by_cell.items()
    }  # fmt: skip


def _mean_sd(values: np.ndarray) -> tuple[float, float]:
    """Mean and sample standard deviation (``ddof = 1``) of the finite values (floats,
    in their order); NaN where there are none (mean) or fewer than two (s.d.)."""
    v = values[np.isfinite(values)]
    mean = float(v.mean()) if v.size else float("nan")
    return mean, float(v.std(ddof=1)) if v.size >= 2 else float("nan")


def repeat_means(per_trial: pd.DataFrame, groups: Sequence[Sequence[str]]) -> pd.DataFrame:
    """Table 1 with one row per (repeat group, floor, source) from the per-trial rows.

    ``per_trial``: :func:`pipeline.compare.tables.peaks_table`'s Table 1 columns (one
    row per trial, floor and source); ``groups``: the stems of each group, in Table 1's
    order. A group's row takes its first trial's identification columns, the mean of
    each value over the trials (finite values only, in the rows' order), the mean of
    the intervals' ends, the trials' marks (each once) and :data:`REPEAT_COLUMNS`; a
    group of one trial is that trial's row, with ``n_runs`` 1 and no standard
    deviations.
    """
    records = per_trial.to_dict("records")
    rows_of: dict[object, list[int]] = {}
    for i, rec in enumerate(records):
        rows_of.setdefault(rec["stem"], []).append(i)
    averaged = (*INTERVAL_VALUES, *TABLE1_INTERVAL_COLUMNS)
    values = {
        c: pd.to_numeric(per_trial[c], errors="coerce").to_numpy(dtype=float) for c in averaged
    }
    rows: list[dict[str, object]] = []
    for stems in groups:
        members = sorted({i for s in stems for i in rows_of.get(s, ())})
        for b in rows_of.get(stems[0], ()):
            base = records[b]
            same = [i for i in members if records[i]["floor"] == base["floor"]
                    and records[i]["source"] == base["source"]]  # fmt: skip
            row = dict(base)
            row["n_runs"] = len(stems)
            row["run_stems"] = ";".join(stems)
            for v in INTERVAL_VALUES:
                row[v], row[f"{v}_sd"] = _mean_sd(values[v][same])
            for c in TABLE1_INTERVAL_COLUMNS:
                row[c] = _mean_sd(values[c][same])[0]
            entries = [e for i in same for e in parse_cell_flags(records[i][FLAGS_COLUMN])]
            row[FLAGS_COLUMN] = cell_flags_text(entries)
            rows.append(row)
    out = pd.DataFrame(rows, columns=[*per_trial.columns, *REPEAT_COLUMNS])
    # rows built from dicts lose the per-trial columns' dtypes (an order column of
    # integers with gaps came back as floats: "3.0" in table1.csv)
    out = out.astype({c: per_trial[c].dtype for c in per_trial.columns})
    out["n_runs"] = out["n_runs"].astype("int64")
    for c in REPEAT_COLUMNS[2:]:
        out[c] = out[c].astype("float64")
    return out.reset_index(drop=True)


def table1_groups(day: DayReportInput) -> list[tuple[str, ...]]:
    """The stems of Table 1's repeat groups, in Table 1's order (every earthquake trial
    Table 1 lists, :func:`~pipeline.compare.peaks.earthquake_trials` with the failed)."""
    return [
        tuple(r.outcome.stem for r in g)
        for g in repeat_groups(earthquake_trials(day, with_failed=True))
    ]


def repeat_marks(
    marks: Mapping[tuple[str, int, str], Sequence[CellMark]], groups: Sequence[Sequence[str]]
) -> dict[tuple[str, int, str], tuple[CellMark, ...]]:
    """Table 1's marks keyed by the group's first stem: every trial's of the group, a
    mark that several runs carry (the same column, kind and text) once, as the first
    run with it has it (the layout shows one row per group; each run's page its own)."""
    out = {key: tuple(m) for key, m in marks.items()}
    for stems in groups:
        if len(stems) < 2:
            continue
        keys = {(f, src) for (s, f, src) in marks if s in stems}
        for f, src in keys:
            merged: dict[tuple[str, str, str], CellMark] = {}
            for m in (m for s in stems for m in marks.get((s, f, src), ())):
                merged.setdefault((m.column, m.kind, m.text), m)
            out[(stems[0], f, src)] = tuple(merged.values())
    return out
