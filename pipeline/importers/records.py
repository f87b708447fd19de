"""Metadata record values as the raw format writes them (docs/import.md): TOML values
as strings (:func:`record_strings`, :func:`value_string`) and ISO 8601 lab-clock times
to the ns (:func:`parse_iso_ns`)."""

from __future__ import annotations

import datetime as dt
import json
import re
from collections.abc import Mapping
from typing import Any

__all__ = ["parse_iso_ns", "record_strings", "value_string"]

_ISO = re.compile(r"^(\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}:\d{2})(?:\.(\d{1,9}))?(Z|[+-]\d{2}:?\d{2})$")


def parse_iso_ns(text: str) -> int:
    """ns since the Unix epoch of an ISO 8601 time with a zone (``Z`` or ``+hh:mm``)
    and up to 9 decimals (``2026-12-12T10:15:01.447283123Z``)."""
    m = _ISO.match(text.strip())
    if not m:
        raise ValueError(
            f"{text!r} is not an ISO 8601 time with a zone, e.g. 2026-12-12T10:15:01.5Z"
        )
    base, frac, zone = m.groups()
    zone = "+00:00" if zone == "Z" else zone
    t = dt.datetime.fromisoformat(base.replace(" ", "T") + zone)
    seconds = (t - dt.datetime(1970, 1, 1, tzinfo=dt.UTC)) // dt.timedelta(seconds=1)
    return int(seconds) * 1_000_000_000 + int((frac or "").ljust(9, "0"))


def value_string(value: Any) -> str:
    """A TOML value as the raw format's record string."""
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, dt.datetime):
        s = value.isoformat()
        return s[:-6] + "Z" if s.endswith("+00:00") else s
    if isinstance(value, dt.date | dt.time):
        return value.isoformat()
    return json.dumps(value)


def record_strings(table: Mapping[str, Any]) -> dict[str, str]:
    """A TOML table as a metadata record: every value a string (numbers as Python
    writes them, lists and tables as JSON, a UTC datetime with ``Z``)."""
    return {str(k): value_string(v) for k, v in table.items()}
