"""Validation against a virtual lab's truth: the only processing-side reader of ``truth/``.

A virtual lab writes, beside a day's raw logs (docs/raw-format.md), the ``truth/``
folder whose contract is :mod:`pipeline.formats.truth` (written by the lab, read here
through it, docs/virtual-lab.md)::

    truth/<stem>.parquet   t_s, floor<i>_rel_disp_m, floor<i>_rel_vel_m_s,
                           floor<i>_abs_acc_m_s2, control_force_N, base_acc_m_s2,
                           actuator_disp_m on the DAQ sample instants
    truth/rig.toml         the true masses, frame story stiffnesses, tendons' k_h,
                           damping (C and modal ratios), natural frequencies as tested,
                           actuator bandwidth, delay and gain, ...

Processing never calls this module; the orchestrator's final validation step does
(:func:`validate_day`), and only where ``truth/`` exists. What it measures:

* reconstruction (:func:`validate_kinematics`): per floor, RMS and peak error of every
  estimate (relative displacement, every displacement and velocity estimate, absolute
  acceleration) and of the control force and base acceleration, also relative to the
  true RMS (%), and the error of the peak value (%), the quantity Table 1 reports; for
  the day, the worst peak-displacement error of the earthquake trials against its
  target (:data:`PEAK_DISP_TARGET_PCT`, the ``peak_displacement`` block);
* identification (:func:`validate_model`): identified vs true frequencies, damping
  ratios, story stiffnesses, k_h (%), actuator delay (ms), bandwidth and gain (%),
  against the project's targets (:data:`TARGETS`);
* re-simulation (:func:`validate_simulation`), where given: the same errors of the
  re-simulated response against the true one.

Time matching: the truth is on the DAQ instants, so samples are matched on ``t_s``
(equal within 1e-9 s). Where they are not (another time base), the truth is linearly
interpolated onto the estimate's instants, and the result says so (``time_match``).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.data import FlagKind, IdentifiedModel, Kinematics, SimulationResult, TrialResult
from pipeline.formats.outputs import NOT_IDENTIFIED
from pipeline.formats.truth import (
    ABS_ACC,
    ACTUATOR_DISP,
    BASE_ACC,
    CONTROL_FORCE,
    REL_DISP,
    REL_VEL,
    RIG_FILE,
    SERVO_ORDER2_KEYS,
    TIME,
    TRIAL_SUFFIX,
    TRUTH_DIR,
    Truth,
    TruthRig,
    floor_column,
    load_truth,
    read_rig_truth,
    trial_file_name,
)
from pipeline.identify.model_choice import equivalent_story_stiffness
from pipeline.io import to_jsonable
from pipeline.loop_health import LIMIT_CYCLE_FRACTION, force_window
from pipeline.physics.loop import LoopSpec, law_margins
from pipeline.physics.recorded_controller import command_formulation, controller_law
from pipeline.physics.simulate import ActuatorDynamics, DigitalController, VelocityChain
from pipeline.physics.structure import StructuralModel, shear_building
from pipeline.validate_signals import (
    TIME_TOLERANCE_S,
    ParquetTruthTable,
    TruthAt,
    TruthTable,
    error_stats,
    floor_samples,
    match_time,
    truth_table,
    worst_errors_summary,
)

log = logging.getLogger(__name__)

__all__ = [
    "PEAK_DISP_TARGET_PCT",
    "TARGETS",
    "TIME_TOLERANCE_S",
    "Truth",
    "TruthRig",
    "error_stats",
    "load_truth",
    "peak_displacement_summary",
    "true_frame_model",
    "true_loop_spec",
    "validate_day",
    "validate_kinematics",
    "validate_loop_health",
    "validate_model",
    "validate_simulation",
]

#: Identification targets on the virtual lab (reported in the ``validation`` block of
#: ``summary.json``, docs/outputs.md).
TARGETS: Mapping[str, float] = {
    "frequencies_pct": 0.5,
    "damping_ratios_pct": 25.0,
    "story_stiffness_pct": 2.0,
    "tendon_horizontal_stiffness_pct": 1.0,
    "actuator_delay_ms": 0.5,
}

#: Target of the peak relative displacement's error against truth, % of the true peak,
#: every floor of every earthquake trial (Table 1's displacement column).
PEAK_DISP_TARGET_PCT = 1.0


# ---------------------------------------------------------------------- signal errors


def _require(table: TruthTable, col: str, what: str) -> None:
    if col not in table.columns:
        raise ValueError(f"truth table for {what} has no column {col!r}")


def _floor_errors(
    table: TruthTable,
    at: TruthAt,
    floor: int,
    rel_disp: Callable[[], np.ndarray],
    rel_vel: Mapping[str, Callable[[], np.ndarray]],
    abs_acc: Callable[[], np.ndarray],
    what: str,
    disp_estimates: Mapping[str, Callable[[], np.ndarray]] | None = None,
) -> dict[str, Any]:
    """One floor's errors: ``rel_disp``, ``rel_vel`` (one entry per estimate, in the
    order given), ``abs_acc`` and, where given, ``rel_disp_by_method`` (one entry per
    displacement estimate); each estimate at the compared instants is given by a
    function (made when it is compared), each truth column read once."""
    disp_col, vel_col, acc_col = (floor_column(floor, q) for q in (REL_DISP, REL_VEL, ABS_ACC))
    for col in (disp_col, vel_col, acc_col):
        _require(table, col, what)
    true = at(vel_col)
    vel = {m: error_stats(v(), true) for m, v in rel_vel.items()}
    true = at(disp_col)
    out: dict[str, Any] = {"rel_disp": error_stats(rel_disp(), true)}
    by_method = {m: error_stats(d(), true) for m, d in (disp_estimates or {}).items()}
    del true
    out["rel_vel"] = vel
    out["abs_acc"] = error_stats(abs_acc(), at(acc_col))
    if disp_estimates:
        out["rel_disp_by_method"] = by_method
    return out


def _piston_force_errors(
    force_N: np.ndarray | None,
    idx: np.ndarray | slice,
    at: Callable[[str], np.ndarray],
    table: TruthTable,
    true_k_h_N_per_m: float | None,
) -> dict[str, Any] | None:
    """The piston force's errors (:func:`error_stats`) against the true piston's
    ``k_h x_a`` (the true tendon stiffness times the true ``actuator_disp_m``); None
    where the signal has no piston force, or the truth no piston or stiffness."""
    if force_N is None or true_k_h_N_per_m is None or ACTUATOR_DISP not in table.columns:
        return None
    return error_stats(np.asarray(force_N)[idx], true_k_h_N_per_m * at(ACTUATOR_DISP))


def validate_kinematics(
    kin: Kinematics,
    truth_df: TruthTable | pd.DataFrame,
    *,
    t_min_s: float | None = 0.0,
    true_k_h_N_per_m: float | None = None,
) -> dict[str, Any]:
    """Reconstruction errors of one trial against its truth table.

    Parameters
    ----------
    kin
        The reconstructed kinematics.
    truth_df
        ``truth/<stem>.parquet`` (:mod:`pipeline.formats.truth`): a DataFrame or a
        table read column by column
        (:class:`~pipeline.validate_signals.ParquetTruthTable`).
    t_min_s
        Compare from this trial time on (default 0: the start event; the quiet
        pre-start data would only dilute the RMS); ``None`` for every sample.

    Returns
    -------
    dict
        ``floors``: per ``floor<i>``: ``rel_disp`` (``kin.rel_disp_m``), ``abs_acc``
        (each :func:`error_stats`), ``rel_vel``: one entry per velocity estimate plus
        ``best`` (``kin.rel_vel_m_s``), and ``rel_disp_by_method``: one entry per
        displacement estimate; ``control_force`` (the applied tendon force, as the
        truth's), ``piston_force`` (where ``kin`` has the piston's ``k_h x_a``, against
        ``true_k_h_N_per_m`` times the true piston displacement), ``base_acc``; the time
        matching (``time_match``, ``max_dt_s``, ``n_samples``, ``t_span_s``, maybe
        ``note``); and the headline numbers, worst over floors, at the top level
        (``disp_rms_err_pct``, ``vel_rms_err_pct``, ``acc_rms_err_pct``,
        ``force_rms_err_pct``, ``peak_disp_err_pct``, ``peak_disp_err_pct_by_method``,
        ...). JSON-ready.
    """
    table = truth_table(truth_df)
    idx, at, info = match_time(kin.t_s, table, TIME, t_min_s)
    methods = list(kin.velocity_estimates_m_s)
    floors: dict[str, dict[str, Any]] = {}
    for i in range(kin.n_stories):
        vel = {"best": floor_samples(kin.rel_vel_m_s, idx, i)}
        for m, v in kin.velocity_estimates_m_s.items():
            vel[m] = floor_samples(v, idx, i)
        disp = {m: floor_samples(d, idx, i) for m, d in kin.displacement_estimates_m.items()}
        floors[f"floor{i + 1}"] = _floor_errors(
            table, at, i + 1, floor_samples(kin.rel_disp_m, idx, i), vel,
            floor_samples(kin.abs_acc_m_s2, idx, i), kin.stem, disp,
        )  # fmt: skip
    out: dict[str, Any] = {**info, "floors": floors}
    if kin.model_estimated_floors:  # their displacement and velocity: through the model
        out["model_estimated_floors"] = list(kin.model_estimated_floors)
    force = None
    if CONTROL_FORCE in table.columns:
        force = error_stats(np.asarray(kin.control_force_N)[idx], at(CONTROL_FORCE))
        out["control_force"] = force
    piston = _piston_force_errors(kin.piston_force_N, idx, at, table, true_k_h_N_per_m)
    if piston is not None:
        out["piston_force"] = piston
    if BASE_ACC in table.columns:
        out["base_acc"] = error_stats(np.asarray(kin.base_acc_m_s2)[idx], at(BASE_ACC))
    out.update(worst_errors_summary(floors, force, methods))
    return to_jsonable(out)


def validate_simulation(
    sim: SimulationResult,
    truth_df: TruthTable | pd.DataFrame,
    *,
    t_min_s: float | None = 0.0,
    true_k_h_N_per_m: float | None = None,
) -> dict[str, Any]:
    """Errors of a re-simulation against the true response (as
    :func:`validate_kinematics`, one velocity: ``rel_vel.best``)."""
    table = truth_table(truth_df)
    idx, at, info = match_time(sim.t_s, table, TIME, t_min_s)
    floors: dict[str, dict[str, Any]] = {}
    for i in range(sim.rel_disp_m.shape[1]):
        floors[f"floor{i + 1}"] = _floor_errors(
            table, at, i + 1, floor_samples(sim.rel_disp_m, idx, i),
            {"best": floor_samples(sim.rel_vel_m_s, idx, i)},
            floor_samples(sim.abs_acc_m_s2, idx, i), sim.stem or "the simulation",
        )  # fmt: skip
    out: dict[str, Any] = {**info, "floors": floors, "feedback": sim.feedback}
    force = None
    if CONTROL_FORCE in table.columns:
        force = error_stats(np.asarray(sim.control_force_N)[idx], at(CONTROL_FORCE))
        out["control_force"] = force
    piston = _piston_force_errors(sim.piston_force_N, idx, at, table, true_k_h_N_per_m)
    if piston is not None:
        out["piston_force"] = piston
    out.update(worst_errors_summary(floors, force, []))
    return to_jsonable(out)


# ------------------------------------------------------------------- identification


def _pct(identified: Any, true: Any) -> np.ndarray:
    a = np.asarray(identified, dtype=float)
    b = np.asarray(true, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return 100.0 * (a - b) / b


def _compare(identified: Any, true: Any, target_pct: float | None = None) -> dict[str, Any]:
    err = _pct(identified, true)
    out: dict[str, Any] = {
        "true": np.asarray(true, dtype=float),
        "identified": np.asarray(identified, dtype=float),
        "error_pct": err,
        "max_abs_error_pct": float(np.nanmax(np.abs(err))) if err.size else math.nan,
    }
    if target_pct is not None:
        out["target_pct"] = target_pct
        out["within_target"] = bool(np.all(np.abs(err) <= target_pct))
    return out


def _structure_errors(model: IdentifiedModel, truth_rig: TruthRig) -> dict[str, Any]:
    """Frequencies, frame story stiffnesses, k_h, masses and (where true) damping ratios."""
    out: dict[str, Any] = {
        "frequencies_hz": _compare(
            model.frequencies_hz, truth_rig.frequencies_hz, TARGETS["frequencies_pct"]
        ),
        "story_stiffness_N_per_m": _compare(
            model.story_stiffness_N_per_m,
            truth_rig.frame_story_stiffness_N_per_m,
            TARGETS["story_stiffness_pct"],
        ),
        "tendon_horizontal_stiffness_N_per_m": _compare(
            model.tendon_horizontal_stiffness_N_per_m,
            truth_rig.tendon_horizontal_stiffness_N_per_m,
            TARGETS["tendon_horizontal_stiffness_pct"],
        ),
        "masses_kg": _compare(model.masses_kg, truth_rig.masses_kg),
    }
    if truth_rig.damping_ratios is not None:
        out["damping_ratios"] = _compare(
            model.damping_ratios, truth_rig.damping_ratios, TARGETS["damping_ratios_pct"]
        )
    return out


def _tested_story_stiffness(model: IdentifiedModel) -> np.ndarray:
    """The model's story stiffnesses as tested, the tendons acting on floor 1: the
    frame with the tendons' stiffness the locked structure feels
    (:attr:`IdentifiedModel.locked_brace_N_per_m`, the series brace where identified,
    else k_h) on floor 1; for the general model the equivalent shear building of that
    full stiffness (as the truth's ``tested_story_stiffness_N_per_m`` is built,
    :mod:`pipeline.lab.frame_truth`)."""
    k_frame = np.asarray(model.story_stiffness_N_per_m, dtype=float)
    brace = model.locked_brace_N_per_m
    start = k_frame.copy()
    start[0] += brace
    if model.stiffness_K_N_per_m is None:
        return start
    K = np.array(model.stiffness_K_N_per_m, dtype=float)
    K[0, 0] += brace
    return equivalent_story_stiffness(np.asarray(model.masses_kg, float), K, start)


def _tested_stiffness_errors(model: IdentifiedModel, truth_rig: TruthRig) -> dict[str, Any]:
    """The as-tested story stiffnesses (:func:`_tested_story_stiffness`), where the
    tendons act on floor 1; else nothing. Without the truth's own as-tested values, its
    frame with its k_h on floor 1 (the shear rig, whose locked tendons are k_h)."""
    if int(model.control_floor) - 1 != 0:
        return {}
    true_t = truth_rig.tested_story_stiffness_N_per_m
    if true_t is None:
        true_t = truth_rig.frame_story_stiffness_N_per_m.copy()
        true_t[0] += truth_rig.tendon_horizontal_stiffness_N_per_m
    return {
        "tested_story_stiffness_N_per_m": _compare(
            _tested_story_stiffness(model), true_t, TARGETS["story_stiffness_pct"]
        )
    }


def _damping_matrix_errors(model: IdentifiedModel, truth_rig: TruthRig, n: int) -> dict[str, Any]:
    """The damping matrix's relative Frobenius error (%), where the truth holds it."""
    if truth_rig.damping_C is None or truth_rig.damping_C.shape != (n, n):
        return {}
    dC = np.asarray(model.damping_C, float) - truth_rig.damping_C
    return {
        "damping_C": {
            "rel_frobenius_err_pct": 100.0
            * float(np.linalg.norm(dC) / np.linalg.norm(truth_rig.damping_C))
        }
    }


