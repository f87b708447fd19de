"""Regression tests of issue 11's ingest defects, each on a small synthetic trial
(tests/builders/raw_files.py) rewritten the way the fault happens: saturation at a
two's-complement ADC's codes, calibration metadata, timestamps that jump while seq
counts on, conflicting resends, lost blocks at a topic's end, a file cut inside its
first chunk, an empty file, a symbolic link out of the day folder. The whole-day
version of each (with Table 1) is tests/e2e/test_faults.py."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from pipeline.data import Trial
from pipeline.ingest import IngestError, read_day, read_trial
from pipeline.run.folders import day_files, input_hashes
from tests.builders.raw_files import (
    Block,
    Message,
    RawContent,
    chunks,
    cut,
    read_raw,
    tree_sha256,
    write_raw,
    write_raw_trial,
)
from tests.builders.samples import assert_held

TOPIC = "/daq/floor2_acc"


@pytest.fixture
def raw(tmp_path: Path) -> Path:
    day = tmp_path / "raw" / "2026-12-12"
    day.mkdir(parents=True)
    return day


def _ingest(path: Path) -> Trial:
    before = tree_sha256(path.parent)
    try:
        return read_trial(path)
    finally:
        assert tree_sha256(path.parent) == before


def _flags(t: Trial, kind: str) -> list[str]:
    return [str(f) for f in t.flags if f.kind == kind]


def _rel(t_ns: int, start_ns: int) -> float:
    return (t_ns - start_ns) * 1e-9


def _block_times(b: Block) -> np.ndarray:
    return b.t0_ns + np.arange(b.values.size, dtype=np.int64) * b.period_ns


# ------------------------------------------------------------------ saturation


@pytest.mark.parametrize("top", [True, False])
def test_saturation_without_adc_bits_is_found_from_held_runs(raw: Path, top: bool) -> None:
    """Defect 1: a 16-bit ADC tops out one LSB below range_v; without adc_bits a run
    held at the channel's maximum is saturation all the same."""
    truth = write_raw_trial(raw / "01-sat.mcap", adc_bits=None)
    c = read_raw(truth.path)
    lsb = 20.0 / 2**16
    value = 10.0 - lsb if top else -10.0
    hit = c.blocks(TOPIC)[15:20]
    for b in hit:
        b.values[:] = value
    write_raw(c, truth.path)
    t = _ingest(truth.path)
    (flag,) = [f for f in t.flags if f.kind == "clipped"]
    n = sum(b.values.size for b in hit)
    assert (flag.topic, flag.count) == (TOPIC, n)
    assert flag.t_start_s == _rel(hit[0].t0_ns, truth.start_ns)
    assert flag.t_end_s == _rel(int(_block_times(hit[-1])[-1]), truth.start_ns)
    if top:
        assert flag.detail == (
            f"{n} held at {value:.6g} V, the channel's maximum, in runs of >= 5 samples "
            "(no adc_bits: saturation taken)"
        )
    else:
        assert flag.detail == f"{n} at full scale +-10 V"
    ch = t.channels[TOPIC]
    assert int((~ch.valid).sum()) == n  # not valid data: NaN on the DAQ base
    assert np.isnan(t.daq["floor2_acc"][~ch.valid]).all()


def test_a_few_samples_at_the_maximum_are_not_saturation(raw: Path) -> None:
    """Four samples in a row at the maximum (below HELD_RUN_SAMPLES) are left alone,
    and so is a long run at a maximum below half of full scale."""
    truth = write_raw_trial(raw / "01-peak.mcap", adc_bits=None)
    c = read_raw(truth.path)
    blocks = c.blocks(TOPIC)
    blocks[10].values[:4] = 9.5
    blocks[20].values[:] = np.where(np.arange(blocks[20].values.size) < 8, -4.0, 0.0)
    write_raw(c, truth.path)
    assert _flags(_ingest(truth.path), "clipped") == []


# ----------------------------------------------------------------- calibration


