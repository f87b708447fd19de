"""Sample-block decoding: protobuf ``SampleBlock`` and JSON blocks, and JSON events.

Protobuf blocks are decoded by hand: varints for fields 1-3, field 4 packed doubles
read with :func:`numpy.frombuffer`; unpacked doubles, unknown fields and any field
order are accepted. All of a topic's blocks are first decoded at once, field by field
across messages; anything that vectorised decoder does not handle falls back to
:func:`decode_sample_block_pb`, message by message. JSON blocks are read with
:func:`json.loads`. The encoding is the channel's message encoding (:data:`DECODERS`).
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.data import FlagKind, QualityFlag
from pipeline.formats.raw import ENCODING_JSON, ENCODING_PROTOBUF, EVENTS_TOPIC
from pipeline.ingest.framing import Payloads


@dataclass(frozen=True)
class Blocks:
    """The decoded blocks of one topic, in file order."""

    t0_ns: np.ndarray  # int64
    period_ns: np.ndarray  # int64
    seq: np.ndarray  # int64
    count: np.ndarray  # int64
    values: np.ndarray  # float64, all blocks concatenated in file order
    bad: tuple[tuple[int, str], ...]  # (log_time, reason) of blocks that failed to decode


_I64 = 1 << 63
_U64 = 1 << 64


def decode_sample_block_pb(buf: bytes) -> tuple[int, int, int, list[bytes]]:
    """Decode one protobuf ``SampleBlock`` by hand.

    Returns ``(t0_ns, period_ns, seq, value_segments)`` where the segments are raw
    little-endian doubles (concatenate and :func:`numpy.frombuffer`). Raises
    :class:`ValueError` (or :class:`IndexError` on a cut message) if malformed.
    """
    t0 = per = seq = 0
    segs: list[bytes] = []
    pos = 0
    n = len(buf)
    while pos < n:
        tag = buf[pos]
        pos += 1
        if tag & 0x80:  # multi-byte tag (field number >= 16): unknown field
            shift = 7
            tag &= 0x7F
            while True:
                c = buf[pos]
                pos += 1
                tag |= (c & 0x7F) << shift
                if c < 0x80:
                    break
                shift += 7
        wt = tag & 7
        fn = tag >> 3
        if wt == 0:
            v = 0
            shift = 0
            while True:
                c = buf[pos]
                pos += 1
                v |= (c & 0x7F) << shift
                if c < 0x80:
                    break
                shift += 7
            if fn == 1:
                t0 = v - _U64 if v >= _I64 else v
            elif fn == 2:
                per = v - _U64 if v >= _I64 else v
            elif fn == 3:
                seq = v
        elif wt == 2:
            ln = 0
            shift = 0
            while True:
                c = buf[pos]
                pos += 1
                ln |= (c & 0x7F) << shift
                if c < 0x80:
                    break
                shift += 7
            end = pos + ln
            if end > n:
                raise ValueError("length-delimited field runs past the message end")
            if fn == 4:
                if ln % 8:
                    raise ValueError(f"packed doubles of {ln} bytes (not a multiple of 8)")
                segs.append(buf[pos:end])
            pos = end
        elif wt == 1:
            if pos + 8 > n:
                raise ValueError("fixed64 field runs past the message end")
            if fn == 4:  # an unpacked double
                segs.append(buf[pos : pos + 8])
            pos += 8
        elif wt == 5:
            pos += 4
        else:
            raise ValueError(f"unsupported wire type {wt} (field {fn})")
    if pos != n:
        raise ValueError("message ends inside a field")
    return t0, per, seq, segs


def _varints(buf: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Decode one varint at each ``pos`` of ``buf`` (uint8, padded by >= 10 bytes).
    Returns ``(values uint64, n_bytes)``, or None if a varint is longer than 10 bytes."""
    win = buf[pos[:, None] + np.arange(10)]
    more = win >= 0x80
    if more.all(axis=1).any():
        return None
    last = np.argmax(~more, axis=1)
    keep = np.arange(10) <= last[:, None]
    parts = (win & 0x7F).astype(np.uint64) << (np.arange(10, dtype=np.uint64) * np.uint64(7))
    return np.bitwise_or.reduce(np.where(keep, parts, np.uint64(0)), axis=1), last + 1


