"""Assembly: one topic's decoded blocks -> its samples on its own grid -> SI values.

:func:`assemble_topic` places the blocks on the topic's grid
(:mod:`~pipeline.ingest.placement`). Then :func:`to_channel` converts the raw values to
SI: DAQ volts to engineering units, ``(volts - offset_v) sensitivity``, then to SI
with :data:`pipeline.data.UNIT_TO_SI` (controller and table topics are already in
engineering units). Non-finite samples (flag ``nonfinite``) and saturated DAQ samples
(flag ``clipped``) are not valid: with ``adc_bits`` the ADC's bottom and top codes and
beyond; without it full scale, or a run of :data:`HELD_RUN_SAMPLES` identical samples
at the channel's extreme when that is at least :data:`HELD_MIN_FRACTION` of full scale
(docs/raw-format.md, "How the ingest reads it", step 4, says why).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.data import SAMPLE_DTYPE, UNIT_TO_SI, Channel, ChannelInfo, FlagKind, QualityFlag
from pipeline.formats.raw import DAQ_PREFIX, adc_code_limits_v, adc_lsb_v
from pipeline.ingest.decode import Blocks
from pipeline.ingest.metadata import adc_bits
from pipeline.ingest.placement import drop_repeated_blocks, lost_block_flags, place_on_grid

#: Without ``adc_bits``, a sample at or beyond this fraction of ``range_v`` is at full
#: scale (clipped).
CLIP_FRACTION = 1.0 - 1e-9
#: Without ``adc_bits``: a run of at least this many identical samples at the
#: channel's maximum or minimum is saturation ...
HELD_RUN_SAMPLES = 5
#: ... when that value is at least this fraction of ``range_v`` from zero volts.
HELD_MIN_FRACTION = 0.5


@dataclass(frozen=True)
class Series:
    """One topic on its own grid (lab clock ns), raw values (volts for DAQ)."""

    topic: str
    t0_ns: int  # first grid instant
    period_ns: int
    raw: np.ndarray  # NaN where lost
    present: np.ndarray  # bool: a sample was received
    block_size: int
    last_seq: int = -1  # the highest seq placed


class AssemblyError(ValueError):
    """A topic's blocks cannot be placed on a grid. ``flags`` are the quality flags
    found before the failure."""

    def __init__(self, message: str, flags: tuple[QualityFlag, ...]) -> None:
        super().__init__(message)
        self.flags = flags


def assemble_topic(
    topic: str, blk: Blocks, start_ns_hint: int
) -> tuple[Series | None, list[QualityFlag]]:
    """Sort blocks by seq, drop repeats and conflicting copies, place samples on the
    topic's grid, flag what was dropped and what is missing.

    Returns the series (None if the topic has no block) and its flags, in the order
    ``duplicate_blocks``, ``conflicting_blocks``, ``timing``, ``lost_blocks``.
    ``start_ns_hint`` is only used for flag times (trial time zero). Raises
    :class:`AssemblyError` (a ValueError carrying the flags found before it) if the
    blocks cannot be placed.
    """
    if blk.seq.size == 0:
        return None, []
    flags: list[QualityFlag] = []
    try:
        kept, conflicting, repeat_flags = drop_repeated_blocks(topic, blk, start_ns_hint)
        flags += repeat_flags
        if kept.seq.size == 0:
            raise ValueError("no block left once the conflicting copies are dropped")
        placed = place_on_grid(topic, kept, blk.values, start_ns_hint)
        flags += placed.flags
        flags += lost_block_flags(topic, placed, conflicting, start_ns_hint)
    except ValueError as exc:
        raise AssemblyError(str(exc), tuple(flags)) from None
    series = Series(
        topic,
        placed.t0_ns,
        placed.period_ns,
        placed.raw,
        placed.present,
        int(np.median(placed.blocks.count)),
        int(placed.blocks.seq[-1]),
    )
    return series, flags


def _span(t_s: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    where = np.nonzero(mask)[0]
    return float(t_s[where[0]]), float(t_s[where[-1]])


def _held_runs(raw: np.ndarray, value: float, min_run: int) -> np.ndarray:
    """Samples in runs of at least ``min_run`` consecutive samples equal to ``value``."""
    at = raw == value
    if at.sum() < min_run:
        return np.zeros(raw.size, dtype=bool)
    edges = np.diff(np.concatenate(([0], at.view(np.int8), [0])))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    out = np.zeros(raw.size, dtype=bool)
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
        if b - a >= min_run:
            out[a:b] = True
    return out


def saturated(raw: np.ndarray, info: ChannelInfo) -> tuple[np.ndarray, str]:
    """Which DAQ samples (volts) are saturated (module docstring), and how it reads
    in the ``clipped`` flag."""
    assert info.range_v is not None
    rng = info.range_v
    bits = adc_bits(info)
    parts: list[str] = []
    if bits is not None:
        lo, hi = adc_code_limits_v(rng, bits)
        half = 0.5 * adc_lsb_v(rng, bits)
        top, bottom = raw >= hi - half, raw <= lo + half  # NaN compares False
        for n, what, v in ((top.sum(), "top", hi), (bottom.sum(), "bottom", lo)):
            if n:
                parts.append(f"{n} at the {what} code {v:.6g} V")
        return top | bottom, ", ".join(parts) + f" ({bits}-bit ADC over +-{rng:g} V)"
    full = np.abs(raw) >= rng * CLIP_FRACTION
    if full.any():
        parts.append(f"{int(full.sum())} at full scale +-{rng:g} V")
    out = full
    finite = raw[np.isfinite(raw)]
    if finite.size and finite.max() > finite.min():
        for value, what in ((float(finite.max()), "maximum"), (float(finite.min()), "minimum")):
            if abs(value) < HELD_MIN_FRACTION * rng:
                continue
            held = _held_runs(raw, value, HELD_RUN_SAMPLES) & ~full
            if held.any():
                parts.append(
                    f"{int(held.sum())} held at {value:.6g} V, the channel's {what}, in runs "
                    f"of >= {HELD_RUN_SAMPLES} samples (no adc_bits: saturation taken)"
                )
                out = out | held
    return out, "; ".join(parts)


def to_channel(
    s: Series, info: ChannelInfo, start_ns: int, t_s: np.ndarray | None = None
) -> tuple[Channel, np.ndarray, list[QualityFlag]]:
    """The topic's SI values at its own instants (trial time), with ``nonfinite`` and
    (DAQ) ``clipped`` flags. Also returns the instants in integer ns from time zero.
    ``t_s``: those instants in s computed already (another topic's on the same grid:
    used, not computed again). The SI values are computed in one new array, in place."""
    topic = s.topic
    flags: list[QualityFlag] = []
    raw = s.raw
    finite = np.isfinite(raw)
    nonfinite = s.present & ~finite
    is_daq = topic.startswith(DAQ_PREFIX)
    if is_daq:
        assert info.sensitivity is not None and info.offset_v is not None
        clipped, how = saturated(raw, info)
    else:
        clipped = np.zeros(raw.size, dtype=bool)
    own_rel_ns = s.t0_ns - start_ns + np.arange(s.raw.size, dtype=np.int64) * s.period_ns
    own_t = own_rel_ns * 1e-9 if t_s is None else t_s
    if nonfinite.any():
        a, b = _span(own_t, nonfinite)
        flags.append(QualityFlag(FlagKind.NONFINITE, topic, a, b, count=int(nonfinite.sum())))
    if is_daq and clipped.any():
        a, b = _span(own_t, clipped)
        flags.append(
            QualityFlag(FlagKind.CLIPPED, topic, a, b, count=int(clipped.sum()), detail=how)
        )
    factor = UNIT_TO_SI.get(info.unit, 1.0)
    if is_daq:
        assert info.sensitivity is not None and info.offset_v is not None
        # (volts - offset_v) sensitivity
        values_si = si_samples(raw, info.offset_v, info.sensitivity * factor)
    else:
        values_si = si_samples(raw, 0.0, factor)
    valid = finite & ~clipped
    values_si[~finite] = np.nan
    return Channel(info=info, t_s=own_t, values_si=values_si, valid=valid), own_rel_ns, flags


#: Samples converted at a time by :func:`si_samples` (its float64 scratch: 8 MB).
SI_BLOCK = 1 << 20


def si_samples(raw: np.ndarray, offset: float, scale: float) -> np.ndarray:
    """``(raw - offset) * scale`` computed in float64 and stored in
    :data:`~pipeline.data.SAMPLE_DTYPE`, a block at a time (no float64 copy of a long
    run's channel; docs/long-runs.md)."""
    out = np.empty(raw.size, dtype=SAMPLE_DTYPE)
    for a in range(0, raw.size, SI_BLOCK):
        b = raw[a : a + SI_BLOCK] - offset
        if scale != 1.0:
            b *= scale
        out[a : a + SI_BLOCK] = b
    return out