@pytest.mark.parametrize(
    ("key", "value", "why"),
    [
        ("sensitivity", "0", "is zero: every sample would read 0 (a negative sensitivity, "
         "an inverted transducer, is accepted)"),
        ("sensitivity", "inf", "is not finite"),
        ("sensitivity", "1e-9", "is absurd: |sensitivity| must lie within 1e-06..1e+06 g per volt"),
        ("offset_v", "-10.5", "lies beyond the range +-10 V"),
        ("range_v", "-10", "must be > 0 (full scale is +-range_v)"),
        ("adc_bits", "0", "is not an integer in 2..32"),
        ("adc_bits", "sixteen", "is not a number"),
        ("lowpass_hz", "0", "must be > 0"),
    ],
)  # fmt: skip
def test_bad_calibration_of_a_required_channel_is_an_error(
    raw: Path, key: str, value: str, why: str
) -> None:
    """Defect 2: a sensitivity of 0 made floor 2's acceleration 0.000 g; now the
    trial fails naming the file, the channel and the key."""
    truth = write_raw_trial(raw / "02-cal.mcap")
    c = read_raw(truth.path)
    enc, md = c.channels[TOPIC]
    c.channels[TOPIC] = (enc, {**md, key: value})
    write_raw(c, truth.path)
    with pytest.raises(IngestError) as e:
        _ingest(truth.path)
    assert str(e.value) == f"{truth.path}: {TOPIC}: channel metadata key {key!r} = {value!r} {why}"
    assert e.value.topic == TOPIC


def test_inverted_transducer_is_accepted(raw: Path) -> None:
    """A negative sensitivity is an accelerometer mounted the other way round."""
    truth = write_raw_trial(raw / "02-inv.mcap")
    ref = _ingest(truth.path)
    c = read_raw(truth.path)
    enc, md = c.channels[TOPIC]
    off = float(md["offset_v"])
    c.channels[TOPIC] = (enc, {**md, "sensitivity": repr(-float(md["sensitivity"]))})
    for b in c.blocks(TOPIC):
        b.values = 2 * off - b.values  # what the inverted transducer outputs
    write_raw(c, truth.path)
    t = _ingest(truth.path)
    assert t.flags == ()
    np.testing.assert_allclose(t.daq["floor2_acc"], ref.daq["floor2_acc"], rtol=0, atol=1e-12)


# --------------------------------------------------------------------- timing


def _shift(c: RawContent, b: Block, by_ns: int) -> None:
    b.t0_ns += by_ns
    for m in c.messages:
        if m.block is b:
            m.log_time = b.t0_ns


def test_t0_jumping_back_never_overwrites_valid_data(raw: Path) -> None:
    """Defect 3: seq 12's t0 jumps back onto seq 10 (seq keeps counting). Seq 10 keeps
    its samples, seq 12 is dropped, and its span is flagged lost with seq and time."""
    truth = write_raw_trial(raw / "03-back.mcap")
    c = read_raw(truth.path)
    blocks = c.blocks(TOPIC)
    orig = [b.values.copy() for b in blocks]
    b12, b10 = blocks[12], blocks[10]
    where = b12.t0_ns
    _shift(c, b12, b10.t0_ns - b12.t0_ns)
    write_raw(c, truth.path)
    t = _ingest(truth.path)
    s = truth.start_ns
    n = b12.values.size
    assert _flags(t, "timing") == [
        f"timing {TOPIC} at {_rel(b10.t0_ns, s):.1f}-{_rel(int(_block_times(b10)[-1]), s):.1f} s "
        f"({n} samples) - seq 12 overlap: its samples land on seq 10; t0_ns jumps -0.200000 s "
        "from seq 11; block dropped, span lost"
    ]
    assert _flags(t, "lost_blocks") == [
        f"lost_blocks {TOPIC} at {_rel(where, s):.1f}-{_rel(where + n * b12.period_ns, s):.1f} s "
        f"({n} samples) - seq 12; seq 12 received but dropped (overlap)"
    ]
    ch, tt = t.channels[TOPIC], truth.topics[TOPIC]
    i10, i12 = 10 * n, 12 * n
    np.testing.assert_array_equal(orig[10], tt.written[i10 : i10 + n])  # seq 10 as written
    expect = (orig[10] - tt.offset_v) * tt.sensitivity * 9.80665
    assert_held(ch.values_si[i10 : i10 + n], expect, 0.5)
    assert ch.valid[:i12].all() and ch.valid[i12 + n :].all()
    assert not ch.valid[i12 : i12 + n].any() and np.isnan(t.daq["floor2_acc"][i12 : i12 + n]).all()


