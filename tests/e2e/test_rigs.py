"""Other rigs end to end: the one-story (the paper's example as a specimen) and the
five-story days of configs/lab-1story.toml and configs/lab-5story.toml, built by the
virtual lab and processed with the default config, against the three-story targets
(issue 13):

* natural frequencies within 0.5 %, damping ratios within 25 %, frame story and tendon
  stiffnesses within 1 % (``summary.json``'s validation block, against truth/);
* Kalman velocity RMS error within 2 % on every floor of every trial (all floors here
  have a displacement transducer);
* experiment against re-simulation within 10 % on every floor of every earthquake
  trial (peak displacement and acceleration, and the control force on the control
  floor), from ``table1.csv``;
* Table 1 with one row pair per floor, and each trial's Rerun recording with one box
  per floor and the tendon arrow at the control floor's height.

The schedules are run as committed (each day builds in about 10 s and processes in
about 10 s on 2 cores), and the five-story one also with its tendons on floor 2 and
another sensor layout (``[daq] omit_channels``): no displacement transducer on floor
3, whose displacement and velocity are then estimated through the identified model
(target: velocity RMS error within 5 %, docs/sensor-layouts.md), and no analog velocity
channel on any floor.
"""

from __future__ import annotations

import logging
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from rerun.chunk import RrdReader

from pipeline.lab.day import build_day

pytestmark = pytest.mark.slow

log = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = {1: ROOT / "configs" / "lab-1story.toml", 5: ROOT / "configs" / "lab-5story.toml"}
#: (stories, control floor): the two schedules as committed, and the five-story one
#: with its tendons on floor 2 (the control floor read from the ``rig`` record) and
#: the sensor layout of :data:`OMIT`
RIGS = ((1, 1), (5, 1), (5, 2))
#: The channels the five-story day with its tendons on floor 2 does not record.
OMIT = {(5, 2): ["floor3_disp", *(f"floor{i}_vel" for i in range(1, 6))]}
#: Velocity RMS error on a floor with only an accelerometer (issue 13).
VEL_RMS_MODEL_PCT = 5.0

FREQ_PCT = 0.5
DAMPING_PCT = 25.0
STIFFNESS_PCT = 1.0
VEL_RMS_PCT = 2.0
EXP_SIM_PCT = 10.0


@pytest.fixture(scope="module", params=RIGS, ids=lambda r: f"{r[0]}story-floor{r[1]}")
def processed(request, tmp_path_factory: pytest.TempPathFactory):
    from pipeline import process_day

    n, floor = request.param
    root = tmp_path_factory.mktemp(f"rig{n}-{floor}")
    day = root / f"day-{n}story"
    schedule = tomllib.loads(CONFIGS[n].read_text(encoding="utf-8"))
    schedule["rig"]["control_floor"] = floor
    if (n, floor) in OMIT:
        schedule.setdefault("daq", {})["omit_channels"] = OMIT[(n, floor)]
    build_day(schedule, day)
    result = process_day(day, root / "out", use_cache=False)
    assert not result.failed, result.failed
    return n, floor, Path(result.out_dir), result.summary


def test_model_has_the_rigs_stories(processed) -> None:
    n, floor, _, summary = processed
    assert len(summary["model"]["masses_kg"]) == n
    assert len(summary["model"]["frequencies_hz"]) == n
    assert int(summary["model"]["control_floor"]) == floor


def test_identification_against_truth(processed) -> None:
    n, _, _, summary = processed
    idn = summary["validation"]["identification"]
    for key, target in (
        ("frequencies_hz", FREQ_PCT),
        ("damping_ratios", DAMPING_PCT),
        ("story_stiffness_N_per_m", STIFFNESS_PCT),
    ):
        err = np.abs(np.asarray(idn[key]["error_pct"], dtype=float))
        assert err.size == n, key
        assert np.all(err <= target), (key, idn[key]["error_pct"])
        log.info("%d-story %s: max error %.3f %%", n, key, err.max())
    kh = idn["tendon_horizontal_stiffness_N_per_m"]
    assert abs(kh["error_pct"]) <= STIFFNESS_PCT, kh


def test_kalman_velocity_rms(processed) -> None:
    n, floor, _, summary = processed
    omitted = {int(c[5:-5]) for c in OMIT.get((n, floor), ()) if c.endswith("_disp")}
    rec = summary["validation"]["reconstruction"]
    assert rec
    for stem, r in rec.items():
        assert sorted(r["floors"]) == sorted(f"floor{i}" for i in range(1, n + 1)), stem
        assert r.get("model_estimated_floors", []) == sorted(omitted), stem
        for name, q in r["floors"].items():
            err = q["rel_vel"]["kalman_smoothed"]["rms_err_pct"]
            limit = VEL_RMS_MODEL_PCT if int(name[5:]) in omitted else VEL_RMS_PCT
            assert err <= limit, (stem, name, err)
            log.info("%s %s: velocity RMS error %.3f %%", stem, name, err)
        if not omitted:
            kalman = r["vel_rms_err_pct_by_method"]["kalman_smoothed"]
            assert kalman <= VEL_RMS_PCT, (stem, kalman)


