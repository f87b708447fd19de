"""Other DAQ and controller rates end to end (issue 13, docs/sensor-layouts.md "Rates"):
short virtual-lab days cut from configs/lab-2026-12-12-shear.toml (the idealised rig: the
rates are the question here, not the model class; white noise 40 s, actuator
test 20 s, El Centro x 1/4 without control and the stand-in with the modified law of
order 3, 10 s each; laws designed on the nominal rig), processed with the default
config, against the three-story targets:

* natural frequencies within 0.5 %, damping ratios within 25 %, story and tendon
  stiffnesses within 1 % (against truth/);
* Kalman velocity RMS error within 2 % on every floor of every trial;
* experiment against re-simulation within 10 % on every floor of every earthquake
  trial (peak displacement and acceleration; the control force on floor 1).

Layouts: the 1 kHz DAQ with the 500 Hz controller (today's), a 5 kHz DAQ with a 2 kHz
controller, a 200 Hz DAQ with a 200 Hz controller, and mixed rates (accelerometers at
2 kHz, displacement transducers at 500 Hz, the rest at 1 kHz). The 5 kHz day must be as
accurate as the 1 kHz one: its worst Kalman velocity error at most 1.5 times the 1 kHz
day's, its worst experiment-vs-simulation difference at most 1.5 times plus 0.5 points
(:data:`EXP_SIM_SPREAD_PCT`: that difference is statistical).
"""

from __future__ import annotations

import logging
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from pipeline.lab.day import build_day
from tests.builders.outputs import numbers_only_config

pytestmark = pytest.mark.slow

log = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parents[2]
#: The committed day's schedule on the idealised shear rig (the model class these checks need).
CONFIG = ROOT / "configs" / "lab-2026-12-12-shear.toml"

FREQ_PCT = 0.5
DAMPING_PCT = 25.0
STIFFNESS_PCT = 1.0
VEL_RMS_PCT = 2.0
EXP_SIM_PCT = 10.0
#: The 5 kHz day's errors against the 1 kHz day's.
SAME_ACCURACY_RATIO = 1.5
#: Experiment against simulation is set by the identified model (mode 1's damping above
#: all), which is statistical: between seeds the 1 kHz day's worst cell moves by more
#: than a point (0.76 % with the schedule's seed, 2.0 % with seed 777; the 5 kHz day's
#: 1.18 and 1.30 %), so the ratio gets this much slack (percentage points).
EXP_SIM_SPREAD_PCT = 0.5

_ACC = {f"{n}_acc": 2000.0 for n in ("base", "floor1", "floor2", "floor3")}
_DISP = {f"{n}_disp": 500.0 for n in ("base", "floor1", "floor2", "floor3")}
LAYOUTS: dict[str, dict[str, dict[str, Any]]] = {
    "1k": {},
    "5k": {"daq": {"rate_hz": 5000.0}, "controller": {"rate_hz": 2000.0}},
    "200": {"daq": {"rate_hz": 200.0}, "controller": {"rate_hz": 200.0}},
    "mixed": {"daq": {"rate_hz": 1000.0, "channel_rates_hz": {**_ACC, **_DISP}}},
}
TRIALS = ("white-noise-id", "actuator-id", "el-centro-none", "corralitos-mbb3")


def short_schedule(layout: str) -> dict[str, Any]:
    s = tomllib.loads(CONFIG.read_text(encoding="utf-8"))
    s["excitations"]["white_noise"]["duration_s"] = 40.0
    s["excitations"]["actuator_test"]["duration_s"] = 20.0
    for key in ("el_centro", "corralitos"):
        s["excitations"][key]["duration_s"] = 10.0
    s["controller"]["design_model"] = "nominal"
    s["trials"] = [t for t in s["trials"] if t["name"] in TRIALS]
    for section, table in LAYOUTS[layout].items():
        s.setdefault(section, {}).update(table)
    return s


@dataclass(frozen=True)
class Errors:
    """A processed day's errors against truth and between experiment and simulation."""

    identification: dict[str, np.ndarray]
    tendon_pct: float
    vel_rms_pct: dict[str, dict[str, float]]  # stem -> floor -> %
    exp_sim_pct: dict[tuple[str, int, str], float]
    steps: dict[str, list[dict[str, Any]]]

    @property
    def worst_vel(self) -> float:
        return max(max(f.values()) for f in self.vel_rms_pct.values())

    @property
    def worst_exp_sim(self) -> float:
        return max(self.exp_sim_pct.values())


def _errors(out: Path, summary: dict[str, Any]) -> Errors:
    idn = summary["validation"]["identification"]
    ident = {k: np.abs(np.asarray(idn[k]["error_pct"], float))
             for k in ("frequencies_hz", "damping_ratios", "story_stiffness_N_per_m")}  # fmt: skip
    vel = {stem: {fl: float(q["rel_vel"]["kalman_smoothed"]["rms_err_pct"])
                  for fl, q in r["floors"].items()}
           for stem, r in summary["validation"]["reconstruction"].items()}  # fmt: skip
    csv = pd.read_csv(out / "table1.csv")
    exp_sim: dict[tuple[str, int, str], float] = {}
    for stem in [t["stem"] for t in summary["trials"] if t["kind"] == "earthquake"]:
        rows = csv[csv["stem"] == stem]
        for fl in (1, 2, 3):
            r = rows[rows["floor"] == fl].set_index("source")
            cols = ["peak_rel_disp_cm", "peak_abs_acc_g"] + (["peak_control_force_kN"] if fl == 1
                                                             else [])  # fmt: skip
            for c in cols:
                e, sim = float(r.loc["exp", c]), float(r.loc["sim", c])
                exp_sim[(stem, fl, c)] = abs(sim - e) / e * 100.0 if e > 0 else np.inf
    steps = {t["stem"]: t.get("steps", []) for t in summary["trials"]}
    return Errors(ident, abs(float(idn["tendon_horizontal_stiffness_N_per_m"]["error_pct"])),
                  vel, exp_sim, steps)  # fmt: skip


