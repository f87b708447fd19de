"""``read_trial``: one raw trial file -> :class:`~pipeline.data.Trial`, as a sequence of
phases, each returning its result and its quality flags:

1. map the file read-only and hash its bytes (``Trial.file_sha256``);
2. walk its records (:mod:`~pipeline.ingest.framing`; each channel's payloads packed
   in one buffer); a file with no readable record at all raises
   :class:`~pipeline.ingest.errors.IngestError`; the file is unmapped;
3. parse the trial-level metadata (:mod:`~pipeline.ingest.metadata`);
4. group channels by topic; decode the events, then every sample topic
   (:mod:`~pipeline.ingest.decode`);
5. fix time zero and flag what could not be decoded (:mod:`~pipeline.ingest.timebase`);
6. assemble each topic on its own grid (:mod:`~pipeline.ingest.assemble`), check that
   the required DAQ channels are there;
7. build the DAQ base grid, convert every topic to SI and bring the DAQ channels, the
   controller's and the table's signals onto the grid;
8. trial-level flags (``cut_off``, ``aborted``, ``short_pre_start``) and the ``ingest``
   processing step;
9. the records checked against the data (:mod:`~pipeline.ingest.record_checks`:
   ``missing_topic``, ``event_order``, ``truncated``, ``controller_record``).

The flags of the trial are those of the phases, in this order.

Memory (:mod:`pipeline.memory`): a phase frees what it has consumed as it goes,
topic by topic (a topic's payloads once decoded, its blocks once on its grid, its raw
samples once in SI), so the peak stays close to the size of the returned trial.
"""

from __future__ import annotations

import dataclasses
import hashlib
import mmap
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from pipeline.data import (
    SAMPLE_DTYPE,
    Channel,
    ChannelInfo,
    Event,
    FlagKind,
    ProcessingStep,
    QualityFlag,
    Trial,
    TrialMeta,
)
from pipeline.formats.raw import (
    DAQ_PREFIX,
    ENCODING_PROTOBUF,
    EVENTS_TOPIC,
    FORCE_CMD_TOPIC,
    META_TRIAL,
    SWITCHING_TOPIC,
    TABLE_DRIVE_TOPIC,
    required_daq_channels,
)
from pipeline.ingest.assemble import AssemblyError, Series, assemble_topic, to_channel
from pipeline.ingest.decode import (
    DECODERS,
    Blocks,
    decode_events,
    decode_pb_blocks,
    decode_pb_topics,
)
from pipeline.ingest.errors import IngestError
from pipeline.ingest.framing import FileScan, Payloads, scan_file
from pipeline.ingest.metadata import (
    TrialRecords,
    checked_channel_info,
    parse_trial,
    parse_trial_records,
)
from pipeline.ingest.record_checks import record_check_flags
from pipeline.ingest.timebase import (
    DaqGrid,
    daq_grid,
    daq_on_grid,
    hold_on_grid,
    interpolate_on_grid,
    time_zero,
)
from pipeline.memory import freed, read_only, same_samples, shared_all_true


def _scan_and_sha256(path: Path) -> tuple[FileScan, str]:
    """Walk the file's records and hash its bytes. The file is mapped read-only, not
    read into memory: the scan copies out only what it keeps, and the mapping is closed
    before the records are decoded."""
    with open(path, "rb") as fh:  # read-only
        if os.fstat(fh.fileno()).st_size == 0:
            return scan_file(path, b""), hashlib.sha256(b"").hexdigest()
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
            sha = hashlib.sha256(data).hexdigest()
            return scan_file(path, data), sha


def _require_readable(path: Path, scan: FileScan) -> None:
    if not scan.metadata and not scan.messages:
        why = scan.end_problem or "; ".join(scan.bad_records + [c.reason for c in scan.bad_chunks])
        raise IngestError(path, f"nothing readable in the file ({why or 'no records'})")


