"""Ingest of raw trial files written by tests.builders.raw_files: round trips against the known
truth, independent re-implementations of the time alignment, and one crafted file per
fault (each either a clear IngestError or a flagged trial). Every test checks that the
raw folder is byte-identical afterwards."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main as cli_main
from pipeline.data import SAMPLE_DTYPE, UNIT_TO_SI, Trial
from pipeline.formats.raw import encode_sample_block_pb, encode_varint, sample_block_message_class
from pipeline.ingest import IngestError, decode_sample_block_pb, read_day, read_trial
from pipeline.ingest.decode import decode_pb_blocks
from tests.builders.raw_files import (
    SyntheticTrial,
    chunk_records,
    corrupt_chunk,
    tree_sha256,
    truncate_file,
    write_raw_trial,
)
from tests.builders.samples import assert_held


@pytest.fixture
def raw(tmp_path: Path) -> Iterator[Path]:
    """An empty raw day folder under tmp_path (tests write their crafted files here)."""
    day = tmp_path / "raw" / "2026-12-12"
    day.mkdir(parents=True)
    yield day


class Frozen:
    """Fingerprint a raw folder; ``check()`` asserts that nothing in it changed."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.before = tree_sha256(folder)
        assert self.before, "empty raw folder"

    def check(self) -> None:
        assert tree_sha256(self.folder) == self.before


#: The relative rounding of a sample held in SAMPLE_DTYPE (round to nearest: half an ulp)
#: over the float64 computation's own last bits.
SAMPLE_ROUNDING = 2.0**-24 * (1 + 1e-9)


def ingest(path: Path, **kw: float) -> Trial:
    frozen = Frozen(path.parent)
    try:
        return read_trial(path, **kw)
    finally:
        frozen.check()


def flags_of(trial: Trial, kind: str) -> list[str]:
    return [str(f) for f in trial.flags if f.kind == kind]


# ------------------------------------------------------------------------ round trips


def _check_round_trip(truth: SyntheticTrial, trial: Trial) -> None:
    assert trial.flags == ()
    assert trial.status == "completed"
    for topic, tt in truth.topics.items():
        ch = trial.channels[topic]
        # times exact: the same integer-ns arithmetic, not approximately
        np.testing.assert_array_equal(ch.t_s, truth.t_s(topic))
        scale = UNIT_TO_SI[tt.unit]
        if tt.step_eng:  # quantized sensor: within one quantization step of what it saw
            assert np.max(np.abs(ch.values_si - tt.si)) <= tt.step_eng * scale
            # and (volts - offset) * sensitivity of what was written, rounded to the
            # samples' dtype (single precision: at most half its ulp, 2^-24 relative)
            np.testing.assert_allclose(
                ch.values_si,
                (tt.written - tt.offset_v) * tt.sensitivity * scale,
                rtol=SAMPLE_ROUNDING,
                atol=1e-300,
            )
        else:
            np.testing.assert_allclose(ch.values_si, tt.si, rtol=SAMPLE_ROUNDING, atol=0)
        assert ch.values_si.dtype == SAMPLE_DTYPE
        assert ch.valid.all()


@pytest.mark.parametrize("encoding", ["protobuf", "json", "mixed"])
def test_round_trip(raw: Path, encoding: str) -> None:
    truth = write_raw_trial(raw / "01-rt.mcap", encoding=encoding)
    if encoding == "mixed":
        assert set(truth.encodings.values()) == {"protobuf", "json"}
    trial = ingest(truth.path)
    _check_round_trip(truth, trial)
    assert trial.file_sha256 == hashlib.sha256(truth.path.read_bytes()).hexdigest()
    assert trial.stem == "01-rt"
    assert trial.start_time_ns == truth.start_ns
    # DAQ base: every DAQ channel shares the grid, so daq == channel values
    np.testing.assert_array_equal(trial.t_s, truth.t_s("/daq/base_acc"))
    assert trial.daq_rate_hz == pytest.approx(1000.0, rel=1e-9)
    assert len(trial.daq) == 15
    for name, v in trial.daq.items():
        np.testing.assert_array_equal(v, trial.channels[f"/daq/{name}"].values_si)
    assert trial.t_s[0] < -0.5 and (trial.t_s < 0).sum() == 501  # the quiet lead-in
    assert [(e.event, e.text) for e in trial.events] == [
        ("start", "go"),
        ("marker", "halfway"),
        ("stop", ""),
    ]
    assert trial.events[0].t_s == 0.0


