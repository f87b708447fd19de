"""Readers for user ground-motion files: PEER NGA ``.AT2`` and time/acceleration CSV."""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

import numpy as np

from pipeline.data import G_M_S2
from pipeline.physics.ground_motion._checks import positive_finite
from pipeline.physics.ground_motion.motion import GroundMotion

logger = logging.getLogger(__name__)

__all__ = ["CSV_UNITS_TO_M_S2", "read_at2", "read_csv_record"]

_NPTS_RE = re.compile(r"NPTS\s*=\s*(\S+?)\s*(?:,|\s|$)", re.IGNORECASE)
_DT_RE = re.compile(r"DT\s*=\s*(\S+?)\s*(?:,|\s|SEC|$)", re.IGNORECASE)
_OLD_STYLE_RE = re.compile(r"^\s*(\S+)\s+(\S+)\s+NPTS\s*,\s*DT", re.IGNORECASE)


def _parse_float_token(token: str) -> float:
    """Parse one numeric token; Fortran ``D`` exponents accepted."""
    return float(token.replace("D", "E").replace("d", "e"))


def _at2_units(path: Path, line: str) -> tuple[float, str]:
    upper = line.upper()
    if re.search(r"UNITS\s+OF\s+G\b", upper):
        return G_M_S2, f"PEER AT2 values in g, x {G_M_S2} m/s^2"
    if re.search(r"CM\s*/\s*S(EC)?\s*(/\s*S(EC)?|\^?2|\*\*2)", upper):
        return 0.01, "PEER AT2 values in cm/s^2, x 0.01"
    raise ValueError(
        f"{path}: line 3 does not state the units as 'UNITS OF G' (or cm/s^2): {line.strip()!r}"
    )


def read_at2(path: str | Path) -> GroundMotion:
    """Read a PEER NGA ``.AT2`` acceleration file (read only).

    Layout: four header lines (title; event, date, station, component; units, e.g.
    ``ACCELERATION TIME SERIES IN UNITS OF G``; ``NPTS=  5590, DT= .0050 SEC`` or the
    older ``5590 0.0050 NPTS, DT``), then the NPTS values, several per line. The record
    is named after the file stem, its values converted to m/s^2 with g = 9.80665 m/s^2,
    its ``description`` the header's second line.

    Raises
    ------
    ValueError
        Naming the file and the problem: short header, unknown units, missing or
        malformed NPTS or DT, non-positive DT, a non-numeric token (with its line
        number), a non-finite value, or a value count different from NPTS.
    """
    p = Path(path)
    text = p.read_text(encoding="utf-8", errors="replace")
    lines = text.splitlines()
    if len(lines) < 4:
        raise ValueError(f"{p}: AT2 header needs 4 lines, the file has {len(lines)}")
    factor, units_note = _at2_units(p, lines[2])
    header = lines[3]
    old = _OLD_STYLE_RE.match(header)
    if old:
        npts_tok, dt_tok = old.group(1), old.group(2)
    else:
        m_npts = _NPTS_RE.search(header)
        m_dt = _DT_RE.search(header)
        if m_npts is None:
            raise ValueError(f"{p}: line 4 has no NPTS: {header.strip()!r}")
        if m_dt is None:
            raise ValueError(f"{p}: line 4 has no DT: {header.strip()!r}")
        npts_tok, dt_tok = m_npts.group(1), m_dt.group(1)
    try:
        npts_f = _parse_float_token(npts_tok)
    except ValueError:
        raise ValueError(f"{p}: line 4: NPTS {npts_tok!r} is not a number") from None
    if not npts_f.is_integer() or npts_f < 1:
        raise ValueError(f"{p}: line 4: NPTS {npts_tok!r} is not a positive integer")
    npts = int(npts_f)
    try:
        dt = _parse_float_token(dt_tok)
    except ValueError:
        raise ValueError(f"{p}: line 4: DT {dt_tok!r} is not a number") from None
    if not math.isfinite(dt) or dt <= 0.0:
        raise ValueError(f"{p}: line 4: DT must be positive, got {dt_tok!r}")

    chunks: list[np.ndarray] = []
    for lineno, line in enumerate(lines[4:], start=5):
        tokens = line.split()
        if not tokens:
            continue
        try:
            values = np.array([_parse_float_token(t) for t in tokens], dtype=np.float64)
        except ValueError:
            for tok in tokens:
                try:
                    _parse_float_token(tok)
                except ValueError:
                    raise ValueError(f"{p}: line {lineno}: non-numeric token {tok!r}") from None
            raise  # pragma: no cover - some token failed above
        if not np.all(np.isfinite(values)):
            raise ValueError(f"{p}: line {lineno}: non-finite value in {line.strip()!r}")
        chunks.append(values)
    acc = np.concatenate(chunks) if chunks else np.zeros(0)
    if acc.size != npts:
        raise ValueError(f"{p}: header says NPTS={npts} but the file has {acc.size} values")
    if npts < 2:
        raise ValueError(f"{p}: a record needs at least 2 samples, NPTS={npts}")
    return GroundMotion(
        name=p.stem,
        dt_s=dt,
        acc_m_s2=acc * factor,
        source=str(p),
        units_note=units_note,
        description=lines[1].strip(),
    )


