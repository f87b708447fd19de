"""The piston's force ``k_h x_a`` under the paper's command formulation (issue 22):
from the load cells' tendon force and the control floor's displacement, against the
analytic answer on a synthetic tendon; which trials of a day show it; the tables,
the re-simulation and the Table 1 header following it."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace
from typing import Any, cast

import numpy as np
import pytest

from pipeline.data import Kinematics, Trial, shown_control_force_N
from pipeline.physics.control import BRACE_CANCELLING, PAPER_FORMULATION
from pipeline.physics.recorded_controller import shows_piston_force
from pipeline.reconstruct.forces import piston_force_N, with_piston_force
from tests.builders.results import DEFAULT_SPECS, make_kinematics, make_simulation

K_H = 5.6e5  # N/m
FS = 1000.0
T = np.arange(0.0, 4.0, 1.0 / FS)
#: Piston and control-floor motion (m): two sines of different frequency and phase.
X_A = 1.5e-3 * np.sin(2 * np.pi * 2.3 * T) + 0.2e-3 * np.sin(2 * np.pi * 7.1 * T + 0.4)
X_C = 3.0e-3 * np.sin(2 * np.pi * 2.4 * T + 1.1)


def _kinematics(x_a: np.ndarray, x_c: np.ndarray, with_actuator: bool = True) -> Kinematics:
    """A 3-floor kinematics whose load cells read the linear tendons' ``k_h (x_a - x_c)``
    on floor 1."""
    disp = np.column_stack([x_c, 1.8 * x_c, 2.4 * x_c])
    return Kinematics(
        stem="synthetic",
        t_s=T,
        rel_disp_m=disp,
        rel_vel_m_s=np.gradient(disp, T, axis=0),
        abs_acc_m_s2=np.zeros_like(disp),
        control_force_N=K_H * (x_a - x_c),
        base_acc_m_s2=np.zeros_like(T),
        velocity_estimates_m_s={},
        actuator_disp_m=x_a if with_actuator else None,
    )


def test_the_piston_force_is_k_h_times_the_piston_on_a_linear_tendon() -> None:
    """Analytic: with ``F = k_h (x_a - x_c)``, ``F + k_h x_c = k_h x_a`` exactly."""
    force = piston_force_N(K_H * (X_A - X_C), X_C, K_H)
    np.testing.assert_allclose(force, K_H * X_A, rtol=0, atol=1e-9)
    # peak of the analytic piston force: 1.5 mm and 0.2 mm sines at 560 kN/m
    assert np.max(np.abs(force)) == pytest.approx(np.max(np.abs(K_H * X_A)), rel=1e-12)
    assert 850.0 < np.max(np.abs(force)) < K_H * 1.7e-3


def test_a_locked_actuator_shows_no_piston_force() -> None:
    """``x_a = 0``: the load cells read the passive brace ``-k_h x_c`` (1.68 kN peak
    here), the piston's force is 0."""
    kin = with_piston_force(_kinematics(np.zeros_like(T), X_C), K_H, 1)
    assert np.max(np.abs(kin.control_force_N)) == pytest.approx(K_H * 3.0e-3, rel=1e-3)
    assert kin.piston_force_N is not None
    assert np.max(np.abs(kin.piston_force_N)) < 1e-3  # N (single precision of 1.7 kN)


def test_with_piston_force_records_its_check_against_the_measured_piston() -> None:
    kin = with_piston_force(_kinematics(X_A, X_C), K_H, 1)
    assert kin.piston_force_N is not None
    np.testing.assert_allclose(kin.piston_force_N, K_H * X_A, atol=1e-3 * K_H * 1e-3)
    step = kin.steps[-1]
    assert step.name == "piston_force"
    assert step.params["k_h_N_per_m"] == K_H and step.params["control_floor"] == 1
    check = step.params["vs_k_h_x_a_measured"]
    assert check["rms_difference_N"] < 1e-3 and check["relative_rms"] < 1e-5
    # a tendon 10 % stiffer than the k_h used: the check sees the tendon model's error
    stiff = dataclasses.replace(kin, control_force_N=1.1 * K_H * (X_A - X_C), steps=())
    check = with_piston_force(stiff, K_H, 1).steps[-1].params["vs_k_h_x_a_measured"]
    expected = (
        0.1
        * K_H
        * np.sqrt(np.mean((X_A - X_C) ** 2))
        / np.sqrt(np.mean((1.1 * K_H * (X_A - X_C) + K_H * X_C) ** 2))
    )
    assert check["relative_rms"] == pytest.approx(expected, rel=1e-4)
    # without a piston channel: the force, no check
    bare = with_piston_force(_kinematics(X_A, X_C, with_actuator=False), K_H, 1)
    assert "vs_k_h_x_a_measured" not in bare.steps[-1].params


