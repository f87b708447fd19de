"""Tests of the virtual lab (pipeline.lab): sensors, rig, trials, the day build."""

from __future__ import annotations

import copy
import json
import math
import re
import subprocess
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import scipy.signal as sig
from mcap.reader import make_reader

from pipeline.config import ConfigError
from pipeline.data import G_M_S2, UNIT_TO_SI
from pipeline.formats.raw import sample_block_message_class
from pipeline.lab.day import build_day, load_schedule
from pipeline.lab.rig import RigPerturbation, TableDynamics, perturbed_rig
from pipeline.lab.sensors import (
    AntiAliasFilter,
    SensorSpec,
    adc_quantize,
    default_sensor_specs,
    quantization_step_v,
)
from pipeline.lab.trial import TrialPlan, compensate_drive, table_drive
from pipeline.physics.ground_motion import GroundMotion, load_record
from tests.builders.lock import require_lock_or_skip
from tests.builders.outputs import rerun_cli

ROOT = Path(__file__).resolve().parents[3]
#: The committed day's schedule on the idealised shear rig (the model class these checks need).
CONFIG = ROOT / "configs" / "lab-2026-12-12-shear.toml"
#: The committed day's own schedule (the frame rig).
COMMITTED_CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"
EMBEDDED_DAY = ROOT / "raw" / "2026-12-12"

#: Table 1 of the paper, El Centro x 1/4 without control, simulation column (the
#: nominal rig of docs/virtual-lab.md is tuned to it; the experiment column differs by up to 10 %).
PAPER_SIM_DISP_CM = (0.451, 1.096, 1.528)
PAPER_SIM_ACC_G = (0.217, 0.316, 0.400)


# ------------------------------------------------------------------------- helpers


