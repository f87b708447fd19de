"""How the pipeline holds a long recording's arrays: the one home of its memory tricks.

A system-identification run may last an hour at 1 kHz, 3.6 million samples a signal;
processing it must hold at most about three times its raw samples (docs/long-runs.md,
which measures it). The stage drivers (``ingest.trial.read_trial``,
``reconstruct.trial.reconstruct``, ``resimulate``, the jobs of ``pipeline.run``) choose
what to keep and when to drop it; the numerical functions compute on what they are
given. What the drivers use for it is here:

* :func:`row_selection`: rows picked by a mask, as a slice (a view, not a copy) when
  they are one run of rows;
* :func:`finite_pair`: two histories over the samples both have, without copies when
  every sample is finite;
* :func:`read_only`, :func:`shared_all_true`: arrays several channels share (one time
  base, one all-valid mask);
* :func:`same_samples`: two arrays compared without boolean-indexed copies;
* :func:`freed`: a zero-stride stand-in for an array whose samples are no longer needed
  (its shape kept);
* :func:`release_freed_memory`: the heap's freed blocks given back to the system after
  a stage.

Besides these, samples are held in single precision and computed in double
(:data:`pipeline.data.SAMPLE_DTYPE`), long tables are written in row groups
(:func:`pipeline.io.atomic_write_parquet_columns`), and the closed loop runs in chunks
of steps (:class:`pipeline.physics.simulate.ChunkedLoop`).
"""

from __future__ import annotations

import ctypes
import ctypes.util
from typing import Any

import numpy as np

__all__ = [
    "finite_pair",
    "freed",
    "read_only",
    "release_freed_memory",
    "row_selection",
    "same_samples",
    "shared_all_true",
]


def row_selection(keep: np.ndarray) -> slice | np.ndarray:
    """The rows ``keep`` says, as a slice when they are one run of rows (then cut as
    views, not copies), else the mask itself."""
    idx = np.flatnonzero(keep)
    if idx.size and idx[-1] - idx[0] + 1 == idx.size:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return keep


def finite_pair(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``a`` and ``b`` (float64) at the samples where both are finite, and the mask of
    those samples; ``a`` and ``b`` themselves and ``None`` when every sample is finite
    (no copies)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    ok = np.isfinite(a) & np.isfinite(b)
    if int(ok.sum()) == ok.size:
        return a, b, None
    return a[ok], b[ok], ok


def read_only(a: np.ndarray) -> np.ndarray:
    """``a``, made read-only: it is shared."""
    a.flags.writeable = False
    return a


def shared_all_true(mask: np.ndarray, shared: dict[int, np.ndarray]) -> np.ndarray:
    """``mask``, or when every element is true the one read-only all-true mask of its
    length in ``shared`` (made from ``mask`` the first time)."""
    if not mask.all():
        return mask
    return shared.setdefault(mask.size, read_only(mask))


def same_samples(a: np.ndarray, b: np.ndarray) -> bool:
    """``np.array_equal(a, b, equal_nan=True)``; without a NaN in ``a``, by one
    comparison (no boolean-indexed copies of both)."""
    return bool(np.array_equal(a, b)) or bool(np.array_equal(a, b, equal_nan=True))


def freed(shape: tuple[int, ...], fill: Any) -> np.ndarray:
    """A read-only zero-stride array of ``shape`` holding ``fill`` (a NumPy scalar):
    the stand-in for samples no longer needed, its shape still read."""
    return np.broadcast_to(fill, shape)


def release_freed_memory() -> None:
    """Give the memory freed by a stage back to the system (glibc's ``malloc_trim``;
    nothing elsewhere): freed blocks of a long run's arrays would otherwise stay in the
    process's heap and count in its resident size."""
    global _LIBC
    if _LIBC is None:
        name = ctypes.util.find_library("c")
        try:
            lib = ctypes.CDLL(name) if name else False
            _LIBC = lib if lib and hasattr(lib, "malloc_trim") else False
        except OSError:
            _LIBC = False
    if _LIBC:
        _LIBC.malloc_trim(0)


_LIBC: Any = None
