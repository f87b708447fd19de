"""Which flag marks which Table 1 cell, and which cells the data cannot support.

See :func:`table1_marks`; the rules are in docs/outputs.md ("Marks in Table 1").
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from pipeline.compare.peaks import (
    SOURCES,
    day_control_floor,
    default_n_floors,
    earthquake_trials,
    finite_samples,
    last_day_cached,
    no_reference_reason,
    reference_group,
    source_signals,
)
from pipeline.data import DayReportInput, FlagKind, QualityFlag, TrialResult
from pipeline.formats.outputs import NO_DATA
from pipeline.response import response_rows

#: Table 1's value columns, in order: the peaks, then the reductions.
PEAK_COLUMNS: tuple[str, ...] = ("peak_rel_disp_cm", "peak_abs_acc_g", "peak_control_force_kN")
REDUCTION_OF: dict[str, str] = {
    "disp_reduction_pct": "peak_rel_disp_cm",
    "acc_reduction_pct": "peak_abs_acc_g",
}
VALUE_COLUMNS: tuple[str, ...] = (*PEAK_COLUMNS, *REDUCTION_OF)

#: Flag kinds that mark no cell: a block received twice with the same content (the
#: first copy is kept; the data are whole).
NO_MARK_KINDS: frozenset[FlagKind] = frozenset(
    {FlagKind.DUPLICATE_BLOCKS, FlagKind.REFERENCE_CHOICE}
)
#: Flag kinds on a trial the model was identified from that say nothing about the
#: model (not faults): they do not spread to the day's simulated cells.
_NOT_MODEL_KINDS: frozenset[FlagKind] = frozenset({FlagKind.MODEL_ESTIMATE})

#: ``(source, column, floor)`` of a peak cell; ``floor`` None: every floor.
Cell = tuple[str, str, int | None]

_ALL_PEAKS: frozenset[Cell] = frozenset((s, c, None) for s in SOURCES for c in PEAK_COLUMNS)
_SIM_PEAKS: frozenset[Cell] = frozenset(("sim", c, None) for c in PEAK_COLUMNS)
_DAQ_MOTION = re.compile(r"^/daq/(base|floor(\d+))_(disp|acc)$")
_DAQ_TENDON = re.compile(r"^/daq/tendon\d+_force$")
_SIM_SIGNAL = re.compile(r"^/sim/(?:floor(\d+)/(rel_disp_cm|abs_acc_g)|control_force_kN)$")
_SIM_COLUMN = {"rel_disp_cm": "peak_rel_disp_cm", "abs_acc_g": "peak_abs_acc_g"}
#: Topics no Table 1 value is computed from (velocity channels, the actuator's
#: command and piston, the controller's and the table's own topics).
_UNUSED_PREFIXES = ("/daq/", "/controller/", "/table/")


@dataclass(frozen=True)
class CellMark:
    """A mark on one Table 1 cell: the flag's kind (or :data:`NO_DATA`), its text (or
    the reason there is no value), and the trial the flag belongs to (``""``: the day's
    model)."""

    column: str
    kind: str
    text: str
    trial: str = ""

    @property
    def entry(self) -> tuple[str, str]:
        """``(column, kind)`` as ``table1.csv``'s ``flags`` column writes it."""
        kind = f"{NO_DATA}:{self.text}" if self.kind == NO_DATA else self.kind
        return self.column, kind


def acc_feeds_disp(result: TrialResult) -> bool:
    """Whether the trial's relative displacement is an estimate that uses the
    accelerometers: the Kalman smoother's (``Kinematics.displacement_estimates_m``
    holds it under a ``kalman`` key, equal to ``rel_disp_m``) rather than the
    transducers' difference."""
    k = result.kinematics
    if k is None:
        return False
    estimates = getattr(k, "displacement_estimates_m", None) or {}
    return any(
        "kalman" in str(name)
        and np.shape(d) == np.shape(k.rel_disp_m)
        and np.array_equal(np.asarray(d), np.asarray(k.rel_disp_m), equal_nan=True)
        for name, d in estimates.items()
    )


