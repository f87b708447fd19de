"""A trial's records against its own data, at ingest (pipeline.ingest.record_checks):
the controller's and the table's topics missing, a stop event before the start, a
late start event, a record that ends before its excitation, on synthetic trials
(tests/builders/raw_files.py: their table drive ends 0.6 s before the record, their
controller commands what their record's law gives on their DAQ motion)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline.data import FlagKind
from pipeline.ingest import read_trial
from pipeline.ingest.record_checks import TRUNCATED_DRIVE_FRACTION, record_check_flags
from tests.builders.raw_files import Message, RawContent, rewrite, write_raw_trial

NEW_KINDS = {
    FlagKind.MISSING_TOPIC,
    FlagKind.EVENT_ORDER,
    FlagKind.TRUNCATED,
    FlagKind.CONTROLLER_RECORD,
}


def _new(path: Path) -> list[str]:
    return [str(f) for f in read_trial(path).flags if f.kind in NEW_KINDS]


@pytest.mark.parametrize("law", ["lqr", "modified_bang_bang", "none"])
def test_a_consistent_trial_raises_none(tmp_path: Path, law: str) -> None:
    p = tmp_path / "01-t.mcap"
    write_raw_trial(p, control_law=law)
    assert _new(p) == []
    assert record_check_flags(read_trial(p)) == ()


def test_missing_controller_and_table_topics(tmp_path: Path) -> None:
    p = tmp_path / "01-t.mcap"
    omit = ["/controller/force_cmd", "/controller/switching", "/table/drive"]
    write_raw_trial(p, control_law="modified_bang_bang", omit_topics=omit)
    assert _new(p) == [
        "missing_topic /controller/force_cmd - not in the file: loop-health "
        "command-against-force and quiet-window command values null; the controller "
        "record is not checked",
        "missing_topic /controller/switching - not in the file: the switching row is not checked",
        "missing_topic /table/drive - not in the file: the record's end is not checked "
        "against the drive",
    ]


def _events(c: RawContent) -> list[Message]:
    return [m for m in c.messages if m.topic == "/events"]


def test_a_stop_event_before_the_start(tmp_path: Path) -> None:
    p = tmp_path / "01-t.mcap"
    write_raw_trial(p, control_law="lqr")

    def edit(c: RawContent) -> None:
        start = c.start_ns()
        stop = json.dumps({"event": "stop", "text": ""}).encode()
        c.messages.insert(0, Message("/events", start - 250_000_000, payload=stop))

    rewrite(p, edit)
    assert _new(p) == ["event_order /events - a stop event at -0.250 s, before the start event"]


def test_a_late_start_event_puts_shaking_in_the_quiet_window(tmp_path: Path) -> None:
    p = tmp_path / "01-t.mcap"
    write_raw_trial(p, control_law="lqr")

    def edit(c: RawContent) -> None:
        for m in _events(c):
            if json.loads(m.payload)["event"] == "start":
                m.log_time += 1_000_000_000

    rewrite(p, edit)
    (flag,) = [f for f in read_trial(p).flags if f.kind == FlagKind.EVENT_ORDER]
    assert flag.topic == "/events" and flag.t_end_s == 0.0
    assert dict(flag.values)["pre_start_drive_fraction"] > 0.5
    assert flag.detail.endswith("(limit 5 %): the start event is late")


def test_a_record_cut_short_with_status_completed_is_truncated(tmp_path: Path) -> None:
    p = tmp_path / "01-t.mcap"
    write_raw_trial(p, control_law="lqr", duration_s=3.0)

    def edit(c: RawContent) -> None:
        cut = c.start_ns() + 1_000_000_000
        c.messages = [m for m in c.messages if m.log_time < cut]

    rewrite(p, edit)
    trial = read_trial(p)
    assert trial.status == "completed"
    (flag,) = [f for f in trial.flags if f.kind == FlagKind.TRUNCATED]
    values = dict(flag.values)
    assert values["tail_drive_fraction"] > TRUNCATED_DRIVE_FRACTION
    assert values["end_s"] == pytest.approx(trial.t_s[-1])
    assert str(flag).startswith(f"truncated - the record ends at {trial.t_s[-1]:.3f} s")
    assert str(flag).endswith("(trial_end status 'completed')")
