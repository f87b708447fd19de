"""MCAP record framing: walk a file's records, decompress and CRC-check its chunks.

The framing is walked directly (records are parsed with :mod:`mcap.records`) instead of
through :func:`mcap.reader.make_reader`, because the readers there cannot serve a
damaged file: the seeking reader fails on a file without a summary section (it parses
the cut-off tail as a footer), and both readers stop at the first bad chunk, losing the
ones after it. Here a file cut off mid-record keeps every record before the cut (its
:attr:`FileScan.end_problem` says where), and a chunk that fails decompression or its
CRC is dropped alone (a :class:`BadChunk`, naming its channels from the message index
records that follow it) while the other chunks are kept. Channel records lost with a
bad chunk are recovered from the summary section when there is one.
"""

from __future__ import annotations

import io
import mmap
import struct
import zlib
from array import array
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import overload

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel as McapChannel
from mcap.records import Chunk as McapChunk
from mcap.records import Metadata as McapMetadata

from pipeline.ingest.errors import IngestError

MAGIC = b"\x89MCAP0\r\n"


class Payloads(Sequence[bytes]):
    """The payloads of one channel's messages, in file order, packed end to end in one
    buffer: one object per channel, not one per message, and no copy to join them for
    decoding (:mod:`pipeline.memory`). Items are ``bytes``."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._ends = array("q")  # one past each payload's last byte
        self._padded = False
        self._pad = 0  # zero bytes after the last payload

    def extend(self, buf: bytes, starts: list[int], ends: list[int]) -> None:
        """Append the payloads ``buf[a:e]`` for ``a, e`` in ``starts, ends``."""
        if self._padded:
            raise ValueError("payloads already packed for decoding")
        dst, out = self._buf, self._ends
        with memoryview(buf) as mv:
            for a, e in zip(starts, ends, strict=True):
                dst += mv[a:e]
                out.append(len(dst))

    def packed(self, pad: int) -> tuple[bytearray, int, list[int]]:
        """The payloads end to end followed by at least ``pad`` zero bytes, their total
        size and where each ends; no more payloads can be added afterwards."""
        n = self._ends[-1] if self._ends else 0
        self._padded = True
        if pad > self._pad:
            self._buf += bytes(pad - self._pad)
            self._pad = pad
        return self._buf, n, self._ends.tolist()

    def __len__(self) -> int:
        return len(self._ends)

    @property
    def n_bytes(self) -> int:
        """The payloads' total size in bytes."""
        return self._ends[-1] if self._ends else 0

    @overload
    def __getitem__(self, i: int) -> bytes: ...
    @overload
    def __getitem__(self, i: slice) -> list[bytes]: ...
    def __getitem__(self, i: int | slice) -> bytes | list[bytes]:
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        n = len(self._ends)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError("payload index out of range")
        a = self._ends[i - 1] if i else 0
        with memoryview(self._buf) as mv:
            return mv[a : self._ends[i]].tobytes()

    def __iter__(self) -> Iterator[bytes]:
        return (self[i] for i in range(len(self._ends)))


#: ``channel_id -> (log_times, payloads)`` of the messages read, in file order.
Messages = dict[int, tuple[list[int], Payloads]]
#: ``channel_id -> (log_times, starts, ends)`` of the messages in one buffer, in order.
_Index = dict[int, tuple[list[int], list[int], list[int]]]


@dataclass(frozen=True)
class BadChunk:
    """A chunk that could not be read: where, its time range, why, its channel ids."""

    offset: int
    start_ns: int
    end_ns: int
    reason: str
    channel_ids: frozenset[int] = frozenset()


@dataclass(frozen=True)
class FileScan:
    """Everything read out of a file's records."""

    metadata: dict[str, dict[str, str]]
    duplicate_metadata: list[str]
    channels: dict[int, McapChannel]
    summary_channels: dict[int, McapChannel]
    messages: Messages
    bad_chunks: list[BadChunk]
    bad_records: list[str]
    footer: bool
    data_end: bool
    end_problem: str | None  # how the file ends, if not with a footer
    n_records: int


