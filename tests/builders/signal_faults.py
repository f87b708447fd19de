"""Faults only the physics of the sensors can catch (issue 20, part 1), for
``tests/e2e/test_signal_faults.py``; listed in docs/faults.md ("Signal faults").

Each case rewrites the copy of the base day's LQR trial (:func:`~tests.builders.faults.fault_day`)
the way a lab makes the fault: a wrong calibration sheet (the channel's ``sensitivity``
in the metadata off), a spike, mains hum or a drifting zero added to the recorded volts
(quantised to the channel's ADC step). Each returns an :class:`~tests.builders.faults.Expect`
whose ``marks`` name a cell of the trial's experiment rows that must carry the check's
flag; every Table 1 cell that moves is checked to be marked besides
(:mod:`tests.builders.table_marks`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from pipeline.formats.raw import ADC_BITS_KEY
from tests.builders.faults import FAULT_AT_S, Expect, FaultCase
from tests.builders.raw_files import RawContent, read_raw, write_raw


def _times_s(c: RawContent, topic: str) -> list[np.ndarray]:
    """Each block's sample times relative to the start event (s)."""
    start = c.start_ns()
    return [
        (b.t0_ns - start + b.period_ns * np.arange(b.values.size)) * 1e-9 for b in c.blocks(topic)
    ]


def _lsb_v(c: RawContent, topic: str) -> float:
    md = c.channels[topic][1]
    return 2.0 * float(md["range_v"]) / 2 ** int(md[ADC_BITS_KEY])


def _add_volts(
    p: Path, topic: str, eng: Callable[[np.ndarray, RawContent], np.ndarray]
) -> RawContent:
    """Add ``eng(t_s, content)`` (engineering units) to the topic's recorded volts,
    quantised to its ADC step."""
    c = read_raw(p)
    md = c.channels[topic][1]
    sens = float(md["sensitivity"])
    lsb = _lsb_v(c, topic)
    for b, t in zip(c.blocks(topic), _times_s(c, topic), strict=True):
        v = b.values + eng(t, c) / sens
        b.values = np.round(v / lsb) * lsb
    write_raw(c, p)
    return c


def _signal_rms_eng(c: RawContent, topic: str) -> float:
    """RMS of the topic's motion after the start (engineering units)."""
    md = c.channels[topic][1]
    v = np.concatenate([b.values for b in c.blocks(topic)])
    t = np.concatenate(_times_s(c, topic))
    quiet = float(np.median(v[t < 0]))
    return float(np.sqrt(np.mean((v[t >= 0] - quiet) ** 2))) * abs(float(md["sensitivity"]))


def _expect(p: Path, kind: str, floor: int, column: str) -> Expect:
    return Expect(p.stem, marks=((floor, column, kind),))


def _sensitivity_off(
    topic: str, factor: float, floor: int, column: str
) -> Callable[[Path], Expect]:
    """A calibration sheet off by ``factor``: the metadata's sensitivity times it."""

    def make(p: Path) -> Expect:
        c = read_raw(p)
        enc, md = c.channels[topic]
        c.channels[topic] = (enc, {**md, "sensitivity": repr(float(md["sensitivity"]) * factor)})
        write_raw(c, p)
        return _expect(p, "sensor_consistency", floor, column)

    return make


def _spike(p: Path) -> Expect:
    """One sample of floor 3's accelerometer 1 g high, in the strong motion."""
    topic = "/daq/floor3_acc"

    def eng(t: np.ndarray, _c: RawContent) -> np.ndarray:
        i = np.flatnonzero(t >= FAULT_AT_S)
        out = np.zeros_like(t)
        if i.size and t[i[0]] - FAULT_AT_S < 1e-3:
            out[i[0]] = 1.0
        return out

    _add_volts(p, topic, eng)
    return _expect(p, "glitch", 3, "peak_abs_acc_g")


def _hum(f_hz: float) -> Callable[[Path], Expect]:
    """Mains hum on floor 3's accelerometer, its RMS 20 % of the motion's."""
    topic = "/daq/floor3_acc"

    def make(p: Path) -> Expect:
        amp = 0.2 * np.sqrt(2.0) * _signal_rms_eng(read_raw(p), topic)
        _add_volts(p, topic, lambda t, _c: amp * np.sin(2 * np.pi * f_hz * t + 0.3))
        return _expect(p, "mains_line", 3, "peak_abs_acc_g")

    return make


def _drift(
    topic: str, total: float, shape: str, floor: int, column: str
) -> Callable[[Path], Expect]:
    """A zero that drifts by ``total`` (engineering units) from the start to the end,
    linearly or as ``1 - exp(-t / 2 s)``."""

    def make(p: Path) -> Expect:
        c = read_raw(p)
        end = float(np.concatenate(_times_s(c, topic)).max())

        def eng(t: np.ndarray, _c: RawContent) -> np.ndarray:
            s = np.clip(t, 0.0, None)
            if shape == "linear":
                return total * s / end
            return total * (1.0 - np.exp(-s / 2.0)) / (1.0 - np.exp(-end / 2.0))

        _add_volts(p, topic, eng)
        return _expect(p, "zero_drift", floor, column)

    return make


_ACC, _DISP, _FORCE = "peak_abs_acc_g", "peak_rel_disp_cm", "peak_control_force_kN"

#: The signal faults, in docs/faults.md's order.
SIGNAL_CASES: tuple[FaultCase, ...] = (
    FaultCase("acc_spike", "glitch (repaired)", _spike),
    FaultCase("acc_sensitivity_3pct", "sensor_consistency",
              _sensitivity_off("/daq/floor3_acc", 1.03, 3, _ACC)),
    FaultCase("acc_sensitivity_10pct", "sensor_consistency",
              _sensitivity_off("/daq/floor3_acc", 1.10, 3, _ACC)),
    FaultCase("base_acc_sensitivity_3pct", "sensor_consistency",
              _sensitivity_off("/daq/base_acc", 1.03, 1, _DISP)),
    FaultCase("hum_50hz", "mains_line", _hum(50.0)),
    FaultCase("hum_60hz", "mains_line", _hum(60.0)),
    FaultCase("disp_drift_linear", "zero_drift",
              _drift("/daq/floor3_disp", 0.1, "linear", 3, _DISP)),
    FaultCase("disp_drift_exponential", "zero_drift",
              _drift("/daq/floor2_disp", 0.1, "exponential", 2, _DISP)),
    FaultCase("load_cell_drift", "zero_drift",
              _drift("/daq/tendon1_force", 0.06, "linear", 1, _FORCE)),
    FaultCase("load_cell_sensitivity_3pct", "sensor_consistency",
              _sensitivity_off("/daq/tendon1_force", 1.03, 1, _FORCE)),
)  # fmt: skip