def _joined(payloads: Sequence[bytes], pad: int) -> tuple[bytes | bytearray, int, np.ndarray]:
    """The payloads end to end followed by ``pad`` zero bytes, their total size and
    where each ends (one copy for a list; none for :class:`Payloads`, packed already)."""
    if isinstance(payloads, Payloads):
        buf, n, ends = payloads.packed(pad)
        return buf, n, np.array(ends, dtype=np.int64)
    lens = np.fromiter(map(len, payloads), dtype=np.int64, count=len(payloads))
    joined = b"".join([*payloads, bytes(pad)])
    return joined, len(joined) - pad, np.cumsum(lens)


def _strided_runs(start: np.ndarray, length: np.ndarray) -> list[int]:
    """Where the runs of segments ``buf[start:start + length]`` begin, and their count
    last: within a run every segment is as long as the first and as far from the one
    before as the second is from the first, so that a run is one strided view."""
    m = start.size
    new = np.zeros(m, dtype=bool)
    new[:1] = True
    new[1:] = length[1:] != length[:-1]
    if m > 2:
        step = np.diff(start)
        new[2:] |= step[1:] != step[:-1]
    return [*np.flatnonzero(new).tolist(), m]


def _gathered_doubles(buf: np.ndarray, start: np.ndarray, length: np.ndarray) -> np.ndarray:
    """The little-endian doubles in the segments ``buf[start:start + length]`` (bytes,
    multiples of 8), concatenated in order: one strided copy per run of equally long,
    equally spaced segments (a topic's blocks are usually all alike), not one per
    segment."""
    out = np.empty(int(length.sum()), dtype=np.uint8)
    runs = _strided_runs(start, length)
    pos = 0
    for i, j in itertools.pairwise(runs):
        ln, rows = int(length[i]), j - i
        step = int(start[i + 1] - start[i]) if rows > 1 else ln
        view = np.lib.stride_tricks.as_strided(
            buf[int(start[i]) :], shape=(rows, ln), strides=(step, 1), writeable=False
        )
        out[pos : pos + rows * ln].reshape(rows, ln)[...] = view  # no temporary
        pos += rows * ln
    return out.view("<f8").astype(np.float64, copy=False)


def _decode_pb_vectorized(payloads: Sequence[bytes]) -> tuple[np.ndarray, ...] | None:
    """Decode all of a topic's protobuf blocks at once, field by field across messages.

    Handles any field order, omitted (zero) fields and unknown varint or
    length-delimited fields. Returns None (the caller then decodes message by message)
    for anything else: multi-byte tags, fixed-width fields, unpacked or repeated
    ``values`` segments, malformed messages. Returns ``(t0, period, seq, count, values)``.
    """
    joined, n_joined, ends = _joined(payloads, 16)
    starts = np.empty_like(ends)
    starts[:1] = 0
    starts[1:] = ends[:-1]
    return _decode_pb_at(joined, n_joined, starts, ends)