def _topics(scan: FileScan) -> tuple[dict[str, list[int]], list[QualityFlag]]:
    """The channel ids of each topic, and a flag for messages with no channel record."""
    by_topic: dict[str, list[int]] = {}
    for cid, ch in scan.channels.items():
        by_topic.setdefault(ch.topic, []).append(cid)
    unknown = [cid for cid in scan.messages if cid not in scan.channels]
    if not unknown:
        return by_topic, []
    n_msg = sum(len(scan.messages[c][0]) for c in unknown)
    flag = QualityFlag(
        FlagKind.DECODE_ERROR,
        detail=f"{n_msg} messages on channel ids {sorted(unknown)} with no channel record; dropped",
    )
    return by_topic, [flag]


def _events(
    scan: FileScan, by_topic: Mapping[str, list[int]]
) -> tuple[list[tuple[int, str, str]], list[QualityFlag]]:
    """``(log_time, event, text)`` of the events, sorted; they define time zero."""
    return decode_events(scan.messages.get(cid, ([], [])) for cid in by_topic.get(EVENTS_TOPIC, []))


@dataclass(frozen=True)
class _Decoded:
    """The decoded sample topics, in topic order, and their channel metadata."""

    blocks: dict[str, Blocks]
    channel_md: dict[str, dict[str, str]]
    flags: list[QualityFlag]


#: The payload bytes of the protobuf topics decoded in one pass
#: (:func:`~pipeline.ingest.decode.decode_pb_topics`): a copy of at most this much is
#: made on top of the payloads; a long run's topics go a few at a time.
DECODE_BATCH_BYTES = 1 << 20


def _topic_messages(
    topic: str, cids: list[int], scan: FileScan
) -> tuple[str | None, tuple[Sequence[int], Sequence[bytes]], list[QualityFlag]]:
    """One sample topic's encoding (None: dropped), its first channel's messages and its
    flags. The messages are taken out of ``scan``: they are freed once decoded."""
    messages: list[tuple[Sequence[int], Sequence[bytes]]]
    messages = [scan.messages.pop(c, ([], [])) for c in cids]
    ch = scan.channels[cids[0]]
    flags: list[QualityFlag] = []
    if len(cids) > 1:
        flags.append(
            QualityFlag(
                FlagKind.BAD_METADATA,
                topic,
                detail=f"{len(cids)} channels on one topic; only the first is read",
            )
        )
    if ch.message_encoding not in DECODERS:
        flags.append(
            QualityFlag(
                FlagKind.DECODE_ERROR,
                topic,
                detail=f"unsupported message encoding {ch.message_encoding!r}; topic dropped",
            )
        )
        return None, ([], []), flags
    return ch.message_encoding, messages[0], flags


def _decoded(topic: str, decode: Callable[[], Blocks], flags: list[QualityFlag]) -> Blocks | None:
    """``decode()``, or None with a ``decode_error`` flag added to ``flags``."""
    try:
        return decode()
    except ValueError as exc:
        flags.append(QualityFlag(FlagKind.DECODE_ERROR, topic, detail=f"{exc}; topic dropped"))
        return None


def _pb_batches(
    pending: list[tuple[str, tuple[Sequence[int], Sequence[bytes]]]],
) -> Iterator[list[tuple[str, tuple[Sequence[int], Sequence[bytes]]]]]:
    """The protobuf topics in batches of at most :data:`DECODE_BATCH_BYTES` of payload
    (a topic larger than that alone)."""
    batch: list[tuple[str, tuple[Sequence[int], Sequence[bytes]]]] = []
    size = 0
    for item in pending:
        n = _payload_bytes(item[1][1])
        if batch and size + n > DECODE_BATCH_BYTES:
            yield batch
            batch, size = [], 0
        batch.append(item)
        size += n
    if batch:
        yield batch


def _payload_bytes(payloads: Sequence[bytes]) -> int:
    return payloads.n_bytes if isinstance(payloads, Payloads) else sum(map(len, payloads))


