"""Quality flags as objects (``FlagKind``, ``QualityFlag``, ``TrialFlags``) and the
response window and normalised errors of ``pipeline.response``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.data import FlagKind, QualityFlag, TrialFlags
from pipeline.response import (
    RESPONSE_START_TOLERANCE_S,
    j_rms_and_peak,
    response_rows,
    response_samples,
)

LOST = QualityFlag(FlagKind.LOST_BLOCKS, "/daq/floor2_vel", 4.0, 4.3)
CLIPPED = QualityFlag(FlagKind.CLIPPED, "/daq/floor3_acc", 1.0, 1.5, count=100)
LOW = QualityFlag(FlagKind.LOW_MARGIN, detail="gain margin 0.67", values=(("gain_margin", 0.67),))


def test_a_flag_kind_is_its_documented_name() -> None:
    assert str(FlagKind.LOST_BLOCKS) == "lost_blocks" == FlagKind.LOST_BLOCKS
    assert f"{FlagKind.RESIM_ERROR}" == "resim_error"
    assert str(LOST) == "lost_blocks /daq/floor2_vel at 4.0-4.3 s"
    assert json.loads(json.dumps(LOW.as_dict()))["kind"] == "low_margin"


def test_a_kind_given_as_text_is_converted_and_an_unknown_one_refused() -> None:
    flag = QualityFlag("clipped", "/daq/floor3_acc", 1.0, 1.5, count=100)  # type: ignore[arg-type]
    assert flag.kind is FlagKind.CLIPPED and flag == CLIPPED
    with pytest.raises(ValueError, match=r"unknown flag kind 'clipping' .*known: lost_blocks"):
        QualityFlag("clipping")  # type: ignore[arg-type]


def test_trial_flags_keep_each_flag_once_in_the_order_raised() -> None:
    same_text = QualityFlag(FlagKind.LOST_BLOCKS, "/daq/floor2_vel", 4.0, 4.3, values=(("x", 1),))
    flags = TrialFlags((LOST, CLIPPED, same_text, LOST))
    assert list(flags) == [LOST, CLIPPED]  # the first of a text is kept
    merged = flags.merged((LOW, CLIPPED), (LOST,))
    assert list(merged) == [LOST, CLIPPED, LOW] and len(merged) == 3 and merged[2] is LOW
    assert flags.merged(()) is flags and not TrialFlags() and merged
    assert list(merged.of_kind(FlagKind.LOW_MARGIN, FlagKind.CLIPPED)) == [CLIPPED, LOW]
    assert merged.texts() == [str(LOST), str(CLIPPED), "low_margin - gain margin 0.67"]


def test_the_response_window_starts_at_the_start_event() -> None:
    # a time base in whole nanoseconds: the start sample is exactly 0, the one before
    # it a period away
    t = np.arange(-3, 5, dtype=np.int64) * 1_000_000 * 1e-9
    assert response_samples(t).tolist() == [False] * 3 + [True] * 5
    assert response_rows(t) == slice(3, 8)
    # computed in floating point, the start sample may come out a rounding below zero
    t_float = np.arange(3000) * 1e-3 - 2.0000000000000004
    assert -RESPONSE_START_TOLERANCE_S < t_float[2000] < 0.0
    assert response_rows(t_float) == slice(2000, 3000)


def test_normalised_errors_of_a_scaled_and_shifted_signal() -> None:
    t = np.linspace(0.0, 10.0, 10_001)
    exp = np.sin(2 * np.pi * t)
    # 10 % too large: J_rms = J_peak = 0.1 (analytic)
    j_rms, j_peak = j_rms_and_peak(exp, 1.1 * exp)
    assert j_rms == pytest.approx(0.1, rel=1e-12) and j_peak == pytest.approx(0.1, rel=1e-12)
    # a constant offset c: RMS(c) / RMS(sin) = c sqrt(2), max|c| / max|sin| = c
    j_rms, j_peak = j_rms_and_peak(exp, exp + 0.05)
    assert j_rms == pytest.approx(0.05 * np.sqrt(2.0), rel=1e-3)
    assert j_peak == pytest.approx(0.05, rel=1e-12)
    assert all(np.isnan(j_rms_and_peak(np.zeros(3), np.ones(3))))
