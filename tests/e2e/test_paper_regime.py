"""The paper's order trend on a day in its regime (configs/lab-paper-regime.toml, issue 22).

The virtual lab builds the schedule's day on the frame rig (the independent rig), cut
to the identification runs, the uncontrolled trial and the modified bang-bang laws of
orders 1 to 5 (El Centro x 1/4 shortened to its strong motion; every law at Eq. 17's
alpha, tuned to the same peak piston force). The pipeline processes it as any day (it
is given the raw files only, never the schedule), and the test reads its outputs:

* the top floor's displacement reduction rises with the order, 1 -> 2 -> 3, in the
  experiment and in the simulation (``table1.csv``, and the same in ``order_trend.csv``
  and ``summary.json`` ``order_trend``), at equal peak force (within 3 %);
* orders 4 and 5 carry ``unstable_loop`` (the identified loop closed by the law's gain
  has a pole outside the unit circle) or ``limit_cycle`` (the quiet windows' force),
  and are marked unstable in the order trend; orders 1-3 carry neither, their
  identified gain margin is above 1, and the margins fall with the order (order 5's
  below 1);
* the identified loop's gain margin holds on the lab's rig (issue 22: 5 % and 2 %),
  orders 3 and 4: the loop tapped through the table without the ADC noise
  (:func:`pipeline.lab.limit_cycle.tap_run`) decays at 0.95 x the reported margin and
  grows at 1.05 x it, at the reported critical frequency within 2 %; on the rig as it is
  (its tapped onset about 3 % below the margin: the piston's Coulomb friction) and with
  the friction off (the linear loop the model describes: within 0.3 %).

The day is processed with numbers only (no figures, recordings or model draws:
:data:`tests.builders.outputs.NUMBERS_ONLY_CONFIG`; nothing checked here depends on
them).
"""

from __future__ import annotations

import copy
import csv
import json
import time
import tomllib
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "lab-paper-regime.toml"
TRIALS = ("white-noise-id", "actuator-id", "el-centro-none",
          *(f"el-centro-mbb{n}" for n in range(1, 6)))  # fmt: skip
#: El Centro's strong motion (the peaks of every trial fall in it: the laws are tuned to
#: the same peak force on these 6 s, 8 s before). The identification
#: runs keep their length: from 30 s of white noise instead of 60 the first mode's damping
#: comes out 0.26 % (60 s: 0.69 %, true 0.65 %), and the Lyapunov design on it moves
#: (order 3: alpha 0.0875 m against 0.0353, gain margin 2.62 against 1.15).
EL_CENTRO_S = 6.0
UNSTABLE = ("unstable_loop", "limit_cycle")
#: The bracket of the reported gain margin the frictionless rig's tap must decay and grow
#: at (issue 22: within 5 %), and the critical frequency's tolerance (2 %).
GAIN_MARGIN_TOLERANCE = 0.05
CRITICAL_HZ_RTOL = 0.02

pytestmark = pytest.mark.slow


def _schedule() -> dict[str, Any]:
    raw = copy.deepcopy(tomllib.loads(CONFIG.read_text(encoding="utf-8")))
    raw["trials"] = [t for t in raw["trials"] if t["name"] in TRIALS]
    raw["excitations"]["el_centro"]["duration_s"] = EL_CENTRO_S
    return raw


