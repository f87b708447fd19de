"""Repeated trials in the virtual lab (issue 22): ``[[trials]] repeat`` and ``[day]
repeat_order`` in the schedule, each run's own table variation (amplitude and start
delay of the drive), and what a repeated run records (``repeat_of``, ``repeat_index``,
its truth)."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import ConfigError
from pipeline.formats.truth import read_rig_truth
from pipeline.ingest import read_trial
from pipeline.lab.day import build_day
from pipeline.lab.recording import (
    REPEAT_AMPLITUDE_RANGE,
    REPEAT_DELAY_MAX_S,
    RunVariation,
    varied_drive,
)
from pipeline.lab.schedule import load_schedule, only_trials, repeat_name
from pipeline.physics.ground_motion import GroundMotion

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"


def _raw() -> dict:
    return copy.deepcopy(tomllib.loads(CONFIG.read_text(encoding="utf-8")))


def test_the_committed_schedule_runs_el_centro_three_times_in_series() -> None:
    s = load_schedule(CONFIG)
    stems = [t.stem for t in s.trials]
    # the first series keeps the day's sequence numbers; the repeats follow in series
    assert stems == [
        "01-white-noise-id", "02-actuator-id", "03-el-centro-none", "04-el-centro-lqr",
        "05-el-centro-mbb3", "06-corralitos-none", "07-corralitos-lqr", "08-corralitos-mbb1",
        "09-corralitos-mbb2", "10-corralitos-mbb3", "11-el-centro-none-r2",
        "12-el-centro-lqr-r2", "13-el-centro-mbb3-r2", "14-el-centro-none-r3",
        "15-el-centro-lqr-r3", "16-el-centro-mbb3-r3",
    ]  # fmt: skip
    groups: dict[str, list[int]] = {}
    for t in s.trials:
        if t.repeat_of:
            groups.setdefault(t.repeat_of, []).append(t.repeat_index)
    assert groups == {n: [1, 2, 3] for n in ("el-centro-none", "el-centro-lqr", "el-centro-mbb3")}
    assert all(t.repeat_index == 0 and not t.repeat_of for t in s.trials if "corralitos" in t.name)
    lqr = [t for t in s.trials if t.repeat_of == "el-centro-lqr"]
    assert {(t.kind, t.excitation, t.law_spec) for t in lqr} == {
        ("earthquake", "el_centro", lqr[0].law_spec)
    }


def test_consecutive_order_numbers_an_entry_s_runs_one_after_another() -> None:
    raw = _raw()
    raw["day"]["repeat_order"] = "consecutive"
    stems = [t.stem for t in load_schedule(raw).trials]
    assert stems[2:9] == [
        "03-el-centro-none", "04-el-centro-none-r2", "05-el-centro-none-r3",
        "06-el-centro-lqr", "07-el-centro-lqr-r2", "08-el-centro-lqr-r3", "09-el-centro-mbb3",
    ]  # fmt: skip
    del raw["day"]["repeat_order"]  # the default
    assert [t.stem for t in load_schedule(raw).trials] == stems
    assert repeat_name("x", 1) == "x" and repeat_name("x", 3) == "x-r3"


def test_without_repeat_the_schedule_is_unchanged() -> None:
    raw = _raw()
    for t in raw["trials"]:
        t.pop("repeat", None)
    s = load_schedule(raw)
    assert [t.sequence for t in s.trials] == list(range(1, 11))
    assert all(t.repeat_index == 0 and t.repeat_of == "" for t in s.trials)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"repeat": 0}, r"trials\[3\]\.repeat must be 1\.\.20, got 0"),
        ({"repeat": True}, r"trials\[3\]\.repeat must be an integer"),
        ({"repeat": 2, "kind": "identification", "excitation": "white_noise"},
         r"trials\[3\]\.repeat: only earthquake trials are repeated"),
    ],
)  # fmt: skip
def test_bad_repeats_are_config_errors(change: dict, match: str) -> None:
    raw = _raw()
    raw["trials"][2].update(change)
    with pytest.raises(ConfigError, match=match):
        load_schedule(raw)


def test_a_name_a_repeat_takes_is_refused_and_so_is_a_bad_order() -> None:
    raw = _raw()
    clash = dict(raw["trials"][6], name="el-centro-lqr-r2")
    raw["trials"].append(clash)
    with pytest.raises(ConfigError, match=r"trials\[11\]\.name 'el-centro-lqr-r2' is used twice"):
        load_schedule(raw)
    raw = _raw()
    raw["day"]["repeat_order"] = "shuffled"
    with pytest.raises(ConfigError, match=r"day\.repeat_order must be one of consecutive, series"):
        load_schedule(raw)


def test_only_trials_keeps_named_runs_of_a_repeat() -> None:
    kept = only_trials(load_schedule(CONFIG), ["el-centro-lqr", "el-centro-lqr-r3"])
    assert [(t.stem, t.repeat_index) for t in kept.trials] == [
        ("04-el-centro-lqr", 1), ("15-el-centro-lqr-r3", 3)
    ]  # fmt: skip


def _pulse(fs: float, n: int, t0: float, width: float, delay: float = 0.0) -> np.ndarray:
    """The second derivative of a Gaussian displacement pulse: a drive that starts and
    ends at rest (its sum and first moment vanish), delayed by ``delay``."""
    t = np.arange(n) / fs - t0 - delay
    u = t / width
    return (4.0 * u**2 - 2.0) / width**2 * np.exp(-(u**2))


def test_a_varied_drive_is_the_drive_scaled_and_delayed() -> None:
    """Against the analytic pulse delayed by a fraction of a table sample: the
    band-limited delay and the amplitude factor, to 1e-6 of the peak."""
    fs, n = 250.0, 1000
    g = GroundMotion(name="pulse", dt_s=1 / fs, acc_m_s2=_pulse(fs, n, 1.5, 0.1), source="test")
    var = RunVariation(amplitude_factor=1.012, delay_s=0.0027)  # 0.675 of a sample
    out = np.asarray(varied_drive(g, var).acc_m_s2)
    assert out.size == n + 1 + 1  # ceil(0.675) + 1 more samples
    want = 1.012 * _pulse(fs, out.size, 1.5, 0.1, delay=0.0027)
    peak = np.abs(want).max()
    np.testing.assert_allclose(out, want, rtol=0, atol=1e-6 * peak)
    assert varied_drive(g, var).steps[-1].name == "run_to_run_variation"


def test_run_variations_are_seeded_and_in_their_ranges() -> None:
    rng = np.random.default_rng(5)
    draws = [RunVariation.draw(rng) for _ in range(200)]
    a = np.array([d.amplitude_factor for d in draws])
    d = np.array([d.delay_s for d in draws])
    assert np.all(np.abs(a - 1) <= REPEAT_AMPLITUDE_RANGE) and np.all((d >= 0) & (d <= 0.003))
    assert REPEAT_DELAY_MAX_S == 0.003 and a.std() > 0.005  # uniform over +-1.5 %
    assert RunVariation.draw(np.random.default_rng(5)) == draws[0]


def _tiny_day() -> dict:
    """The shear rig, no design (uncontrolled only): one short El Centro run, twice."""
    raw = _raw()
    del raw["rig"]
    raw["controller"]["design_model"] = "nominal"
    raw["day"]["pre_start_s"] = 0.5
    raw["day"]["post_s"] = 0.5
    raw["excitations"] = {"el_centro": dict(raw["excitations"]["el_centro"], duration_s=2.0)}
    raw["day"]["repeat_order"] = "consecutive"
    base = {k: v for k, v in raw["trials"][2].items() if k != "repeat"}
    raw["trials"] = [dict(base, repeat=2), dict(base, name="again")]
    return raw


def test_repeated_runs_record_their_group_and_their_own_table_motion(tmp_path: Path) -> None:
    build_day(_tiny_day(), tmp_path / "day")
    files = sorted((tmp_path / "day").glob("*.mcap"))
    assert [f.stem for f in files] == ["01-el-centro-none", "02-el-centro-none-r2", "03-again"]
    metas = [read_trial(f).meta for f in files]
    assert [(m.repeat_of, m.repeat_index) for m in metas] == [
        ("el-centro-none", 1), ("el-centro-none", 2), ("", None)
    ]  # fmt: skip
    truth = read_rig_truth(tmp_path / "day" / "truth" / "rig.toml")["trials"]
    assert "repeat" not in truth["03-again"]
    rep = [truth[f.stem]["repeat"] for f in files[:2]]
    assert [r["repeat_index"] for r in rep] == [1, 2]

    def rms(f: Path) -> float:
        d = np.asarray(read_trial(f).table_drive_m_s2, dtype=float)
        return float(np.sqrt(np.nanmean(d**2)))

    for r, f in zip(rep, files[:2], strict=True):
        assert abs(r["drive_amplitude_factor"] - 1) <= REPEAT_AMPLITUDE_RANGE
        assert 0 <= r["drive_delay_s"] <= REPEAT_DELAY_MAX_S
        # the drive's RMS scales with the run's factor (a delay keeps it)
        assert rms(f) / rms(files[2]) == pytest.approx(r["drive_amplitude_factor"], rel=2e-3)
    assert rep[0]["drive_amplitude_factor"] != rep[1]["drive_amplitude_factor"]


def test_the_design_runs_once_per_excitation_and_law_not_per_repeat(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``design_laws`` on the committed schedule (El Centro's laws run three times): one
    design per excitation, each law once (the design itself stubbed out)."""
    from types import SimpleNamespace

    import pipeline.lab.day as lab_day
    from pipeline.lab.sensors import DeviceTiming
    from pipeline.physics.control import NoControl

    calls: list[tuple[float, list[str]]] = []

    def fake_design(case: object, target: float, specs: list, **kw: object) -> dict:
        calls.append((target, [s.label for s in specs]))
        return {s.label: NoControl() for s in specs}

    monkeypatch.setattr(lab_day, "design_case", lambda *a, **k: SimpleNamespace(law_model=None))
    monkeypatch.setattr(lab_day, "weight_Q", lambda *a, **k: None)
    monkeypatch.setattr(lab_day, "design_lab_laws", fake_design)
    schedule = load_schedule(CONFIG)
    timing = DeviceTiming.for_rates(daq_rate_hz=1000.0, controller_rate_hz=500.0,
                                    controller_delay_samples=1, channel_rates_hz={})  # fmt: skip
    laws = lab_day.design_laws(schedule, timing)
    assert calls == [
        (861.0, ["lqr", "modified_bang_bang3"]),
        (1000.0, ["lqr", "modified_bang_bang1", "modified_bang_bang2", "modified_bang_bang3"]),
    ]
    assert len(laws) == 6
