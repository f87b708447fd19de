"""The frame rig (``[rig] kind = "frame"``): its frame against analytic answers, its servo
against its transfer function written here from the equations, control-structure
interaction, the pink noise's spectrum, and a short day through the pipeline."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize as opt
import scipy.signal as sig

from pipeline.config import ConfigError
from pipeline.formats.truth import load_truth, read_rig_truth
from pipeline.lab.day import build_day
from pipeline.lab.frame_plant import FramePlant, advance, frame_plant, step_plant
from pipeline.lab.frame_rig import (
    FREQUENCY_TOLERANCE,
    condensed_lateral_stiffness,
    draw_frame_rig,
    nonadjacent_coupling,
    size_frame,
)
from pipeline.lab.frame_trial import pink_noise
from pipeline.lab.frame_truth import modes_as_tested
from pipeline.lab.schedule import load_schedule
from pipeline.lab.servo import ServoHydraulic

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / "configs" / "lab-frame-3story.toml"
H_M, BAY_M = 0.76, 1.5
KH = 573.3e3


def _rig(n: int = 3, seed: int = 11):
    k = (1307e3, 910e3, 1345e3, 1100e3, 1000e3)[:n]
    return draw_frame_rig(seed, weighed_masses_kg=(981.0,) * n, story_stiffness_N_per_m=k,
                          n_tendons=2, tendon_angle_deg=36.0, tendon_stiffness_N_per_m=438e3,
                          control_floor=1, story_height_m=H_M)  # fmt: skip


# ------------------------------------------------------------------------- frame


def test_single_story_portal_frame_stiffness_is_analytic() -> None:
    EI_c, h = 2.0e4, H_M
    rigid = condensed_lateral_stiffness([EI_c], [1.0], story_height_m=h, bay_width_m=BAY_M,
                                        rigid_beams=True)  # fmt: skip
    assert rigid[0, 0] == pytest.approx(2 * 12 * EI_c / h**3, rel=1e-12)  # fixed-fixed columns
    for beta in (0.1, 1.0, 10.0):  # beta = (EI_b / L) / (EI_c / h)
        K = condensed_lateral_stiffness([EI_c], [beta * EI_c * BAY_M / h], story_height_m=h,
                                        bay_width_m=BAY_M)  # fmt: skip
        expected = 24 * EI_c / h**3 * (1 + 6 * beta) / (4 + 6 * beta)
        assert K[0, 0] == pytest.approx(expected, rel=1e-12)
    stiff = condensed_lateral_stiffness([EI_c], [1e6 * EI_c], story_height_m=h, bay_width_m=BAY_M)
    assert stiff[0, 0] == pytest.approx(rigid[0, 0], rel=1e-5)


def test_frame_stiffness_is_symmetric_positive_definite_and_not_tridiagonal() -> None:
    rig = _rig()
    K = rig.K
    np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-9 * abs(K).max())
    assert np.all(np.linalg.eigvalsh(K) > 0)
    coupling = nonadjacent_coupling(K, rig.drawing_story_stiffness_N_per_m)
    assert 0.035 <= coupling <= 0.045
    assert abs(K[0, 2]) == pytest.approx(coupling * np.mean(rig.drawing_story_stiffness_N_per_m))
    assert abs(K[0, 2]) > 1e4  # N/m: floors 1 and 3 are coupled through the beams


def test_frame_is_sized_to_the_drawings_frequencies() -> None:
    m = np.full(3, 981.0)
    k = np.array([1307e3, 910e3, 1345e3])
    members = size_frame(m, k, coupling=0.04, story_height_m=H_M, bay_width_m=BAY_M)
    K = members.stiffness()
    # the drawing: a shear building of story stiffnesses k, built here independently
    Ks = np.diag(k + np.append(k[1:], 0.0)) - np.diag(k[1:], 1) - np.diag(k[1:], -1)
    f_frame = np.sqrt(np.linalg.eigvals(np.linalg.solve(np.diag(m), K)).real)
    f_shear = np.sqrt(np.linalg.eigvals(np.linalg.solve(np.diag(m), Ks)).real)
    np.testing.assert_allclose(np.sort(f_frame), np.sort(f_shear), rtol=1e-8)
    assert nonadjacent_coupling(K, k) == pytest.approx(0.04, abs=1e-6)


def test_dynamic_masses_and_damping_are_as_documented() -> None:
    rig = _rig()
    excess = np.array(rig.masses_kg) / np.array(rig.weighed_masses_kg) - 1.0
    assert np.all((excess >= 0.02) & (excess <= 0.03))
    modes = rig.frame_modes()
    # non-classical: the modes are complex
    assert np.max(np.abs(modes.shapes.imag)) > 1e-4
    assert np.all((modes.damping_ratios > 0.004) & (modes.damping_ratios < 0.02))


# ------------------------------------------------------------------------- servo


def _servo(friction_N: float = 0.0) -> ServoHydraulic:
    return ServoHydraulic(valve_natural_hz=165.0, valve_damping_ratio=0.7,
                          loop_gain_1_per_s=2 * math.pi * 44.0, feedback_gain=0.97,
                          oil_stiffness_N_per_m=8 * KH, piston_mass_kg=3.5,
                          piston_damping_N_s_per_m=2 * 0.25 * math.sqrt(9 * KH * 3.5),
                          command_delay_s=0.0, friction_N=friction_N)  # fmt: skip


def _servo_tf(sv: ServoHydraulic, f_hz: np.ndarray) -> np.ndarray:
    """x_p / x_cmd with the floor held, from the equations (polynomials)."""
    s = 2j * np.pi * np.asarray(f_hz)
    wv = 2 * np.pi * sv.valve_natural_hz
    Gv = wv**2 / (s**2 + 2 * sv.valve_damping_ratio * wv * s + wv**2)
    P = sv.oil_stiffness_N_per_m * sv.loop_gain_1_per_s * Gv / (
        s * (sv.piston_mass_kg * s**2 + sv.piston_damping_N_s_per_m * s + KH
             + sv.oil_stiffness_N_per_m))  # fmt: skip
    return P / (1 + sv.feedback_gain * P)


def _servo_plant(sv: ServoHydraulic) -> FramePlant:
    """The servo alone, the control floor held still (a rigid structure)."""
    b = sv.block(KH, locked=False)
    return FramePlant(A=b.A, b_cmd=b.b_cmd, b_ground=b.b_ground, b_friction=b.b_friction,
                      C_fb=np.zeros((0, 5)), C_acc=np.zeros((0, 5)), force_row=b.force_row,
                      n_floors=0, i_piston=3, i_piston_vel=4, friction_N=sv.friction_N,
                      friction_velocity_m_s=sv.friction_velocity_m_s,
                      state_names=())  # fmt: skip


def _run(plant: FramePlant, cmd: np.ndarray, h: float = 2.5e-4, *,
         command_linear: bool = False) -> np.ndarray:  # fmt: skip
    sp = step_plant(plant, h, 4)
    states = np.zeros((cmd.size, plant.n_states))
    advance(sp, np.zeros(plant.n_states), cmd, np.zeros(cmd.size), 0, cmd.size - 1, states,
            command_linear=command_linear)  # fmt: skip
    return states


def _amplitude(t: np.ndarray, y: np.ndarray, f: float) -> complex:
    """Complex amplitude of ``y`` at ``f`` (least squares on cos and sin)."""
    X = np.column_stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)])
    a, b = np.linalg.lstsq(X, y, rcond=None)[0]
    return complex(a, -b)


def test_servo_steady_state_is_command_over_feedback_gain() -> None:
    for friction in (0.0, 10.0):
        sv = _servo(friction)
        states = _run(_servo_plant(sv), np.full(4001, 1e-3))  # 1 mm step, 1 s
        assert states[-1, 3] == pytest.approx(1e-3 / sv.feedback_gain, rel=1e-4)


@pytest.mark.parametrize("command_linear", [False, True])
def test_servo_frequency_response_and_bandwidth_match_its_transfer_function(
    command_linear: bool,
) -> None:
    sv = _servo()
    h = 2.5e-4
    for f in (5.0, 20.0, 50.0, 90.0):
        t = h * np.arange(round(2.0 / h) + 1)
        states = _run(_servo_plant(sv), 1e-3 * np.cos(2 * np.pi * f * t), h,
                      command_linear=command_linear)  # fmt: skip
        last = t > 1.0
        sim = _amplitude(t[last], states[last, 3], f) / 1e-3
        # a command held over each step (a DAC's) comes half a step late; one linear
        # between the instants (the actuator test's, as the DAQ records it) does not
        late_s = 0.0 if command_linear else h / 2
        expected = _servo_tf(sv, np.array([f]))[0] * np.exp(-2j * np.pi * f * late_s)
        assert abs(sim) == pytest.approx(abs(expected), rel=2e-3)
        assert np.angle(sim / expected) == pytest.approx(0.0, abs=2e-3)
    np.testing.assert_allclose(sv.stroke_response(np.array([3.0, 40.0]), KH),
                               _servo_tf(sv, np.array([3.0, 40.0])), rtol=1e-10)  # fmt: skip
    f3 = opt.brentq(lambda f: abs(_servo_tf(sv, np.array([f]))[0]) * sv.feedback_gain
                    - 1 / math.sqrt(2), 1.0, 1000.0)  # fmt: skip
    assert sv.bandwidth_hz(KH) == pytest.approx(f3, rel=1e-6)


def test_control_structure_interaction_as_the_oil_column_predicts() -> None:
    """A one-story frame on the servo: the tendon force for a sine command against the
    force on a rigid structure, both from the equations solved here per frequency."""
    rig = dataclasses.replace(_rig(1), rayleigh_ratios=(0.05, 0.05), dashpot_N_s_per_m=0.0)
    sv = dataclasses.replace(rig.servo, friction_N=0.0, command_delay_s=0.0)
    rig = dataclasses.replace(rig, servo=sv)
    kh = rig.tendon_horizontal_stiffness_N_per_m
    m, k, c = rig.masses_kg[0], rig.K[0, 0], rig.C[0, 0]
    f_n = math.sqrt((k + kh) / m) / (2 * math.pi)
    plant = frame_plant(rig, locked=False, with_velocity_chain=False)
    h = 2.5e-4
    for f in (0.5 * f_n, f_n, 2.0 * f_n):
        t = h * np.arange(round(8.0 / h) + 1)
        states = _run(plant, 1e-4 * np.cos(2 * np.pi * f * t), h)
        last = t > 5.0
        force = _amplitude(t[last], (states @ plant.force_row)[last], f) / 1e-4
        s = 2j * np.pi * f
        wv = 2 * np.pi * sv.valve_natural_hz
        # unknowns x1, F_a, v_v, x_p for x_cmd = 1 (the servo's and the floor's equations)
        A = np.array([
            [m * s**2 + c * s + k + kh, 0, 0, -kh],
            [0, s, -sv.oil_stiffness_N_per_m, sv.oil_stiffness_N_per_m * s],
            [0, 0, s**2 + 2 * sv.valve_damping_ratio * wv * s + wv**2,
             wv**2 * sv.loop_gain_1_per_s * sv.feedback_gain],
            [-kh, -1, 0, sv.piston_mass_kg * s**2 + sv.piston_damping_N_s_per_m * s + kh],
        ])  # fmt: skip
        rhs = np.array([0, 0, wv**2 * sv.loop_gain_1_per_s, 0])
        x1, _, _, xp = np.linalg.solve(A, rhs)
        expected = kh * (xp - x1) * np.exp(-1j * np.pi * f * h)
        assert abs(force) == pytest.approx(abs(expected), rel=5e-3)
        rigid = kh * sv.stroke_response(np.array([f]), kh)[0]
        if f == f_n:  # at resonance the structure's motion changes the force the most
            assert abs(force / rigid - 1) > 0.5
    # locked: the structure feels the tendons in series with the oil column
    locked = modes_as_tested(dataclasses.replace(rig, rayleigh_ratios=(1e-4, 1e-4)))
    k_series = kh * sv.oil_stiffness_N_per_m / (kh + sv.oil_stiffness_N_per_m)
    f_series = math.sqrt((k + k_series) / m) / (2 * math.pi)
    assert locked.frequencies_hz[0] == pytest.approx(f_series, rel=5e-3)
    assert abs(locked.frequencies_hz[0] / f_n - 1) > 0.01  # the oil column is felt


# ------------------------------------------------------------------------- noise


def test_pink_noise_has_a_one_over_f_spectrum() -> None:
    fs, level = 1000.0, 1e-4
    x = pink_noise(2**21, fs, level, np.random.default_rng(5), f_min_hz=0.01)
    f, p = sig.welch(x, fs=fs, nperseg=2**16)
    band = (f >= 0.1) & (f <= 10.0)
    slope = np.polyfit(np.log(f[band]), np.log(p[band]), 1)[0]
    assert slope == pytest.approx(-1.0, abs=0.05)
    near_1 = (f > 0.8) & (f < 1.25)
    assert np.mean(p[near_1] * f[near_1]) == pytest.approx(level**2, rel=0.1)


# ------------------------------------------------------------------------- schedule


def test_rig_kind_in_the_schedule() -> None:
    raw = tomllib.loads(CONFIG.read_text(encoding="utf-8"))
    sched = load_schedule(raw)
    assert sched.rig_kind == "frame"
    assert sched.rig.n_stories == 3  # the rig record's nominal rig
    # the committed day runs on the frame rig; its twin on the idealised rig
    assert load_schedule(ROOT / "configs" / "lab-2026-12-12.toml").rig_kind == "frame"
    assert load_schedule(ROOT / "configs" / "lab-2026-12-12-shear.toml").rig_kind == "shear"
    with pytest.raises(ConfigError, match=r"rig\.kind must be one of shear, frame"):
        load_schedule({**raw, "rig": {"kind": "truss"}})


def _short_schedule() -> dict:
    raw = tomllib.loads(CONFIG.read_text(encoding="utf-8"))
    raw["controller"]["design_model"] = "nominal"
    raw["excitations"]["white_noise"]["duration_s"] = 30.0
    raw["excitations"]["actuator_test"]["duration_s"] = 10.0
    raw["excitations"]["el_centro"]["duration_s"] = 8.0
    raw["trials"] = [t for t in raw["trials"] if not t["name"].startswith("corralitos")]
    raw["trials"] = [t for t in raw["trials"] if t["name"] != "el-centro-mbb3"]
    for t in raw["trials"]:  # one run of each (the schedule repeats El Centro's)
        t.pop("repeat", None)
    return raw


@pytest.mark.slow
def test_a_short_frame_day_builds_and_the_pipeline_processes_it(tmp_path: Path) -> None:
    from pipeline import process_day

    day = build_day(_short_schedule(), tmp_path / "day", keep_recordings=True)
    record = read_rig_truth(tmp_path / "day" / "truth" / "rig.toml")
    assert record["rig_kind"] == "frame"
    assert {"frame", "modes", "servo", "accelerometer_noise"} <= set(record)
    truth = load_truth(tmp_path / "day")
    assert truth is not None
    np.testing.assert_allclose(truth.rig.frequencies_hz, record["modes"]["tested_frequencies_hz"])
    rec = day.recordings["04-el-centro-lqr"]
    top = np.abs(rec.truth["floor3_rel_disp_m"]).max()
    assert top < np.abs(day.recordings["03-el-centro-none"].truth["floor3_rel_disp_m"]).max()
    result = process_day(tmp_path / "day", tmp_path / "out", use_cache=False)
    assert not result.failed, result.failed
    # the locked brace the structure feels: the tendons in series with the oil column
    brace = result.summary["model"]["locked_brace_stiffness_N_per_m"]
    assert brace == pytest.approx(record["servo"]["series_stiffness_N_per_m"], rel=0.01)
    assert brace < 0.95 * result.summary["model"]["tendon_horizontal_stiffness_N_per_m"]
    ident = result.summary["validation"]["identification"]
    # the shear model's frequencies are near the frame's, not within the in-class targets
    err = np.abs(ident["frequencies_hz"]["error_pct"])
    assert np.all(err < 10.0)
    # outside the shear building's class: the general model is chosen by the data and
    # fits within the chi-square limit (no fit_quality flag for the structure); the 30 s
    # run is too short for mode 1's damping, and says so
    sel = result.summary["model"]["model_selection"]
    assert sel["chosen"] == "general" and not sel["shear_suffices"]
    assert sel["general"]["reduced_chi2"] <= 3.0
    flags = result.summary["model"]["flags"]
    assert not any(f.startswith("fit_quality /model/structure") for f in flags), flags
    assert any("mode 1 damping not resolved: record too short" in f for f in flags), flags
    # the masses from the measured control force (the dynamic ones are 2-3 % above the
    # weighed): within 1 % of truth, and the stiffnesses they scale within 2 %
    model = result.summary["model"]
    assert model["mass_scale_used"] and model["mass_scale"] > 1.01
    assert model["weighed_masses_kg"] == record["frame"]["weighed_masses_kg"]
    assert np.all(np.abs(ident["masses_kg"]["error_pct"]) <= 1.0), ident["masses_kg"]
    for key in ("story_stiffness_N_per_m", "tested_story_stiffness_N_per_m"):
        assert np.all(np.abs(ident[key]["error_pct"]) <= 2.0), (key, ident[key])
    # the servo of order 2 with the oil column's series compliance represents the
    # servo: chosen by the data, the delay within the 0.5 ms, the fit within
    # its chi-square limit (order 1: 21.8, the delay 3 ms long)
    assert result.summary["model"]["servo_order_selection"]["chosen"] == "order_2"
    assert result.summary["model"]["actuator"]["servo_order"] == 2
    assert abs(ident["actuator_delay_s"]["error_ms"]) < 0.5
    assert ident["actuator_delay_s"]["within_target"]
    assert abs(ident["actuator_delay_s"]["z"]) < 2.0
    assert not any("actuator path fit" in f for f in result.summary["model"]["flags"])


def test_five_story_frame_is_drawn_within_the_frequency_tolerance() -> None:
    # the 5-story nominal rig (configs/lab-5story.toml): no frame with 3.5-4.5 % coupling
    # has the shear drawing's frequencies exactly; sized in least squares, within 3 %
    k = np.array([1307e3, 1200e3, 1100e3, 1000e3, 910e3])
    m = np.full(5, 981.0)
    members = size_frame(m, k, coupling=0.04, story_height_m=H_M, bay_width_m=BAY_M)
    K = members.stiffness()
    assert nonadjacent_coupling(K, k) == pytest.approx(0.04, abs=1e-6)
    Ks = np.diag(k + np.append(k[1:], 0.0)) - np.diag(k[1:], 1) - np.diag(k[1:], -1)
    f_frame = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(np.diag(m), K)).real))
    f_drawing = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(np.diag(m), Ks)).real))
    rel = f_frame / f_drawing - 1.0
    assert np.max(np.abs(rel)) <= FREQUENCY_TOLERANCE
    assert 0.01 < np.max(np.abs(rel)) < 0.025  # measured: 1.9 %, mode 1 low, mode 5 high
    assert rel[0] < 0 < rel[-1]
    for seed in (1, 2, 3):
        rig = _rig(5, seed)
        c = nonadjacent_coupling(rig.K, rig.drawing_story_stiffness_N_per_m)
        assert 0.035 <= c <= 0.045
    with pytest.raises(ValueError, match=r"non-adjacent coupling of 0\.045"):
        size_frame(m, k, coupling=0.045, story_height_m=H_M, bay_width_m=BAY_M,
                   frequency_tolerance=0.01)  # fmt: skip
