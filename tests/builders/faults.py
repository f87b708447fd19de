"""Faults crafted the way DAQs and disks make them, for the fault suite
(``tests/e2e/test_faults.py``; every kind is listed in ``docs/faults.md``).

The base day is a short virtual-lab day (:func:`base_schedule`: a 20 s white-noise
identification run and El Centro x 1/4 for 6 s without control, with LQR and with
the 3rd-order modified bang-bang law), so that identification succeeds and Table 1
has rows. :func:`fault_day` adds one file per :class:`FaultCase` to a copy of it: a
copy of the LQR trial (its own ``trial_id``) rewritten with the fault, or what the
case puts in the folder (a link, a stray file). Each case returns what the pipeline
must say about its file (:class:`Expect`): the failed trial's exact error, or the
trial's exact ingest flags, and the Table 1 cells that must carry a mark.

The rewriting works on the file's records, read with the ``mcap`` package's own reader
(:func:`~tests.builders.raw_files.read_raw`) and written back with
:class:`pipeline.formats.raw.RawTrialWriter`
(:func:`~tests.builders.raw_files.write_raw`): sample blocks are decoded with the
protobuf library (or ``json``), never with the ingest under test. Byte-level damage
(cuts, CRCs, compressed data) walks the MCAP record framing with :mod:`struct`.
Expected flag times are computed from the rewritten blocks' ``t0_ns`` and the
``start`` event, in integer ns, and printed with :class:`pipeline.data.QualityFlag`'s
own format.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import struct
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.data import QualityFlag
from pipeline.formats.raw import (
    ADC_BITS_KEY,
    DAQ_PREFIX,
    ENCODING_JSON,
    ENCODING_PROTOBUF,
    EVENTS_TOPIC,
    adc_code_limits_v,
)
from tests.builders.raw_files import (
    DATA_END,
    Block,
    Message,
    RawContent,
    channel_ids,
    chunk_messages,
    chunk_payload,
    chunk_times,
    chunks,
    cut,
    read_raw,
    rewrite,
    top_records,
    write_raw,
)

ROOT = Path(__file__).resolve().parents[2]
LAB_CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"

#: The base day's trials, by stem; the faults go into copies of TARGET.
STEMS = ("01-white-noise-id", "02-el-centro-none", "03-el-centro-lqr", "04-el-centro-mbb3")
TARGET = "03-el-centro-lqr"
#: The base day's modified bang-bang trial (the source of the cases about its records).
MBB = "04-el-centro-mbb3"
#: The channel most data faults hit: floor 3's accelerometer (Table 1's peak_abs_acc_g).
CHANNEL = "/daq/floor3_acc"

#: Flag kinds the ingest gives (the suite compares these exactly; the later stages'
#: cross-check flags are another matter).
INGEST_KINDS = frozenset(
    {
        "lost_blocks",
        "clipped",
        "nonfinite",
        "cut_off",
        "aborted",
        "bad_metadata",
        "duplicate_trial_id",
        "short_pre_start",
        "decode_error",
        "duplicate_blocks",
        "conflicting_blocks",
        "timing",
        "no_start_event",
    }
)


# ------------------------------------------------------------------------ base day


def base_schedule(post_s: float = 1.0) -> dict[str, Any]:
    """The lab's schedule for 2026-12-12, cut down to four short trials (``post_s``:
    the quiet record after each excitation, s)."""
    cfg = tomllib.loads(LAB_CONFIG.read_text(encoding="utf-8"))
    cfg["day"]["pre_start_s"] = 1.0
    cfg["day"]["post_s"] = post_s
    cfg["excitations"]["white_noise"]["duration_s"] = 20.0
    cfg["excitations"]["el_centro"]["duration_s"] = 6.0
    names = [s.split("-", 1)[1] for s in STEMS]
    cfg["trials"] = [t for t in cfg["trials"] if t["name"] in names]
    for t in cfg["trials"]:  # one run of each (the schedule repeats El Centro's)
        t.pop("repeat", None)
    cfg["excitations"] = {
        k: v for k, v in cfg["excitations"].items() if k in {t["excitation"] for t in cfg["trials"]}
    }
    return cfg


def build_base_day(out: Path, post_s: float = 1.0) -> Path:
    """Write the base day to ``out`` (the lab's own writer) without its ``truth/``
    (validation is not what the faults are about); returns ``out``."""
    from pipeline.lab.day import build_day

    build_day(base_schedule(post_s), out)
    shutil.rmtree(out / "truth")
    assert sorted(p.stem for p in out.glob("*.mcap")) == list(STEMS)
    return out


# ------------------------------------------------------------------- expectations


@dataclass(frozen=True)
class Expect:
    """What the run must say about the faulty file.

    ``error``: the failed trial's exact error (``summary.json``), or ``flags``: its exact
    ingest flags, in order (``str(QualityFlag)``), the trial processed. ``marks``:
    Table 1 cells ``(floor, column, kind)`` of the trial's experiment rows that must be
    marked with that flag kind (``sim_marks``: of its simulation rows).
    ``same_numbers``: the trial's Table 1 numbers equal the clean run's (to 1e-9,
    relative). ``contains``: texts each of which some flag of the trial (of any stage)
    holds, for flags whose numbers are measured (:mod:`tests.builders.record_faults`).
    ``source``: the base day's trial the faulty file was copied from (its clean rows
    are what the faulty ones are compared with).
    """

    stem: str
    error: str | None = None
    flags: tuple[str, ...] = ()
    marks: tuple[tuple[int, str, str], ...] = ()
    same_numbers: bool = False
    contains: tuple[str, ...] = ()
    sim_marks: tuple[tuple[int, str, str], ...] = ()
    source: str = TARGET


@dataclass(frozen=True)
class FaultCase:
    """A fault kind: ``make(path)`` damages the copy of the LQR trial at ``path`` (or,
    ``copy=False``, puts what the case is about at ``path``, in the day folder) and
    says what the run must report."""

    name: str
    gives: str  # one line for docs/faults.md
    make: Callable[[Path], Expect]
    copy: bool = True
    source: str = TARGET  # the base day's trial the case's file is a copy of


def case_stem(index: int, case: FaultCase) -> str:
    """The file stem of the case's file in the fault day: ``11-saturation-top``."""
    return f"{11 + index:02d}-{case.name.replace('_', '-')}"