def _z(identified: float, true: float, stderr: float | None) -> float | None:
    """The error in stated standard errors (``None`` without one)."""
    if stderr is None or not stderr > 0:
        return None
    return (identified - true) / stderr


def _actuator_errors(model: IdentifiedModel, truth_rig: TruthRig) -> dict[str, Any]:
    """Actuator delay (ms, against its target), bandwidth and gain (%), where true, each
    with ``z``, its error in stated standard errors. A servo of order 2 is compared
    with the true servo in its own parametrisation where the truth has it
    (:func:`pipeline.formats.truth.servo_order2_equivalents`: the bandwidth is then the
    displacement loop's crossover), the valve and the oil column too."""
    act = model.actuator
    servo = truth_rig.servo if act.servo_order == 2 else {}
    out: dict[str, Any] = {}
    if truth_rig.actuator_delay_s is not None:
        err_ms = 1e3 * (act.delay_s - truth_rig.actuator_delay_s)
        out["actuator_delay_s"] = {
            "true": truth_rig.actuator_delay_s,
            "identified": act.delay_s,
            "error_ms": err_ms,
            "target_ms": TARGETS["actuator_delay_ms"],
            "within_target": bool(abs(err_ms) <= TARGETS["actuator_delay_ms"]),
            "z": _z(act.delay_s, truth_rig.actuator_delay_s, act.delay_s_stderr),
        }
    true = {
        "bandwidth_hz": servo.get("bandwidth_hz", truth_rig.actuator_bandwidth_hz),
        "gain": servo.get("gain", truth_rig.actuator_gain),
        **{k: servo.get(k) for k in SERVO_ORDER2_KEYS[3:7]},
    }
    for name, value in true.items():
        identified = getattr(act, name)
        if value is None or identified is None:
            continue
        out[f"actuator_{name}"] = {
            **_compare(identified, value),
            "z": _z(identified, value, getattr(act, f"{name}_stderr")),
        }
    return out


