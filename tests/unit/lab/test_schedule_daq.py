"""The schedule's ``[daq]`` table and the lab's device rates (pipeline.lab.schedule,
pipeline.lab.sensors, pipeline.lab.trial): DAQ and controller rates, channels at their
own rates, channels not recorded, the physics grid's rate, anti-alias cutoffs."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import ConfigError
from pipeline.formats.raw import DAQ_PREFIX
from pipeline.lab.rig import perturbed_rig
from pipeline.lab.schedule import load_schedule, rig_daq_channels
from pipeline.lab.sensors import (
    DeviceTiming,
    antialias_cutoff_hz,
    default_sensor_specs,
    physics_rate_for,
)
from pipeline.lab.trial import TrialPlan, simulate_trial
from pipeline.physics.ground_motion import band_limited_white_noise
from pipeline.physics.structure import NOMINAL_RIG

ROOT = Path(__file__).resolve().parents[3]
EMBEDDED = ROOT / "configs" / "lab-2026-12-12.toml"


def _raw(**sections: dict) -> dict:
    raw = tomllib.loads(EMBEDDED.read_text(encoding="utf-8"))
    out = copy.deepcopy(raw)
    for key, table in sections.items():
        out.setdefault(key, {}).update(table)
    return out


def test_defaults_without_a_daq_table() -> None:
    s = load_schedule(EMBEDDED)
    assert s.daq_rate_hz == 1000.0
    assert dict(s.channel_rates_hz) == {}
    assert s.omit_channels == ()
    assert s.controller_rate_hz == 500.0


def test_daq_keys_are_read() -> None:
    s = load_schedule(_raw(
        daq={"rate_hz": 5000, "channel_rates_hz": {"floor1_disp": 1000.0},
             "omit_channels": ["floor2_disp", "floor1_vel"]},
        controller={"rate_hz": 2000.0},
    ))  # fmt: skip
    assert s.daq_rate_hz == 5000.0
    assert dict(s.channel_rates_hz) == {"floor1_disp": 1000.0}
    assert s.omit_channels == ("floor2_disp", "floor1_vel")
    assert s.controller_rate_hz == 2000.0


@pytest.mark.parametrize(
    ("daq", "ctrl", "match"),
    [
        ({"rate_hz": 100.0}, {}, r"daq\.rate_hz must be 200 to 5000 Hz"),
        ({"rate_hz": 6000.0}, {}, r"daq\.rate_hz must be 200 to 5000 Hz"),
        ({"rate_hz": 999.5}, {}, r"daq\.rate_hz must be a whole number of Hz"),
        ({"rate_hz": 768.0}, {}, r"daq\.rate_hz must be a whole number of Hz"),
        ({"rate_hz": "fast"}, {}, r"daq\.rate_hz must be a number"),
        ({"sample_rate": 1000.0}, {}, r"unknown key daq\.sample_rate"),
        ({"channel_rates_hz": {"floor9_acc": 2000.0}}, {}, r"floor9_acc: not a channel"),
        ({"channel_rates_hz": {"floor1_acc": 50.0}}, {}, r"channel_rates_hz\.floor1_acc"),
        ({"omit_channels": ["floor4_disp"]}, {}, r"'floor4_disp' is not a channel"),
        ({"omit_channels": ["base_acc"]}, {}, r"'base_acc' cannot be omitted"),
        ({"omit_channels": ["base_disp"]}, {}, r"'base_disp' cannot be omitted"),
        ({"omit_channels": "floor2_disp"}, {}, r"omit_channels must be a list"),
        ({"omit_channels": ["floor2_disp", "floor2_disp"]}, {}, r"lists a channel twice"),
        ({"omit_channels": ["floor2_disp"], "channel_rates_hz": {"floor2_disp": 500.0}}, {},
         r"floor2_disp is both omitted and given a rate"),
        ({"channel_rates_hz": {"floor1_acc": 400.0}}, {},
         r"daq\.channel_rates_hz\.floor1_acc = 400 Hz does not divide the fastest DAQ rate 1000"),
        ({"channel_rates_hz": {"floor1_acc": 2000.0, "floor1_disp": 800.0}}, {},
         r"daq\.channel_rates_hz\.floor1_disp = 800 Hz does not divide .* 2000 Hz"),
        ({}, {"rate_hz": 100.0}, r"controller\.rate_hz must be 200 to 2000 Hz"),
        ({}, {"rate_hz": 4000.0}, r"controller\.rate_hz must be 200 to 2000 Hz"),
    ],
)  # fmt: skip
def test_daq_errors_name_the_key(daq: dict, ctrl: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        load_schedule(_raw(daq=daq, controller=ctrl))


def test_rig_daq_channels_are_the_lab_specs() -> None:
    specs = default_sensor_specs(3, 2, np.random.default_rng(0))
    assert rig_daq_channels(NOMINAL_RIG) == tuple(specs)


@pytest.mark.parametrize(
    ("rates", "expected"),
    [
        ((1000.0, 500.0, 250.0), 4000.0),  # today's: exactly 4 kHz
        ((5000.0, 2000.0, 250.0), 10000.0),
        ((200.0, 200.0, 250.0), 4000.0),
        ((2000.0, 1000.0, 500.0, 500.0, 250.0), 4000.0),
        ((2500.0, 500.0, 250.0), 5000.0),
        ((200.0, 2000.0, 250.0), 4000.0),
        ((4000.0, 500.0, 250.0), 8000.0),  # at least twice the fastest device
    ],
)
def test_physics_rate_is_a_common_multiple(rates: tuple[float, ...], expected: float) -> None:
    assert physics_rate_for(rates) == expected
    assert all((expected / r) % 1 == 0 for r in rates)


def test_physics_rate_needs_whole_ns_periods() -> None:
    with pytest.raises(ValueError, match="whole-ns step"):
        physics_rate_for((3000.0, 500.0, 250.0))  # a 333 333.3 ns period


def test_antialias_cutoff_suits_the_rate() -> None:
    assert antialias_cutoff_hz(1000.0) == 100.0  # today's
    assert antialias_cutoff_hz(5000.0) == 500.0
    assert antialias_cutoff_hz(2000.0) == 200.0
    assert antialias_cutoff_hz(200.0) == 80.0
    assert antialias_cutoff_hz(400.0) == 100.0
    assert antialias_cutoff_hz(250.0) == 100.0


def test_device_timing_refuses_a_rate_not_dividing_the_daq_clock() -> None:
    with pytest.raises(ValueError, match="divide the fastest DAQ rate"):
        DeviceTiming.for_rates(daq_rate_hz=1000.0, channel_rates_hz={"floor1_acc": 400.0})


def test_channels_at_their_rates_share_the_daq_clock() -> None:
    """A channel at 500 Hz samples every 4th instant of the 2 kHz channels, from the same
    first instant; the truth is on the 2 kHz instants; an omitted channel is absent."""
    timing = DeviceTiming.for_rates(
        daq_rate_hz=1000.0, channel_rates_hz={"floor1_acc": 2000.0, "floor1_disp": 500.0}
    )
    assert timing.physics_rate_hz == 4000.0
    rig = perturbed_rig(None)
    sensors = default_sensor_specs(3, 2, np.random.default_rng(1))
    drive = band_limited_white_noise(2.0, 250.0, 0.5, 20.0, 0.1, 3)
    plan = TrialPlan(kind="identification", drive=drive, pre_start_s=0.5, post_s=0.5)
    rec = simulate_trial(rig, sensors, plan, seed=5, timing=timing,
                         omit_channels=("floor2_disp",))  # fmt: skip
    acc, disp, base = (rec.topics[DAQ_PREFIX + n] for n in ("floor1_acc", "floor1_disp",
                                                            "base_acc"))  # fmt: skip
    assert (acc.period_ns, base.period_ns, disp.period_ns) == (500_000, 1_000_000, 2_000_000)
    assert acc.t0_ns == base.t0_ns == disp.t0_ns
    assert acc.metadata["sample_rate_hz"] == "2000.0"
    assert disp.metadata["sample_rate_hz"] == "500.0"
    assert acc.metadata["lowpass_hz"] == sensors["floor1_acc"].channel_metadata(1)["lowpass_hz"]
    assert DAQ_PREFIX + "floor2_disp" not in rec.topics
    t_truth_ns = np.round(rec.truth["t_s"].to_numpy() * 1e9).astype(np.int64) + rec.start_ns
    np.testing.assert_allclose(t_truth_ns[: acc.values.size], acc.t_ns, atol=2)
    np.testing.assert_array_equal(disp.t_ns, acc.t_ns[::4][: disp.values.size])
