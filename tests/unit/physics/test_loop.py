"""The small-signal loop model against python-control and against the simulator."""

from __future__ import annotations

import dataclasses
import math

import control as ct
import numpy as np
import pytest
import scipy.optimize as opt
from numpy.testing import assert_allclose

from pipeline.physics.control import (
    PAPER_FORMULATION,
    BangBang,
    LinearFeedback,
    ModifiedBangBang,
    NoControl,
)
from pipeline.physics.loop import (
    ACTUATOR_INPUT,
    MARGIN_RTOL,
    LoopSpec,
    below_margin,
    break_row,
    brentq_all,
    discrete_loop,
    dominant_pole,
    frequency_grid,
    law_margins,
    loop_margins,
    small_signal_gain,
    sweep_response,
)
from pipeline.physics.simulate import (
    ActuatorDynamics,
    DigitalController,
    VelocityChain,
    simulate_loop,
    tendon_plant,
    with_analog_velocity,
)
from pipeline.physics.structure import shear_building
from tests.builders.loops import nominal_tendon_loop, switching_row


def test_margin_checks_allow_the_rounding_of_the_linear_algebra() -> None:
    """A design for 1.5 that comes out one ulp low meets 1.5; a margin short by more than
    the stated tolerance does not; NaN (not computed) and no requirement never flag."""
    assert MARGIN_RTOL == 1e-6
    assert not below_margin(1.4999999999999998, 1.5)
    assert not below_margin(1.5 * (1 - 0.5e-6), 1.5)
    assert below_margin(1.5 * (1 - 2e-6), 1.5)
    assert below_margin(0.9, 1.5)
    assert not below_margin(float("nan"), 1.5)
    assert not below_margin(0.1, 0.0)


@pytest.mark.parametrize(
    ("order", "s_minus_one"), [(1, 0.5), (2, 0.375), (3, 0.3125), (4, 0.2734375), (5, 0.24609375)]
)
def test_small_signal_gain_of_the_modified_law(order: int, s_minus_one: float) -> None:
    b = np.array([1.0, -2.0, 3.0, 0.5, 0.1, -0.2])
    law = ModifiedBangBang(b=b, u_max_N=700.0, alpha=0.02, order=order)
    g = small_signal_gain(law)
    assert g is not None
    assert_allclose(g, 700.0 / (0.02 * s_minus_one) * b, rtol=1e-12)
    # the slope of the law's force at z = 0, by a central difference along b
    eps = 1e-9 * 0.02
    z = eps * b / (b @ b)
    slope = (law.force(-z[None])[0] - law.force(z[None])[0]) / (2 * eps)
    assert slope == pytest.approx(700.0 / (0.02 * s_minus_one), rel=1e-6)


def test_small_signal_gain_of_the_other_laws() -> None:
    K = np.arange(6.0)
    assert_allclose(small_signal_gain(LinearFeedback(K=K, u_max_N=10.0)), K)
    assert small_signal_gain(BangBang(b=K + 1, u_max_N=1.0)) is None
    assert small_signal_gain(NoControl()).size == 0
    spec = _nominal_spec(VelocityChain())
    assert law_margins(spec, NoControl()).gain_margin == math.inf
    bb = law_margins(spec, BangBang(b=_switching_row(), u_max_N=500.0))
    assert bb.gain_margin == 0.0 and 10.0 < bb.critical_hz < 30.0


def _sdof_spec(delay_samples: int, actuator_delay_s: float) -> LoopSpec:
    model = shear_building([1000.0], [1000.0 * (2 * math.pi * 3.0) ** 2], damping_ratios=0.02)
    return LoopSpec(
        model=model,
        tendon_horizontal_stiffness_N_per_m=0.0,
        command_stiffness_N_per_m=1.0,
        actuator=ActuatorDynamics(bandwidth_hz=40.0, delay_s=actuator_delay_s, gain=1.1),
        controller=DigitalController(rate_hz=200.0, delay_samples=delay_samples),
    )


