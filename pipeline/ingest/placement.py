"""Block placement: one topic's decoded blocks -> its samples on the topic's grid.

In order (docs/raw-format.md, "How the ingest reads it", step 4, has each rule and
its flag): **repeats** (a seq resent with the same content keeps its first copy, one
with different contents loses every copy); **the grid** (the most common period and
phase; a block off it is dropped); **timestamps against seqs** (when consecutive seqs
are not contiguous in time, chains of contiguous seqs are placed longest first, and a
block that would overwrite placed samples or break seq order is dropped with a
``timing`` flag: nothing valid is ever overwritten; a forward clock jump that later
blocks confirm is kept and flagged); **lost blocks** (missing seqs are NaN on the grid,
flag ``lost_blocks``). Lost blocks at the very end of a topic cannot be seen from seqs
(:mod:`~pipeline.ingest.trial` compares the topic's end with the other DAQ channels').
"""

from __future__ import annotations

import bisect
from collections import Counter
from dataclasses import dataclass

import numpy as np

from pipeline.data import FlagKind, QualityFlag
from pipeline.ingest.decode import Blocks

#: Causes of a dropped block, as the ``timing`` flag names them.
CAUSE_OVERLAP = "overlap"
CAUSE_PERIOD = "wrong period_ns"
CAUSE_GRID = "off the grid"
CAUSE_ORDER = "out of seq order"


@dataclass(frozen=True)
class Kept:
    """The blocks kept (one per seq), in seq order."""

    order: np.ndarray  # index of each kept block in file order
    seq: np.ndarray
    t0_ns: np.ndarray
    period_ns: np.ndarray
    count: np.ndarray
    start: np.ndarray  # index of each kept block's first value in Blocks.values

    def subset(self, sel: np.ndarray) -> Kept:
        return Kept(
            self.order[sel],
            self.seq[sel],
            self.t0_ns[sel],
            self.period_ns[sel],
            self.count[sel],
            self.start[sel],
        )


@dataclass(frozen=True)
class Placed:
    """Samples on the topic's grid ``T0 + i P``, the blocks placed (seq order) and the
    seqs received but not placed (seq -> why)."""

    period_ns: int  # P
    t0_ns: int  # T0
    raw: np.ndarray
    present: np.ndarray
    blocks: Kept
    dropped: dict[int, str]
    flags: tuple[QualityFlag, ...]  # timing


def fmt_seqs(seqs: np.ndarray | list[int], limit: int = 5) -> str:
    """``"3, 4, 9"``; ranges of consecutive seqs as ``a-b``; at most ``limit`` items."""
    vals = sorted(int(x) for x in seqs)
    runs: list[tuple[int, int]] = []
    for v in vals:
        if runs and v == runs[-1][1] + 1:
            runs[-1] = (runs[-1][0], v)
        else:
            runs.append((v, v))
    items = [seq_range(a, b) for a, b in runs]
    return ", ".join(items[:limit]) + (", ..." if len(items) > limit else "")


def seq_range(a: int, b: int) -> str:
    """Block sequence numbers ``a`` to ``b`` as text (``"7"`` or ``"7-9"``)."""
    return str(a) if a == b else f"{a}-{b}"


def _same_block(blk: Blocks, starts: np.ndarray, i: int, j: int) -> bool:
    """Blocks ``i`` and ``j`` (file order) have the same t0, period and values."""
    if (blk.t0_ns[i], blk.period_ns[i], blk.count[i]) != (
        blk.t0_ns[j],
        blk.period_ns[j],
        blk.count[j],
    ):
        return False
    c = int(blk.count[i])
    a = blk.values[starts[i] : starts[i] + c]
    b = blk.values[starts[j] : starts[j] + c]
    return bool(np.array_equal(a.view(np.int64), b.view(np.int64)))  # bit for bit


