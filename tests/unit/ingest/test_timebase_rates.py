"""Mixed DAQ rates in one trial (pipeline.ingest.timebase): the base grid is the fastest
channels'; a channel recorded k times slower on every k-th base instant is interpolated
band-limited and keeps its own samples; another phase is interpolated linearly; the
measured instants are told apart. Synthetic sines, exact numbers."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.data import SAMPLE_DTYPE, Channel, ChannelInfo
from pipeline.ingest.assemble import Series
from pipeline.ingest.timebase import daq_grid, daq_on_grid, measured_on_grid
from tests.builders.samples import assert_held

START_NS = 1_000_000_000


def _series(name: str, period_ns: int, t0_ns: int, x: np.ndarray) -> Series:
    return Series(topic=f"/daq/{name}", t0_ns=t0_ns, period_ns=period_ns, raw=x,
                  present=np.isfinite(x), block_size=100)  # fmt: skip


def _channel(s: Series) -> tuple[Channel, np.ndarray]:
    rel = s.t0_ns - START_NS + np.arange(s.raw.size, dtype=np.int64) * s.period_ns
    info = ChannelInfo(topic=s.topic, unit="m", sample_rate_hz=1e9 / s.period_ns)
    held = s.raw.astype(SAMPLE_DTYPE)  # as ingest holds the samples
    return Channel(info, rel * 1e-9, held, np.isfinite(s.raw)), rel


def _sine(f_hz: float, period_ns: int, t0_ns: int, n: int) -> np.ndarray:
    t = (t0_ns - START_NS + period_ns * np.arange(n)) * 1e-9
    return np.sin(2 * np.pi * f_hz * t + 0.3)


def _day(*, slow_phase_ns: int = 0) -> dict[str, Series]:
    """2 kHz accelerometers, a 1 kHz channel and a 500 Hz displacement, 4 s, one clock."""
    t0 = START_NS - 100_000_000
    return {
        s.topic: s
        for s in (
            _series("base_acc", 500_000, t0, _sine(7.0, 500_000, t0, 8000)),
            _series("floor1_acc", 500_000, t0, _sine(7.0, 500_000, t0, 8000)),
            _series("floor1_vel", 1_000_000, t0, _sine(7.0, 1_000_000, t0, 4000)),
            _series("floor1_disp", 2_000_000, t0 + slow_phase_ns,
                    _sine(7.0, 2_000_000, t0 + slow_phase_ns, 2000)),
        )
    }  # fmt: skip


def test_base_grid_is_the_fastest_channels() -> None:
    """Two channels at 2 kHz against one each at 1 kHz and 500 Hz, and also when the
    slower rates are the majority."""
    series = _day()
    g = daq_grid(series, START_NS)
    assert g.period_ns == 500_000 and g.n == 8000
    assert g.t0_ns == START_NS - 100_000_000
    more = dict(series)
    for j in range(2, 6):
        s = _series(f"floor{j}_disp", 2_000_000, g.t0_ns, np.zeros(2000))
        more[s.topic] = s
    assert daq_grid(more, START_NS).period_ns == 500_000


def test_slower_channel_keeps_its_samples_and_is_band_limited_between() -> None:
    """A 7 Hz sine recorded at 500 Hz on every 4th 2 kHz instant: its own samples are
    kept to rounding (1e-12) and the instants between are the sine to 5e-5 of its
    amplitude (linear interpolation is (pi f T)^2 / 2 = 9.67e-4 off there, T = 2 ms);
    step ``polyphase``, factor 4."""
    series = _day()
    g = daq_grid(series, START_NS)
    s = series["/daq/floor1_disp"]
    ch, rel = _channel(s)
    out, step = daq_on_grid(s, ch, rel, g)
    assert step is not None and step.params["method"] == "polyphase"
    assert step.params["factor"] == 4 and step.params["from_period_ns"] == 2_000_000
    np.testing.assert_allclose(out[::4], ch.values_si, rtol=0, atol=1e-12)
    true = _sine(7.0, 500_000, g.t0_ns, g.n)
    inner = slice(400, g.n - 400)  # away from the ends (the filter's edge effects)
    assert out.size == g.n and np.isnan(out[-3:]).all() and np.isfinite(out[:-3]).all()
    assert np.max(np.abs(out[inner] - true[inner])) < 5e-5
    lin = np.interp(g.rel_ns.astype(float), rel.astype(float), s.raw)
    lin_err = (np.pi * 7.0 * 0.002) ** 2 / 2
    assert np.max(np.abs(lin[inner] - true[inner])) == pytest.approx(lin_err, rel=0.01)
    m = measured_on_grid(ch, g.t_s)
    assert m.sum() == 2000 and m[::4].all() and not m[1::4].any()


def test_gap_in_a_slower_channel_stays_a_gap() -> None:
    series = _day()
    g = daq_grid(series, START_NS)
    s = series["/daq/floor1_disp"]
    s.raw[1000:1010] = np.nan  # a lost block: 20 ms
    ch, rel = _channel(s)
    out, _ = daq_on_grid(s, ch, rel, g)
    assert np.isnan(out[4 * 1000 - 3 : 4 * 1009 + 4]).all()
    assert np.isfinite(out[4 * 999]) and np.isfinite(out[4 * 1010])
    np.testing.assert_allclose(out[::4][:1000], ch.values_si[:1000], rtol=0, atol=1e-12)


def test_channel_on_the_grid_is_placed_unchanged() -> None:
    series = _day()
    g = daq_grid(series, START_NS)
    s = series["/daq/floor1_acc"]
    ch, rel = _channel(s)
    out, step = daq_on_grid(s, ch, rel, g)
    assert step is None
    np.testing.assert_array_equal(out, ch.values_si)
    assert measured_on_grid(ch, g.t_s).all()


def test_other_phase_is_interpolated_linearly() -> None:
    """A 500 Hz channel 0.25 ms off the 2 kHz instants: linear, and none of its
    samples on the grid."""
    series = _day(slow_phase_ns=250_000)
    g = daq_grid(series, START_NS)
    s = series["/daq/floor1_disp"]
    ch, rel = _channel(s)
    out, step = daq_on_grid(s, ch, rel, g)
    assert step is not None and step.params["method"] == "linear"
    expect = np.interp(g.rel_ns.astype(float), rel.astype(float), ch.values_si, left=np.nan,
                       right=np.nan)  # fmt: skip
    assert_held(out, expect, 0.5)  # interpolated in float64, held in single precision
    assert not measured_on_grid(ch, g.t_s).any()


@pytest.mark.parametrize("k", [2, 5, 10])
def test_polyphase_factor_of_the_rate_ratio(k: int) -> None:
    """Rate ratios 2, 5, 10 (5 kHz grid and 2.5 kHz, 1 kHz, 500 Hz channels): own
    samples kept, a 3 Hz sine to 1e-4 between."""
    p = 200_000
    t0 = START_NS - 50_000_000
    fast = _series("base_acc", p, t0, _sine(3.0, p, t0, 10 * 2000))
    slow = _series("floor1_disp", k * p, t0, _sine(3.0, k * p, t0, 10 * 2000 // k))
    g = daq_grid({fast.topic: fast, slow.topic: slow}, START_NS)
    ch, rel = _channel(slow)
    out, step = daq_on_grid(slow, ch, rel, g)
    assert step is not None and step.params["factor"] == k
    np.testing.assert_allclose(out[::k], ch.values_si, rtol=0, atol=1e-12)
    true = _sine(3.0, p, t0, g.n)
    inner = slice(1000, g.n - 1000)
    assert np.max(np.abs(out[inner] - true[inner])) < 1e-4