def topic_cells(topic: str, acc_in_disp: bool = False) -> frozenset[Cell] | None:
    """The peak cells computed from ``topic``; None for a topic unknown here (its flag
    then marks the whole trial).

    ``/daq/floor<i>_disp``: the experiment's displacement of floor i (``base_disp``:
    of every floor); ``/daq/floor<i>_acc``: its acceleration (and displacement when
    ``acc_in_disp``); ``/daq/base_acc``: every simulated cell (the simulation's input;
    the experiment's displacements too when ``acc_in_disp``); ``/daq/tendon<j>_force``:
    the experiment's control force; ``/sim/...``: that simulated signal; ``/model/...``:
    every simulated cell; other ``/daq/``, ``/controller/`` and ``/table/`` topics: none.
    """
    m = _DAQ_MOTION.match(topic)
    if m:
        floor = int(m.group(2)) if m.group(2) else None
        if m.group(3) == "disp":
            return frozenset({("exp", "peak_rel_disp_cm", floor)})
        cells = {("exp", "peak_rel_disp_cm", floor)} if acc_in_disp else set()
        cells |= _SIM_PEAKS if floor is None else {("exp", "peak_abs_acc_g", floor)}
        return frozenset(cells)
    if _DAQ_TENDON.match(topic):
        return frozenset({("exp", "peak_control_force_kN", None)})
    m = _SIM_SIGNAL.match(topic)
    if m:
        if m.group(1) is None:
            return frozenset({("sim", "peak_control_force_kN", None)})
        return frozenset({("sim", _SIM_COLUMN[m.group(2)], int(m.group(1)))})
    if topic.startswith("/model/"):
        return _SIM_PEAKS
    if topic.startswith(_UNUSED_PREFIXES):
        return frozenset()
    return None


def flag_cells(flag: QualityFlag, acc_in_disp: bool = False) -> frozenset[Cell]:
    """The peak cells a flag marks (:func:`topic_cells` of its topic; the whole
    trial for a flag without a topic, e.g. ``limit_cycle``, ``cut_off``, ``truncated``;
    none for :data:`NO_MARK_KINDS`; the simulated cells for ``low_margin``). A
    ``sensor_consistency`` flag marks both sensors of its place: the accelerometer and
    the displacement transducer; a ``kalman_innovation`` flag (on a floor's
    displacement) the floor's accelerometer too; a ``resim_error`` flag the experiment's
    cell beside the simulated one (the disagreement cannot say which side is wrong); a
    ``controller_record`` flag every simulated cell (the re-simulation runs the recorded
    law)."""
    if flag.kind in NO_MARK_KINDS:
        return frozenset()
    if flag.kind == FlagKind.LOW_MARGIN:
        # the measured response of a loop with small margins is what it is (a loop that
        # does oscillate is ``limit_cycle``); its simulation is as sensitive to the
        # model's errors as the loop's sensitivity peak says
        return _SIM_PEAKS
    if not flag.topic:
        return _ALL_PEAKS
    if flag.kind == FlagKind.CONTROLLER_RECORD:
        return _SIM_PEAKS  # the re-simulation runs the recorded law
    cells = topic_cells(flag.topic, acc_in_disp)
    if cells is None:
        return _ALL_PEAKS
    if flag.kind == FlagKind.SENSOR_CONSISTENCY and flag.topic.endswith("_acc"):
        partner = topic_cells(flag.topic[: -len("_acc")] + "_disp", acc_in_disp) or frozenset()
        cells = cells | partner
    if flag.kind == FlagKind.KALMAN_INNOVATION and flag.topic.endswith("_disp"):
        partner = topic_cells(flag.topic[: -len("_disp")] + "_acc", acc_in_disp) or frozenset()
        cells = cells | partner
    if flag.kind == FlagKind.RESIM_ERROR:  # either side may be the wrong one
        cells = cells | {("exp", column, floor) for _source, column, floor in cells}
    return cells