def test_a_clock_step_forward_is_kept_and_flagged_to_the_end(raw: Path) -> None:
    truth = write_raw_trial(raw / "03-step.mcap")
    c = read_raw(truth.path)
    blocks = c.blocks(TOPIC)
    for b in blocks[20:]:
        _shift(c, b, 30 * b.period_ns)
    write_raw(c, truth.path)
    t = _ingest(truth.path)
    s = truth.start_ns
    a = blocks[19].t0_ns + blocks[19].values.size * blocks[19].period_ns
    n_after = sum(b.values.size for b in blocks[20:])
    end = int(_block_times(blocks[-1])[-1])
    assert _flags(t, "timing") == [
        f"timing {TOPIC} at {_rel(a, s):.1f}-{_rel(end, s):.1f} s ({n_after} samples) - seq 20: "
        "t0_ns jumps +0.030000 s from seq 19 with no seq missing: 30 samples without data, "
        f"and the {n_after} samples from seq 20 on rest on the jumped clock"
    ]
    assert _flags(t, "lost_blocks") == []  # 30 ms: less than a block past the others


@pytest.mark.parametrize("cause", ["wrong period_ns", "off the grid"])
def test_a_block_at_another_period_or_off_the_grid_is_dropped(raw: Path, cause: str) -> None:
    truth = write_raw_trial(raw / "03-grid.mcap")
    c = read_raw(truth.path)
    b = c.blocks(TOPIC)[7]
    P = b.period_ns
    if cause == "wrong period_ns":
        b.period_ns = 3 * P
        what, jump = f"period_ns {3 * P}, not the topic's {P}", ""
    else:
        _shift(c, b, P // 4)
        what, jump = (
            f"t0_ns {P // 4} ns past the topic's {P} ns grid",
            "; t0_ns jumps +0.000250 s from seq 6",
        )
    write_raw(c, truth.path)
    t = _ingest(truth.path)
    (timing,) = _flags(t, "timing")
    assert timing.endswith(f"- seq 7 {cause}: {what}{jump}; block dropped, span lost")
    (lost,) = _flags(t, "lost_blocks")
    assert lost.endswith(f"- seq 7; seq 7 received but dropped ({cause})")
    assert not t.channels[TOPIC].valid[700:800].any() and t.channels[TOPIC].valid[800:].all()


# ------------------------------------------------------------------- resends


def test_a_conflicting_resend_is_not_a_duplicate(raw: Path) -> None:
    """Defect 5: a block repeated with other contents gets its own flag, and neither
    copy is trusted."""
    truth = write_raw_trial(raw / "04-rep.mcap", duplicate_seqs={"/daq/floor1_acc": {4}})
    c = read_raw(truth.path)
    b = c.blocks(TOPIC)[9]
    c.messages.append(Message(TOPIC, b.t0_ns, Block(b.t0_ns, b.period_ns, b.seq, b.values + 0.1)))
    write_raw(c, truth.path)
    t = _ingest(truth.path)
    s = truth.start_ns
    end = int(_block_times(b)[-1])
    assert _flags(t, "duplicate_blocks") == [
        "duplicate_blocks /daq/floor1_acc (100 samples) - 1 repeated seq (4) with identical "
        "contents; first kept"
    ]
    assert _flags(t, "conflicting_blocks") == [
        f"conflicting_blocks {TOPIC} at {_rel(b.t0_ns, s):.1f}-{_rel(end, s):.1f} s (100 samples) "
        "- seq 9 received 2 times with different contents; every copy dropped"
    ]
    (lost,) = _flags(t, "lost_blocks")
    assert lost.endswith("- seq 9; seq 9 received with conflicting contents")
    assert not t.channels[TOPIC].valid[900:1000].any()
    assert t.channels["/daq/floor1_acc"].valid.all()


def test_blocks_lost_at_the_end_of_a_topic_are_flagged(raw: Path) -> None:
    truth = write_raw_trial(raw / "04-end.mcap")
    c = read_raw(truth.path)
    blocks = c.blocks(TOPIC)
    last = blocks[-3]
    gone = {id(b) for b in blocks[-2:]}
    c.messages = [m for m in c.messages if id(m.block) not in gone]
    write_raw(c, truth.path)
    t = _ingest(truth.path)
    st, P = truth.start_ns, last.period_ns
    grid_end = int(truth.topics["/daq/base_acc"].t_ns[-1])
    end = int(_block_times(last)[-1])
    short = grid_end - end
    assert _flags(t, "lost_blocks") == [
        f"lost_blocks {TOPIC} at {_rel(end + P, st):.1f}-{_rel(grid_end, st):.1f} s "
        f"({short // P} samples) - after seq {last.seq}, the last block received: the channel "
        f"ends {short * 1e-9:.3f} s before the other DAQ channels"
    ]
    assert np.isnan(t.daq["floor2_acc"][-(short // P) :]).all()


# ---------------------------------------------------------------- files, folders


def test_cut_inside_the_first_chunk_says_cut_off(raw: Path) -> None:
    """Defect 4: not 'required DAQ channel /daq/base_acc is missing'."""
    truth = write_raw_trial(raw / "05-cut.mcap")
    off, ln = chunks(truth.path)[0]
    n = cut(truth.path, off + 9 + ln // 3)
    with pytest.raises(IngestError) as e:
        _ingest(truth.path)
    assert e.value.problem == (
        f"cut off before any sample was complete: file ends at byte {n} inside a CHUNK record "
        f"(starting at byte {off}, {ln} bytes long); no sample of the required DAQ channel "
        "/daq/base_acc before the cut"
    )


def test_empty_and_stub_files(raw: Path) -> None:
    (raw / "06-empty.mcap").write_bytes(b"")
    (raw / "07-stub.mcap").write_bytes(b"\x89MCA")
    with pytest.raises(IngestError, match=r"06-empty\.mcap: empty file \(0 bytes\)$"):
        _ingest(raw / "06-empty.mcap")
    with pytest.raises(IngestError, match=r"07-stub\.mcap: file ends at byte 4 inside the MCAP"):
        _ingest(raw / "07-stub.mcap")


def test_a_symlink_out_of_the_day_is_not_followed(raw: Path, tmp_path: Path) -> None:
    """Defect 7: listed as a trial file, never read (nor hashed), reported; a link to
    a file of the folder itself is an ordinary trial file."""
    truth = write_raw_trial(raw / "01-a.mcap")
    elsewhere = tmp_path / "elsewhere.mcap"
    elsewhere.write_bytes(truth.path.read_bytes())
    os.symlink(elsewhere, raw / "02-link.mcap")
    os.symlink("01-a.mcap", raw / "03-inside.mcap")  # a link inside the folder is fine
    assert [p.name for p in day_files(raw)] == ["01-a.mcap", "02-link.mcap", "03-inside.mcap"]
    hashes, _ = input_hashes(raw, day_files(raw))
    assert hashes["02-link.mcap"] == f"link:{elsewhere}"  # keyed by the link, not read
    a, b, c = read_day(raw)
    assert isinstance(a, Trial) and isinstance(c, Trial)
    assert isinstance(b, IngestError)
    assert b.problem == (
        f"a symbolic link to {str(elsewhere)!r}, outside the day folder; not followed"
    )
