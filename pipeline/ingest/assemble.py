"""Assembly: one topic's decoded blocks -> its samples on its own grid -> SI values.

Blocks are sorted by ``seq``; repeated seqs are dropped, the first kept (flag
``duplicate_blocks``); missing seqs are lost blocks, NaN on the grid (flag
``lost_blocks <topic> at a-b s``; lost blocks at the very end of a topic cannot be seen
from seqs); blocks that overlap or lie off the topic's grid are placed sample by sample
(flag ``timing``). Then :func:`to_channel` converts the raw values to SI: DAQ volts to
engineering units, ``(volts - offset_v) sensitivity``, then to SI with
:data:`pipeline.data.UNIT_TO_SI` (controller and table topics are already in
engineering units); non-finite samples (flag ``nonfinite``) and DAQ samples at full
scale, ``|volts| >= range_v (1 - 1e-9)`` (flag ``clipped``), are not valid.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from pipeline.data import UNIT_TO_SI, Channel, ChannelInfo, QualityFlag
from pipeline.formats.raw import DAQ_PREFIX
from pipeline.ingest.decode import Blocks

#: A sample at or beyond this fraction of ``range_v`` is at full scale (clipped).
CLIP_FRACTION = 1.0 - 1e-9


@dataclass(frozen=True)
class Series:
    """One topic on its own grid (lab clock ns), raw values (volts for DAQ)."""

    topic: str
    t0_ns: int  # first grid instant
    period_ns: int
    raw: np.ndarray  # NaN where lost
    present: np.ndarray  # bool: a sample was received
    block_size: int


class AssemblyError(ValueError):
    """A topic's blocks cannot be placed on a grid. ``flags`` are the quality flags
    found before the failure."""

    def __init__(self, message: str, flags: tuple[QualityFlag, ...]) -> None:
        super().__init__(message)
        self.flags = flags


@dataclass(frozen=True)
class _Kept:
    """The blocks kept (one per seq), in seq order."""

    order: np.ndarray  # index of each kept block in file order
    seq: np.ndarray
    t0_ns: np.ndarray
    period_ns: np.ndarray
    count: np.ndarray
    start: np.ndarray  # index of each kept block's first value in Blocks.values


@dataclass(frozen=True)
class _Placed:
    """Samples on the topic's grid ``T0 + i P``."""

    period_ns: int  # P
    t0_ns: int  # T0
    raw: np.ndarray
    present: np.ndarray
    timing: QualityFlag | None


def _fmt_seqs(seqs: np.ndarray, limit: int = 5) -> str:
    s = ", ".join(str(int(x)) for x in seqs[:limit])
    return s + (", ..." if seqs.size > limit else "")


def _seq_range(a: int, b: int) -> str:
    return str(a) if a == b else f"{a}-{b}"


def _drop_repeated_blocks(topic: str, blk: Blocks) -> tuple[_Kept, QualityFlag | None]:
    """Sort the blocks by seq and keep the first of each seq."""
    starts = np.zeros(blk.count.size, dtype=np.int64)
    np.cumsum(blk.count[:-1], out=starts[1:])
    order = np.argsort(blk.seq, kind="stable")
    seq = blk.seq[order]
    keep = np.ones(seq.size, dtype=bool)
    keep[1:] = seq[1:] != seq[:-1]
    flag = None
    if not keep.all():
        dup = seq[~keep]
        flag = QualityFlag(
            "duplicate_blocks",
            topic,
            count=int(blk.count[order][~keep].sum()),
            detail=f"{dup.size} repeated seq ({_fmt_seqs(dup)}); first kept",
        )
    order = order[keep]
    kept = _Kept(
        order=order,
        seq=seq[keep],
        t0_ns=blk.t0_ns[order],
        period_ns=blk.period_ns[order],
        count=blk.count[order],
        start=starts[order],
    )
    return kept, flag


def _place_on_grid(topic: str, k: _Kept, values: np.ndarray) -> _Placed:
    """Place the kept blocks' samples on the grid of the most common period, starting
    at the earliest block; raises :class:`ValueError` on a period <= 0."""
    t0, per, cnt, st = k.t0_ns, k.period_ns, k.count, k.start
    if (per <= 0).any():
        raise ValueError(f"period_ns <= 0 in blocks {_fmt_seqs(k.seq[per <= 0])}")
    P = int(Counter(per.tolist()).most_common(1)[0][0])
    T0 = int(t0.min())
    d = t0 - T0
    bidx = d // P  # grid index of each block's first sample
    regular = bool((per == P).all() and not (d % P).any())
    if regular and (bidx[1:] >= bidx[:-1] + cnt[:-1]).all():
        n = int(bidx[-1] + cnt[-1])
        if n == values.size and (k.order == np.arange(k.order.size)).all():  # all, in order
            return _Placed(P, T0, values, np.ones(n, dtype=bool), None)
        raw = np.full(n, np.nan)
        present = np.zeros(n, dtype=bool)
        for b0, c, s0 in zip(bidx.tolist(), cnt.tolist(), st.tolist(), strict=True):
            raw[b0 : b0 + c] = values[s0 : s0 + c]
            present[b0 : b0 + c] = True
        return _Placed(P, T0, raw, present, None)
    # irregular blocks: place sample by sample
    total = int(cnt.sum())
    csum = np.concatenate(([0], np.cumsum(cnt)[:-1]))
    within = np.arange(total, dtype=np.int64) - np.repeat(csum, cnt)
    src = np.repeat(st, cnt) + within
    ds = np.repeat(t0, cnt) + within * np.repeat(per, cnt) - T0
    off_grid = (ds % P) != 0
    idx = ds // P
    timing = QualityFlag(
        "timing",
        topic,
        count=int(off_grid.sum()),
        detail=f"blocks overlap, or have period_ns other than {P}, or lie "
        "off the grid; off-grid samples dropped, later samples win",
    )
    ok = ~off_grid
    n = int(idx[ok].max()) + 1 if ok.any() else 0
    raw = np.full(n, np.nan)
    present = np.zeros(n, dtype=bool)
    raw[idx[ok]] = values[src[ok]]
    present[idx[ok]] = True
    return _Placed(P, T0, raw, present, timing)