def true_velocity_chain(rig: TruthRig) -> VelocityChain | None:
    """The true analog velocity chain of ``rig.toml``'s ``[velocity_chain]`` (None
    without the table)."""
    chain = rig.raw.get("velocity_chain")
    if not chain:
        return None
    return VelocityChain(
        float(chain["lowpass_hz"]), int(chain["lowpass_order"]), float(chain["differentiator_hz"])
    )


def _velocity_chain_errors(model: IdentifiedModel, truth_rig: TruthRig) -> dict[str, Any]:
    """The chain identified from the data against the true one: ``velocity_chain`` with
    the low-pass corner, the differentiator's corner and the gain (true 1) as
    ``{true, identified, error_pct, z}``, ``lowpass_order`` (true, identified,
    ``agrees``) and ``within_3_sigma`` (the order right, every ``|z| <= 3``); empty
    without either."""
    est, true = model.velocity_chain, true_velocity_chain(truth_rig)
    if est is None or true is None:
        return {}
    out: dict[str, Any] = {}
    for name, t in (("lowpass_hz", true.lowpass_hz), ("differentiator_hz",
                    true.differentiator_hz), ("gain", 1.0)):  # fmt: skip
        value = float(getattr(est, name))
        out[name] = {**_compare(value, t), "z": _z(value, t, getattr(est, f"{name}_stderr"))}
    agrees = est.lowpass_order == true.lowpass_order
    out["lowpass_order"] = {"true": true.lowpass_order, "identified": est.lowpass_order,
                            "agrees": agrees}  # fmt: skip
    zs = [out[k]["z"] for k in ("lowpass_hz", "differentiator_hz", "gain")]
    out["within_3_sigma"] = bool(agrees and all(z is not None and abs(z) <= 3.0 for z in zs))
    return {"velocity_chain": out}


