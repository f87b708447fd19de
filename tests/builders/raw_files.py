"""Synthetic raw trial files for tests (and benchmarks), written with
:class:`pipeline.formats.raw.RawTrialWriter`.

:func:`write_raw_trial` writes one small, fully known trial (by default 3 stories,
1000 Hz DAQ, 500 Hz controller, 200 Hz table drive, 3 s after a 0.5 s quiet lead-in
before the ``start`` event) and returns a :class:`SyntheticTrial` holding the truth:
every topic's sample instants (lab clock, ns), engineering values before quantization,
the quantized volts actually written and the quantization step in engineering units.
Keyword arguments inject the faults the ingest must catch (lost blocks, NaN bursts,
clipping, missing channels or metadata, other format versions, no ``trial_end``).
:func:`truncate_file` and :func:`corrupt_chunk` damage a written file afterwards;
:func:`tree_sha256` fingerprints a folder to prove it was not modified;
:func:`copy_day` copies a raw day (or some of its trials, with their truth) into files
that can be changed.

:func:`read_raw` reads any valid raw file record by record (the ``mcap`` package's reader,
blocks decoded with the protobuf library or ``json``, never with the ingest under test)
and :func:`write_raw` writes it back, so that a fault can be made by editing a valid
file (:mod:`tests.builders.faults`); :func:`top_records`, :func:`chunks`,
:func:`chunk_payload` and :func:`chunk_messages` walk the MCAP framing with
:mod:`struct` for byte-level damage.

DAQ channels are quantized by a 16-bit two's-complement ADC over +-range_v (step
2 range_v / 2**16, codes -2**15 .. 2**15 - 1): they saturate at -range_v and at
range_v - 1 LSB, and the channel metadata says ``adc_bits`` = "16" (``adc_bits=None``
leaves the key out, as an older DAQ would).

Usage::

    from tests.builders.raw_files import write_raw_trial
    truth = write_raw_trial(tmp_path / "01-x.mcap", skip_seqs={"/daq/floor2_acc": {7}})
"""

from __future__ import annotations

import hashlib
import json
import shutil
import struct
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pipeline.data import UNIT_TO_SI
from pipeline.formats.raw import (
    ADC_BITS_KEY,
    DAQ_PREFIX,
    ENCODING_JSON,
    EVENTS_TOPIC,
    FORCE_CMD_TOPIC,
    META_TRIAL_END,
    SWITCHING_TOPIC,
    TABLE_DRIVE_TOPIC,
    BlockStream,
    RawTrialWriter,
    sample_block_message_class,
)

#: Lab clock of the start event in the default trial (2026-12-12T10:00:00Z + 0.123456789 s).
DEFAULT_START_NS = 1_797_069_600_123_456_789

ADC_BITS = 16


@dataclass(frozen=True)
class TopicTruth:
    """What was written on one sample-block topic."""

    topic: str
    unit: str
    t_ns: np.ndarray  # int64, lab clock of every sample
    period_ns: int
    eng: np.ndarray  # engineering units, before quantization (what the sensor saw)
    written: np.ndarray  # the values in the file (volts for DAQ, engineering otherwise)
    step_eng: float  # one quantization step in engineering units (0 if not quantized)
    sensitivity: float = 1.0
    offset_v: float = 0.0
    range_v: float = 0.0

    @property
    def si(self) -> np.ndarray:
        return self.eng * UNIT_TO_SI[self.unit]


@dataclass(frozen=True)
class SyntheticTrial:
    """The truth about a file written by :func:`write_raw_trial`."""

    path: Path
    start_ns: int
    n_stories: int
    topics: Mapping[str, TopicTruth]
    metadata: Mapping[str, Mapping[str, str]]
    encodings: Mapping[str, str]
    block_size: int
    events: tuple[tuple[int, str, str], ...] = field(default=())

    def t_s(self, topic: str) -> np.ndarray:
        """Trial time (s) of a topic's samples, computed exactly in integer ns."""
        return (self.topics[topic].t_ns - self.start_ns) * 1e-9


# --------------------------------------------------------------------- channel table


