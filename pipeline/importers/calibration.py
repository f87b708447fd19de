"""Calibrations kept outside the channel map (docs/import.md): a calibration sheet, a
CSV file of channel (and optionally trial or date) -> sensitivity, offset, range, ADC
bits and anti-alias filter, and the calibrations of an earlier raw day, taken from its
raw files' channel metadata.

:func:`read_calibration_sheet` reads a sheet into :class:`CalibrationRow` s;
:func:`raw_day_calibrations` reads an earlier day's; :func:`calibration_for` picks the
keys of one channel of one trial (rows for every trial first, then the latest dated
row on or before the trial's date, then the trial's own rows). Errors are
:class:`~pipeline.config.ConfigError` naming the sheet, its line and the column.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.config import ConfigError

__all__ = [
    "CALIBRATION_KEYS",
    "EXTRA_KEYS",
    "CalibrationRow",
    "calibration_for",
    "raw_day_calibrations",
    "read_calibration_sheet",
]

#: The channel keys a sheet may give (columns), with their types.
CALIBRATION_KEYS: Mapping[str, type] = {
    "sensitivity": float,
    "offset_v": float,
    "range_v": float,
    "adc_bits": int,
    "lowpass_hz": float,
    "lowpass_order": int,
    "unit": str,
    "direction": str,
    # a velocity channel's analog chain (docs/raw-format.md)
    "chain_lowpass_hz": float,
    "chain_lowpass_order": int,
    "differentiator_hz": float,
}
#: The keys of :data:`CALIBRATION_KEYS` a channel table has no key of its own for: they
#: go to its ``extra`` table.
EXTRA_KEYS = ("chain_lowpass_hz", "chain_lowpass_order", "differentiator_hz")
#: Columns that say which rows apply: ``channel`` (required), ``trial`` (the trial's
#: sequence number, ``trial_id`` or raw file name), ``date`` (valid from, ISO date).
_SELECT = ("channel", "trial", "date")


@dataclass(frozen=True)
class CalibrationRow:
    """One row of a sheet: the channel, the trial or date it applies to (``""``: every
    trial), its keys, and where it came from (``sheet.csv line 4``)."""

    channel: str
    trial: str
    date: str
    keys: Mapping[str, Any]
    where: str


def read_calibration_sheet(path: Path) -> tuple[CalibrationRow, ...]:
    """The rows of a calibration sheet (CSV, ``,`` or ``;`` separated, a header line of
    column names; empty cells are keys not given)."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ConfigError(f"calibration sheet {path}: cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"calibration sheet {path}: is not UTF-8 text") from None
    first = text.splitlines()[0] if text.strip() else ""
    sep = ";" if first.count(";") > first.count(",") else ","
    reader = csv.reader(io.StringIO(text), delimiter=sep)
    header = [h.strip() for h in next(reader, [])]
    unknown = [h for h in header if h not in CALIBRATION_KEYS and h not in _SELECT]
    if "channel" not in header or unknown:
        raise ConfigError(
            f"calibration sheet {path} line 1: "
            + (f"unknown column {unknown[0]!r}" if unknown else "no 'channel' column")
            + f" (columns: {', '.join((*_SELECT, *CALIBRATION_KEYS))})"
        )
    rows = []
    for line_no, cells in enumerate(reader, start=2):
        if not any(c.strip() for c in cells):
            continue
        where = f"calibration sheet {path} line {line_no}"
        if len(cells) > len(header):
            raise ConfigError(f"{where}: {len(cells)} cells, the header has {len(header)}")
        row = {h: c.strip() for h, c in zip(header, cells, strict=False)}
        keys = {k: _value(v, k, where) for k, v in row.items() if k in CALIBRATION_KEYS and v}
        rows.append(
            CalibrationRow(row["channel"], row.get("trial", ""), row.get("date", ""), keys, where)
        )
    return tuple(rows)


def _value(text: str, key: str, where: str) -> Any:
    kind = CALIBRATION_KEYS[key]
    if kind is str:
        return text
    try:
        value = kind(text.replace(",", ".") if kind is float else text)
    except ValueError:
        what = "an integer" if kind is int else "a number"
        raise ConfigError(f"{where} {key}: {text!r} is not {what}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{where} {key}: must be finite, got {text!r}")
    return value


def raw_day_calibrations(folder: Path) -> tuple[CalibrationRow, ...]:
    """The calibrations of an earlier raw day: every DAQ channel's keys in the channel
    metadata of the day's last raw file (its latest calibration)."""
    from mcap.reader import make_reader

    from pipeline.formats.raw import DAQ_PREFIX

    files = sorted(folder.glob("*.mcap")) if folder.is_dir() else []
    if not files:
        raise ConfigError(f"calibration_from: {folder} is not a raw day folder (no .mcap files)")
    with open(files[-1], "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        raise ConfigError(f"calibration_from: {files[-1]} has no summary section to read")
    rows = []
    for ch in summary.channels.values():
        if not ch.topic.startswith(DAQ_PREFIX):
            continue
        where = f"{files[-1]} {ch.topic}"
        keys = {k: _value(v, k, where) for k, v in ch.metadata.items() if k in CALIBRATION_KEYS}
        rows.append(CalibrationRow(ch.topic[len(DAQ_PREFIX) :], "", "", keys, where))
    return tuple(rows)


def calibration_for(
    rows: Sequence[CalibrationRow], channel: str, trial: Sequence[str], date: str
) -> dict[str, Any]:
    """The keys of ``channel`` for a trial known by ``trial`` (its sequence number,
    ``trial_id``, raw file name) on ``date`` (ISO ``YYYY-MM-DD``): rows for every trial,
    then the latest dated row on or before ``date``, then the trial's own rows; as a
    channel table (:data:`EXTRA_KEYS` in its ``extra`` table)."""
    mine = [r for r in rows if r.channel == channel]
    out: dict[str, Any] = {}
    for r in mine:
        if not r.trial and not r.date:
            out.update(r.keys)
    dated = sorted((r for r in mine if r.date and not r.trial and r.date <= date),
                   key=lambda r: r.date)  # fmt: skip
    for r in dated:
        out.update(r.keys)
    for r in mine:
        if r.trial and r.trial in trial:
            out.update(r.keys)
    extra = {k: out.pop(k) for k in EXTRA_KEYS if k in out}
    return out | ({"extra": extra} if extra else {})