def _peak_marks(day: DayReportInput, r: TrialResult) -> dict[Cell, list[CellMark]]:
    """The flag marks on a trial's peak cells, keyed ``(source, column, floor)`` with
    floor None for marks on every floor."""
    acc_in_disp = acc_feeds_disp(r)
    marks: dict[Cell, list[CellMark]] = {}
    flags = [(f, str(f), r.outcome.stem, flag_cells(f, acc_in_disp)) for f in r.flags]
    if day.model is not None:
        flags += [(f, f"model: {f}", "", flag_cells(f)) for f in day.model.flags]
    flags += model_source_marks(day, r)
    for f, text, trial, cells in flags:
        for source, column, floor in sorted(cells, key=str):
            m = CellMark(column, f.kind, text, trial)
            marks.setdefault((source, column, floor), []).append(m)
    return marks


def model_source_marks(
    day: DayReportInput, r: TrialResult
) -> list[tuple[QualityFlag, str, str, frozenset[Cell]]]:
    """The flags of the trials the day's model was identified from
    (``IdentifiedModel.source_trials``), as ``(flag, text, trial, cells)`` marking
    every simulated cell of ``r``: what is wrong in an identification run's data is
    wrong in the model every re-simulation runs. The model's own fit flags (topics
    ``/model/...``) are not repeated (they are the day's model flags), nor flags that
    mark nothing or say nothing about the model (:data:`_NOT_MODEL_KINDS`)."""
    if day.model is None:
        return []
    sources = set(day.model.source_trials)
    out: list[tuple[QualityFlag, str, str, frozenset[Cell]]] = []
    for q in day.trials:
        stem = q.outcome.stem
        if q is r or stem not in sources:
            continue
        for f in q.flags:
            if f.kind in _NOT_MODEL_KINDS or (f.topic or "").startswith("/model/"):
                continue
            if flag_cells(f):
                out.append((f, f"model from {stem}: {f}", stem, _SIM_PEAKS))
    return out


def _marks_at(
    marks: dict[Cell, list[CellMark]], source: str, column: str, floor: int
) -> list[CellMark]:
    out = [*marks.get((source, column, None), ()), *marks.get((source, column, floor), ())]
    return list(dict.fromkeys(out))


def _signal_of(r: TrialResult, source: str, column: str, floor: int) -> np.ndarray | None:
    sig = source_signals(r, source)
    if sig is None:
        return None
    t, disp, acc, force = sig
    v = {"peak_rel_disp_cm": disp, "peak_abs_acc_g": acc}.get(column)
    v = force if v is None else np.asarray(v)[:, floor - 1]
    return np.asarray(v, dtype=float)[response_rows(t)]


def _failure(r: TrialResult) -> str:
    error = r.outcome.error.split(":", 1)[0].strip() if r.outcome.error else ""
    return f"trial failed ({error})" if error else "trial failed"


def _no_data_reason(r: TrialResult, source: str, column: str, floor: int) -> str:
    """Why a peak cell cannot have a value (``""``: it can)."""
    obj = r.kinematics if source == "exp" else r.simulation
    if obj is None:
        if r.outcome.status != "processed" or source == "exp":
            return _failure(r)
        return "not re-simulated"
    if floor > obj.rel_disp_m.shape[1]:
        return f"no floor {floor} in the {'experiment' if source == 'exp' else 'simulation'}"
    v = _signal_of(r, source, column, floor)
    v = finite_samples(v) if v is not None else np.zeros(0)
    if v.size == 0:
        return "no valid samples after the start"
    if source == "exp" and float(np.ptp(v)) == 0.0:
        return "constant signal (no sensor output)"
    return ""


def _trial_cell_marks(
    day: DayReportInput, r: TrialResult, control_floor: int
) -> dict[tuple[int, str], dict[str, list[CellMark]]]:
    """``(floor, source) -> column -> marks`` of a trial's peak cells."""
    flag_marks = _peak_marks(day, r)
    n = r.kinematics.n_stories if r.kinematics is not None else default_n_floors(day)
    out: dict[tuple[int, str], dict[str, list[CellMark]]] = {}
    for source in SOURCES:
        for floor in range(1, n + 1):
            cols: dict[str, list[CellMark]] = {}
            for column in PEAK_COLUMNS:
                if column == "peak_control_force_kN" and floor != control_floor:
                    continue
                cell = _marks_at(flag_marks, source, column, floor)
                reason = _no_data_reason(r, source, column, floor)
                if reason:
                    cell.append(CellMark(column, NO_DATA, reason, r.outcome.stem))
                cols[column] = cell
            out[(floor, source)] = cols
    return out