def validate_model(model: IdentifiedModel, truth_rig: TruthRig) -> dict[str, Any]:
    """Identified model against the true rig.

    Returns
    -------
    dict
        ``frequencies_hz``, ``damping_ratios``, ``story_stiffness_N_per_m`` (frame),
        ``tested_story_stiffness_N_per_m`` (frame + k_h at floor 1),
        ``tendon_horizontal_stiffness_N_per_m``, ``masses_kg``: each ``{true,
        identified, error_pct, max_abs_error_pct[, target_pct, within_target]}``;
        ``actuator_delay_s`` (``error_ms``, ``target_ms``), ``actuator_bandwidth_hz``,
        ``actuator_gain`` (%), ``damping_C`` (relative Frobenius error, %),
        ``velocity_chain`` (the identified chain against the true one, in its stated
        errors: :func:`_velocity_chain_errors`; outside ``all_within_target``),
        ``not_identified`` (model parts taken from nominal values), ``all_within_target``.
        JSON-ready.

    Raises
    ------
    ValueError
        The model and the truth have different numbers of floors.
    """
    n_true = truth_rig.masses_kg.size
    n = np.asarray(model.masses_kg).size
    if n != n_true:
        raise ValueError(
            f"validate_model: model has {n} floors, {TRUTH_DIR}/{RIG_FILE} has {n_true}"
        )
    not_identified = [
        s.name for s in model.steps if str(s.params.get("status", "")) == NOT_IDENTIFIED
    ]
    out: dict[str, Any] = {
        **_structure_errors(model, truth_rig),
        **_tested_stiffness_errors(model, truth_rig),
        **_damping_matrix_errors(model, truth_rig, n),
        **_actuator_errors(model, truth_rig),
        **_velocity_chain_errors(model, truth_rig),
    }
    out["not_identified"] = not_identified
    out["all_within_target"] = all(
        v.get("within_target", True) for v in out.values() if isinstance(v, dict)
    )
    return to_jsonable(out)


