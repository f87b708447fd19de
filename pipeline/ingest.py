"""Ingest: one raw trial file (``RAW_FORMAT.md``) -> :class:`~pipeline.data.Trial`.

What the ingest does, in order
------------------------------
1. **Read** the file once, read-only, and hash its bytes (``Trial.file_sha256``). The
   MCAP record framing is walked directly (records are parsed with :mod:`mcap.records`,
   chunks are decompressed and CRC-checked here) instead of through
   :func:`mcap.reader.make_reader`, because the readers there cannot serve a damaged
   file: the seeking reader fails on a file without a summary section (it parses the
   cut-off tail as a footer), and both readers stop at the first bad chunk, losing
   the ones after it. Here a file cut off mid-record keeps every record before the
   cut (flag ``cut_off``), and a chunk that fails decompression or its CRC is dropped
   alone (flag ``decode_error`` naming its topics, from the message index records that
   follow it, and its time range) while the other chunks are kept. Channel records
   lost with a bad chunk are recovered from the summary section when there is one.
   A file with no readable record at all raises :class:`IngestError`.
2. **Decode** sample blocks by hand: protobuf ``SampleBlock`` (varints for fields 1-3,
   field 4 packed doubles read with :func:`numpy.frombuffer`; unpacked doubles,
   unknown fields and any field order are accepted), JSON blocks with
   :func:`json.loads`. The encoding is the channel's message encoding.
3. **Assemble** each topic on its own sample grid: blocks sorted by ``seq``;
   duplicate seqs dropped (flag ``duplicate_blocks``); missing seqs are lost blocks,
   NaN on the grid (flag ``lost_blocks <topic> at a-b s``; lost blocks at the very end
   of a topic cannot be seen from seqs); non-finite samples (``nonfinite``); DAQ
   samples at full scale, ``|volts| >= range_v (1 - 1e-9)``, are clipped (``clipped``).
   All sample times are integer ns on the lab clock; trial time is
   ``t_s = (t0_ns + i period_ns - start_ns) 1e-9``, the subtraction done in integers.
4. **Convert** DAQ volts to engineering units, ``(volts - offset_v) sensitivity``, then
   to SI with :data:`pipeline.data.UNIT_TO_SI`; controller and table topics are
   already in engineering units (kN, g) and are converted to SI the same way.
5. **Time base**: time zero is the log time of the first ``start`` event (no start
   event: flag ``no_start_event`` and use the first DAQ sample). The DAQ base grid is
   the grid (period and phase) shared by most ``/daq/`` channels, spanning all of
   them. A DAQ channel on another grid is linearly interpolated onto the base grid and
   a :class:`~pipeline.data.ProcessingStep` ``resample_daq_channel`` records it.
   ``/controller/force_cmd`` (kN -> N) and ``/controller/switching`` are brought onto
   the base grid by zero-order hold: each DAQ instant takes the latest controller
   sample at or before it (the controller holds its output until its next step),
   over the span ``[first sample, last sample + one controller period)``.
   ``/table/drive`` (g -> m/s^2) is linearly interpolated between table samples,
   over ``[first sample, last sample]``. Outside its span (and across its lost
   blocks) a signal is NaN.
6. **Metadata**: ``trial`` (required; ``format_version`` must be "1"), ``rig``
   (required), ``controller`` (required unless ``control_law`` is "none"),
   ``trial_end`` (missing: status ``cut_off``). JSON-valued keys are parsed, unknown
   keys kept in ``extra``, ``u_max_kN`` and ``tendon_stiffness_kN_per_m`` converted to N.
   The required DAQ channels are ``base_disp``, ``base_acc``, ``floor<i>_disp`` and
   ``floor<i>_acc`` for every story.

Errors that make a file unusable raise :class:`IngestError` (a :class:`ValueError`)
naming the file and what is wrong; data-quality problems become
:class:`~pipeline.data.QualityFlag` s on the trial. :func:`read_day` reads every file
of a day, one bad file never stopping the others.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import logging
import struct
import zlib
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel as McapChannel
from mcap.records import Chunk as McapChunk
from mcap.records import Metadata as McapMetadata

from pipeline.data import (
    UNIT_TO_SI,
    Channel,
    ChannelInfo,
    ControllerMeta,
    Event,
    ProcessingStep,
    QualityFlag,
    RigMeta,
    Trial,
    TrialMeta,
)
from pipeline.formats.raw import (
    CONTROL_LAWS,
    DAQ_PREFIX,
    ENCODING_JSON,
    ENCODING_PROTOBUF,
    END_STATUSES,
    EVENTS_TOPIC,
    FORCE_CMD_TOPIC,
    FORMAT_VERSION,
    META_CONTROLLER,
    META_RIG,
    META_TRIAL,
    META_TRIAL_END,
    SWITCHING_TOPIC,
    TABLE_DRIVE_TOPIC,
    TRIAL_KINDS,
    required_daq_channels,
)

log = logging.getLogger(__name__)

_MAGIC = b"\x89MCAP0\r\n"
#: A sample at or beyond this fraction of ``range_v`` is at full scale (clipped).
CLIP_FRACTION = 1.0 - 1e-9


class IngestError(ValueError):
    """A raw file that cannot be ingested. ``str()`` names the file and the problem."""

    def __init__(self, path: Path | str, problem: str, topic: str | None = None) -> None:
        self.path = Path(path)
        self.topic = topic
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


# ============================================================================ scanning


@dataclass
class _BadChunk:
    offset: int
    start_ns: int
    end_ns: int
    reason: str
    channel_ids: set[int] = field(default_factory=set)


@dataclass
class _Scan:
    """Everything read out of a file's records (internal, mutable while scanning)."""

    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    duplicate_metadata: list[str] = field(default_factory=list)
    channels: dict[int, McapChannel] = field(default_factory=dict)
    summary_channels: dict[int, McapChannel] = field(default_factory=dict)
    messages: dict[int, tuple[list[int], list[bytes]]] = field(default_factory=dict)
    bad_chunks: list[_BadChunk] = field(default_factory=list)
    bad_records: list[str] = field(default_factory=list)
    footer: bool = False
    data_end: bool = False
    end_problem: str | None = None  # how the file ends, if not with a footer
    n_records: int = 0


