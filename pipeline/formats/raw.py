"""The lab's raw log format (MCAP, ``format_version`` 1): constants, schemas and a writer.

This module is the code side of ``docs/raw-format.md``. It holds the names the format
promises (topics, metadata records, schema names), the two schemas of
``shaketable.SampleBlock`` (a protobuf ``FileDescriptorSet`` built at run time and a
JSON schema), the ``shaketable.Event`` JSON schema, a fast hand-written protobuf
encoder for sample blocks, and :class:`RawTrialWriter`, which writes one trial file on
top of :class:`mcap.writer.Writer` (zstd-compressed chunks).

Writing never depends on :mod:`pipeline.ingest`; the ingest never depends on the writer
(it reads only what ``docs/raw-format.md`` promises).

Wire format of a protobuf ``SampleBlock`` (proto3, what :func:`encode_sample_block_pb`
writes, byte for byte what the protobuf library writes)::

    0x08 varint(t0_ns)        field 1, int64  (two's complement, 10 bytes if negative)
    0x10 varint(period_ns)    field 2, int64
    0x18 varint(seq)          field 3, uint64
    0x22 varint(8 n) <f8 x n  field 4, packed repeated double

Fields equal to zero (and an empty ``values``) are omitted, as proto3 does.
"""

from __future__ import annotations

import heapq
import json
import logging
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
from google.protobuf import descriptor_pb2
from google.protobuf.message import Message
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

log = logging.getLogger(__name__)

# ----------------------------------------------------------------------------- names

#: The only format version this code writes and reads.
FORMAT_VERSION = "1"

SAMPLE_BLOCK_SCHEMA_NAME = "shaketable.SampleBlock"
EVENT_SCHEMA_NAME = "shaketable.Event"

#: Message encodings a sample-block channel may use.
ENCODING_PROTOBUF = MessageEncoding.Protobuf  # "protobuf"
ENCODING_JSON = MessageEncoding.JSON  # "json"
SAMPLE_BLOCK_ENCODINGS = (ENCODING_PROTOBUF, ENCODING_JSON)

DAQ_PREFIX = "/daq/"
EVENTS_TOPIC = "/events"
FORCE_CMD_TOPIC = "/controller/force_cmd"
SWITCHING_TOPIC = "/controller/switching"
TABLE_DRIVE_TOPIC = "/table/drive"

#: Metadata record names.
META_TRIAL = "trial"
META_RIG = "rig"
META_CONTROLLER = "controller"
META_TRIAL_END = "trial_end"

TRIAL_KINDS = ("identification", "earthquake", "actuator_identification")
CONTROL_LAWS = ("none", "lqr", "bang_bang", "modified_bang_bang")
END_STATUSES = ("completed", "aborted")
EVENT_KINDS = ("start", "stop", "abort", "marker")
DAQ_QUANTITIES = ("displacement", "acceleration", "velocity", "force", "command")


#: Optional DAQ channel key: the ADC's resolution in bits. Its codes are two's
#: complement, ``-2**(bits-1) .. 2**(bits-1) - 1`` of ``2 range_v / 2**bits`` volts each,
#: so the bottom code reads ``-range_v`` and the top one ``range_v`` minus one LSB.
ADC_BITS_KEY = "adc_bits"
#: The resolutions a channel's ``adc_bits`` may state (inclusive).
ADC_BITS_LIMITS = (2, 32)


def adc_lsb_v(range_v: float, bits: int) -> float:
    """One code of a ``bits``-bit ADC over +-``range_v``: ``2 range_v / 2**bits`` volts."""
    return 2.0 * range_v / 2**bits


def adc_code_limits_v(range_v: float, bits: int) -> tuple[float, float]:
    """The volts of the bottom and top codes of a two's-complement ``bits``-bit ADC over
    +-``range_v``: ``(-range_v, range_v - 1 LSB)``. A sample at either is saturated."""
    lsb = adc_lsb_v(range_v, bits)
    return -(2 ** (bits - 1)) * lsb, (2 ** (bits - 1) - 1) * lsb


