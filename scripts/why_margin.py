"""Why the paper's margin of the modified law over LQR is larger than the lab's.

Prints a table (docs/virtual-lab.md, "Why the paper's margin is larger"): the
modified bang-bang law's top-floor reductions minus LQR's, in percentage points, at
equal peak applied force, on the NOMINAL rig, as the loop grows from the paper's
idealisation to the lab's, for each weight Q:

* ``ideal``: the frame, an ideal force actuator (no lag, no delay), the controller at
  500 Hz without its sample delay, exact states; alpha from Eq. 17;
* ``+ actuator, delays``: the catalogue actuator (60 Hz, 2 ms) as a lag on the force and
  the controller's one-sample delay;
* ``+ tendon loop``: the force through the tendons, ``x_cmd = x_1 + u / k_h``;
* ``+ velocity chain``: the velocities read through the analog chain (the lab's design
  case before issue 12: it limit-cycles where the margin is below 1);
* ``+ gain margin 1.75``: alpha raised for that small-signal gain margin (the lab's
  design now).

Each row also gives the modified law's small-signal gain margin in that loop. The
uncontrolled reference is the structure as tested (tendons attached, actuator locked),
as on the lab day. Usage (about 4 minutes on 2 cores)::

    .venv/bin/python scripts/why_margin.py [--order 3] [--jobs 2] [--records el_centro,corralitos]
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.lab.design import CATALOGUE_ACTUATOR
from pipeline.lab.schedule import load_schedule
from pipeline.lab.trial import table_drive
from pipeline.physics.control import NoControl
from pipeline.physics.design import (
    DesignCase,
    LawSpec,
    TendonDesignCase,
    design_equal_applied_peak,
    loop_spec,
    weight_Q,
)
from pipeline.physics.ground_motion import load_record
from pipeline.physics.loop import law_margins
from pipeline.physics.simulate import (
    ActuatorDynamics,
    DigitalController,
    VelocityChain,
    direct_force_plant,
    ground_on_grid,
    result_from_loop,
    simulate_loop,
)
from pipeline.physics.structure import NOMINAL_RIG
from pipeline.report.advantage_over_lqr import study_cell

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "lab-2026-12-12.toml"
STAGES = ("ideal", "+ actuator, delays", "+ tendon loop", "+ velocity chain", "+ gain margin 1.75")
WEIGHT_NAMES = ("energy", "acceleration", "acceleration_energy")
#: The paper's simulated El Centro reductions (Table 1): LQR 31.6 / 34.5 %, modified
#: 48.5 / 43.0 %, displacement / acceleration.
PAPER_EL_CENTRO = (48.5 - 31.6, 43.0 - 34.5)


@dataclass(frozen=True)
class Job:
    record: str
    stage: str
    weight: str
    order: int


def _case(stage: str, record: str) -> tuple[DesignCase, float]:
    sched = load_schedule(CONFIG)
    ex = sched.excitations[record]
    drive = table_drive(load_record(ex.record), scale=ex.scale, rate_hz=250.0,
                        duration_s=ex.duration_s)  # fmt: skip
    assert ex.target_peak_force_kN is not None
    target = ex.target_peak_force_kN * 1e3
    frame = NOMINAL_RIG.frame_model()
    if stage == "ideal":
        return DesignCase(frame, drive, DigitalController(500.0, 0, 4), ActuatorDynamics()), target
    ctrl = DigitalController(500.0, 1, 4)
    if stage == "+ actuator, delays":
        return DesignCase(frame, drive, ctrl, CATALOGUE_ACTUATOR), target
    chain = None if stage == "+ tendon loop" else VelocityChain()
    kh = NOMINAL_RIG.tendons.horizontal_stiffness_N_per_m
    return TendonDesignCase(model=frame, ground=drive, controller=ctrl,
                            actuator=CATALOGUE_ACTUATOR, tendon_horizontal_stiffness_N_per_m=kh,
                            velocity_chain=chain), target  # fmt: skip


def _top_peaks(case: DesignCase, law) -> tuple[float, float]:
    r = case.run(law)
    return float(np.max(np.abs(r.rel_disp_m[:, -1]))), float(np.max(np.abs(r.abs_acc_m_s2[:, -1])))


def _uncontrolled(case: DesignCase) -> tuple[float, float]:
    plant = direct_force_plant(NOMINAL_RIG.tested_model())
    w = ground_on_grid(case.ground, case.controller.sim_dt_s)
    r = result_from_loop(plant, simulate_loop(plant, NoControl(), w, case.controller))
    return float(np.max(np.abs(r.rel_disp_m[:, -1]))), float(np.max(np.abs(r.abs_acc_m_s2[:, -1])))


def run(job: Job) -> dict[str, float | str]:
    """The modified law's reductions minus LQR's for one stage, weight and record."""
    case, target = _case(job.stage, job.record)
    Q = weight_Q(case.model, job.weight)
    margin = 1.75 if job.stage == "+ gain margin 1.75" else 0.0
    specs = [LawSpec("lqr"), LawSpec("modified_bang_bang", job.order)]
    laws = design_equal_applied_peak(case, target, specs, Q=Q, min_gain_margin=margin)
    d0, a0 = _uncontrolled(case)
    (dl, al), (dm, am) = (_top_peaks(case, laws[s.label]) for s in specs)
    mbb = laws[specs[1].label]
    return {
        "record": job.record, "stage": job.stage, "weight": job.weight,
        "lqr_disp": 100 * (1 - dl / d0), "lqr_acc": 100 * (1 - al / a0),
        "mbb_disp": 100 * (1 - dm / d0), "mbb_acc": 100 * (1 - am / a0),
        "gain_margin": law_margins(loop_spec(case), mbb).gain_margin,
    }  # fmt: skip


def _table(rows: list[dict[str, float | str]], order: int) -> str:
    lines = [
        f"modified bang-bang (order {order}) minus LQR, top floor, points (disp / acc), at "
        "equal peak applied force; the modified law's gain margin in brackets",
        "",
        "| record | loop | " + " | ".join(WEIGHT_NAMES) + " | paper (sim.) |",
        "| --- | --- | " + " | ".join("---" for _ in WEIGHT_NAMES) + " | --- |",
    ]
    for rec in dict.fromkeys(str(r["record"]) for r in rows):
        for stage in STAGES:
            cells = []
            for w in WEIGHT_NAMES:
                key = (rec, stage, w)
                r = next(x for x in rows if (x["record"], x["stage"], x["weight"]) == key)
                cells.append(study_cell(r))
            paper = ""
            if rec == "el_centro" and stage == "ideal":
                paper = f"{PAPER_EL_CENTRO[0]:+.1f} / {PAPER_EL_CENTRO[1]:+.1f}"
            lines.append(f"| {rec} | {stage} | " + " | ".join(cells) + f" | {paper} |")
    lines += ["", "LQR alone (disp / acc reduction, %):", ""]
    for r in rows:
        lines.append(
            f"  {r['record']:12s} {r['stage']:20s} {r['weight']:20s} "
            f"LQR {float(r['lqr_disp']):5.1f} / {float(r['lqr_acc']):5.1f}   "
            f"modified {float(r['mbb_disp']):5.1f} / {float(r['mbb_acc']):5.1f}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--order", type=int, default=3, help="modified bang-bang order (default 3)")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--records", default="el_centro,corralitos",
                   help="excitation keys of configs/lab-2026-12-12.toml")  # fmt: skip
    p.add_argument("--json", type=Path, default=None,
                   help="also write the rows as JSON (the day's page reads "
                        "pipeline/data/why_margin.json)")  # fmt: skip
    args = p.parse_args(argv)
    jobs = [Job(rec, stage, w, args.order) for rec in args.records.split(",")
            for stage in STAGES for w in WEIGHT_NAMES]  # fmt: skip
    with ProcessPoolExecutor(args.jobs) as ex:
        rows = list(ex.map(run, jobs))
    print(_table(rows, args.order))
    if args.json is not None:
        import json

        from pipeline.io import atomic_write_text

        doc = {
            "what": "modified bang-bang minus LQR, top floor, percentage points, at equal "
            "peak applied force on the nominal rig (scripts/why_margin.py)",
            "order": args.order,
            "paper_el_centro_pts": list(PAPER_EL_CENTRO),
            "rows": rows,
        }
        atomic_write_text(args.json, json.dumps(doc, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