def test_metadata_parsed_to_si(raw: Path) -> None:
    truth = write_raw_trial(
        raw / "01-m.mcap",
        trial_overrides={"lab_humidity": "40 %"},
        rig_overrides={"builder": "shop"},
    )
    t = ingest(truth.path)
    assert t.meta.trial_id == "2026-12-12/01" and t.meta.sequence == 1
    assert t.meta.kind == "earthquake" and t.meta.control_law == "modified_bang_bang"
    assert t.meta.excitation_scale == 0.25
    assert t.meta.notes == "synthetic trial; <script>x</script>"  # kept verbatim (escaped later)
    assert t.meta.extra == {"lab_humidity": "40 %"}
    assert t.rig.n_stories == 3 and t.rig.floor_masses_kg == (1000.0, 1010.0, 1020.0)
    assert t.rig.tendon_stiffness_N_per_m == 438e3
    assert t.rig.extra == {"builder": "shop"}
    assert t.rig.tendon_horizontal_stiffness_N_per_m == pytest.approx(
        2 * 438e3 * np.cos(np.deg2rad(36.0)) ** 2, rel=1e-12
    )
    c = t.controller
    assert c is not None
    assert (c.law, c.u_max_N, c.order, c.alpha, c.delay_samples) == (
        "modified_bang_bang",
        1590.0,
        3,
        0.02,
        1,
    )
    np.testing.assert_array_equal(c.switching_row, np.linspace(0.5, 1.5, 6))
    assert c.Q is not None and c.Q.shape == (6, 6)
    info = t.info("tendon2_force")
    assert (info.unit, info.sensitivity, info.offset_v, info.range_v, info.direction) == (
        "kN",
        2.0,
        0.05,
        10.0,
        -1.0,
    )
    assert (info.lowpass_hz, info.lowpass_order, info.sample_rate_hz) == (50.0, 4, 1000.0)
    assert t.channels["/controller/force_cmd"].info.unit == "kN"


def test_controller_and_table_alignment_match_independent_implementations(raw: Path) -> None:
    truth = write_raw_trial(raw / "01-a.mcap")
    t = ingest(truth.path)
    grid_ns = truth.topics["/daq/base_acc"].t_ns
    # zero-order hold, by brute force: the latest controller sample at or before each instant
    fc = truth.topics["/controller/force_cmd"]
    expect = np.full(grid_ns.size, np.nan)
    for k, tn in enumerate(grid_ns):
        before = np.nonzero(fc.t_ns <= tn)[0]
        if before.size and tn < fc.t_ns[-1] + fc.period_ns:
            expect[k] = fc.eng[before[-1]] * 1e3  # kN -> N
    assert t.controller_force_cmd_N is not None
    assert_held(t.controller_force_cmd_N, expect, 0.5)
    assert np.isnan(t.controller_force_cmd_N).sum() == np.isnan(expect).sum()
    sw = truth.topics["/controller/switching"]
    assert t.controller_switching is not None
    assert np.nanmax(np.abs(t.controller_switching)) == pytest.approx(
        np.max(np.abs(sw.eng)), rel=0.05
    )
    # linear interpolation of the table drive, by a different formula
    tb = truth.topics["/table/drive"]
    j = np.searchsorted(tb.t_ns, grid_ns, side="right") - 1
    inside = (j >= 0) & (j < tb.t_ns.size - 1)
    jj = np.clip(j, 0, tb.t_ns.size - 2)
    w = (grid_ns - tb.t_ns[jj]) / tb.period_ns
    lin = (tb.eng[jj] * (1 - w) + tb.eng[jj + 1] * w) * 9.80665
    lin[~inside] = np.nan
    assert t.table_drive_m_s2 is not None
    assert_held(t.table_drive_m_s2, lin)