# ---------------------------------------------------------------------- loop health


def true_frame_model(rig: TruthRig) -> StructuralModel:
    """The true structure without the tendons: a frame rig's own condensed stiffness
    (``[frame] stiffness_K_N_per_m``, a full matrix) with its dynamic masses and full
    damping matrix; else the shear building of the story stiffnesses. (A frame rig's
    ``structure.frame_story_stiffness_N_per_m`` is the shear building with the frame's
    natural frequencies, not the frame: on the loop it put the true gain margins
    4-10 % above the gain at which the rig limit-cycles, docs/virtual-lab.md.)"""
    n = rig.masses_kg.size
    C = None if rig.damping_C is None else rig.damping_C.reshape(n, n)
    frame_table = rig.raw.get("frame")
    if isinstance(frame_table, Mapping) and C is not None:
        K = np.asarray(frame_table["stiffness_K_N_per_m"], float).reshape(n, n)
        return StructuralModel(M=np.diag(rig.masses_kg), K=K, C=C, control_floor=rig.control_floor)
    zeta = None if C is not None else rig.damping_ratios
    return shear_building(rig.masses_kg, rig.frame_story_stiffness_N_per_m, C=C,
                          damping_ratios=zeta, control_floor=rig.control_floor)  # fmt: skip


def true_loop_spec(rig: TruthRig) -> LoopSpec:
    """The true rig's loop (``rig.toml``): true frame (:func:`true_frame_model`), ``k_h``
    and actuator (a frame rig's servo as the order-2 actuator,
    :func:`~pipeline.formats.truth.servo_order2_equivalents`: its linear part exactly),
    the nominal ``k_h`` the controller divides by, its rate and delay on the lab's
    physics step, the true velocity chain (KeyError where the file lacks an entry)."""
    timing = rig.raw["timing"]
    rate = float(timing["controller_rate_hz"])
    frame = true_frame_model(rig)
    delay, gain = float(rig.actuator_delay_s or 0.0), float(rig.actuator_gain or 1.0)
    substeps = max(1, round(float(timing["physics_rate_hz"]) / rate))
    vc = true_velocity_chain(rig)
    if vc is None:
        raise KeyError(f"{TRUTH_DIR}/{RIG_FILE} has no [velocity_chain]")
    return LoopSpec(
        model=frame,
        tendon_horizontal_stiffness_N_per_m=rig.tendon_horizontal_stiffness_N_per_m,
        command_stiffness_N_per_m=float(rig.raw["tendons"]["nominal_horizontal_stiffness_N_per_m"]),
        actuator=ActuatorDynamics(rig.actuator_bandwidth_hz, delay, gain)
        if not rig.servo
        else ActuatorDynamics(servo_order=2, **rig.servo),
        controller=DigitalController(rate, int(timing["controller_delay_samples"]), substeps),
        velocity_chain=vc,
    )


