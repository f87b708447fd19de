"""Tests of pipeline.identify: FRFs, structural fit, actuator and tendons, the day.

Synthetic data come from the project's simulator (:func:`simulate_loop` on exact
discretizations of :func:`shear_building` and :func:`tendon_plant` models) with seeded
white-noise excitation and realistic sensor noise; the answers are the models' own
parameters.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.signal as sig
from numpy.testing import assert_allclose

from pipeline.data import (
    G_M_S2,
    Channel,
    ChannelInfo,
    Kinematics,
    RigMeta,
    Trial,
    TrialMeta,
)
from pipeline.formats.outputs import model_summary
from pipeline.identify import (
    NOT_IDENTIFIED,
    ActuatorPathID,
    IdentificationRun,
    IdentifyConfig,
    identify_actuator,
    identify_actuator_path,
    identify_day,
    identify_structure,
    identify_tendon_stiffness,
    shear_building_frf,
    welch_frf,
)
from pipeline.identify.actuator import ORDER1_BOUNDS, ORDER2_PARAMS
from pipeline.physics.control import NoControl
from pipeline.physics.models import DEFAULT_ACTUATOR, frame_model
from pipeline.physics.models import tested_model as as_tested_model
from pipeline.physics.simulate import (
    ActuatorDynamics,
    DigitalController,
    direct_force_plant,
    result_from_loop,
    simulate_loop,
    tendon_plant,
)
from pipeline.physics.structure import NOMINAL_RIG, StructuralModel, shear_building
from pipeline.run.executors import make_executor
from pipeline.run.jobs import executor_start
from tests.builders.actuators import SERVO_ORDER2

FS = 1000.0
MASSES = np.array(NOMINAL_RIG.masses_kg)
#: The "true" rig of these tests: nominal stiffnesses perturbed by a few percent.
K_FRAME = np.array(NOMINAL_RIG.frame_story_stiffness_N_per_m) * np.array([1.025, 0.97, 1.015])
K_H = 0.985 * NOMINAL_RIG.tendons.horizontal_stiffness_N_per_m
K_TESTED = K_FRAME + np.array([K_H, 0.0, 0.0])
ZETA = np.array([0.008, 0.008, 0.008])
ACT_BW_HZ = 34.0
ACT = ActuatorDynamics(bandwidth_hz=ACT_BW_HZ, delay_s=0.0047, gain=1.03)
ACC_NOISE = 1e-3 * G_M_S2  # accelerometer noise, 1 mg rms
DISP_NOISE = 10e-6  # displacement transducers, 10 um rms
FORCE_NOISE = 5.0  # load cells, N rms
FAST = IdentifyConfig(n_bootstrap=10)


# ---------------------------------------------------------------------------- helpers


def _base_response(
    model: StructuralModel, duration_s: float, rms_m_s2: float, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Base acceleration, relative displacement and absolute acceleration (noise-free)
    of ``model`` under band-limited (0-30 Hz) white noise, at ``FS``."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * FS)
    sos = sig.butter(4, 30.0, fs=FS, output="sos")
    w = sig.sosfilt(sos, rng.standard_normal(n + 1))
    w *= rms_m_s2 / np.std(w)
    plant = direct_force_plant(model)
    res = simulate_loop(plant, NoControl(), w, DigitalController(rate_hz=FS, delay_samples=0))
    sim = result_from_loop(plant, res)
    return w, sim.rel_disp_m, sim.abs_acc_m_s2


def _noisy(x: np.ndarray, std: float, rng: np.random.Generator) -> np.ndarray:
    return x + std * rng.standard_normal(np.shape(x))


@cache
def _three_story(duration_s: float = 120.0, seed: int = 11) -> IdentificationRun:
    model = shear_building(MASSES, K_TESTED, damping_ratios=ZETA)
    w, x, a = _base_response(model, duration_s, 0.03 * G_M_S2 * 1.5, seed)
    rng = np.random.default_rng(seed + 1)
    return IdentificationRun(
        label="wn",
        fs_hz=FS,
        base_acc_m_s2=_noisy(w, ACC_NOISE, rng),
        abs_acc_m_s2=_noisy(a, ACC_NOISE, rng),
        rel_disp_m=_noisy(x, DISP_NOISE, rng),
    )


@cache
def _actuator_run(
    duration_s: float = 30.0, seed: int = 5, actuator: ActuatorDynamics = ACT
) -> dict[str, np.ndarray]:
    """An open-loop actuator test on the tendon rig (table still).

    The command is band-limited noise held at 500 Hz (the controller's ZOH); the plant
    runs on a 10 kHz grid so the pure delay is exact to 0.1 ms; the DAQ records every
    tenth sample through analog anti-alias filters (different ones on the command and
    the piston, to exercise the correction), modelled by their bilinear equivalents at
    10 kHz.
    """
    up = 10
    h = 1.0 / (FS * up)
    rng = np.random.default_rng(seed)
    frame = shear_building(MASSES, K_FRAME, damping_ratios=ZETA)
    plant = tendon_plant(
        frame,
        tendon_horizontal_stiffness_N_per_m=K_H,
        command_stiffness_N_per_m=NOMINAL_RIG.tendons.horizontal_stiffness_N_per_m,
        actuator=dataclasses.replace(actuator, delay_s=0.0),
    )
    # the command enters as the plant's "ground" input; no feedback in the command
    open_loop = dataclasses.replace(
        plant,
        e_ground=plant.b_cmd,
        b_cmd=np.zeros_like(plant.b_cmd),
        cmd_from_fb=np.zeros_like(plant.cmd_from_fb),
    )
    n_ctrl = int(duration_s * 500)
    c = sig.sosfilt(sig.butter(4, 50.0, fs=500.0, output="sos"), rng.standard_normal(n_ctrl))
    cmd = np.repeat(0.75e-3 * c / np.std(c), up * 2)
    d = round(actuator.delay_s / h)
    applied = np.concatenate([np.zeros(d), cmd[:-d]])
    res = simulate_loop(
        open_loop, NoControl(), applied, DigitalController(rate_hz=1.0 / h, delay_samples=0)
    )
    S = res.states
    force = S @ plant.force_from_state
    xa, x1 = S[:, plant.state_names.index("actuator_disp")], S[:, 0]
    aa_cmd = sig.butter(4, 200.0, fs=1.0 / h, output="sos")
    aa_disp = sig.butter(2, 150.0, fs=1.0 / h, output="sos")
    sl = slice(0, None, up)
    return {
        "cmd_recorded": _noisy(sig.sosfilt(aa_cmd, cmd)[sl], 1e-7, rng),
        "disp_recorded": _noisy(sig.sosfilt(aa_disp, xa)[sl], 2e-6, rng),
        "actuator_disp": _noisy(xa[sl], 2e-6, rng),
        "floor1_disp": _noisy(x1[sl], DISP_NOISE, rng),
        "force": _noisy(force[sl], FORCE_NOISE, rng),
    }


def _rel_err(a: object, b: object) -> np.ndarray:
    return np.abs(np.asarray(a, float) / np.asarray(b, float) - 1.0)


# ------------------------------------------------------------------------ FRF basics


def test_welch_frf_equals_scipy_csd_and_coherence() -> None:
    rng = np.random.default_rng(0)
    x = rng.standard_normal(20000)
    y = np.column_stack([sig.lfilter([1.0, 0.5], [1.0, -0.6], x), rng.standard_normal(20000)])
    y[:, 1] += 0.3 * x
    wf = welch_frf([x], [y], 100.0, segment_s=20.48, overlap=0.5, band_hz=(0.5, 20.0))
    H, coh = wf.estimate()
    kw = {"fs": 100.0, "nperseg": 2048, "noverlap": 1024, "window": "hann"}
    f, pxx = sig.welch(x, **kw)
    sel = (f >= 0.5) & (f <= 20.0)
    assert_allclose(wf.f_hz, f[sel])
    for j in range(2):
        _, pxy = sig.csd(x, y[:, j], **kw)
        _, cxy = sig.coherence(x, y[:, j], **kw)
        assert_allclose(H[:, j], (pxy / pxx)[sel], rtol=1e-10)
        assert_allclose(coh[:, j], cxy[sel], rtol=1e-8)


def test_welch_frf_rejects_nonfinite_and_short_input() -> None:
    x = np.ones(1000)
    x[3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        welch_frf([x], [np.ones(1000)], 100.0, segment_s=1.0)
    with pytest.raises(ValueError, match="too short"):
        welch_frf([np.ones(100)], [np.ones(100)], 100.0, segment_s=1.0)


def test_shear_building_frf_matches_state_space() -> None:
    """Modal superposition against C (sI - A)^-1 E of the state-space model."""
    model = shear_building(MASSES, K_TESTED, damping_ratios=[0.01, 0.02, 0.03])
    f = np.linspace(0.3, 25.0, 97)
    Ha, Hd = shear_building_frf(f, MASSES, K_TESTED, [0.01, 0.02, 0.03])
    ss = model.state_space()
    Ca, _, _ = model.output_map("abs_acc")
    for i, fi in enumerate(f):
        z = np.linalg.solve(2j * np.pi * fi * np.eye(6) - ss.A, ss.E)
        assert_allclose(Hd[i], z[:3], rtol=1e-9)
        # absolute acceleration = x'' + xg'': the map gives x'' + xg'' from the state
        assert_allclose(Ha[i], Ca @ z, rtol=1e-9)
    # grounded spring at floor 1 == adding it to the first story
    Ha2, _ = shear_building_frf(f, MASSES, K_FRAME, [0.01, 0.02, 0.03], added_stiffness_N_per_m=K_H)
    assert_allclose(Ha2, Ha, rtol=1e-9)


# --------------------------------------------------------------------- the structure


def test_sdof_recovered_from_white_noise() -> None:
    """The paper's SDOF example (2.942 t, 4.1 Hz, 2.62 %), 120 s of white noise."""
    m, f0, z0 = 2942.0, 4.1, 0.0262
    k0 = m * (2 * np.pi * f0) ** 2
    model = shear_building([m], [k0], damping_ratios=z0)
    w, x, a = _base_response(model, 120.0, 0.5, seed=3)
    rng = np.random.default_rng(4)
    run = IdentificationRun(
        "sdof", FS, _noisy(w, ACC_NOISE, rng), _noisy(a, ACC_NOISE, rng), _noisy(x, 2e-6, rng)
    )
    sid = identify_structure([run], [m], config=FAST)
    assert abs(sid.frequencies_hz[0] / f0 - 1) < 1e-3
    assert abs(sid.damping_ratios[0] / z0 - 1) < 0.05
    assert abs(sid.story_stiffness_N_per_m[0] / k0 - 1) < 2e-3
    assert_allclose(sid.mode_shapes, [[1.0]])
    # the standard errors are real and the error is consistent with them
    se_f = sid.stderr["frequencies_hz"][0]
    assert 0 < se_f < 0.01
    assert abs(sid.frequencies_hz[0] - f0) < 5 * se_f + 1e-4


def test_three_story_recovered_with_sensor_noise() -> None:
    run = _three_story()
    true = shear_building(MASSES, K_TESTED, damping_ratios=ZETA).modal()
    sid = identify_structure([run], MASSES, config=FAST)
    assert np.all(_rel_err(sid.frequencies_hz, true.frequencies_hz) < 0.005)
    assert np.all(_rel_err(sid.story_stiffness_N_per_m, K_TESTED) < 0.01)
    assert np.all(_rel_err(sid.damping_ratios, ZETA) < 0.25)
    # mode shapes as tested, normalised to 1 at the top floor
    assert_allclose(sid.mode_shapes, true.shapes, atol=0.02)
    assert_allclose(sid.mode_shapes[-1], 1.0)
    # the damping matrix is the classical one of the fitted ratios
    assert_allclose(sid.model().modal().damping_ratios, sid.damping_ratios, rtol=1e-6)
    # both uncertainty estimates exist and are small but not zero
    for se in (sid.stderr_jacobian, sid.stderr_bootstrap):
        rel = se["story_stiffness_N_per_m"] / sid.story_stiffness_N_per_m
        assert np.all((rel > 0) & (rel < 0.01))
        assert np.all(se["damping_ratios"] > 0)
    # measured-vs-model FRFs of the run, for the report
    frf = sid.frf["wn"]
    assert [r.input_name for r in frf] == ["base_acc", "base_acc"]
    assert frf[0].output_names == ("floor1_acc", "floor2_acc", "floor3_acc")
    assert frf[0].model is not None and frf[0].model.shape == frf[0].measured.shape


def test_leakage_correction_removes_the_damping_bias() -> None:
    """With 0.8 % damping the half-power bands (0.04-0.12 Hz) are narrower than 5 s
    Welch bins (0.2 Hz): without the window-kernel model the damping comes out
    10-25 % high, with it close to the truth."""
    run = _three_story()
    cfg = IdentifyConfig(n_bootstrap=0, welch_segment_s=5.0)
    on = identify_structure([run], MASSES, config=cfg)
    off = identify_structure(
        [run], MASSES, config=dataclasses.replace(cfg, leakage_correction=False)
    )
    bias_off = off.damping_ratios / ZETA - 1
    assert np.all(bias_off[1:] > 0.10)
    assert np.all(np.abs(on.damping_ratios / ZETA - 1) < 0.06)


def test_bootstrap_is_seeded() -> None:
    run = _three_story(60.0, seed=21)
    cfg = IdentifyConfig(n_bootstrap=5, seed=7)
    a = identify_structure([run], MASSES, config=cfg)
    b = identify_structure([run], MASSES, config=cfg)
    c = identify_structure([run], MASSES, config=dataclasses.replace(cfg, seed=8))
    assert_allclose(a.stderr_bootstrap["frequencies_hz"], b.stderr_bootstrap["frequencies_hz"])
    assert not np.allclose(
        a.stderr_bootstrap["frequencies_hz"], c.stderr_bootstrap["frequencies_hz"]
    )


def test_identify_structure_bad_input() -> None:
    run = _three_story()
    with pytest.raises(ValueError, match="masses_kg has 2"):
        identify_structure([run], MASSES[:2], config=FAST)
    with pytest.raises(ValueError, match="no identification runs"):
        identify_structure([], MASSES)
    with pytest.raises(ValueError, match="abs_acc_m_s2 and/or rel_disp_m"):
        IdentificationRun("x", FS, np.zeros(10))
    bad = np.zeros((10, 3))
    bad[2, 1] = np.inf
    with pytest.raises(ValueError, match="rel_disp_m has non-finite"):
        IdentificationRun("x", FS, np.zeros(10), rel_disp_m=bad)
    with pytest.raises(ValueError, match="welch_overlap"):
        IdentifyConfig(welch_overlap=1.0)
    with pytest.raises(ValueError, match="band_hz"):
        IdentifyConfig(band_hz=(5.0, 1.0))


# --------------------------------------------------------------- actuator, tendons


def test_actuator_path_and_tendon_stiffness_recovered() -> None:
    d = _actuator_run()
    aid = identify_actuator(
        d["cmd_recorded"],
        d["disp_recorded"],
        FS,
        force_N=d["force"],
        floor_disp_m=d["floor1_disp"],
        actuator_disp_for_force_m=d["actuator_disp"],
        cmd_lowpass=(200.0, 4),
        disp_lowpass=(150.0, 2),
        config=FAST,
    )
    act = aid.path.actuator
    assert abs(act.delay_s - ACT.delay_s) < 0.5e-3
    assert abs(act.bandwidth_hz / ACT_BW_HZ - 1) < 0.02
    assert abs(act.gain / ACT.gain - 1) < 0.005
    assert act.delay_s_stderr is not None and 0 < act.delay_s_stderr < 1e-4
    assert aid.tendons is not None
    assert abs(aid.tendons.k_h_N_per_m / K_H - 1) < 0.002
    assert 0 < aid.tendons.k_h_stderr_N_per_m < 0.002 * K_H
    # without the filter correction the delay picks up the filters' group delays
    raw = identify_actuator(d["cmd_recorded"], d["disp_recorded"], FS, config=FAST)
    assert raw.tendons is None
    assert abs(raw.path.actuator.delay_s - ACT.delay_s) > 0.5e-3


#: A servo of order 2 (valve in the displacement loop, oil column in series with the
#: tendons) like the frame rig's.
ACT2 = SERVO_ORDER2


def _path(d: dict[str, np.ndarray], compliance: float) -> ActuatorPathID:
    return identify_actuator_path(
        d["cmd_recorded"],
        d["disp_recorded"],
        FS,
        floor_disp_m=d["floor1_disp"],
        series_compliance_ratio=compliance,
        cmd_lowpass=(200.0, 4),
        disp_lowpass=(150.0, 2),
        config=FAST,
    )


def test_servo_order_2_recovered_and_chosen() -> None:
    """A run of the order-2 servo (series compliance, the structure moving): order 2 is
    chosen (order 1's reduced chi-square is far above the limit), its parameters are
    recovered within 2 stated sigma, the delay within 0.1 ms; order 1 would put the
    servo's lags into the delay."""
    path = _path(_actuator_run(actuator=ACT2), ACT2.series_compliance_ratio)
    sel = path.fit["servo_order_selection"]
    assert sel["chosen"] == "order_2" and not sel["order_1_suffices"]
    assert sel["order_1"]["reduced_chi2"] > 3.0 and sel["order_2"]["reduced_chi2"] < 3.0
    act = path.actuator
    assert act.servo_order == 2 and act.series_compliance_ratio == ACT2.series_compliance_ratio
    assert abs(act.delay_s - ACT2.delay_s) < 0.1e-3
    for name in ORDER2_PARAMS:
        value, se = getattr(act, name), getattr(act, f"{name}_stderr")
        assert abs(value - getattr(ACT2, name)) < 2.0 * se, name
    assert abs(act.gain / ACT2.gain - 1) < 0.002
    assert abs(act.bandwidth_hz / ACT2.bandwidth_hz - 1) < 0.03
    order1_delay = path.fit["servo_order_selection"]
    assert order1_delay["order_2"]["bic"] < order1_delay["order_1"]["bic"]


def test_servo_order_1_kept_where_it_suffices() -> None:
    """A first-order actuator: order 1 suffices (its reduced chi-square within the
    limit) and is chosen, with the order-1 parameters; the order-2 fit is recorded."""
    path = _path(_actuator_run(), 0.0)
    sel = path.fit["servo_order_selection"]
    assert sel["chosen"] == "order_1" and sel["order_1_suffices"]
    assert sel["order_1"]["reduced_chi2"] < 3.0
    act = path.actuator
    assert act.servo_order == 1 and act.valve_natural_hz is None
    assert abs(act.delay_s - ACT.delay_s) < 0.5e-3
    assert abs(act.bandwidth_hz / ACT_BW_HZ - 1) < 0.02
    assert path.fit["order_2"]["reduced_chi2"] > 0


def test_only_the_chosen_servo_order_is_bootstrapped(monkeypatch: pytest.MonkeyPatch) -> None:
    """The choice of the servo order needs the two fits, not their errors: the bootstrap
    runs for the chosen order alone (order 1 here), and its errors are the stated ones'
    source."""
    import pipeline.identify.actuator as actuator_module

    bootstrapped: list[tuple[tuple[str, ...], int]] = []
    bootstrap = actuator_module._bootstrap_stderr

    def counted(refits: Any, names: tuple[str, ...]) -> dict[str, float]:
        bootstrapped.append((names, len(refits)))
        return bootstrap(refits, names)

    monkeypatch.setattr(actuator_module, "_bootstrap_stderr", counted)
    path = _path(_actuator_run(), 0.0)
    assert path.fit["servo_order_selection"]["chosen"] == "order_1"
    assert bootstrapped == [(("gain", "bandwidth_hz", "delay_s"), FAST.n_bootstrap)]
    assert set(path.stderr_bootstrap) == {"gain", "bandwidth_hz", "delay_s"}
    assert path.fit["stderr_statistical"] == "bootstrap over Welch segments"


def test_actuator_fit_is_bounded() -> None:
    """A command that hardly reaches the piston (a wild start): the order-1 search is
    evaluated at bounded parameters and never overflows (it did, OverflowError in
    math.exp, on the frame rig's seed 20270105); the result lies within the bounds."""
    rng = np.random.default_rng(3)
    cmd = rng.standard_normal(20000)
    disp = 1e-9 * np.cumsum(cmd) + sig.lfilter([1.0], [1.0, -0.999], cmd) * 1e-3
    path = identify_actuator_path(cmd, disp, FS, config=IdentifyConfig(n_bootstrap=0))
    act = path.actuator
    lo, hi = ORDER1_BOUNDS
    assert lo[1] <= math.log(act.bandwidth_hz) <= hi[1] and lo[2] <= act.delay_s <= hi[2]
    assert all(np.isfinite([act.gain, act.bandwidth_hz, act.delay_s]))


def test_tendon_stiffness_exact_on_a_static_relation() -> None:
    rng = np.random.default_rng(2)
    xa = sig.sosfilt(sig.butter(2, 10.0, fs=FS, output="sos"), rng.standard_normal(5000)) * 1e-3
    x1 = 0.3 * np.roll(xa, 7)
    td = identify_tendon_stiffness(5.0e5 * (xa - x1) + 12.0, xa, x1, FS)
    assert_allclose(td.k_h_N_per_m, 5.0e5, rtol=1e-9)
    assert_allclose(td.offset_N, 12.0, rtol=1e-6)
    # a locked actuator: F = -k_h x_1
    td0 = identify_tendon_stiffness(-4.0e5 * x1, None, x1, FS)
    assert_allclose(td0.k_h_N_per_m, 4.0e5, rtol=1e-9)
    with pytest.raises(ValueError, match="equal 1-D shapes"):
        identify_tendon_stiffness(np.zeros(200), None, np.zeros(201), FS)


# -------------------------------------------------------------------------- the day


def _meta(seq: int, kind: str) -> TrialMeta:
    return TrialMeta(
        format_version="1",
        trial_id=f"2026-12-12/{seq:02d}",
        sequence=seq,
        name=kind,
        started_at="2026-12-12T10:00:00Z",
        kind=kind,
        excitation="band-limited white noise",
        excitation_scale=1.0,
        control_law="none",
    )


RIG = RigMeta(
    n_stories=3,
    floor_masses_kg=tuple(MASSES),
    n_tendons=2,
    tendon_angle_deg=36.0,
    tendon_stiffness_N_per_m=438e3,
    control_floor=1,
)


def _trial(seq: int, stem: str, kind: str, t: np.ndarray, daq: Mapping[str, np.ndarray],
           lowpass: Mapping[str, tuple[float, int]] | None = None) -> Trial:  # fmt: skip
    channels = {}
    for name, values in daq.items():
        lp = (lowpass or {}).get(name)
        info = ChannelInfo(
            topic=f"/daq/{name}", unit="cm", sample_rate_hz=FS,
            lowpass_hz=lp[0] if lp else None, lowpass_order=lp[1] if lp else None,
        )  # fmt: skip
        channels[info.topic] = Channel(info, t, values, np.isfinite(values))
    return Trial(
        path=Path(f"/nonexistent/{stem}.mcap"), stem=stem, file_sha256="0" * 64,
        meta=_meta(seq, kind), rig=RIG, controller=None, status="completed", end_reason="",
        start_time_ns=0, t_s=t, daq=dict(daq), channels=channels, controller_force_cmd_N=None,
        controller_switching=None, table_drive_m_s2=None, events=(), flags=(),
    )  # fmt: skip


def _kin(stem: str, t: np.ndarray, x: np.ndarray, a: np.ndarray, base: np.ndarray,
         force: np.ndarray, xa: np.ndarray | None) -> Kinematics:  # fmt: skip
    return Kinematics(
        stem=stem, t_s=t, rel_disp_m=x, rel_vel_m_s=np.gradient(x, t, axis=0), abs_acc_m_s2=a,
        control_force_N=force, base_acc_m_s2=base, velocity_estimates_m_s={},
        actuator_disp_m=xa,
    )  # fmt: skip


def _pad(x: np.ndarray, n_pre: int, rng: np.random.Generator, std: float) -> np.ndarray:
    """Prepend quiet pre-start samples (noise only)."""
    shape = (n_pre, *np.shape(x)[1:])
    return np.concatenate([std * rng.standard_normal(shape), x])


@cache
def _day() -> tuple[tuple[Trial, ...], dict[str, Kinematics]]:
    rng = np.random.default_rng(99)
    n_pre = 500
    run = _three_story()
    n = run.base_acc_m_s2.size
    t = (np.arange(n + n_pre) - n_pre) / FS
    x = _pad(np.asarray(run.rel_disp_m), n_pre, rng, DISP_NOISE)
    a = _pad(np.asarray(run.abs_acc_m_s2), n_pre, rng, ACC_NOISE)
    base = _pad(run.base_acc_m_s2, n_pre, rng, ACC_NOISE)
    force = _noisy(-K_H * x[:, 0], FORCE_NOISE, rng)  # locked tendons
    xa0 = _noisy(np.zeros(t.size), 2e-6, rng)
    wn = _trial(1, "01-white-noise-id", "identification", t, {"actuator_disp": xa0})
    kin = {wn.stem: _kin(wn.stem, t, x, a, base, force, xa0)}

    d = _actuator_run()
    na = d["force"].size
    ta = (np.arange(na + n_pre) - n_pre) / FS
    pads = {k: _pad(v, n_pre, rng, 1e-7) for k, v in d.items()}
    act = _trial(
        2, "02-actuator-id", "actuator_identification", ta,
        {"actuator_cmd": pads["cmd_recorded"], "actuator_disp": pads["disp_recorded"]},
        lowpass={"actuator_cmd": (200.0, 4), "actuator_disp": (150.0, 2)},
    )  # fmt: skip
    x_act = np.zeros((ta.size, 3))
    x_act[:, 0] = pads["floor1_disp"]
    kin[act.stem] = _kin(act.stem, ta, x_act, np.zeros((ta.size, 3)), np.zeros(ta.size),
                         pads["force"], pads["actuator_disp"])  # fmt: skip
    eq = _trial(3, "03-el-centro", "earthquake", t[:100], {})
    return (wn, act, eq), kin


def test_identify_day_recovers_the_rig() -> None:
    trials, kin = _day()
    model, frfs = identify_day(trials, kin, FAST)
    true_tested = shear_building(MASSES, K_TESTED, damping_ratios=ZETA).modal()
    assert np.all(_rel_err(model.story_stiffness_N_per_m, K_FRAME) < 0.01)
    assert abs(model.tendon_horizontal_stiffness_N_per_m / K_H - 1) < 0.01
    assert np.all(_rel_err(model.frequencies_hz, true_tested.frequencies_hz) < 0.005)
    assert np.all(_rel_err(model.damping_ratios, ZETA) < 0.25)
    assert abs(model.actuator.delay_s - ACT.delay_s) < 1e-3
    assert abs(model.actuator.bandwidth_hz / ACT_BW_HZ - 1) < 0.03
    assert model.source_trials == ("01-white-noise-id", "02-actuator-id")
    assert set(frfs) == {"01-white-noise-id", "02-actuator-id"}
    assert frfs["02-actuator-id"][0].input_name == "actuator_cmd"
    assert [s.name for s in model.steps] == [
        "identify_structure", "identify_tendons", "identify_actuator", "identify_locked_brace",
        "identify_mass_scale", "identify_velocity_chain",
    ]  # fmt: skip
    # this actuator run records no floor accelerations: no mass scale, the weighed masses
    scale_step = model.steps[-2].params
    assert scale_step["status"] == NOT_IDENTIFIED and "coherence" in scale_step["reason"]
    assert model.mass_scale is None and not model.mass_scale_used
    assert_allclose(model.masses_kg, MASSES)
    assert_allclose(np.asarray(model.weighed_masses_kg), MASSES)
    # a shear rig's locked piston does not move: the brace is k_h, no series compliance
    brace = next(s for s in model.steps if s.name == "identify_locked_brace").params
    assert not brace["series_compliance"] and abs(brace["rel_diff_pct"]) < 0.1
    assert model.locked_brace_stiffness_N_per_m is None
    assert model.locked_brace_N_per_m == model.tendon_horizontal_stiffness_N_per_m
    # the frame stiffness error combines the tested stiffness and k_h errors
    se = model.stderr
    assert se["story_stiffness_N_per_m"][0] >= se["tested_story_stiffness_N_per_m"][0]
    # StructuralModel helpers: tested = frame + k_h at the control floor, and its modes
    # are the identified ones
    fm, tm = frame_model(model), as_tested_model(model)
    assert_allclose(tm.K - fm.K, np.diag([model.tendon_horizontal_stiffness_N_per_m, 0, 0]))
    assert_allclose(tm.modal().frequencies_hz, model.frequencies_hz, rtol=1e-9)
    assert_allclose(tm.modal().damping_ratios, model.damping_ratios, rtol=1e-6)
    assert_allclose(tm.C, model.damping_C)


def test_identify_day_on_two_workers_is_the_serial_identification() -> None:
    """The actuator path's fit (with its bootstrap) on a worker while the structure is
    fitted here, the refits on the workers: the model and its FRFs are the serial run's,
    to the bit (NaN where NaN)."""
    trials, kin = _day()
    serial = identify_day(trials, kin, FAST)
    with make_executor(2) as ex:
        pooled = identify_day(trials, kin, FAST, executor_start(ex))
    np.testing.assert_equal(_plain(pooled), _plain(serial))
    assert pooled[0].actuator.bandwidth_hz == serial[0].actuator.bandwidth_hz


def _plain(x: object) -> object:
    """``x`` with its dataclasses as dicts (recursively), for ``assert_equal``."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, Mapping):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def test_model_summary_is_the_outputs_block() -> None:
    trials, kin = _day()
    model, _ = identify_day(trials, kin, IdentifyConfig(n_bootstrap=0))
    s = model_summary(model)
    for key in ("frequencies_hz", "damping_ratios", "story_stiffness_N_per_m",
                "tendon_horizontal_stiffness_N_per_m", "masses_kg", "actuator"):  # fmt: skip
        assert key in s
    assert set(s["actuator"]) >= {"bandwidth_hz", "delay_s", "gain"}
    assert s["story_stiffness_N_per_m"] == pytest.approx(list(model.story_stiffness_N_per_m))
    assert s["actuator"]["delay_s"] == pytest.approx(model.actuator.delay_s)
    # the synthetic actuator run records no floor accelerations: no mass scale
    assert s["not_identified"] == ["identify_mass_scale"]
    assert s["weighed_masses_kg"] == pytest.approx(list(MASSES))
    assert s["mass_scale"] is None and s["mass_scale_used"] is False
    json.dumps(s, allow_nan=False)


def test_identify_day_without_actuator_run_falls_back() -> None:
    trials, kin = _day()
    no_act = (trials[0], trials[2])
    model, frfs = identify_day(no_act, kin, FAST)
    assert model.actuator == DEFAULT_ACTUATOR
    steps = {s.name: s.params for s in model.steps}
    assert steps["identify_actuator"]["status"] == "nominal, not identified"
    # k_h then comes from the locked tendons' load cells of the identification run
    assert "locked identification run" in steps["identify_tendons"]["source"]
    assert abs(model.tendon_horizontal_stiffness_N_per_m / K_H - 1) < 0.01
    assert "02-actuator-id" not in frfs
    assert model_summary(model)["not_identified"] == ["identify_actuator", "identify_mass_scale"]
    assert steps["identify_mass_scale"]["reason"] == "no actuator_identification run"
    # or from the nominal rig record
    nominal, _ = identify_day(
        no_act, kin, IdentifyConfig(n_bootstrap=0, kh_from_locked_tendons=False)
    )
    assert nominal.tendon_horizontal_stiffness_N_per_m == pytest.approx(
        RIG.tendon_horizontal_stiffness_N_per_m
    )
    steps = {s.name: s.params for s in nominal.steps}
    assert steps["identify_tendons"]["status"] == "nominal, not identified"
    assert model_summary(nominal)["not_identified"] == [
        "identify_tendons",
        "identify_actuator",
        "identify_mass_scale",
    ]


def test_identify_day_errors_name_the_files() -> None:
    trials, kin = _day()
    with pytest.raises(
        ValueError, match=r"no identification run.*03-el-centro\.mcap \(earthquake\)"
    ):
        identify_day((trials[2],), kin)
    with pytest.raises(ValueError, match=r"no reconstructed kinematics for 01-white-noise-id"):
        identify_day(trials, {k: v for k, v in kin.items() if k != "01-white-noise-id"})


def test_identify_day_uses_the_gap_free_part() -> None:
    """Lost samples (NaN) in the identification run: the longest gap-free stretch
    after the start event is used, and the result still meets the targets."""
    trials, kin = _day()
    k0 = kin["01-white-noise-id"]
    x = k0.rel_disp_m.copy()
    x[3000:3100, 1] = np.nan
    kin2 = dict(kin)
    kin2[k0.stem] = dataclasses.replace(k0, rel_disp_m=x)
    model, _ = identify_day(trials, kin2, IdentifyConfig(n_bootstrap=0))
    assert np.all(_rel_err(model.story_stiffness_N_per_m, K_FRAME) < 0.01)


# ------------------------------------------------------ the virtual lab's day (slow)

_DAY = Path(__file__).resolve().parents[3] / "raw" / "2026-12-12"

if (_DAY / "truth").is_dir():  # defined only where the committed day exists

    @pytest.mark.slow
    def test_identify_the_virtual_lab_day_against_truth() -> None:
        from pipeline.ingest import read_day
        from pipeline.reconstruct import reconstruct
        from pipeline.validate import TARGETS, load_truth, validate_model

        items = read_day(_DAY)
        trials = [t for t in items if isinstance(t, Trial)]
        used = [t for t in trials if t.meta.kind in ("identification", "actuator_identification")]
        kin = {t.stem: reconstruct(t) for t in used}
        model, _ = identify_day(trials, kin)
        truth = load_truth(_DAY)
        assert truth is not None
        v = validate_model(model, truth.rig)
        assert max(map(abs, v["frequencies_hz"]["error_pct"])) <= TARGETS["frequencies_pct"]
        assert max(map(abs, v["damping_ratios"]["error_pct"])) <= TARGETS["damping_ratios_pct"]
        assert (
            max(map(abs, v["story_stiffness_N_per_m"]["error_pct"]))
            <= TARGETS["story_stiffness_pct"]
        )
        kh_err = v["tendon_horizontal_stiffness_N_per_m"]["error_pct"]
        assert abs(kh_err) <= TARGETS["tendon_horizontal_stiffness_pct"]
        assert abs(v["actuator_delay_s"]["error_ms"]) <= TARGETS["actuator_delay_ms"]
        assert math.isfinite(v["actuator_bandwidth_hz"]["error_pct"])


def test_the_package_keeps_its_public_names() -> None:
    import pipeline.identify as identify

    expected = {
        "DEFAULT_ACTUATOR", "KIND_ACTUATOR", "KIND_STRUCTURE", "NOT_IDENTIFIED", "ActuatorID",
        "ActuatorPathID", "IdentificationRun", "IdentifyConfig", "StructureID", "TendonID",
        "WelchFRF", "actuator_frf", "frame_model", "identify_actuator", "identify_actuator_path",
        "identify_day", "identify_structure", "identify_tendon_stiffness",
        "identify_velocity_chain", "model_summary",
        "shear_building_frf", "tested_model", "welch_frf",
    }  # fmt: skip
    assert set(identify.__all__) == expected
    assert all(getattr(identify, name) is not None for name in expected)