def test_daq_channel_at_other_rate_is_resampled_and_recorded(raw: Path) -> None:
    """One channel at 2 kHz, on another phase than the 1 kHz ones: the base grid is the
    fastest channel's (docs/sensor-layouts.md, "Mixed rates"), the 1 kHz channels are
    brought up onto it linearly (their instants are not on it), each with its step."""
    truth = write_raw_trial(raw / "01-r.mcap", daq_rate_overrides={"floor1_vel": 2000.0})
    t = ingest(truth.path)
    steps = {s.params["topic"]: s for s in t.steps if s.name == "resample_daq_channel"}
    daq_topics = [tp for tp in t.channels if tp.startswith("/daq/")]
    assert sorted(steps) == sorted(tp for tp in daq_topics if tp != "/daq/floor1_vel")
    step = steps["/daq/base_acc"]
    assert step.params["from_period_ns"] == 1_000_000 and step.params["to_period_ns"] == 500_000
    assert step.params["method"] == "linear"
    ch = t.channels["/daq/floor1_vel"]
    assert t.daq_rate_hz == pytest.approx(2000.0)
    np.testing.assert_array_equal(t.daq["floor1_vel"], ch.values_si)
    acc = t.channels["/daq/base_acc"]
    expect = np.interp(t.t_s, acc.t_s, acc.values_si, left=np.nan, right=np.nan)
    assert_held(t.daq["base_acc"], expect, 0.5)  # interpolated from the held samples
    assert t.flags == ()


def test_uncontrolled_trial_needs_no_controller(raw: Path) -> None:
    truth = write_raw_trial(raw / "01-n.mcap", control_law="none")
    t = ingest(truth.path)
    assert (
        t.controller is None and t.controller_force_cmd_N is None and t.controller_switching is None
    )
    assert t.table_drive_m_s2 is not None


# ------------------------------------------------------------------ protobuf decoding


def test_hand_decoder_accepts_any_valid_protobuf_layout() -> None:
    SB = sample_block_message_class()
    v = np.array([1.5, -2.0, np.pi])
    lib = SB(t0_ns=-7, period_ns=1_000_000, seq=42, values=v).SerializeToString()
    t0, per, seq, segs = decode_sample_block_pb(lib)
    assert (t0, per, seq) == (-7, 1_000_000, 42)
    np.testing.assert_array_equal(np.frombuffer(b"".join(segs)), v)
    # fields reversed, an unknown varint field (7) and an unknown string field (15),
    # values unpacked (one fixed64 per double): still valid protobuf
    odd = (
        b"\x38"
        + encode_varint(99)
        + b"".join(b"\x21" + x.tobytes() for x in v)
        + b"\x18"
        + encode_varint(42)
        + b"\x7a\x03abc"
        + b"\x10"
        + encode_varint(1_000_000)
        + b"\x08"
        + encode_varint((1 << 64) - 7)
    )
    m = SB.FromString(odd)  # the library agrees it is the same block
    assert (m.t0_ns, m.period_ns, m.seq, list(m.values)) == (-7, 1_000_000, 42, v.tolist())
    blk = decode_pb_blocks([0, 0, 0], [lib, odd, encode_sample_block_pb(5, 1, 0, np.zeros(0))])
    assert blk.t0_ns.tolist() == [-7, -7, 5] and blk.seq.tolist() == [42, 42, 0]
    assert blk.count.tolist() == [3, 3, 0] and blk.bad == ()
    np.testing.assert_array_equal(blk.values, np.concatenate([v, v]))
    # the vectorized path (uniform layout) gives the same answer as message by message
    msgs = [encode_sample_block_pb(10 * k - 50, 3, k, np.arange(k, dtype=float)) for k in range(20)]
    fast = decode_pb_blocks([0] * 20, msgs)
    slow = decode_pb_blocks([0] * 21, [*msgs, odd])
    np.testing.assert_array_equal(fast.t0_ns, slow.t0_ns[:20])
    np.testing.assert_array_equal(fast.values, slow.values[: fast.values.size])
    bad = decode_pb_blocks([123], [lib[:-5]])
    assert bad.seq.size == 0 and bad.bad[0][0] == 123


# -------------------------------------------------------------------------- faults