def _daq_channel_specs(n_stories: int, n_tendons: int) -> dict[str, dict[str, str]]:
    """name -> channel metadata (without sample_rate_hz)."""

    def spec(
        quantity: str,
        location: str,
        frame: str,
        unit: str,
        sens: float,
        off: float,
        rng_v: float = 10.0,
    ) -> dict[str, str]:
        return {
            "quantity": quantity,
            "location": location,
            "frame": frame,
            "unit": unit,
            "sensitivity": repr(sens),
            "offset_v": repr(off),
            "range_v": repr(rng_v),
            "lowpass_hz": "50.0",
            "lowpass_order": "4",
        }

    out = {
        "base_disp": spec("displacement", "base", "absolute", "cm", 1.0, 0.012),
        "base_acc": spec("acceleration", "base", "absolute", "g", 0.1, -0.02),
    }
    for i in range(1, n_stories + 1):
        out[f"floor{i}_disp"] = spec("displacement", f"floor{i}", "absolute", "cm", 1.0, 0.003 * i)
        out[f"floor{i}_acc"] = spec("acceleration", f"floor{i}", "absolute", "g", 0.2, 0.01 * i)
        out[f"floor{i}_vel"] = spec("velocity", f"floor{i}", "relative", "cm/s", 5.0, -0.004 * i)
    out["actuator_disp"] = spec("displacement", "actuator", "relative", "cm", 0.5, 0.0)
    for j in range(1, n_tendons + 1):
        s = spec("force", f"tendon{j}", "absolute", "kN", 2.0, 0.05)
        s["direction"] = "+1" if j % 2 else "-1"
        out[f"tendon{j}_force"] = s
    out["actuator_cmd"] = spec("command", "actuator", "relative", "cm", 0.5, 0.0)
    return out


def _signal(
    t_s: np.ndarray, amp: float, f_hz: float, phase: float, rng: np.random.Generator, noise: float
) -> np.ndarray:
    """Zero before the start (quiet, with noise), a smooth two-tone signal after."""
    ramp = np.clip(t_s / 0.2, 0.0, 1.0)
    x = (
        amp
        * ramp
        * (np.sin(2 * np.pi * f_hz * t_s + phase) + 0.3 * np.sin(2 * np.pi * 3.3 * f_hz * t_s))
    )
    return x + noise * rng.standard_normal(t_s.size)


def _law_outputs(
    truths: Mapping[str, TopicTruth], t_ns: np.ndarray, n_stories: int, ctrl_md: Mapping[str, str]
) -> dict[str, np.ndarray] | None:
    """What a controller running the ``controller`` record ``ctrl_md`` commands at the
    instants ``t_ns`` from the DAQ's written motion (floor minus base transducers and
    the velocity channels, as it reads them): ``/controller/force_cmd`` (kN) and, for
    the bang-bang laws, ``/controller/switching``; None when a channel, or a key of the
    record, is missing (the file then holds the two-tone signals)."""
    from pipeline.physics.control import law_from_metadata

    names = [
        "base_disp",
        *(f"floor{i}_{q}" for q in ("disp", "vel") for i in range(1, n_stories + 1)),
    ]
    if any(DAQ_PREFIX + n not in truths for n in names):
        return None

    def at(name: str) -> np.ndarray:
        tt = truths[DAQ_PREFIX + name]
        return np.interp(t_ns.astype(float), tt.t_ns.astype(float), tt.si)

    base = at("base_disp")
    z = np.column_stack(
        [at(f"floor{i}_disp") - base for i in range(1, n_stories + 1)]
        + [at(f"floor{i}_vel") for i in range(1, n_stories + 1)]
    )
    try:
        law_name = ctrl_md["law"]
        row = json.loads(ctrl_md.get("switching_row") or ctrl_md.get("gain_K") or "[]")
        law = law_from_metadata(
            law_name,
            u_max_N=float(ctrl_md["u_max_kN"]) * 1e3,
            gain_K=np.asarray(row, float) if law_name == "lqr" else None,
            switching_row=np.asarray(row, float) if law_name != "lqr" else None,
            order=int(ctrl_md["order"]) if "order" in ctrl_md else None,
            alpha=float(ctrl_md["alpha"]) if "alpha" in ctrl_md else None,
        )
        out = {FORCE_CMD_TOPIC: np.asarray(law.force(z), float) / 1e3}
    except (KeyError, ValueError):
        return None
    if law_name != "lqr":
        out[SWITCHING_TOPIC] = z @ np.asarray(row, float)
    return out