def _decode_topics(scan: FileScan, by_topic: Mapping[str, list[int]]) -> _Decoded:
    """Decode every sample topic with its channel's encoding (the first channel of a
    topic); a topic that cannot be decoded is dropped with a flag. The messages are
    taken out of ``scan``, the protobuf topics a batch at a time (decoded in one pass),
    each batch's payloads freed once decoded; none are left in it afterwards."""
    blocks: dict[str, Blocks | None] = {}
    chan_md: dict[str, dict[str, str]] = {}
    flags: dict[str, list[QualityFlag]] = {}
    pending: list[tuple[str, tuple[Sequence[int], Sequence[bytes]]]] = []
    for topic, cids in sorted(by_topic.items()):
        if topic == EVENTS_TOPIC:
            continue
        encoding, messages, flags[topic] = _topic_messages(topic, cids, scan)
        if encoding is None:
            continue
        chan_md[topic] = dict(scan.channels[cids[0]].metadata)
        blocks[topic] = None  # its place in topic order
        if encoding == ENCODING_PROTOBUF:
            pending.append((topic, messages))
        else:
            blocks[topic] = _decoded(topic, partial(DECODERS[encoding], *messages), flags[topic])
    scan.messages.clear()  # the events' (decoded already), those without a channel record
    batches = list(_pb_batches(pending))
    pending.clear()
    while batches:
        batch = batches.pop(0)  # its payloads freed once decoded
        together = decode_pb_topics([m for _, m in batch])
        for k, (topic, m) in enumerate(batch):
            blocks[topic] = (
                together[k]
                if together is not None
                else _decoded(topic, partial(decode_pb_blocks, *m), flags[topic])
            )
        del batch, together, m
    kept = {topic: blk for topic, blk in blocks.items() if blk is not None}
    return _Decoded(
        kept,
        {t: md for t, md in chan_md.items() if t in kept},
        [f for topic_flags in flags.values() for f in topic_flags],
    )


def _unreadable_flags(
    scan: FileScan, blocks: Mapping[str, Blocks], start_ns: int
) -> list[QualityFlag]:
    """``decode_error`` for every block, chunk and record that could not be read."""
    flags: list[QualityFlag] = []
    for topic, blk in blocks.items():
        for lt, why in blk.bad:
            flags.append(
                QualityFlag(
                    FlagKind.DECODE_ERROR,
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
                FlagKind.DECODE_ERROR,
                topics[0] if len(topics) == 1 else None,
                (bc.start_ns - start_ns) * 1e-9,
                (bc.end_ns - start_ns) * 1e-9,
                detail=f"chunk at byte {bc.offset} unreadable ({bc.reason}); its messages are lost"
                + (f"; topics {', '.join(topics)}" if len(topics) > 1 else ""),
            )
        )
    for msg in scan.bad_records:
        flags.append(QualityFlag(FlagKind.DECODE_ERROR, detail=msg))
    return flags


def _topic_series(
    path: Path, topic: str, blk: Blocks, md: Mapping[str, str], start_ns: int, required: bool
) -> tuple[Series | None, ChannelInfo | None, list[QualityFlag]]:
    """One topic's metadata and series (None: dropped or empty) and its flags. A
    problem with a required channel raises; with another channel it drops the channel."""
    try:
        info = checked_channel_info(path, topic, md)
    except IngestError as exc:
        if required:
            raise
        return (
            None,
            None,
            [QualityFlag(FlagKind.BAD_METADATA, topic, detail=f"{exc.problem}; channel dropped")],
        )
    try:
        s, flags = assemble_topic(topic, blk, start_ns)
    except AssemblyError as exc:
        if required:
            raise IngestError(path, f"{topic}: {exc}", topic) from None
        dropped = QualityFlag(FlagKind.DECODE_ERROR, topic, detail=f"{exc}; channel dropped")
        return None, None, [*exc.flags, dropped]
    if s is None:
        return None, None, flags
    rate_from_period = 1e9 / s.period_ns
    if abs(rate_from_period - info.sample_rate_hz) > 1e-6 * info.sample_rate_hz:
        flags.append(
            QualityFlag(
                FlagKind.BAD_METADATA,
                topic,
                detail=f"sample_rate_hz {info.sample_rate_hz:g} but blocks have period_ns "
                f"{s.period_ns} ({rate_from_period:g} Hz); the blocks are used",
            )
        )
    return s, info, flags


@dataclass(frozen=True)
class _Assembled:
    """The topics kept, each on its own grid, with their channel metadata."""

    series: dict[str, Series]
    infos: dict[str, ChannelInfo]
    flags: list[QualityFlag]