def test_cut_off_at_half_length(raw: Path) -> None:
    truth = write_raw_trial(raw / "03-cut.mcap", chunk_size=64 * 1024)
    size = truncate_file(truth.path, 0.5)
    t = ingest(truth.path)
    assert t.status == "cut_off"
    (flag,) = flags_of(t, "cut_off")
    assert "no trial_end record" in flag and f"file ends at byte {size}" in flag
    assert 0.5 < t.t_s[-1] < 2.5  # about half of the 3.5 s survived
    # what was read is right
    for topic in ("/daq/base_acc", "/daq/floor3_disp"):
        ch, tt = t.channels[topic], truth.topics[topic]
        n = ch.t_s.size
        np.testing.assert_array_equal(ch.t_s, truth.t_s(topic)[:n])
        assert np.max(np.abs(ch.values_si - tt.si[:n])) <= tt.step_eng * UNIT_TO_SI[tt.unit]


def test_corrupt_chunk_keeps_the_others(raw: Path) -> None:
    truth = write_raw_trial(raw / "04-bad.mcap", chunk_size=64 * 1024)
    assert len(chunk_records(truth.path)) >= 6
    t_a, t_b = corrupt_chunk(truth.path, index=3)
    t = ingest(truth.path)
    (flag,) = [f for f in t.flags if f.kind == "decode_error"]
    assert flag.t_start_s == pytest.approx((t_a - truth.start_ns) * 1e-9)
    assert flag.t_end_s == pytest.approx((t_b - truth.start_ns) * 1e-9)
    assert "04-bad" not in str(flag)  # flags say where in the trial; the trial names the file
    assert "unreadable" in flag.detail and "/daq/floor2_acc" in flag.detail
    lost = flags_of(t, "lost_blocks")
    assert any(s.startswith("lost_blocks /daq/base_acc at ") for s in lost)
    # outside the corrupt span every sample is intact; inside it is NaN and invalid
    ch, tt = t.channels["/daq/floor2_acc"], truth.topics["/daq/floor2_acc"]
    gap = ~ch.valid
    assert gap.any() and np.isnan(ch.values_si[gap]).all()
    tg = ch.t_s[gap]
    assert flag.t_start_s is not None and flag.t_end_s is not None
    assert tg.min() >= flag.t_start_s - 0.1 and tg.max() <= flag.t_end_s + 0.1
    assert np.max(np.abs(ch.values_si[~gap] - tt.si[~gap])) <= tt.step_eng * 9.80665
    assert np.isnan(t.daq["floor2_acc"][gap]).all()
    assert t.status == "completed"


def test_unreadable_file_is_a_clear_error(raw: Path) -> None:
    p = raw / "05-junk.mcap"
    p.write_bytes(b"this is not an mcap file")
    with pytest.raises(IngestError, match=r"05-junk\.mcap: not an MCAP file"):
        ingest(p)


def test_missing_required_channel(raw: Path) -> None:
    truth = write_raw_trial(raw / "06-nofloor.mcap", omit_topics=["/daq/floor2_acc"])
    with pytest.raises(
        IngestError, match=r"06-nofloor\.mcap: required DAQ channel /daq/floor2_acc is missing"
    ) as e:
        ingest(truth.path)
    assert e.value.topic == "/daq/floor2_acc"


def test_missing_optional_channel_is_fine(raw: Path) -> None:
    truth = write_raw_trial(raw / "06-novel.mcap", omit_topics=["/daq/floor2_vel"])
    t = ingest(truth.path)
    assert "floor2_vel" not in t.daq and t.flags == ()


def test_no_trial_metadata(raw: Path) -> None:
    truth = write_raw_trial(raw / "07-anon.mcap", omit_records=["trial"])
    with pytest.raises(IngestError, match=r"07-anon\.mcap: no 'trial' metadata record"):
        ingest(truth.path)


def test_no_rig_or_controller_metadata(raw: Path) -> None:
    a = write_raw_trial(raw / "07-norig.mcap", omit_records=["rig"])
    with pytest.raises(IngestError, match=r"07-norig\.mcap: no 'rig' metadata record"):
        ingest(a.path)
    b = write_raw_trial(raw / "07-noctrl.mcap", omit_records=["controller"], control_law="lqr")
    with pytest.raises(
        IngestError,
        match=r"07-noctrl\.mcap: no 'controller' metadata record "
        r"\(required: control_law is 'lqr'\)",
    ):
        ingest(b.path)


