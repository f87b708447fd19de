"""A trial's law and velocity chain from its records
(pipeline.physics.recorded_controller): the ``controller`` record rebuilt, the chain's
precedence (config, the chain identified from the data, channel metadata, the lab's
circuit), and the one place both defaults live; the record checked against what the
controller did (the committed day's trials, clean and with wrong records)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pipeline.config import ResimulateConfig
from pipeline.data import (
    Channel,
    ChannelInfo,
    ControllerMeta,
    RigMeta,
    Trial,
    TrialMeta,
    VelocityChainEstimate,
)
from pipeline.physics.control import LinearFeedback, ModifiedBangBang
from pipeline.physics.recorded_controller import (
    CHAIN_IDENTIFIED,
    DEFAULT_VELOCITY_CHAIN,
    DEFAULT_Y3_COEFFICIENT,
    LAW_ERROR_TOL,
    RESIDUAL_TOL,
    controller_law,
    controller_record_flags,
    recorded_controller_inputs,
    recorded_velocity_chain,
    trial_law,
    velocity_chain,
    velocity_chain_sources,
)
from pipeline.physics.simulate import VelocityChain

B = np.array([3.0, -1.0, 0.5, 0.02, 0.01, -0.03])
K = np.array([1e4, 2e3, -5e3, 300.0, 20.0, 40.0])


def _mbb(extra: dict[str, str] | None = None) -> ControllerMeta:
    return ControllerMeta(
        law="modified_bang_bang", sample_rate_hz=500.0, delay_samples=1, u_max_N=700.0,
        switching_row=B, order=3, alpha=0.4, extra=extra or {},
    )  # fmt: skip


def _trial(controller: ControllerMeta | None, chain: dict[str, str] | None = None) -> Trial:
    t = np.arange(-100, 400) / 1000.0
    empty = np.zeros(0)
    channels = {}
    if chain is not None:
        info = ChannelInfo("/daq/floor1_vel", "cm/s", 1000.0, extra=chain)
        channels["/daq/floor1_vel"] = Channel(info, empty, empty, np.zeros(0, bool))
    law = controller.law if controller is not None else "none"
    return Trial(
        path=Path("01-test.mcap"), stem="01-test", file_sha256="",
        meta=TrialMeta("1", "d/01", 1, "test", "", "earthquake", "test", 1.0, law),
        rig=RigMeta(3, (981.0,) * 3, 2, 36.0, 4e5, 1), controller=controller,
        status="completed", end_reason="", start_time_ns=0, t_s=t, daq={},
        channels=channels, controller_force_cmd_N=None, controller_switching=None,
        table_drive_m_s2=None, events=(), flags=(),
    )  # fmt: skip


def test_the_law_is_the_recorded_one() -> None:
    z = np.random.default_rng(3).normal(size=(40, 6)) * 0.05
    law = controller_law(_mbb())
    by_hand = ModifiedBangBang(b=B, u_max_N=700.0, alpha=0.4, order=3, y3_coefficient=1 / 16)
    assert_allclose(law.force(z), by_hand.force(z), rtol=0, atol=0)
    assert DEFAULT_Y3_COEFFICIENT == 1 / 16  # Eq. 16
    recorded_3_16 = controller_law(_mbb({"y3_coefficient": "0.1875"}))
    assert isinstance(recorded_3_16, ModifiedBangBang) and recorded_3_16.y3_coefficient == 3 / 16
    lqr = trial_law(_trial(ControllerMeta("lqr", 500.0, 1, 900.0, gain_K=K)))
    assert isinstance(lqr, LinearFeedback)
    assert_allclose(lqr.force(z), np.clip(-(z @ K), -900.0, 900.0), rtol=0, atol=0)
    with pytest.raises(ValueError, match="01-test: a controlled trial without controller"):
        trial_law(_trial(None))


def test_the_chain_config_then_metadata_then_the_lab_circuit() -> None:
    assert VelocityChain(50.0, 2, 100.0) == DEFAULT_VELOCITY_CHAIN
    assert velocity_chain(_trial(_mbb())) == DEFAULT_VELOCITY_CHAIN  # no velocity channel
    assert velocity_chain(_trial(_mbb(), {"adc_bits": "16"})) == DEFAULT_VELOCITY_CHAIN
    md = {"chain_lowpass_hz": "30", "chain_lowpass_order": "4", "differentiator_hz": "80"}
    assert velocity_chain(_trial(_mbb(), md)) == VelocityChain(30.0, 4, 80.0)
    cfg = ResimulateConfig(velocity_chain_lowpass_hz=40.0, velocity_differentiator_hz=120.0)
    assert velocity_chain(_trial(_mbb(), md), cfg) == VelocityChain(40.0, 4, 120.0)
    assert velocity_chain(_trial(_mbb()), cfg) == VelocityChain(40.0, 2, 120.0)


def _estimate(lowpass_hz: float, order: int, diff_hz: float) -> VelocityChainEstimate:
    return VelocityChainEstimate(
        lowpass_hz=lowpass_hz, lowpass_order=order, differentiator_hz=diff_hz, gain=1.0,
        lowpass_hz_stderr=0.2, differentiator_hz_stderr=2.0, gain_stderr=0.001,
        covariance=np.diag([0.04, 4.0, 1e-6]), reduced_chi2=1.0, band_hz=(0.5, 50.0),
        floors=(1, 2, 3), source_trials=("01-id",),
    )  # fmt: skip


def test_the_chain_config_then_the_data_then_the_record() -> None:
    """The chain identified from the data comes after the config, before the record."""
    md = {"chain_lowpass_hz": "50", "chain_lowpass_order": "2", "differentiator_hz": "100"}
    est = _estimate(25.0, 2, 90.0)
    chain, sources = velocity_chain_sources(_trial(_mbb(), md), None, est)
    assert chain == VelocityChain(25.0, 2, 90.0)
    assert set(sources.values()) == {CHAIN_IDENTIFIED}
    cfg = ResimulateConfig(velocity_chain_lowpass_hz=40.0)
    chain, sources = velocity_chain_sources(_trial(_mbb()), cfg, est)
    assert chain == VelocityChain(40.0, 2, 90.0)
    assert sources == {"lowpass_hz": "config", "lowpass_order": "identified",
                       "differentiator_hz": "identified"}  # fmt: skip
    assert recorded_velocity_chain(_trial(_mbb(), md)) == VelocityChain(50.0, 2, 100.0)
    assert recorded_velocity_chain(_trial(_mbb(), {"chain_lowpass_hz": "50"})) is None


# ------------------------------------------- the record against what the controller did

COMMITTED = Path(__file__).resolve().parents[3] / "raw" / "2026-12-12"


@pytest.fixture(scope="module")
def committed_trials() -> dict[str, Trial]:
    from pipeline.ingest import read_trial

    return {
        s: read_trial(COMMITTED / f"{s}.mcap") for s in ("04-el-centro-lqr", "05-el-centro-mbb3")
    }


def test_the_clean_committed_records_reproduce_their_commands(
    committed_trials: dict[str, Trial],
) -> None:
    for trial in committed_trials.values():
        assert controller_record_flags(trial) == (), trial.stem
        assert [f for f in trial.flags if f.kind == "controller_record"] == []


def _values(trial: Trial) -> dict[str, float]:
    (flag,) = controller_record_flags(trial)
    assert flag.kind == "controller_record"
    return dict(flag.values)


def test_lqr_gains_of_the_record_x1_3_are_flagged_with_their_scale(
    committed_trials: dict[str, Trial],
) -> None:
    t = committed_trials["04-el-centro-lqr"]
    assert t.controller is not None and t.controller.gain_K is not None
    wrong = replace(t, controller=replace(t.controller, gain_K=1.3 * t.controller.gain_K))
    v = _values(wrong)
    # the clean fit's scale is 0.9976 (the DAQ's noise against the controller's readings)
    assert v["gain_scale"] == pytest.approx(0.9976 / 1.3, abs=0.002)
    assert v["residual_fraction"] < RESIDUAL_TOL
    (flag,) = controller_record_flags(wrong)
    assert flag.topic == "/controller/force_cmd"
    assert flag.detail.endswith("the record's gains are not the controller's")


def test_mbb_switching_row_and_alpha_of_the_record_are_flagged(
    committed_trials: dict[str, Trial],
) -> None:
    t = committed_trials["05-el-centro-mbb3"]
    c = t.controller
    assert c is not None and c.switching_row is not None and c.alpha is not None
    b_wrong = replace(t, controller=replace(c, switching_row=1.3 * c.switching_row))
    assert _values(b_wrong)["gain_scale"] == pytest.approx(0.9961 / 1.3, abs=0.002)
    (flag,) = controller_record_flags(b_wrong)
    assert flag.topic == "/controller/switching"
    a_wrong = replace(t, controller=replace(c, alpha=1.2 * c.alpha))
    (flag,) = controller_record_flags(a_wrong)
    assert flag.topic == "/controller/force_cmd"
    assert dict(flag.values)["law_error_fraction"] > 100 * LAW_ERROR_TOL
    assert "the record's alpha or law is not the controller's" in flag.detail


def test_the_inputs_are_the_transducers_the_controller_reads(
    committed_trials: dict[str, Trial],
) -> None:
    t = committed_trials["04-el-centro-lqr"]
    z = recorded_controller_inputs(t, np.array([-1.0, 2.0]))
    assert z is not None and z.shape == (2, 6)
    pre = t.t_s < 0
    base = t.daq["base_disp"].astype(float)
    x1 = t.daq["floor1_disp"].astype(float)
    want = (x1 - x1[pre].mean()) - (base - base[pre].mean())
    assert z[1, 0] == pytest.approx(float(np.interp(2.0, t.t_s, want)), rel=1e-9)
    gone = replace(t, daq={k: v for k, v in t.daq.items() if k != "floor2_vel"})
    assert recorded_controller_inputs(gone, np.array([1.0])) is None
    assert controller_record_flags(gone) == ()  # nothing to check against


def test_the_command_formulation_is_the_records_else_brace_cancelling() -> None:
    """No key (today's days) and no record: brace-cancelling; the key is followed; an
    unknown value is an error naming the key."""
    from pipeline.physics.recorded_controller import command_formulation

    meta = ControllerMeta(law="lqr", sample_rate_hz=500.0, delay_samples=1, u_max_N=1.0)
    assert command_formulation(meta) == "brace_cancelling"
    assert command_formulation(None) == "brace_cancelling"
    paper = ControllerMeta(law="lqr", sample_rate_hz=500.0, delay_samples=1, u_max_N=1.0,
                           extra={"command_formulation": "paper"})  # fmt: skip
    assert command_formulation(paper) == "paper"
    bad = ControllerMeta(law="lqr", sample_rate_hz=500.0, delay_samples=1, u_max_N=1.0,
                         extra={"command_formulation": "piston"})  # fmt: skip
    with pytest.raises(ValueError, match="command_formulation: 'piston' is not one of"):
        command_formulation(bad)
