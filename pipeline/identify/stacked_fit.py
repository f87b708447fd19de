"""Least squares whose finite-difference Jacobian's points are evaluated at once.

scipy's ``least_squares`` (``method="trf"``, ``jac="2-point"``) hands the points of
each Jacobian's forward differences to a map (its ``workers``, scipy >= 1.16):
:class:`StackedPoints` evaluates them all in one call of a residual over a stack of
parameter vectors. Each row of that stack must hold the bits of the one-point
residual (elementwise arithmetic and per-matrix LAPACK calls do), so the Jacobian and
the whole fit are the default path's to the bit, with the Python overhead of one
evaluation instead of one a parameter. :func:`least_squares_stacked` is
``least_squares`` with it (without ``workers``, an older scipy: the default path).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize as so

__all__ = ["StackedPoints", "least_squares_stacked"]

#: Whether this scipy's ``least_squares`` takes ``workers`` (added in scipy 1.16).
LEAST_SQUARES_TAKES_WORKERS = "workers" in inspect.signature(so.least_squares).parameters


@dataclass(frozen=True)
class StackedPoints:
    """A map-like for ``least_squares(..., workers=)``: ``stacked(X)``, the residuals
    ``(k, m)`` of the ``k`` parameter vectors ``X`` ``(k, n)``, row by row the bits of
    the fitted one-point residual (the ``fun`` the map is handed, not called)."""

    stacked: Callable[[np.ndarray], np.ndarray]

    def __call__(
        self, fun: Callable[[np.ndarray], np.ndarray], points: Iterable[np.ndarray]
    ) -> list[np.ndarray]:
        """The residuals of ``points`` (``fun``'s, computed by ``stacked``), in order."""
        return list(self.stacked(np.stack(list(points))))


def least_squares_stacked(
    stacked: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, **options: Any
) -> so.OptimizeResult:
    """``scipy.optimize.least_squares`` of the residual ``stacked(x[None])[0]`` from
    ``x0`` (``options``: its keywords but ``workers``; a 2-point Jacobian, ``"trf"``
    or ``"dogbox"``), the Jacobian's points through :class:`StackedPoints`."""

    def residual(x: np.ndarray) -> np.ndarray:
        return stacked(x[None])[0]

    if LEAST_SQUARES_TAKES_WORKERS:
        options["workers"] = StackedPoints(stacked)
    return so.least_squares(residual, x0, **options)