@pytest.fixture(scope="module")
def day(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from pipeline import process_day
    from pipeline.lab.day import build_day
    from tests.builders.outputs import numbers_only_config

    base = tmp_path_factory.mktemp("paper_regime")
    raw_dir = base / "raw" / "2026-12-24"
    t0 = time.perf_counter()
    build_day(_schedule(), raw_dir)
    t1 = time.perf_counter()
    process_day(raw_dir, base / "out", config=numbers_only_config(base), use_cache=False)
    print(f"paper-regime day: built in {t1 - t0:.0f} s, processed in "
          f"{time.perf_counter() - t1:.0f} s")  # fmt: skip
    out = base / "out"
    with (out / "table1.csv").open(encoding="utf-8") as fh:
        table1 = list(csv.DictReader(fh))
    with (out / "order_trend.csv").open(encoding="utf-8") as fh:
        trend = list(csv.DictReader(fh))
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    return {"table1": table1, "trend": trend, "summary": summary, "raw": raw_dir}


def _top(rows: list[dict[str, str]], source: str) -> dict[int, dict[str, str]]:
    """The top floor's rows of the modified trials by order (``table1.csv``)."""
    return {
        int(r["order"]): r
        for r in rows
        if r["law"] == "modified_bang_bang" and r["source"] == source and r["floor"] == "3"
    }


def _force_kN(rows: list[dict[str, str]], stem: str, source: str) -> float:
    return next(
        float(r["peak_control_force_kN"])
        for r in rows
        if r["stem"] == stem and r["source"] == source and r["peak_control_force_kN"]
    )


@pytest.mark.parametrize("source", ["exp", "sim"])
def test_top_floor_displacement_reduction_rises_with_order_1_2_3(
    day: dict[str, Any], source: str
) -> None:
    top = _top(day["table1"], source)
    assert sorted(top) == [1, 2, 3, 4, 5]
    red = [float(top[n]["disp_reduction_pct"]) for n in (1, 2, 3)]
    assert red[0] < red[1] < red[2], red
    forces = [_force_kN(day["table1"], top[n]["stem"], source) for n in (1, 2, 3)]
    assert max(forces) / min(forces) - 1 < 0.03, forces  # at equal peak force
    # the order trend says the same: order_trend.csv and summary.json
    for rows in (day["trend"], day["summary"]["order_trend"]):
        trend = {
            int(r["order"]): float(r["disp_reduction_pct"])
            for r in rows
            if r["source"] == source and int(r["floor"]) == 3 and r["order"] not in ("", None)
        }
        assert [trend[n] for n in (1, 2, 3)] == pytest.approx(red, rel=1e-9)


def test_orders_4_and_5_are_unstable_from_the_data(day: dict[str, Any]) -> None:
    trials = {t["stem"]: t for t in day["summary"]["trials"] if t["law"] == "modified_bang_bang"}
    by_order = {int(t["order"]): t for t in trials.values()}
    for order, t in by_order.items():
        kinds = {f["kind"] for f in t["quality_flags"]}
        gm = t["loop_health"]["gain_margin"]
        if order >= 4:
            assert kinds & set(UNSTABLE), (order, sorted(kinds))
        else:
            assert not kinds & set(UNSTABLE), (order, sorted(kinds))
            assert gm > 1.0, (order, gm)
    # the identified margins fall with the order (the law's gain at rest grows with it),
    # and the highest order's is below 1
    margins = [by_order[n]["loop_health"]["gain_margin"] for n in range(1, 6)]
    assert margins == sorted(margins, reverse=True) and margins[-1] < 1.0, margins
    unstable = {(int(r["order"]), r["unstable"]) for r in day["trend"] if r["order"]}
    assert unstable == {(n, str(n >= 4)) for n in range(1, 6)}
    # Table 1 marks every cell of the unstable trials
    for r in day["table1"]:
        if r["law"] == "modified_bang_bang" and int(r["order"]) >= 4:
            assert any(k in r["flags"] for k in UNSTABLE), r


@pytest.mark.parametrize("friction", [True, False], ids=["rig", "frictionless"])
@pytest.mark.parametrize("order", [3, 4])
def test_identified_margin_holds_on_the_rig(
    day: dict[str, Any], order: int, friction: bool
) -> None:
    from pipeline.ingest import read_trial
    from pipeline.lab.limit_cycle import (
        limit_cycle_lab,
        tap_run,
        without_adc_noise,
        without_friction,
    )
    from pipeline.lab.schedule import load_schedule
    from pipeline.physics.recorded_controller import command_formulation, trial_law

    modified = [t for t in day["summary"]["trials"] if t["law"] == "modified_bang_bang"]
    trial_summary = next(t for t in modified if int(t["order"]) == order)
    gm = float(trial_summary["loop_health"]["gain_margin"])
    critical_hz = float(trial_summary["loop_health"]["critical_hz"])
    trial = read_trial(day["raw"] / f"{trial_summary['stem']}.mcap")
    law, formulation = trial_law(trial), command_formulation(trial.controller)
    lab = without_adc_noise(limit_cycle_lab(load_schedule(_schedule())))
    if not friction:
        lab = without_friction(lab)
    below = tap_run(lab, law, (1.0 - GAIN_MARGIN_TOLERANCE) * gm, formulation)
    above = tap_run(lab, law, (1.0 + GAIN_MARGIN_TOLERANCE) * gm, formulation)
    assert below.growth_per_s < 0.0 < above.growth_per_s, (order, gm, below, above)
    assert above.peak_hz == pytest.approx(critical_hz, rel=CRITICAL_HZ_RTOL), (order, above)
