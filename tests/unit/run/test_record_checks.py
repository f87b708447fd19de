"""The day's records against each other and against the identified model
(pipeline.run.record_checks): a trial whose rig record is not the day's, masses and
tendon geometry wrong in every file (the committed day's identification runs with
their rig records rewritten, identified again), the reference of several uncontrolled
trials named."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from pipeline.data import FlagKind, QualityFlag, RigMeta, Trial
from pipeline.run.record_checks import (
    K_H_TOL,
    MASS_SCALE_TOL,
    model_rig_flags,
    reference_choice_flags,
    rig_record_flags,
)
from tests.builders.results import DEFAULT_SPECS, make_day_input, with_specs

COMMITTED = Path(__file__).resolve().parents[3] / "raw" / "2026-12-12"
RIG = RigMeta(3, (981.0, 981.0, 981.0), 2, 36.0, 438000.0, 1)


def _trial(rig: RigMeta) -> Any:
    return SimpleNamespace(rig=rig)


def test_a_trial_with_another_rig_record_is_flagged_and_only_it() -> None:
    odd = dataclasses.replace(RIG, tendon_angle_deg=30.0)
    trials = {"01-a": _trial(RIG), "02-b": _trial(odd), "03-c": _trial(RIG)}
    flags = rig_record_flags(trials)
    assert list(flags) == ["02-b"]
    assert str(flags["02-b"]) == (
        "rig_record - the rig record differs from the day's (2 of 3 trials, e.g. 01-a): "
        "tendon_angle_deg 30.0 (the day's: 36.0)"
    )
    assert rig_record_flags({"01-a": _trial(RIG), "02-b": _trial(RIG)}) == {}
    assert rig_record_flags({"01-a": _trial(odd)}) == {}


def test_the_clean_days_models_against_their_records() -> None:
    """The committed (frame) day's and the shear day's identified mass scale and k_h
    (docs/outputs.md): inside the thresholds."""
    for scale, kh in ((1.0304022134728446, 558533.152635789), (1.0004281324027207, 565041.45)):
        model = SimpleNamespace(mass_scale=scale, stderr={}, tendon_horizontal_stiffness_N_per_m=kh)
        assert model_rig_flags(model, RIG) == ()  # type: ignore[arg-type]
        assert abs(scale - 1) < MASS_SCALE_TOL
        assert abs(kh / RIG.tendon_horizontal_stiffness_N_per_m - 1) < K_H_TOL


@pytest.fixture(scope="module")
def id_runs() -> list[Trial]:
    from pipeline.ingest import read_trial

    return [read_trial(COMMITTED / f"{s}.mcap") for s in ("01-white-noise-id", "02-actuator-id")]


def _identified(trials: list[Trial], **rig: Any) -> tuple[Any, RigMeta]:
    from pipeline.config import load_config
    from pipeline.identify import identify_day
    from pipeline.reconstruct import reconstruct

    cfg = load_config(None)
    ts = [dataclasses.replace(t, rig=dataclasses.replace(t.rig, **rig)) for t in trials]
    kins = {t.stem: reconstruct(t, cfg.reconstruct) for t in ts}
    model, _ = identify_day(ts, kins, cfg.identify)
    return model, ts[0].rig


@pytest.mark.slow
def test_masses_10_percent_high_in_every_file(id_runs: list[Trial]) -> None:
    masses = tuple(1.1 * m for m in id_runs[0].rig.floor_masses_kg)
    model, rig = _identified(id_runs, floor_masses_kg=masses)
    (flag,) = model_rig_flags(model, rig)
    assert (flag.kind, flag.topic) == (FlagKind.RIG_RECORD, "/model/masses")
    # the dynamic masses are 1.0304 x the true record's (docs/outputs.md): 1.0304 / 1.1
    assert dict(flag.values)["mass_scale"] == pytest.approx(1.0304 / 1.1, abs=0.002)


@pytest.mark.slow
def test_the_tendon_angle_wrong_in_every_file(id_runs: list[Trial]) -> None:
    model, rig = _identified(id_runs, tendon_angle_deg=30.0)
    by_topic = {f.topic: f for f in model_rig_flags(model, rig)}
    ratio = dict(by_topic["/model/tendons"].values)["k_h_ratio"]
    # the load cells' force is cos 30 / cos 36 too large, the record's k_h cos^2 30 / cos^2 36:
    # their ratio, times the clean day's 0.974
    c30, c36 = math.cos(math.radians(30)), math.cos(math.radians(36))
    assert ratio == pytest.approx(0.974 * c36 / c30, abs=0.005)
    assert "/model/masses" in by_topic  # the measured control force is off by as much


def test_two_uncontrolled_trials_of_one_record_name_the_reference() -> None:
    none = next(s for s in DEFAULT_SPECS if s.law == "none" and s.kind == "earthquake")
    second = dataclasses.replace(none, stem="2026-12-12_99_again", trial_id="T99")
    # two unmarked uncontrolled runs of one record are not taken for repeats (only a
    # record's repeat_of says so): the first is the baseline, and the choice is noted
    unmarked = reference_choice_flags(make_day_input((*with_specs(), second)).day)
    assert unmarked and all(second.stem in f.detail for f in unmarked.values())
    assert reference_choice_flags(make_day_input().day) == {}
    # marked as different tests (repeat_of): the first is the baseline, the other named
    a = dataclasses.replace(none, repeat_of="morning", repeat_index=1)
    b = dataclasses.replace(second, repeat_of="afternoon", repeat_index=1)
    specs = [a if s is none else s for s in with_specs()]
    day = make_day_input((*specs, b)).day
    notes = reference_choice_flags(day)
    assert notes, "the controlled trials of that record get a note"
    for stem, flag in notes.items():
        r = next(t for t in day.trials if t.outcome.stem == stem)
        assert r.meta is not None and r.meta.excitation == none.excitation
        assert flag == QualityFlag(
            FlagKind.REFERENCE_CHOICE,
            detail=f"reductions against {none.stem} ({none.trial_id}), the first uncontrolled "
            f"trial of {none.excitation!r} x {none.scale:g}; also uncontrolled: {second.stem}",
        )
    # a repeated baseline beside another uncontrolled test
    c = dataclasses.replace(second, stem="2026-12-12_98_r2", trial_id="T98", repeat_of="morning",
                            repeat_index=2)  # fmt: skip
    notes = reference_choice_flags(make_day_input((*specs, c, b)).day)
    assert {f.detail for f in notes.values()} == {
        f"reductions against the mean of the uncontrolled repeats {none.stem}, {c.stem} of "
        f"{none.excitation!r} x {none.scale:g}; also uncontrolled: {second.stem}"
    }


def test_a_day_without_identification_runs_keeps_its_measured_cells(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from pipeline.cli import main
    from pipeline.errors import EXIT_TRIALS_FAILED
    from tests.builders.raw_files import write_raw_trial

    day = tmp_path / "raw" / "2026-12-12"
    day.mkdir(parents=True)
    write_raw_trial(day / "01-none.mcap", control_law="none", seed=1)
    out = tmp_path / "out"
    code = main(["-q", "run", str(day), "--out", str(out), "--no-progress", "--jobs", "1"])
    assert code == EXIT_TRIALS_FAILED  # README.md: the day's model could not be identified
    assert "  no model: the day's model could not be identified (flag no_model)" in (
        capsys.readouterr().out.splitlines()
    )
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    (trial,) = summary["trials"]
    assert trial["status"] == "processed"
    why = "no_model /model/structure - identification of the day failed"
    assert any(f.startswith(why) for f in trial["flags"]), trial["flags"]
    with open(out / "table1.csv", newline="", encoding="utf-8") as fh:
        rows = {(r["floor"], r["source"]): r for r in csv.DictReader(fh)}
    assert float(rows[("3", "exp")]["peak_abs_acc_g"]) > 0  # the measured cells stand
    assert rows[("3", "sim")]["peak_abs_acc_g"] == ""
    assert (out / "trials" / "01-none" / "kinematics.parquet").is_file()
    assert not (out / "trials" / "01-none" / "simulation.parquet").exists()