def _quantize(volts: np.ndarray, range_v: float) -> np.ndarray:
    """A two's-complement ADC: codes -2**(b-1) .. 2**(b-1) - 1 of 2 range_v / 2**b."""
    step = 2.0 * range_v / 2**ADC_BITS
    half = 2 ** (ADC_BITS - 1)
    return np.clip(np.round(volts / step), -half, half - 1) * step


# -------------------------------------------------------------------------- the file


def write_raw_trial(
    path: Path,
    *,
    n_stories: int = 3,
    n_tendons: int = 2,
    duration_s: float = 3.0,
    pre_start_s: float = 0.5,
    daq_rate_hz: float = 1000.0,
    controller_rate_hz: float = 500.0,
    table_rate_hz: float = 200.0,
    control_law: str = "modified_bang_bang",
    kind: str = "earthquake",
    trial_id: str = "2026-12-12/01",
    sequence: int = 1,
    encoding: str | Mapping[str, str] = "protobuf",
    block_size: int = 100,
    chunk_size: int = 1 << 20,
    start_ns: int = DEFAULT_START_NS,
    seed: int = 0,
    omit_topics: Iterable[str] = (),
    skip_seqs: Mapping[str, Iterable[int]] | None = None,
    duplicate_seqs: Mapping[str, Iterable[int]] | None = None,
    nan_ranges: Mapping[str, tuple[float, float]] | None = None,
    overrange: Mapping[str, float] | None = None,
    daq_rate_overrides: Mapping[str, float] | None = None,
    trial_overrides: Mapping[str, str | None] | None = None,
    rig_overrides: Mapping[str, str | None] | None = None,
    controller_overrides: Mapping[str, str | None] | None = None,
    omit_records: Iterable[str] = (),
    end_status: str | None = "completed",
    end_reason: str = "",
    start_event: bool = True,
    extra_daq: bool = True,
    adc_bits: int | None = ADC_BITS,
) -> SyntheticTrial:
    """Write a synthetic trial file and return its truth.

    Parameters
    ----------
    path : Path
        File to create (must not exist).
    encoding : str or mapping
        ``"protobuf"``, ``"json"``, ``"mixed"`` (alternating by topic) or a mapping
        topic -> encoding (topics not in it use protobuf).
    omit_topics : iterable of str
        Topics not written at all (``"/daq/floor2_acc"``).
    skip_seqs : mapping topic -> seqs
        Blocks not written (lost blocks).
    duplicate_seqs : mapping topic -> seqs
        Blocks written a second time, after all the data (a repeated seq).
    nan_ranges : mapping topic -> (t_a, t_b)
        Trial-time span (s) written as NaN (a non-finite burst).
    overrange : mapping topic -> gain
        Multiply that topic's signal so that it saturates (at -range_v and
        range_v - 1 LSB, the ADC's bottom and top codes).
    daq_rate_overrides : mapping DAQ name -> rate
        A DAQ channel sampled at another rate (and phase) than the rest.
    trial_overrides, rig_overrides, controller_overrides : mapping
        Replace metadata values; ``None`` deletes the key.
    omit_records : iterable of str
        Metadata records not written (``"trial"``, ``"rig"``, ``"controller"``).
    end_status : str or None
        ``trial_end`` status; ``None`` writes no ``trial_end`` record.
    extra_daq : bool
        Write the optional DAQ channels (velocities, actuator, tendons, command).
    adc_bits : int or None
        The ``adc_bits`` written in every DAQ channel's metadata (None: no such key;
        the samples are quantized to 16 bits either way).
    """
    rng = np.random.default_rng(seed)
    omit = set(omit_topics)
    skips = {k: frozenset(v) for k, v in (skip_seqs or {}).items()}
    nan_ranges = dict(nan_ranges or {})
    overrange = dict(overrange or {})
    rate_over = dict(daq_rate_overrides or {})

    # --- metadata records
    masses = [1000.0 + 10.0 * i for i in range(n_stories)]
    trial_md = {
        "format_version": "1",
        "trial_id": trial_id,
        "sequence": str(sequence),
        "name": f"synthetic {control_law}",
        "started_at": "2026-12-12T10:00:00Z",
        "kind": kind,
        "excitation": "El Centro 1940 N-S",
        "excitation_scale": "0.25",
        "excitation_source": "synthetic",
        "control_law": control_law,
        "operator": "pytest <b>&amp;</b>",
        "notes": "synthetic trial; <script>x</script>",
    }
    rig_md = {
        "n_stories": str(n_stories),
        "floor_masses_kg": json.dumps(masses),
        "n_tendons": str(n_tendons),
        "tendon_angle_deg": "36.0",
        "tendon_stiffness_kN_per_m": "438.0",
        "control_floor": "1",
    }
    b = [float(x) for x in np.linspace(0.5, 1.5, 2 * n_stories)]
    ctrl_md = {
        "law": control_law,
        "sample_rate_hz": repr(controller_rate_hz),
        "delay_samples": "1",
        "u_max_kN": "1.59",
        "switching_row": json.dumps(b),
        "order": "3",
        "alpha": "0.02",
        "Q": json.dumps(np.eye(2 * n_stories).tolist()),
        "R": json.dumps([[1.0]]),
    }
    if control_law == "lqr":
        ctrl_md["gain_K"] = json.dumps(b)
        del ctrl_md["switching_row"], ctrl_md["order"], ctrl_md["alpha"]
    for md, over in (
        (trial_md, trial_overrides),
        (rig_md, rig_overrides),
        (ctrl_md, controller_overrides),
    ):
        for key, val in (over or {}).items():
            if val is None:
                md.pop(key, None)
            else:
                md[key] = val

    # --- which topics, at which encoding
    specs = _daq_channel_specs(n_stories, n_tendons)
    if adc_bits is not None:
        for md in specs.values():
            md[ADC_BITS_KEY] = str(adc_bits)
    if not extra_daq:
        keep = {"base_disp", "base_acc"} | {
            f"floor{i}_{q}" for i in range(1, n_stories + 1) for q in ("disp", "acc")
        }
        specs = {k: v for k, v in specs.items() if k in keep}
    topics: list[str] = [DAQ_PREFIX + name for name in specs]
    if control_law != "none":
        topics.append(FORCE_CMD_TOPIC)
        if control_law in ("bang_bang", "modified_bang_bang"):
            topics.append(SWITCHING_TOPIC)
    topics.append(TABLE_DRIVE_TOPIC)
    topics = [t for t in topics if t not in omit]

    if isinstance(encoding, str):
        if encoding == "mixed":
            encodings = {t: ("json" if k % 2 else "protobuf") for k, t in enumerate(topics)}
        else:
            encodings = dict.fromkeys(topics, encoding)
    else:
        encodings = {t: encoding.get(t, "protobuf") for t in topics}

    pre_ns = round(pre_start_s * 1e9)
    dur_ns = round(duration_s * 1e9)

    def grid(rate_hz: float, phase_ns: int) -> tuple[int, np.ndarray]:
        period = round(1e9 / rate_hz)
        t0 = start_ns - pre_ns - phase_ns  # at least pre_start_s of quiet before the start
        n = (pre_ns + phase_ns + dur_ns) // period + 1
        return period, t0 + np.arange(n, dtype=np.int64) * period

    truths: dict[str, TopicTruth] = {}
    streams: list[BlockStream] = []
    for k, topic in enumerate(topics):
        if topic.startswith(DAQ_PREFIX):
            name = topic[len(DAQ_PREFIX) :]
            md = dict(specs[name])
            rate = rate_over.get(name, daq_rate_hz)
            period, t_ns = grid(rate, 123_457 if name not in rate_over else 345_679)
            md["sample_rate_hz"] = repr(rate)
            unit, sens = md["unit"], float(md["sensitivity"])
            off, rng_v = float(md["offset_v"]), float(md["range_v"])
            t_s = (t_ns - start_ns) * 1e-9
            amp = 0.35 * rng_v * sens * overrange.get(topic, 1.0)
            eng = _signal(t_s, amp, 1.0 + 0.37 * k, 0.5 * k, rng, 1e-3 * sens)
            volts = _quantize(eng / sens + off, rng_v)
            step = 2.0 * rng_v / 2**ADC_BITS * sens
            truths[topic] = TopicTruth(
                topic, unit, t_ns, period, eng, volts, step, sens, off, rng_v
            )
            written = volts.copy()
        else:
            if topic == TABLE_DRIVE_TOPIC:
                md = {"unit": "g", "sample_rate_hz": repr(table_rate_hz)}
                period, t_ns = grid(table_rate_hz, 2_345_678)
                amp = 0.2
            else:
                unit = "kN" if topic == FORCE_CMD_TOPIC else "N"
                md = {"unit": unit, "sample_rate_hz": repr(controller_rate_hz)}
                period, t_ns = grid(controller_rate_hz, 777_777)
                amp = 1.5
            t_s = (t_ns - start_ns) * 1e-9
            eng = _signal(t_s, amp, 0.8 + 0.21 * k, 0.1 * k, rng, 0.0)
            if topic == TABLE_DRIVE_TOPIC:  # the excitation ends 0.6 s before the record
                eng = eng * np.clip((duration_s - 0.6 - t_s) / 0.2, 0.0, 1.0)
            law_out = _law_outputs(truths, t_ns, n_stories, ctrl_md)
            if law_out is not None and topic in law_out:
                eng = law_out[topic]
            truths[topic] = TopicTruth(topic, md["unit"], t_ns, period, eng, eng.copy(), 0.0)
            written = eng.copy()
        if topic in nan_ranges:
            a, b2 = nan_ranges[topic]
            ts = (t_ns - start_ns) * 1e-9
            written[(ts >= a) & (ts <= b2)] = np.nan
            truths[topic] = replace(truths[topic], written=written)
        streams.append(
            BlockStream(
                topic, int(t_ns[0]), period, written, block_size, 0, skips.get(topic, frozenset())
            )
        )

    events: list[tuple[int, str, str]] = []
    if start_event:
        events.append((start_ns, "start", "go"))
    events.append((start_ns + dur_ns // 2, "marker", "halfway"))
    if end_status == "aborted":
        events.append((start_ns + dur_ns - 1, "abort", end_reason))
    else:
        events.append((start_ns + dur_ns - 1, "stop", ""))

    metadata = {"trial": trial_md, "rig": rig_md, "controller": ctrl_md}
    skip_records = set(omit_records)
    if control_law == "none":
        skip_records.add("controller")
    with RawTrialWriter(path, chunk_size=chunk_size) as w:
        for name, md in metadata.items():
            if name not in skip_records:
                w.add_metadata(name, md)
        for topic in topics:
            if topic.startswith(DAQ_PREFIX):
                md = dict(specs[topic[len(DAQ_PREFIX) :]])
                md["sample_rate_hz"] = repr(rate_over.get(topic[len(DAQ_PREFIX) :], daq_rate_hz))
            elif topic == TABLE_DRIVE_TOPIC:
                md = {"unit": "g", "sample_rate_hz": repr(table_rate_hz)}
            else:
                md = {"unit": truths[topic].unit, "sample_rate_hz": repr(controller_rate_hz)}
            w.add_channel(topic, md, encodings[topic])
        w.write_interleaved(streams, events)
        for s in streams:
            for seq in (duplicate_seqs or {}).get(s.topic, ()):
                i0 = seq * block_size
                w.write_block(
                    s.topic,
                    s.t0_ns + i0 * s.period_ns,
                    s.period_ns,
                    seq,
                    s.values[i0 : i0 + block_size],
                )
        if end_status is not None:
            w.end_trial(end_status, end_reason)
    return SyntheticTrial(
        path=Path(path),
        start_ns=start_ns,
        n_stories=n_stories,
        topics=truths,
        metadata={k: v for k, v in metadata.items() if k not in skip_records},
        encodings=encodings,
        block_size=block_size,
        events=tuple(events),
    )


# ------------------------------------------------------------------- damaging files


def truncate_file(path: Path, fraction: float = 0.5) -> int:
    """Cut ``path`` to ``fraction`` of its length (a crash); returns the new size."""
    data = Path(path).read_bytes()
    n = int(len(data) * fraction)
    Path(path).write_bytes(data[:n])
    return n


def chunk_records(path: Path) -> list[tuple[int, int, int]]:
    """``(record_offset, compressed_data_offset, compressed_data_length)`` of every
    top-level Chunk record of an MCAP file, from its record framing."""
    data = Path(path).read_bytes()
    out = []
    off = 8
    while off + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, off)
        body = off + 9
        if opcode == 0x06:
            (clen,) = struct.unpack_from("<I", data, body + 28)
            doff = body + 32 + clen
            (dlen,) = struct.unpack_from("<Q", data, doff)
            out.append((off, doff + 8, dlen))
        if opcode == 0x02:
            break
        off = body + length
    return out


def corrupt_chunk(path: Path, index: int = 1, n_bytes: int = 16) -> tuple[int, int]:
    """Flip ``n_bytes`` bytes in the middle of the compressed data of chunk ``index``;
    returns ``(message_start_time, message_end_time)`` of that chunk (lab clock, ns)."""
    chunks = chunk_records(path)
    rec, doff, dlen = chunks[index]
    data = bytearray(Path(path).read_bytes())
    mid = doff + dlen // 2
    for i in range(mid, mid + n_bytes):
        data[i] ^= 0xFF
    Path(path).write_bytes(bytes(data))
    t_start, t_end = struct.unpack_from("<QQ", data, rec + 9)
    return t_start, t_end


def copy_day(src: Path, dst: Path, stems: Iterable[str] | None = None) -> Path:
    """A copy of the raw day ``src`` at ``dst`` whose files can be changed: every file
    (trials and truth), or with ``stems`` only those trials (``<stem>.mcap``), their
    ``truth/<stem>.parquet`` and the rig's ``truth/rig.toml``."""
    if stems is None:
        shutil.copytree(src, dst)
    else:
        (dst / "truth").mkdir(parents=True)
        for name in stems:
            shutil.copy(src / f"{name}.mcap", dst)
            shutil.copy(src / "truth" / f"{name}.parquet", dst / "truth")
        shutil.copy(src / "truth" / "rig.toml", dst / "truth")
    for p in dst.rglob("*"):
        if p.is_file():
            p.chmod(0o644)
    return dst


def tree_sha256(folder: Path) -> dict[str, str]:
    """sha256 of every file under ``folder`` (relative path -> hex digest)."""
    folder = Path(folder)
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


# ------------------------------------------------------------ records of a raw file


@dataclass
class Block:
    """One sample block (what a ``shaketable.SampleBlock`` holds)."""

    t0_ns: int
    period_ns: int
    seq: int
    values: np.ndarray


@dataclass
class Message:
    """One message in file order: a block, or an event's JSON payload."""

    topic: str
    log_time: int
    block: Block | None = None
    payload: bytes = b""


@dataclass
class RawContent:
    """A raw trial file's records: metadata (``trial_end`` apart), channels and
    messages in file order."""

    metadata: dict[str, dict[str, str]]
    trial_end: dict[str, str] | None
    channels: dict[str, tuple[str, dict[str, str]]]  # topic -> (encoding, metadata)
    messages: list[Message] = field(default_factory=list)

    def blocks(self, topic: str) -> list[Block]:
        """The topic's blocks, in seq order (the objects themselves: edit them)."""
        return sorted(
            (m.block for m in self.messages if m.topic == topic and m.block is not None),
            key=lambda b: b.seq,
        )

    def start_ns(self) -> int:
        """The log time of the ``start`` event."""
        for m in self.messages:
            if m.topic == EVENTS_TOPIC and json.loads(m.payload)["event"] == "start":
                return m.log_time
        raise AssertionError("no start event")


def _decode_block(encoding: str, data: bytes) -> Block:
    if encoding == ENCODING_JSON:
        d = json.loads(data)
        return Block(d["t0_ns"], d["period_ns"], d["seq"], np.array(d["values"], dtype=float))
    m = sample_block_message_class().FromString(data)
    return Block(m.t0_ns, m.period_ns, m.seq, np.array(m.values, dtype=float))


def read_raw(path: Path) -> RawContent:
    """Every record of a valid raw file, with the ``mcap`` package's reader."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        metadata: dict[str, dict[str, str]] = {}
        trial_end = None
        for md in reader.iter_metadata():
            if md.name == META_TRIAL_END:
                trial_end = dict(md.metadata)
            else:
                metadata[md.name] = dict(md.metadata)
        summary = reader.get_summary()
        assert summary is not None
        channels = {
            c.topic: (c.message_encoding, dict(c.metadata))
            for c in summary.channels.values()
            if c.topic != EVENTS_TOPIC
        }
        content = RawContent(metadata, trial_end, channels)
        for _, ch, msg in reader.iter_messages(log_time_order=False):
            if ch.topic == EVENTS_TOPIC:
                content.messages.append(Message(ch.topic, msg.log_time, payload=msg.data))
            else:
                block = _decode_block(ch.message_encoding, msg.data)
                content.messages.append(Message(ch.topic, msg.log_time, block))
    return content


def write_raw(content: RawContent, path: Path, *, chunk_size: int = 1 << 20) -> None:
    """Write ``content`` as a raw file (replacing ``path``), records in its order."""
    with RawTrialWriter(path, chunk_size=chunk_size, overwrite=True) as w:
        for name, md in content.metadata.items():
            w.add_metadata(name, md)
        for topic, (enc, md) in content.channels.items():
            w.add_channel(topic, md, enc)
        for m in content.messages:
            if m.block is None:
                ev = json.loads(m.payload)
                w.write_event(m.log_time, ev["event"], ev.get("text", ""))
            else:
                b = m.block
                w.write_block(m.topic, b.t0_ns, b.period_ns, b.seq, b.values)
        if content.trial_end is not None:
            w.end_trial(content.trial_end["status"], content.trial_end.get("reason", ""))


def rewrite(path: Path, edit: Callable[[RawContent], None], *, chunk_size: int = 1 << 20) -> None:
    """Read ``path``, let ``edit`` change its records, write it back in place."""
    content = read_raw(path)
    edit(content)
    write_raw(content, path, chunk_size=chunk_size)


# --------------------------------------------------------------- the record framing

_CHUNK, DATA_END, _FOOTER = 0x06, 0x0F, 0x02


def top_records(path: Path) -> list[tuple[int, int, int]]:
    """``(offset, opcode, length)`` of every top-level record after the magic."""
    data = path.read_bytes()
    out = []
    off = 8
    while off + 9 <= len(data):
        op, ln = struct.unpack_from("<BQ", data, off)
        out.append((off, op, ln))
        if op == _FOOTER:
            break
        off += 9 + ln
    return out


def chunks(path: Path) -> list[tuple[int, int]]:
    """``(offset, length)`` of every chunk record."""
    return [(off, ln) for off, op, ln in top_records(path) if op == _CHUNK]


def chunk_times(path: Path, index: int) -> tuple[int, int]:
    """``(message_start_time, message_end_time)`` of chunk ``index``."""
    off, _ = chunks(path)[index]
    return struct.unpack_from("<QQ", path.read_bytes(), off + 9)


def chunk_payload(path: Path, index: int) -> tuple[bytes, int, int, str]:
    """``(compressed data, uncompressed size, uncompressed CRC, compression)`` of chunk
    ``index``."""
    data = path.read_bytes()
    off, _ = chunks(path)[index]
    body = off + 9
    usize, crc = struct.unpack_from("<QI", data, body + 16)
    (clen,) = struct.unpack_from("<I", data, body + 28)
    comp = data[body + 32 : body + 32 + clen].decode()
    doff = body + 32 + clen
    (dlen,) = struct.unpack_from("<Q", data, doff)
    return data[doff + 8 : doff + 8 + dlen], usize, crc, comp


def chunk_messages(path: Path, index: int) -> list[tuple[int, int, int]]:
    """``(channel_id, sequence, log_time)`` of the messages in chunk ``index``
    (decompressed and walked here, independently of the ingest)."""
    import zstandard

    raw, usize, _, comp = chunk_payload(path, index)
    if comp == "zstd":
        raw = zstandard.ZstdDecompressor().decompress(raw, max_output_size=usize)
    out = []
    p = 0
    while p + 9 <= len(raw):
        op, ln = struct.unpack_from("<BQ", raw, p)
        if op == 0x05:
            out.append(struct.unpack_from("<HIQ", raw, p + 9))
        p += 9 + ln
    return out


def channel_ids(path: Path) -> dict[int, str]:
    """channel id -> topic, from the summary (a valid file)."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    return {cid: c.topic for cid, c in summary.channels.items()}


def cut(path: Path, n_bytes: int) -> int:
    """Keep the first ``n_bytes`` of the file (a crash); returns the new size."""
    data = path.read_bytes()
    path.write_bytes(data[:n_bytes])
    return n_bytes
