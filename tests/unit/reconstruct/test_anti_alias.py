"""One anti-alias compensation: the analog Butterworth's response against its analytic
form, and the compensation of a channel as the config says, the same for
reconstruction's channels and re-simulation's recorded actuator command."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.fft
import scipy.signal
from numpy.testing import assert_allclose

from pipeline import resimulate as rs
from pipeline.config import ReconstructConfig
from pipeline.data import Channel, ChannelInfo, RigMeta, Trial, TrialMeta
from pipeline.identify.actuator import lowpass_response
from pipeline.reconstruct.channels import TrialChannels, anti_alias_compensated, quiet_mask
from pipeline.reconstruct.signals import (
    analog_butterworth_response,
    anti_alias_correction,
    chain_velocity,
    compensate_anti_alias,
    lowpass_filtfilt,
)

FS = 1000.0


def test_butterworth_response_is_the_analytic_one() -> None:
    # order 2: H(s) = wc^2 / (s^2 + sqrt(2) wc s + wc^2); |H(j wc)| = 1/sqrt(2), -90 deg
    fc = 100.0
    f = np.array([0.0, 10.0, fc, 250.0])
    s = 2j * np.pi * f
    wc = 2 * np.pi * fc
    expected = wc**2 / (s**2 + math.sqrt(2.0) * wc * s + wc**2)
    h = analog_butterworth_response(f, fc, 2)
    assert_allclose(h, expected, rtol=1e-12)
    assert abs(h[2]) == pytest.approx(1 / math.sqrt(2.0), rel=1e-12)
    assert np.angle(h[2]) == pytest.approx(-math.pi / 2, rel=1e-12)
    # identification divides out the same response (1 without a filter)
    assert np.array_equal(lowpass_response(f, (fc, 2)), h)
    assert np.array_equal(lowpass_response(f, None), np.ones(4, complex))


def _trial(cmd: np.ndarray, lowpass: tuple[float, int] | None) -> Trial:
    t = np.arange(-500, cmd.size - 500) / FS
    fc, order = lowpass if lowpass is not None else (None, None)
    info = ChannelInfo("/daq/actuator_cmd", "m", FS, lowpass_hz=fc, lowpass_order=order)
    empty = np.zeros(0)
    return Trial(
        path=Path("02-act.mcap"), stem="02-act", file_sha256="",
        meta=TrialMeta("2", "d/02", 2, "act", "", "actuator_identification", "act", 1.0, "none"),
        rig=RigMeta(3, (981.0,) * 3, 2, 36.0, 4e5, 1), controller=None,
        status="completed", end_reason="", start_time_ns=0, t_s=t,
        daq={"actuator_cmd": cmd.astype(np.float32)},
        channels={"/daq/actuator_cmd": Channel(info, empty, empty, np.zeros(0, bool))},
        controller_force_cmd_N=None, controller_switching=None, table_drive_m_s2=None,
        events=(), flags=(),
    )  # fmt: skip


def test_resimulation_compensates_the_command_as_the_config_says() -> None:
    rng = np.random.default_rng(5)
    cmd = np.cumsum(rng.standard_normal(3000)) * 1e-4
    trial = _trial(cmd, (100.0, 4))
    x, fs = np.asarray(trial.daq["actuator_cmd"], float), trial.daq_rate_hz
    cfg = ReconstructConfig(aa_pass_fraction=0.3, aa_stop_fraction=0.6, aa_pad_s=0.25)
    got = rs._recorded_command(trial, cfg)
    assert got.compensation == {"lowpass_hz": 100.0, "lowpass_order": 4}
    assert np.array_equal(got.x, compensate_anti_alias(x, fs, 100.0, 4, 0.3, 0.6, 0.25))
    # the same function as reconstruction's channels (which also remove the quiet median)
    channels = TrialChannels(trial, cfg, quiet_mask(trial.t_s, cfg), fs)
    prepared = channels.get("actuator_cmd", "test")
    again = anti_alias_compensated(trial, "actuator_cmd", x - prepared.offset, fs, cfg)
    assert np.array_equal(prepared.x, again.x)
    # switched off, or no filter in the metadata: the command as recorded
    off = rs._recorded_command(trial, ReconstructConfig(compensate_anti_alias=False))
    assert off.compensation is None and np.array_equal(off.x, x)
    bare = rs._recorded_command(_trial(cmd, None), cfg)
    assert bare.compensation is None and bare.no_metadata and np.array_equal(bare.x, x)


@pytest.mark.parametrize("order, cutoff_hz", [(1, 20.0), (2, 30.0), (3, 12.5), (4, 45.0)])
def test_lowpass_filtfilt_is_scipys_sosfiltfilt_to_the_bit(order: int, cutoff_hz: float) -> None:
    """``lowpass_filtfilt`` (the design and its initial conditions made once) gives
    ``scipy.signal.sosfiltfilt`` of scipy's Butterworth bit for bit, for float64 and
    float32 samples, on every call (the held design is not written into)."""
    rng = np.random.default_rng(order)
    sos = scipy.signal.butter(order, cutoff_hz, fs=FS, output="sos")
    for n in (100, 4001):
        for dtype in (np.float64, np.float32):
            x = rng.standard_normal(n).cumsum().astype(dtype)
            for _ in range(2):
                out = lowpass_filtfilt(x, order, cutoff_hz, FS)
                expected = scipy.signal.sosfiltfilt(sos, x)
                assert out.dtype == expected.dtype and np.array_equal(out, expected)
    with pytest.raises(ValueError, match="longer than"):
        lowpass_filtfilt(np.zeros(5), order, cutoff_hz, FS)


def test_causal_chain_is_scipys_filters_to_the_bit() -> None:
    """The causal chain (held designs) is scipy's ``sosfilt`` from ``sosfilt_zi`` then
    ``lfilter`` of the bilinear differentiator from ``lfilter_zi``, bit for bit."""
    x = np.random.default_rng(7).standard_normal(3000).cumsum() * 1e-4
    sos = scipy.signal.butter(2, 30.0, fs=FS, output="sos")
    y, _ = scipy.signal.sosfilt(sos, x, zi=scipy.signal.sosfilt_zi(sos) * x[0])
    wd = 2.0 * np.pi * 100.0
    b, a = scipy.signal.bilinear([1.0, 0.0], [1.0 / wd, 1.0], fs=FS)
    v, _ = scipy.signal.lfilter(b, a, y, zi=scipy.signal.lfilter_zi(b, a) * y[0])
    for _ in range(2):
        assert np.array_equal(chain_velocity(x, FS, 30.0, 2, 100.0), v)


def test_compensation_of_channels_sharing_a_filter_is_each_channels_own() -> None:
    """Two channels of one length and filter, compensated one after the other (the held
    correction), each equal to the division by the correction done here directly."""
    rng = np.random.default_rng(24)
    fs, n = 1000.0, 3000
    for x in (rng.standard_normal(n), np.sin(np.arange(n) / 40.0)):
        out = compensate_anti_alias(x, fs, 100.0, 4)
        pad = max(round(0.5 * fs), 16)
        n_fft = scipy.fft.next_fast_len(n + 2 * pad, real=True)
        ramp = 0.5 - 0.5 * np.cos(np.pi * (np.arange(1, n_fft - n + 1) / (n_fft - n + 1)))
        y = np.concatenate([x, x[-1] + (x[0] - x[-1]) * ramp])
        f = np.fft.rfftfreq(n_fft, 1.0 / fs)
        direct = np.fft.irfft(np.fft.rfft(y) * anti_alias_correction(f, 100.0, 4), n_fft)[:n]
        assert_allclose(out, direct, rtol=0, atol=1e-12 * np.abs(x).max())
