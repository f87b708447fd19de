"""Faults that only the physics can catch (issue 20, part 2), for the fault suite: the
records against the data, a record that ends before its excitation, the controller's
and the table's topics missing, events against the data.

Each case rewrites one trial's valid file (a copy of the base day's LQR trial, or of
its modified bang-bang trial: :attr:`~tests.builders.faults.FaultCase.source`) record
by record, like the cases of :mod:`tests.builders.faults`, and says what the run must
report. These flags carry measured numbers (a fitted gain scale, a residual), so the
cases name the flag's exact beginning and the words that say what is wrong
(:attr:`~tests.builders.faults.Expect.contains`), and the Table 1 cells it must mark
on the experiment's and the simulation's rows; every cell that differs from the clean
trial's is checked to be marked as in every case.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from tests.builders.faults import (
    MBB,
    Expect,
    FaultCase,
)
from tests.builders.raw_files import Message, RawContent, read_raw, rewrite, write_raw

#: The cells every trial-wide flag must mark (experiment and simulation rows alike).
_TRIAL_WIDE = ((3, "peak_abs_acc_g"), (3, "peak_rel_disp_cm"), (1, "peak_control_force_kN"))
#: The simulated cells a model- or record-wide flag must mark.
_SIM = ((1, "peak_control_force_kN"), (3, "peak_abs_acc_g"), (2, "peak_rel_disp_cm"))


def _cells(kind: str, cells: tuple[tuple[int, str], ...]) -> tuple[tuple[int, str, str], ...]:
    return tuple((floor, col, kind) for floor, col in cells)


def _edit_json_list(record: str, key: str, factor: float) -> Callable[[RawContent], None]:
    def edit(c: RawContent) -> None:
        values = json.loads(c.metadata[record][key])
        c.metadata[record][key] = json.dumps([float(v) * factor for v in values])

    return edit


# ------------------------------------------------------------------ controller


def _controller_fault(
    edit: Callable[[RawContent], None], *contains: str
) -> Callable[[Path], Expect]:
    """A case whose ``edit`` makes the ``controller`` record wrong: a
    ``controller_record`` flag holding ``contains``, marking the simulated cells."""

    def make(p: Path) -> Expect:
        rewrite(p, edit)
        return Expect(p.stem, contains=contains, sim_marks=_cells("controller_record", _SIM))

    return make


def _record_from_another_trial(c: RawContent) -> None:
    """The controller record copied from another trial: the committed day's LQR trial
    under the stand-in record, designed for another peak force (1.0 kN, against the
    El Centro trials' 0.861) on the committed day's own identified model: its gains
    are 0.87-1.12 times the base day's (the fit: 1.077). Not the committed day's El
    Centro LQR trial: that one is the same design on the same rig (the same config,
    since the day was rebuilt under the paper's formulation), its gains differing
    only through the longer identification run, by a fitted 1.040, within the
    check's 5 % (``GAIN_SCALE_TOL``)."""
    root = Path(__file__).resolve().parents[2]
    other = read_raw(root / "raw" / "2026-12-12" / "07-corralitos-lqr.mcap")
    c.metadata["controller"] = dict(other.metadata["controller"])


def _alpha_x1_5(c: RawContent) -> None:
    md = c.metadata["controller"]
    md["alpha"] = repr(float(md["alpha"]) * 1.5)


_FORCE_CMD_FLAG = "controller_record /controller/force_cmd ("


# ------------------------------------------------------------------ rig record


def _masses_one_trial(p: Path) -> Expect:
    """One trial's rig record with masses 10 % above the day's."""
    rewrite(p, _edit_json_list("rig", "floor_masses_kg", 1.1))
    return Expect(
        p.stem,
        contains=("rig_record - the rig record differs from the day's", "floor_masses_kg ("),
        marks=_cells("rig_record", _TRIAL_WIDE),
        sim_marks=_cells("rig_record", _SIM),
    )


def _tendon_angle_one_trial(p: Path) -> Expect:
    """One trial's rig record with the tendon angle 30 degrees instead of 36: the load
    cells' horizontal force comes out cos 30 / cos 36 = 1.07 times too large."""

    def edit(c: RawContent) -> None:
        c.metadata["rig"]["tendon_angle_deg"] = "30.0"

    rewrite(p, edit)
    return Expect(
        p.stem,
        contains=(
            "rig_record - the rig record differs from the day's",
            "tendon_angle_deg 30.0 (the day's: 36.0)",
        ),
        marks=_cells("rig_record", _TRIAL_WIDE),
        sim_marks=_cells("rig_record", _SIM),
    )


# ------------------------------------------------------------------- the record's end


def _cut_completed(p: Path) -> Expect:
    """Everything after 0.5 s dropped, the file closed properly (trial_end completed)."""
    c = read_raw(p)
    cut_ns = c.start_ns() + 500_000_000
    c.messages = [m for m in c.messages if m.log_time < cut_ns]
    write_raw(c, p)
    return Expect(
        p.stem,
        contains=("truncated - the record ends at 0.", "(trial_end status 'completed')"),
        marks=_cells("truncated", _TRIAL_WIDE),
        sim_marks=_cells("truncated", _SIM),
    )


# ------------------------------------------------------------------- missing topics


def _drop_topic(topic: str, why: str) -> Callable[[Path], Expect]:
    def make(p: Path) -> Expect:
        def edit(c: RawContent) -> None:
            del c.channels[topic]
            c.messages = [m for m in c.messages if m.topic != topic]

        rewrite(p, edit)
        return Expect(p.stem, contains=(f"missing_topic {topic} - not in the file: {why}",))

    return make


# ----------------------------------------------------------------------- events


def _event(c: RawContent, t_ns: int, event: str) -> Message:
    return Message("/events", t_ns, payload=json.dumps({"event": event, "text": ""}).encode())


def _stop_before_start(p: Path) -> Expect:
    """A stop event 0.5 s before the start event."""

    def edit(c: RawContent) -> None:
        start = c.start_ns()
        c.messages.insert(0, _event(c, start - 500_000_000, "stop"))

    rewrite(p, edit)
    return Expect(
        p.stem,
        contains=("event_order /events - a stop event at -0.500 s, before the start event",),
        marks=_cells("event_order", _TRIAL_WIDE),
    )


def _late_start(p: Path) -> Expect:
    """The start event written 2 s late, into the shaking: the quiet window is not
    quiet."""

    def edit(c: RawContent) -> None:
        for m in c.messages:
            if m.topic == "/events" and json.loads(m.payload)["event"] == "start":
                m.log_time += 2_000_000_000

    rewrite(p, edit)
    return Expect(
        p.stem,
        contains=("event_order /events at ", "in the quiet window before the start event"),
        marks=_cells("event_order", _TRIAL_WIDE),
    )


#: The record cases, in docs/faults.md's order ("Records against the data").
RECORD_CASES: tuple[FaultCase, ...] = (
    FaultCase("controller_gains_scaled", "controller_record (the gains)",
              _controller_fault(_edit_json_list("controller", "gain_K", 1.3), _FORCE_CMD_FLAG,
                                "reproduce /controller/force_cmd only as 0.7",
                                "the record's gains are not the controller's")),
    FaultCase("controller_record_from_another_trial", "controller_record (the gains)",
              _controller_fault(_record_from_another_trial, _FORCE_CMD_FLAG,
                                "the record's gains are not the controller's")),
    FaultCase("controller_alpha_wrong", "controller_record (alpha)",
              _controller_fault(_alpha_x1_5, _FORCE_CMD_FLAG,
                                "the record's alpha or law is not the controller's"),
              source=MBB),
    FaultCase("controller_switching_row_scaled", "controller_record (the switching row)",
              _controller_fault(_edit_json_list("controller", "switching_row", 1.3),
                                "controller_record /controller/switching (",
                                "the record's switching_row are not the controller's"),
              source=MBB),
    FaultCase("rig_masses_one_trial", "rig_record (against the day's)", _masses_one_trial),
    FaultCase("rig_tendon_angle_one_trial", "rig_record (against the day's)",
              _tendon_angle_one_trial),
    FaultCase("truncated_completed", "truncated", _cut_completed),
    FaultCase("missing_table_drive", "missing_topic",
              _drop_topic("/table/drive", "the record's end is not checked against the "
                          "drive")),
    FaultCase("missing_force_cmd", "missing_topic",
              _drop_topic("/controller/force_cmd", "loop-health command-against-force and "
                          "quiet-window command values null; the controller record is not "
                          "checked")),
    FaultCase("missing_switching", "missing_topic",
              _drop_topic("/controller/switching", "the switching row is not checked"),
              source=MBB),
    FaultCase("stop_before_start", "event_order", _stop_before_start),
    FaultCase("late_start_event", "event_order", _late_start),
)  # fmt: skip
