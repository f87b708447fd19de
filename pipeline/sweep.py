"""Sweeps of control designs over a day's identified model and measured records.

For every earthquake excitation of the day (the measured table acceleration of its
uncontrolled trial) and every point of the grid (law, order, peak force), the law is
designed at that peak force on the *identified* frame model (the project's own
equal-peak design step: LQR's R tuned, alpha iterated per Eq. 17), then simulated in
the tendon loop with the identified actuator; peaks and reductions against the
uncontrolled simulation are tabulated in ``sweep.csv``.

What "peak force" is measured on is ``design_plant``: ``"tendon"`` (default) tunes the
peak force *applied* in the identified tendon loop (identified k_h and actuator, the
controller's nominal command stiffness) to the target
(:class:`pipeline.physics.design.TendonDesignCase`), as the virtual lab's own designs
do; ``"frame"`` tunes it on the frame with an ideal force
actuator, and the actuator's lag then adds tens of percent to the applied force
(the passive tendon stiffness is cancelled only in part). Grid points run on the same
executor as the day's trials (``--jobs`` or ``--scheduler``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from pipeline.config import SweepConfig
from pipeline.data import G_M_S2, IdentifiedModel
from pipeline.physics.control import NoControl
from pipeline.physics.design import (
    DesignCase,
    LawSpec,
    TendonDesignCase,
    design_equal_applied_peak,
    peak_force_N,
    weight_Q,
)
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.models import (
    frame_model,
    identified_actuator,
    identified_tendon_plant,
    identified_tested_plant,
)
from pipeline.physics.simulate import (
    DigitalController,
    ground_on_grid,
    result_from_loop,
    simulate_loop,
)

log = logging.getLogger(__name__)

__all__ = ["SweepConfig", "SweepPoint", "design_case", "run_sweep", "sweep_point"]


@dataclass(frozen=True)
class SweepPoint:
    model: IdentifiedModel
    record: GroundMotion
    excitation: str
    law: str
    order: int | None
    peak_force_kN: float
    controller: DigitalController
    command_stiffness_N_per_m: float
    design_plant: str = "tendon"
    design_weight: str = "acceleration"


def design_case(point: SweepPoint) -> DesignCase:
    """The case a grid point's law is designed on (``design_plant``)."""
    frame = frame_model(point.model)
    if point.design_plant == "frame":
        return DesignCase(frame, point.record, point.controller)
    return TendonDesignCase(
        model=frame,
        ground=point.record,
        controller=point.controller,
        actuator=identified_actuator(point.model),
        tendon_horizontal_stiffness_N_per_m=point.model.tendon_horizontal_stiffness_N_per_m,
        command_stiffness_N_per_m=point.command_stiffness_N_per_m,
    )


def _loop_peaks(point: SweepPoint, law: Any) -> dict[str, float]:
    m = point.model
    w = ground_on_grid(point.record, point.controller.sim_dt_s)
    if law is None:
        plant = identified_tested_plant(m)
        res = simulate_loop(plant, NoControl(), w, point.controller)
    else:
        plant = identified_tendon_plant(
            m, command_stiffness_N_per_m=point.command_stiffness_N_per_m
        )
        delay = identified_actuator(m).delay_s
        res = simulate_loop(plant, law, w, point.controller, actuator_delay_s=delay)
    sim = result_from_loop(plant, res)
    top = sim.rel_disp_m.shape[1] - 1
    return {
        "peak_rel_disp_cm": float(np.max(np.abs(sim.rel_disp_m[:, top])) * 100),
        "peak_abs_acc_g": float(np.max(np.abs(sim.abs_acc_m_s2[:, top])) / G_M_S2),
        "peak_control_force_kN": float(np.max(np.abs(sim.control_force_N)) / 1e3) if law else 0.0,
    }


def sweep_point(point: SweepPoint) -> dict[str, Any]:
    """Design and simulate one grid point (a top-level function, for executors)."""
    case = design_case(point)
    spec = LawSpec(point.law, point.order)
    Q = weight_Q(case.model, point.design_weight)
    law = design_equal_applied_peak(case, point.peak_force_kN * 1e3, [spec], Q=Q)[spec.label]
    row: dict[str, Any] = {
        "excitation": point.excitation,
        "law": point.law,
        "order": point.order,
        "design_plant": point.design_plant,
        "design_weight": point.design_weight,
        "design_peak_force_kN": point.peak_force_kN,
        # the peak force of the design simulation: the design's target, met by
        # construction (the tuning's tolerance)
        "design_sim_peak_force_kN": peak_force_N(case, law) / 1e3,
    }
    row.update(_loop_peaks(point, law))
    return row


def run_sweep(
    model: IdentifiedModel,
    records: dict[str, GroundMotion],
    config: SweepConfig,
    executor: Any,
    command_stiffness_N_per_m: float,
) -> pd.DataFrame:
    """Run the grid over every record; reductions against the uncontrolled loop."""
    ctrl = DigitalController(config.controller_rate_hz, config.delay_samples)
    points = [
        SweepPoint(
            model,
            rec,
            name,
            law,
            order,
            f,
            ctrl,
            command_stiffness_N_per_m,
            config.design_plant,
            config.design_weight,
        )
        for name, rec in records.items()
        for (law, order, f) in config.grid()
    ]
    outs = executor.map(sweep_point, points)
    rows = []
    for p, o in zip(points, outs, strict=True):
        if o.ok:
            rows.append(o.value)
        else:
            rows.append(
                {
                    "excitation": p.excitation,
                    "law": p.law,
                    "order": p.order,
                    "design_peak_force_kN": p.peak_force_kN,
                    "error": o.error,
                }
            )
    df = pd.DataFrame(rows)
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
    return df
