"""Sweeps of control designs over a day's identified model and measured records.

For every earthquake excitation of the day (the measured table acceleration of its
uncontrolled trial) and every point of the grid (law, order, peak force), the law is
designed at that peak force on the *identified* frame model (the project's own
equal-peak design step: LQR's R tuned, alpha iterated per Eq. 17), then simulated in
the tendon loop with the identified actuator; peaks and reductions against the
uncontrolled simulation are tabulated in ``sweep.csv``. Grid points run on the same
executor as the day's trials (``--jobs`` or ``--scheduler``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.data import G_M_S2, IdentifiedModel
from pipeline.physics.design import DesignCase, LawSpec, design_equal_peak
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.simulate import (
    ActuatorDynamics,
    DigitalController,
    direct_force_plant,
    result_from_loop,
    simulate_loop,
    tendon_plant,
)

log = logging.getLogger(__name__)

__all__ = ["SweepConfig", "SweepPoint", "run_sweep", "sweep_point"]


@dataclass(frozen=True)
class SweepConfig:
    """The design grid.

    ``laws``: law kinds (``lqr``, ``bang_bang``, ``modified_bang_bang``);
    ``orders``: modified bang-bang orders; ``peak_forces_kN``: design peak forces;
    ``controller_rate_hz`` / ``delay_samples``: the digital controller simulated.
    """

    laws: tuple[str, ...] = ("lqr", "modified_bang_bang")
    orders: tuple[int, ...] = (1, 2, 3)
    peak_forces_kN: tuple[float, ...] = (0.5, 0.75, 1.0, 1.25, 1.5)
    controller_rate_hz: float = 500.0
    delay_samples: int = 1

    def __post_init__(self) -> None:
        for law in self.laws:
            if law not in ("lqr", "bang_bang", "modified_bang_bang"):
                raise ValueError(f"laws: unknown law {law!r}")
        for o in self.orders:
            if not 1 <= o <= 4:
                raise ValueError(f"orders: {o} is not in 1..4")
        if any(not f > 0 for f in self.peak_forces_kN):
            raise ValueError("peak_forces_kN must all be > 0")

    def grid(self) -> list[tuple[str, int | None, float]]:
        pts: list[tuple[str, int | None, float]] = []
        for law in self.laws:
            orders: tuple[int | None, ...] = self.orders if law == "modified_bang_bang" else (None,)
            for o in orders:
                for f in self.peak_forces_kN:
                    pts.append((law, o, f))
        return pts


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


def _loop_peaks(point: SweepPoint, law: Any) -> dict[str, float]:
    from pipeline.resimulate import frame_model, tested_model

    m = point.model
    a = m.actuator
    act = ActuatorDynamics(bandwidth_hz=a.bandwidth_hz, delay_s=a.delay_s, gain=a.gain)
    h = point.controller.sim_dt_s
    n = round(point.record.duration_s / h)
    w = np.interp(h * np.arange(n + 1), point.record.t_s, point.record.acc_m_s2)
    if law is None:
        plant = direct_force_plant(tested_model(m))
        from pipeline.physics.control import NoControl

        res = simulate_loop(plant, NoControl(), w, point.controller)
        delay = 0.0
    else:
        plant = tendon_plant(
            frame_model(m),
            tendon_horizontal_stiffness_N_per_m=m.tendon_horizontal_stiffness_N_per_m,
            command_stiffness_N_per_m=point.command_stiffness_N_per_m,
            actuator=act,
        )
        delay = act.delay_s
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
    from pipeline.resimulate import frame_model

    case = DesignCase(frame_model(point.model), point.record, point.controller)
    spec = LawSpec(point.law, point.order)
    law = design_equal_peak(case, point.peak_force_kN * 1e3, [spec])[spec.label]
    row: dict[str, Any] = {
        "excitation": point.excitation,
        "law": point.law,
        "order": point.order,
        "design_peak_force_kN": point.peak_force_kN,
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
        SweepPoint(model, rec, name, law, order, f, ctrl, command_stiffness_N_per_m)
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


def cli_sweep(args: Any) -> int:
    """``shaketable sweep DAY``: the grid over the day's identified model and records."""
    from pipeline.cli import EXIT_OK
    from pipeline.config import load_config
    from pipeline.executors import make_executor
    from pipeline.io import atomic_write_text
    from pipeline.orchestrate import day_model_and_records

    cfg = load_config(args.config)
    day = Path(args.day)
    out = Path(args.out) if args.out else Path("reports") / day.name / "sweep"
    with make_executor(args.jobs, args.scheduler) as ex:
        model, records, k_cmd = day_model_and_records(day, cfg, ex)
        df = run_sweep(model, records, cfg.sweep, ex, k_cmd)
    atomic_write_text(out / "sweep.csv", df.to_csv(index=False))
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(df.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    print(f"-> {out / 'sweep.csv'}")
    return EXIT_OK