def _reduction_marks(
    day: DayReportInput,
    r: TrialResult,
    own: dict[str, list[CellMark]],
    ref: TrialResult | None,
    ref_cells: dict[str, list[CellMark]] | None,
) -> dict[str, list[CellMark]]:
    """The marks of one row's reductions: its own peak's and its reference's (a
    reference's no-data reason names it; a flag's ``trial`` is the reference's stem),
    or no data without a reference."""
    out: dict[str, list[CellMark]] = {}
    for column, peak in REDUCTION_OF.items():
        if ref is None or ref_cells is None:
            reason = no_reference_reason(day, r)
            out[column] = [CellMark(column, NO_DATA, reason, r.outcome.stem)]
            continue
        assert ref.meta is not None
        marks = [CellMark(column, m.kind, m.text, m.trial) for m in own.get(peak, ())]
        for m in ref_cells.get(peak, ()):  # a flag's text stays: its trial says whose
            text = f"reference {ref.meta.trial_id}: {m.text}" if m.kind == NO_DATA else m.text
            marks.append(CellMark(column, m.kind, text, m.trial))
        out[column] = list(dict.fromkeys(marks))
    return out


def _baseline_cells(
    cells: list[dict[str, list[CellMark]] | None],
) -> dict[str, list[CellMark]] | None:
    """The marks of a reductions' baseline (the mean of the reference group's trials,
    :func:`~pipeline.compare.peaks.reference_group`) per peak column: one trial's as
    they are; of several, every trial's flags, or the first trial's no-data reason where
    no trial of the group has the value. None without a reference."""
    if not cells:
        return None
    if len(cells) == 1:
        return cells[0]
    got = [c or {} for c in cells]
    out: dict[str, list[CellMark]] = {}
    for column in dict.fromkeys(c for cell in got for c in cell):
        per = [cell.get(column, []) for cell in got]
        if all(any(m.kind == NO_DATA for m in marks) for marks in per):
            out[column] = per[0]
        else:
            out[column] = list(dict.fromkeys(m for p in per for m in p if m.kind != NO_DATA))
    return out


def _no_data_only(marks: list[CellMark]) -> list[CellMark]:
    """A cell without a value carries its reasons only."""
    reasons = [m for m in marks if m.kind == NO_DATA]
    return reasons or marks


@last_day_cached
def table1_marks(day: DayReportInput) -> dict[tuple[str, int, str], tuple[CellMark, ...]]:
    """The marks of every Table 1 row, keyed ``(stem, floor, source)``, in
    :data:`VALUE_COLUMNS` order.

    A peak cell is marked by every flag of its trial whose data it is computed from
    (:func:`flag_cells`), and by the day's model flags and the flags of the trials the
    model was identified from (:func:`model_source_marks`) on the ``sim`` rows; a
    reduction by the marks of its own peak and of its reference's (same floor and
    source). A cell the data cannot support gets a :data:`NO_DATA` mark with the
    reason (its trial failed, it was not re-simulated, its signal has no valid or
    only constant samples after the start, the reduction has no reference); its value
    is NaN, and it carries no other mark. Uncontrolled trials have no reductions,
    other floors than the control floor no force: those cells have no marks. Made
    once per day (:func:`~pipeline.compare.peaks.last_day_cached`).
    """
    control_floor = day_control_floor(day)
    trials = earthquake_trials(day, with_failed=True)
    peaks = {id(r): _trial_cell_marks(day, r, control_floor) for r in trials}
    out: dict[tuple[str, int, str], tuple[CellMark, ...]] = {}
    for r in trials:
        refs = reference_group(day, r)
        ref = refs[0] if refs else None
        controlled = r.meta is not None and r.meta.control_law != "none"
        for (floor, source), cols in peaks[id(r)].items():
            cells = dict(cols)
            if controlled:
                ref_cells = _baseline_cells([peaks[id(q)].get((floor, source)) for q in refs])
                cells.update(_reduction_marks(day, r, cols, ref, ref_cells))
            marks = [m for c in VALUE_COLUMNS for m in _no_data_only(cells.get(c, []))]
            out[(r.outcome.stem, floor, source)] = tuple(marks)
    return out