def validate_loop_health(
    r: TrialResult, df: TruthTable | pd.DataFrame, spec: LoopSpec | None
) -> dict[str, Any]:
    """A trial's loop health against truth: each quiet window's force beside the true
    force over the same span, ``limit_cycle`` beside the true pre-start force RMS above
    :data:`~pipeline.loop_health.LIMIT_CYCLE_FRACTION` of u_max, and the identified
    loop's margins beside the true rig's (``spec``, :func:`true_loop_spec`)."""
    h = r.loop_health
    assert h is not None
    out: dict[str, Any] = {"u_max_N": h.u_max_N, "gain_margin": h.gain_margin}
    out.update(phase_margin_deg=h.phase_margin_deg, critical_hz=h.critical_hz)
    table = truth_table(df)
    t, f = table.column(TIME), table.column(CONTROL_FORCE)
    for w in h.windows:
        span = (t >= w.t_start_s - TIME_TOLERANCE_S) & (t <= w.t_end_s + TIME_TOLERANCE_S)
        tw = force_window(w.label, t, f, span)
        if tw is None:
            continue
        out[w.label] = {
            "force_rms_N": w.force_rms_N,
            "true_force_rms_N": tw.force_rms_N,
            "true_fraction_of_u_max": tw.force_rms_N / h.u_max_N,
            "dominant_hz": w.dominant_hz,
            "true_dominant_hz": tw.dominant_hz,
        }
        if w.label == "pre_start":
            flagged = any(  # the pre-start window's flag (not the post-excitation one)
                fl.kind == FlagKind.LIMIT_CYCLE and (fl.t_start_s or 0.0) < 0.0 for fl in h.flags
            )
            true_lc = tw.force_rms_N > LIMIT_CYCLE_FRACTION * h.u_max_N
            out.update(limit_cycle=flagged, true_limit_cycle=true_lc)
            out["limit_cycle_agrees"] = flagged == true_lc
    if spec is not None and r.controller is not None:
        spec = dataclasses.replace(spec, command_formulation=command_formulation(r.controller))
        m = law_margins(spec, controller_law(r.controller))
        out.update(true_gain_margin=m.gain_margin, true_phase_margin_deg=m.phase_margin_deg)
        out["true_critical_hz"] = m.critical_hz
        out["gain_margin_err_pct"] = 100 * (h.gain_margin / m.gain_margin - 1)
    return out


def _validate_loop_health(
    results: Sequence[TrialResult], truth: _DayTruth
) -> tuple[dict[str, Any], list[str]]:
    """Per controlled trial with loop health and truth, :func:`validate_loop_health`."""
    notes: list[str] = []
    todo = [(r, truth.trials[r.outcome.stem]) for r in results
            if r.loop_health is not None and r.outcome.stem in truth.trials]  # fmt: skip
    spec: LoopSpec | None = None
    try:
        spec = true_loop_spec(truth.rig) if todo else None
    except (KeyError, TypeError, ValueError) as exc:
        notes.append(f"true-rig margins not computed: {type(exc).__name__}: {exc}")
    return {r.outcome.stem: validate_loop_health(r, df, spec) for r, df in todo}, notes