def _assemble_topics(
    path: Path, decoded: _Decoded, required: frozenset[str], start_ns: int
) -> _Assembled:
    """Assemble every decoded topic in topic order; a required DAQ channel that cannot
    be used raises, another one is dropped with a flag. The blocks are taken out of
    ``decoded`` as they are assembled (a topic's blocks are freed once it is on its
    grid, unless its samples are the grid's as they are)."""
    series: dict[str, Series] = {}
    infos: dict[str, ChannelInfo] = {}
    flags: list[QualityFlag] = []
    for topic in list(decoded.blocks):
        md = decoded.channel_md[topic]
        s, info, topic_flags = _topic_series(
            path, topic, decoded.blocks.pop(topic), md, start_ns, topic in required
        )
        flags += topic_flags
        if s is not None and info is not None:
            series[topic] = s
            infos[topic] = info
    return _Assembled(series, infos, flags)


def _require_daq_channels(
    path: Path,
    required: frozenset[str],
    series: Mapping[str, Series],
    by_topic: Mapping[str, list[int]],
    scan: FileScan,
) -> None:
    """Raise if a required DAQ channel has no samples; in a file that is cut off
    (no footer), say so first: the cut, not the wiring, is then the likely cause."""
    for topic in sorted(required):
        if topic not in series:
            if scan.end_problem and not scan.footer and not series:
                raise IngestError(
                    path,
                    f"cut off before any sample was complete: {scan.end_problem}; "
                    f"no sample of the required DAQ channel {topic} before the cut",
                    topic,
                )
            why = "has no readable samples" if topic in by_topic else "is missing"
            if topic not in by_topic and scan.bad_chunks:
                why += " (a corrupt chunk may have held its channel record)"
            if scan.end_problem and not scan.footer:
                why += f" (the file is cut off: {scan.end_problem})"
            raise IngestError(path, f"required DAQ channel {topic} {why}", topic)