def required_daq_channels(n_stories: int) -> tuple[str, ...]:
    """Names of the DAQ channels every trial must carry: ``base_disp``, ``base_acc``
    and ``floor<i>_acc`` for every story. A floor's displacement transducer
    (``floor<i>_disp``) may be absent: its displacement and velocity are then estimated
    through the identified model (docs/sensor-layouts.md)."""
    names = ["base_disp", "base_acc"]
    for i in range(1, n_stories + 1):
        names.append(f"floor{i}_acc")
    return tuple(names)


# --------------------------------------------------------------------------- schemas

_PROTO_FILE_NAME = "shaketable/sample_block.proto"


def sample_block_file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    """The ``shaketable.SampleBlock`` message as a protobuf ``FileDescriptorProto``."""
    fdp = descriptor_pb2.FileDescriptorProto(
        name=_PROTO_FILE_NAME, package="shaketable", syntax="proto3"
    )
    msg = fdp.message_type.add(name="SampleBlock")
    F = descriptor_pb2.FieldDescriptorProto
    for name, number, ftype, label in (
        ("t0_ns", 1, F.TYPE_INT64, F.LABEL_OPTIONAL),
        ("period_ns", 2, F.TYPE_INT64, F.LABEL_OPTIONAL),
        ("seq", 3, F.TYPE_UINT64, F.LABEL_OPTIONAL),
        ("values", 4, F.TYPE_DOUBLE, F.LABEL_REPEATED),  # proto3: packed by default
    ):
        msg.field.add(name=name, number=number, type=ftype, label=label, json_name=name)
    return fdp


def sample_block_schema_protobuf() -> bytes:
    """Schema data for the protobuf encoding: a serialized ``FileDescriptorSet``."""
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(sample_block_file_descriptor())
    return fds.SerializeToString()


#: JSON schema of a ``shaketable.SampleBlock`` in the ``json`` message encoding.
SAMPLE_BLOCK_JSONSCHEMA: Mapping[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SAMPLE_BLOCK_SCHEMA_NAME,
    "type": "object",
    "properties": {
        "t0_ns": {"type": "integer", "description": "lab clock (ns since epoch) of values[0]"},
        "period_ns": {"type": "integer", "description": "sample period (ns)"},
        "seq": {"type": "integer", "minimum": 0, "description": "block counter on the topic"},
        "values": {"type": "array", "items": {"type": "number"}},
    },
    "required": ["t0_ns", "period_ns", "seq", "values"],
}

#: JSON schema of a ``shaketable.Event`` (topic ``/events``, message encoding ``json``).
EVENT_JSONSCHEMA: Mapping[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": EVENT_SCHEMA_NAME,
    "type": "object",
    "properties": {
        "event": {"type": "string", "enum": list(EVENT_KINDS)},
        "text": {"type": "string"},
    },
    "required": ["event", "text"],
}


def sample_block_schema_json() -> bytes:
    """The JSON Schema of a JSON-encoded sample block, as the MCAP schema's bytes."""
    return json.dumps(SAMPLE_BLOCK_JSONSCHEMA, sort_keys=True).encode()


def event_schema_json() -> bytes:
    """The JSON Schema of an ``/events`` message, as the MCAP schema's bytes."""
    return json.dumps(EVENT_JSONSCHEMA, sort_keys=True).encode()


def sample_block_message_class() -> type[Message]:
    """A protobuf message class for ``shaketable.SampleBlock`` (tests and tools only;
    the writer and the ingest encode and decode by hand)."""
    from google.protobuf import descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    pool.Add(sample_block_file_descriptor())
    desc = pool.FindMessageTypeByName(SAMPLE_BLOCK_SCHEMA_NAME)
    return message_factory.GetMessageClass(desc)


# -------------------------------------------------------------------------- encoding

_U64 = 1 << 64


def encode_varint(value: int) -> bytes:
    """Protobuf base-128 varint of an unsigned 64-bit value (``0 <= value < 2**64``)."""
    if value < 0 or value >= _U64:
        raise ValueError(f"varint value {value} outside [0, 2**64)")
    out = bytearray()
    while value > 0x7F:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _int64_varint(value: int, name: str) -> bytes:
    if not -(1 << 63) <= value < (1 << 63):
        raise ValueError(f"{name}={value} does not fit in int64")
    return encode_varint(value + _U64 if value < 0 else value)