# ------------------------------------------------------------------------------ day


@dataclass(frozen=True)
class _DayTruth:
    """A day's truth, its trial tables read column by column (a long run's table is
    never in memory whole)."""

    rig: TruthRig
    trials: Mapping[str, TruthTable]

    @property
    def true_k_h_N_per_m(self) -> float:
        """The true tendons' horizontal stiffness (the piston force's truth)."""
        return float(self.rig.tendon_horizontal_stiffness_N_per_m)

    @classmethod
    def of(cls, truth: Truth) -> _DayTruth:
        return cls(truth.rig, {s: truth_table(df) for s, df in truth.trials.items()})

    @classmethod
    def read(cls, day_dir: str | Path) -> _DayTruth | None:
        """As :func:`~pipeline.formats.truth.load_truth` (``None`` without ``truth/``,
        the same errors), the trial tables' columns read when used."""
        tdir = Path(day_dir) / TRUTH_DIR
        if not tdir.is_dir():
            return None
        rig_path = tdir / RIG_FILE
        rig = TruthRig.from_mapping(read_rig_truth(rig_path), str(rig_path))
        trials = {p.stem: ParquetTruthTable(p, TIME) for p in sorted(tdir.glob(f"*{TRIAL_SUFFIX}"))}
        return cls(rig, trials)


def _day_inputs(
    kinematics: Mapping[str, Kinematics] | Sequence[TrialResult],
    simulations: Mapping[str, SimulationResult] | None,
) -> tuple[dict[str, Kinematics], dict[str, SimulationResult]]:
    """Kinematics and re-simulations by stem, from either form :func:`validate_day` takes."""
    kins: dict[str, Kinematics] = {}
    sims: dict[str, SimulationResult] = {}
    if isinstance(kinematics, Mapping):
        kins = dict(kinematics)
    else:
        for r in kinematics:
            if r.kinematics is not None:
                kins[r.outcome.stem] = r.kinematics
            if r.simulation is not None:
                sims[r.outcome.stem] = r.simulation
    sims.update(simulations or {})
    return kins, sims


def _validate_reconstructions(
    kins: Mapping[str, Kinematics], truth: _DayTruth, t_min_s: float | None
) -> tuple[dict[str, Any], list[str]]:
    """Per stem, :func:`validate_kinematics`; and the notes (no truth, failures)."""
    notes: list[str] = []
    recon: dict[str, Any] = {}
    for stem in sorted(kins):
        df = truth.trials.get(stem)
        if df is None:
            notes.append(f"{stem}: no {TRUTH_DIR}/{trial_file_name(stem)}")
            continue
        try:
            recon[stem] = validate_kinematics(
                kins[stem], df, t_min_s=t_min_s, true_k_h_N_per_m=truth.true_k_h_N_per_m
            )
        except ValueError as exc:
            notes.append(f"{stem}: reconstruction not validated: {exc}")
    return recon, notes


def _validate_simulations(
    sims_in: Mapping[str, SimulationResult], truth: _DayTruth, t_min_s: float | None
) -> tuple[dict[str, Any], list[str]]:
    """Per stem with truth, :func:`validate_simulation`; and the notes (failures)."""
    notes: list[str] = []
    sims: dict[str, Any] = {}
    for stem in sorted(sims_in):
        df = truth.trials.get(stem)
        if df is None:
            continue
        try:
            sims[stem] = validate_simulation(
                sims_in[stem], df, t_min_s=t_min_s, true_k_h_N_per_m=truth.true_k_h_N_per_m
            )
        except ValueError as exc:
            notes.append(f"{stem}: simulation not validated: {exc}")
    return sims, notes


def _kinds(kinematics: Mapping[str, Kinematics] | Sequence[TrialResult]) -> dict[str, str]:
    """Trial kind by stem, where the input says it (trial results do)."""
    if isinstance(kinematics, Mapping):
        return {}
    return {r.outcome.stem: r.outcome.kind for r in kinematics}


