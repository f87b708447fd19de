"""scripts/force_lag.py's two measures on signals whose answers are known: where the
controller's ticks fall between the DAQ grid's instants, and a force's lag behind its
command."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[3]


def _script():
    spec = importlib.util.spec_from_file_location("force_lag", ROOT / "scripts" / "force_lag.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["force_lag"] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("offset_ms", [0.0, 0.25, 0.5, 0.75])
def test_tick_to_grid_is_the_time_to_the_next_grid_instant(offset_ms: float) -> None:
    """Ticks every 2 ms at ``offset_ms`` after the 1 kHz grid's instants: the hold
    changes (1 - offset) ms after each tick, 0 when they coincide."""
    fl = _script()
    grid = -2.0 + 1e-3 * np.arange(12_000)
    ticks = -2.0 + 1e-3 * offset_ms + 2e-3 * np.arange(5_000)
    expected = 0.0 if offset_ms == 0.0 else 1.0 - offset_ms
    assert fl._tick_to_grid_ms(ticks, grid) == pytest.approx(expected, abs=1e-6)


def test_lag_of_a_delayed_band_limited_force() -> None:
    """A smoothed random command and the same delayed by 8.3 ms (fractional: 8.3
    samples at 1 kHz, by an FFT phase shift): the lag comes out 8.3 ms to within
    0.1 ms (the cross-correlation's parabolic refinement)."""
    fl = _script()
    rng = np.random.default_rng(7)
    n, fs, lag_s = 20_000, 1000.0, 8.3e-3
    f_hz = np.fft.rfftfreq(n, 1 / fs)
    spectrum = np.fft.rfft(rng.standard_normal(n)) * (f_hz < 20.0)
    cmd = np.fft.irfft(spectrum, n)
    force = np.fft.irfft(spectrum * np.exp(-2j * np.pi * f_hz * lag_s), n)
    t = np.arange(n) / fs - 2.0
    assert fl._lag_ms(t, cmd, force) == pytest.approx(8.3, abs=0.1)
