"""A trial's records checked against its own data, at ingest.

Each check returns :class:`~pipeline.data.QualityFlag` s with their numbers:

* ``missing_topic``: a topic the trial's kind needs is not in the file:
  ``/controller/force_cmd`` (every controlled trial), ``/controller/switching`` (the
  bang-bang laws), ``/table/drive`` (every trial that shakes the table). What they feed
  (the loop health's command-against-force and quiet-window values, the controller
  record's check, the truncation check) is null with this reason; no Table 1 value is
  computed from them, so the flag marks no cell.
* ``event_order``: a ``stop`` event before the ``start`` event, or the table shaking
  inside the quiet window before the start (a late start event: the offsets taken from
  that window are wrong); every cell of the trial is marked.
* ``controller_record``: the ``controller`` record re-evaluated on the controller's
  recorded inputs against ``/controller/force_cmd``
  (:func:`pipeline.physics.recorded_controller.controller_record_flags`); marks the
  simulated cells (the re-simulation runs the recorded law).
* ``truncated``: the record ends while the table is still being driven (the drive's
  largest magnitude over the record's last :data:`TAIL_S` above
  :data:`TRUNCATED_DRIVE_FRACTION` of its peak), or before the ``stop`` event, whatever
  ``trial_end`` says; every cell of the trial is marked.

The thresholds are fractions of the drive's own peak, so they hold for any record and
scale; measured on the clean committed day and the clean shear day: the drive's tail at
0.0 of its peak, and so its level before the start event (docs/outputs.md).
"""

from __future__ import annotations

import numpy as np

from pipeline.data import FlagKind, QualityFlag, Trial
from pipeline.formats.raw import EVENTS_TOPIC, FORCE_CMD_TOPIC, SWITCHING_TOPIC, TABLE_DRIVE_TOPIC
from pipeline.physics.recorded_controller import controller_record_flags

__all__ = [
    "QUIET_DRIVE_FRACTION",
    "TAIL_S",
    "TRUNCATED_DRIVE_FRACTION",
    "record_check_flags",
]

#: The record's last seconds over which the table drive must have died out.
TAIL_S = 0.5
#: ``truncated`` when the drive's largest magnitude over the last :data:`TAIL_S` of the
#: record exceeds this fraction of its peak.
TRUNCATED_DRIVE_FRACTION = 0.05
#: ``event_order`` when the drive's largest magnitude before the start event exceeds this
#: fraction of its peak (the quiet window is not quiet).
QUIET_DRIVE_FRACTION = 0.05
#: A ``stop`` event this close to the data's end (s) is not after it (one DAQ period of
#: rounding, with margin).
_STOP_SLACK_S = 0.01

_BANG_BANG_LAWS = ("bang_bang", "modified_bang_bang")


def missing_topic_flags(trial: Trial) -> list[QualityFlag]:
    """``missing_topic`` for the controller's and the table's topics the trial's kind
    needs and its file lacks."""
    law = trial.meta.control_law
    needed: list[tuple[str, str]] = []
    if law != "none":
        needed.append(
            (
                FORCE_CMD_TOPIC,
                "loop-health command-against-force and quiet-window command values null; "
                "the controller record is not checked",
            )
        )
    if law in _BANG_BANG_LAWS:
        needed.append((SWITCHING_TOPIC, "the switching row is not checked"))
    if trial.meta.kind != "actuator_identification":
        needed.append((TABLE_DRIVE_TOPIC, "the record's end is not checked against the drive"))
    return [
        QualityFlag(FlagKind.MISSING_TOPIC, topic, detail=f"not in the file: {why}")
        for topic, why in needed
        if topic not in trial.channels
    ]


def _drive(trial: Trial) -> tuple[np.ndarray, np.ndarray] | None:
    """The table drive's native ``(t_s, |drive|)`` (finite samples) and None without
    one or without motion."""
    ch = trial.channels.get(TABLE_DRIVE_TOPIC)
    if ch is None or ch.t_s.size == 0:
        return None
    mag = np.abs(np.asarray(ch.values_si, dtype=float))
    ok = np.isfinite(mag)
    if not ok.any() or float(mag[ok].max()) == 0.0:
        return None
    return np.asarray(ch.t_s, dtype=float)[ok], mag[ok]


def event_order_flags(trial: Trial) -> list[QualityFlag]:
    """``event_order``: a stop event before the start, or the drive moving before it."""
    flags: list[QualityFlag] = []
    early = [e.t_s for e in trial.events if e.event == "stop" and e.t_s < 0]
    if early:
        flags.append(
            QualityFlag(
                FlagKind.EVENT_ORDER,
                EVENTS_TOPIC,
                detail=f"a stop event at {early[0]:.3f} s, before the start event",
                values=(("stop_s", float(early[0])),),
            )
        )
    drive = _drive(trial)
    if drive is not None:
        t, mag = drive
        peak = float(mag.max())
        pre = mag[t < 0]
        ratio = float(pre.max()) / peak if pre.size else 0.0
        if ratio > QUIET_DRIVE_FRACTION:
            t_first = float(t[(t < 0) & (mag > QUIET_DRIVE_FRACTION * peak)][0])
            flags.append(
                QualityFlag(
                    FlagKind.EVENT_ORDER,
                    EVENTS_TOPIC,
                    t_start_s=t_first,
                    t_end_s=0.0,
                    detail=f"the table drive reaches {100 * ratio:.1f} % of its peak in the "
                    f"quiet window before the start event (limit "
                    f"{100 * QUIET_DRIVE_FRACTION:g} %): the start event is late",
                    values=(("pre_start_drive_fraction", ratio),),
                )
            )
    return flags


def truncated_flags(trial: Trial) -> list[QualityFlag]:
    """``truncated``: the record ends while the table is driven, or before its stop
    event."""
    if trial.t_s.size == 0:
        return []
    t_end = float(trial.t_s[-1])
    drive = _drive(trial)
    if drive is not None:
        t, mag = drive
        peak = float(mag.max())
        tail = mag[t >= float(t[-1]) - TAIL_S]
        ratio = float(tail.max()) / peak if tail.size else 0.0
        if ratio > TRUNCATED_DRIVE_FRACTION:
            return [
                QualityFlag(
                    FlagKind.TRUNCATED,
                    detail=f"the record ends at {t_end:.3f} s with the table drive at "
                    f"{100 * ratio:.1f} % of its peak over its last {TAIL_S:g} s (limit "
                    f"{100 * TRUNCATED_DRIVE_FRACTION:g} %): the excitation had not ended "
                    f"(trial_end status {trial.status!r})",
                    values=(("tail_drive_fraction", ratio), ("end_s", t_end)),
                )
            ]
    stops = [e.t_s for e in trial.events if e.event == "stop" and e.t_s >= 0]
    if stops and t_end < stops[0] - _STOP_SLACK_S:
        return [
            QualityFlag(
                FlagKind.TRUNCATED,
                detail=f"the record ends at {t_end:.3f} s, before its stop event at "
                f"{stops[0]:.3f} s (trial_end status {trial.status!r})",
                values=(("end_s", t_end), ("stop_s", float(stops[0]))),
            )
        ]
    return []


def record_check_flags(trial: Trial) -> tuple[QualityFlag, ...]:
    """Every check of this module on one ingested trial, in the module's order."""
    return (
        *missing_topic_flags(trial),
        *event_order_flags(trial),
        *truncated_flags(trial),
        *controller_record_flags(trial),
    )
