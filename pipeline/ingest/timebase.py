"""Time base: trial time zero, the DAQ base grid, and every signal brought onto it.

Time zero is the log time of the first ``start`` event (no start event: flag
``no_start_event`` and use the first DAQ sample). All sample times are integer ns on
the lab clock; trial time is ``t_s = (t0_ns + i period_ns - start_ns) 1e-9``, the
subtraction done in integers. The DAQ base grid is the grid (period and phase) shared
by most ``/daq/`` channels, spanning all of them. A DAQ channel on another grid is
linearly interpolated onto the base grid and a :class:`~pipeline.data.ProcessingStep`
``resample_daq_channel`` records it. The controller's signals are brought onto the
base grid by zero-order hold (:func:`hold_on_grid`), the table drive by linear
interpolation (:func:`interpolate_on_grid`). Outside its span (and across its lost
blocks) a signal is NaN.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.data import Channel, ProcessingStep, QualityFlag
from pipeline.formats.raw import DAQ_PREFIX, EVENTS_TOPIC
from pipeline.ingest.assemble import Series
from pipeline.ingest.decode import Blocks


def time_zero(starts: Sequence[int], blocks: Mapping[str, Blocks]) -> tuple[int, list[QualityFlag]]:
    """Trial time zero (lab clock ns) from the start events' log times (sorted), else
    the first DAQ sample, else 0; with a flag when there is more than one start event
    or none."""
    daq_topics = [t for t in blocks if t.startswith(DAQ_PREFIX)]
    first_daq = min(
        (int(blocks[t].t0_ns.min()) for t in daq_topics if blocks[t].t0_ns.size), default=None
    )
    if starts:
        if len(starts) > 1:
            flag = QualityFlag(
                "bad_metadata",
                EVENTS_TOPIC,
                detail=f"{len(starts)} start events; the first is time zero",
            )
            return starts[0], [flag]
        return starts[0], []
    if first_daq is not None:
        flag = QualityFlag(
            "no_start_event", EVENTS_TOPIC, detail="time zero is the first DAQ sample"
        )
        return first_daq, [flag]
    return 0, []


@dataclass(frozen=True)
class DaqGrid:
    """The DAQ base grid: ``t0_ns + i period_ns`` (lab clock), ``i < n``."""

    keys: Mapping[str, tuple[int, int]]  # (period_ns, phase_ns) of every DAQ topic
    base_key: tuple[int, int]  # (period_ns, phase_ns) of the base grid
    period_ns: int
    t0_ns: int
    n: int
    rel_ns: np.ndarray  # int64 ns from time zero, exact
    t_s: np.ndarray  # rel_ns * 1e-9


def daq_grid(series: Mapping[str, Series], start_ns: int) -> DaqGrid:
    """The (period, phase) most DAQ channels share (``base_acc``'s on a tie), spanning
    every DAQ channel on it."""
    daq = [t for t in series if t.startswith(DAQ_PREFIX)]
    keys = {t: (series[t].period_ns, series[t].t0_ns % series[t].period_ns) for t in daq}
    counts = Counter(keys.values())
    best = max(counts.values())
    base_key = (
        keys[f"{DAQ_PREFIX}base_acc"]
        if counts[keys[f"{DAQ_PREFIX}base_acc"]] == best
        else counts.most_common(1)[0][0]
    )
    P = base_key[0]
    on_base = [t for t in daq if keys[t] == base_key]
    g0 = min(series[t].t0_ns for t in on_base)
    g1 = max(series[t].t0_ns + (series[t].raw.size - 1) * P for t in on_base)
    n = (g1 - g0) // P + 1
    grid_rel_ns = g0 - start_ns + np.arange(n, dtype=np.int64) * P  # exact integer ns
    t_s = grid_rel_ns * 1e-9
    return DaqGrid(keys, base_key, P, g0, n, grid_rel_ns, t_s)


def daq_on_grid(
    s: Series, channel: Channel, own_rel_ns: np.ndarray, grid: DaqGrid
) -> tuple[np.ndarray, ProcessingStep | None]:
    """A DAQ channel's valid SI values on the base grid (NaN elsewhere): placed if it is
    on the base grid, else linearly interpolated, with its ``resample_daq_channel``
    step."""
    topic = s.topic
    masked = np.where(channel.valid, channel.values_si, np.nan)
    P = grid.period_ns
    if grid.keys[topic] == grid.base_key:
        out = np.full(grid.n, np.nan)
        i0 = (s.t0_ns - grid.t0_ns) // P
        out[i0 : i0 + masked.size] = masked
        return out, None
    out = np.interp(
        grid.rel_ns.astype(np.float64),
        own_rel_ns.astype(np.float64),
        masked,
        left=np.nan,
        right=np.nan,
    )
    step = ProcessingStep(
        "resample_daq_channel",
        {
            "topic": topic,
            "method": "linear",
            "from_period_ns": s.period_ns,
            "from_phase_ns": grid.keys[topic][1],
            "to_period_ns": P,
            "to_phase_ns": grid.base_key[1],
        },
    )
    return out, step


def hold_on_grid(s: Series, channel: Channel, start_ns: int, grid_rel_ns: np.ndarray) -> np.ndarray:
    """Zero-order hold: each grid instant takes the latest sample at or before it, over
    ``[first sample, last sample + one period)``; NaN outside."""
    rel = s.t0_ns - start_ns + np.arange(s.raw.size, dtype=np.int64) * s.period_ns
    i = np.searchsorted(rel, grid_rel_ns, side="right") - 1
    out = channel.values_si[np.clip(i, 0, None)].copy()
    out[(i < 0) | (grid_rel_ns >= rel[-1] + s.period_ns)] = np.nan
    return out


def interpolate_on_grid(
    s: Series, channel: Channel, start_ns: int, grid_rel_ns: np.ndarray
) -> np.ndarray:
    """Linear interpolation between samples over ``[first sample, last sample]``; NaN
    outside."""
    rel = (s.t0_ns - start_ns + np.arange(s.raw.size, dtype=np.int64) * s.period_ns).astype(
        np.float64
    )
    return np.interp(
        grid_rel_ns.astype(np.float64), rel, channel.values_si, left=np.nan, right=np.nan
    )