def test_bad_json_in_metadata_names_record_and_key(raw: Path) -> None:
    truth = write_raw_trial(raw / "07-json.mcap", controller_overrides={"switching_row": "[1, 2,"})
    with pytest.raises(
        IngestError, match=r"07-json\.mcap: metadata 'controller' key 'switching_row': invalid JSON"
    ):
        ingest(truth.path)
    t2 = write_raw_trial(raw / "07-mass.mcap", rig_overrides={"floor_masses_kg": "[1000, 1000]"})
    with pytest.raises(
        IngestError, match=r"metadata 'rig' key 'floor_masses_kg': need 3 positive masses"
    ):
        ingest(t2.path)


def test_seq_gap_is_flagged_and_nan_filled(raw: Path) -> None:
    truth = write_raw_trial(raw / "08-gap.mcap", skip_seqs={"/daq/floor2_vel": {7, 8}})
    t = ingest(truth.path)
    tt = truth.topics["/daq/floor2_vel"]
    # blocks 7 and 8 are samples 700..899 of the topic
    a, b = truth.t_s("/daq/floor2_vel")[700], truth.t_s("/daq/floor2_vel")[900]
    assert flags_of(t, "lost_blocks") == [
        f"lost_blocks /daq/floor2_vel at {a:.1f}-{b:.1f} s (200 samples) - seq 7-8"
    ]
    ch = t.channels["/daq/floor2_vel"]
    np.testing.assert_array_equal(ch.t_s, truth.t_s("/daq/floor2_vel"))  # grid kept, gap NaN
    assert np.isnan(ch.values_si[700:900]).all() and not ch.valid[700:900].any()
    assert ch.valid[:700].all() and ch.valid[900:].all()
    assert np.max(np.abs(ch.values_si[900:] - tt.si[900:])) <= tt.step_eng * 0.01
    assert np.isnan(t.daq["floor2_vel"][700:900]).all()


def test_lost_first_blocks_and_duplicates(raw: Path) -> None:
    truth = write_raw_trial(
        raw / "08-dup.mcap",
        skip_seqs={"/daq/floor1_vel": {0, 1}},
        duplicate_seqs={"/daq/floor3_vel": {4}},
    )
    t = ingest(truth.path)
    (lost,) = flags_of(t, "lost_blocks")
    assert lost.startswith(
        "lost_blocks /daq/floor1_vel at -0.5 to -0.3 s (200 samples) - seq 0-1 before"
    )
    assert (
        np.isnan(t.daq["floor1_vel"][:200]).all() and np.isfinite(t.daq["floor1_vel"][200:]).all()
    )
    assert flags_of(t, "duplicate_blocks") == [
        "duplicate_blocks /daq/floor3_vel (100 samples) - 1 repeated seq (4) with identical "
        "contents; first kept"
    ]
    _tt = truth.topics["/daq/floor3_vel"]
    assert t.channels["/daq/floor3_vel"].t_s.size == _tt.t_ns.size


def test_nan_burst(raw: Path) -> None:
    truth = write_raw_trial(
        raw / "09-nan.mcap", nan_ranges={"/daq/floor1_acc": (1.0, 1.2)}, encoding="json"
    )
    t = ingest(truth.path)
    ts = truth.t_s("/daq/floor1_acc")
    burst = (ts >= 1.0) & (ts <= 1.2)
    (flag,) = [f for f in t.flags if f.kind == "nonfinite"]
    assert (flag.topic, flag.count) == ("/daq/floor1_acc", int(burst.sum()))
    assert flag.t_start_s == ts[burst][0] and flag.t_end_s == ts[burst][-1]
    assert str(flag) == f"nonfinite /daq/floor1_acc at 1.0-1.2 s ({burst.sum()} samples)"
    ch = t.channels["/daq/floor1_acc"]
    np.testing.assert_array_equal(ch.valid, ~burst)