def copy_target(day: Path, path: Path, sequence: int, source: str = TARGET) -> None:
    """``path``: the base day's trial ``source`` (default its LQR trial) with its own
    trial_id and sequence."""

    def edit(c: RawContent) -> None:
        c.metadata["trial"] = {
            **c.metadata["trial"],
            "trial_id": f"2026-12-12/{sequence:02d}",
            "sequence": str(sequence),
        }

    content = read_raw(day / f"{source}.mcap")
    edit(content)
    write_raw(content, path)


def fault_day(base_day: Path, day: Path, cases: Sequence[FaultCase]) -> dict[str, Expect]:
    """A copy of the base day with one faulty file per case; ``case name -> Expect``."""
    shutil.copytree(base_day, day, symlinks=True)
    expect: dict[str, Expect] = {}
    for i, case in enumerate(cases):
        path = day / f"{case_stem(i, case)}.mcap"
        if case.copy:
            copy_target(day, path, 11 + i, case.source)
        expect[case.name] = dataclasses.replace(case.make(path), source=case.source)
    return expect


@dataclass(frozen=True)
class FaultRun:
    """A fault suite's runs: the clean base day's outputs (``clean``), the fault day
    (``day``, the base day with one faulty file per case) and its outputs (``out``),
    and each case's expectations."""

    clean: Path
    out: Path
    day: Path
    expect: dict[str, Expect]


def run_fault_day(root: Path, cases: Sequence[FaultCase], post_s: float = 1.0) -> FaultRun:
    """Build the base day (``post_s`` of record after each excitation) under ``root``,
    process it clean, then its fault day with ``cases``, each once, from their files
    (no stage cache, numbers only: what the faults change is not in the figures).
    Asserts the clean day's trials all processed, and the fault day's raw files
    unchanged by the run (raw files are read-only to processing)."""
    from pipeline import process_day
    from tests.builders.outputs import numbers_only_config
    from tests.builders.raw_files import tree_sha256
    from tests.builders.table_marks import summary_trials

    base = build_base_day(root / "raw" / "2026-12-12", post_s=post_s)
    config = numbers_only_config(root)
    clean = root / "clean"
    process_day(base, clean, config=config, jobs=1, use_cache=False)
    assert [t["status"] for t in summary_trials(clean).values()] == ["processed"] * len(STEMS)
    day = root / "faults" / "2026-12-12"
    expect = fault_day(base, day, cases)
    raw_before = tree_sha256(day)
    out = root / "out"
    process_day(day, out, config=config, jobs=1, use_cache=False)
    assert tree_sha256(day) == raw_before
    return FaultRun(clean, out, day, expect)


def _rel(t_ns: int, start_ns: int) -> float:
    return (t_ns - start_ns) * 1e-9


def _flag(
    kind: str,
    topic: str | None = None,
    a: float | None = None,
    b: float | None = None,
    count: int = 0,
    detail: str = "",
) -> str:
    return str(QualityFlag(kind, topic, a, b, count=count, detail=detail))


def _ingest_error(path: Path, problem: str) -> str:
    """The error ``summary.json`` gives a file the ingest refuses."""
    return f"IngestError: {path}: {problem}"


def _end(b: Block) -> int:
    """Lab clock one period past the block's last sample."""
    return b.t0_ns + b.values.size * b.period_ns


def _last(b: Block) -> int:
    return b.t0_ns + (b.values.size - 1) * b.period_ns


def _seq_at(blocks: Sequence[Block], t_ns: int) -> int:
    """The index of the block holding lab time ``t_ns``."""
    return next(i for i, b in enumerate(blocks) if b.t0_ns <= t_ns < _end(b))


#: Faults on CHANNEL go 3 s after the start: in the strong motion.
FAULT_AT_S = 3.0


def _fault_block(c: RawContent, topic: str = CHANNEL) -> tuple[list[Block], int, int]:
    """The topic's blocks, the index of the block at FAULT_AT_S, and time zero."""
    start = c.start_ns()
    blocks = c.blocks(topic)
    return blocks, _seq_at(blocks, start + round(FAULT_AT_S * 1e9)), start


_ACC_MARK = ((3, "peak_abs_acc_g"),)


def _marks(
    kind: str, cells: Sequence[tuple[int, str]] = _ACC_MARK
) -> tuple[tuple[int, str, str], ...]:
    return tuple((floor, col, kind) for floor, col in cells)


# ----------------------------------------------------------------- saturation