def drop_repeated_blocks(
    topic: str, blk: Blocks, start_ns_hint: int
) -> tuple[Kept, frozenset[int], list[QualityFlag]]:
    """Sort the blocks by seq; keep the first of each seq received identically more
    than once (``duplicate_blocks``); drop every copy of a seq received with different
    contents (``conflicting_blocks``). Returns the blocks kept, the conflicting seqs
    and the flags."""
    starts = np.zeros(blk.count.size, dtype=np.int64)
    np.cumsum(blk.count[:-1], out=starts[1:])
    order = np.argsort(blk.seq, kind="stable")
    seq = blk.seq[order]
    first = np.ones(seq.size, dtype=bool)
    first[1:] = seq[1:] != seq[:-1]
    flags: list[QualityFlag] = []
    conflicting: set[int] = set()
    resent: list[int] = []
    n_resent = 0
    head = 0
    for k in range(1, seq.size):
        if first[k]:
            head = k
            continue
        if _same_block(blk, starts, int(order[head]), int(order[k])):
            resent.append(int(seq[k]))
            n_resent += int(blk.count[order[k]])
        else:
            conflicting.add(int(seq[k]))
    if resent:
        flags.append(
            QualityFlag(
                FlagKind.DUPLICATE_BLOCKS,
                topic,
                count=n_resent,
                detail=f"{len(resent)} repeated seq ({fmt_seqs(resent)}) with identical "
                "contents; first kept",
            )
        )
    keep = first & ~np.isin(seq, list(conflicting))
    if conflicting:
        flags.append(_conflict_flag(topic, blk, order, seq, conflicting, start_ns_hint))
    o = order[keep]
    kept = Kept(o, seq[keep], blk.t0_ns[o], blk.period_ns[o], blk.count[o], starts[o])
    return kept, frozenset(conflicting), flags


def _conflict_flag(
    topic: str,
    blk: Blocks,
    order: np.ndarray,
    seq: np.ndarray,
    conflicting: set[int],
    start_ns_hint: int,
) -> QualityFlag:
    """``conflicting_blocks``: the seqs, the span their copies claim, their samples."""
    sel = order[np.isin(seq, list(conflicting))]
    t0, per, cnt = blk.t0_ns[sel], blk.period_ns[sel], blk.count[sel]
    a = int(t0.min())
    b = int((t0 + np.maximum(cnt - 1, 0) * per).max())
    first_copies = int(sum(int(blk.count[order[np.searchsorted(seq, s)]]) for s in conflicting))
    return QualityFlag(
        FlagKind.CONFLICTING_BLOCKS,
        topic,
        (a - start_ns_hint) * 1e-9,
        (b - start_ns_hint) * 1e-9,
        count=first_copies,
        detail=f"seq {fmt_seqs(sorted(conflicting))} received {sel.size} times with "
        "different contents; every copy dropped",
    )


# --------------------------------------------------------------------- placement


@dataclass(frozen=True)
class _Grid:
    """The topic's period and phase, and each kept block's grid index (or why not)."""

    P: int
    phase: int
    g: np.ndarray  # grid index of each block's first sample ((t0 - phase) // P)
    ok: np.ndarray  # on the grid at period P
    why: dict[int, tuple[str, str]]  # kept index -> (cause, what), for blocks off it


