"""Shapley values: a change split among its causes without an order.

A quantity that moves from ``v(empty)`` to ``v(all)`` as several changes ("players":
stages of a loop, design choices) are made can be attributed to them by adding them
one at a time, but then each share depends on the order. The Shapley value of player
``i`` is its marginal contribution averaged over every order (Shapley 1953):

    phi_i = sum over S subset of N without i of |S|! (n - |S| - 1)! / n! (v(S + i) - v(S))

It needs ``v`` on all ``2^n`` subsets (:func:`all_subsets`, to evaluate them once and
in parallel), and it is the one attribution that is efficient (the shares sum to
``v(all) - v(empty)``), symmetric (two players that change ``v`` alike get the same
share), gives a player that changes nothing zero, and is additive over value
functions. ``scripts/why_margin.py`` uses it for the modified law's margin over LQR.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

__all__ = ["MAX_PLAYERS", "all_subsets", "shapley_values"]

#: More players than this is refused: ``2^n`` evaluations of the value function.
MAX_PLAYERS = 12


def _check(players: Sequence[str]) -> tuple[str, ...]:
    names = tuple(players)
    if len(set(names)) != len(names):
        raise ValueError(f"players must be distinct, got {names}")
    if len(names) > MAX_PLAYERS:
        raise ValueError(f"{len(names)} players need 2^{len(names)} evaluations; at most "
                         f"{MAX_PLAYERS} are allowed")  # fmt: skip
    return names


def all_subsets(players: Sequence[str]) -> list[frozenset[str]]:
    """Every subset of ``players`` (``2^n`` of them), the empty one first, by size."""
    names = _check(players)
    return [frozenset(c) for k in range(len(names) + 1) for c in itertools.combinations(names, k)]


def shapley_values(
    players: Sequence[str],
    value: Callable[[frozenset[str]], float | np.ndarray] | Mapping[frozenset[str], object],
) -> dict[str, np.ndarray]:
    """Each player's Shapley value (module docstring) of ``value``, a function of a
    subset of ``players`` or a mapping holding it for every subset (:func:`all_subsets`);
    its values may be numbers or arrays of one shape (each component attributed
    alike). ``KeyError`` naming a subset the mapping lacks."""
    names = _check(players)
    n = len(names)
    cache: dict[frozenset[str], np.ndarray] = {}

    def v(s: frozenset[str]) -> np.ndarray:
        if s not in cache:
            if isinstance(value, Mapping):
                if s not in value:
                    raise KeyError(f"no value for the subset {sorted(s)}")
                cache[s] = np.asarray(value[s], dtype=float)
            else:
                cache[s] = np.asarray(value(s), dtype=float)
        return cache[s]

    out: dict[str, np.ndarray] = {}
    for i in names:
        others = [p for p in names if p != i]
        total = np.zeros_like(v(frozenset()))
        for k in range(n):
            w = math.factorial(k) * math.factorial(n - k - 1) / math.factorial(n)
            for c in itertools.combinations(others, k):
                s = frozenset(c)
                total = total + w * (v(s | {i}) - v(s))
        out[i] = total
    return out