def _saturate(p: Path, top: bool, keep_adc_bits: bool) -> Expect:
    """Five blocks of floor 3's accelerometer held at the ADC's top (or bottom) code."""
    c = read_raw(p)
    blocks, k, start = _fault_block(c)
    enc, md = c.channels[CHANNEL]
    rng, bits = float(md["range_v"]), int(md[ADC_BITS_KEY])
    lo, hi = adc_code_limits_v(rng, bits)
    v = hi if top else lo
    for b in blocks[k : k + 5]:
        b.values[:] = v
    if not keep_adc_bits:
        c.channels[CHANNEL] = (enc, {kk: vv for kk, vv in md.items() if kk != ADC_BITS_KEY})
    write_raw(c, p)
    n = sum(b.values.size for b in blocks[k : k + 5])
    a, e = _rel(blocks[k].t0_ns, start), _rel(_last(blocks[k + 4]), start)
    if keep_adc_bits:
        what = "top" if top else "bottom"
        detail = f"{n} at the {what} code {v:.6g} V ({bits}-bit ADC over +-{rng:g} V)"
    elif top:
        detail = (
            f"{n} held at {v:.6g} V, the channel's maximum, in runs of >= 5 samples "
            "(no adc_bits: saturation taken)"
        )
    else:
        detail = f"{n} at full scale +-{rng:g} V"
    flag = _flag("clipped", CHANNEL, a, e, n, detail)
    return Expect(p.stem, flags=(flag,), marks=_marks("clipped"))


# ---------------------------------------------------------------- calibration


def _channel_key(p: Path, topic: str, key: str, value: str | None) -> RawContent:
    c = read_raw(p)
    enc, md = c.channels[topic]
    md = dict(md)
    if value is None:
        md.pop(key, None)
    else:
        md[key] = value
    c.channels[topic] = (enc, md)
    write_raw(c, p)
    return c


def _bad_calibration(topic: str, key: str, value: str, why: str) -> Callable[[Path], Expect]:
    def make(p: Path) -> Expect:
        _channel_key(p, topic, key, value)
        problem = f"{topic}: channel metadata key {key!r} = {value!r} {why}"
        return Expect(p.stem, error=_ingest_error(p, problem))

    return make


def _bad_optional_range(p: Path) -> Expect:
    topic = "/daq/floor1_vel"
    _channel_key(p, topic, "range_v", "-10")
    problem = (
        f"{topic}: channel metadata key 'range_v' = '-10' must be > 0 (full scale is +-range_v)"
    )
    return Expect(
        p.stem, flags=(_flag("bad_metadata", topic, detail=f"{problem}; channel dropped"),)
    )


def _bad_disp_calibration(p: Path) -> Expect:
    """A floor's displacement transducer with an impossible offset: a floor may lack its
    transducer, so the channel is dropped (flagged) and the floor is estimated through
    the identified model, which marks its displacement in Table 1."""
    topic = "/daq/floor2_disp"
    _channel_key(p, topic, "offset_v", "12.5")
    problem = f"{topic}: channel metadata key 'offset_v' = '12.5' lies beyond the range +-10 V"
    return Expect(
        p.stem,
        flags=(_flag("bad_metadata", topic, detail=f"{problem}; channel dropped"),),
        marks=((2, "peak_rel_disp_cm", "model_estimate"),),
    )


def _inverted_transducer(p: Path) -> Expect:
    """An accelerometer mounted upside down, recorded as such: negative sensitivity,
    volts mirrored about the offset. The numbers must not change."""
    c = read_raw(p)
    enc, md = c.channels[CHANNEL]
    off = float(md["offset_v"])
    md = {**md, "sensitivity": repr(-float(md["sensitivity"]))}
    c.channels[CHANNEL] = (enc, md)
    for b in c.blocks(CHANNEL):
        b.values = 2 * off - b.values
    write_raw(c, p)
    return Expect(p.stem, flags=(), same_numbers=True)


# -------------------------------------------------------------- block timing


def _move_block(
    p: Path, shift_blocks: float, back_from: int = 0
) -> tuple[RawContent, list[Block], int, int, int]:
    """Shift the t0 of the block ``back_from`` blocks after FAULT_AT_S by
    ``shift_blocks`` block lengths (negative: back)."""
    c = read_raw(p)
    blocks, k, start = _fault_block(c)
    k += back_from
    b = blocks[k]
    orig = b.t0_ns
    b.t0_ns = orig + round(shift_blocks * b.values.size * b.period_ns)
    _retime(c, b)
    write_raw(c, p)
    return c, blocks, k, orig, start


def _retime(c: RawContent, b: Block) -> None:
    """The message's log time follows its block's t0 (as a DAQ writes it)."""
    for m in c.messages:
        if m.block is b:
            m.log_time = b.t0_ns


def _lost_flag(blocks: Sequence[Block], k: int, start: int, suffix: str) -> str:
    """The lost_blocks flag of block ``k`` (dropped) between blocks k-1 and k+1."""
    a_ns, b_ns = _end(blocks[k - 1]), blocks[k + 1].t0_ns
    P = blocks[k - 1].period_ns
    seq = blocks[k].seq
    return _flag(
        "lost_blocks",
        CHANNEL,
        _rel(a_ns, start),
        _rel(b_ns, start),
        (b_ns - a_ns) // P,
        f"seq {seq}{suffix}",
    )