def peak_displacement_summary(
    recon: Mapping[str, Mapping[str, Any]], kinds: Mapping[str, str] | None = None
) -> dict[str, Any]:
    """The day's peak-displacement errors against truth (the ``peak_displacement`` block).

    Over the earthquake trials (every trial when ``kinds`` is not known) and their
    floors: ``worst_pct`` (signed, of ``rel_disp_m``, the estimate Table 1 uses) and
    where (``worst_trial``, ``worst_floor``), ``by_method`` (the worst |error| of every
    displacement estimate), ``per_floor`` (worst signed error of ``rel_disp_m`` per
    floor), ``target_pct`` (:data:`PEAK_DISP_TARGET_PCT`) and ``within_target``.
    """
    stems = [s for s in sorted(recon) if not kinds or kinds.get(s) == "earthquake"]
    worst: tuple[float, str, str] = (math.nan, "", "")
    by_method: dict[str, float] = {}
    per_floor: dict[str, float] = {}
    for stem in stems:
        for fl, errs in recon[stem].get("floors", {}).items():
            v = errs.get("rel_disp", {}).get("peak_value_err_pct")
            if v is None or not math.isfinite(v):
                continue
            if not abs(v) <= abs(worst[0]):  # NaN at first
                worst = (v, stem, fl)
            if not abs(v) <= abs(per_floor.get(fl, math.nan)):
                per_floor[fl] = v
            for m, e in errs.get("rel_disp_by_method", {}).items():
                mv = e.get("peak_value_err_pct")
                if mv is not None and math.isfinite(mv):
                    by_method[m] = max(by_method.get(m, 0.0), abs(mv))
    return {
        "trials": "earthquake" if kinds else "all",
        "n_trials": len(stems),
        "estimate": "rel_disp_m (kalman_smoothed)",
        "worst_pct": worst[0],
        "worst_trial": worst[1],
        "worst_floor": worst[2],
        "per_floor": dict(sorted(per_floor.items())),
        "by_method": dict(sorted(by_method.items())),
        "target_pct": PEAK_DISP_TARGET_PCT,
        "within_target": bool(math.isfinite(worst[0]) and abs(worst[0]) <= PEAK_DISP_TARGET_PCT),
    }


def validate_day(
    day_dir: str | Path,
    kinematics: Mapping[str, Kinematics] | Sequence[TrialResult],
    model: IdentifiedModel | None,
    *,
    simulations: Mapping[str, SimulationResult] | None = None,
    truth: Truth | None = None,
    t_min_s: float | None = 0.0,
) -> dict[str, Any]:
    """The ``validation`` block of ``summary.json`` (docs/outputs.md), JSON-ready.

    Parameters
    ----------
    day_dir
        The raw day folder (``truth/`` inside it).
    kinematics
        Reconstructed kinematics by trial stem, or the day's
        :class:`~pipeline.data.TrialResult` list (their ``kinematics`` and
        ``simulation`` are used; trials without kinematics are skipped).
    model
        The identified model (``None`` if identification failed).
    simulations
        Optional re-simulations by trial stem (added to those of the trial results).
    truth
        Already loaded truth (default: ``day_dir``'s ``truth/``, each trial table read
        column by column as it is compared; :func:`~pipeline.formats.truth.load_truth` of
        ``day_dir``).
    t_min_s
        See :func:`validate_kinematics`.

    Returns
    -------
    dict
        ``{}`` when the day has no truth; else ``truth_dir``, ``reconstruction``
        (per stem, :func:`validate_kinematics`), ``peak_displacement``
        (:func:`peak_displacement_summary`), ``identification``
        (:func:`validate_model`, or absent), ``simulation`` (per stem, where given),
        ``loop_health`` (per controlled trial of a result list,
        :func:`validate_loop_health`),
        ``targets`` and ``notes`` (trials without truth, failures of a comparison).
    """
    tr = _DayTruth.of(truth) if truth is not None else _DayTruth.read(day_dir)
    if tr is None:
        return {}
    kins, sims_in = _day_inputs(kinematics, simulations)
    recon, notes = _validate_reconstructions(kins, tr, t_min_s)
    out: dict[str, Any] = {"truth_dir": TRUTH_DIR, "reconstruction": recon}
    if recon:
        out["peak_displacement"] = peak_displacement_summary(recon, _kinds(kinematics))
    if model is not None:
        try:
            out["identification"] = validate_model(model, tr.rig)
        except ValueError as exc:
            notes.append(f"identification not validated: {exc}")
    else:
        notes.append("no identified model to validate")
    if sims_in:
        out["simulation"], sim_notes = _validate_simulations(sims_in, tr, t_min_s)
        notes += sim_notes
    if not isinstance(kinematics, Mapping):
        loop, loop_notes = _validate_loop_health(kinematics, tr)
        if loop:
            out["loop_health"] = loop
        notes += loop_notes
    out["targets"] = dict(TARGETS)
    out["notes"] = notes
    return to_jsonable(out)