def _grid_of(k: Kept) -> _Grid:
    per, t0 = k.period_ns, k.t0_ns
    if (per <= 0).any():
        raise ValueError(f"period_ns <= 0 in blocks {fmt_seqs(k.seq[per <= 0])}")
    P = int(Counter(per.tolist()).most_common(1)[0][0])
    at_p = per == P
    phase = int(Counter((t0[at_p] % P).tolist()).most_common(1)[0][0])
    on = at_p & ((t0 - phase) % P == 0)
    why: dict[int, tuple[str, str]] = {}
    for i in np.nonzero(~on)[0].tolist():
        if per[i] != P:
            why[i] = (CAUSE_PERIOD, f"period_ns {int(per[i])}, not the topic's {P}")
        else:
            off = int((t0[i] - phase) % P)
            why[i] = (CAUSE_GRID, f"t0_ns {off} ns past the topic's {P} ns grid")
    return _Grid(P, phase, (t0 - phase) // P, on, why)


def _regular(k: Kept, gr: _Grid) -> bool:
    """Every block on the grid, consecutive seqs contiguous, no block earlier than the
    end of the one before it."""
    if not gr.ok.all():
        return False
    end = gr.g[:-1] + k.count[:-1]
    nxt = gr.g[1:]
    consecutive = k.seq[1:] == k.seq[:-1] + 1
    return bool(np.all(np.where(consecutive, nxt == end, nxt >= end)))


def _chains(k: Kept, gr: _Grid, idx: np.ndarray) -> list[np.ndarray]:
    """``idx`` (on-grid kept blocks, seq order) cut into chains of consecutive seqs
    contiguous in time, longest (in samples) first, then by seq."""
    chains: list[list[int]] = []
    for i in idx.tolist():
        if chains:
            j = chains[-1][-1]
            if k.seq[i] == k.seq[j] + 1 and gr.g[i] == gr.g[j] + k.count[j]:
                chains[-1].append(i)
                continue
        chains.append([i])
    arrays = [np.array(c, dtype=np.int64) for c in chains]
    arrays.sort(key=lambda c: (-int(k.count[c].sum()), int(k.seq[c[0]])))
    return arrays


class _Occupied:
    """Placed blocks, kept sorted by seq; they are then sorted by grid index too (and,
    being disjoint, by their ends)."""

    def __init__(self) -> None:
        self.seq: list[int] = []
        self.a: list[int] = []  # first grid index
        self.b: list[int] = []  # one past the last

    def conflict(self, seq: int, a: int, b: int) -> tuple[str, list[int]] | None:
        """Why ``[a, b)`` cannot go in at ``seq`` (cause, seqs it clashes with), or None
        (always for an empty block: it has no sample to misplace)."""
        if a == b:
            return None
        lo, hi = bisect.bisect_right(self.b, a), bisect.bisect_left(self.a, b)
        if lo < hi:
            return CAUSE_OVERLAP, self.seq[lo:hi]
        i = bisect.bisect_left(self.seq, seq)
        if i > 0 and a < self.b[i - 1]:
            return CAUSE_ORDER, [self.seq[i - 1]]
        if i < len(self.seq) and b > self.a[i]:
            return CAUSE_ORDER, [self.seq[i]]
        return None

    def add(self, seq: int, a: int, b: int) -> None:
        i = bisect.bisect_left(self.seq, seq)
        self.seq.insert(i, seq)
        self.a.insert(i, a)
        self.b.insert(i, b)


def _jump_ns(k: Kept, i: int) -> int | None:
    """How far block ``i``'s t0 lies from the end of the block of the seq before it
    (None if that seq was not received)."""
    if i == 0 or k.seq[i - 1] != k.seq[i] - 1:
        return None
    return int(k.t0_ns[i] - (k.t0_ns[i - 1] + k.count[i - 1] * k.period_ns[i - 1]))


#: Why a block was dropped: (cause, what it says), e.g. ("overlap", "overlaps seq 99-100").
_Why = tuple[str, str]


def _place_chains(k: Kept, gr: _Grid) -> tuple[np.ndarray, dict[int, _Why]]:
    """The kept indices placed (seq order) and why the others were not (index -> why)."""
    why = dict(gr.why)
    occ = _Occupied()
    placed: list[int] = []
    for chain in _chains(k, gr, np.nonzero(gr.ok)[0]):
        for i in chain.tolist():
            a = int(gr.g[i])
            b = a + int(k.count[i])
            clash = occ.conflict(int(k.seq[i]), a, b)
            if clash is None:
                if b > a:
                    occ.add(int(k.seq[i]), a, b)
                placed.append(i)
            else:
                cause, seqs = clash
                what = "its samples land on" if cause == CAUSE_OVERLAP else "it lies beyond"
                why[i] = (cause, f"{what} seq {fmt_seqs(seqs)}")
    return np.array(sorted(placed), dtype=np.int64), why


def _dropped_groups(k: Kept, why: dict[int, _Why]) -> list[list[int]]:
    """Dropped blocks grouped into runs of consecutive seqs with one cause."""
    groups: list[list[int]] = []
    for i in sorted(why):
        if groups:
            j = groups[-1][-1]
            if k.seq[i] == k.seq[j] + 1 and why[i][0] == why[j][0]:
                groups[-1].append(i)
                continue
        groups.append([i])
    return groups


def _timing_flags(
    topic: str, k: Kept, why: dict[int, _Why], placed: Kept, P: int, start_ns_hint: int
) -> list[QualityFlag]:
    """A ``timing`` flag per run of dropped blocks (seqs, claimed span, cause, how far
    the first one's t0 jumped), and one per forward jump between consecutive placed
    seqs (the span without data)."""
    rel = lambda t_ns: float(t_ns - start_ns_hint) * 1e-9  # noqa: E731
    flags: list[QualityFlag] = []
    for grp in _dropped_groups(k, why):
        i, j = grp[0], grp[-1]
        t_a = int(k.t0_ns[i])
        t_b = int(k.t0_ns[j] + max(int(k.count[j]) - 1, 0) * k.period_ns[j])
        cause, what = why[i]
        if len(grp) > 1 and cause == CAUSE_OVERLAP:
            what = "their samples land on samples placed already"
        jump = _jump_ns(k, i)
        jumped = f"; t0_ns jumps {jump * 1e-9:+.6f} s from seq {int(k.seq[i]) - 1}" if jump else ""
        n_blocks = "block" if len(grp) == 1 else f"{len(grp)} blocks"
        flags.append(
            QualityFlag(
                FlagKind.TIMING,
                topic,
                rel(t_a),
                rel(max(t_a, t_b)),
                count=int(k.count[grp].sum()),
                detail=f"seq {seq_range(int(k.seq[i]), int(k.seq[j]))} {cause}: {what}{jumped}; "
                f"{n_blocks} dropped, span lost",
            )
        )
    end = placed.t0_ns[:-1] + placed.count[:-1] * P
    gap = placed.t0_ns[1:] - end
    topic_end = int(placed.t0_ns[-1] + (placed.count[-1] - 1) * P)
    for g in np.nonzero((placed.seq[1:] == placed.seq[:-1] + 1) & (gap > 0))[0].tolist():
        a, b = int(end[g]), int(placed.t0_ns[g + 1])
        s_prev, s_next = int(placed.seq[g]), int(placed.seq[g + 1])
        n_after = int(placed.count[g + 1 :].sum())
        flags.append(
            QualityFlag(
                FlagKind.TIMING,
                topic,
                rel(a),
                rel(topic_end),
                count=n_after,
                detail=f"seq {s_next}: t0_ns jumps {(b - a) * 1e-9:+.6f} s from seq {s_prev} "
                f"with no seq missing: {(b - a) // P} samples without data, and the {n_after} "
                f"samples from seq {s_next} on rest on the jumped clock",
            )
        )
    return flags


def place_on_grid(topic: str, k: Kept, values: np.ndarray, start_ns_hint: int) -> Placed:
    """Place the kept blocks' samples on the topic's grid (module docstring, steps 2-3);
    raises :class:`ValueError` on a period <= 0."""
    gr = _grid_of(k)
    P, cnt, st = gr.P, k.count, k.start
    if _regular(k, gr):
        sel = np.arange(k.seq.size)
        why: dict[int, _Why] = {}
    else:
        sel, why = _place_chains(k, gr)
    blocks = k.subset(sel)
    g = gr.g[sel]
    g0 = int(g.min())
    T0 = gr.phase + g0 * P
    bidx = g - g0
    n = int((bidx + cnt[sel]).max())
    dropped = {int(k.seq[i]): w[0] for i, w in why.items()}
    flags = tuple(_timing_flags(topic, k, why, blocks, P, start_ns_hint))
    if n == values.size and not why and (k.order == np.arange(k.order.size)).all():
        # every block, in file order, without gaps: the values are the grid
        return Placed(P, T0, values, np.ones(n, dtype=bool), blocks, dropped, flags)
    raw = np.full(n, np.nan)
    present = np.zeros(n, dtype=bool)
    for b0, c, s0 in zip(bidx.tolist(), cnt[sel].tolist(), st[sel].tolist(), strict=True):
        raw[b0 : b0 + c] = values[s0 : s0 + c]
        present[b0 : b0 + c] = True
    return Placed(P, T0, raw, present, blocks, dropped, flags)


def lost_block_flags(
    topic: str,
    placed: Placed,
    conflicting: frozenset[int],
    start_ns_hint: int,
) -> list[QualityFlag]:
    """Missing seqs between placed blocks, and before the first one, naming the seqs
    and, for those received but not placed, why."""
    rel = lambda t_ns: float(t_ns - start_ns_hint) * 1e-9  # noqa: E731
    k, P, T0 = placed.blocks, placed.period_ns, placed.t0_ns
    seq, t0, cnt = k.seq, k.t0_ns, k.count
    flags: list[QualityFlag] = []

    def detail(a: int, b: int, suffix: str = "") -> str:
        text = f"seq {seq_range(a, b)}{suffix}"
        dropped = [s for s in range(a, b + 1) if s in placed.dropped]
        clashing = [s for s in range(a, b + 1) if s in conflicting]
        if dropped:
            causes = sorted({placed.dropped[s] for s in dropped})
            text += f"; seq {fmt_seqs(dropped)} received but dropped ({', '.join(causes)})"
        if clashing:
            text += f"; seq {fmt_seqs(clashing)} received with conflicting contents"
        return text

    for g in np.nonzero(np.diff(seq) > 1)[0].tolist():
        a_ns, b_ns = int(t0[g] + cnt[g] * P), int(t0[g + 1])
        s_a, s_b = int(seq[g]) + 1, int(seq[g + 1]) - 1
        flags.append(
            QualityFlag(
                FlagKind.LOST_BLOCKS,
                topic,
                rel(a_ns),
                rel(max(b_ns, a_ns)),
                count=max(b_ns - a_ns, 0) // P,
                detail=detail(s_a, s_b),
            )
        )
    if seq[0] > 0:
        bs = int(np.median(cnt))
        flags.append(
            QualityFlag(
                FlagKind.LOST_BLOCKS,
                topic,
                rel(T0 - int(seq[0]) * bs * P),
                rel(T0),
                count=int(seq[0]) * bs,
                detail=detail(0, int(seq[0]) - 1, " before the first block"),
            )
        )
    return flags