def encode_sample_block_pb(t0_ns: int, period_ns: int, seq: int, values: np.ndarray) -> bytes:
    """Serialize one ``shaketable.SampleBlock`` in the protobuf wire format: ``t0_ns`` (the
    lab clock of ``values[0]``) and ``period_ns`` as int64, ``seq`` as uint64, the values
    as packed little-endian doubles; identical to ``SampleBlock(...).SerializeToString()``
    of the protobuf library.
    """
    parts: list[bytes] = []
    if t0_ns:
        parts += [b"\x08", _int64_varint(int(t0_ns), "t0_ns")]
    if period_ns:
        parts += [b"\x10", _int64_varint(int(period_ns), "period_ns")]
    if seq:
        if seq < 0:
            raise ValueError(f"seq={seq} must be >= 0 (uint64)")
        parts += [b"\x18", encode_varint(int(seq))]
    payload = np.ascontiguousarray(values, dtype="<f8").tobytes()
    if payload:
        parts += [b"\x22", encode_varint(len(payload)), payload]
    return b"".join(parts)


def encode_sample_block_json(t0_ns: int, period_ns: int, seq: int, values: np.ndarray) -> bytes:
    """Serialize one ``shaketable.SampleBlock`` in the ``json`` encoding.

    Non-finite values are written as the JSON extensions ``NaN``/``Infinity`` (what
    Python's :mod:`json` reads back); every float is written with full precision.
    """
    doc = {
        "t0_ns": int(t0_ns),
        "period_ns": int(period_ns),
        "seq": int(seq),
        "values": np.asarray(values, dtype=np.float64).tolist(),
    }
    return json.dumps(doc, separators=(",", ":")).encode()


def encode_event(event: str, text: str) -> bytes:
    """An ``/events`` message's JSON bytes (``event``: start, stop, abort or marker)."""
    return json.dumps({"event": event, "text": text}).encode()


# ---------------------------------------------------------------------------- writer


@dataclass(frozen=True)
class BlockStream:
    """A sampled signal to be cut into consecutive blocks on one topic.

    Block ``k`` (``seq = first_seq + k``) holds ``values[k*block_size:(k+1)*block_size]``
    and starts at ``t0_ns + k*block_size*period_ns``. Blocks whose seq is in
    ``skip_seqs`` are not written (fault injection: lost blocks).
    """

    topic: str
    t0_ns: int
    period_ns: int
    values: np.ndarray
    block_size: int = 100
    first_seq: int = 0
    skip_seqs: frozenset[int] = field(default_factory=frozenset)

    def blocks(self) -> Iterator[tuple[int, int, np.ndarray]]:
        """Yield ``(block_t0_ns, seq, values)`` in time order."""
        if self.block_size < 1:
            raise ValueError(f"block_size must be >= 1, got {self.block_size}")
        if self.period_ns <= 0:
            raise ValueError(f"{self.topic}: period_ns must be > 0, got {self.period_ns}")
        v = np.asarray(self.values, dtype=np.float64)
        if v.ndim != 1:
            raise ValueError(f"{self.topic}: values must be 1-D, got shape {v.shape}")
        for k, i0 in enumerate(range(0, v.size, self.block_size)):
            seq = self.first_seq + k
            if seq in self.skip_seqs:
                continue
            yield int(self.t0_ns) + i0 * int(self.period_ns), seq, v[i0 : i0 + self.block_size]


_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}