def test_clipped_sensor(raw: Path) -> None:
    truth = write_raw_trial(raw / "10-clip.mcap", overrange={"/daq/floor3_disp": 4.0})
    tt = truth.topics["/daq/floor3_disp"]
    lsb = 2 * tt.range_v / 2**16
    at_full_scale = (tt.written >= tt.range_v - lsb) | (tt.written <= -tt.range_v)
    assert (tt.written == tt.range_v - lsb).sum() > 50  # the top code, 1 LSB short
    assert (tt.written == -tt.range_v).sum() > 50  # the bottom code
    t = ingest(truth.path)
    (flag,) = [f for f in t.flags if f.kind == "clipped"]
    assert (flag.topic, flag.count) == ("/daq/floor3_disp", int(at_full_scale.sum()))
    ts = truth.t_s("/daq/floor3_disp")
    assert (flag.t_start_s, flag.t_end_s) == (ts[at_full_scale][0], ts[at_full_scale][-1])
    ch = t.channels["/daq/floor3_disp"]
    np.testing.assert_array_equal(ch.valid, ~at_full_scale)
    # the channel holds the clipped value; the DAQ base marks it NaN
    np.testing.assert_allclose(
        ch.values_si[at_full_scale],
        (tt.written[at_full_scale] - tt.offset_v) * tt.sensitivity * 0.01,
    )
    assert np.isnan(t.daq["floor3_disp"][at_full_scale]).all()
    # one code inside the top and the bottom ones is not clipped
    n_top, n_bottom = (tt.written == tt.range_v - lsb).sum(), (tt.written == -tt.range_v).sum()
    assert flag.detail == (
        f"{n_top} at the top code 9.99969 V, {n_bottom} at the bottom code -10 V "
        "(16-bit ADC over +-10 V)"
    )
    inside = tt.written[~at_full_scale]
    assert inside.max() <= tt.range_v - 2 * lsb and inside.min() >= -tt.range_v + lsb


@pytest.mark.parametrize("version", ["2", "1.0", ""])
def test_unknown_format_version(raw: Path, version: str) -> None:
    truth = write_raw_trial(raw / "11-v2.mcap", trial_overrides={"format_version": version})
    with pytest.raises(
        IngestError,
        match=rf"11-v2\.mcap: format_version '{version}' is not supported "
        r"\(this ingest reads format_version '1'\)",
    ):
        ingest(truth.path)


def test_aborted_and_no_start(raw: Path) -> None:
    a = write_raw_trial(raw / "12-abort.mcap", end_status="aborted", end_reason="actuator overheat")
    t = ingest(a.path)
    assert t.status == "aborted" and t.end_reason == "actuator overheat"
    assert flags_of(t, "aborted") == ["aborted - actuator overheat"]
    b = write_raw_trial(raw / "12-nostart.mcap", start_event=False)
    t = ingest(b.path)
    assert flags_of(t, "no_start_event") == [
        "no_start_event /events - time zero is the first DAQ sample"
    ]
    assert t.t_s[0] == 0.0


def test_short_pre_start(raw: Path) -> None:
    truth = write_raw_trial(raw / "13-short.mcap", pre_start_s=0.2)
    t = ingest(truth.path)
    (f,) = flags_of(t, "short_pre_start")
    assert "0.201 s of data before the start event, 0.5 s required" in f
    assert ingest(truth.path, pre_start_required_s=0.2).flags == ()