def _t0_backwards(p: Path) -> Expect:
    """Defect 3: seq k+2's t0 jumps back onto seq k (seq keeps increasing)."""
    _c, blocks, k, orig, start = _move_block(p, -2.0, back_from=2)
    b = blocks[k]
    jump = b.t0_ns - _end(blocks[k - 1])
    timing = _flag(
        "timing",
        CHANNEL,
        _rel(b.t0_ns, start),
        _rel(_last(b), start),
        b.values.size,
        f"seq {b.seq} overlap: its samples land on seq {blocks[k - 2].seq}; t0_ns jumps "
        f"{jump * 1e-9:+.6f} s from seq {b.seq - 1}; block dropped, span lost",
    )
    b.t0_ns = orig  # where its samples belonged
    lost = _lost_flag(blocks, k, start, f"; seq {b.seq} received but dropped (overlap)")
    return Expect(p.stem, flags=(timing, lost), marks=_marks("lost_blocks"))


def _t0_jumps_forward(p: Path) -> Expect:
    """One block's t0 jumps 3 blocks ahead, onto later data; the next blocks are on time."""
    _c, blocks, k, orig, start = _move_block(p, 3.0)
    b = blocks[k]
    jump = b.t0_ns - _end(blocks[k - 1])
    timing = _flag(
        "timing",
        CHANNEL,
        _rel(b.t0_ns, start),
        _rel(_last(b), start),
        b.values.size,
        f"seq {b.seq} overlap: its samples land on seq {blocks[k + 3].seq}; t0_ns jumps "
        f"{jump * 1e-9:+.6f} s from seq {b.seq - 1}; block dropped, span lost",
    )
    b.t0_ns = orig
    lost = _lost_flag(blocks, k, start, f"; seq {b.seq} received but dropped (overlap)")
    return Expect(p.stem, flags=(timing, lost), marks=_marks("lost_blocks"))


def _clock_step(p: Path) -> Expect:
    """The DAQ's clock steps forward 50 ms for good (every block from FAULT_AT_S on)."""
    c = read_raw(p)
    blocks, k, start = _fault_block(c)
    P = blocks[k].period_ns
    step = 50 * P
    for b in blocks[k:]:
        b.t0_ns += step
        _retime(c, b)
    write_raw(c, p)
    a_ns = _end(blocks[k - 1])
    n_after = sum(b.values.size for b in blocks[k:])
    timing = _flag(
        "timing",
        CHANNEL,
        _rel(a_ns, start),
        _rel(_last(blocks[-1]), start),
        n_after,
        f"seq {blocks[k].seq}: t0_ns jumps {step * 1e-9:+.6f} s from seq {blocks[k - 1].seq} "
        f"with no seq missing: 50 samples without data, and the {n_after} samples from "
        f"seq {blocks[k].seq} on rest on the jumped clock",
    )
    return Expect(p.stem, flags=(timing,), marks=_marks("timing"))


def _wrong_period(p: Path) -> Expect:
    c = read_raw(p)
    blocks, k, start = _fault_block(c)
    b = blocks[k]
    P = b.period_ns
    b.period_ns = 2 * P
    write_raw(c, p)
    timing = _flag(
        "timing",
        CHANNEL,
        _rel(b.t0_ns, start),
        _rel(_last(b), start),
        b.values.size,
        f"seq {b.seq} wrong period_ns: period_ns {2 * P}, not the topic's {P}; "
        "block dropped, span lost",
    )
    lost = _lost_flag(blocks, k, start, f"; seq {b.seq} received but dropped (wrong period_ns)")
    return Expect(p.stem, flags=(timing, lost), marks=_marks("lost_blocks"))


def _off_grid(p: Path) -> Expect:
    c, blocks, k, orig, start = _move_block(p, 0.0)
    b = blocks[k]
    P = b.period_ns
    b.t0_ns = orig + P // 2
    _retime(c, b)
    write_raw(c, p)
    timing = _flag(
        "timing",
        CHANNEL,
        _rel(b.t0_ns, start),
        _rel(_last(b), start),
        b.values.size,
        f"seq {b.seq} off the grid: t0_ns {P // 2} ns past the topic's {P} ns grid; t0_ns "
        f"jumps {(P // 2) * 1e-9:+.6f} s from seq {b.seq - 1}; block dropped, span lost",
    )
    b.t0_ns = orig
    lost = _lost_flag(blocks, k, start, f"; seq {b.seq} received but dropped (off the grid)")
    return Expect(p.stem, flags=(timing, lost), marks=_marks("lost_blocks"))


# --------------------------------------------------------------- lost, repeated


def _drop_seqs(c: RawContent, topic: str, seqs: set[int]) -> None:
    c.messages = [
        m
        for m in c.messages
        if not (m.topic == topic and m.block is not None and m.block.seq in seqs)
    ]


def _lost_start(p: Path) -> Expect:
    c = read_raw(p)
    start = c.start_ns()
    blocks = c.blocks(CHANNEL)
    _drop_seqs(c, CHANNEL, {0, 1})
    write_raw(c, p)
    b2 = blocks[2]
    n = blocks[0].values.size
    P = b2.period_ns
    flag = _flag(
        "lost_blocks",
        CHANNEL,
        _rel(b2.t0_ns - 2 * n * P, start),
        _rel(b2.t0_ns, start),
        2 * n,
        "seq 0-1 before the first block",
    )
    return Expect(p.stem, flags=(flag,), marks=_marks("lost_blocks"))  # the topic is flagged


def _lost_middle(p: Path) -> Expect:
    c = read_raw(p)
    blocks, k, start = _fault_block(c)
    _drop_seqs(c, CHANNEL, {blocks[k].seq, blocks[k + 1].seq})
    write_raw(c, p)
    a_ns, b_ns = _end(blocks[k - 1]), blocks[k + 2].t0_ns
    P = blocks[k].period_ns
    flag = _flag(
        "lost_blocks",
        CHANNEL,
        _rel(a_ns, start),
        _rel(b_ns, start),
        (b_ns - a_ns) // P,
        f"seq {blocks[k].seq}-{blocks[k + 1].seq}",
    )
    return Expect(p.stem, flags=(flag,), marks=_marks("lost_blocks"))