def test_sensor_layout_is_said_in_the_report(processed) -> None:
    """Each trial of the day without floor 3's transducer says so: a ``model_estimate``
    flag on its page and a mark on floor 3's experimental displacement in Table 1; and
    no velocity estimate claims analog channels the day does not have. The days with
    every transducer have no such flag."""
    n, floor, out, summary = processed
    csv = pd.read_csv(out / "table1.csv", keep_default_na=False)
    if (n, floor) not in OMIT:
        assert not any("model_estimate" in f for f in csv["flags"])
        assert not any("model_estimate" in f for t in summary["trials"] for f in t["flags"])
        return
    measured = csv[csv["law"] != "law_zero"]  # the law-zero reference is simulated only
    exp3 = measured[(measured["floor"] == 3) & (measured["source"] == "exp")]
    assert len(exp3) == 3
    assert all("peak_rel_disp_cm=model_estimate" in f for f in exp3["flags"]), exp3["flags"]
    others = measured[(measured["floor"] != 3) & (measured["source"] == "exp")]
    assert not any("model_estimate" in f for f in others["flags"])
    page = (out / "trials" / "04-el-centro-lqr.html").read_text(encoding="utf-8")
    assert "floor3 has no displacement transducer" in page  # the flag
    # the trial's table
    assert "floor 3: displacement and velocity estimated by the Kalman filter" in page
    assert "not recorded on every floor (no analog estimate)" in page
    kin = pd.read_parquet(out / "trials" / "04-el-centro-lqr" / "kinematics.parquet")
    assert not any("analog" in c for c in kin.columns)
    assert kin["floor3_rel_disp_difference_m"].isna().all()
    assert kin["floor3_rel_vel_m_s"].notna().all()


def test_experiment_against_simulation(processed) -> None:
    n, control_floor, out, summary = processed
    csv = pd.read_csv(out / "table1.csv")
    stems = [t["stem"] for t in summary["trials"] if t["kind"] == "earthquake"]
    assert len(stems) == 3
    worst = (0.0, "")
    for stem in stems:
        rows = csv[csv["stem"] == stem]
        assert sorted(zip(rows["floor"], rows["source"], strict=True)) == sorted(
            (f, s) for f in range(1, n + 1) for s in ("exp", "sim")
        ), stem
        for floor in range(1, n + 1):
            cols = ["peak_rel_disp_cm", "peak_abs_acc_g"] + (
                ["peak_control_force_kN"] if floor == control_floor else []
            )
            r = rows[rows["floor"] == floor].set_index("source")
            for c in cols:
                exp, sim = float(r.loc["exp", c]), float(r.loc["sim", c])
                assert exp > 0 and np.isfinite(sim), (stem, floor, c)
                diff = abs(sim - exp) / exp * 100.0
                assert diff <= EXP_SIM_PCT, (stem, floor, c, exp, sim, diff)
                worst = max(worst, (diff, f"{stem} floor {floor} {c}"))
    log.info("%d-story worst experiment-vs-simulation: %.2f %% (%s)", n, *worst)


def test_rerun_structure_has_every_floor(processed) -> None:
    n, _, out, _ = processed
    path = out / "trials" / "04-el-centro-lqr.rrd"
    entities = {c.entity_path for c in RrdReader(path).stream().to_chunks()}
    floors = {e for e in entities if e.startswith("/structure/floor")}
    assert floors == {f"/structure/floor{i}" for i in range(1, n + 1)}
    assert {f"/exp/floor{i}/rel_disp_cm" for i in range(1, n + 1)} <= entities
    assert {f"/sim/floor{i}/abs_acc_g" for i in range(1, n + 1)} <= entities


def test_the_weighed_masses_stay(processed) -> None:
    """The idealised rig's weighed masses are its dynamic ones: the scale the actuator
    run's control force gives is 1 within 3 of its standard errors (with the tendons on
    floor 2 too), and the weighed masses stay (issue 21)."""
    n, floor, _out, summary = processed
    m = summary["model"]
    assert m["mass_scale"] is not None and not m["mass_scale_used"], (n, floor)
    assert abs(m["mass_scale"] - 1.0) <= 3.0 * m["stderr"]["mass_scale"], (n, floor, m)
    assert m["masses_kg"] == m["weighed_masses_kg"]
    log.info("%d stories, tendons on floor %d: mass scale %.5f +- %.2g", n, floor,
             m["mass_scale"], m["stderr"]["mass_scale"])  # fmt: skip
