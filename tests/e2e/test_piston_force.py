"""Table 1's control force under the paper's command formulation (issue 22), end to end.

A short day of the committed schedule (configs/lab-2026-12-12.toml, the frame rig, the
paper's formulation; its identification runs and El Centro without control, LQR and
the modified law of order 3) processed with the default config: the committed day's
five trials of :data:`TRIALS`, which are the virtual lab's build of the schedule cut to
them (``only_trials``) byte for byte (measured: the controlled trials are designed on
the identification runs alone; the committed day is the lab's build under the lock,
tests/unit/lab/test_lab.py), copied rather than built again, and processed on a copy
of the stage cache of the session's processed six-trial subset (``processed_subset_day``,
which holds these five trials: their reconstruction, the model, the re-simulations and
loop health are served from it, keyed by content; Table 1, the other tables, validation
and the pages are made for this day). The laws are designed
at equal peak piston force ``k_h x_a`` (the controller record's
``design_peak_force_kN``), and Table 1 now shows that force:

* every controlled trial's peak, experiment and simulation, within 3 % of the design
  force (the load cells' tendon force, brace included, is twice it);
* the uncontrolled trial's far below it: its piston moves only by the oil column's
  compliance of the locked actuator, ``k_h x_a = (k_h - k_lock) x_c``, which the
  measured piston confirms (within 5 % of ``k_h`` times the measured piston's peak);
* the tables agree: errors.csv's and criteria.csv's force (J5 = peak / W) are Table 1's;
  validation compares the piston force against the truth's ``k_h x_a``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.data import G_M_S2
from pipeline.lab.day import load_schedule
from pipeline.lab.schedule import only_trials

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"
TRIALS = ("white-noise-id", "actuator-id", "el-centro-none", "el-centro-lqr", "el-centro-mbb3")
#: Controlled peaks against the design force (issue 22).
DESIGN_FORCE_PCT = 3.0
#: The uncontrolled trial's piston force against k_h times the measured piston.
MEASURED_PISTON_PCT = 5.0


@pytest.fixture(scope="module")
def processed(committed_day: Path, processed_subset_day, tmp_path_factory: pytest.TempPathFactory):
    from pipeline import process_day
    from tests.builders.raw_files import copy_day

    stems = [t.stem for t in only_trials(load_schedule(CONFIG), list(TRIALS)).trials]
    assert set(stems) < set(processed_subset_day.trials["stem"])
    raw = tmp_path_factory.mktemp("paper-formulation") / "2026-12-12"
    copy_day(committed_day, raw, stems)
    out = raw.parent / "out"
    shutil.copytree(processed_subset_day.out_dir / ".cache", out / ".cache")
    result = process_day(raw, out, use_cache=True)
    assert not result.from_cache  # this day's tables and pages made
    assert all(names == () for names in result.computed.values()), result.computed
    return raw, result


def _design_forces_kN(raw: Path) -> dict[str, float]:
    from pipeline.ingest import read_trial

    out = {}
    for f in sorted(raw.glob("*.mcap")):
        t = read_trial(f)
        if t.controller is not None:
            assert t.controller.extra["command_formulation"] == "paper"
            out[f.stem] = float(t.controller.extra["design_peak_force_kN"])
    return out


def _force_rows(t1: pd.DataFrame) -> pd.DataFrame:
    rows = t1[t1["floor"] == 1]
    return rows.pivot_table(index="trial_id", columns="source", values="peak_control_force_kN")


def test_controlled_trials_show_the_design_force(processed) -> None:
    raw, result = processed
    design = _design_forces_kN(raw)
    assert len(design) == 2
    forces = _force_rows(result.table1)
    for stem, target in design.items():
        row = forces.loc[f"{result.day}/{stem[:2]}"]
        for source in ("exp", "sim"):
            assert abs(row[source] / target - 1.0) * 100 < DESIGN_FORCE_PCT, (stem, source)
        kin = pd.read_parquet(result.out_dir / "trials" / stem / "kinematics.parquet")
        after = kin["t_s"] >= 0
        tendon_peak_kN = float(np.max(np.abs(kin["control_force_N"][after]))) / 1e3
        assert tendon_peak_kN > 1.8 * target  # the brace's share the table no longer shows
        sim = pd.read_parquet(result.out_dir / "trials" / stem / "simulation.parquet")
        assert float(np.max(np.abs(sim["piston_force_N"]))) / 1e3 == pytest.approx(
            row["sim"], rel=1e-6
        )


def test_the_uncontrolled_trial_shows_the_locked_pistons_force(processed) -> None:
    raw, result = processed
    target = max(_design_forces_kN(raw).values())
    stem = "03-el-centro-none"
    shown = float(_force_rows(result.table1).loc[f"{result.day}/03", "exp"])
    kin = pd.read_parquet(result.out_dir / "trials" / stem / "kinematics.parquet")
    after = kin["t_s"] >= 0
    model = result.summary["model"]
    k_h = float(model["tendon_horizontal_stiffness_N_per_m"])
    k_lock = float(model["locked_brace_stiffness_N_per_m"])
    measured_kN = k_h * float(np.max(np.abs(kin["actuator_disp_m"][after]))) / 1e3
    assert abs(shown / measured_kN - 1.0) * 100 < MEASURED_PISTON_PCT
    # the locked actuator's oil column: k_h x_a = (k_h - k_lock) x_c, F = -k_lock x_c
    tendon_kN = float(np.max(np.abs(kin["control_force_N"][after]))) / 1e3
    assert shown == pytest.approx(tendon_kN * (k_h - k_lock) / k_lock, rel=0.05)
    assert shown < 0.35 * target < 0.35 * tendon_kN


def test_errors_criteria_and_validation_use_the_same_force(processed) -> None:
    _raw, result = processed
    t1 = _force_rows(result.table1)
    errs = result.errors
    errs = errs[errs["floor"] == 1].set_index("trial_id")
    for tid in t1.index:
        assert errs.loc[tid, "exp_peak_control_force_kN"] == pytest.approx(t1.loc[tid, "exp"])
        assert errs.loc[tid, "sim_peak_control_force_kN"] == pytest.approx(t1.loc[tid, "sim"])
    crit = pd.read_csv(result.out_dir / "criteria.csv")
    crit = crit[crit["normalisation"] == "equal_peak"]  # as run (equal_rms: LQR re-tuned)
    assert len(crit) > 0
    weight_N = float(np.sum(result.summary["model"]["masses_kg"])) * G_M_S2
    for _, row in crit.iterrows():
        assert row["J5"] == pytest.approx(t1.loc[row["trial_id"], row["source"]] * 1e3 / weight_N)
    validation = result.summary["validation"]
    for stem in ("04-el-centro-lqr", "05-el-centro-mbb3"):
        for block in ("reconstruction", "simulation"):
            piston = validation[block][stem]["piston_force"]
            assert piston["rms_err_pct"] < 10.0 and abs(piston["peak_value_err_pct"]) < 3.0
