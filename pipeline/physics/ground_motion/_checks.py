"""Argument checks shared by the ground-motion modules (messages name the argument)."""

from __future__ import annotations

import math

import numpy as np


def positive_finite(name: str, value: float) -> float:
    """``value`` as a float, or ``ValueError`` naming ``name`` unless positive and finite."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return v


def nonnegative_finite(name: str, value: float) -> float:
    """``value`` as a float, or ``ValueError`` naming ``name`` unless >= 0 and finite."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0.0:
        raise ValueError(f"{name} must be non-negative and finite, got {value!r}")
    return v


def checked_seed(seed: int) -> int:
    """``seed`` as an int, or ``ValueError`` unless a non-negative integer."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be an integer, got {seed!r}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed!r}")
    return int(seed)
