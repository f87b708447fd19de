"""Signal errors against truth tables read column by column (for :mod:`pipeline.validate`,
the only reader of the truth; this module knows tables, not the truth's columns).

A trial's truth table (``truth/<stem>.parquet``) is read one column at a time
(:class:`ParquetTruthTable`): a 60-minute run at 1 kHz is 3.6 million samples a
column, and validation needs one column of one trial at a time. An in-memory table (a
:class:`pandas.DataFrame`) is read through the same interface (:func:`truth_table`).
The time matching works block by block, the compared samples are views where they are
one run, and :func:`error_stats` copies them only where some are not finite: the same
numbers, to the bit, as a computation on copies.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

log = logging.getLogger(__name__)

__all__ = [
    "HELD_TABLE_BYTES",
    "TIME_TOLERANCE_S",
    "ParquetTruthTable",
    "SampleSelection",
    "TruthAt",
    "TruthTable",
    "error_stats",
    "floor_samples",
    "match_time",
    "truth_table",
    "worst_errors_summary",
]

#: Two time stamps within this are the same DAQ instant.
TIME_TOLERANCE_S = 1e-9

#: Samples per block where the time matching works block by block.
_BLOCK = 1 << 18


# ------------------------------------------------------------------------ tables


class TruthTable(Protocol):
    """A trial's truth table read column by column."""

    @property
    def columns(self) -> tuple[str, ...]: ...

    def column(self, name: str) -> np.ndarray:
        """The column as float64 (a new array or a read-only view)."""
        ...


class _FrameTable:
    """A truth table already in memory."""

    def __init__(self, df: pd.DataFrame) -> None:
        self._df = df
        self.columns = tuple(str(c) for c in df.columns)

    def column(self, name: str) -> np.ndarray:
        return np.asarray(self._df[name], dtype=float)


#: A truth table of at most this many bytes in float64 is read whole when its first
#: column is asked for, and held (a day's trials: one read instead of one a column, and
#: validation asks for every column more than once); a larger one (a long run) is read
#: a column at a time, each time it is asked for.
HELD_TABLE_BYTES = 16 << 20