@dataclass
class _OpenBadChunk:
    """A bad chunk while its message index records are still being read."""

    offset: int
    start_ns: int
    end_ns: int
    reason: str
    channel_ids: set[int] = field(default_factory=set)

    def closed(self) -> BadChunk:
        return BadChunk(
            self.offset, self.start_ns, self.end_ns, self.reason, frozenset(self.channel_ids)
        )


def _opname(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f"opcode 0x{opcode:02x}"


def _stream(buf: bytes | memoryview) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(bytes(buf)))


#: Channel records parsed in this process, by their bytes (:func:`_channel_record`);
#: emptied when it holds this many.
_CHANNELS_KEPT = 4096
_CHANNELS_BY_BYTES: dict[bytes, McapChannel] = {}


def _channel_record(body: bytes) -> McapChannel:
    """The channel record ``body`` (its bytes after the opcode and length) parsed by
    :meth:`mcap.records.Channel.read`, once a process for the same bytes: a writer
    repeats every channel record in every chunk and in the summary section, and a
    day's trials repeat one another's (the parsed records are not changed by anyone:
    the ingest copies what it keeps out of them). Raises as ``Channel.read`` does."""
    ch = _CHANNELS_BY_BYTES.get(body)
    if ch is None:
        ch = McapChannel.read(_stream(body))
        if len(_CHANNELS_BY_BYTES) >= _CHANNELS_KEPT:
            _CHANNELS_BY_BYTES.clear()
        _CHANNELS_BY_BYTES[body] = ch
    return ch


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


def _split_records(buf: bytes, channels: dict[int, McapChannel], messages: _Index) -> None:
    """Parse the records inside a decompressed chunk: channel records into ``channels``
    (:func:`_channel_record`), messages into ``messages[channel_id] = (log_times,
    starts, ends)``, where the payload of a message is ``buf[start:end]``."""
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
                lists = messages[cid] = ([], [], [])
            lists[0].append(t)
            lists[1].append(off + 31)
            lists[2].append(e)
        elif op == 0x04:
            ch = _channel_record(bytes(buf[off + 9 : e]))
            channels[ch.id] = ch
        off = e


def _read_chunk(
    record: bytes, off: int
) -> tuple[dict[int, McapChannel], bytes, _Index] | _OpenBadChunk:
    """The channels, decompressed records and messages (in those records) of the chunk
    record starting at byte ``off``, or the bad chunk if it fails decompression, its
    size or CRC check, or record parsing. A chunk record that cannot be parsed at all
    raises (a bad record)."""
    chunk = McapChunk.read(_stream(record))
    try:
        raw = _decompress(chunk.compression, chunk.data, chunk.uncompressed_size)
        if len(raw) != chunk.uncompressed_size:
            raise ValueError(f"decompressed to {len(raw)} bytes, not {chunk.uncompressed_size}")
        if chunk.uncompressed_crc and zlib.crc32(raw) != chunk.uncompressed_crc:
            raise ValueError("CRC mismatch")
        chans: dict[int, McapChannel] = {}
        msgs: _Index = {}
        _split_records(raw, chans, msgs)
    except Exception as exc:
        return _OpenBadChunk(
            off,
            chunk.message_start_time,
            chunk.message_end_time,
            str(exc) or type(exc).__name__,
        )
    return chans, raw, msgs


def _add_messages(into: Messages, buf: bytes, msgs: _Index) -> None:
    """Append the messages ``msgs`` found in ``buf`` to ``into``, channel by channel."""
    for cid, (lt, starts, ends) in msgs.items():
        have = into.get(cid)
        if have is None:
            have = into[cid] = ([], Payloads())
        have[0].extend(lt)
        have[1].extend(buf, starts, ends)


