"""Sweeps of control designs over a day's identified model and measured records.

For every earthquake excitation of the day (the measured table acceleration of its
uncontrolled trial) and every point of the grid (law, order, peak force, design gain
margin: :meth:`pipeline.config.SweepConfig.design_grid`), the law is designed at that
peak force on the *identified* frame model with the project's equal-peak design step
(:mod:`pipeline.physics.design`, on the ``design_plant`` case), then simulated in the
tendon loop with the identified actuator, under the controller record's command
formulation (``x_cmd = x_c + u / k_h`` brace-cancelling, or ``u / k_h``, the paper's:
:func:`pipeline.physics.recorded_controller.command_formulation`, as re-simulation
follows it; under the paper's the laws are designed on the braced structure and the
force reported is the piston's ``k_h x_a``). Per point ``sweep.csv`` holds the peaks and
reductions, the loop's small-signal margins (:mod:`pipeline.physics.loop`), a
limit-cycle test (the same loop on a quiet record with white noise on the
controller's inputs) and the reduction margins over LQR at the same record and peak
force; docs/outputs.md lists the columns. Grid points run on the day's executor;
:func:`pipeline.report.sweep.write_sweep_page` draws the page.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from pipeline.config import SweepConfig
from pipeline.data import G_M_S2, IdentifiedModel
from pipeline.physics.control import (
    BRACE_CANCELLING,
    PAPER_FORMULATION,
    ControlLaw,
    LinearFeedback,
    NoControl,
)
from pipeline.physics.design import (
    DesignCase,
    LawSpec,
    TendonDesignCase,
    design_equal_applied_peak,
    peak_force_N,
    weight_Q,
)
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.loop import LoopSpec, below_margin, law_margins
from pipeline.physics.models import (
    frame_model,
    identified_actuator,
    identified_tendon_plant,
    identified_tested_plant,
)
from pipeline.physics.recorded_controller import DEFAULT_VELOCITY_CHAIN
from pipeline.physics.simulate import (
    DigitalController,
    LoopPlant,
    VelocityChain,
    ground_on_grid,
    result_from_loop,
    simulate_loop,
    with_analog_velocity,
)
from pipeline.reconstruct.forces import piston_force_N

log = logging.getLogger(__name__)

__all__ = [
    "SweepConfig",
    "SweepPoint",
    "design_case",
    "quiet_force_rms_N",
    "run_sweep",
    "sweep_loop",
    "sweep_point",
]


@dataclass(frozen=True)
class SweepPoint:
    """One grid point: the law (kind, order, peak force, design gain margin) designed
    and simulated on ``record`` in the identified loop (:func:`sweep_point`)."""

    model: IdentifiedModel
    record: GroundMotion
    excitation: str
    law: str
    order: int | None
    peak_force_kN: float
    controller: DigitalController
    command_stiffness_N_per_m: float
    design_plant: str = "tendon"
    design_weight: str = "acceleration_energy"
    design_margin: float = 0.0
    config: SweepConfig = field(default_factory=SweepConfig)
    velocity_chain: VelocityChain | None = DEFAULT_VELOCITY_CHAIN
    #: the controller record's ``command_formulation`` (brace-cancelling or the paper's)
    command_formulation: str = BRACE_CANCELLING


def design_case(point: SweepPoint) -> DesignCase:
    """The case a grid point's law is designed on (``design_plant``): the tendon loop
    under the point's command formulation, or the structure the law sees with an ideal
    force actuator (the frame; the braced structure under the paper's formulation)."""
    frame = frame_model(point.model)
    if point.design_plant == "frame":
        if point.command_formulation == PAPER_FORMULATION:
            k_h = point.model.tendon_horizontal_stiffness_N_per_m
            return DesignCase(frame.with_stiffness_added(k_h), point.record, point.controller)
        return DesignCase(frame, point.record, point.controller)
    return TendonDesignCase(
        model=frame,
        ground=point.record,
        controller=point.controller,
        actuator=identified_actuator(point.model),
        tendon_horizontal_stiffness_N_per_m=point.model.tendon_horizontal_stiffness_N_per_m,
        command_stiffness_N_per_m=point.command_stiffness_N_per_m,
        velocity_chain=point.velocity_chain,
        command_formulation=point.command_formulation,
    )


def sweep_loop(point: SweepPoint) -> LoopSpec:
    """The small-signal loop a point's margins are taken on: the identified tendon
    loop with the velocity chain (whatever the design plant)."""
    return LoopSpec(
        model=frame_model(point.model),
        tendon_horizontal_stiffness_N_per_m=point.model.tendon_horizontal_stiffness_N_per_m,
        command_stiffness_N_per_m=point.command_stiffness_N_per_m,
        actuator=identified_actuator(point.model),
        controller=point.controller,
        velocity_chain=point.velocity_chain,
        command_formulation=point.command_formulation,
    )


def _controlled_plant(point: SweepPoint) -> LoopPlant:
    plant = identified_tendon_plant(
        point.model, command_stiffness_N_per_m=point.command_stiffness_N_per_m,
        command_formulation=point.command_formulation,
    )  # fmt: skip
    vc = point.velocity_chain
    if vc is None:
        return plant
    return with_analog_velocity(plant, lowpass_hz=vc.lowpass_hz, lowpass_order=vc.lowpass_order,
                                differentiator_hz=vc.differentiator_hz)  # fmt: skip


def _applied_force_N(point: SweepPoint, force_N: np.ndarray, disp_m: np.ndarray) -> np.ndarray:
    """The force the law applies: the tendon force (brace-cancelling), or the piston's
    ``k_h x_a`` = tendon force + ``k_h x_c`` (the paper's formulation, as re-simulation
    and the lab's design report it)."""
    if point.command_formulation != PAPER_FORMULATION:
        return force_N
    m = point.model
    x_c = np.asarray(disp_m)[:, m.control_floor - 1]
    return np.asarray(piston_force_N(force_N, x_c, m.tendon_horizontal_stiffness_N_per_m))


def _loop_peaks(point: SweepPoint, law: Any) -> dict[str, float]:
    m = point.model
    w = ground_on_grid(point.record, point.controller.sim_dt_s)
    if law is None:
        plant = identified_tested_plant(m)
        res = simulate_loop(plant, NoControl(), w, point.controller)
    else:
        plant = _controlled_plant(point)
        delay = identified_actuator(m).delay_s
        res = simulate_loop(plant, law, w, point.controller, actuator_delay_s=delay)
    sim = result_from_loop(plant, res)
    top = sim.rel_disp_m.shape[1] - 1
    force = _applied_force_N(point, sim.control_force_N, sim.rel_disp_m) if law else 0.0
    return {
        "peak_rel_disp_cm": float(np.max(np.abs(sim.rel_disp_m[:, top])) * 100),
        "peak_abs_acc_g": float(np.max(np.abs(sim.abs_acc_m_s2[:, top])) / G_M_S2),
        "peak_control_force_kN": float(np.max(np.abs(force)) / 1e3),
    }


def quiet_force_rms_N(point: SweepPoint, law: ControlLaw) -> float:
    """The limit-cycle test: the applied force's (:func:`_applied_force_N`) RMS over
    the last half of a quiet record (no ground motion, ``config.quiet_s`` long) of the
    point's loop, the controller's inputs read with seeded white noise
    (``quiet_noise_disp_m`` on the displacements, ``quiet_noise_vel_m_s`` on the
    velocities)."""
    cfg = point.config
    plant = _controlled_plant(point)
    ctrl = point.controller
    n_steps = round(cfg.quiet_s / ctrl.sim_dt_s)
    n_ctrl = n_steps // ctrl.substeps + 1
    n = len(point.model.masses_kg)
    sd = np.concatenate([np.full(n, cfg.quiet_noise_disp_m), np.full(n, cfg.quiet_noise_vel_m_s)])
    rng = np.random.default_rng(np.random.SeedSequence([cfg.quiet_seed, 0x51E]))
    noise = rng.standard_normal((n_ctrl, 2 * n)) * sd
    res = simulate_loop(plant, law, np.zeros(n_steps + 1), ctrl, noise=noise,
                        actuator_delay_s=identified_actuator(point.model).delay_s)  # fmt: skip
    tail_rows = res.t_s >= 0.5 * cfg.quiet_s
    tail = res.force_N[tail_rows]
    if point.command_formulation == PAPER_FORMULATION:
        disp = result_from_loop(plant, res).rel_disp_m
        tail = _applied_force_N(point, res.force_N, disp)[tail_rows]
    return float(np.sqrt(np.mean(tail**2)))


def _health(point: SweepPoint, law: ControlLaw) -> dict[str, Any]:
    """Margins on the sweep's loop and the limit-cycle test of one designed law."""
    cfg = point.config
    m = law_margins(sweep_loop(point), law)
    rms = quiet_force_rms_N(point, law)
    scale = point.peak_force_kN * 1e3 if isinstance(law, LinearFeedback) else law.u_max_N
    frac = rms / scale
    return {
        "gain_margin": m.gain_margin,
        "phase_margin_deg": m.phase_margin_deg,
        "crossover_hz": m.crossover_hz,
        "critical_hz": m.critical_hz,
        "below_min_margin": below_margin(m.gain_margin, cfg.min_gain_margin),
        "quiet_force_rms_N": rms,
        "quiet_force_rms_frac": frac,
        "limit_cycle": bool(frac > cfg.limit_cycle_fraction),
    }


def sweep_point(point: SweepPoint) -> dict[str, Any]:
    """Design and simulate one grid point (a top-level function, for executors)."""
    case = design_case(point)
    spec = LawSpec(point.law, point.order)
    Q = weight_Q(case.model, point.design_weight, energy_weight=point.config.design_energy_weight)
    law = design_equal_applied_peak(case, point.peak_force_kN * 1e3, [spec], Q=Q,
                                    min_gain_margin=point.design_margin)[spec.label]  # fmt: skip
    row: dict[str, Any] = {
        "excitation": point.excitation,
        "law": point.law,
        "order": point.order,
        "design_plant": point.design_plant,
        "design_weight": point.design_weight,
        "command_formulation": point.command_formulation,
        "design_peak_force_kN": point.peak_force_kN,
        "design_min_gain_margin": point.design_margin,
        # the peak force of the design simulation: the design's target, met by
        # construction (the tuning's tolerance)
        "design_sim_peak_force_kN": peak_force_N(case, law) / 1e3,
        "u_max_kN": law.u_max_N / 1e3 if math.isfinite(law.u_max_N) else math.nan,
        "alpha": getattr(law, "alpha", math.nan),
    }
    row.update(_loop_peaks(point, law))
    row.update(_health(point, law))
    return row


def _points(
    model: IdentifiedModel, records: dict[str, GroundMotion], config: SweepConfig,
    command_stiffness_N_per_m: float, velocity_chain: VelocityChain | None,
    command_formulation: str,
) -> list[SweepPoint]:  # fmt: skip
    ctrl = DigitalController(config.controller_rate_hz, config.delay_samples)
    k_cmd = command_stiffness_N_per_m
    # fmt: off
    return [
        SweepPoint(
            model=model, record=rec, excitation=name, law=law, order=order,
            peak_force_kN=f, controller=ctrl, command_stiffness_N_per_m=k_cmd,
            design_plant=config.design_plant, design_weight=config.design_weight,
            design_margin=margin, config=config, velocity_chain=velocity_chain,
            command_formulation=command_formulation,
        )
        for name, rec in records.items()
        for (law, order, f, margin) in config.design_grid()
    ]
    # fmt: on


def _margins_over_lqr(df: pd.DataFrame) -> pd.DataFrame:
    """``disp_margin_over_lqr_pts`` / ``acc_margin_over_lqr_pts``: each row's
    reductions minus LQR's at the same record and design peak force (NaN without an
    LQR point there)."""
    out = df.copy()
    for col, name in (("disp_reduction_pct", "disp"), ("acc_reduction_pct", "acc")):
        lqr = df[df["law"] == "lqr"].set_index(["excitation", "design_peak_force_kN"])[col]
        ref = [lqr.get((e, f), math.nan) for e, f in
               zip(df["excitation"], df["design_peak_force_kN"], strict=True)]  # fmt: skip
        out[f"{name}_margin_over_lqr_pts"] = df[col] - np.array(ref, dtype=float)
    return out


def run_sweep(
    model: IdentifiedModel,
    records: dict[str, GroundMotion],
    config: SweepConfig,
    executor: Any,
    command_stiffness_N_per_m: float,
    velocity_chain: VelocityChain | None = None,
    command_formulation: str = BRACE_CANCELLING,
) -> pd.DataFrame:
    """Run the grid over every record; reductions against the uncontrolled loop (the
    structure as tested, the actuator locked).

    ``command_formulation``: the controller records' (:class:`SweepInputs
    <pipeline.run.sweep_inputs.SweepInputs>`), brace-cancelling by default.

    ``velocity_chain``: the analog chain the controller reads its velocities through,
    as the day's trials recorded it (:func:`pipeline.run.sweep_inputs.day_model_and_records`);
    default the lab's circuit,
    :data:`~pipeline.physics.recorded_controller.DEFAULT_VELOCITY_CHAIN`.
    """
    chain = velocity_chain or DEFAULT_VELOCITY_CHAIN
    points = _points(model, records, config, command_stiffness_N_per_m, chain,
                     command_formulation)  # fmt: skip
    outs = executor.map(sweep_point, points)
    rows = []
    for p, o in zip(points, outs, strict=True):
        if o.ok:
            rows.append(o.value)
        else:
            rows.append({"excitation": p.excitation, "law": p.law, "order": p.order,
                         "design_peak_force_kN": p.peak_force_kN,
                         "design_min_gain_margin": p.design_margin, "error": o.error})  # fmt: skip
    df = pd.DataFrame(rows)
    ctrl = DigitalController(config.controller_rate_hz, config.delay_samples)
    base = {
        name: _loop_peaks(
            SweepPoint(model, rec, name, "none", None, 0.0, ctrl, command_stiffness_N_per_m), None
        )
        for name, rec in records.items()
    }
    df["uncontrolled_peak_rel_disp_cm"] = df["excitation"].map(
        lambda e: base[e]["peak_rel_disp_cm"]
    )
    df["uncontrolled_peak_abs_acc_g"] = df["excitation"].map(lambda e: base[e]["peak_abs_acc_g"])
    if "peak_rel_disp_cm" in df:
        df["disp_reduction_pct"] = 100 * (
            1 - df["peak_rel_disp_cm"] / df["uncontrolled_peak_rel_disp_cm"]
        )
        df["acc_reduction_pct"] = 100 * (
            1 - df["peak_abs_acc_g"] / df["uncontrolled_peak_abs_acc_g"]
        )
        df = _margins_over_lqr(df)
    return df