#: CSV acceleration units accepted by :func:`read_csv_record` and their factor to m/s^2.
CSV_UNITS_TO_M_S2: Mapping[str, float] = MappingProxyType(
    {
        "g": G_M_S2,
        "m/s2": 1.0,
        "m/s^2": 1.0,
        "cm/s2": 0.01,
        "cm/s^2": 0.01,
    }
)

_DT_RTOL = 1e-6


def read_csv_record(
    path: str | Path,
    *,
    units: str = "g",
    dt_s: float | None = None,
) -> GroundMotion:
    """Read a ground motion from a CSV file (read only).

    Two columns (time in s, acceleration) separated by commas or whitespace, with or
    without one header row; or a single acceleration column when ``dt_s`` is given (with
    two columns ``dt_s`` must agree with the time column). ``units`` of the acceleration:
    ``"g"``, ``"m/s2"`` (or ``"m/s^2"``) or ``"cm/s2"`` (or ``"cm/s^2"``). Blank lines and
    lines starting with ``#`` are skipped. The time step must be uniform to a relative
    1e-6; a record whose first time is not zero is shifted to start at t = 0 (logged). A
    bad file is a ValueError naming the file (and line) and the problem.
    """
    p = Path(path)
    key = units.strip().lower() if isinstance(units, str) else units
    if key not in CSV_UNITS_TO_M_S2:
        raise ValueError(
            f"units must be one of {sorted(CSV_UNITS_TO_M_S2)}, got {units!r} (file {p})"
        )
    factor = CSV_UNITS_TO_M_S2[key]
    dt_given = None if dt_s is None else positive_finite("dt_s", dt_s)

    data, row_lines = _csv_table(p)
    ncol = data.shape[1]
    if ncol == 1:
        if dt_given is None:
            raise ValueError(f"{p}: one column (acceleration only): give dt_s")
        dt = dt_given
        acc = data[:, 0]
    elif ncol == 2:
        t = data[:, 0]
        acc = data[:, 1]
        dt = _csv_time_step(p, t, row_lines, dt_given)
    else:
        raise ValueError(f"{p}: {ncol} columns; expected 2 (time, acceleration) or 1")
    if acc.size < 2:
        raise ValueError(f"{p}: a record needs at least 2 samples, got {acc.size}")
    return GroundMotion(
        name=p.stem,
        dt_s=dt,
        acc_m_s2=acc * factor,
        source=str(p),
        units_note=f"CSV values in {key}, x {factor} m/s^2",
    )


def _csv_table(p: Path) -> tuple[np.ndarray, list[int]]:
    """The numeric rows of a CSV record (one header row skipped) and their line numbers."""
    rows: list[list[float]] = []
    row_lines: list[int] = []
    header_seen = False
    for lineno, raw in enumerate(p.read_text(encoding="utf-8-sig").splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        tokens = [t.strip() for t in line.split(",")] if "," in line else line.split()
        try:
            values = [float(t) for t in tokens]
        except ValueError:
            if not rows and not header_seen:
                header_seen = True
                continue
            bad = next(t for t in tokens if not _is_float(t))
            raise ValueError(f"{p}: line {lineno}: non-numeric token {bad!r}") from None
        if rows and len(values) != len(rows[0]):
            raise ValueError(f"{p}: line {lineno}: {len(values)} columns, expected {len(rows[0])}")
        rows.append(values)
        row_lines.append(lineno)
    if not rows:
        raise ValueError(f"{p}: no numeric rows")
    data = np.array(rows, dtype=np.float64)
    if not np.all(np.isfinite(data)):
        r = int(np.flatnonzero(~np.all(np.isfinite(data), axis=1))[0])
        raise ValueError(f"{p}: line {row_lines[r]}: non-finite value")
    return data, row_lines


def _csv_time_step(p: Path, t: np.ndarray, row_lines: list[int], dt_given: float | None) -> float:
    """The uniform time step of a time column, checked against ``dt_s`` if given."""
    if t.size < 2:
        raise ValueError(f"{p}: a record needs at least 2 samples, got {t.size}")
    d = np.diff(t)
    dt = float((t[-1] - t[0]) / (t.size - 1))
    if dt <= 0.0 or np.any(d <= 0.0):
        k = int(np.flatnonzero(d <= 0.0)[0]) if np.any(d <= 0.0) else 0
        raise ValueError(f"{p}: line {row_lines[k + 1]}: time does not increase")
    dev = np.abs(d - dt)
    if np.max(dev) > _DT_RTOL * dt:
        k = int(np.argmax(dev))
        raise ValueError(
            f"{p}: time step is not uniform: {d[k]:.9g} s at line {row_lines[k + 1]} "
            f"against a mean of {dt:.9g} s (tolerance {_DT_RTOL:g} relative)"
        )
    if dt_given is not None and abs(dt_given - dt) > _DT_RTOL * dt:
        raise ValueError(f"{p}: dt_s={dt_given!r} disagrees with the time column ({dt:.9g} s)")
    if t[0] != 0.0:
        logger.info("%s: first time is %g s; record shifted to start at 0", p, t[0])
    return dt


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True