def _control_loop(spec: LoopSpec, gain: np.ndarray) -> ct.TransferFunction:
    """The same loop built independently with python-control: the frame and the
    actuator lag as a continuous system, ZOH-discretised, the delays as z^-k."""
    ss = spec.model.state_space()
    wa = 2 * math.pi * spec.actuator.bandwidth_hz
    frame = ct.ss(ss.A, ss.B[:, None], np.asarray(gain)[None, :], 0.0)
    act = ct.tf([spec.actuator.gain * wa], [1.0, wa])
    T = 1.0 / spec.controller.rate_hz
    plant = ct.c2d(ct.ss2tf(frame * act), T, "zoh")
    k = spec.controller.delay_samples + round(spec.actuator.delay_s / T)
    delay = ct.tf([1.0], [1.0] + [0.0] * k, T)
    return ct.minreal(plant * delay, verbose=False)


@pytest.mark.parametrize(("delay_samples", "actuator_delay_s"), [(0, 0.0), (1, 0.005), (2, 0.01)])
def test_margins_agree_with_python_control(delay_samples: int, actuator_delay_s: float) -> None:
    spec = _sdof_spec(delay_samples, actuator_delay_s)
    gain = np.array([2.0e5, 3.0e3])  # displacement and velocity feedback
    ours = loop_margins(spec, gain)
    L = _control_loop(spec, gain)
    gm, pm, _, wpc, wgc, _ = ct.stability_margins(L, method="poly")
    assert ours.gain_margin == pytest.approx(gm, rel=1e-5)
    assert ours.phase_margin_deg == pytest.approx(pm, abs=1e-3)
    assert ours.critical_hz == pytest.approx(wpc / (2 * math.pi), rel=1e-5)
    assert ours.crossover_hz == pytest.approx(wgc / (2 * math.pi), rel=1e-5)
    w = 2 * math.pi * ours.f_hz[::50]
    assert_allclose(ours.loop_response[::50], L(np.exp(1j * w * L.dt)), rtol=1e-6, atol=1e-9)


def test_gain_margin_is_where_the_closed_loop_reaches_the_unit_circle() -> None:
    """A fractional delay (the actuator's 2.25 ms in a 2 ms sample): scaling the gain
    by the margin puts a closed-loop pole on the unit circle at the critical frequency."""
    spec = _nominal_spec(VelocityChain())
    g = _switching_row() * 5e4
    m = loop_margins(spec, g)
    dl = discrete_loop(spec)
    poles = dl.closed_loop_poles(m.gain_margin * g)
    i = int(np.argmax(np.abs(poles)))
    assert abs(poles[i]) == pytest.approx(1.0, abs=1e-6)
    f_pole = abs(np.angle(poles[i])) / (2 * math.pi * dl.dt_s)
    assert f_pole == pytest.approx(m.critical_hz, rel=1e-6)
    assert np.max(np.abs(dl.closed_loop_poles(0.9 * m.gain_margin * g))) < 1.0


def test_dominant_pole_crosses_the_unit_circle_at_the_gain_margin() -> None:
    """A modified law's dominant pole: inside the unit circle below its gain margin,
    outside above, at the critical frequency there; its growth rate is ln|z| / T, and
    its sign agrees with the simulator's free response (decays at 0.8 GM, grows at
    1.25 GM)."""
    spec = _nominal_spec(VelocityChain())
    b = _switching_row()
    law = ModifiedBangBang(b=b, u_max_N=700.0, alpha=0.02, order=5)
    m = law_margins(spec, law)
    assert math.isfinite(m.gain_margin)
    at_margin = dominant_pole(spec, dataclasses.replace(law, u_max_N=700.0 * m.gain_margin))
    assert at_margin is not None
    assert at_margin.modulus == pytest.approx(1.0, abs=1e-6)
    assert at_margin.frequency_hz == pytest.approx(m.critical_hz, rel=1e-6)
    below = dominant_pole(spec, dataclasses.replace(law, u_max_N=700.0 * 0.98 * m.gain_margin))
    above = dominant_pole(spec, dataclasses.replace(law, u_max_N=700.0 * 1.02 * m.gain_margin))
    assert below is not None and above is not None
    assert below.modulus < 1.0 < above.modulus
    assert above.growth_per_s == pytest.approx(math.log(above.modulus) * 500.0, rel=1e-12)
    g = small_signal_gain(law)
    assert g is not None
    for c, grows in ((0.8, False), (1.25, True)):
        force, h = _free_response(spec, c * m.gain_margin * g, 8.0)
        early, _ = _band_rms(force, h, m.critical_hz, 1.0, 3.0)
        late, _ = _band_rms(force, h, m.critical_hz, 5.0, 7.0)
        assert (late > early) == grows
    # no small-signal gain (plain bang-bang), no loop (no control): no pole
    assert dominant_pole(spec, BangBang(b=b, u_max_N=700.0)) is None
    assert dominant_pole(spec, NoControl()) is None


