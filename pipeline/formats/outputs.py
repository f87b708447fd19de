"""The outputs contract: the tables and JSON blocks that users and scripts read.

What a processed day's files hold (docs/outputs.md): the ``kinematics.parquet`` and
``simulation.parquet`` columns, ``summary.json`` and its ``model`` block. The stages
produce data objects (:mod:`pipeline.data`); this module alone turns them into the
documented columns and keys, so that the contract has one home.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from pipeline.data import (
    DayReportInput,
    IdentifiedModel,
    Kinematics,
    LoopHealth,
    QualityFlag,
    SimulationResult,
    VelocityChainEstimate,
    find_step,
)
from pipeline.io import to_jsonable

__all__ = [
    "NOT_IDENTIFIED",
    "NO_DATA",
    "TABLE1_FLAGS_COLUMN",
    "VELOCITY_METHODS",
    "cell_flags_text",
    "day_summary",
    "kinematics_columns",
    "loop_health_summary",
    "model_summary",
    "parse_cell_flags",
    "quality_flags_summary",
    "simulation_columns",
    "velocity_chain_summary",
]

#: The ``table1.csv`` column naming, per row, the cells computed from flagged data:
#: ``;``-separated ``column=kind`` entries (docs/outputs.md, "Marks in Table 1").
TABLE1_FLAGS_COLUMN = "flags"
#: The kind of an entry whose cell the data cannot support (the cell is empty):
#: ``column=no_data:<reason>``.
NO_DATA = "no_data"


def _entry_text(text: str) -> str:
    """``text`` safe inside one ``column=kind`` entry (no ``;``, no line break)."""
    return " ".join(str(text).replace(";", ",").split())


def cell_flags_text(entries: Iterable[tuple[str, str]]) -> str:
    """The ``flags`` cell of a row: ``column=kind`` entries joined by ``;`` (repeats
    dropped, order kept); ``""`` for none."""
    out = [f"{_entry_text(c)}={_entry_text(k)}" for c, k in entries]
    return ";".join(dict.fromkeys(out))


def parse_cell_flags(text: object) -> list[tuple[str, str]]:
    """The ``(column, kind)`` entries of a ``flags`` cell (inverse of
    :func:`cell_flags_text`; an empty or missing cell has none)."""
    if not isinstance(text, str) or not text.strip():
        return []
    out = []
    for part in text.split(";"):
        col, sep, kind = part.partition("=")
        if sep:
            out.append((col.strip(), kind.strip()))
    return out


#: Keys of ``Kinematics.velocity_estimates_m_s``, in a fixed order.
VELOCITY_METHODS: tuple[str, ...] = (
    "kalman_smoothed",
    "kalman_filtered",
    "chain_causal",
    "chain_zero_phase",
    "analog",
)


#: ``ProcessingStep.params["status"]`` of a model part taken from nominal values.
NOT_IDENTIFIED = "nominal, not identified"


def kinematics_columns(kin: Kinematics) -> dict[str, np.ndarray]:
    """The columns of the ``kinematics.parquet`` table of docs/outputs.md, in order (views
    of the kinematics' arrays, in their own dtype: :data:`pipeline.data.SAMPLE_DTYPE`,
    single precision; the table holds doubles: its writer converts a row group at a
    time, :func:`pipeline.io.atomic_write_parquet_columns`).

    Columns: ``t_s``; per floor ``floor<i>_rel_disp_m``, ``floor<i>_rel_vel_m_s``,
    ``floor<i>_abs_acc_m_s2``; ``control_force_N``; then the extras
    ``base_acc_m_s2``, ``floor<i>_rel_vel_<method>_m_s`` for every velocity estimate
    (methods in :data:`VELOCITY_METHODS` order, then any others),
    ``floor<i>_rel_disp_<method>_m`` for every displacement estimate (``kalman_smoothed``
    is ``floor<i>_rel_disp_m``; ``difference`` the two transducers' difference),
    ``actuator_disp_m`` when present, and ``piston_force_N`` (the piston's ``k_h x_a``,
    :attr:`~pipeline.data.Kinematics.piston_force_N`) under the paper's command
    formulation.
    """
    cols: dict[str, np.ndarray] = {"t_s": np.asarray(kin.t_s, dtype=float)}
    n = kin.n_stories
    for i in range(n):
        cols[f"floor{i + 1}_rel_disp_m"] = kin.rel_disp_m[:, i]
        cols[f"floor{i + 1}_rel_vel_m_s"] = kin.rel_vel_m_s[:, i]
        cols[f"floor{i + 1}_abs_acc_m_s2"] = kin.abs_acc_m_s2[:, i]
    cols["control_force_N"] = kin.control_force_N
    cols["base_acc_m_s2"] = kin.base_acc_m_s2
    methods = [m for m in VELOCITY_METHODS if m in kin.velocity_estimates_m_s]
    methods += [m for m in kin.velocity_estimates_m_s if m not in VELOCITY_METHODS]
    est: Mapping[str, np.ndarray] = kin.velocity_estimates_m_s
    for m in methods:
        for i in range(n):
            cols[f"floor{i + 1}_rel_vel_{m}_m_s"] = est[m][:, i]
    for m, d in kin.displacement_estimates_m.items():
        for i in range(n):
            cols[f"floor{i + 1}_rel_disp_{m}_m"] = d[:, i]
    if kin.actuator_disp_m is not None:
        cols["actuator_disp_m"] = kin.actuator_disp_m
    if kin.piston_force_N is not None:
        cols["piston_force_N"] = kin.piston_force_N
    return cols


def simulation_columns(sim: SimulationResult) -> dict[str, np.ndarray]:
    """The ``simulation.parquet`` columns (same as ``kinematics.parquet``), in order
    (views of the simulation's arrays): ``force_cmd_N`` and ``piston_force_N`` where the
    simulation has them."""
    cols: dict[str, np.ndarray] = {"t_s": sim.t_s}
    n = sim.rel_disp_m.shape[1]
    for i in range(n):
        cols[f"floor{i + 1}_rel_disp_m"] = sim.rel_disp_m[:, i]
    for i in range(n):
        cols[f"floor{i + 1}_rel_vel_m_s"] = sim.rel_vel_m_s[:, i]
    for i in range(n):
        cols[f"floor{i + 1}_abs_acc_m_s2"] = sim.abs_acc_m_s2[:, i]
    cols["control_force_N"] = sim.control_force_N
    if sim.force_cmd_N is not None:
        cols["force_cmd_N"] = sim.force_cmd_N
    if sim.piston_force_N is not None:
        cols["piston_force_N"] = sim.piston_force_N
    return cols


def model_summary(model: IdentifiedModel) -> dict[str, Any]:
    """The ``model`` block of ``summary.json`` (docs/outputs.md), JSON-ready.

    Keys: ``frequencies_hz``, ``damping_ratios`` (as tested), ``story_stiffness_N_per_m``
    (frame alone), ``tendon_horizontal_stiffness_N_per_m``, ``masses_kg``,
    ``weighed_masses_kg``, ``mass_scale``, ``mass_scale_used``,
    ``actuator`` (every :class:`~pipeline.data.ActuatorModel` field: ``servo_order``,
    ``bandwidth_hz``, ``delay_s``, ``gain``, the order-2 fields, ``..._stderr``) and
    ``servo_order_selection`` (the order's choice); extras ``control_floor``,
    ``mode_shapes`` (rows = floors), ``stderr`` (keyed like the fields),
    ``source_trials`` and ``not_identified`` (the parts taken from nominal values).
    """
    a = model.actuator
    structure = find_step(model.steps, "identify_structure")
    actuator = find_step(model.steps, "identify_actuator")
    not_identified = [
        str(s.name) for s in model.steps if str(s.params.get("status", "")) == NOT_IDENTIFIED
    ]
    return {
        "frequencies_hz": to_jsonable(model.frequencies_hz),
        "damping_ratios": to_jsonable(model.damping_ratios),
        "story_stiffness_N_per_m": to_jsonable(model.story_stiffness_N_per_m),
        "tendon_horizontal_stiffness_N_per_m": float(model.tendon_horizontal_stiffness_N_per_m),
        "locked_brace_stiffness_N_per_m": None
        if model.locked_brace_stiffness_N_per_m is None
        else float(model.locked_brace_stiffness_N_per_m),
        "masses_kg": to_jsonable(model.masses_kg),
        "weighed_masses_kg": None
        if model.weighed_masses_kg is None
        else to_jsonable(np.asarray(model.weighed_masses_kg, float)),
        "mass_scale": None if model.mass_scale is None else float(model.mass_scale),
        "mass_scale_used": bool(model.mass_scale_used),
        "actuator": {f.name: to_jsonable(getattr(a, f.name)) for f in dataclasses.fields(a)},
        "structure_model": model.structure_model,
        "stiffness_K_N_per_m": None
        if model.stiffness_K_N_per_m is None
        else to_jsonable(np.asarray(model.stiffness_K_N_per_m, float)),
        "model_selection": to_jsonable(
            None if structure is None else structure.params.get("model_selection")
        ),
        "servo_order_selection": to_jsonable(
            None if actuator is None else actuator.params.get("servo_order_selection")
        ),
        "control_floor": int(model.control_floor),
        "mode_shapes": to_jsonable(np.asarray(model.mode_shapes, float)),
        "damping_C_N_s_per_m": to_jsonable(np.asarray(model.damping_C, float)),
        "stderr": {str(k): to_jsonable(v) for k, v in model.stderr.items()},
        "source_trials": list(model.source_trials),
        "parameter_covariance": None
        if model.covariance is None
        else {
            "names": list(model.covariance.names),
            "values": to_jsonable(np.asarray(model.covariance.values, float)),
            "covariance": to_jsonable(np.asarray(model.covariance.covariance, float)),
        },
        "residual_spectrum": to_jsonable(dict(model.residual_spectrum)),
        "velocity_chain": velocity_chain_summary(model.velocity_chain),
        "not_identified": not_identified,
        "flags": [str(f) for f in model.flags],
        "quality_flags": quality_flags_summary(model.flags),
    }


def velocity_chain_summary(est: VelocityChainEstimate | None) -> dict[str, Any] | None:
    """The ``model.velocity_chain`` block of ``summary.json`` (docs/outputs.md): every
    :class:`~pipeline.data.VelocityChainEstimate` field, JSON-ready; None: not
    identified."""
    if est is None:
        return None
    return {f.name: to_jsonable(getattr(est, f.name)) for f in dataclasses.fields(est)}


def quality_flags_summary(flags: Iterable[QualityFlag]) -> list[dict[str, Any]]:
    """The ``quality_flags`` list of ``summary.json``: every flag with all its fields
    (:meth:`QualityFlag.as_dict`: kind, topic, time span, count, detail, its numbers
    and its text)."""
    return [f.as_dict() for f in flags]


def loop_health_summary(h: LoopHealth) -> dict[str, Any]:
    """A trial's ``loop_health`` block of ``summary.json`` (docs/outputs.md), JSON-ready
    (non-finite numbers as ``null``: a margin without its crossing below the Nyquist
    frequency, or not computed, then ``margin_error`` says why)."""
    windows = {
        w.label: {
            "t_start_s": w.t_start_s,
            "t_end_s": w.t_end_s,
            "n_samples": w.n_samples,
            "force_rms_N": w.force_rms_N,
            "force_rms_fraction_of_u_max": w.force_rms_N / h.u_max_N,
            "dominant_hz": w.dominant_hz,
            "saturated_fraction": w.saturated_fraction,
        }
        for w in h.windows
    }
    block = {
        "u_max_N": h.u_max_N,
        "quiet_windows": windows,
        "saturated_fraction": h.saturated_fraction,
        "force_cmd_rms_N": h.force_cmd_rms_N,
        "force_rms_error_N": h.force_rms_error_N,
        "force_lag_s": h.force_lag_s,
        "gain_margin": h.gain_margin,
        "phase_margin_deg": h.phase_margin_deg,
        "crossover_hz": h.crossover_hz,
        "critical_hz": h.critical_hz,
        "margin_error": h.margin_error,
        "margins": {
            m.break_point: {
                "gain_margin": m.gain_margin,
                "phase_margin_deg": m.phase_margin_deg,
                "sensitivity_peak": m.sensitivity_peak,
                "critical_hz": m.critical_hz,
                "crossover_hz": m.crossover_hz,
                "sensitivity_peak_hz": m.sensitivity_peak_hz,
            }
            for m in h.margins
        },
        "design_gain_margin": h.design_gain_margin,
        "design_gain_margin_difference": h.design_gain_margin_difference,
        "flags": [str(f) for f in h.flags],
    }
    return dict(to_jsonable(block))


def day_summary(day: DayReportInput) -> dict[str, Any]:
    """``summary.json`` (docs/outputs.md), JSON-ready.

    Keys: ``day``; ``trials``, one entry per raw file in file order (``trial_id``,
    ``file``, ``stem``, ``kind``, ``law``, ``status``, ``flags``, and ``order`` when the
    controller has one, ``error`` when it failed, ``loop_health`` for a controlled
    trial, :func:`loop_health_summary`, ``quality_flags``, the flags with their numbers,
    :func:`quality_flags_summary`); ``model`` (:func:`model_summary`,
    ``{}`` without a model); ``validation``; ``provenance``.
    """
    trials = []
    for r in day.trials:
        o = r.outcome
        entry: dict[str, Any] = {
            "trial_id": o.trial_id,
            "file": o.file,
            "stem": o.stem,
            "kind": o.kind,
            "law": o.law,
            "status": o.status,
            "flags": o.flags.texts(),
            "quality_flags": quality_flags_summary(o.flags),
        }
        if r.controller is not None and r.controller.order is not None:
            entry["order"] = r.controller.order
        if o.error:
            entry["error"] = o.error
        if r.loop_health is not None:
            entry["loop_health"] = loop_health_summary(r.loop_health)
        trials.append(entry)
    model_block: dict[str, Any] = {}
    if day.model is not None:
        model_block = model_summary(day.model)
    return {
        "day": day.day,
        "trials": trials,
        "model": model_block,
        "validation": dict(day.validation),
        "provenance": dict(day.provenance),
    }