def _lost_end(p: Path) -> Expect:
    c = read_raw(p)
    start = c.start_ns()
    blocks = c.blocks(CHANNEL)
    others = c.blocks("/daq/base_acc")
    _drop_seqs(c, CHANNEL, {b.seq for b in blocks[-3:]})
    write_raw(c, p)
    last = blocks[-4]
    P = last.period_ns
    grid_end = _last(others[-1])
    short = grid_end - _last(last)
    flag = _flag(
        "lost_blocks",
        CHANNEL,
        _rel(_end(last), start),
        _rel(grid_end, start),
        short // P,
        f"after seq {last.seq}, the last block received: the channel ends "
        f"{short * 1e-9:.3f} s before the other DAQ channels",
    )
    return Expect(p.stem, flags=(flag,), marks=_marks("lost_blocks"))


def _repeat_block(p: Path, change: bool) -> Expect:
    """Block at FAULT_AT_S sent again after all the data (identical, or changed)."""
    c = read_raw(p)
    blocks, k, start = _fault_block(c)
    b = blocks[k]
    # a copy, not ``values + 0.0``: that turns a sample of -0.0 into +0.0 (other bytes)
    again = Block(b.t0_ns, b.period_ns, b.seq, b.values + 0.5 if change else b.values.copy())
    c.messages.append(Message(CHANNEL, b.t0_ns, again))
    write_raw(c, p)
    n = b.values.size
    if not change:
        flag = _flag(
            "duplicate_blocks",
            CHANNEL,
            count=n,
            detail=f"1 repeated seq ({b.seq}) with identical contents; first kept",
        )
        return Expect(p.stem, flags=(flag,), same_numbers=True)
    conflict = _flag(
        "conflicting_blocks",
        CHANNEL,
        _rel(b.t0_ns, start),
        _rel(_last(b), start),
        n,
        f"seq {b.seq} received 2 times with different contents; every copy dropped",
    )
    lost = _lost_flag(blocks, k, start, f"; seq {b.seq} received with conflicting contents")
    return Expect(p.stem, flags=(conflict, lost), marks=_marks("lost_blocks"))


def _nan_burst(p: Path, encoding: str) -> Expect:
    """0.2 s of NaN in floor 3's accelerometer, its topic in ``encoding``."""
    c = read_raw(p)
    start = c.start_ns()
    _enc, md = c.channels[CHANNEL]
    c.channels[CHANNEL] = (encoding, md)
    t_a, t_b = start + round(FAULT_AT_S * 1e9), start + round((FAULT_AT_S + 0.2) * 1e9)
    first = last = None
    n = 0
    for b in c.blocks(CHANNEL):
        t = b.t0_ns + np.arange(b.values.size, dtype=np.int64) * b.period_ns
        hit = (t >= t_a) & (t <= t_b)
        if hit.any():
            b.values[hit] = np.nan
            n += int(hit.sum())
            first = int(t[hit][0]) if first is None else first
            last = int(t[hit][-1])
    write_raw(c, p)
    assert first is not None and last is not None
    flag = _flag("nonfinite", CHANNEL, _rel(first, start), _rel(last, start), n)
    return Expect(p.stem, flags=(flag,), marks=_marks("nonfinite"))


# ---------------------------------------------------------------- cut and damaged