def _switching_row() -> np.ndarray:
    return switching_row()


def _nominal_spec(chain: VelocityChain | None, substeps: int = 8) -> LoopSpec:
    return nominal_tendon_loop(chain, substeps)


def _free_response(spec: LoopSpec, K: np.ndarray, seconds: float) -> tuple[np.ndarray, float]:
    """Force of the tendon loop under ``u = -K y`` from an initial displacement of
    floor 3, on the simulation grid, and its step."""
    plant = tendon_plant(
        spec.model,
        tendon_horizontal_stiffness_N_per_m=spec.tendon_horizontal_stiffness_N_per_m,
        command_stiffness_N_per_m=spec.command_stiffness_N_per_m,
        actuator=spec.actuator,
    )
    vc = spec.velocity_chain
    assert vc is not None
    plant = with_analog_velocity(plant, lowpass_hz=vc.lowpass_hz, lowpass_order=vc.lowpass_order,
                                 differentiator_hz=vc.differentiator_hz)  # fmt: skip
    h = spec.controller.sim_dt_s
    s0 = np.zeros(plant.n_states)
    s0[2] = 1e-3
    w = np.zeros(round(seconds / h) + 1)
    res = simulate_loop(plant, LinearFeedback(K=K), w, spec.controller,
                        actuator_delay_s=spec.actuator.delay_s, s0=s0)  # fmt: skip
    return res.force_N, h


def _band_rms(x: np.ndarray, h: float, f0: float, t0: float, t1: float) -> tuple[float, float]:
    """RMS of ``x`` within +-30 % of ``f0`` over [t0, t1) and the peak frequency there."""
    seg = x[round(t0 / h) : round(t1 / h)]
    seg = seg - seg.mean()
    spec = np.fft.rfft(seg * np.hanning(seg.size))
    f = np.fft.rfftfreq(seg.size, h)
    band = (f > 0.7 * f0) & (f < 1.3 * f0)
    power = np.abs(spec[band]) ** 2
    return float(np.sqrt(power.sum())), float(f[band][np.argmax(power)])


def test_the_simulator_oscillates_at_the_predicted_margin_and_frequency() -> None:
    spec = _nominal_spec(VelocityChain())
    g = _switching_row() * 5e4
    m = loop_margins(spec, g)
    assert 10.0 < m.critical_hz < 30.0
    force, h = _free_response(spec, m.gain_margin * g, 12.0)
    early, _ = _band_rms(force, h, m.critical_hz, 2.0, 6.0)
    late, f_peak = _band_rms(force, h, m.critical_hz, 8.0, 12.0)
    assert 0.8 < late / early < 1.25  # neither grows nor decays much
    assert f_peak == pytest.approx(m.critical_hz, rel=0.05)
    force, h = _free_response(spec, 0.8 * m.gain_margin * g, 12.0)
    early, _ = _band_rms(force, h, m.critical_hz, 2.0, 6.0)
    late, _ = _band_rms(force, h, m.critical_hz, 8.0, 12.0)
    assert late / early < 0.2  # decays


