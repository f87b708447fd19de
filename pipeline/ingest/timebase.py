"""Time base: trial time zero, the DAQ base grid, and every signal brought onto it.

Time zero is the log time of the first ``start`` event (no start event: flag
``no_start_event`` and use the first DAQ sample). All sample times are integer ns on
the lab clock; trial time is ``t_s = (t0_ns + i period_ns - start_ns) 1e-9``, the
subtraction done in integers. The DAQ base grid is the fastest ``/daq/`` channels'
grid (period, and the phase most of them share, ``base_acc``'s on a tie). A slower DAQ
channel is never decimated (which would alias it) but brought up onto the base grid,
with a ``resample_daq_channel`` step: band-limited (``polyphase``,
:func:`scipy.signal.resample_poly` with a Kaiser-windowed sinc whose branches keep its
own samples) when its instants are every k-th base instant, each gap-free stretch
separately, else linearly (docs/sensor-layouts.md, "Mixed rates", has the filter).
:func:`measured_on_grid` tells the base-grid instants that hold a channel's own
samples. The controller's signals come onto the base grid by zero-order hold
(:func:`hold_on_grid`), the table drive by linear interpolation
(:func:`interpolate_on_grid`); outside its span (and across its lost blocks) a signal
is NaN.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.signal

from pipeline.data import SAMPLE_DTYPE, Channel, FlagKind, ProcessingStep, QualityFlag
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
                FlagKind.BAD_METADATA,
                EVENTS_TOPIC,
                detail=f"{len(starts)} start events; the first is time zero",
            )
            return starts[0], [flag]
        return starts[0], []
    if first_daq is not None:
        flag = QualityFlag(
            FlagKind.NO_START_EVENT, EVENTS_TOPIC, detail="time zero is the first DAQ sample"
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
    """The fastest DAQ channels' period with the phase most of them share (``base_acc``'s
    on a tie), spanning every DAQ channel on it."""
    daq = [t for t in series if t.startswith(DAQ_PREFIX)]
    keys = {t: (series[t].period_ns, series[t].t0_ns % series[t].period_ns) for t in daq}
    fastest = min(k[0] for k in keys.values())
    counts = Counter(k for k in keys.values() if k[0] == fastest)
    best = max(counts.values())
    base_acc = keys.get(f"{DAQ_PREFIX}base_acc")
    base_key = (
        base_acc
        if base_acc is not None and counts.get(base_acc, 0) == best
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


#: Shortest gap-free stretch (own samples) interpolated band-limited; shorter ones linearly.
MIN_POLYPHASE_SAMPLES = 8
#: The interpolating low-pass: zero crossings each side and Kaiser beta (-86 dB).
_HALF_ZEROS = 20
_BETA = 8.6


def _place(out: np.ndarray, values: np.ndarray, i0: int, every: int) -> None:
    """Put ``values`` at base-grid indices ``i0, i0 + every, ...`` that lie on the grid
    (``every >= 1``; by slices: no index arrays, memory)."""
    j0 = max(0, -(i0 // every))  # the first j with i0 + every j >= 0
    j1 = min(values.size, -((i0 - out.size) // every))  # one past the last j < out.size
    if j1 > j0:
        out[i0 + every * j0 : i0 + every * (j1 - 1) + 1 : every] = values[j0:j1]


def _polyphase_up(masked: np.ndarray, k: int) -> tuple[np.ndarray, int]:
    """Band-limited up-sampling by ``k`` of each gap-free stretch of ``masked`` (NaN: no
    sample); NaN across gaps. Returns the values at ``k`` times the rate (index ``k j``
    is own sample ``j``) and the number of stretches interpolated linearly (too short)."""
    n = masked.size
    out = np.full((n - 1) * k + 1, np.nan)
    # resample_poly's own low-pass, unnormalised: its centre tap times k is exactly 1 and
    # every k-th other tap a zero of the sinc, so the own samples come through unchanged
    # (each of its k phases scaled to unit sum: a constant is interpolated exactly)
    h = scipy.signal.firwin(2 * _HALF_ZEROS * k + 1, 1.0 / k, window=("kaiser", _BETA), scale=False)
    for r in range(k):
        h[r::k] /= k * h[r::k].sum()  # resample_poly multiplies by k
    finite = np.isfinite(masked)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], finite.astype(np.int8), [0]])))
    n_linear = 0
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        run = masked[a:b]
        m = (run.size - 1) * k + 1
        if run.size >= MIN_POLYPHASE_SAMPLES:
            y = scipy.signal.resample_poly(run, k, 1, window=h, padtype="line")[:m]
        else:
            y = np.interp(np.arange(m) / k, np.arange(run.size), run)
            n_linear += run.size > 1
        out[a * k : a * k + m] = y
    return out, n_linear


def daq_on_grid(
    s: Series, channel: Channel, own_rel_ns: np.ndarray, grid: DaqGrid
) -> tuple[np.ndarray, ProcessingStep | None]:
    """A DAQ channel's valid SI values on the base grid (NaN elsewhere): placed if it is
    on the base grid; band-limited (``polyphase``) if its instants are every k-th
    base-grid instant; else linearly interpolated; with its ``resample_daq_channel``
    step."""
    topic = s.topic
    valid = channel.valid
    # the valid values, NaN elsewhere (all valid: the values themselves, no copy; read only)
    masked = channel.values_si if valid.all() else np.where(valid, channel.values_si, np.nan)
    P = grid.period_ns
    out = np.full(grid.n, np.nan, dtype=SAMPLE_DTYPE)
    if grid.keys[topic] == grid.base_key:
        _place(out, masked, (s.t0_ns - grid.t0_ns) // P, 1)
        return out, None
    k, rem = divmod(s.period_ns, P)
    params: dict[str, object] = {
        "topic": topic,
        "from_period_ns": s.period_ns,
        "from_phase_ns": grid.keys[topic][1],
        "to_period_ns": P,
        "to_phase_ns": grid.base_key[1],
    }
    if rem == 0 and k > 1 and (s.t0_ns - grid.t0_ns) % P == 0 and masked.size > 1:
        up, n_linear = _polyphase_up(masked, k)
        _place(out, up, (s.t0_ns - grid.t0_ns) // P, 1)
        params.update(method="polyphase", factor=int(k), window=f"kaiser {_BETA}",
                      linear_stretches=int(n_linear),
                      measured="every k-th base-grid instant (measured_on_grid)")  # fmt: skip
        return out, ProcessingStep("resample_daq_channel", params)
    out[:] = np.interp(
        grid.rel_ns.astype(np.float64),
        own_rel_ns.astype(np.float64),
        masked,
        left=np.nan,
        right=np.nan,
    )
    params["method"] = "linear"
    return out, ProcessingStep("resample_daq_channel", params)


def measured_on_grid(channel: Channel, t_s: np.ndarray) -> np.ndarray:
    """Where the trial's base-grid instants ``t_s`` hold one of ``channel``'s own samples
    (to the ns): all of them for a channel on the base grid, every k-th for one recorded
    k times slower, and none between the samples of one on another phase."""
    own_ns = np.round(np.asarray(channel.t_s, float) * 1e9).astype(np.int64)
    grid_ns = np.round(np.asarray(t_s, float) * 1e9).astype(np.int64)
    return np.isin(grid_ns, own_ns)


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