def _lost_at_end_flags(
    series: Mapping[str, Series], grid: DaqGrid, start_ns: int
) -> list[QualityFlag]:
    """``lost_blocks`` for a DAQ channel that ends at least one of its blocks before the
    DAQ base grid does (lost blocks at the very end of a topic leave no seq gap)."""
    grid_end = grid.t0_ns + (grid.n - 1) * grid.period_ns
    flags: list[QualityFlag] = []
    for topic, s in series.items():
        if not topic.startswith(DAQ_PREFIX):
            continue
        end = s.t0_ns + (s.raw.size - 1) * s.period_ns
        short = grid_end - end
        if short >= s.block_size * s.period_ns:
            flags.append(
                QualityFlag(
                    FlagKind.LOST_BLOCKS,
                    topic,
                    (end + s.period_ns - start_ns) * 1e-9,
                    (grid_end - start_ns) * 1e-9,
                    count=int(short // s.period_ns),
                    detail=f"after seq {s.last_seq}, the last block received: the channel "
                    f"ends {short * 1e-9:.3f} s before the other DAQ channels",
                )
            )
    return flags


def _not_followed(path: Path) -> None:
    """Raise for a symbolic link whose target lies outside the file's folder (a day
    folder's trials are its own files; a link out of it is never followed)."""
    if not path.is_symlink():
        return
    if not path.exists():
        raise IngestError(path, f"a symbolic link to {os.readlink(path)!r}, which does not exist")
    target = path.resolve()
    if not target.is_relative_to(path.parent.resolve()):
        raise IngestError(
            path,
            f"a symbolic link to {os.readlink(path)!r}, outside the day folder; not followed",
        )


@dataclass(frozen=True)
class _OnGrid:
    """Every topic in SI at its own instants, and the DAQ channels on the base grid."""

    channels: dict[str, Channel]
    daq: dict[str, np.ndarray]
    flags: list[QualityFlag]
    steps: list[ProcessingStep]  # resample_daq_channel


def _channels_on_grid(assembled: _Assembled, start_ns: int, grid: DaqGrid) -> _OnGrid:
    """Convert every topic to SI (with its ``nonfinite`` / ``clipped`` flags) and bring
    each DAQ channel onto the base grid (with its ``resample_daq_channel`` step)."""
    channels: dict[str, Channel] = {}
    daq_si: dict[str, np.ndarray] = {}
    flags: list[QualityFlag] = []
    steps: list[ProcessingStep] = []
    times: dict[tuple[int, int, int], np.ndarray] = {}  # one t_s per set of instants
    valid: dict[int, np.ndarray] = {}  # one all-true mask per length
    for topic, s in assembled.series.items():
        key = (s.t0_ns, s.period_ns, s.raw.size)
        info = assembled.infos[topic]
        channel, own_rel_ns, topic_flags = to_channel(s, info, start_ns, times.get(key))
        s = assembled.series[topic] = _without_samples(s)  # the raw samples are freed
        flags += topic_flags
        t_s = times.setdefault(key, read_only(channel.t_s))
        channel = dataclasses.replace(channel, t_s=t_s, valid=shared_all_true(channel.valid, valid))
        channels[topic] = channel
        if not topic.startswith(DAQ_PREFIX):
            continue
        out, step = daq_on_grid(s, channel, own_rel_ns, grid)
        if step is not None:
            steps.append(step)
        if out.shape == channel.values_si.shape and same_samples(out, channel.values_si):
            # on the grid, nothing invalid: the same samples, one (read-only) array
            out = read_only(channel.values_si)
        daq_si[topic[len(DAQ_PREFIX) :]] = out
    on_grid = next((t for t in times.values() if np.array_equal(t, grid.t_s)), None)
    if on_grid is not None:  # the DAQ's own instants are the grid's: one array
        for topic, ch in channels.items():
            if ch.t_s is on_grid:
                channels[topic] = dataclasses.replace(ch, t_s=grid.t_s)
    return _OnGrid(channels, daq_si, flags, steps)


def _without_samples(s: Series) -> Series:
    """``s`` once in SI: its grid as it was (instants, size, block size, last seq), its
    raw samples and ``present`` freed (:func:`~pipeline.memory.freed` stand-ins of the
    same size). Only the grid is read after the SI conversion."""
    n = s.raw.shape
    return dataclasses.replace(s, raw=freed(n, np.float64(np.nan)), present=freed(n, np.True_))


_Align = Callable[[Series, Channel, int, np.ndarray], np.ndarray]


def _aligned(
    align: _Align, topic: str, assembled: _Assembled, on_grid: _OnGrid, start_ns: int, grid: DaqGrid
) -> np.ndarray | None:
    """``topic`` brought onto the DAQ grid by ``align`` (None if the file has none)."""
    ch = on_grid.channels.get(topic)
    if ch is None:
        return None
    aligned = align(assembled.series[topic], ch, start_ns, grid.rel_ns)
    return np.asarray(aligned, dtype=SAMPLE_DTYPE)  # as the samples are held


def _trial_flags(
    records: TrialRecords,
    end_problem: str | None,
    grid: DaqGrid,
    starts: Sequence[int],
    pre_start_required_s: float,
) -> list[QualityFlag]:
    """``cut_off``, ``aborted`` and ``short_pre_start``."""
    flags: list[QualityFlag] = []
    if not records.has_end:
        flags.append(
            QualityFlag(
                FlagKind.CUT_OFF,
                detail="no trial_end record"
                + (f"; {end_problem}" if end_problem else "")
                + f"; data up to {grid.t_s[-1]:.3f} s",
            )
        )
    elif end_problem:
        flags.append(
            QualityFlag(FlagKind.CUT_OFF, detail=f"{end_problem} (after the trial_end record)")
        )
    if records.status == "aborted":
        flags.append(QualityFlag(FlagKind.ABORTED, detail=records.end_reason or "no reason given"))
    P = grid.period_ns
    n_pre = int(np.count_nonzero(grid.rel_ns < 0))
    if starts and n_pre * P < pre_start_required_s * 1e9 * (1 - 1e-9):
        flags.append(
            QualityFlag(
                FlagKind.SHORT_PRE_START,
                detail=f"{n_pre * P * 1e-9:.3f} s of data before the start event, "
                f"{pre_start_required_s:g} s required",
            )
        )
    return flags


def _ingest_step(path: Path, sha: str, start_ns: int, grid: DaqGrid) -> ProcessingStep:
    return ProcessingStep(
        "ingest",
        {
            "file": path.name,
            "sha256": sha,
            "start_ns": start_ns,
            "daq_t0_ns": grid.t0_ns,
            "daq_period_ns": grid.period_ns,
            "n_samples": int(grid.n),
            "controller_alignment": "zero_order_hold",
            "table_alignment": "linear",
        },
    )


def read_trial(path: Path | str, *, pre_start_required_s: float = 0.5) -> Trial:
    """Read one raw trial file (opened read-only) into SI values on the DAQ time base, every
    topic at its own instants, with its flags; less than ``pre_start_required_s`` of quiet
    data before the ``start`` event gives flag ``short_pre_start``.

    Raises
    ------
    IngestError
        The file cannot be used: not MCAP or nothing readable, cut off before any
        sample, a symbolic link out of its folder, no ``trial`` / ``rig`` record (or
        ``controller`` for a controlled trial), an unsupported ``format_version``, bad
        metadata (a required channel's calibration included), a missing required DAQ
        channel.
    FileNotFoundError
        ``path`` does not exist.
    """
    path = Path(path)
    _not_followed(path)
    scan, sha = _scan_and_sha256(path)
    _require_readable(path, scan)
    records = parse_trial_records(path, scan.metadata, scan.duplicate_metadata, scan.end_problem)
    by_topic, topic_flags = _topics(scan)
    events_raw, event_flags = _events(scan, by_topic)
    starts = [lt for lt, ev, _ in events_raw if ev == "start"]
    decoded = _decode_topics(scan, by_topic)
    start_ns, zero_flags = time_zero(starts, decoded.blocks)
    unreadable = _unreadable_flags(scan, decoded.blocks, start_ns)
    required = frozenset(DAQ_PREFIX + n for n in required_daq_channels(records.rig.n_stories))
    assembled = _assemble_topics(path, decoded, required, start_ns)
    _require_daq_channels(path, required, assembled.series, by_topic, scan)
    grid = daq_grid(assembled.series, start_ns)
    on_grid = _channels_on_grid(assembled, start_ns, grid)
    force = _aligned(hold_on_grid, FORCE_CMD_TOPIC, assembled, on_grid, start_ns, grid)
    switching = _aligned(hold_on_grid, SWITCHING_TOPIC, assembled, on_grid, start_ns, grid)
    table = _aligned(interpolate_on_grid, TABLE_DRIVE_TOPIC, assembled, on_grid, start_ns, grid)
    flags = (
        *records.flags,
        *topic_flags,
        *event_flags,
        *decoded.flags,
        *zero_flags,
        *unreadable,
        *assembled.flags,
        *on_grid.flags,
        *_lost_at_end_flags(assembled.series, grid, start_ns),
        *_trial_flags(records, scan.end_problem, grid, starts, pre_start_required_s),
    )
    trial = Trial(
        path=path,
        stem=path.stem,
        file_sha256=sha,
        meta=records.meta,
        rig=records.rig,
        controller=records.controller,
        status=records.status,
        end_reason=records.end_reason,
        start_time_ns=start_ns,
        t_s=grid.t_s,
        daq=on_grid.daq,
        channels=on_grid.channels,
        controller_force_cmd_N=force,
        controller_switching=switching,
        table_drive_m_s2=table,
        events=tuple(Event((lt - start_ns) * 1e-9, ev, txt) for lt, ev, txt in events_raw),
        flags=flags,
        steps=(_ingest_step(path, sha, start_ns, grid), *on_grid.steps),
    )
    checks = record_check_flags(trial)
    return dataclasses.replace(trial, flags=(*flags, *checks)) if checks else trial


def read_trial_meta(path: Path | str) -> TrialMeta | None:
    """The ``trial`` record of a file :func:`read_trial` refused, where it can still be
    read (None where it cannot: no trial record, not MCAP, a link out of the day), so
    that a failed earthquake trial keeps its rows in Table 1, with empty cells."""
    path = Path(path)
    try:
        _not_followed(path)
        scan, _ = _scan_and_sha256(path)
        md = scan.metadata.get(META_TRIAL)
        return parse_trial(path, md) if md is not None else None
    except (IngestError, OSError):
        return None