def test_the_sweep_agrees_with_one_dense_solve_a_frequency() -> None:
    """The compiled sweep against LAPACK's LU a point, on a random loop and on the badly
    scaled tendon loop (its states span ten decades)."""
    rng = np.random.default_rng(3)
    A = 0.3 * rng.standard_normal((9, 9))
    B, row = rng.standard_normal(9), rng.standard_normal(9)
    z = np.exp(1j * np.linspace(0.01, math.pi, 50))
    dense = np.array([row @ np.linalg.solve(zz * np.eye(9) - A, B) for zz in z])
    assert_allclose(sweep_response(A, B, row, z), dense, rtol=1e-12)
    spec = _nominal_spec(VelocityChain())
    dl = discrete_loop(spec)
    f = frequency_grid(spec.controller.rate_hz)[::7]
    g = _switching_row() * 5e4
    assert_allclose(dl.response(f, g), dl.response_at_points(f, g), rtol=1e-10)


def test_rows_on_one_loop_share_its_solutions_bit_for_bit() -> None:
    """A second row on a loop already swept (its solutions reused) gives, bit for bit,
    what a fresh sweep of that row gives (the loop in Fortran order: another key, solved
    anew), and the rows' responses add up as the rows do."""
    rng = np.random.default_rng(5)
    A = 0.3 * rng.standard_normal((11, 11))
    B, row1, row2 = rng.standard_normal(11), rng.standard_normal(11), rng.standard_normal(11)
    z = np.exp(1j * np.linspace(0.01, math.pi, 300))
    first = sweep_response(A, B, row1, z)
    shared = sweep_response(A, B, row2, z)
    fresh = sweep_response(np.asfortranarray(A), B, row2, z)
    assert np.array_equal(shared, fresh)
    assert_allclose(sweep_response(A, B, row1 + row2, z), first + shared, rtol=1e-12)


def test_brentq_all_is_brentq_bit_for_bit() -> None:
    """Every root of the vectorised Brent equals scipy's brentq on its bracket exactly."""
    rng = np.random.default_rng(7)
    n_roots = 0
    for _ in range(40):
        c = rng.uniform(-3.0, 3.0, 4)

        def fun(x: np.ndarray, c: np.ndarray = c) -> np.ndarray:
            return np.sin(c[0] * x) + c[1] * x**3 - c[2] + 0.1 * np.exp(c[3] * x)

        x = np.linspace(-5.0, 5.0, 300)
        v = fun(x)
        i = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
        roots = brentq_all(fun, x[i], x[i + 1], xtol=1e-10)
        scalar = [opt.brentq(lambda t: float(fun(np.array([t]))[0]), x[k], x[k + 1], xtol=1e-10)
                  for k in i]  # fmt: skip
        assert roots.tolist() == scalar
        n_roots += i.size
    assert n_roots > 40
    with pytest.raises(ValueError, match="different signs"):
        brentq_all(lambda t: t**2 + 1.0, np.array([-1.0]), np.array([1.0]), xtol=1e-10)


@pytest.mark.parametrize(("delay_samples", "actuator_delay_s"), [(0, 0.0), (1, 0.005)])
def test_sensitivity_peak_agrees_with_python_control(
    delay_samples: int, actuator_delay_s: float
) -> None:
    """Ms = 1 / min |1 + L|: python-control's stability margin of the same loop."""
    spec = _sdof_spec(delay_samples, actuator_delay_s)
    gain = np.array([2.0e5, 3.0e3])
    ours = loop_margins(spec, gain)
    _, _, sm, _, _, wms = ct.stability_margins(_control_loop(spec, gain), method="poly")
    assert 1.0 / ours.sensitivity_peak == pytest.approx(sm, rel=1e-6)
    assert ours.sensitivity_peak_hz == pytest.approx(wms / (2 * math.pi), rel=1e-4)


