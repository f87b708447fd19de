"""Loop health (pipeline.loop_health) on trials built with known answers.

A trial here is a :class:`~pipeline.data.Trial` made directly: 1 kHz from -2 s to 6 s,
the table drive on over 0-4 s; the applied force and the command are chosen per test
(a sine of known RMS and frequency, a delayed copy of a known command). The margins
are checked by what must hold of any loop: the law's gain times c divides the gain
margin by c and leaves the critical frequency alone; the loop is the identified one
(the same margins as a loop built by hand from the identified model); the velocity
chain comes from the channel metadata.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pipeline.data import (
    ActuatorModel,
    Channel,
    ChannelInfo,
    ControllerMeta,
    Event,
    IdentifiedModel,
    Kinematics,
    RigMeta,
    Trial,
    TrialMeta,
    VelocityChainEstimate,
)
from pipeline.formats.outputs import loop_health_summary
from pipeline.loop_health import (
    LIMIT_CYCLE_FRACTION,
    MARGIN_SUBSTEPS,
    dominant_frequency_hz,
    force_tracking,
    force_windows,
    loop_health,
    robustness_flags,
    saturated_fraction,
)
from pipeline.physics.control import LinearFeedback, design_lqr
from pipeline.physics.design import acceleration_Q
from pipeline.physics.loop import LoopSpec, law_margins
from pipeline.physics.models import frame_model
from pipeline.physics.simulate import ActuatorDynamics, DigitalController, VelocityChain
from pipeline.physics.structure import modal_damping_matrix, shear_stiffness_matrix

FS = 1000.0
T = np.round(np.arange(-2000, 6001) / FS, 9)
U_MAX = 700.0
K_FRAME = np.array([1307e3, 910e3, 1345e3])
K_H = 573e3


def _model() -> IdentifiedModel:
    M = np.diag([981.0] * 3)
    K_tested = shear_stiffness_matrix(K_FRAME + np.array([K_H, 0.0, 0.0]))
    return IdentifiedModel(
        masses_kg=np.full(3, 981.0),
        story_stiffness_N_per_m=K_FRAME,
        tendon_horizontal_stiffness_N_per_m=K_H,
        damping_C=modal_damping_matrix(M, K_tested, 0.02),
        frequencies_hz=np.array([2.6, 7.7, 9.9]),
        damping_ratios=np.full(3, 0.02),
        mode_shapes=np.eye(3),
        actuator=ActuatorModel(bandwidth_hz=60.0, delay_s=0.002, gain=1.0),
    )


def _lqr_gain(model: IdentifiedModel) -> np.ndarray:
    frame = frame_model(model)
    ss = frame.state_space()
    return design_lqr(ss.A, ss.B, acceleration_Q(frame), 1e-5).K


def _trial(
    force_cmd: np.ndarray | None = None,
    *,
    law: str = "lqr",
    kind: str = "earthquake",
    gain_K: np.ndarray | None = None,
    chain: dict[str, str] | None = None,
) -> Trial:
    drive = np.where((T >= 0) & (T <= 4.0), np.sin(2 * np.pi * 1.3 * T) + 1.5, 0.0)
    controller = None
    if law != "none":
        controller = ControllerMeta(
            law=law, sample_rate_hz=500.0, delay_samples=1, u_max_N=U_MAX,
            gain_K=gain_K if gain_K is not None else _lqr_gain(_model()),
        )  # fmt: skip
    vel = ChannelInfo("/daq/floor1_vel", "cm/s", FS, extra=chain or {})
    empty = np.zeros(0)
    return Trial(
        path=Path("01-test.mcap"),
        stem="01-test",
        file_sha256="",
        meta=TrialMeta("1", "d/01", 1, "test", "", kind, "test", 1.0, law),
        rig=RigMeta(3, (981.0,) * 3, 2, 36.0, K_H / (2 * np.cos(np.deg2rad(36.0)) ** 2), 1),
        controller=controller,
        status="completed",
        end_reason="",
        start_time_ns=0,
        t_s=T,
        daq={},
        channels={"/daq/floor1_vel": Channel(vel, empty, empty, np.zeros(0, bool))},
        controller_force_cmd_N=force_cmd,
        controller_switching=None,
        table_drive_m_s2=drive,
        events=(Event(0.0, "start", ""), Event(6.0, "stop", "")),
        flags=(),
    )


def _kin(force: np.ndarray) -> Kinematics:
    z = np.zeros((T.size, 3))
    return Kinematics("01-test", T, z, z, z, np.asarray(force, float), np.zeros(T.size), {})


# ------------------------------------------------------------------------ windows


def test_dominant_frequency_of_a_limit_cycle_waveform() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(1980) / FS
    x = 300 * np.sin(2 * np.pi * 18.23 * t) + 60 * np.sin(2 * np.pi * 54.69 * t + 0.3)
    x += 5.0 * rng.standard_normal(t.size) + 40.0  # noise and an offset
    assert dominant_frequency_hz(x, FS) == pytest.approx(18.23, abs=0.005)
    assert math.isnan(dominant_frequency_hz(x[:20], FS))
    assert math.isnan(dominant_frequency_hz(np.full(500, 3.0), FS))


def test_broadband_noise_has_no_dominant_frequency() -> None:
    """White noise (a quiet LQR trial's load cells) names no frequency; a line 1.5 times
    the noise RMS in it is found (seeded: 20 draws each)."""
    rng = np.random.default_rng(7)
    t = np.arange(1980) / FS
    for _ in range(20):
        noise = 4.6 * rng.standard_normal(t.size)
        assert math.isnan(dominant_frequency_hz(noise, FS))
        line = 1.5 * 4.6 * np.sqrt(2) * np.sin(2 * np.pi * 14.1 * t + rng.uniform(0, 6.3))
        assert dominant_frequency_hz(noise + line, FS) == pytest.approx(14.1, abs=0.05)


def test_saturated_fraction_counts_commands_at_u_max() -> None:
    u = U_MAX
    cmd = np.array([u, -u, 0.5 * u, u * (1 - 1e-9), np.nan, 0.0, -0.999 * u, -u])
    assert saturated_fraction(cmd, u) == pytest.approx(4 / 7)
    assert math.isnan(saturated_fraction(None, u))
    assert math.isnan(saturated_fraction(np.full(3, np.nan), u))


@pytest.mark.parametrize("fraction, flagged", [(0.20, True), (0.04, False)])
def test_quiet_windows_and_the_limit_cycle_flag(fraction: float, flagged: bool) -> None:
    amp = fraction * U_MAX * math.sqrt(2.0)  # RMS = fraction of u_max
    f0 = 18.2
    force = np.where(T < 0, amp * np.sin(2 * np.pi * f0 * T), 50.0 * np.sin(2 * np.pi * 2 * T))
    force[T > 4.0] = 0.5 * amp * np.sin(2 * np.pi * f0 * T[T > 4.0])
    cmd = np.where(T < -1.0, U_MAX, 0.0)  # the command at +u_max for the first second
    h = loop_health(_trial(cmd), _kin(force), _model())
    assert h is not None
    pre, post = h.window("pre_start"), h.window("post_excitation")
    assert pre is not None and post is not None
    # reconstruction's quiet window: t <= -0.02 s (the guard before the start event)
    assert (pre.t_start_s, pre.t_end_s) == (pytest.approx(-2.0), pytest.approx(-0.02))
    assert pre.force_rms_N == pytest.approx(fraction * U_MAX, rel=0.01)
    assert pre.dominant_hz == pytest.approx(f0, abs=0.01)
    assert pre.saturated_fraction == pytest.approx(1000 / 1981, rel=1e-9)
    # the last second before the stop event, after the drive ended at 4 s
    assert (post.t_start_s, post.t_end_s) == (pytest.approx(5.0), pytest.approx(6.0))
    assert post.force_rms_N == pytest.approx(0.5 * fraction * U_MAX, rel=0.01)
    kinds = [f.kind for f in h.flags]
    assert ("limit_cycle" in kinds) == flagged
    if flagged:
        flag = next(f for f in h.flags if f.kind == "limit_cycle")
        assert (flag.t_start_s, flag.t_end_s) == (pre.t_start_s, pre.t_end_s)
        values = dict(flag.values)
        assert values["fraction_of_u_max"] == pytest.approx(fraction, rel=0.01)
        assert values["dominant_hz"] == pytest.approx(f0, abs=0.01)
        assert "18.20 Hz" in flag.detail and f"{100 * fraction:.0f} % of u_max" in flag.detail
    assert LIMIT_CYCLE_FRACTION == 0.05


def test_post_window_needs_the_drive_to_have_ended() -> None:
    trial = _trial(np.zeros(T.size))
    late = dataclasses.replace(trial, table_drive_m_s2=np.where(T > 0, 1.0, 0.0))
    windows = force_windows(late, _kin(np.ones(T.size)))
    assert [w.label for w in windows] == ["pre_start"]


# ------------------------------------------------------------------ force tracking


def test_force_tracking_lag_and_error() -> None:
    rng = np.random.default_rng(7)
    n = T.size
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / FS)
    spec[(f < 0.5) | (f > 30.0)] = 0.0
    spec *= 300.0 / np.std(np.fft.irfft(spec, n))  # a 300 N RMS command
    cmd = np.fft.irfft(spec, n)
    delay = 0.0064  # a fractional number of samples, applied exactly in frequency
    applied = 0.9 * np.fft.irfft(spec * np.exp(-2j * np.pi * f * delay), n)
    track = force_tracking(_trial(cmd), _kin(applied))
    assert track.lag_s == pytest.approx(delay, abs=2e-4)
    after = T >= 0
    assert track.cmd_rms_N == pytest.approx(np.sqrt(np.mean(cmd[after] ** 2)))
    assert track.rms_error_N == pytest.approx(np.sqrt(np.mean((applied - cmd)[after] ** 2)))
    same = force_tracking(_trial(cmd), _kin(cmd + 5.0))
    assert same.lag_s == pytest.approx(0.0, abs=1e-9)
    assert same.rms_error_N == pytest.approx(5.0)
    assert math.isnan(force_tracking(_trial(None), _kin(cmd)).lag_s)


# ------------------------------------------------------------------------- margins


def _by_hand(model: IdentifiedModel, chain: VelocityChain) -> LoopSpec:
    return LoopSpec(
        model=frame_model(model),
        tendon_horizontal_stiffness_N_per_m=model.tendon_horizontal_stiffness_N_per_m,
        command_stiffness_N_per_m=K_H,
        actuator=ActuatorDynamics(60.0, 0.002, 1.0),
        controller=DigitalController(500.0, 1, MARGIN_SUBSTEPS),
        velocity_chain=chain,
    )


def test_margins_are_the_identified_loops() -> None:
    model = _model()
    K = _lqr_gain(model)
    h = loop_health(_trial(np.zeros(T.size), gain_K=K), _kin(np.zeros(T.size)), model)
    assert h is not None and h.margin_error == ""
    m = law_margins(_by_hand(model, VelocityChain()), LinearFeedback(K=K, u_max_N=U_MAX))
    assert h.gain_margin == pytest.approx(m.gain_margin, rel=1e-12)
    assert h.phase_margin_deg == pytest.approx(m.phase_margin_deg, rel=1e-12)
    assert h.critical_hz == pytest.approx(m.critical_hz, rel=1e-12)
    assert 3.0 < h.gain_margin < 8.0  # an LQR of the lab's kind (about 5)
    assert not any(f.kind == "low_margin" for f in h.flags)
    assert h.f_hz.size == h.loop_response.size > 1000


@pytest.mark.parametrize("c", [2.0, 5.0])
def test_gain_times_c_divides_the_gain_margin_by_c(c: float) -> None:
    model = _model()
    K = _lqr_gain(model)
    base = loop_health(_trial(gain_K=K), _kin(np.zeros(T.size)), model)
    scaled = loop_health(_trial(gain_K=c * K), _kin(np.zeros(T.size)), model)
    assert base is not None and scaled is not None
    assert scaled.gain_margin == pytest.approx(base.gain_margin / c, rel=1e-7)
    assert scaled.critical_hz == pytest.approx(base.critical_hz, rel=1e-7)
    weak = [
        m
        for m in scaled.margins
        if m.gain_margin < 1.5 or abs(m.phase_margin_deg) < 30 or m.sensitivity_peak > 2
    ]
    low = [f for f in scaled.flags if f.kind == "low_margin"]
    assert len(low) == len(weak)  # one flag a break point that fails a threshold
    if scaled.gain_margin < 1.5:
        flag = next(f for f in low if dict(f.values)["at_actuator_input"] == 0.0)
        assert dict(flag.values)["gain_margin"] == pytest.approx(scaled.gain_margin)
        assert "gain margin" in flag.detail


def test_a_gain_beyond_the_margin_is_an_unstable_loop() -> None:
    """``unstable_loop`` exactly where the gain exceeds the margin (the identified
    loop's dominant pole crosses the unit circle there), with the pole's numbers."""
    model = _model()
    K = _lqr_gain(model)
    base = loop_health(_trial(gain_K=K), _kin(np.zeros(T.size)), model)
    assert base is not None
    assert not any(f.kind == "unstable_loop" for f in base.flags)
    for c, unstable in ((0.98, False), (1.02, True)):
        h = loop_health(_trial(gain_K=c * base.gain_margin * K), _kin(np.zeros(T.size)), model)
        assert h is not None
        flags = [f for f in h.flags if f.kind == "unstable_loop"]
        assert bool(flags) == unstable
        if unstable:
            values = dict(flags[0].values)
            assert values["pole_modulus"] > 1.0 and values["growth_per_s"] > 0.0
            assert values["gain_margin"] == pytest.approx(1 / 1.02, rel=1e-6)
            assert values["frequency_hz"] == pytest.approx(h.critical_hz, rel=0.02)
            assert "unstable at rest" in flags[0].detail


def test_velocity_chain_comes_from_the_channel_metadata() -> None:
    model = _model()
    K = _lqr_gain(model)
    chain = {"chain_lowpass_hz": "30", "chain_lowpass_order": "2", "differentiator_hz": "80"}
    h = loop_health(_trial(gain_K=K, chain=chain), _kin(np.zeros(T.size)), model)
    assert h is not None
    spec = _by_hand(model, VelocityChain(30.0, 2, 80.0))
    m = law_margins(spec, LinearFeedback(K=K, u_max_N=U_MAX))
    assert h.gain_margin == pytest.approx(m.gain_margin, rel=1e-12)
    default = loop_health(_trial(gain_K=K), _kin(np.zeros(T.size)), model)
    assert default is not None and abs(default.gain_margin - h.gain_margin) > 0.05


def test_no_loop_health_without_a_loop() -> None:
    model = _model()
    kin = _kin(np.zeros(T.size))
    assert loop_health(_trial(law="none"), kin, model) is None
    assert loop_health(_trial(law="none", kind="actuator_identification"), kin, model) is None


def test_summary_block_is_json() -> None:
    h = loop_health(_trial(np.zeros(T.size)), _kin(np.zeros(T.size)), _model())
    assert h is not None
    block = loop_health_summary(h)
    text = json.dumps(block, allow_nan=False)
    assert set(json.loads(text)) == {
        "u_max_N", "quiet_windows", "saturated_fraction", "force_cmd_rms_N",
        "force_rms_error_N", "force_lag_s", "gain_margin", "phase_margin_deg",
        "crossover_hz", "critical_hz", "margin_error", "margins", "design_gain_margin",
        "design_gain_margin_difference", "flags",
    }  # fmt: skip
    assert set(block["margins"]) == {"law_output", "actuator_input"}
    for m in block["margins"].values():
        assert set(m) == {"gain_margin", "phase_margin_deg", "sensitivity_peak", "critical_hz",
                          "crossover_hz", "sensitivity_peak_hz"}  # fmt: skip
    assert set(block["quiet_windows"]) == {"pre_start", "post_excitation"}
    assert block["force_lag_s"] is None  # a zero force has no lag


def test_design_target_beside_what_the_identified_loop_gives() -> None:
    """Where the controller record states a design gain margin, summary.json and the
    pages give it, the identified loop's margin and their difference (identified minus
    target, and in % of the target); without a target the difference is null."""
    from pipeline.report.html import loop_health_context

    h = loop_health(_trial(np.zeros(T.size)), _kin(np.zeros(T.size)), _model())
    assert h is not None and math.isfinite(h.gain_margin)
    assert loop_health_summary(h)["design_gain_margin_difference"] is None
    assert loop_health_context(h)["design_margin"] == "–"
    target = dataclasses.replace(h, design_gain_margin=1.75)
    block = loop_health_summary(target)
    assert block["design_gain_margin"] == 1.75
    assert block["design_gain_margin_difference"] == pytest.approx(h.gain_margin - 1.75, abs=1e-12)
    d = h.gain_margin - 1.75
    ctx = loop_health_context(target)
    want = f"{d:+.3f}, {100 * d / 1.75:+.1f} % of the target"
    assert ctx["design_margin"] == f"1.75 ({want})"
    row = dict(ctx["rows"])["Designed for a gain margin of (controller record)"]
    assert row == f"1.75; the identified loop gives {h.gain_margin:.3f} ({want})"


# -------------------------------------------------------------------------- report


def test_pages_show_the_loop_health(tmp_path: Path) -> None:
    from pipeline.report import write_day_report
    from tests.builders.results import DEFAULT_SPECS, make_day_input, page_plots, with_flags

    amp = 0.2 * U_MAX * math.sqrt(2.0)
    force = np.where(T < 0, amp * np.sin(2 * np.pi * 18.2 * T), 0.0)
    K = _lqr_gain(_model())
    chain = {"chain_lowpass_hz": "50", "chain_lowpass_order": "2", "differentiator_hz": "100"}
    h = loop_health(_trial(np.zeros(T.size), gain_K=2 * K, chain=chain), _kin(force), _model())
    assert h is not None and {f.kind for f in h.flags} == {"limit_cycle", "low_margin"}
    keep = ("2026-12-12_02_el_none", "2026-12-12_03_el_lqr", "2026-12-12_05_el_mbb3")
    day = make_day_input([sp for sp in DEFAULT_SPECS if sp.stem in keep]).day
    stem = "2026-12-12_05_el_mbb3"
    trials = tuple(
        dataclasses.replace(with_flags(r, *h.flags), loop_health=h)
        if r.outcome.stem == stem else r
        for r in day.trials
    )  # fmt: skip
    write_day_report(tmp_path, dataclasses.replace(day, trials=trials))
    page = (tmp_path / "trials" / f"{stem}.html").read_text(encoding="utf-8")
    assert 'id="section-loop-health"' in page
    assert 'id="loop-health-verdict"' in page and "limit_cycle" in page
    loop = page_plots(page)["plot-loop"]["data"]
    marker = next(t for t in loop if t["name"].startswith("−1 / gain margin"))
    assert marker["x"] == [pytest.approx(-1.0 / h.gain_margin)]
    nyquist = next(t for t in loop if t["name"].startswith("L, 0 to Nyquist"))
    at = np.argmin(np.abs(h.f_hz - nyquist["text"][5]))  # a frequency drawn: its L
    assert_allclose(nyquist["x"][5] + 1j * nyquist["y"][5], h.loop_response[at], rtol=1e-5)
    assert f"{h.gain_margin:.3f}" in page
    assert "At the actuator input: GM / PM (deg) / Ms" in page
    index = (tmp_path / "index.html").read_text(encoding="utf-8")
    assert 'id="loop-health-summary"' in index
    assert f'<tr data-stem="{stem}">' in index
    other = (tmp_path / "trials" / "2026-12-12_03_el_lqr.html").read_text(encoding="utf-8")
    assert 'id="section-loop-health"' not in other  # no loop health computed for it


def test_post_excitation_limit_cycle_is_judged_at_the_critical_frequency() -> None:
    """After the excitation the structure still rings: a force above 5 % of u_max there
    is a limit cycle only at the loop's critical frequency (within 15 %), and the
    pre-start window's flag wins when both would be raised."""
    from pipeline.data import ForceWindow
    from pipeline.loop_health import loop_flags

    def w(label: str, rms: float, hz: float) -> ForceWindow:
        return ForceWindow(label, -2.0 if label == "pre_start" else 17.0,
                           -0.02 if label == "pre_start" else 18.0, 1000, rms, hz, 0.0)  # fmt: skip

    quiet = w("pre_start", 5.0, math.nan)
    u_max, crit = 600.0, 18.2
    ringing = loop_flags((quiet, w("post_excitation", 60.0, 2.5)), u_max, 2.0, crit)
    assert ringing == ()  # the structure's first mode decaying: no flag
    cycling = loop_flags((quiet, w("post_excitation", 60.0, 17.0)), u_max, 2.0, crit)
    assert [f.kind for f in cycling] == ["limit_cycle"]
    assert cycling[0].t_start_s == 17.0 and "after the excitation" in cycling[0].detail
    assert dict(cycling[0].values)["critical_hz"] == crit
    assert loop_flags((quiet, w("post_excitation", 20.0, 18.0)), u_max, 2.0, crit) == ()
    both = loop_flags((w("pre_start", 60.0, 18.0), w("post_excitation", 60.0, 18.0)), u_max,
                      2.0, crit)  # fmt: skip
    assert len(both) == 1 and "before the start event" in both[0].detail


def test_margins_at_both_break_points_and_their_flags() -> None:
    """GM, PM and Ms at the law output (the loop-health margins) and the actuator input
    (the loop broken at the command, the brace-cancelling command's floor feedback open);
    a threshold failed at either is a ``low_margin`` flag naming it."""
    model = _model()
    K = _lqr_gain(model)
    chain = {"chain_lowpass_hz": "50", "chain_lowpass_order": "2", "differentiator_hz": "100"}
    h = loop_health(_trial(gain_K=K, chain=chain), _kin(np.zeros(T.size)), model)
    assert h is not None
    at_u, at_x = h.margins
    assert (at_u.break_point, at_x.break_point) == ("law_output", "actuator_input")
    assert at_u.gain_margin == h.gain_margin and at_u.phase_margin_deg == h.phase_margin_deg
    spec = _by_hand(model, VelocityChain(50.0, 2, 100.0))
    law = LinearFeedback(K=K, u_max_N=U_MAX)
    m_x = law_margins(spec, law, "actuator_input")
    assert at_x.gain_margin == pytest.approx(m_x.gain_margin, rel=1e-12)
    assert at_x.sensitivity_peak == pytest.approx(m_x.sensitivity_peak, rel=1e-12)
    assert not any(f.kind == "velocity_chain_assumed" for f in h.flags)  # all recorded
    good = dataclasses.replace(at_u, gain_margin=3.0, phase_margin_deg=45.0, sensitivity_peak=1.5)
    assert robustness_flags((good,)) == ()
    weak = dataclasses.replace(at_x, gain_margin=1.8, phase_margin_deg=25.0, sensitivity_peak=3.2)
    (flag,) = robustness_flags((good, weak))
    assert flag.kind == "low_margin" and dict(flag.values)["at_actuator_input"] == 1.0
    assert "phase margin 25.0 deg, |PM| < 30" in flag.detail and "Ms 3.20 > 2" in flag.detail
    assert "gain margin" not in flag.detail


def test_an_assumed_velocity_chain_is_a_flag_on_every_sim_cell() -> None:
    """Without the chain in the record or the config, the default is flagged, parameter
    by parameter, on the model topic that marks every simulated cell."""
    from pipeline.compare.marks import flag_cells

    model = _model()
    K = _lqr_gain(model)
    partial = {"chain_lowpass_hz": "25"}
    h = loop_health(_trial(gain_K=K, chain=partial), _kin(np.zeros(T.size)), model)
    assert h is not None
    (flag,) = [f for f in h.flags if f.kind == "velocity_chain_assumed"]
    assert dict(flag.values) == {"lowpass_order": 2.0, "differentiator_hz": 100.0}
    assert {c for c in flag_cells(flag) if c[0] == "sim"} == {
        ("sim", c, None) for c in ("peak_rel_disp_cm", "peak_abs_acc_g", "peak_control_force_kN")
    }
    assert not any(c[0] == "exp" for c in flag_cells(flag))


def _chain_estimate(lowpass_hz: float, diff_hz: float) -> VelocityChainEstimate:
    return VelocityChainEstimate(
        lowpass_hz=lowpass_hz, lowpass_order=2, differentiator_hz=diff_hz, gain=1.0,
        lowpass_hz_stderr=0.5, differentiator_hz_stderr=5.0, gain_stderr=0.001,
        covariance=np.diag([0.25, 25.0, 1e-6]), reduced_chi2=1.0, band_hz=(0.5, 50.0),
        floors=(1, 2, 3), source_trials=("01-id",),
    )  # fmt: skip


def test_the_identified_chain_sets_the_margins_and_a_record_that_disagrees_is_a_flag() -> None:
    """The margins are those of the chain identified from the data (25 Hz), not the
    record's (50 Hz); the record's chain is 20-odd deg off it at the critical frequency:
    ``velocity_chain_mismatch``, on the model topic that marks every simulated cell. A
    record within the identified chain's errors raises nothing."""
    from pipeline.compare.marks import flag_cells

    model = dataclasses.replace(_model(), velocity_chain=_chain_estimate(25.0, 100.0))
    K = _lqr_gain(model)
    chain = {"chain_lowpass_hz": "50", "chain_lowpass_order": "2", "differentiator_hz": "100"}
    h = loop_health(_trial(gain_K=K, chain=chain), _kin(np.zeros(T.size)), model)
    assert h is not None
    m = law_margins(
        _by_hand(model, VelocityChain(25.0, 2, 100.0)), LinearFeedback(K=K, u_max_N=U_MAX)
    )
    assert h.gain_margin == pytest.approx(m.gain_margin, rel=1e-12)
    (flag,) = [f for f in h.flags if f.kind == "velocity_chain_mismatch"]
    values = dict(flag.values)
    f_c = h.critical_hz
    by_hand = VelocityChain(50.0, 2, 100.0).phase_deg(f_c) - VelocityChain(
        25.0, 2, 100.0
    ).phase_deg(f_c)
    assert values["phase_difference_deg"] == pytest.approx(by_hand, rel=1e-9) and by_hand > 10.0
    assert values["limit_deg"] == pytest.approx(max(3 * values["phase_stderr_deg"], 3.0))
    assert not any(f.kind == "velocity_chain_assumed" for f in h.flags)
    assert {c for c in flag_cells(flag) if c[0] == "sim"} and not any(
        c[0] == "exp" for c in flag_cells(flag)
    )
    close = dataclasses.replace(model, velocity_chain=_chain_estimate(50.4, 101.0))
    h = loop_health(_trial(gain_K=K, chain=chain), _kin(np.zeros(T.size)), close)
    assert h is not None and not any(f.kind == "velocity_chain_mismatch" for f in h.flags)