def read_mcap(path: Path) -> dict[str, Any]:
    """Decode a trial file independently of pipeline.ingest: metadata, channel
    metadata, and every topic's (t_ns, values) in seq order."""
    SampleBlock = sample_block_message_class()
    out: dict[str, Any] = {"metadata": {}, "channels": {}, "topics": {}, "events": []}
    blocks: dict[str, list[tuple[int, int, int, np.ndarray]]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for md in reader.iter_metadata():
            out["metadata"][md.name] = dict(md.metadata)
        for _schema, channel, message in reader.iter_messages():
            out["channels"][channel.topic] = dict(channel.metadata)
            if channel.topic == "/events":
                out["events"].append((message.log_time, json.loads(message.data)))
                continue
            if channel.message_encoding == "protobuf":
                m = SampleBlock()
                m.ParseFromString(message.data)
                t0, period, seq, values = m.t0_ns, m.period_ns, m.seq, np.array(m.values)
            else:
                d = json.loads(message.data)
                t0, period, seq, values = (
                    d["t0_ns"],
                    d["period_ns"],
                    d["seq"],
                    np.array(d["values"]),
                )
            assert message.log_time == t0
            blocks.setdefault(channel.topic, []).append((seq, t0, period, values))
    for topic, bl in blocks.items():
        bl.sort(key=lambda b: b[0])
        assert [b[0] for b in bl] == list(range(len(bl))), f"{topic}: seq gap"
        t = np.concatenate([b[1] + b[2] * np.arange(b[3].size, dtype=np.int64) for b in bl])
        out["topics"][topic] = (t, np.concatenate([b[3] for b in bl]))
    return out


def _short_config(trials: list[str], duration_s: float | None = None) -> dict[str, Any]:
    """The embedded schedule cut down to the named trials (and shorter excitations)."""
    raw = tomllib.loads(CONFIG.read_text())
    raw = copy.deepcopy(raw)
    raw["trials"] = [t for t in raw["trials"] if t["name"] in trials]
    if duration_s is not None:
        for ex in raw["excitations"].values():
            ex["duration_s"] = min(ex["duration_s"], duration_s)
    return raw


@pytest.fixture(scope="module")
def el_centro_day(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The uncontrolled El Centro x 1/4 trial of the embedded schedule, built alone."""
    out = tmp_path_factory.mktemp("lab") / "day"
    return build_day(_short_config(["el-centro-none"]), out, keep_recordings=True)


# --------------------------------------------------------------------------- sensors


def test_quantization_step_is_two_range_over_65536() -> None:
    assert quantization_step_v(10.0) == pytest.approx(20.0 / 65536.0, rel=1e-15)
    step = quantization_step_v(5.0)
    v = np.array([0.0, 0.49 * step, 0.51 * step, -3.2 * step, 7.0, -9.0])
    q = adc_quantize(v, 5.0)
    # two's complement: the top code is one LSB short of +range_v, the bottom is -range_v
    np.testing.assert_allclose(q, [0.0, 0.0, step, -3.0 * step, 5.0 - step, -5.0])
    assert q[4] == 32767 * step and q[5] == -32768 * step
    # every output is a whole number of codes and within +-range_v
    codes = q / step
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-9)


def test_quantization_rejects_bad_range() -> None:
    with pytest.raises(ValueError, match="range_v must be finite and > 0"):
        quantization_step_v(0.0)


@pytest.mark.parametrize(("f_hz", "cutoff_hz", "order"), [(20.0, 100.0, 4), (3.0, 50.0, 2)])
def test_antialias_phase_matches_analytic_butterworth(
    f_hz: float, cutoff_hz: float, order: int
) -> None:
    """A sine through the simulated filter (4 kHz grid) lags by the analytic phase of
    the analog Butterworth filter and has its analytic gain."""
    aa = AntiAliasFilter(cutoff_hz, order)
    dt = 1.0 / 4000.0
    t = np.arange(round(4.0 / dt)) * dt
    x = np.sin(2 * np.pi * f_hz * t)
    x_rest = np.concatenate([np.zeros(1), x])  # at rest before the sine starts
    y = aa.apply(x_rest, dt)[1:]
    keep = t > 2.0  # transient gone
    basis = np.column_stack([np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t)])[keep]
    (a, b), *_ = np.linalg.lstsq(basis, y[keep], rcond=None)
    phase, gain = math.atan2(b, a), math.hypot(a, b)
    bb, ab = sig.butter(order, 2 * np.pi * cutoff_hz, analog=True)
    _, h = sig.freqs(bb, ab, worN=[2 * np.pi * f_hz])
    assert phase == pytest.approx(float(np.angle(h[0])), abs=1e-6)
    # the simulation is exact for the input linear between grid instants: that
    # interpolation passes the sine's fundamental with gain sinc^2(f dt), phase 0
    assert gain == pytest.approx(float(abs(h[0])) * np.sinc(f_hz * dt) ** 2, rel=1e-6)


def test_sensor_signal_path_calibration_and_clipping() -> None:
    spec = SensorSpec(
        name="floor1_acc", quantity="acceleration", location="floor1", frame="absolute",
        unit="g", sensitivity=0.25, offset_v=0.01, range_v=10.0, noise_rms_eng=0.0,
        zero_error_eng=0.003,
    )  # fmt: skip
    x = np.concatenate([np.zeros(4000), np.full(4000, 0.5), np.full(4000, 3.0)])  # g
    r = spec.acquire(x, 1 / 4000.0, np.arange(0, x.size, 4), np.random.default_rng(0))
    eng_back = (r.volts - spec.offset_v) * spec.sensitivity
    ok = ~r.clipped
    assert np.all(np.abs(eng_back[ok] - r.eng[ok]) <= 0.5 * spec.step_eng + 1e-12)
    assert r.eng[0] == pytest.approx(0.003)  # the zero error shows in the quiet data
    # 3 g is beyond +-2.5 g: the top code, one LSB short of range_v
    assert r.clipped[-1] and r.volts[-1] == spec.range_v - quantization_step_v(spec.range_v)
    assert spec.channel_metadata(1000.0)["adc_bits"] == "16"
    assert spec.step_eng == pytest.approx(0.25 * 20.0 / 65536.0)


def test_channel_metadata_has_the_raw_format_fields() -> None:
    specs = default_sensor_specs(3, 2, np.random.default_rng(1))
    want = {"quantity", "location", "frame", "unit", "sensitivity", "offset_v", "range_v",
            "sample_rate_hz", "lowpass_hz", "lowpass_order"}  # fmt: skip
    for name, spec in specs.items():
        md = spec.channel_metadata(1000.0)
        assert want <= set(md), name
        assert all(isinstance(v, str) for v in md.values())
        assert md["unit"] in UNIT_TO_SI
        if name.startswith("tendon"):
            assert md["direction"] in ("+1", "-1")
    assert set(specs) >= {"base_disp", "base_acc", "floor3_vel", "actuator_cmd", "tendon2_force"}


# ------------------------------------------------------------------------------ rig


def test_perturbed_rig_within_ranges_and_seeded() -> None:
    rig = perturbed_rig(7)
    nom = rig.nominal
    k = np.array(rig.structure.frame_story_stiffness_N_per_m)
    k0 = np.array(nom.frame_story_stiffness_N_per_m)
    assert np.all(np.abs(k / k0 - 1) <= 0.03) and not np.allclose(k, k0)
    assert abs(rig.structure.tendons.stiffness_N_per_m / nom.tendons.stiffness_N_per_m - 1) <= 0.03
    assert all(0.006 <= z <= 0.010 for z in rig.structure.damping_ratios_tested)
    assert rig.structure.masses_kg == nom.masses_kg
    np.testing.assert_allclose(rig.tested_model().modal().damping_ratios,
                               rig.structure.damping_ratios_tested, rtol=1e-9)  # fmt: skip
    ranges = RigPerturbation()
    lo, hi = ranges.actuator_delay_s
    assert lo - 0.000125 <= rig.actuator.delay_s <= hi + 0.000125  # rounded to the 4 kHz grid
    bw_lo, bw_hi = ranges.actuator_bandwidth_hz
    assert rig.actuator.bandwidth_hz is not None and bw_lo <= rig.actuator.bandwidth_hz <= bw_hi
    assert rig.actuator.delay_s * 4000 == pytest.approx(round(rig.actuator.delay_s * 4000))
    assert perturbed_rig(7) == rig
    assert perturbed_rig(8).structure != rig.structure


def test_table_tracks_a_slow_drive_with_its_gain() -> None:
    """Below its bandwidth the table's acceleration is gain x drive; its displacement
    is the double integral."""
    table = TableDynamics(natural_hz=35.0, damping_ratio=0.7, gain=0.98)
    h = 1 / 4000.0
    t = np.arange(round(10.0 / h)) * h
    f = 0.5
    drive = np.sin(2 * np.pi * f * t) * np.clip(t, 0, 1)
    resp = table.respond(drive, h)
    late = t > 5
    H = 0.98 / (1 - (f / 35.0) ** 2 + 2j * 0.7 * f / 35.0)
    H *= np.sinc(f * h) * np.exp(-1j * np.pi * f * h)  # the drive held over each step
    basis = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])[late]
    (a, b), *_ = np.linalg.lstsq(basis, resp[late, 2], rcond=None)
    assert complex(a, b) == pytest.approx(complex(H), abs=1e-6)
    np.testing.assert_allclose(np.gradient(resp[:, 0], h)[1:-1], resp[1:-1, 1], atol=1e-6)


def test_compensated_drive_brings_the_table_back_to_rest() -> None:
    rng = np.random.default_rng(3)
    g = GroundMotion("x", 1 / 250.0, rng.standard_normal(2500) + 0.3, "test")
    c = compensate_drive(g)
    v_end = c.acc_m_s2.sum() * c.dt_s
    lever = c.dt_s * c.n_samples - c.t_s - 0.5 * c.dt_s
    d_end = (c.acc_m_s2 * lever).sum() * c.dt_s
    assert abs(v_end) < 1e-12 and abs(d_end) < 1e-11
    assert c.acc_m_s2[0] == pytest.approx(g.acc_m_s2[0] - 0.3, abs=0.3)  # ends untouched-ish


# --------------------------------------------------------------------------- trials


def test_uncontrolled_el_centro_truth_within_15_percent_of_table1(el_centro_day: Any) -> None:
    truth = el_centro_day.recordings["01-el-centro-none"].truth
    disp_cm = [np.abs(truth[f"floor{i}_rel_disp_m"]).max() * 100 for i in (1, 2, 3)]
    acc_g = [np.abs(truth[f"floor{i}_abs_acc_m_s2"]).max() / G_M_S2 for i in (1, 2, 3)]
    np.testing.assert_allclose(disp_cm, PAPER_SIM_DISP_CM, rtol=0.15)
    np.testing.assert_allclose(acc_g, PAPER_SIM_ACC_G, rtol=0.15)
    # the locked tendons carry -k_h x_1
    kh = el_centro_day.rig.tendon_horizontal_stiffness_N_per_m
    np.testing.assert_allclose(truth.control_force_N, -kh * truth.floor1_rel_disp_m, rtol=1e-5,
                               atol=1e-3)  # fmt: skip


def test_truth_table_and_files(el_centro_day: Any) -> None:
    out = el_centro_day.out_dir
    assert sorted(p.name for p in out.iterdir()) == ["01-el-centro-none.mcap", "truth"]
    df = pd.read_parquet(out / "truth" / "01-el-centro-none.parquet")
    cols = ["t_s", "control_force_N", "base_acc_m_s2"]
    for q in ("rel_disp_m", "rel_vel_m_s", "abs_acc_m_s2"):
        cols += [f"floor{i}_{q}" for i in (1, 2, 3)]
    assert set(cols) <= set(df.columns)
    rec = el_centro_day.recordings["01-el-centro-none"]
    np.testing.assert_array_equal(df.t_s.to_numpy(), rec.t_s("/daq/floor1_acc"))
    assert df.t_s.iloc[0] <= -2.0 and df.t_s.iloc[-1] >= 15.0 + 3.0 - 1e-3
    rig_toml = tomllib.loads((out / "truth" / "rig.toml").read_text())
    for key in ("masses_kg", "frame_story_stiffness_N_per_m", "damping_C_N_s_per_m",
                "damping_ratios", "frequencies_hz"):  # fmt: skip
        assert key in rig_toml["structure"]
    assert rig_toml["tendons"]["horizontal_stiffness_N_per_m"] == pytest.approx(
        el_centro_day.rig.tendon_horizontal_stiffness_N_per_m
    )
    assert {"bandwidth_hz", "delay_s", "gain"} <= set(rig_toml["actuator"])


def test_rebuild_gives_the_same_samples(el_centro_day: Any, tmp_path: Path) -> None:
    again = build_day(_short_config(["el-centro-none"]), tmp_path / "day")
    a = read_mcap(el_centro_day.files[0])
    b = read_mcap(again.files[0])
    assert a["metadata"] == b["metadata"]
    assert a["topics"].keys() == b["topics"].keys()
    for topic in a["topics"]:
        np.testing.assert_array_equal(a["topics"][topic][0], b["topics"][topic][0])
        np.testing.assert_array_equal(a["topics"][topic][1], b["topics"][topic][1])
    pd.testing.assert_frame_equal(
        pd.read_parquet(el_centro_day.out_dir / "truth" / "01-el-centro-none.parquet"),
        pd.read_parquet(again.out_dir / "truth" / "01-el-centro-none.parquet"),
    )


def test_another_seed_gives_another_day(el_centro_day: Any, tmp_path: Path) -> None:
    other = build_day(_short_config(["el-centro-none"]), tmp_path / "day", seed=5, rig_seed=6,
                      keep_recordings=True)  # fmt: skip
    assert other.rig.structure != el_centro_day.rig.structure
    a = el_centro_day.recordings["01-el-centro-none"].topics["/daq/floor3_acc"].values
    b = other.recordings["01-el-centro-none"].topics["/daq/floor3_acc"].values
    assert a.size != b.size or not np.array_equal(a, b)


def test_file_contents_match_the_recording(el_centro_day: Any) -> None:
    """Independent decode: volts and times as simulated, metadata as docs/raw-format.md."""
    rec = el_centro_day.recordings["01-el-centro-none"]
    f = read_mcap(el_centro_day.files[0])
    for topic, tr in rec.topics.items():
        t, v = f["topics"][topic]
        np.testing.assert_array_equal(t, tr.t_ns)
        np.testing.assert_array_equal(v, tr.values)
        assert f["channels"][topic] == dict(tr.metadata)
    trial = f["metadata"]["trial"]
    assert trial["kind"] == "earthquake" and trial["control_law"] == "none"
    assert trial["excitation"] == "El Centro 1940 N-S" and trial["excitation_scale"] == "0.25"
    assert "controller" not in f["metadata"]
    assert f["metadata"]["trial_end"] == {"status": "completed", "reason": ""}
    rig = f["metadata"]["rig"]
    assert json.loads(rig["floor_masses_kg"]) == [981.0, 981.0, 981.0]
    assert float(rig["tendon_stiffness_kN_per_m"]) == 438.0  # nominal, not the truth
    events = [e["event"] for _, e in f["events"]]
    assert events == ["start", "stop"]
    assert f["events"][0][0] == rec.start_ns


def test_controlled_trial_reads_feedback_and_applies_near_target(tmp_path: Path) -> None:
    """An LQR trial: controller topics present, applied peak force near the design
    target, actuator follows x_1 + u / k_h."""
    day = build_day(_short_config(["el-centro-lqr"], duration_s=8.0), tmp_path / "d",
                    keep_recordings=True)  # fmt: skip
    rec = day.recordings["01-el-centro-lqr"]
    assert {"/controller/force_cmd", "/daq/actuator_cmd"} <= set(rec.topics)
    f = read_mcap(day.files[0])
    ctrl = f["metadata"]["controller"]
    assert ctrl["law"] == "lqr" and ctrl["sample_rate_hz"] == "500.0"
    assert ctrl["delay_samples"] == "1" and len(json.loads(ctrl["gain_K"])) == 6
    peak = np.abs(rec.truth.control_force_N).max()
    assert peak == pytest.approx(float(ctrl["design_peak_force_kN"]) * 1e3, rel=0.15)
    assert np.abs(rec.truth.actuator_disp_m).max() > 1e-3


def test_bad_schedule_keys_are_named(tmp_path: Path) -> None:
    raw = _short_config(["el-centro-none"])
    raw["day"]["sed"] = 1
    with pytest.raises(ConfigError, match=r"unknown key day\.sed"):
        load_schedule(raw)
    raw = _short_config(["el-centro-none"])
    raw["trials"][0]["lawz"] = "lqr"
    with pytest.raises(ConfigError, match=r"unknown key trials\[1\]\.lawz"):
        load_schedule(raw)
    raw = _short_config(["el-centro-none"])
    raw["excitations"]["el_centro"]["record"] = "taft_1952"
    with pytest.raises(ConfigError, match="taft_1952"):
        load_schedule(raw)
    raw = _short_config(["el-centro-none"])
    raw.setdefault("controller", {})["design_weight"] = "kinetic"
    with pytest.raises(ConfigError, match=r"controller\.design_weight must be one of"):
        load_schedule(raw)
    sched = load_schedule(_short_config(["el-centro-none"]))
    assert sched.design_weight == "acceleration_energy"
    assert (sched.design_energy_weight, sched.min_gain_margin) == (0.4, 1.75)
    raw = _short_config(["el-centro-none"])
    for key in ("min_gain_margin", "design_energy_weight"):
        del raw["controller"][key]
    raw["controller"]["design_weight"] = "acceleration"
    sched = load_schedule(raw)  # the defaults
    assert (sched.design_weight, sched.design_energy_weight, sched.min_gain_margin) == (
        "acceleration", 0.4, 1.5)  # fmt: skip
    raw["controller"]["min_gain_margin"] = -1.0
    with pytest.raises(ConfigError, match=r"controller\.min_gain_margin must be >= 0"):
        load_schedule(raw)


def test_refuses_to_overwrite_without_force(el_centro_day: Any) -> None:
    with pytest.raises(FileExistsError, match="exists"):
        build_day(_short_config(["el-centro-none"]), el_centro_day.out_dir)


def test_plan_validation() -> None:
    with pytest.raises(ValueError, match="needs actuator_command_m"):
        TrialPlan(kind="actuator_identification")
    with pytest.raises(ValueError, match="needs a table drive"):
        TrialPlan(kind="earthquake")


# ------------------------------------------------------------------- round trip


def test_round_trip_through_ingest(el_centro_day: Any) -> None:
    from pipeline import ingest

    rec = el_centro_day.recordings["01-el-centro-none"]
    trial = ingest.read_trial(el_centro_day.files[0])
    for topic, tr in rec.topics.items():
        ch = trial.channels[topic]
        np.testing.assert_allclose(ch.t_s, rec.t_s(topic), rtol=0, atol=1e-9)
        si = UNIT_TO_SI[tr.unit]
        ok = np.asarray(ch.valid)
        assert ok.mean() > 0.99
        if tr.step_eng > 0:
            # within a step, and the rounding to the held samples' single precision
            err = np.abs(ch.values_si[ok] - tr.eng[ok] * si)
            held = 2.0**-24 * np.abs(tr.eng[ok] * si)
            assert np.all(err <= tr.step_eng * si * (1 + 1e-9) + held), topic
        else:  # rounded to the held samples' single precision: half an ulp
            np.testing.assert_allclose(
                ch.values_si[ok], tr.eng[ok] * si, rtol=2.0**-24 * (1 + 1e-9), atol=0
            )


# -------------------------------------------------------------------- embedded day


def _embedded_files() -> list[Path]:
    return sorted(EMBEDDED_DAY.glob("*.mcap"))


@pytest.mark.parametrize("path", _embedded_files(), ids=lambda p: p.name)
def test_rerun_mcap_check_embedded(path: Path) -> None:
    res = subprocess.run([rerun_cli(), "mcap", "check", str(path)], capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert res.returncode == 0, res.stderr
    rows = [ln for ln in res.stdout.splitlines() if ln.strip().split(" ")[0] in
            ("ok", "warn", "warning", "error", "fail")]  # fmt: skip
    assert rows and all(r.split()[0] == "ok" for r in rows), res.stdout


def test_rerun_mcap_check_json_encoding(tmp_path: Path) -> None:
    day = build_day(_short_config(["el-centro-lqr"], duration_s=3.0), tmp_path / "d",
                    encoding="json")  # fmt: skip
    res = subprocess.run([rerun_cli(), "mcap", "check", str(day.files[0])], capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert read_mcap(day.files[0])["topics"]["/controller/force_cmd"][1].size > 0


#: How close a rebuild of the embedded day is to the committed files when the numerical
#: libraries are not the locked ones (``requirements-lock.txt``; under the lock the files
#: are byte-identical, :func:`test_full_day_rebuild_is_byte_identical_under_the_lock`).
#: Metadata numbers (the designed gains, printed to 9 digits): relative 1e-6. Samples,
#: relative to the channel's largest value: 1e-6 where the loop is linear (uncontrolled
#: and LQR trials); 5e-3 under the switching laws, whose switching turns a rounding of
#: the gains into a different switching instant and then a slightly different history (a
#: new LAPACK moved the designed gains by 1.2e-8, and the order-1 trial's force command by
#: 1.5e-3 of its largest value, its RMS by 1.3e-3).
REBUILD_METADATA_RTOL = 1e-6
REBUILD_SAMPLE_TOL_LINEAR = 1e-6
REBUILD_SAMPLE_TOL_SWITCHING = 5e-3

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


@pytest.fixture(scope="module")
def rebuilt_day(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The whole embedded day rebuilt from its schedule and seed."""
    assert _embedded_files(), f"the embedded day {EMBEDDED_DAY} is missing"
    return build_day(
        COMMITTED_CONFIG, tmp_path_factory.mktemp("rebuild") / "day", keep_recordings=True
    )


def _assert_text_close(got: str, want: str, rtol: float, where: str) -> None:
    """Metadata text equal but for its numbers, which agree within ``rtol``."""
    assert _NUMBER.sub("#", got) == _NUMBER.sub("#", want), where
    for g, w in zip(_NUMBER.findall(got), _NUMBER.findall(want), strict=True):
        assert float(g) == pytest.approx(float(w), rel=rtol, abs=1e-300), where


@pytest.mark.slow
def test_full_day_rebuild_matches_embedded(rebuilt_day: Any) -> None:
    """Rebuild the whole embedded day from its schedule and compare every decoded value
    within the stated tolerances (any release of the numerical libraries); check the
    controlled trials behave."""
    day = rebuilt_day
    for path in day.files:
        a = read_mcap(path)
        b = read_mcap(EMBEDDED_DAY / path.name)
        assert a["metadata"].keys() == b["metadata"].keys()
        for record, fields in b["metadata"].items():
            assert a["metadata"][record].keys() == fields.keys(), (path.name, record)
            for key, want in fields.items():
                _assert_text_close(a["metadata"][record][key], want, REBUILD_METADATA_RTOL,
                                   f"{path.name} {record}.{key}")  # fmt: skip
        law = b["metadata"].get("controller", {}).get("law", "none")
        tol = REBUILD_SAMPLE_TOL_SWITCHING if "bang" in law else REBUILD_SAMPLE_TOL_LINEAR
        assert a["topics"].keys() == b["topics"].keys(), path.name
        for topic, (t_b, v_b) in b["topics"].items():
            t_a, v_a = a["topics"][topic]
            np.testing.assert_array_equal(t_a, t_b, err_msg=f"{path.name} {topic}")
            scale = float(np.abs(v_b).max()) or 1.0
            np.testing.assert_allclose(v_a, v_b, rtol=0, atol=tol * scale,
                                       err_msg=f"{path.name} {topic} ({law})")  # fmt: skip
    peaks = {stem: np.abs(r.truth["floor3_rel_disp_m"]).max() for stem, r in day.recordings.items()}
    for prefix, none in (("el-centro", "03-el-centro-none"), ("corralitos", "06-corralitos-none")):
        lqr = next(s for s in peaks if s.endswith(f"{prefix}-lqr"))
        mbb = [s for s in peaks if f"{prefix}-mbb" in s]
        for s in [lqr, *mbb]:
            assert peaks[s] < peaks[none]  # controlled and stable
        assert min(peaks[s] for s in mbb) < peaks[lqr]
    assert (
        sum(p.stat().st_size for p in EMBEDDED_DAY.rglob("*") if p.is_file()) <= 30e6
    )  # 16 trials (El Centro x 3): 27.2 MB


@pytest.mark.slow
def test_full_day_rebuild_is_byte_identical_under_the_lock(rebuilt_day: Any) -> None:
    """With the locked dependency set the rebuild is the committed day, byte for byte:
    raw files and truth. (Skips itself, saying why, only outside CI with other
    releases installed, as ``scripts/check-latest.sh`` does; fails in CI.)"""
    require_lock_or_skip()
    made = sorted(p.relative_to(rebuilt_day.out_dir)
                  for p in rebuilt_day.out_dir.rglob("*") if p.is_file())  # fmt: skip
    committed = sorted(p.relative_to(EMBEDDED_DAY) for p in EMBEDDED_DAY.rglob("*") if p.is_file())
    assert made == committed
    for rel in committed:
        assert (EMBEDDED_DAY / rel).read_bytes() == (rebuilt_day.out_dir / rel).read_bytes(), (
            f"{rel} differs from a rebuild under the lock: rebuild the embedded day "
            "(docs/contributing.md)"
        )


def test_embedded_day_is_the_schedule() -> None:
    assert _embedded_files(), f"the embedded day {EMBEDDED_DAY} is missing"
    sched = load_schedule(COMMITTED_CONFIG)
    assert sched.rig_kind == "frame"
    assert [p.stem for p in _embedded_files()] == [t.stem for t in sched.trials]
    assert (EMBEDDED_DAY / "truth" / "rig.toml").is_file()


def test_table_drive_of_a_record_is_at_the_table_rate() -> None:
    d = table_drive(load_record("el_centro_chopra"), scale=0.25, rate_hz=250.0, duration_s=5.0)
    assert d.rate_hz == pytest.approx(250.0)
    assert d.duration_s == pytest.approx(5.0, abs=0.01)
    assert d.pga_m_s2 == pytest.approx(0.25 * 0.319 * G_M_S2, rel=0.1)


def test_design_case_reads_through_the_velocity_chain() -> None:
    """The lab's tendon design case with its analog velocity chain: a chain that is
    nearly ideal (a 20 kHz low-pass and differentiator) reproduces the exact-state run;
    the lab's own chain (50 Hz low-pass, 100 Hz differentiator) lags, and so changes
    the applied force by a measurable amount."""
    from pipeline.lab.design import CATALOGUE_ACTUATOR, design_case
    from pipeline.physics.control import LinearFeedback, design_lqr
    from pipeline.physics.design import acceleration_Q
    from pipeline.physics.simulate import DigitalController, VelocityChain
    from pipeline.physics.structure import NOMINAL_RIG

    ground = load_record("el_centro_chopra").scaled(0.25)
    ctrl = DigitalController(rate_hz=500.0, delay_samples=1, substeps=8)
    frame = NOMINAL_RIG.frame_model()
    ss = frame.state_space()
    law = LinearFeedback(K=design_lqr(ss.A, ss.B, acceleration_Q(frame), 1e-4).K, u_max_N=4e3)

    def run(chain: VelocityChain | None) -> Any:
        case = design_case(NOMINAL_RIG, ground, ctrl, actuator=CATALOGUE_ACTUATOR,
                           velocity_chain=chain)  # fmt: skip
        return case.run(law)

    exact = run(None)
    near = run(VelocityChain(20_000.0, 2, 20_000.0))
    lab = run(VelocityChain(50.0, 2, 100.0))
    peak = lambda r: float(np.abs(r.control_force_N).max())  # noqa: E731
    assert 300.0 < peak(exact) < 3000.0
    np.testing.assert_allclose(near.control_force_N, exact.control_force_N, rtol=0,
                               atol=0.02 * peak(exact))  # fmt: skip
    assert abs(peak(near) / peak(exact) - 1) < 0.01
    d_near = np.abs(near.control_force_N - exact.control_force_N).max()
    d_lab = np.abs(lab.control_force_N - exact.control_force_N).max()
    assert d_lab > 5 * d_near