class ParquetTruthTable:
    """``truth/<stem>.parquet``, each column read from the file when asked for (row
    group by row group into one float64 array: the float32 signals widen exactly); a
    table of at most :data:`HELD_TABLE_BYTES` is read whole at the first column asked
    for and its columns held, read-only.

    Raises ``ValueError`` (naming the file) when the file cannot be read or has no
    ``required`` column (the time), as :func:`~pipeline.formats.truth.read_trial_truth`
    does.
    """

    def __init__(self, path: str | Path, required: str) -> None:
        self.path = Path(path)
        try:
            metadata = pq.read_metadata(self.path)
            schema = metadata.schema.to_arrow_schema()
        except Exception as exc:  # pyarrow raises several types
            raise ValueError(f"{self.path}: cannot read the truth table: {exc}") from exc
        meta = schema.pandas_metadata or {}
        index = {c for c in meta.get("index_columns", []) if isinstance(c, str)}
        self.columns = tuple(n for n in schema.names if n not in index)
        if required not in self.columns:
            raise ValueError(
                f"{self.path}: truth table has no {required} column (columns: {list(self.columns)})"
            )
        self._held: dict[str, np.ndarray] | None = None
        self._hold = metadata.num_rows * len(self.columns) * 8 <= HELD_TABLE_BYTES

    def column(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise KeyError(name)
        if self._hold:
            if self._held is None:
                self._held = self._read(self.columns)
            return self._held[name]
        return self._read((name,))[name]

    def _read(self, names: tuple[str, ...]) -> dict[str, np.ndarray]:
        """The columns ``names``, each one float64 array (read-only where held)."""
        try:
            pf = pq.ParquetFile(self.path)
            out = {n: np.empty(pf.metadata.num_rows, dtype=float) for n in names}
            pos = 0
            for g in range(pf.num_row_groups):
                group = pf.read_row_group(g, columns=list(names))
                size = group.num_rows
                for n in names:
                    out[n][pos : pos + size] = group.column(n).to_numpy()
                pos += size
                del group
        except Exception as exc:  # pyarrow raises several types
            raise ValueError(f"{self.path}: cannot read the truth table: {exc}") from exc
        for n, a in out.items():
            if pos != a.size:
                raise ValueError(f"{self.path}: column {n!r} has {pos} of {a.size} rows")
            a.setflags(write=not self._hold)
        return out


def truth_table(table: TruthTable | pd.DataFrame) -> TruthTable:
    """``table`` read column by column (a DataFrame wrapped, a table as it is)."""
    return _FrameTable(table) if isinstance(table, pd.DataFrame) else table


# ---------------------------------------------------------------------- signal errors


def error_stats(estimate: np.ndarray, true: np.ndarray) -> dict[str, Any]:
    """Errors of an estimated signal against the true one (samples where both finite).

    Keys: ``rms_err``, ``peak_err`` (max |error|), ``bias`` (mean error), ``true_rms``,
    ``true_peak`` and ``est_peak`` (max |x|), ``rms_err_pct`` (100 rms_err / true_rms),
    ``peak_value_err_pct`` (100 (est_peak - true_peak) / true_peak), ``n_samples`` and
    ``n_missing`` (samples where the estimate is not finite). Units are the signal's.
    """
    e = np.asarray(estimate, dtype=float)
    t = np.asarray(true, dtype=float)
    if e.shape != t.shape:
        raise ValueError(f"error_stats: estimate {e.shape} and truth {t.shape} differ in shape")
    fin_e = np.isfinite(e)
    fin_t = np.isfinite(t)
    n_missing = int(np.sum(fin_t & ~fin_e))
    ok = fin_e & fin_t
    del fin_e, fin_t
    n_ok = int(ok.sum())
    if n_ok == 0:
        return {"n_samples": 0, "n_missing": n_missing}
    if n_ok < ok.size:  # the compared samples, copied; all of them: as they are
        e, t = e[ok], t[ok]
    del ok
    true_rms = float(np.sqrt(np.mean(t**2)))
    true_peak = float(np.max(np.abs(t)))
    est_peak = float(np.max(np.abs(e)))
    d = e - t
    del e, t
    rms_err = float(np.sqrt(np.mean(d**2)))
    peak_err = float(np.max(np.abs(d)))
    bias = float(np.mean(d))
    del d
    return {
        "rms_err": rms_err,
        "peak_err": peak_err,
        "bias": bias,
        "true_rms": true_rms,
        "true_peak": true_peak,
        "est_peak": est_peak,
        "rms_err_pct": 100.0 * rms_err / true_rms if true_rms > 0 else math.nan,
        "peak_value_err_pct": 100.0 * (est_peak - true_peak) / true_peak
        if true_peak > 0
        else math.nan,
        "n_samples": n_ok,
        "n_missing": n_missing,
    }


#: The truth at the compared instants, by column name.
TruthAt = Callable[[str], np.ndarray]
#: The compared estimate samples: a slice (a contiguous run) or their indices.
SampleSelection = slice | np.ndarray


def _kept(t_est: np.ndarray, t_true: np.ndarray, t_min_s: float | None) -> SampleSelection:
    """The estimate samples inside the truth's span (and from ``t_min_s`` on)."""
    keep = (t_est >= t_true[0] - TIME_TOLERANCE_S) & (t_est <= t_true[-1] + TIME_TOLERANCE_S)
    if t_min_s is not None:
        keep &= t_est >= t_min_s - TIME_TOLERANCE_S
    n = int(np.count_nonzero(keep))
    if n == 0:
        raise ValueError(
            f"no common time span: estimate {t_est[0]:.6g}-{t_est[-1]:.6g} s, "
            f"truth {t_true[0]:.6g}-{t_true[-1]:.6g} s"
        )
    a = int(np.argmax(keep))
    if bool(keep[a : a + n].all()):
        return slice(a, a + n)
    return np.flatnonzero(keep)


def _nearest(t_true: np.ndarray, te: np.ndarray) -> tuple[SampleSelection, float]:
    """The nearest truth instant of every ``te`` (a slice where they are consecutive)
    and the largest time difference; block by block."""
    n_true = t_true.size
    parts: list[np.ndarray] | None = None  # None while consecutive
    j0 = 0
    maxima = []
    for s in range(0, te.size, _BLOCK):
        tc = te[s : s + _BLOCK]
        j = np.clip(np.searchsorted(t_true, tc), 1, n_true - 1)
        j = np.where(np.abs(t_true[j - 1] - tc) <= np.abs(t_true[j] - tc), j - 1, j)
        j = np.where(n_true == 1, 0, j)
        maxima.append(np.max(np.abs(t_true[j] - tc)))
        if parts is None:
            if s == 0:
                j0 = int(j[0])
            if not np.array_equal(j, np.arange(j0 + s, j0 + s + j.size)):
                parts = [np.arange(j0, j0 + s, dtype=j.dtype)]
        if parts is not None:
            parts.append(j)
    max_dt = float(np.max(np.asarray(maxima)))
    if parts is None:
        return slice(j0, j0 + te.size), max_dt
    return np.concatenate(parts), max_dt


def match_time(
    t_est: np.ndarray, table: TruthTable, time_col: str, t_min_s: float | None
) -> tuple[SampleSelection, TruthAt, dict[str, Any]]:
    """Estimate samples to compare and a function giving the truth there (the truth's
    instants in ``time_col``)."""
    t_true = table.column(time_col)
    t_est = np.asarray(t_est, dtype=float)
    if t_true.size == 0:
        raise ValueError("truth table has no samples")
    sel = _kept(t_est, t_true, t_min_s)
    te = t_est[sel]
    j, max_dt = _nearest(t_true, te)
    if max_dt <= TIME_TOLERANCE_S:
        del t_true
        info: dict[str, Any] = {"time_match": "exact", "max_dt_s": max_dt}

        def at(col: str) -> np.ndarray:
            return table.column(col)[j]
    else:
        info = {
            "time_match": "interpolated",
            "max_dt_s": max_dt,
            "note": "truth instants differ from the estimate's by up to "
            f"{max_dt:.3g} s: truth linearly interpolated onto the estimate's instants",
        }
        log.info("validation: %s", info["note"])

        def at(col: str) -> np.ndarray:
            return np.interp(te, t_true, table.column(col))

    info["n_samples"] = int(te.size)
    info["t_span_s"] = [float(te[0]), float(te[-1])]
    return sel, at, info


def floor_samples(a: Any, sel: SampleSelection, i: int) -> Callable[[], np.ndarray]:
    """Floor ``i`` of a per-floor array at the compared samples (a view for a slice)."""
    return lambda: np.asarray(a)[sel, i]


def worst_errors_summary(
    per_floor: Mapping[str, Mapping[str, Any]], force: Mapping[str, Any] | None, methods: list[str]
) -> dict[str, Any]:
    """The worst (largest absolute) error percentages over the floors, of every
    quantity (and velocity and displacement estimate), and the force's."""

    def worst(q: str, key: str = "rms_err_pct", sub: str | None = None) -> float:
        vals = []
        for fl in per_floor.values():
            d = fl.get(q)
            if d is None:
                continue
            if sub is not None:
                d = d.get(sub)
                if d is None:
                    continue
            v = d.get(key)
            if v is not None and math.isfinite(v):
                vals.append(abs(v))
        return max(vals) if vals else math.nan

    out: dict[str, Any] = {
        "disp_rms_err_pct": worst("rel_disp"),
        "vel_rms_err_pct": worst("rel_vel", sub="best"),
        "acc_rms_err_pct": worst("abs_acc"),
        "peak_disp_err_pct": worst("rel_disp", "peak_value_err_pct"),
        "peak_acc_err_pct": worst("abs_acc", "peak_value_err_pct"),
    }
    if force is not None:
        out["force_rms_err_pct"] = force.get("rms_err_pct", math.nan)
        out["peak_force_err_pct"] = force.get("peak_value_err_pct", math.nan)
    if methods:
        out["vel_rms_err_pct_by_method"] = {m: worst("rel_vel", sub=m) for m in methods}
    disp_methods = sorted(
        {m for fl in per_floor.values() for m in fl.get("rel_disp_by_method", {})}
    )
    if disp_methods:
        out["peak_disp_err_pct_by_method"] = {
            m: worst("rel_disp_by_method", "peak_value_err_pct", sub=m) for m in disp_methods
        }
        out["disp_rms_err_pct_by_method"] = {
            m: worst("rel_disp_by_method", sub=m) for m in disp_methods
        }
    return out