@pytest.fixture(scope="module")
def days(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Path, Errors]]:
    from pipeline import process_day

    out: dict[str, tuple[Path, Path, Errors]] = {}
    for layout in LAYOUTS:
        root = tmp_path_factory.mktemp(f"rates-{layout}")
        build_day(short_schedule(layout), root / "day")
        res = process_day(root / "day", root / "out", config=numbers_only_config(root),
                          use_cache=False)  # fmt: skip
        assert not res.failed, (layout, res.failed)
        out[layout] = (root / "day", Path(res.out_dir), _errors(Path(res.out_dir), res.summary))
    return out


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_targets_against_truth(days, layout: str) -> None:
    e = days[layout][2]
    for key, target in (("frequencies_hz", FREQ_PCT), ("damping_ratios", DAMPING_PCT),
                        ("story_stiffness_N_per_m", STIFFNESS_PCT)):  # fmt: skip
        assert e.identification[key].size == 3
        assert np.all(e.identification[key] <= target), (layout, key, e.identification[key])
    assert e.tendon_pct <= STIFFNESS_PCT, (layout, e.tendon_pct)
    assert len(e.vel_rms_pct) == len(TRIALS)
    for stem, floors in e.vel_rms_pct.items():
        assert sorted(floors) == ["floor1", "floor2", "floor3"]
        assert max(floors.values()) <= VEL_RMS_PCT, (layout, stem, floors)
    assert len(e.exp_sim_pct) == 2 * 7
    assert e.worst_exp_sim <= EXP_SIM_PCT, (layout, max(e.exp_sim_pct.items(), key=lambda x: x[1]))
    log.info("%s: vel %.3f %%, exp-sim %.3f %%, damping %.2f %%, stiffness %.3f %%", layout,
             e.worst_vel, e.worst_exp_sim, e.identification["damping_ratios"].max(),
             e.identification["story_stiffness_N_per_m"].max())  # fmt: skip


def test_5khz_is_as_accurate_as_1khz(days) -> None:
    e1, e5 = days["1k"][2], days["5k"][2]
    assert e5.worst_vel <= SAME_ACCURACY_RATIO * e1.worst_vel, (e5.worst_vel, e1.worst_vel)
    bound = SAME_ACCURACY_RATIO * e1.worst_exp_sim + EXP_SIM_SPREAD_PCT
    assert e5.worst_exp_sim <= bound, (e5.worst_exp_sim, e1.worst_exp_sim)
    log.info("5 kHz / 1 kHz: velocity %.3f / %.3f %%, exp-sim %.3f / %.3f %%", e5.worst_vel,
             e1.worst_vel, e5.worst_exp_sim, e1.worst_exp_sim)  # fmt: skip


def test_rates_learned_from_the_files(days) -> None:
    """The processing runs at the fastest DAQ channels' rate (the truth's instants)."""
    for layout, rate in (("1k", 1000.0), ("5k", 5000.0), ("200", 200.0), ("mixed", 2000.0)):
        _, out, _ = days[layout]
        kin = pd.read_parquet(out / "trials" / "03-el-centro-none" / "kinematics.parquet")
        dt = float(np.median(np.diff(kin["t_s"].to_numpy())))
        assert dt == pytest.approx(1.0 / rate, rel=1e-6), layout


def test_mixed_rates_recorded_in_the_processing_steps(days) -> None:
    """Mixed day: the 500 Hz and 1 kHz channels brought up onto the 2 kHz grid
    band-limited (factors 4 and 2), and the Kalman filter measuring the displacement at
    the 500 Hz instants only (a quarter of the grid's)."""
    from pipeline.ingest import read_trial
    from pipeline.reconstruct import reconstruct

    day, _, _ = days["mixed"]
    trial = read_trial(day / "03-el-centro-none.mcap")
    steps = {s.params["topic"]: s.params for s in trial.steps if s.name == "resample_daq_channel"}
    for name in _DISP:
        assert steps[f"/daq/{name}"]["method"] == "polyphase", name
        assert steps[f"/daq/{name}"]["factor"] == 4
    assert steps["/daq/floor1_vel"]["factor"] == 2
    assert not any(f"/daq/{name}" in steps for name in _ACC)
    kin = reconstruct(trial)
    kalman = next(s for s in kin.steps if s.name == "velocity_kalman")
    n = trial.t_s.size
    for fl in kalman.params["floors"]:
        text = fl["measurement_instants"]
        k = int(text.split("(")[1].split()[0])
        assert abs(k - n / 4) <= 1, (text, n)