def _cut_first_chunk(p: Path) -> Expect:
    off, ln = chunks(p)[0]
    n = cut(p, off + 9 + ln // 2)
    problem = (
        f"cut off before any sample was complete: file ends at byte {n} inside a CHUNK "
        f"record (starting at byte {off}, {ln} bytes long); no sample of the required DAQ "
        "channel /daq/base_acc before the cut"
    )
    return Expect(p.stem, error=_ingest_error(p, problem))


def _cut_magic(p: Path) -> Expect:
    cut(p, 5)
    return Expect(p.stem, error=_ingest_error(p, "file ends at byte 5 inside the MCAP magic bytes"))


def _cut_header(p: Path) -> Expect:
    off, op, ln = top_records(p)[0]
    assert op == 0x01  # the Header record
    n = cut(p, off + 9 + ln // 2)
    why = f"file ends at byte {n} inside a HEADER record (starting at byte {off}, {ln} bytes long)"
    return Expect(p.stem, error=_ingest_error(p, f"nothing readable in the file ({why})"))


def _small_chunks(p: Path) -> Path:
    """The target rewritten with 64 KiB chunks (a DAQ that flushes often)."""
    rewrite(p, lambda c: None, chunk_size=64 * 1024)
    assert len(chunks(p)) >= 8
    return p


def _lost_at_end(c: RawContent, last_seq: dict[str, int], start: int) -> list[str]:
    """lost_blocks for each DAQ topic whose last block (``last_seq``) ends one of its
    blocks or more before the longest DAQ topic."""
    last = {t: next(b for b in c.blocks(t) if b.seq == s) for t, s in last_seq.items()}
    grid_end = max(_last(b) for b in last.values())
    flags = []
    for topic in sorted(last):
        b = last[topic]
        short = grid_end - _last(b)
        if short >= b.values.size * b.period_ns:
            flags.append(
                _flag(
                    "lost_blocks",
                    topic,
                    _rel(_end(b), start),
                    _rel(grid_end, start),
                    short // b.period_ns,
                    f"after seq {b.seq}, the last block received: the "
                    f"channel ends {short * 1e-9:.3f} s before the other DAQ channels",
                )
            )
    return flags


def _cut_middle_chunk(p: Path) -> Expect:
    p = _small_chunks(p)
    c = read_raw(p)
    start = c.start_ns()
    cs = chunks(p)
    k = len(cs) // 2
    ids = channel_ids(p)
    last_seq: dict[str, int] = {}
    for i in range(k):  # what survives the cut: the chunks before k
        for cid, seq, _ in chunk_messages(p, i):
            if ids[cid].startswith(DAQ_PREFIX):
                last_seq[ids[cid]] = max(last_seq.get(ids[cid], seq), seq)
    grid_end = max(_last(next(b for b in c.blocks(t) if b.seq == s)) for t, s in last_seq.items())
    off, ln = cs[k]
    n = cut(p, off + 9 + ln // 2)
    cut_flag = _flag(
        "cut_off",
        detail=f"no trial_end record; file ends at byte {n} inside a CHUNK record (starting "
        f"at byte {off}, {ln} bytes long); data up to {_rel(grid_end, start):.3f} s",
    )
    return Expect(
        p.stem, flags=(*_lost_at_end(c, last_seq, start), cut_flag), marks=_marks("cut_off")
    )


def _cut_summary(p: Path) -> Expect:
    recs = top_records(p)
    i_end = next(i for i, (_, op, _) in enumerate(recs) if op == DATA_END)
    off, op, ln = recs[i_end + 2]  # a record of the summary section
    n = cut(p, off + 9 + ln // 2)
    name = {
        0x03: "SCHEMA",
        0x04: "CHANNEL",
        0x08: "CHUNK_INDEX",
        0x0A: "ATTACHMENT_INDEX",
        0x0B: "STATISTICS",
        0x0D: "METADATA_INDEX",
        0x0E: "SUMMARY_OFFSET",
    }[op]
    why = f"file ends at byte {n} inside a {name} record (starting at byte {off}, {ln} bytes long)"
    flag = _flag("cut_off", detail=f"{why} (after the trial_end record)")
    return Expect(p.stem, flags=(flag,), marks=_marks("cut_off"))


def _one_byte_short(p: Path) -> Expect:
    cut(p, p.stat().st_size - 1)
    why = "footer not followed by the closing magic bytes (after the trial_end record)"
    return Expect(p.stem, flags=(_flag("cut_off", detail=why),), marks=_marks("cut_off"))


def _fault_chunk(p: Path) -> int:
    """The chunk holding CHANNEL's block at FAULT_AT_S."""
    c = read_raw(p)
    blocks, k, _ = _fault_block(c)
    cid = {v: i for i, v in channel_ids(p).items()}[CHANNEL]
    return next(
        i
        for i in range(len(chunks(p)))
        if any(ch == cid and s == blocks[k].seq for ch, s, _ in chunk_messages(p, i))
    )


def _damaged_chunk_flags(p: Path, k: int, reason: str) -> tuple[str, ...]:
    """decode_error for chunk ``k``, then lost_blocks on every topic it held (topic
    order), where their blocks were (the file before the damage)."""
    c = read_raw(p)
    start = c.start_ns()
    t_a, t_b = chunk_times(p, k)
    ids = channel_ids(p)
    lost: dict[str, set[int]] = {}
    for cid, seq, _ in chunk_messages(p, k):
        if ids[cid] != EVENTS_TOPIC:
            lost.setdefault(ids[cid], set()).add(seq)
    off, _ = chunks(p)[k]
    topics = sorted({ids[cid] for cid, _, _ in chunk_messages(p, k)})
    flags = [
        _flag(
            "decode_error",
            None,
            _rel(t_a, start),
            _rel(t_b, start),
            detail=f"chunk at byte {off} unreadable ({reason}); its messages are lost; "
            f"topics {', '.join(topics)}",
        )
    ]
    for topic in sorted(lost):
        blocks = c.blocks(topic)
        seqs = sorted(lost[topic])
        i0 = next(i for i, b in enumerate(blocks) if b.seq == seqs[0])
        i1 = next(i for i, b in enumerate(blocks) if b.seq == seqs[-1])
        assert i1 - i0 + 1 == len(seqs) and i0 > 0 and i1 + 1 < len(blocks)
        a_ns, b_ns = _end(blocks[i0 - 1]), blocks[i1 + 1].t0_ns
        P = blocks[i0].period_ns
        flags.append(
            _flag(
                "lost_blocks",
                topic,
                _rel(a_ns, start),
                _rel(b_ns, start),
                (b_ns - a_ns) // P,
                "seq " + (str(seqs[0]) if len(seqs) == 1 else f"{seqs[0]}-{seqs[-1]}"),
            )
        )
    return tuple(flags)


def _chunk_crc(p: Path) -> Expect:
    """The stored CRC of the chunk at FAULT_AT_S no longer matches its data."""
    p = _small_chunks(p)
    k = _fault_chunk(p)
    expect = _damaged_chunk_flags(p, k, "CRC mismatch")
    off, _ = chunks(p)[k]
    data = bytearray(p.read_bytes())
    (crc,) = struct.unpack_from("<I", data, off + 9 + 24)
    struct.pack_into("<I", data, off + 9 + 24, crc ^ 0xFFFF)
    p.write_bytes(bytes(data))
    return Expect(p.stem, flags=expect, marks=(*_marks("lost_blocks"), *_marks("decode_error")))


def _decompression_failure(p: Path) -> Expect:
    """The first 4 bytes of the chunk's zstd data flipped (flipped bytes further in
    mostly decompress, to wrong data: the CRC case)."""
    import zstandard

    p = _small_chunks(p)
    k = _fault_chunk(p)
    comp, usize, _, kind = chunk_payload(p, k)
    assert kind == "zstd"
    off, _ = chunks(p)[k]
    body = off + 9
    (clen,) = struct.unpack_from("<I", p.read_bytes(), body + 28)
    doff = body + 32 + clen + 8
    data = bytearray(p.read_bytes())
    for i in range(doff, doff + 4):  # the zstd frame's magic number: bit rot there
        data[i] ^= 0xFF
    damaged = bytes(data[doff : doff + len(comp)])
    try:  # what the zstd library says of the damaged data
        zstandard.ZstdDecompressor().decompress(damaged, max_output_size=usize)
    except zstandard.ZstdError as exc:
        reason = str(exc)
    else:
        raise AssertionError("the damaged chunk still decompresses")
    expect = _damaged_chunk_flags(p, k, reason)
    p.write_bytes(bytes(data))
    return Expect(p.stem, flags=expect, marks=(*_marks("lost_blocks"), *_marks("decode_error")))


# ------------------------------------------------------------------ records


def _edit_record(record: str, key: str, value: str | None) -> Callable[[RawContent], None]:
    def edit(c: RawContent) -> None:
        if value is None:
            c.metadata[record].pop(key, None)
        else:
            c.metadata[record][key] = value

    return edit


def _record_fault(edit: Callable[[RawContent], None], problem: str) -> Callable[[Path], Expect]:
    def make(p: Path) -> Expect:
        rewrite(p, edit)
        return Expect(p.stem, error=_ingest_error(p, problem))

    return make


def _drop_record(name: str) -> Callable[[RawContent], None]:
    def edit(c: RawContent) -> None:
        del c.metadata[name]

    return edit


# ------------------------------------------------------------------ the folder


def _symlink_out(p: Path) -> Expect:
    """A link in the day folder to a trial file elsewhere."""
    outside = p.parent.parent / "elsewhere"
    outside.mkdir()
    src = outside / "borrowed.mcap"
    src.write_bytes((p.parent / f"{TARGET}.mcap").read_bytes())
    os.symlink(os.path.relpath(src, p.parent), p)
    problem = f"a symbolic link to {os.readlink(p)!r}, outside the day folder; not followed"
    return Expect(p.stem, error=_ingest_error(p, problem))


def _dangling_symlink(p: Path) -> Expect:
    """A link in the day folder to a file that does not exist (a moved or deleted
    trial): listed and failed, not skipped."""
    os.symlink("99-moved-away.mcap", p)
    return Expect(p.stem, error=_ingest_error(p, "a symbolic link to '99-moved-away.mcap', "
                                                  "which does not exist"))  # fmt: skip


def _not_mcap(p: Path) -> Expect:
    p.write_text("timestamp,acc\n0.0,0.1\n", encoding="utf-8")
    return Expect(p.stem, error=_ingest_error(p, "not an MCAP file (bad magic bytes at the start)"))


def _empty(p: Path) -> Expect:
    p.write_bytes(b"")
    return Expect(p.stem, error=_ingest_error(p, "empty file (0 bytes)"))


def _stray_files(p: Path) -> Expect:
    """Files that are no trial: the run lists them nowhere. (``p``, the LQR copy, is
    a trial: its numbers are the LQR trial's.)"""
    day = p.parent
    (day / "README.txt").write_text("notes of the day\n", encoding="utf-8")
    (day / ".DS_Store").write_bytes(b"\x00\x00\x00\x01Bud1")
    (day / f"{TARGET}.mcap.bak").write_bytes(p.read_bytes())
    (day / "old").mkdir()
    (day / "old" / "09-old-run.mcap").write_bytes(p.read_bytes())
    (day / "99-folder.mcap").mkdir()  # a folder named like a trial
    return Expect(p.stem, flags=(), same_numbers=True)


def _no_trial_end(p: Path) -> Expect:
    """The recorder died after closing its last chunk, before ``trial_end``."""
    c = read_raw(p)
    c.trial_end = None
    write_raw(c, p)
    grid_end = max(_last(c.blocks(t)[-1]) for t in c.channels if t.startswith(DAQ_PREFIX))
    detail = f"no trial_end record; data up to {_rel(grid_end, c.start_ns()):.3f} s"
    return Expect(p.stem, flags=(_flag("cut_off", detail=detail),), marks=_marks("cut_off"))


def _aborted(p: Path) -> Expect:
    def edit(c: RawContent) -> None:
        c.trial_end = {"status": "aborted", "reason": "operator stop: <b>oil leak</b>"}

    rewrite(p, edit)
    flag = _flag("aborted", detail="operator stop: <b>oil leak</b>")
    return Expect(p.stem, flags=(flag,), marks=_marks("aborted"))


_LAWS = "('none', 'lqr', 'bang_bang', 'modified_bang_bang')"

#: Every fault kind of the suite, in docs/faults.md's order.
CASES: tuple[FaultCase, ...] = (
    FaultCase("saturation_top", "clipped (the top code, with adc_bits)",
              lambda p: _saturate(p, top=True, keep_adc_bits=True)),
    FaultCase("saturation_top_no_adc_bits", "clipped (held at the channel's maximum)",
              lambda p: _saturate(p, top=True, keep_adc_bits=False)),
    FaultCase("saturation_bottom", "clipped (the bottom code)",
              lambda p: _saturate(p, top=False, keep_adc_bits=True)),
    FaultCase("saturation_bottom_no_adc_bits", "clipped (full scale -range_v)",
              lambda p: _saturate(p, top=False, keep_adc_bits=False)),
    FaultCase("sensitivity_zero", "error",
              _bad_calibration("/daq/floor2_acc", "sensitivity", "0",
                               "is zero: every sample would read 0 (a negative sensitivity, "
                               "an inverted transducer, is accepted)")),
    FaultCase("sensitivity_not_finite", "error",
              _bad_calibration("/daq/floor2_acc", "sensitivity", "nan", "is not finite")),
    FaultCase("sensitivity_absurd", "error",
              _bad_calibration("/daq/floor2_acc", "sensitivity", "250000000.0",
                               "is absurd: |sensitivity| must lie within 1e-06..1e+06 g per volt")),
    FaultCase("sensitivity_negative", "accepted (an inverted transducer)", _inverted_transducer),
    FaultCase("offset_beyond_range", "error",
              _bad_calibration("/daq/floor1_acc", "offset_v", "12.5",
                               "lies beyond the range +-10 V")),
    FaultCase("disp_transducer_bad_calibration",
              "bad_metadata, channel dropped; the floor estimated through the model",
              _bad_disp_calibration),
    FaultCase("range_not_positive", "error",
              _bad_calibration("/daq/base_acc", "range_v", "0",
                               "must be > 0 (full scale is +-range_v)")),
    FaultCase("range_not_positive_optional_channel", "bad_metadata, channel dropped",
              _bad_optional_range),
    FaultCase("adc_bits_bad", "error",
              _bad_calibration("/daq/floor3_acc", "adc_bits", "16.5",
                               "is not an integer in 2..32")),
    FaultCase("t0_jumps_back", "timing (overlap) + lost_blocks", _t0_backwards),
    FaultCase("t0_jumps_forward", "timing (overlap) + lost_blocks", _t0_jumps_forward),
    FaultCase("clock_steps_forward", "timing (the jump, to the topic's end)", _clock_step),
    FaultCase("wrong_period_ns", "timing (wrong period_ns) + lost_blocks", _wrong_period),
    FaultCase("off_the_grid", "timing (off the grid) + lost_blocks", _off_grid),
    FaultCase("lost_blocks_start", "lost_blocks (before the first block)", _lost_start),
    FaultCase("lost_blocks_middle", "lost_blocks", _lost_middle),
    FaultCase("lost_blocks_end", "lost_blocks (after the last block received)", _lost_end),
    FaultCase("duplicate_block", "duplicate_blocks (numbers unchanged)",
              lambda p: _repeat_block(p, change=False)),
    FaultCase("conflicting_block", "conflicting_blocks + lost_blocks",
              lambda p: _repeat_block(p, change=True)),
    FaultCase("nan_burst_protobuf", "nonfinite", lambda p: _nan_burst(p, ENCODING_PROTOBUF)),
    FaultCase("nan_burst_json", "nonfinite", lambda p: _nan_burst(p, ENCODING_JSON)),
    FaultCase("truncated_magic", "error", _cut_magic),
    FaultCase("truncated_header", "error", _cut_header),
    FaultCase("truncated_first_chunk", "error (cut off)", _cut_first_chunk),
    FaultCase("truncated_middle_chunk", "cut_off (+ lost_blocks at the end)", _cut_middle_chunk),
    FaultCase("truncated_summary", "cut_off (after trial_end)", _cut_summary),
    FaultCase("one_byte_short", "cut_off (after trial_end)", _one_byte_short),
    FaultCase("no_trial_end", "cut_off", _no_trial_end),
    FaultCase("aborted", "aborted", _aborted),
    FaultCase("chunk_crc", "decode_error + lost_blocks", _chunk_crc),
    FaultCase("decompression_failure", "decode_error + lost_blocks", _decompression_failure),
    FaultCase("format_version_unknown", "error",
              _record_fault(_edit_record("trial", "format_version", "2"),
                            "format_version '2' is not supported (this ingest reads "
                            "format_version '1')")),
    FaultCase("no_trial_record", "error",
              _record_fault(_drop_record("trial"), "no 'trial' metadata record")),
    FaultCase("no_rig_record", "error",
              _record_fault(_drop_record("rig"), "no 'rig' metadata record")),
    FaultCase("no_controller_record", "error",
              _record_fault(_drop_record("controller"),
                            "no 'controller' metadata record (required: control_law is 'lqr')")),
    FaultCase("unknown_control_law", "error",
              _record_fault(_edit_record("trial", "control_law", "fuzzy"),
                            f"metadata 'trial' key 'control_law': 'fuzzy' is not one of {_LAWS}")),
    FaultCase("gains_wrong_length", "error",
              _record_fault(_edit_record("controller", "gain_K", "[1.0, 2.0, 3.0, 4.0, 5.0]"),
                            "metadata 'controller' key 'gain_K': 5 entries, expected "
                            "2 n_stories = 6")),
    FaultCase("symlink_out_of_day", "error (not followed)", _symlink_out, copy=False),
    FaultCase("dangling_symlink", "error", _dangling_symlink, copy=False),
    FaultCase("not_mcap", "error", _not_mcap, copy=False),
    FaultCase("empty_file", "error", _empty, copy=False),
    FaultCase("stray_files", "ignored", _stray_files),
)  # fmt: skip