def test_the_control_floor_is_the_one_asked_for() -> None:
    kin = with_piston_force(_kinematics(X_A, X_C), K_H, 2)
    assert kin.piston_force_N is not None
    np.testing.assert_allclose(kin.piston_force_N, K_H * (X_A - X_C) + K_H * 1.8 * X_C, atol=1e-3)


def test_a_bad_stiffness_is_refused() -> None:
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="tendon stiffness"):
            piston_force_N(X_C, X_C, bad)


def test_the_shown_force_is_the_piston_force_where_there_is_one() -> None:
    kin = make_kinematics(DEFAULT_SPECS[1])
    assert shown_control_force_N(kin) is kin.control_force_N
    piston = np.full_like(kin.control_force_N, 7.0)
    assert shown_control_force_N(dataclasses.replace(kin, piston_force_N=piston)) is piston
    sim = make_simulation(DEFAULT_SPECS[1])
    assert shown_control_force_N(sim) is sim.control_force_N


def _trial(formulation: str | None) -> Trial:
    """A stand-in trial: only its ``controller`` record is read."""
    if formulation is None:
        return cast(Trial, SimpleNamespace(controller=None))
    extra: dict[str, Any] = {} if formulation == "" else {"command_formulation": formulation}
    return cast(Trial, SimpleNamespace(controller=SimpleNamespace(extra=extra)))


def test_which_trials_show_the_piston_force() -> None:
    paper, cancelling, old, none = (
        _trial(PAPER_FORMULATION),
        _trial(BRACE_CANCELLING),
        _trial(""),
        _trial(None),
    )
    assert shows_piston_force(paper, [paper, none])
    assert not shows_piston_force(cancelling, [cancelling, none])
    assert not shows_piston_force(old, [old, none])
    # an uncontrolled trial follows the day's records: all paper, or none at all
    assert shows_piston_force(none, [paper, paper, none])
    assert not shows_piston_force(none, [paper, cancelling, none])
    assert not shows_piston_force(none, [old, none])
    assert not shows_piston_force(none, [none])


def test_table1_tex_names_the_piston_force() -> None:
    from pipeline.report.latex import table1_tex

    assert "Max. actuator}" in table1_tex([]) and "{force (kN)}" in table1_tex([])
    tex = table1_tex([], piston_force=True)
    assert r"Max. piston force $k_h x_a$}" in tex and "actuator" not in tex


def _with_piston(result, factor: float):
    """The trial result with a piston force ``factor`` times its tendon force (both
    sources)."""
    k, s = result.kinematics, result.simulation
    k = dataclasses.replace(k, piston_force_N=factor * np.asarray(k.control_force_N))
    if s is not None:
        s = dataclasses.replace(s, piston_force_N=factor * np.asarray(s.control_force_N))
    return dataclasses.replace(result, kinematics=k, simulation=s)


def test_the_tables_and_the_header_show_the_piston_force(tmp_path) -> None:
    """Table 1, errors.csv and J5 take the piston force where the trials have it (here
    0.25 times the tendon force: the peaks a quarter); the stroke stays the tendons'."""
    from pipeline import compare
    from pipeline.compare.peaks import day_shows_piston_force
    from pipeline.report.html import write_day_report
    from tests.builders.results import make_day_input

    day = make_day_input().day
    piston_day = dataclasses.replace(
        day, trials=tuple(_with_piston(r, 0.25) if r.kinematics else r for r in day.trials)
    )
    assert not day_shows_piston_force(day) and day_shows_piston_force(piston_day)
    before, after = compare.table1(day), compare.table1(piston_day)
    col = "peak_control_force_kN"
    has = before[col].notna()
    assert has.any()
    np.testing.assert_allclose(after.loc[has, col], 0.25 * before.loc[has, col], rtol=1e-6)
    e0, e1 = compare.errors_table(day), compare.errors_table(piston_day)
    for c in ("exp_peak_control_force_kN", "sim_peak_control_force_kN"):
        ok = e0[c].notna()
        np.testing.assert_allclose(e1.loc[ok, c], 0.25 * e0.loc[ok, c], rtol=1e-6)
    c0, c1 = compare.benchmark_criteria(day), compare.benchmark_criteria(piston_day)
    assert len(c0) > 0
    np.testing.assert_allclose(c1["J5"], 0.25 * c0["J5"], rtol=1e-6)
    np.testing.assert_allclose(c1["J7"], c0["J7"], rtol=1e-12)  # the stroke: unchanged
    write_day_report(tmp_path / "a", day, plots=False)
    write_day_report(tmp_path / "b", piston_day, plots=False)
    html0 = (tmp_path / "a" / "index.html").read_text()
    html1 = (tmp_path / "b" / "index.html").read_text()
    assert "Max. actuator force (kN)" in html0 and "piston force" not in html0
    assert "Max. piston force k<sub>h</sub> x<sub>a</sub> (kN)" in html1
    assert r"piston force $k_h x_a$" in (tmp_path / "b" / "table1.tex").read_text()