def _check_str_map(what: str, data: Mapping[str, str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for k, v in data.items():
        if not isinstance(k, str) or not isinstance(v, str):
            raise TypeError(
                f"{what}: every key and value must be a str (docs/raw-format.md), "
                f"got {k!r}: {type(v).__name__}"
            )
        out[k] = v
    return out


class RawTrialWriter:
    """Write one trial file in the lab's raw format.

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file to create.
    chunk_size : int
        Target uncompressed chunk size in bytes (default 1 MiB).
    compression : {"zstd", "lz4", ""}
        Chunk compression.
    encoding : {"protobuf", "json"}
        Default message encoding of sample-block channels.
    overwrite : bool
        Replace an existing file (default: refuse).

    Examples
    --------
    >>> with RawTrialWriter(path) as w:                          # doctest: +SKIP
    ...     w.add_metadata("trial", {...}); w.add_metadata("rig", {...})
    ...     w.add_channel("/daq/base_acc", {"unit": "g", ...})
    ...     w.write_event(start_ns, "start", "")
    ...     w.write_blocks("/daq/base_acc", t0_ns, 1_000_000, volts)
    ...     w.end_trial("completed", "")

    Notes
    -----
    A message's log time and publish time are its block's ``t0_ns``; its MCAP
    sequence is the block's ``seq`` (mod 2**32). ``end_trial`` first closes the chunk in
    progress, so the ``trial_end`` record follows all the data it vouches for. A file
    that is not closed has no summary section; tests emulate a crash by truncating.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_size: int = 1 << 20,
        compression: str = "zstd",
        encoding: str = ENCODING_PROTOBUF,
        overwrite: bool = False,
    ) -> None:
        if compression not in _COMPRESSION:
            raise ValueError(
                f"compression must be one of {sorted(_COMPRESSION)}, got {compression!r}"
            )
        self._check_encoding(encoding)
        self.path = Path(path)
        self._default_encoding = encoding
        self._file: IO[bytes] = open(self.path, "wb" if overwrite else "xb")  # noqa: SIM115
        self._writer = Writer(
            self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression]
        )
        self._writer.start(profile="", library="shaketable-pipeline rawformat")
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}  # topic -> (channel id, encoding)
        self._closed = False
        self._ended = False

    # -- context manager
    def __enter__(self) -> RawTrialWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @staticmethod
    def _check_encoding(encoding: str) -> None:
        if encoding not in SAMPLE_BLOCK_ENCODINGS:
            raise ValueError(f"encoding must be one of {SAMPLE_BLOCK_ENCODINGS}, got {encoding!r}")

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: writer is closed")

    def _schema(self, key: str) -> int:
        if key not in self._schema_ids:
            if key == ENCODING_PROTOBUF:
                sid = self._writer.register_schema(
                    SAMPLE_BLOCK_SCHEMA_NAME,
                    SchemaEncoding.Protobuf,
                    sample_block_schema_protobuf(),
                )
            elif key == ENCODING_JSON:
                sid = self._writer.register_schema(
                    SAMPLE_BLOCK_SCHEMA_NAME, SchemaEncoding.JSONSchema, sample_block_schema_json()
                )
            else:  # events
                sid = self._writer.register_schema(
                    EVENT_SCHEMA_NAME, SchemaEncoding.JSONSchema, event_schema_json()
                )
            self._schema_ids[key] = sid
        return self._schema_ids[key]

    # -- records
    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a metadata record (every value a string; lists as JSON)."""
        self._check_open()
        self._writer.add_metadata(name, _check_str_map(f"metadata {name!r}", data))

    def add_channel(
        self, topic: str, metadata: Mapping[str, str], encoding: str | None = None
    ) -> int:
        """Register a sample-block topic; returns its MCAP channel id."""
        self._check_open()
        enc = self._default_encoding if encoding is None else encoding
        self._check_encoding(enc)
        if topic in self._channels:
            raise ValueError(f"{self.path}: topic {topic!r} already registered")
        cid = self._writer.register_channel(
            topic=topic,
            message_encoding=enc,
            schema_id=self._schema(enc),
            metadata=_check_str_map(f"channel {topic!r} metadata", metadata),
        )
        self._channels[topic] = (cid, enc)
        return cid

    def write_block(
        self, topic: str, t0_ns: int, period_ns: int, seq: int, values: np.ndarray
    ) -> None:
        """Write one sample block (log time = publish time = ``t0_ns``)."""
        self._check_open()
        try:
            cid, enc = self._channels[topic]
        except KeyError:
            raise ValueError(
                f"{self.path}: topic {topic!r} is not registered (call add_channel first)"
            ) from None
        if enc == ENCODING_PROTOBUF:
            data = encode_sample_block_pb(t0_ns, period_ns, seq, values)
        else:
            data = encode_sample_block_json(t0_ns, period_ns, seq, values)
        self._writer.add_message(
            cid, log_time=int(t0_ns), data=data, publish_time=int(t0_ns), sequence=seq % (1 << 32)
        )

    def write_blocks(
        self,
        topic: str,
        t0_ns: int,
        period_ns: int,
        values: np.ndarray,
        block_size: int = 100,
        first_seq: int = 0,
        encoding: str | None = None,
        skip_seqs: Iterable[int] = (),
    ) -> int:
        """Write ``values`` as consecutive blocks on ``topic``; returns the next seq.

        ``encoding``, if given, must be the channel's (it is fixed by
        :meth:`add_channel`). Blocks with a seq in ``skip_seqs`` are dropped.
        """
        if (
            encoding is not None
            and topic in self._channels
            and self._channels[topic][1] != encoding
        ):
            raise ValueError(
                f"{self.path}: topic {topic!r} was registered with encoding "
                f"{self._channels[topic][1]!r}, not {encoding!r}"
            )
        stream = BlockStream(
            topic, t0_ns, period_ns, np.asarray(values), block_size, first_seq, frozenset(skip_seqs)
        )
        for bt0, seq, v in stream.blocks():
            self.write_block(topic, bt0, period_ns, seq, v)
        return first_seq + -(-len(stream.values) // block_size)

    def write_interleaved(
        self, streams: Sequence[BlockStream], events: Sequence[tuple[int, str, str]] = ()
    ) -> None:
        """Write several topics' blocks (and events) merged in time order, as a live
        recorder would: blocks sorted by start time, ties in the order given."""

        def tagged(k: int, s: BlockStream) -> Iterator[tuple[int, int, int, str, Any]]:
            for t, seq, v in s.blocks():
                yield t, k, seq, s.topic, v

        its = [tagged(k, s) for k, s in enumerate(streams)]
        its.append(((t, -1, 0, ev, txt) for t, ev, txt in sorted(events, key=lambda e: e[0])))
        period = {s.topic: s.period_ns for s in streams}
        for t, k, seq, topic_or_event, payload in heapq.merge(*its, key=lambda r: (r[0], r[1])):
            if k < 0:
                self.write_event(t, topic_or_event, payload)
            else:
                self.write_block(topic_or_event, t, period[topic_or_event], seq, payload)

    def write_event(self, t_ns: int, event: str, text: str = "") -> None:
        """Write an event on ``/events`` (registered on first use)."""
        self._check_open()
        if event not in EVENT_KINDS:
            raise ValueError(f"event must be one of {EVENT_KINDS}, got {event!r}")
        if EVENTS_TOPIC not in self._channels:
            cid = self._writer.register_channel(
                topic=EVENTS_TOPIC,
                message_encoding=ENCODING_JSON,
                schema_id=self._schema("event"),
                metadata={},
            )
            self._channels[EVENTS_TOPIC] = (cid, "event")
        cid = self._channels[EVENTS_TOPIC][0]
        self._writer.add_message(
            cid, log_time=int(t_ns), data=encode_event(event, text), publish_time=int(t_ns)
        )

    def end_trial(self, status: str = "completed", reason: str = "") -> None:
        """Close the chunk in progress and write the ``trial_end`` record."""
        self._check_open()
        if status not in END_STATUSES:
            raise ValueError(f"status must be one of {END_STATUSES}, got {status!r}")
        if self._ended:
            raise ValueError(f"{self.path}: trial_end already written")
        self._writer.flush()
        self._writer.add_metadata(META_TRIAL_END, {"status": status, "reason": reason})
        self._ended = True

    def close(self) -> None:
        """Finish the file (summary section, footer) and close it."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            self._file.close()


__all__ = [
    "ADC_BITS_KEY",
    "ADC_BITS_LIMITS",
    "CONTROL_LAWS",
    "DAQ_PREFIX",
    "ENCODING_JSON",
    "ENCODING_PROTOBUF",
    "END_STATUSES",
    "EVENTS_TOPIC",
    "EVENT_JSONSCHEMA",
    "EVENT_KINDS",
    "EVENT_SCHEMA_NAME",
    "FORCE_CMD_TOPIC",
    "FORMAT_VERSION",
    "SAMPLE_BLOCK_JSONSCHEMA",
    "SAMPLE_BLOCK_SCHEMA_NAME",
    "SWITCHING_TOPIC",
    "TABLE_DRIVE_TOPIC",
    "TRIAL_KINDS",
    "BlockStream",
    "RawTrialWriter",
    "adc_code_limits_v",
    "adc_lsb_v",
    "encode_sample_block_json",
    "encode_sample_block_pb",
    "encode_varint",
    "required_daq_channels",
    "sample_block_file_descriptor",
    "sample_block_message_class",
    "sample_block_schema_json",
    "sample_block_schema_protobuf",
]
