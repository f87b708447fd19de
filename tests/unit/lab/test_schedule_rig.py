"""The schedule's ``[rig]`` table (pipeline.lab.schedule): another rig than the lab's
three-story frame, defaulting to it."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import ConfigError
from pipeline.lab.day import _rig_record
from pipeline.lab.rig import RigPerturbation, perturbed_rig
from pipeline.lab.schedule import load_schedule
from pipeline.physics.structure import NOMINAL_RIG

ROOT = Path(__file__).resolve().parents[3]
EMBEDDED = ROOT / "configs" / "lab-2026-12-12.toml"
ONE = ROOT / "configs" / "lab-1story.toml"
FIVE = ROOT / "configs" / "lab-5story.toml"


def _raw(path: Path) -> dict:
    return tomllib.loads(path.read_text(encoding="utf-8"))


def test_no_rig_table_is_the_nominal_three_story_rig() -> None:
    s = load_schedule(EMBEDDED)
    assert s.rig == NOMINAL_RIG
    assert s.damping_ratio_range == RigPerturbation().damping_ratio_range


def test_one_story_rig_is_the_papers_example() -> None:
    """2.942 t; the frame alone (the design model) at 4.1 Hz and 2.62 % damping, two
    tendons of 438 kN/m at 36 deg (the paper's SDOF numbers, pipeline/paper)."""
    s = load_schedule(ONE)
    assert s.rig.masses_kg == (2942.0,)
    frame = s.rig.frame_model().modal()
    assert frame.frequencies_hz[0] == pytest.approx(4.1, rel=1e-6)
    assert frame.damping_ratios[0] == pytest.approx(0.0262, rel=1e-3)
    kh = 2 * 438e3 * math.cos(math.radians(36.0)) ** 2
    assert s.rig.tendons.horizontal_stiffness_N_per_m == pytest.approx(kh, rel=1e-12)
    tested = s.rig.tested_model().modal().frequencies_hz[0]
    k = 2942.0 * (2 * math.pi * 4.1) ** 2
    assert tested == pytest.approx(math.sqrt((k + kh) / 2942.0) / (2 * math.pi), rel=1e-6)


def test_five_story_rig_and_its_record() -> None:
    s = load_schedule(FIVE)
    assert s.rig.n_stories == 5
    rec = _rig_record(s.rig)
    assert rec["n_stories"] == "5"
    assert json.loads(rec["floor_masses_kg"]) == [981.0] * 5
    assert rec["control_floor"] == "1"
    p = RigPerturbation(damping_ratio_range=(0.006, 0.010))
    true = perturbed_rig(7, nominal=s.rig, perturbation=p)
    z = np.asarray(true.structure.damping_ratios_tested)
    assert z.size == 5 and np.all((z >= 0.006) & (z <= 0.010))
    rel = np.asarray(true.structure.frame_story_stiffness_N_per_m) / np.asarray(
        s.rig.frame_story_stiffness_N_per_m
    )
    assert np.all(np.abs(rel - 1.0) <= 0.03)


def test_damping_range_defaults_to_the_ratios_plus_minus_25_pct() -> None:
    raw = copy.deepcopy(_raw(ONE))
    del raw["rig"]["damping_ratio_range"]
    s = load_schedule(raw)
    assert s.damping_ratio_range == pytest.approx((0.75 * 0.023035, 1.25 * 0.023035))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"story_stiffness_kN_per_m": [1000.0, 1000.0]}, "story_stiffness_kN_per_m has 2 entries"),
        ({"masses_kg": [981.0] * 9, "story_stiffness_kN_per_m": [1e3] * 9}, "1 to 8 stories"),
        ({"stories": 2}, "rig.stories is 2"),
        ({"control_floor": 2}, "control_floor must be in 1..1"),
        ({"masses_kg": [-1.0]}, "finite and > 0"),
        ({"damping_ratio_range": [0.03, 0.02]}, "damping_ratio_range"),
        ({"tendon_angle_deg": 95.0}, "tendon_angle_deg"),
        ({"colour": "red"}, "unknown key rig.colour"),
    ],
)
def test_bad_rig_tables_name_the_key(change: dict, message: str) -> None:
    raw = copy.deepcopy(_raw(ONE))
    raw["rig"].update(change)
    with pytest.raises(ConfigError, match=message):
        load_schedule(raw)


def test_design_model_key() -> None:
    """``controller.design_model``: nominal by default, identified in the embedded day's
    schedule, anything else an error naming the key."""
    import copy
    import tomllib

    from pipeline.config import ConfigError
    from pipeline.lab.schedule import load_schedule

    raw = tomllib.loads(EMBEDDED.read_text(encoding="utf-8"))
    assert load_schedule(raw).design_model == "identified"
    nominal = copy.deepcopy(raw)
    del nominal["controller"]["design_model"]
    assert load_schedule(nominal).design_model == "nominal"
    nominal["controller"]["design_model"] = "truth"
    with pytest.raises(ConfigError, match=r"controller\.design_model must be one of"):
        load_schedule(nominal)