def _opname(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f"opcode 0x{opcode:02x}"


def _stream(buf: bytes | memoryview) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(bytes(buf)))


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return bytes(lz4.frame.decompress(data))
    raise ValueError(f"unsupported chunk compression {compression!r}")


def _split_records(
    buf: bytes,
    channels: dict[int, McapChannel],
    messages: dict[int, tuple[list[int], list[bytes]]],
) -> None:
    """Parse the records inside a decompressed chunk: channel records into ``channels``,
    messages into ``messages[channel_id] = (log_times, payloads)``."""
    unpack = struct.unpack_from
    off, n = 0, len(buf)
    n23 = n - 23
    get = messages.get
    while off < n:
        if off <= n23:  # room for a message header: one unpack for the common case
            op, ln, cid, _seq, t = unpack("<BQHIQ", buf, off)
        elif off + 9 <= n:
            op, ln = unpack("<BQ", buf, off)
        else:
            raise ValueError(f"record header cut at byte {off} of {n}")
        e = off + 9 + ln
        if e > n:
            raise ValueError(f"{_opname(op)} record at byte {off} runs past the chunk end")
        if op == 0x05:  # Message: channel_id u16, sequence u32, log_time u64, publish u64, data
            if ln < 22:
                raise ValueError(
                    f"MESSAGE record at byte {off} is {ln} bytes, shorter than its header"
                )
            if off > n23:
                cid, _seq, t = unpack("<HIQ", buf, off + 9)
            lists = get(cid)
            if lists is None:
                lists = messages[cid] = ([], [])
            lists[0].append(t)
            lists[1].append(buf[off + 31 : e])
        elif op == 0x04:
            ch = McapChannel.read(_stream(buf[off + 9 : e]))
            channels[ch.id] = ch
        off = e


def _scan_file(path: Path, data: bytes) -> _Scan:
    """Walk the top-level records of ``data``; never raises past the header."""
    if len(data) < 8 or data[:8] != _MAGIC:
        raise IngestError(path, "not an MCAP file (bad magic bytes at the start)")
    scan = _Scan()
    unpack = struct.unpack_from
    n = len(data)
    off = 8
    last_bad: _BadChunk | None = None
    while True:
        if off >= n:
            scan.end_problem = f"file ends at byte {n} without a footer"
            break
        if off + 9 > n:
            scan.end_problem = f"file ends at byte {n} inside a record header"
            break
        op, ln = unpack("<BQ", data, off)
        b = off + 9
        e = b + ln
        if e > n:
            scan.end_problem = (
                f"file ends at byte {n} inside a {_opname(op)} record "
                f"(starting at byte {off}, {ln} bytes long)"
            )
            break
        scan.n_records += 1
        if op != Opcode.MESSAGE_INDEX:
            last_bad = None
        try:
            if op == Opcode.CHUNK:
                chunk = McapChunk.read(_stream(data[b:e]))
                try:
                    raw = _decompress(chunk.compression, chunk.data, chunk.uncompressed_size)
                    if len(raw) != chunk.uncompressed_size:
                        raise ValueError(
                            f"decompressed to {len(raw)} bytes, not {chunk.uncompressed_size}"
                        )
                    if chunk.uncompressed_crc and zlib.crc32(raw) != chunk.uncompressed_crc:
                        raise ValueError("CRC mismatch")
                    chans: dict[int, McapChannel] = {}
                    msgs: dict[int, tuple[list[int], list[bytes]]] = {}
                    _split_records(raw, chans, msgs)
                except Exception as exc:
                    last_bad = _BadChunk(
                        off,
                        chunk.message_start_time,
                        chunk.message_end_time,
                        str(exc) or type(exc).__name__,
                    )
                    scan.bad_chunks.append(last_bad)
                else:
                    scan.channels.update(chans)
                    for cid, (lt, pl) in msgs.items():
                        have = scan.messages.get(cid)
                        if have is None:
                            scan.messages[cid] = (lt, pl)
                        else:
                            have[0].extend(lt)
                            have[1].extend(pl)
            elif op == Opcode.MESSAGE_INDEX:
                if last_bad is not None:
                    last_bad.channel_ids.add(unpack("<H", data, b)[0])
            elif op == Opcode.METADATA:
                md = McapMetadata.read(_stream(data[b:e]))
                if md.name in scan.metadata:
                    scan.duplicate_metadata.append(md.name)
                else:
                    scan.metadata[md.name] = dict(md.metadata)
            elif op == Opcode.CHANNEL:
                ch = McapChannel.read(_stream(data[b:e]))
                (scan.summary_channels if scan.data_end else scan.channels)[ch.id] = ch
            elif op == Opcode.MESSAGE and not scan.data_end:
                _split_records(data[off:e], scan.channels, scan.messages)
            elif op == Opcode.DATA_END:
                scan.data_end = True
            elif op == Opcode.FOOTER:
                scan.footer = True
                if data[e : e + 8] != _MAGIC:
                    scan.end_problem = "footer not followed by the closing magic bytes"
                break
        except Exception as exc:
            scan.bad_records.append(f"{_opname(op)} record at byte {off}: {exc}")
        off = e
    # channels lost with a bad chunk may be repeated in the summary section
    for cid, ch in scan.summary_channels.items():
        scan.channels.setdefault(cid, ch)
    return scan