def _end_of_records(data: bytes | mmap.mmap, off: int) -> str | None:
    """Why no whole record starts at ``off`` (the file ends), or None if one does."""
    n = len(data)
    if off >= n:
        return f"file ends at byte {n} without a footer"
    if off + 9 > n:
        return f"file ends at byte {n} inside a record header"
    op, ln = struct.unpack_from("<BQ", data, off)
    if off + 9 + ln > n:
        return (
            f"file ends at byte {n} inside a {_opname(op)} record "
            f"(starting at byte {off}, {ln} bytes long)"
        )
    return None


def scan_file(path: Path, data: bytes | mmap.mmap) -> FileScan:
    """Walk the top-level records of ``data`` (the file's bytes, or the file mapped
    read-only); never raises past the header. Nothing kept refers to ``data``."""
    if not data:
        raise IngestError(path, "empty file (0 bytes)")
    if len(data) < len(MAGIC) and MAGIC.startswith(data):
        raise IngestError(path, f"file ends at byte {len(data)} inside the MCAP magic bytes")
    if data[: len(MAGIC)] != MAGIC:
        raise IngestError(path, "not an MCAP file (bad magic bytes at the start)")
    metadata: dict[str, dict[str, str]] = {}
    duplicate_metadata: list[str] = []
    channels: dict[int, McapChannel] = {}
    summary_channels: dict[int, McapChannel] = {}
    messages: Messages = {}
    bad_chunks: list[_OpenBadChunk] = []
    bad_records: list[str] = []
    footer = data_end = False
    end_problem: str | None = None
    n_records = 0
    unpack = struct.unpack_from
    off = 8
    last_bad: _OpenBadChunk | None = None
    while True:
        end_problem = _end_of_records(data, off)
        if end_problem is not None:
            break
        op, ln = unpack("<BQ", data, off)
        b = off + 9
        e = b + ln
        n_records += 1
        if op != Opcode.MESSAGE_INDEX:
            last_bad = None
        try:
            if op == Opcode.CHUNK:
                read = _read_chunk(data[b:e], off)
                if isinstance(read, _OpenBadChunk):
                    last_bad = read
                    bad_chunks.append(last_bad)
                else:
                    channels.update(read[0])
                    _add_messages(messages, read[1], read[2])
            elif op == Opcode.MESSAGE_INDEX:
                if last_bad is not None:
                    last_bad.channel_ids.add(unpack("<H", data, b)[0])
            elif op == Opcode.METADATA:
                md = McapMetadata.read(_stream(data[b:e]))
                if md.name in metadata:
                    duplicate_metadata.append(md.name)
                else:
                    metadata[md.name] = dict(md.metadata)
            elif op == Opcode.CHANNEL:
                ch = _channel_record(bytes(data[b:e]))
                (summary_channels if data_end else channels)[ch.id] = ch
            elif op == Opcode.MESSAGE and not data_end:
                record = data[off:e]
                found: _Index = {}
                _split_records(record, channels, found)
                _add_messages(messages, record, found)
            elif op == Opcode.DATA_END:
                data_end = True
            elif op == Opcode.FOOTER:
                footer = True
                if data[e : e + 8] != MAGIC:
                    end_problem = "footer not followed by the closing magic bytes"
                break
        except Exception as exc:
            bad_records.append(f"{_opname(op)} record at byte {off}: {exc}")
        off = e
    # channels lost with a bad chunk may be repeated in the summary section
    for cid, ch in summary_channels.items():
        channels.setdefault(cid, ch)
    return FileScan(
        metadata=metadata,
        duplicate_metadata=duplicate_metadata,
        channels=channels,
        summary_channels=summary_channels,
        messages=messages,
        bad_chunks=[c.closed() for c in bad_chunks],
        bad_records=bad_records,
        footer=footer,
        data_end=data_end,
        end_problem=end_problem,
        n_records=n_records,
    )