def test_the_actuator_input_margin_is_where_that_loop_reaches_the_unit_circle() -> None:
    """Broken at the actuator's command, with the command's floor feedback (brace-
    cancelling): the actuator-input loop scaled by its gain margin has a pole on the unit
    circle; under the paper's formulation (no feedback in the command) both break points
    give the same loop."""
    law = LinearFeedback(K=_switching_row() * 5e4)
    spec = _nominal_spec(VelocityChain())
    at_u = law_margins(spec, law)
    at_x = law_margins(spec, law, ACTUATOR_INPUT)
    assert at_x.gain_margin != pytest.approx(at_u.gain_margin, rel=1e-3)
    dl = discrete_loop(spec, ACTUATOR_INPUT)
    row = break_row(spec, law.K, ACTUATOR_INPUT)
    poles = dl.closed_loop_poles(at_x.gain_margin * row)
    assert np.max(np.abs(poles)) == pytest.approx(1.0, abs=1e-6)
    # the unscaled actuator-input loop closes to the same poles as the law-output loop
    assert_allclose(
        np.sort_complex(dl.closed_loop_poles(row)),
        np.sort_complex(discrete_loop(spec).closed_loop_poles(law.K)),
        rtol=1e-8, atol=1e-10,
    )  # fmt: skip
    paper = dataclasses.replace(spec, command_formulation=PAPER_FORMULATION)
    p_u, p_x = law_margins(paper, law), law_margins(paper, law, ACTUATOR_INPUT)
    assert p_x.gain_margin == pytest.approx(p_u.gain_margin, rel=1e-9)
    assert p_x.phase_margin_deg == pytest.approx(p_u.phase_margin_deg, abs=1e-6)
    assert p_x.sensitivity_peak == pytest.approx(p_u.sensitivity_peak, rel=1e-6)


def test_a_zero_law_output_leaves_the_brace_only_under_the_papers_formulation() -> None:
    """The loop closed with a zero law gain: the paper's command (x_cmd = u / k_h) holds
    the piston, so the structure is the braced one (the frame with k_h on floor 1);
    the brace-cancelling command (x_cmd = x_1 + u / k_h) leaves the bare frame."""
    spec = _nominal_spec(None)
    kh = spec.tendon_horizontal_stiffness_N_per_m
    braced = spec.model.with_stiffness_added(kh).modal().frequencies_hz[0]
    bare = spec.model.modal().frequencies_hz[0]
    assert braced / bare > 1.05

    def first_mode_hz(formulation: str) -> float:
        dl = discrete_loop(dataclasses.replace(spec, command_formulation=formulation))
        poles = dl.closed_loop_poles(np.zeros(dl.C.shape[0]))
        f = np.abs(np.angle(poles)) / (2 * math.pi * dl.dt_s)
        slow = poles[(np.abs(poles) > 0.9) & (f > 0.5)]
        return float(np.min(np.abs(np.angle(slow))) / (2 * math.pi * dl.dt_s))

    assert first_mode_hz(PAPER_FORMULATION) == pytest.approx(braced, rel=0.01)
    assert first_mode_hz("brace_cancelling") == pytest.approx(bare, rel=0.01)


def test_margins_are_computed_once_per_value_of_the_loop_and_the_law() -> None:
    """Equal loops and laws (new objects, the model's cached inverse mass already made)
    give the very result of the first call, read-only, equal bit for bit to the margins
    computed afresh from the gain; another gain is computed anew."""
    K = 1e4 * switching_row()
    first = law_margins(nominal_tendon_loop(VelocityChain()), LinearFeedback(K=K))
    spec = nominal_tendon_loop(VelocityChain())
    spec.model.state_space()  # fills the model's cached_property: not part of the value
    assert law_margins(spec, LinearFeedback(K=K.copy())) is first
    assert discrete_loop(spec) is discrete_loop(nominal_tendon_loop(VelocityChain()))
    assert not first.loop_response.flags.writeable and not first.f_hz.flags.writeable
    afresh = loop_margins(spec, K)
    assert afresh.gain_margin == first.gain_margin
    assert np.array_equal(afresh.loop_response, first.loop_response)
    other = law_margins(spec, LinearFeedback(K=1.25 * K))
    assert other is not first
    assert other.gain_margin == pytest.approx(first.gain_margin / 1.25, rel=1e-7)