def test_bad_optional_channel_metadata_drops_the_channel(
    raw: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    p = raw / "14-range.mcap"
    from tests.builders import raw_files as rawfactory

    orig = rawfactory._daq_channel_specs

    def wrong(n: int, k: int) -> dict[str, dict[str, str]]:
        s = orig(n, k)
        s["actuator_disp"]["range_v"] = "-1"
        return s

    monkeypatch.setattr(rawfactory, "_daq_channel_specs", wrong)
    write_raw_trial(p)
    t = ingest(p)
    assert flags_of(t, "bad_metadata") == [
        "bad_metadata /daq/actuator_disp - /daq/actuator_disp: channel metadata key "
        "'range_v' = '-1' must be > 0 (full scale is +-range_v); channel dropped"
    ]
    assert "actuator_disp" not in t.daq


# ------------------------------------------------------------------------ a whole day


def test_day_with_duplicate_ids_and_a_bad_file(raw: Path) -> None:
    write_raw_trial(raw / "01-a.mcap", trial_id="2026-12-12/01", seed=1)
    write_raw_trial(raw / "02-b.mcap", trial_id="2026-12-12/01", seed=2, encoding="json")
    write_raw_trial(
        raw / "03-c.mcap", trial_id="2026-12-12/03", seed=3, omit_topics=["/daq/base_disp"]
    )
    write_raw_trial(raw / "04-d.mcap", trial_id="2026-12-12/04", seed=4)
    (raw / "truth").mkdir()
    (raw / "truth" / "rig.toml").write_text("# not read by the ingest\n")
    frozen = Frozen(raw)
    items = read_day(raw)
    frozen.check()
    assert [type(x).__name__ for x in items] == ["Trial", "Trial", "IngestError", "Trial"]
    a, b, c, d = items
    assert isinstance(a, Trial) and isinstance(b, Trial) and isinstance(d, Trial)
    expect = "duplicate_trial_id - trial_id '2026-12-12/01' is used by 01-a.mcap, 02-b.mcap"
    assert flags_of(a, "duplicate_trial_id") == [expect] == flags_of(b, "duplicate_trial_id")
    assert d.flags == ()
    assert isinstance(c, IngestError) and "03-c.mcap" in str(c) and "/daq/base_disp" in str(c)


def test_cli_inspect(raw: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_raw_trial(raw / "01-a.mcap", control_law="none", trial_id="d/01")
    write_raw_trial(raw / "02-b.mcap", trial_id="d/02", skip_seqs={"/daq/floor1_acc": {3}})
    frozen = Frozen(raw)
    assert cli_main(["inspect", str(raw)]) == 0
    out = capsys.readouterr().out
    frozen.check()
    lines = out.splitlines()
    assert lines[1].split() == [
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
    ]
    assert lines[3].split() == [
        "01-a.mcap",
        "d/01",
        "earthquake",
        "none",
        "-",
        "3.0",
        "16",
        "1000",
        "completed",
        "0",
    ]
    assert lines[4].split() == [
        "02-b.mcap",
        "d/02",
        "earthquake",
        "modified_bang_bang",
        "3",
        "3.0",
        "18",
        "1000",
        "completed",
        "1",
    ]
    assert "02-b.mcap: lost_blocks /daq/floor1_acc at -0.2 to -0.1 s (100 samples) - seq 3" in out
    # a bad file: listed, exit 1; a missing folder: exit 2
    (raw / "03-bad.mcap").write_bytes(b"\x89MCAP0\r\n")
    assert cli_main(["inspect", str(raw)]) == 1
    out = capsys.readouterr().out
    assert "03-bad.mcap: ERROR nothing readable" in out
    assert cli_main(["inspect", str(raw / "nope")]) == 2


def test_json_metadata_lists_parse(raw: Path) -> None:
    truth = write_raw_trial(raw / "15-lqr.mcap", control_law="lqr")
    t = ingest(truth.path)
    assert t.controller is not None and t.controller.gain_K is not None
    np.testing.assert_array_equal(
        t.controller.gain_K, json.loads(truth.metadata["controller"]["gain_K"])
    )
    assert t.controller.switching_row is None and t.controller.order is None


def test_corrupt_first_chunk_recovers_channels_from_the_summary(raw: Path) -> None:
    """The first chunk holds the channel records; the summary section repeats them."""
    truth = write_raw_trial(raw / "16-bad0.mcap", chunk_size=64 * 1024)
    corrupt_chunk(truth.path, index=0)
    t = ingest(truth.path)
    assert len(t.channels) == 18
    assert t.start_time_ns == truth.start_ns  # the start event was in a later chunk
    assert len([f for f in t.flags if f.kind == "decode_error"]) == 1
    lost = flags_of(t, "lost_blocks")
    assert len(lost) == 18 and all("before the first block" in f for f in lost)
    ch, tt = t.channels["/daq/base_acc"], truth.topics["/daq/base_acc"]
    n = ch.t_s.size
    np.testing.assert_array_equal(ch.t_s, truth.t_s("/daq/base_acc")[-n:])
    np.testing.assert_allclose(ch.values_si, tt.si[-n:], rtol=0, atol=tt.step_eng * 9.80665)


def test_cut_inside_the_metadata_is_an_error_naming_the_file(raw: Path) -> None:
    truth = write_raw_trial(raw / "17-stub.mcap")
    data = truth.path.read_bytes()
    truth.path.write_bytes(data[:200])
    with pytest.raises(
        IngestError, match=r"17-stub\.mcap: .*(no 'trial' metadata|nothing readable)"
    ):
        ingest(truth.path)