def _decode_pb_at(
    joined: bytes | bytearray,
    n_joined: int,
    starts: np.ndarray,
    ends: np.ndarray,
    *,
    gather: bool = True,
) -> tuple[np.ndarray, ...] | None:
    """:func:`_decode_pb_vectorized` of the messages ``joined[starts:ends]`` (the buffer
    padded by >= 16 bytes beyond ``n_joined``); with ``gather=False`` the values are
    not gathered: ``(t0, period, seq, count, values_start, values_bytes)``."""
    m = starts.size
    pos = starts.copy()
    buf = np.frombuffer(joined, dtype=np.uint8)
    t0 = np.zeros(m, dtype=np.uint64)
    per = np.zeros(m, dtype=np.uint64)
    seq = np.zeros(m, dtype=np.uint64)
    vstart = np.full(m, -1, dtype=np.int64)
    vlen = np.zeros(m, dtype=np.int64)
    targets = {1: t0, 2: per, 3: seq}
    for _ in range(32):
        act = np.nonzero(pos < ends)[0]
        if act.size == 0:
            break
        p = pos[act]
        tag = buf[p]
        if (tag >= 0x80).any():
            return None
        wt = tag & 7
        fn = tag >> 3
        if ((wt != 0) & (wt != 2)).any():
            return None
        dec = _varints(buf, p + 1)
        if dec is None:
            return None
        val, nb = dec
        p = p + 1 + nb
        is0 = wt == 0
        for f, arr in targets.items():
            sel = is0 & (fn == f)
            arr[act[sel]] = val[sel]
        is2 = ~is0
        if is2.any():
            if (val[is2] > np.uint64(n_joined)).any():
                return None
            ln = val.astype(np.int64)
            sel4 = is2 & (fn == 4)
            if (vstart[act[sel4]] >= 0).any():
                return None  # values in several segments
            vstart[act[sel4]] = p[sel4]
            vlen[act[sel4]] = ln[sel4]
            p = np.where(is2, p + ln, p)
        if (p > ends[act]).any():
            return None
        pos[act] = p
    else:
        return None
    if (vlen % 8).any() or seq.max(initial=0) >= np.uint64(_I64):
        return None
    t0i, peri, seqi = t0.view(np.int64), per.view(np.int64), seq.view(np.int64)
    if not gather:
        return t0i, peri, seqi, vlen >> 3, vstart, vlen
    has = np.nonzero(vlen)[0]
    return t0i, peri, seqi, vlen >> 3, _gathered_doubles(buf, vstart[has], vlen[has])


def decode_pb_blocks(log_times: Sequence[int], payloads: Sequence[bytes]) -> Blocks:
    """Decode a topic's protobuf blocks; a block that fails is listed in ``bad``."""
    if payloads:
        fast = _decode_pb_vectorized(payloads)
        if fast is not None:
            t0a, pera, seqa, cnta, values = fast
            return Blocks(t0a, pera, seqa, cnta, values, ())
    return _decode_pb_one_by_one(log_times, payloads)


def decode_pb_topics(
    topics: Sequence[tuple[Sequence[int], Sequence[bytes]]],
) -> list[Blocks] | None:
    """:func:`decode_pb_blocks` of each topic's ``(log_times, payloads)``, all in one
    vectorised pass over the topics' messages joined (a copy of their payloads); None
    when that pass does not handle every message (decode them topic by topic then)."""
    if not topics or not all(payloads for _, payloads in topics):
        return None
    parts, ends, base = [], [], 0
    for _, payloads in topics:
        packed, n, topic_ends = _joined(payloads, 0)
        parts.append(memoryview(packed)[:n])
        ends.append(topic_ends + base)
        base += n
    joined = b"".join([*parts, bytes(16)])
    del parts
    all_ends = np.concatenate(ends)
    starts = np.empty_like(all_ends)
    starts[:1] = 0
    starts[1:] = all_ends[:-1]
    fast = _decode_pb_at(joined, base, starts, all_ends, gather=False)
    if fast is None:
        return None
    t0, per, seq, _, vstart, vlen = fast
    buf = np.frombuffer(joined, dtype=np.uint8)
    out: list[Blocks] = []
    i = 0
    for topic_ends in ends:
        j = i + topic_ends.size
        start, length = vstart[i:j], vlen[i:j]
        has = np.nonzero(length)[0]
        values = _gathered_doubles(buf, start[has], length[has])
        out.append(
            Blocks(t0[i:j].copy(), per[i:j].copy(), seq[i:j].copy(), length >> 3, values, ())
        )
        i = j
    return out


