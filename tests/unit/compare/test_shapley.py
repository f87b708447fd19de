"""Shapley values (pipeline.compare.shapley) against analytic answers on toy games."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from pipeline.compare.shapley import all_subsets, shapley_values


def test_additive_game_gives_each_player_its_own_part() -> None:
    """v(S) = sum of a_i: each player's value is a_i, whatever the order."""
    a = {"x": 1.5, "y": -0.25, "z": 4.0}
    phi = shapley_values(a, lambda s: sum(a[p] for p in s))
    assert {p: float(v) for p, v in phi.items()} == pytest.approx(a, abs=1e-12)


def test_interaction_is_split_equally_between_two_interchangeable_players() -> None:
    """v(S) = a_x [x] + a_y [y] + b [x and y] + c [z]: x and y interact and are
    interchangeable in b (symmetry: each gets half of it); z changes v alone (its own
    part); a player that changes nothing gets 0; the values sum to v(all) - v(empty)
    (efficiency)."""
    ax, ay, b, c = 2.0, 2.0, 3.0, -1.0

    def v(s: frozenset[str]) -> float:
        return ax * ("x" in s) + ay * ("y" in s) + b * ("x" in s and "y" in s) + c * ("z" in s)

    players = ("x", "y", "z", "null")
    phi = shapley_values(players, v)
    assert float(phi["x"]) == pytest.approx(ax + b / 2, abs=1e-12)
    assert float(phi["y"]) == pytest.approx(float(phi["x"]), abs=1e-12)
    assert float(phi["z"]) == pytest.approx(c, abs=1e-12)
    assert float(phi["null"]) == pytest.approx(0.0, abs=1e-12)
    total = v(frozenset(players)) - v(frozenset())
    assert sum(float(p) for p in phi.values()) == pytest.approx(total, abs=1e-12)


def test_equals_the_average_over_every_order_of_adding_the_players() -> None:
    """An independent route: each player's marginal change averaged over all n! orders,
    on a random (seeded) vector-valued game given as a mapping of its subsets."""
    rng = np.random.default_rng(20261224)
    players = ("a", "b", "c", "d")
    table = {s: rng.normal(size=2) for s in all_subsets(players)}
    phi = shapley_values(players, table)
    orders = list(itertools.permutations(players))
    for p in players:
        marg = []
        for order in orders:
            before = frozenset(order[: order.index(p)])
            marg.append(table[before | {p}] - table[before])
        np.testing.assert_allclose(phi[p], np.mean(marg, axis=0), rtol=0, atol=1e-12)
    assert len(orders) == math.factorial(4)
    total = table[frozenset(players)] - table[frozenset()]
    np.testing.assert_allclose(sum(phi.values()), total, rtol=0, atol=1e-12)


def test_subsets_and_bad_input() -> None:
    subsets = all_subsets(("p", "q", "r"))
    assert len(subsets) == 8 and subsets[0] == frozenset() and subsets[-1] == {"p", "q", "r"}
    with pytest.raises(ValueError, match="players must be distinct"):
        all_subsets(("p", "p"))
    with pytest.raises(ValueError, match="at most 12 are allowed"):
        all_subsets(tuple(f"s{i}" for i in range(13)))
    with pytest.raises(KeyError, match=r"no value for the subset \[.p., .q.\]"):
        shapley_values(("p", "q"), {frozenset(): 0.0, frozenset({"p"}): 1.0})