def _lost_block_flags(
    topic: str, k: _Kept, P: int, T0: int, start_ns_hint: int
) -> list[QualityFlag]:
    """Missing seqs between received blocks, and before the first one."""
    rel = lambda t_ns: float(t_ns - start_ns_hint) * 1e-9  # noqa: E731
    seq, t0, per, cnt = k.seq, k.t0_ns, k.period_ns, k.count
    flags: list[QualityFlag] = []
    gaps = np.nonzero(np.diff(seq) > 1)[0]
    for g in gaps:
        end_prev = int(t0[g] + (cnt[g] - 1) * per[g])  # last sample of the block before
        a_ns, b_ns = end_prev + P, int(t0[g + 1])
        flags.append(
            QualityFlag(
                "lost_blocks",
                topic,
                rel(a_ns),
                rel(b_ns),
                count=(b_ns - a_ns) // P,
                detail=f"seq {_seq_range(int(seq[g]) + 1, int(seq[g + 1]) - 1)}",
            )
        )
    if seq[0] > 0:
        bs = int(np.median(cnt))
        flags.append(
            QualityFlag(
                "lost_blocks",
                topic,
                rel(T0 - int(seq[0]) * bs * P),
                rel(T0),
                count=int(seq[0]) * bs,
                detail=f"seq {_seq_range(0, int(seq[0]) - 1)} before the first block",
            )
        )
    return flags


def assemble_topic(
    topic: str, blk: Blocks, start_ns_hint: int
) -> tuple[Series | None, list[QualityFlag]]:
    """Sort blocks by seq, drop duplicates, place samples on the topic's grid, flag gaps.

    Returns the series (None if the topic has no block) and its flags, in the order
    ``duplicate_blocks``, ``timing``, ``lost_blocks``. ``start_ns_hint`` is only used
    for flag times (trial time zero). Raises :class:`AssemblyError` (a ValueError
    carrying the flags found before it) if the blocks cannot be placed.
    """
    if blk.seq.size == 0:
        return None, []
    flags: list[QualityFlag] = []
    try:
        kept, repeated = _drop_repeated_blocks(topic, blk)
        if repeated is not None:
            flags.append(repeated)
        placed = _place_on_grid(topic, kept, blk.values)
        if placed.timing is not None:
            flags.append(placed.timing)
        P, T0 = placed.period_ns, placed.t0_ns
        flags += _lost_block_flags(topic, kept, P, T0, start_ns_hint)
    except ValueError as exc:
        raise AssemblyError(str(exc), tuple(flags)) from None
    series = Series(topic, T0, P, placed.raw, placed.present, int(np.median(kept.count)))
    return series, flags


def _span(t_s: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    where = np.nonzero(mask)[0]
    return float(t_s[where[0]]), float(t_s[where[-1]])


def to_channel(
    s: Series, info: ChannelInfo, start_ns: int
) -> tuple[Channel, np.ndarray, list[QualityFlag]]:
    """The topic's SI values at its own instants (trial time), with ``nonfinite`` and
    (DAQ) ``clipped`` flags. Also returns the instants in integer ns from time zero."""
    topic = s.topic
    flags: list[QualityFlag] = []
    own_rel_ns = s.t0_ns - start_ns + np.arange(s.raw.size, dtype=np.int64) * s.period_ns
    own_t = own_rel_ns * 1e-9
    raw = s.raw
    finite = np.isfinite(raw)
    nonfinite = s.present & ~finite
    if nonfinite.any():
        a, b = _span(own_t, nonfinite)
        flags.append(QualityFlag("nonfinite", topic, a, b, count=int(nonfinite.sum())))
    if topic.startswith(DAQ_PREFIX):
        assert info.range_v is not None and info.sensitivity is not None
        assert info.offset_v is not None
        clipped = np.abs(raw) >= info.range_v * CLIP_FRACTION  # NaN compares False
        if clipped.any():
            a, b = _span(own_t, clipped)
            flags.append(
                QualityFlag(
                    "clipped",
                    topic,
                    a,
                    b,
                    count=int(clipped.sum()),
                    detail=f"at full scale +-{info.range_v:g} V",
                )
            )
        eng = (raw - info.offset_v) * info.sensitivity
    else:
        clipped = np.zeros(raw.size, dtype=bool)
        eng = raw
    factor = UNIT_TO_SI.get(info.unit, 1.0)
    values_si = eng * factor if factor != 1.0 else eng.copy()
    valid = finite & ~clipped
    values_si[~finite] = np.nan
    return Channel(info=info, t_s=own_t, values_si=values_si, valid=valid), own_rel_ns, flags