def test_only_trials_keeps_the_named_trials_with_their_sequence() -> None:
    from pipeline.lab.schedule import only_trials

    full = load_schedule(FIVE)
    ids = only_trials(full, ["actuator-id", "white-noise-id"])
    assert [tr.stem for tr in ids.trials] == ["01-white-noise-id", "02-actuator-id"]
    assert ids.rig == full.rig and ids.seed == full.seed
    one = only_trials(full, ["el-centro-lqr"])
    assert [tr.stem for tr in one.trials] == ["04-el-centro-lqr"]
    with pytest.raises(ConfigError, match="no trial named taft-none"):
        only_trials(full, ["white-noise-id", "taft-none"])
    with pytest.raises(ConfigError, match="no trial named to keep"):
        only_trials(full, [])


def test_velocity_chain_keys_set_the_true_chain_and_its_record() -> None:
    """``[rig] velocity_chain_*``: the lab's analog chain as built (default 50 Hz, 2nd
    order, 100 Hz), on both rigs' truth; ``record_velocity_chain = false`` leaves it out
    of the velocity channels' metadata; a ``[rig]`` of ``kind`` and these keys keeps the
    nominal rig."""
    from pipeline.lab.day import day_devices
    from pipeline.physics.simulate import VelocityChain

    raw = _raw(EMBEDDED)
    default = load_schedule(raw)
    assert default.velocity_chain == VelocityChain(50.0, 2, 100.0)
    assert default.record_velocity_chain is True
    _, rig, default_sensors = day_devices(default, default.seed, default.seed)
    assert rig.velocity_chain.lowpass_hz == 50.0
    assert dict(default_sensors["floor1_vel"].extra_metadata) == {
        "chain_lowpass_hz": "50.0", "chain_lowpass_order": "2", "differentiator_hz": "100.0"
    }  # fmt: skip
    for kind in ("frame", "shear"):
        changed = copy.deepcopy(raw)
        changed["rig"] = {"kind": kind, "velocity_chain_lowpass_hz": 25.0,
                          "velocity_chain_lowpass_order": 3, "velocity_differentiator_hz": 80.0,
                          "record_velocity_chain": False}  # fmt: skip
        s = load_schedule(changed)
        assert s.rig == NOMINAL_RIG and s.rig_kind == kind
        assert s.velocity_chain == VelocityChain(25.0, 3, 80.0)
        _, rig, sensors = day_devices(s, s.seed, s.seed)
        vc = rig.velocity_chain
        assert (vc.lowpass_hz, vc.lowpass_order, vc.differentiator_hz) == (25.0, 3, 80.0)
        assert sensors["floor1_vel"].extra_metadata == ()
        assert sensors["floor1_vel"] == dataclasses.replace(
            default_sensors["floor1_vel"], extra_metadata=()
        )


def test_frame_rigs_chain_has_the_butterworth_and_differentiator_response() -> None:
    """The frame rig's chain (its own filters) at its corner: a 2nd-order Butterworth is
    1/sqrt(2) at 25 Hz, the differentiator ``s / (1 + s / (2 pi 100 Hz))``."""
    from pipeline.lab.frame_rig import VelocityChainFilters

    a, b, c, d = VelocityChainFilters(lowpass_hz=25.0).state_space()
    s = 2j * math.pi * 25.0
    h = c @ np.linalg.solve(s * np.eye(a.shape[0]) - a, b) + d
    expected = abs(s / (1 + s / (2 * math.pi * 100.0))) / math.sqrt(2.0)
    assert abs(h) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"velocity_chain_lowpass_hz": -1.0}, r"rig\.velocity_chain_lowpass_hz must be > 0"),
        ({"velocity_chain_lowpass_order": 0}, r"rig\.velocity_chain_lowpass_order must be 1\.\.8"),
        ({"velocity_chain_lowpass_order": 2.0}, r"velocity_chain_lowpass_order must be an integer"),
        ({"record_velocity_chain": "no"}, r"rig\.record_velocity_chain must be true or false"),
    ],
)
def test_bad_velocity_chain_keys_name_the_key(change: dict, message: str) -> None:
    raw = copy.deepcopy(_raw(EMBEDDED))
    raw["rig"].update(change)
    with pytest.raises(ConfigError, match=message):
        load_schedule(raw)


def test_the_paper_regime_schedule_lists_orders_1_to_5_at_eq17s_alpha() -> None:
    """configs/lab-paper-regime.toml: the frame rig, the paper's command formulation, no
    gain-margin requirement, one record at 0.861 kN with LQR and orders 1-5; an order
    beyond the series' fifth is refused naming the key."""
    path = ROOT / "configs" / "lab-paper-regime.toml"
    s = load_schedule(path)
    assert (s.rig_kind, s.command_formulation, s.min_gain_margin) == ("frame", "paper", 0.0)
    assert (s.controller_rate_hz, s.controller_delay_samples, s.pre_start_s) == (800.0, 0, 6.0)
    assert s.excitations["el_centro"].target_peak_force_kN == 0.861
    laws = [(t.law, t.order) for t in s.trials if t.kind == "earthquake"]
    assert laws == [("none", None), ("lqr", None)] + [
        ("modified_bang_bang", n) for n in range(1, 6)
    ]
    raw = _raw(path)
    raw["trials"][-1]["order"] = 6
    with pytest.raises(ConfigError, match=r"trials\[9\]\.order must be 1\.\.5, got 6"):
        load_schedule(raw)