def _decode_pb_one_by_one(log_times: Sequence[int], payloads: Sequence[bytes]) -> Blocks:
    t0s: list[int] = []
    pers: list[int] = []
    seqs: list[int] = []
    counts: list[int] = []
    segs_all: list[bytes] = []
    bad: list[tuple[int, str]] = []
    dec = decode_sample_block_pb
    for lt, buf in zip(log_times, payloads, strict=True):
        try:
            t0, per, seq, segs = dec(buf)
        except (ValueError, IndexError) as exc:
            bad.append((lt, f"protobuf: {exc or 'message cut short'}"))
            continue
        t0s.append(t0)
        pers.append(per)
        seqs.append(seq)
        if len(segs) == 1:
            segs_all.append(segs[0])
            counts.append(len(segs[0]) >> 3)
        else:
            s = b"".join(segs)
            segs_all.append(s)
            counts.append(len(s) >> 3)
    values = np.frombuffer(b"".join(segs_all), dtype="<f8").astype(np.float64, copy=False)
    return _blocks(t0s, pers, seqs, counts, values, bad)


def decode_json_blocks(log_times: Sequence[int], payloads: Sequence[bytes]) -> Blocks:
    """Decode a topic's JSON blocks; a block that fails is listed in ``bad``.
    Raises :class:`ValueError` if the values of the blocks are not all numbers."""
    t0s: list[int] = []
    pers: list[int] = []
    seqs: list[int] = []
    counts: list[int] = []
    vals: list[Any] = []
    bad: list[tuple[int, str]] = []
    for lt, buf in zip(log_times, payloads, strict=True):
        try:
            d = json.loads(buf)
            t0, per, seq, v = d["t0_ns"], d["period_ns"], d["seq"], d["values"]
            if not all(type(x) is int for x in (t0, per, seq)) or not isinstance(v, list):
                raise ValueError("t0_ns, period_ns, seq must be integers and values a list")
        except (ValueError, KeyError, TypeError) as exc:
            bad.append((lt, f"json: {exc}"))
            continue
        t0s.append(t0)
        pers.append(per)
        seqs.append(seq)
        counts.append(len(v))
        vals.extend(v)
    try:
        values = np.array(vals, dtype=np.float64)  # null -> NaN
    except (TypeError, ValueError) as exc:
        raise ValueError(f"json values are not all numbers: {exc}") from None
    return _blocks(t0s, pers, seqs, counts, values, bad)


def _blocks(
    t0s: list[int],
    pers: list[int],
    seqs: list[int],
    counts: list[int],
    values: np.ndarray,
    bad: list[tuple[int, str]],
) -> Blocks:
    if any(s >= _I64 for s in seqs):
        raise ValueError("seq beyond 2**63")
    return Blocks(
        np.array(t0s, dtype=np.int64),
        np.array(pers, dtype=np.int64),
        np.array(seqs, dtype=np.int64),
        np.array(counts, dtype=np.int64),
        values,
        tuple(bad),
    )


DECODERS: dict[str, Callable[[Sequence[int], Sequence[bytes]], Blocks]] = {
    ENCODING_PROTOBUF: decode_pb_blocks,
    ENCODING_JSON: decode_json_blocks,
}


def decode_events(
    messages: Iterable[tuple[Sequence[int], Sequence[bytes]]],
) -> tuple[list[tuple[int, str, str]], list[QualityFlag]]:
    """The ``(log_time, event, text)`` of every JSON event message, sorted by log time,
    and a ``decode_error`` flag for each message that is not a valid event."""
    events_raw: list[tuple[int, str, str]] = []
    flags: list[QualityFlag] = []
    for log_times, payloads in messages:
        for lt, buf in zip(log_times, payloads, strict=True):
            try:
                d = json.loads(buf)
                events_raw.append((lt, str(d["event"]), str(d.get("text", ""))))
            except (ValueError, KeyError, TypeError) as exc:
                flags.append(
                    QualityFlag(
                        FlagKind.DECODE_ERROR, EVENTS_TOPIC, detail=f"event at log time {lt}: {exc}"
                    )
                )
    events_raw.sort(key=lambda e: e[0])
    return events_raw, flags
