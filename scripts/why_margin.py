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
as on the lab day. That ladder adds the stages in one order, and what each seems to
cost depends on it: ``--path`` prints it (about 4 minutes on 2 cores)::

    .venv/bin/python scripts/why_margin.py --path [--order 3] [--jobs 2] \\
        [--records el_centro,corralitos]

Without ``--path`` the script attributes the change from the paper's idealisation to
the lab's design by **Shapley values** over the stages (:mod:`pipeline.compare.shapley`:
every stage's marginal change averaged over every order; they sum to the total
change). The stages (:data:`SHAPLEY_STAGES`), each on or off:

* ``actuator, delays``: the catalogue actuator's lag and delay and the controller's
  sample delay (off: an ideal actuator; with the tendon loop on, a 10 kHz lag,
  :data:`FAST_ACTUATOR`, the tendon loop needing one);
* ``tendon loop``, ``velocity chain``: as above (the chain also without the tendons:
  the law reads its velocities through it whatever applies the force);
* ``gain margin 1.75``: alpha raised for that margin (off: Eq. 17's alpha);
* ``y3 1/16``: the ``y^3`` coefficient of Eq. 16, 1/16 (off: the 3/16 printed in the
  paper's Eq. 19).

All stages off is the paper's idealisation as printed; all on is the lab's design. The
2^5 = 32 subsets per record and weight are simulated once each (LQR, which neither the
alpha nor the coefficient changes, once per loop: 8) and kept in ``--cache`` (a JSON
file, by default ``reports/why_margin_cache.json``), so a second run only prints::

    .venv/bin/python scripts/why_margin.py [--weights acceleration_energy] \\
        [--json pipeline/data/why_margin_shapley.json]
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.compare.shapley import all_subsets, shapley_values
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


# ------------------------------------------------------------------ Shapley attribution

#: The stages the Shapley attribution switches on and off (module docstring).
SHAPLEY_STAGES = (
    "actuator, delays",
    "tendon loop",
    "velocity chain",
    "gain margin 1.75",
    "y3 1/16",
)
#: What the loop stages change (LQR's design depends on these only).
LOOP_STAGES = SHAPLEY_STAGES[:3]
#: The tendon loop without the actuator stage: a first-order lag of 10 kHz (16 us),
#: no delay - the tendon plant needs a lag state; at the structure's and the loop's
#: frequencies it is an ideal actuator.
FAST_ACTUATOR = ActuatorDynamics(bandwidth_hz=10_000.0, delay_s=0.0)
#: The lab's design margin, and the y^3 coefficients of Eq. 16 and of the printed Eq. 19.
DESIGN_MARGIN = 1.75
Y3_EQ16, Y3_EQ19 = 1.0 / 16.0, 3.0 / 16.0


@dataclass(frozen=True)
class SubsetJob:
    """One evaluation: ``law`` (``lqr`` or ``mbb``) on a record and weight with the
    stages ``stages`` on."""

    record: str
    weight: str
    order: int
    law: str
    stages: frozenset[str]
    #: the record's first seconds only (None: the schedule's duration)
    duration_s: float | None = None

    @property
    def key(self) -> str:
        """The cache key (LQR's: its loop stages only)."""
        on = self.stages & set(LOOP_STAGES) if self.law == "lqr" else self.stages
        stages = "+".join(s for s in SHAPLEY_STAGES if s in on)
        cut = "" if self.duration_s is None else f"|{self.duration_s:g}s"
        return f"{self.record}|{self.weight}|{self.order}|{self.law}|{stages}{cut}"


def subset_case(
    stages: Iterable[str], record: str, duration_s: float | None = None
) -> tuple[DesignCase, float]:
    """The design case with ``stages`` on (module docstring) and the record's target
    peak force (N); ``duration_s``: only the record's first seconds."""
    on = set(stages)
    sched = load_schedule(CONFIG)
    ex = sched.excitations[record]
    drive = table_drive(load_record(ex.record), scale=ex.scale, rate_hz=250.0,
                        duration_s=ex.duration_s if duration_s is None else duration_s)  # fmt: skip
    assert ex.target_peak_force_kN is not None
    frame = NOMINAL_RIG.frame_model()
    act = "actuator, delays" in on
    ctrl = DigitalController(500.0, 1 if act else 0, 4)
    chain = VelocityChain() if "velocity chain" in on else None
    if "tendon loop" not in on:
        actuator = CATALOGUE_ACTUATOR if act else ActuatorDynamics()
        return DesignCase(frame, drive, ctrl, actuator, velocity_chain=chain), (
            ex.target_peak_force_kN * 1e3
        )
    kh = NOMINAL_RIG.tendons.horizontal_stiffness_N_per_m
    case = TendonDesignCase(model=frame, ground=drive, controller=ctrl,
                            actuator=CATALOGUE_ACTUATOR if act else FAST_ACTUATOR,
                            tendon_horizontal_stiffness_N_per_m=kh,
                            velocity_chain=chain)  # fmt: skip
    return case, ex.target_peak_force_kN * 1e3


def run_subset(job: SubsetJob) -> dict[str, float]:
    """The top-floor reductions (%) of one law with the job's stages on, at the
    record's peak applied force (and, for the modified law, its gain margin)."""
    case, target = subset_case(job.stages, job.record, job.duration_s)
    Q = weight_Q(case.model, job.weight)
    if job.law == "lqr":
        law = design_equal_applied_peak(case, target, [LawSpec("lqr")], Q=Q)["lqr"]
    else:
        y3 = Y3_EQ16 if "y3 1/16" in job.stages else Y3_EQ19
        margin = DESIGN_MARGIN if "gain margin 1.75" in job.stages else 0.0
        spec = LawSpec("modified_bang_bang", job.order)
        law = design_equal_applied_peak(case, target, [spec], Q=Q, min_gain_margin=margin,
                                        y3_coefficient=y3)[spec.label]  # fmt: skip
    d0, a0 = _uncontrolled(case)
    d, a = _top_peaks(case, law)
    out = {"disp": 100 * (1 - d / d0), "acc": 100 * (1 - a / a0)}
    if job.law == "mbb":
        out["gain_margin"] = law_margins(loop_spec(case), law).gain_margin
    return out


def _cached_map(jobs: list[SubsetJob], cache_file: Path, n_jobs: int) -> dict[str, dict]:
    """Each job's result by key, from ``cache_file`` where it holds it, else computed
    (in ``n_jobs`` processes) and added to the file."""
    cache: dict[str, dict] = json.loads(cache_file.read_text()) if cache_file.is_file() else {}
    todo = list({j.key: j for j in jobs if j.key not in cache}.values())
    if todo:
        with ProcessPoolExecutor(n_jobs) as ex:
            for j, r in zip(todo, ex.map(run_subset, todo), strict=True):
                cache[j.key] = r
        cache_file.parent.mkdir(parents=True, exist_ok=True)
        cache_file.write_text(json.dumps(cache, indent=1, sort_keys=True) + "\n")
    return cache


def margin_values(
    results: dict[str, dict], record: str, weight: str, order: int,
    stages: tuple[str, ...] = SHAPLEY_STAGES, duration_s: float | None = None,
) -> dict[frozenset[str], tuple[float, float]]:  # fmt: skip
    """The value function: per subset of ``stages`` the modified law's top-floor
    reductions minus LQR's (displacement, acceleration; points)."""
    out = {}
    for s in all_subsets(stages):
        m = results[SubsetJob(record, weight, order, "mbb", s, duration_s).key]
        q = results[SubsetJob(record, weight, order, "lqr", s, duration_s).key]
        out[s] = (m["disp"] - q["disp"], m["acc"] - q["acc"])
    return out


def shapley_rows(
    results: dict[str, dict], records: list[str], weights: list[str], order: int,
    stages: tuple[str, ...] = SHAPLEY_STAGES, duration_s: float | None = None,
) -> list[dict[str, object]]:  # fmt: skip
    """Per record and weight: the margin with every stage off (the paper's
    idealisation) and on (the lab's design), each stage's Shapley value and its change
    alone (points, displacement / acceleration); the Shapley values sum to the change."""
    rows: list[dict[str, object]] = []
    for rec in records:
        for w in weights:
            v = margin_values(results, rec, w, order, stages, duration_s)
            phi = shapley_values(stages, v)
            rows.append({
                "record": rec, "weight": w,
                "paper_idealisation": list(v[frozenset()]),
                "lab_design": list(v[frozenset(stages)]),
                "shapley": {st: [float(x) for x in phi[st]] for st in stages},
                "alone": {st: [float(a - b) for a, b in zip(v[frozenset({st})],
                                                            v[frozenset()], strict=True)]
                          for st in stages},
            })  # fmt: skip
    return rows


def _shapley_table(
    rows: list[dict[str, object]], order: int, stages: tuple[str, ...] = SHAPLEY_STAGES
) -> str:
    head = " | ".join(stages)
    lines = [
        f"modified bang-bang (order {order}) minus LQR, top floor, points (disp / acc), at "
        "equal peak applied force: from the paper's idealisation (every stage off) to the "
        "lab's design (every stage on), and each stage's Shapley value",
        "",
        f"| record | weight | paper's idealisation | {head} | lab's design |",
        "| --- | --- | --- | " + " | ".join("---" for _ in stages) + " | --- |",
    ]
    for r in rows:
        phi = r["shapley"]
        assert isinstance(phi, dict)
        base, lab = r["paper_idealisation"], r["lab_design"]
        assert isinstance(base, list) and isinstance(lab, list)
        cells = [f"{phi[st][0]:+.1f} / {phi[st][1]:+.1f}" for st in stages]
        lines.append(f"| {r['record']} | {r['weight']} | {base[0]:+.1f} / {base[1]:+.1f} | "
                     + " | ".join(cells) + f" | {lab[0]:+.1f} / {lab[1]:+.1f} |")  # fmt: skip
    return "\n".join(lines)


def shapley_main(args: argparse.Namespace) -> int:
    """The Shapley attribution (module docstring): evaluate, print, write ``--json``."""
    records, weights = args.records.split(","), args.weights.split(",")
    stages = SHAPLEY_STAGES if args.stages is None else tuple(args.stages.split(","))
    unknown = set(stages) - set(SHAPLEY_STAGES)
    if unknown:
        raise SystemExit(f"--stages: unknown {sorted(unknown)}; known: {SHAPLEY_STAGES}")
    jobs = [SubsetJob(rec, w, args.order, law, s, args.duration) for rec in records
            for w in weights for law in ("lqr", "mbb") for s in all_subsets(stages)]  # fmt: skip
    results = _cached_map(jobs, args.cache, args.jobs)
    rows = shapley_rows(results, records, weights, args.order, stages, args.duration)
    print(_shapley_table(rows, args.order, stages))
    _write_json(args.json, {
        "what": "modified bang-bang minus LQR, top floor, percentage points (disp, acc), "
        "at equal peak applied force on the nominal rig: Shapley values of the stages "
        "from the paper's idealisation to the lab's design (scripts/why_margin.py)",
        "order": args.order, "stages": list(stages), "rows": rows,
    })  # fmt: skip
    return 0


def _write_json(path: Path | None, doc: dict[str, object]) -> None:
    """``doc`` as JSON at ``path`` (nothing without one)."""
    if path is not None:
        from pipeline.io import atomic_write_text

        atomic_write_text(path, json.dumps(doc, indent=1, sort_keys=True) + "\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--order", type=int, default=3, help="modified bang-bang order (default 3)")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--records", default="el_centro,corralitos",
                   help="excitation keys of configs/lab-2026-12-12.toml")  # fmt: skip
    p.add_argument("--path", action="store_true",
                   help="the stage ladder in one order (the order-dependent table)")  # fmt: skip
    p.add_argument("--weights", default="acceleration_energy",
                   help="the Shapley attribution's weights Q (comma-separated)")  # fmt: skip
    p.add_argument(
        "--stages",
        default=None,
        help="the Shapley attribution's stages (comma-separated; default all)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help="only the records' first seconds (default the schedule's)",
    )
    p.add_argument("--cache", type=Path, default=Path("reports/why_margin_cache.json"),
                   help="the Shapley attribution's evaluations, kept between runs")  # fmt: skip
    p.add_argument("--json", type=Path, default=None,
                   help="also write the rows as JSON (the day's page reads "
                        "pipeline/data/why_margin.json (--path) and "
                        "pipeline/data/why_margin_shapley.json)")  # fmt: skip
    args = p.parse_args(argv)
    if not args.path:
        return shapley_main(args)
    jobs = [Job(rec, stage, w, args.order) for rec in args.records.split(",")
            for stage in STAGES for w in WEIGHT_NAMES]  # fmt: skip
    with ProcessPoolExecutor(args.jobs) as ex:
        rows = list(ex.map(run, jobs))
    print(_table(rows, args.order))
    _write_json(args.json, {
        "what": "modified bang-bang minus LQR, top floor, percentage points, at equal "
        "peak applied force on the nominal rig (scripts/why_margin.py)",
        "order": args.order, "paper_el_centro_pts": list(PAPER_EL_CENTRO), "rows": rows,
    })  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