# ============================================================================ decoding


@dataclass(frozen=True)
class _Blocks:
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


def _decode_pb_vectorized(
    payloads: list[bytes],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Decode all of a topic's protobuf blocks at once, field by field across messages.

    Handles any field order, omitted (zero) fields and unknown varint or
    length-delimited fields. Returns None (the caller then decodes message by message)
    for anything else: multi-byte tags, fixed-width fields, unpacked or repeated
    ``values`` segments, malformed messages. Returns ``(t0, period, seq, count, values)``.
    """
    m = len(payloads)
    joined = b"".join(payloads)
    lens = np.fromiter(map(len, payloads), dtype=np.int64, count=m)
    ends = np.cumsum(lens)
    pos = ends - lens
    buf = np.frombuffer(joined + bytes(16), dtype=np.uint8)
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
            if (val[is2] > np.uint64(len(joined))).any():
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
    if (vlen % 8).any():
        return None
    mv = memoryview(joined)
    has = np.nonzero(vlen)[0]
    vs = vstart[has].tolist()
    ve = (vstart[has] + vlen[has]).tolist()
    data = b"".join([mv[a:b] for a, b in zip(vs, ve, strict=True)])
    values = np.frombuffer(data, dtype="<f8").astype(np.float64, copy=False)
    if seq.max(initial=0) >= np.uint64(_I64):
        return None
    return t0.view(np.int64), per.view(np.int64), seq.view(np.int64), vlen >> 3, values


def _decode_pb_blocks(log_times: list[int], payloads: list[bytes]) -> _Blocks:
    if payloads:
        fast = _decode_pb_vectorized(payloads)
        if fast is not None:
            t0a, pera, seqa, cnta, values = fast
            return _Blocks(t0a, pera, seqa, cnta, values, ())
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


def _decode_json_blocks(log_times: list[int], payloads: list[bytes]) -> _Blocks:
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
) -> _Blocks:
    if any(s >= _I64 for s in seqs):
        raise ValueError("seq beyond 2**63")
    return _Blocks(
        np.array(t0s, dtype=np.int64),
        np.array(pers, dtype=np.int64),
        np.array(seqs, dtype=np.int64),
        np.array(counts, dtype=np.int64),
        values,
        tuple(bad),
    )


_DECODERS: dict[str, Callable[[list[int], list[bytes]], _Blocks]] = {
    ENCODING_PROTOBUF: _decode_pb_blocks,
    ENCODING_JSON: _decode_json_blocks,
}


# ============================================================================ assembly


@dataclass(frozen=True)
class _Series:
    """One topic on its own grid (lab clock ns), raw values (volts for DAQ)."""

    topic: str
    t0_ns: int  # first grid instant
    period_ns: int
    raw: np.ndarray  # NaN where lost
    present: np.ndarray  # bool: a sample was received
    block_size: int


def _fmt_seqs(seqs: np.ndarray, limit: int = 5) -> str:
    s = ", ".join(str(int(x)) for x in seqs[:limit])
    return s + (", ..." if seqs.size > limit else "")


def _seq_range(a: int, b: int) -> str:
    return str(a) if a == b else f"{a}-{b}"


def _assemble(
    topic: str, blk: _Blocks, start_ns_hint: int, flags: list[QualityFlag]
) -> _Series | None:
    """Sort blocks by seq, drop duplicates, place samples on the topic's grid, flag gaps.

    ``start_ns_hint`` is only used for flag times (trial time zero).
    """
    if blk.seq.size == 0:
        return None
    rel = lambda t_ns: float(t_ns - start_ns_hint) * 1e-9  # noqa: E731

    starts = np.zeros(blk.count.size, dtype=np.int64)
    np.cumsum(blk.count[:-1], out=starts[1:])
    order = np.argsort(blk.seq, kind="stable")
    seq = blk.seq[order]
    keep = np.ones(seq.size, dtype=bool)
    keep[1:] = seq[1:] != seq[:-1]
    if not keep.all():
        dup = seq[~keep]
        flags.append(
            QualityFlag(
                "duplicate_blocks",
                topic,
                count=int(blk.count[order][~keep].sum()),
                detail=f"{dup.size} repeated seq ({_fmt_seqs(dup)}); first kept",
            )
        )
    order = order[keep]
    seq = seq[keep]
    t0 = blk.t0_ns[order]
    per = blk.period_ns[order]
    cnt = blk.count[order]
    st = starts[order]
    if (per <= 0).any():
        raise ValueError(f"period_ns <= 0 in blocks {_fmt_seqs(seq[per <= 0])}")
    P = int(Counter(per.tolist()).most_common(1)[0][0])
    T0 = int(t0.min())
    d = t0 - T0
    bidx = d // P  # grid index of each block's first sample
    regular = bool((per == P).all() and not (d % P).any())
    if regular and (bidx[1:] >= bidx[:-1] + cnt[:-1]).all():
        n = int(bidx[-1] + cnt[-1])
        if n == blk.values.size and (order == np.arange(order.size)).all():  # all, in order, no gap
            raw = blk.values
            present = np.ones(n, dtype=bool)
        else:
            raw = np.full(n, np.nan)
            present = np.zeros(n, dtype=bool)
            for b0, c, s0 in zip(bidx.tolist(), cnt.tolist(), st.tolist(), strict=True):
                raw[b0 : b0 + c] = blk.values[s0 : s0 + c]
                present[b0 : b0 + c] = True
    else:  # irregular blocks: place sample by sample
        total = int(cnt.sum())
        csum = np.concatenate(([0], np.cumsum(cnt)[:-1]))
        within = np.arange(total, dtype=np.int64) - np.repeat(csum, cnt)
        src = np.repeat(st, cnt) + within
        ds = np.repeat(t0, cnt) + within * np.repeat(per, cnt) - T0
        off_grid = (ds % P) != 0
        idx = ds // P
        flags.append(
            QualityFlag(
                "timing",
                topic,
                count=int(off_grid.sum()),
                detail=f"blocks overlap, or have period_ns other than {P}, or lie "
                "off the grid; off-grid samples dropped, later samples win",
            )
        )
        ok = ~off_grid
        n = int(idx[ok].max()) + 1 if ok.any() else 0
        raw = np.full(n, np.nan)
        present = np.zeros(n, dtype=bool)
        raw[idx[ok]] = blk.values[src[ok]]
        present[idx[ok]] = True

    # lost blocks: missing seqs between received ones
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
    return _Series(topic, T0, P, raw, present, int(np.median(cnt)))


# ============================================================================ metadata


def _get(path: Path, rec: str, md: Mapping[str, str], key: str) -> str:
    try:
        return md[key]
    except KeyError:
        raise IngestError(path, f"metadata {rec!r} has no key {key!r}") from None


def _num(path: Path, rec: str, md: Mapping[str, str], key: str, kind: type = float) -> Any:
    s = _get(path, rec, md, key)
    try:
        if kind is int:
            f = float(s)
            if not f.is_integer():
                raise ValueError
            return int(f)
        v = float(s)
    except ValueError:
        raise IngestError(
            path,
            f"metadata {rec!r} key {key!r}: {s!r} is not "
            + ("an integer" if kind is int else "a number"),
        ) from None
    if not np.isfinite(v):
        raise IngestError(path, f"metadata {rec!r} key {key!r}: {s!r} is not finite")
    return v


def _json(path: Path, rec: str, md: Mapping[str, str], key: str) -> np.ndarray:
    s = _get(path, rec, md, key)
    try:
        v = json.loads(s)
        arr = np.asarray(v, dtype=np.float64)
    except (ValueError, TypeError) as exc:
        raise IngestError(
            path, f"metadata {rec!r} key {key!r}: invalid JSON number list ({exc})"
        ) from None
    if not np.all(np.isfinite(arr)):
        raise IngestError(path, f"metadata {rec!r} key {key!r}: non-finite entries")
    return arr


_TRIAL_KEYS = (
    "format_version",
    "trial_id",
    "sequence",
    "name",
    "started_at",
    "kind",
    "excitation",
    "excitation_scale",
    "control_law",
    "excitation_source",
    "operator",
    "notes",
)


def _parse_trial(path: Path, md: Mapping[str, str]) -> TrialMeta:
    version = _get(path, META_TRIAL, md, "format_version")
    if version != FORMAT_VERSION:
        raise IngestError(
            path,
            f"format_version {version!r} is not supported "
            f"(this ingest reads format_version {FORMAT_VERSION!r})",
        )
    kind = _get(path, META_TRIAL, md, "kind")
    if kind not in TRIAL_KINDS:
        raise IngestError(
            path, f"metadata 'trial' key 'kind': {kind!r} is not one of {TRIAL_KINDS}"
        )
    law = _get(path, META_TRIAL, md, "control_law")
    if law not in CONTROL_LAWS:
        raise IngestError(
            path, f"metadata 'trial' key 'control_law': {law!r} is not one of {CONTROL_LAWS}"
        )
    trial_id = _get(path, META_TRIAL, md, "trial_id")
    if not trial_id.strip():
        raise IngestError(path, "metadata 'trial' key 'trial_id' is empty")
    return TrialMeta(
        format_version=version,
        trial_id=trial_id,
        sequence=_num(path, META_TRIAL, md, "sequence", int),
        name=_get(path, META_TRIAL, md, "name"),
        started_at=_get(path, META_TRIAL, md, "started_at"),
        kind=kind,
        excitation=_get(path, META_TRIAL, md, "excitation"),
        excitation_scale=_num(path, META_TRIAL, md, "excitation_scale"),
        control_law=law,
        excitation_source=md.get("excitation_source", ""),
        operator=md.get("operator", ""),
        notes=md.get("notes", ""),
        extra={k: v for k, v in md.items() if k not in _TRIAL_KEYS},
    )


_RIG_KEYS = (
    "n_stories",
    "floor_masses_kg",
    "n_tendons",
    "tendon_angle_deg",
    "tendon_stiffness_kN_per_m",
    "control_floor",
)


def _parse_rig(path: Path, md: Mapping[str, str]) -> RigMeta:
    n = _num(path, META_RIG, md, "n_stories", int)
    if n < 1:
        raise IngestError(path, f"metadata 'rig' key 'n_stories': {n} < 1")
    masses = _json(path, META_RIG, md, "floor_masses_kg").ravel()
    if masses.size != n or (masses <= 0).any():
        raise IngestError(
            path,
            f"metadata 'rig' key 'floor_masses_kg': need {n} positive masses, "
            f"got {masses.tolist()}",
        )
    cf = _num(path, META_RIG, md, "control_floor", int)
    if not 1 <= cf <= n:
        raise IngestError(path, f"metadata 'rig' key 'control_floor': {cf} not in 1..{n}")
    return RigMeta(
        n_stories=n,
        floor_masses_kg=tuple(float(m) for m in masses),
        n_tendons=_num(path, META_RIG, md, "n_tendons", int),
        tendon_angle_deg=_num(path, META_RIG, md, "tendon_angle_deg"),
        tendon_stiffness_N_per_m=_num(path, META_RIG, md, "tendon_stiffness_kN_per_m") * 1e3,
        control_floor=cf,
        extra={k: v for k, v in md.items() if k not in _RIG_KEYS},
    )


_CTRL_KEYS = (
    "law",
    "sample_rate_hz",
    "delay_samples",
    "u_max_kN",
    "gain_K",
    "switching_row",
    "order",
    "alpha",
    "Q",
    "R",
)


def _parse_controller(
    path: Path, md: Mapping[str, str], trial: TrialMeta, n_stories: int
) -> ControllerMeta:
    law = _get(path, META_CONTROLLER, md, "law")
    if law != trial.control_law:
        raise IngestError(
            path,
            f"metadata 'controller' key 'law': {law!r} but 'trial' says "
            f"control_law {trial.control_law!r}",
        )

    def opt_vec(key: str) -> np.ndarray | None:
        if key not in md:
            return None
        v = _json(path, META_CONTROLLER, md, key)
        if v.size != 2 * n_stories:
            raise IngestError(
                path,
                f"metadata 'controller' key {key!r}: {v.size} entries, "
                f"expected 2 n_stories = {2 * n_stories}",
            )
        return v.ravel()

    gain_K = opt_vec("gain_K")
    switching_row = opt_vec("switching_row")
    if law == "lqr" and gain_K is None:
        raise IngestError(path, "metadata 'controller' has no key 'gain_K' (required for lqr)")
    if law in ("bang_bang", "modified_bang_bang") and switching_row is None:
        raise IngestError(
            path, f"metadata 'controller' has no key 'switching_row' (required for {law})"
        )
    order = _num(path, META_CONTROLLER, md, "order", int) if "order" in md else None
    alpha = _num(path, META_CONTROLLER, md, "alpha") if "alpha" in md else None
    if law == "modified_bang_bang" and (order is None or alpha is None):
        raise IngestError(
            path, "metadata 'controller' needs keys 'order' and 'alpha' for modified_bang_bang"
        )
    return ControllerMeta(
        law=law,
        sample_rate_hz=_num(path, META_CONTROLLER, md, "sample_rate_hz"),
        delay_samples=_num(path, META_CONTROLLER, md, "delay_samples", int),
        u_max_N=_num(path, META_CONTROLLER, md, "u_max_kN") * 1e3,
        gain_K=gain_K,
        switching_row=switching_row,
        order=order,
        alpha=alpha,
        Q=_json(path, META_CONTROLLER, md, "Q") if "Q" in md else None,
        R=_json(path, META_CONTROLLER, md, "R") if "R" in md else None,
        extra={k: v for k, v in md.items() if k not in _CTRL_KEYS},
    )


_DAQ_KEYS = (
    "quantity",
    "location",
    "frame",
    "unit",
    "sensitivity",
    "offset_v",
    "range_v",
    "sample_rate_hz",
    "lowpass_hz",
    "lowpass_order",
    "direction",
)


def _channel_info(path: Path, topic: str, md: Mapping[str, str], daq: bool) -> ChannelInfo:
    """Parse a channel's metadata; raises IngestError naming the topic."""

    def f(key: str, required: bool) -> float | None:
        if key not in md:
            if required:
                raise IngestError(path, f"{topic}: channel metadata has no key {key!r}", topic)
            return None
        try:
            v = float(md[key])
        except ValueError:
            raise IngestError(
                path, f"{topic}: channel metadata {key!r}={md[key]!r} is not a number", topic
            ) from None
        if not np.isfinite(v):
            raise IngestError(
                path, f"{topic}: channel metadata {key!r}={md[key]!r} is not finite", topic
            )
        return v

    unit = md.get("unit")
    if unit is None:
        raise IngestError(path, f"{topic}: channel metadata has no key 'unit'", topic)
    rate = f("sample_rate_hz", True)
    assert rate is not None
    if daq:
        rng = f("range_v", True)
        if rng is not None and rng <= 0:
            raise IngestError(path, f"{topic}: channel metadata range_v={rng} must be > 0", topic)
        order = f("lowpass_order", False)
        return ChannelInfo(
            topic=topic,
            unit=unit,
            sample_rate_hz=rate,
            quantity=md.get("quantity"),
            location=md.get("location"),
            frame=md.get("frame"),
            sensitivity=f("sensitivity", True),
            offset_v=f("offset_v", True),
            range_v=rng,
            lowpass_hz=f("lowpass_hz", False),
            lowpass_order=None if order is None else int(order),
            direction=f("direction", False),
            extra={k: v for k, v in md.items() if k not in _DAQ_KEYS},
        )
    return ChannelInfo(
        topic=topic,
        unit=unit,
        sample_rate_hz=rate,
        extra={k: v for k, v in md.items() if k not in ("unit", "sample_rate_hz")},
    )


# ============================================================================ read_trial


def _file_sha256_and_bytes(path: Path) -> tuple[bytes, str]:
    with open(path, "rb") as fh:  # read-only
        data = fh.read()
    return data, hashlib.sha256(data).hexdigest()


def _span(t_s: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    where = np.nonzero(mask)[0]
    return float(t_s[where[0]]), float(t_s[where[-1]])


def read_trial(path: Path | str, *, pre_start_required_s: float = 0.5) -> Trial:
    """Read one raw trial file.

    Parameters
    ----------
    path : Path
        A ``.mcap`` file in the lab's raw format (opened read-only).
    pre_start_required_s : float
        Quiet data needed before the ``start`` event; less gives flag
        ``short_pre_start``.

    Returns
    -------
    Trial
        SI values on the DAQ time base, every topic at its own instants, flags.

    Raises
    ------
    IngestError
        The file cannot be used: not MCAP or nothing readable, no ``trial`` / ``rig``
        record (or ``controller`` for a controlled trial), an unsupported
        ``format_version``, bad metadata, a missing required DAQ channel.
    FileNotFoundError
        ``path`` does not exist.
    """
    path = Path(path)
    data, sha = _file_sha256_and_bytes(path)
    scan = _scan_file(path, data)
    flags: list[QualityFlag] = []
    steps: list[ProcessingStep] = []

    if not scan.metadata and not scan.messages:
        why = scan.end_problem or "; ".join(scan.bad_records + [c.reason for c in scan.bad_chunks])
        raise IngestError(path, f"nothing readable in the file ({why or 'no records'})")

    # ---- metadata
    if META_TRIAL not in scan.metadata:
        extra = f" ({scan.end_problem})" if scan.end_problem else ""
        raise IngestError(path, f"no 'trial' metadata record{extra}")
    meta = _parse_trial(path, scan.metadata[META_TRIAL])
    if META_RIG not in scan.metadata:
        raise IngestError(path, "no 'rig' metadata record")
    rig = _parse_rig(path, scan.metadata[META_RIG])
    controller: ControllerMeta | None = None
    if META_CONTROLLER in scan.metadata:
        controller = _parse_controller(path, scan.metadata[META_CONTROLLER], meta, rig.n_stories)
    elif meta.control_law != "none":
        raise IngestError(
            path, f"no 'controller' metadata record (required: control_law is {meta.control_law!r})"
        )
    for name in scan.duplicate_metadata:
        flags.append(
            QualityFlag(
                "bad_metadata", detail=f"metadata record {name!r} repeated; the first is used"
            )
        )
    end = scan.metadata.get(META_TRIAL_END)
    if end is None:
        status, end_reason = "cut_off", ""
    else:
        status, end_reason = end.get("status", ""), end.get("reason", "")
        if status not in END_STATUSES:
            flags.append(
                QualityFlag(
                    "bad_metadata",
                    detail=f"trial_end status {status!r} is not one of {END_STATUSES}; "
                    "taken as aborted",
                )
            )
            end_reason = f"status {status!r}: {end_reason}"
            status = "aborted"

    # ---- topics
    by_topic: dict[str, list[int]] = {}
    for cid, ch in scan.channels.items():
        by_topic.setdefault(ch.topic, []).append(cid)
    unknown = [cid for cid in scan.messages if cid not in scan.channels]
    if unknown:
        n_msg = sum(len(scan.messages[c][0]) for c in unknown)
        flags.append(
            QualityFlag(
                "decode_error",
                detail=f"{n_msg} messages on channel ids {sorted(unknown)} "
                "with no channel record; dropped",
            )
        )

    # events first: they define time zero
    events_raw: list[tuple[int, str, str]] = []
    for cid in by_topic.get(EVENTS_TOPIC, []):
        for lt, buf in zip(*scan.messages.get(cid, ([], [])), strict=True):
            try:
                d = json.loads(buf)
                events_raw.append((lt, str(d["event"]), str(d.get("text", ""))))
            except (ValueError, KeyError, TypeError) as exc:
                flags.append(
                    QualityFlag(
                        "decode_error", EVENTS_TOPIC, detail=f"event at log time {lt}: {exc}"
                    )
                )
    events_raw.sort(key=lambda e: e[0])
    starts = [lt for lt, ev, _ in events_raw if ev == "start"]

    # decode sample topics
    blocks: dict[str, _Blocks] = {}
    chan_md: dict[str, dict[str, str]] = {}
    for topic, cids in sorted(by_topic.items()):
        if topic == EVENTS_TOPIC:
            continue
        cid = cids[0]
        ch = scan.channels[cid]
        if len(cids) > 1:
            flags.append(
                QualityFlag(
                    "bad_metadata",
                    topic,
                    detail=f"{len(cids)} channels on one topic; only the first is read",
                )
            )
        dec = _DECODERS.get(ch.message_encoding)
        if dec is None:
            flags.append(
                QualityFlag(
                    "decode_error",
                    topic,
                    detail=f"unsupported message encoding {ch.message_encoding!r}; topic dropped",
                )
            )
            continue
        try:
            blk = dec(*scan.messages.get(cid, ([], [])))
        except ValueError as exc:
            flags.append(QualityFlag("decode_error", topic, detail=f"{exc}; topic dropped"))
            continue
        blocks[topic] = blk
        chan_md[topic] = dict(ch.metadata)

    # ---- time zero (provisional for flags until the DAQ grid is known)
    daq_topics = [t for t in blocks if t.startswith(DAQ_PREFIX)]
    first_daq = min(
        (int(blocks[t].t0_ns.min()) for t in daq_topics if blocks[t].t0_ns.size), default=None
    )
    if starts:
        start_ns = starts[0]
        if len(starts) > 1:
            flags.append(
                QualityFlag(
                    "bad_metadata",
                    EVENTS_TOPIC,
                    detail=f"{len(starts)} start events; the first is time zero",
                )
            )
    elif first_daq is not None:
        start_ns = first_daq
        flags.append(
            QualityFlag("no_start_event", EVENTS_TOPIC, detail="time zero is the first DAQ sample")
        )
    else:
        start_ns = 0

    for topic, blk in blocks.items():
        for lt, why in blk.bad:
            flags.append(
                QualityFlag(
                    "decode_error",
                    topic,
                    (lt - start_ns) * 1e-9,
                    (lt - start_ns) * 1e-9,
                    detail=why,
                )
            )
    for bc in scan.bad_chunks:
        topics = sorted({scan.channels[c].topic for c in bc.channel_ids if c in scan.channels})
        flags.append(
            QualityFlag(
                "decode_error",
                topics[0] if len(topics) == 1 else None,
                (bc.start_ns - start_ns) * 1e-9,
                (bc.end_ns - start_ns) * 1e-9,
                detail=f"chunk at byte {bc.offset} unreadable ({bc.reason}); its messages are lost"
                + (f"; topics {', '.join(topics)}" if len(topics) > 1 else ""),
            )
        )
    for msg in scan.bad_records:
        flags.append(QualityFlag("decode_error", detail=msg))

    # ---- per-topic series and channel metadata
    series: dict[str, _Series] = {}
    infos: dict[str, ChannelInfo] = {}
    required = {DAQ_PREFIX + n for n in required_daq_channels(rig.n_stories)}
    for topic, blk in blocks.items():
        is_daq = topic.startswith(DAQ_PREFIX)
        try:
            info = _channel_info(path, topic, chan_md[topic], is_daq)
            if info.unit not in UNIT_TO_SI and topic != SWITCHING_TOPIC:
                raise IngestError(
                    path, f"{topic}: unit {info.unit!r} is not one of {sorted(UNIT_TO_SI)}", topic
                )
        except IngestError as exc:
            if topic in required:
                raise
            flags.append(
                QualityFlag("bad_metadata", topic, detail=f"{exc.problem}; channel dropped")
            )
            continue
        try:
            s = _assemble(topic, blk, start_ns, flags)
        except ValueError as exc:
            if topic in required:
                raise IngestError(path, f"{topic}: {exc}", topic) from None
            flags.append(QualityFlag("decode_error", topic, detail=f"{exc}; channel dropped"))
            continue
        if s is None:
            continue
        rate_from_period = 1e9 / s.period_ns
        if abs(rate_from_period - info.sample_rate_hz) > 1e-6 * info.sample_rate_hz:
            flags.append(
                QualityFlag(
                    "bad_metadata",
                    topic,
                    detail=f"sample_rate_hz {info.sample_rate_hz:g} but blocks have period_ns "
                    f"{s.period_ns} ({rate_from_period:g} Hz); the blocks are used",
                )
            )
        series[topic] = s
        infos[topic] = info

    for topic in sorted(required):
        if topic not in series:
            why = "has no readable samples" if topic in by_topic else "is missing"
            if topic not in by_topic and scan.bad_chunks:
                why += " (a corrupt chunk may have held its channel record)"
            raise IngestError(path, f"required DAQ channel {topic} {why}", topic)

    # ---- DAQ base grid: the (period, phase) most DAQ channels share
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

    channels: dict[str, Channel] = {}
    daq_si: dict[str, np.ndarray] = {}
    for topic, s in series.items():
        info = infos[topic]
        own_rel_ns = s.t0_ns - start_ns + np.arange(s.raw.size, dtype=np.int64) * s.period_ns
        own_t = own_rel_ns * 1e-9
        raw = s.raw
        finite = np.isfinite(raw)
        nonfinite = s.present & ~finite
        if nonfinite.any():
            a, b = _span(own_t, nonfinite)
            flags.append(QualityFlag("nonfinite", topic, a, b, count=int(nonfinite.sum())))
        if topic.startswith(DAQ_PREFIX):
            assert (
                info.range_v is not None
                and info.sensitivity is not None
                and info.offset_v is not None
            )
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
        channels[topic] = Channel(info=info, t_s=own_t, values_si=values_si, valid=valid)
        if not topic.startswith(DAQ_PREFIX):
            continue
        name = topic[len(DAQ_PREFIX) :]
        masked = np.where(valid, values_si, np.nan)
        if keys[topic] == base_key:
            out = np.full(n, np.nan)
            i0 = (s.t0_ns - g0) // P
            out[i0 : i0 + masked.size] = masked
        else:
            out = np.interp(
                grid_rel_ns.astype(np.float64),
                own_rel_ns.astype(np.float64),
                masked,
                left=np.nan,
                right=np.nan,
            )
            steps.append(
                ProcessingStep(
                    "resample_daq_channel",
                    {
                        "topic": topic,
                        "method": "linear",
                        "from_period_ns": s.period_ns,
                        "from_phase_ns": keys[topic][1],
                        "to_period_ns": P,
                        "to_phase_ns": base_key[1],
                    },
                )
            )
        daq_si[name] = out

    def zoh(topic: str) -> np.ndarray | None:
        ch = channels.get(topic)
        if ch is None:
            return None
        s = series[topic]
        rel = s.t0_ns - start_ns + np.arange(s.raw.size, dtype=np.int64) * s.period_ns
        i = np.searchsorted(rel, grid_rel_ns, side="right") - 1
        out = ch.values_si[np.clip(i, 0, None)].copy()
        out[(i < 0) | (grid_rel_ns >= rel[-1] + s.period_ns)] = np.nan
        return out

    def linear(topic: str) -> np.ndarray | None:
        ch = channels.get(topic)
        if ch is None:
            return None
        s = series[topic]
        rel = (s.t0_ns - start_ns + np.arange(s.raw.size, dtype=np.int64) * s.period_ns).astype(
            np.float64
        )
        return np.interp(
            grid_rel_ns.astype(np.float64), rel, ch.values_si, left=np.nan, right=np.nan
        )

    force = zoh(FORCE_CMD_TOPIC)
    switching = zoh(SWITCHING_TOPIC)
    table = linear(TABLE_DRIVE_TOPIC)

    # ---- trial-level flags
    if end is None:
        flags.append(
            QualityFlag(
                "cut_off",
                detail="no trial_end record"
                + (f"; {scan.end_problem}" if scan.end_problem else "")
                + f"; data up to {t_s[-1]:.3f} s",
            )
        )
    elif scan.end_problem:
        flags.append(
            QualityFlag("cut_off", detail=f"{scan.end_problem} (after the trial_end record)")
        )
    if status == "aborted":
        flags.append(QualityFlag("aborted", detail=end_reason or "no reason given"))
    n_pre = int(np.count_nonzero(grid_rel_ns < 0))
    if starts and n_pre * P < pre_start_required_s * 1e9 * (1 - 1e-9):
        flags.append(
            QualityFlag(
                "short_pre_start",
                detail=f"{n_pre * P * 1e-9:.3f} s of data before the start event, "
                f"{pre_start_required_s:g} s required",
            )
        )
    steps.insert(
        0,
        ProcessingStep(
            "ingest",
            {
                "file": path.name,
                "sha256": sha,
                "start_ns": start_ns,
                "daq_t0_ns": g0,
                "daq_period_ns": P,
                "n_samples": int(n),
                "controller_alignment": "zero_order_hold",
                "table_alignment": "linear",
            },
        ),
    )
    return Trial(
        path=path,
        stem=path.stem,
        file_sha256=sha,
        meta=meta,
        rig=rig,
        controller=controller,
        status=status,
        end_reason=end_reason,
        start_time_ns=start_ns,
        t_s=t_s,
        daq=daq_si,
        channels=channels,
        controller_force_cmd_N=force,
        controller_switching=switching,
        table_drive_m_s2=table,
        events=tuple(Event((lt - start_ns) * 1e-9, ev, txt) for lt, ev, txt in events_raw),
        flags=tuple(flags),
        steps=tuple(steps),
    )


# ============================================================================ a day


def check_day(items: Sequence[Trial | IngestError]) -> list[Trial | IngestError]:
    """Cross-file checks of one day: a ``trial_id`` used by two files flags
    ``duplicate_trial_id`` on every one of them, naming the files."""
    files: dict[str, list[str]] = {}
    for it in items:
        if isinstance(it, Trial):
            files.setdefault(it.meta.trial_id, []).append(it.path.name)
    out: list[Trial | IngestError] = []
    for it in items:
        if isinstance(it, Trial) and len(files[it.meta.trial_id]) > 1:
            names = files[it.meta.trial_id]
            flag = QualityFlag(
                "duplicate_trial_id",
                detail=f"trial_id {it.meta.trial_id!r} is used by {', '.join(names)}",
            )
            it = replace(it, flags=(*it.flags, flag))
        out.append(it)
    return out


def day_files(day_dir: Path | str) -> list[Path]:
    """The trial files of a day folder, in name (run) order."""
    day = Path(day_dir)
    if not day.exists():
        raise FileNotFoundError(f"raw day folder {day} does not exist")
    if not day.is_dir():
        raise NotADirectoryError(f"raw day folder {day} is not a directory")
    return sorted(p for p in day.glob("*.mcap") if p.is_file())


def read_day(
    day_dir: Path | str, *, pre_start_required_s: float = 0.5
) -> list[Trial | IngestError]:
    """Read every ``*.mcap`` of a day folder; a file that fails gives an
    :class:`IngestError` in its place and the others are still read."""
    out: list[Trial | IngestError] = []
    for p in day_files(day_dir):
        try:
            out.append(read_trial(p, pre_start_required_s=pre_start_required_s))
        except IngestError as exc:
            log.warning("%s", exc)
            out.append(exc)
        except OSError as exc:
            out.append(IngestError(p, f"cannot read the file: {exc}"))
        except Exception as exc:  # a bug must not stop the day; keep the traceback
            log.exception("internal error reading %s", p)
            out.append(IngestError(p, f"internal error: {type(exc).__name__}: {exc}"))
    return check_day(out)


# ============================================================================ CLI


def _printable(s: str, width: int | None = None) -> str:
    s = "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)
    return s if width is None or len(s) <= width else s[: width - 1] + "…"


def format_day_table(items: Iterable[Trial | IngestError]) -> str:
    """The ``shaketable inspect`` table of a day."""
    head = (
        "file",
        "trial_id",
        "kind",
        "law",
        "order",
        "dur_s",
        "n_ch",
        "daq_hz",
        "status",
        "flags",
    )
    rows: list[tuple[str, ...]] = []
    notes: list[str] = []
    for it in items:
        if isinstance(it, IngestError):
            rows.append((it.path.name, "-", "-", "-", "-", "-", "-", "-", "ERROR", "-"))
            notes.append(f"{it.path.name}: ERROR {_printable(it.problem)}")
            continue
        order = (
            "-"
            if it.controller is None or it.controller.order is None
            else str(it.controller.order)
        )
        rows.append(
            (
                it.path.name,
                _printable(it.meta.trial_id, 24),
                it.meta.kind,
                it.meta.control_law,
                order,
                f"{it.t_s[-1]:.1f}",
                str(len(it.channels)),
                f"{it.daq_rate_hz:g}",
                it.status,
                str(len(it.flags)),
            )
        )
        notes += [f"{it.path.name}: {_printable(str(f))}" for f in it.flags]
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = [
        "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
        for r in [head, *rows]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    if notes:
        lines += ["", "flags and errors:"] + [f"  {x}" for x in notes]
    return "\n".join(lines)


def cli_inspect(args: argparse.Namespace) -> int:
    """``shaketable inspect raw/<day>``: print the day's trials, laws, status and flags.

    Returns 0 when every file was read, 1 when one or more files could not be read.
    """
    day = Path(args.day)
    files = day_files(day)
    if not files:
        raise FileNotFoundError(f"no .mcap files in {day}")
    items = read_day(day)
    print(f"{day}: {len(items)} trial files")
    print(format_day_table(items))
    return 1 if any(isinstance(it, IngestError) for it in items) else 0


__all__ = [
    "CLIP_FRACTION",
    "IngestError",
    "check_day",
    "cli_inspect",
    "day_files",
    "decode_sample_block_pb",
    "format_day_table",
    "read_day",
    "read_trial",
]
