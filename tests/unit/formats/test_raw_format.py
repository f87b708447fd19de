"""The raw-format writer, checked against independent implementations: the protobuf
library's own serialization, mcap's reader with mcap_protobuf's decoder, and
``rerun mcap check``."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from pipeline.formats.raw import (
    EVENT_SCHEMA_NAME,
    SAMPLE_BLOCK_SCHEMA_NAME,
    BlockStream,
    RawTrialWriter,
    encode_sample_block_json,
    encode_sample_block_pb,
    encode_varint,
    required_daq_channels,
    sample_block_message_class,
    sample_block_schema_protobuf,
)
from tests.builders.raw_files import write_raw_trial

SampleBlock = sample_block_message_class()


@pytest.mark.parametrize(
    ("t0", "period", "seq", "n"),
    [
        (1_797_069_600_123_456_789, 1_000_000, 17, 100),
        (0, 0, 0, 0),  # every field at its default: empty message
        (-5, 1, 0, 3),  # negative int64: 10-byte two's complement varint
        (-(1 << 63), (1 << 63) - 1, (1 << 64) - 1, 1),  # extremes
        (1, 2, 3, 0),  # no values
        (127, 128, 16383, 2),  # varint length boundaries
    ],
)
def test_protobuf_encoding_matches_library(t0: int, period: int, seq: int, n: int) -> None:
    v = np.random.default_rng(n).normal(size=n)
    ours = encode_sample_block_pb(t0, period, seq, v)
    lib = SampleBlock(t0_ns=t0, period_ns=period, seq=seq, values=v).SerializeToString()
    assert ours == lib
    back = SampleBlock.FromString(ours)
    assert (back.t0_ns, back.period_ns, back.seq) == (t0, period, seq)
    np.testing.assert_array_equal(np.array(back.values), v)


def test_protobuf_encoding_keeps_special_doubles_bit_exact() -> None:
    v = np.array([np.nan, np.inf, -np.inf, -0.0, 5e-324, 1.7976931348623157e308])
    back = SampleBlock.FromString(encode_sample_block_pb(1, 1, 1, v))
    np.testing.assert_array_equal(np.array(back.values).view(np.uint64), v.view(np.uint64))


def test_varint_and_range_errors() -> None:
    assert encode_varint(0) == b"\x00"
    assert encode_varint(300) == b"\xac\x02"  # the protobuf documentation's example
    with pytest.raises(ValueError, match="outside"):
        encode_varint(-1)
    with pytest.raises(ValueError, match=r"t0_ns=.*int64"):
        encode_sample_block_pb(1 << 63, 1, 0, np.zeros(1))
    with pytest.raises(ValueError, match="seq=-1"):
        encode_sample_block_pb(0, 1, -1, np.zeros(1))


def test_schema_is_the_contract() -> None:
    fds = descriptor_pb2.FileDescriptorSet.FromString(sample_block_schema_protobuf())
    (fd,) = fds.file
    assert (fd.package, fd.syntax) == ("shaketable", "proto3")
    (msg,) = fd.message_type
    assert f"{fd.package}.{msg.name}" == SAMPLE_BLOCK_SCHEMA_NAME
    F = descriptor_pb2.FieldDescriptorProto
    got = {(f.name, f.number, f.type, f.label) for f in msg.field}
    assert got == {
        ("t0_ns", 1, F.TYPE_INT64, F.LABEL_OPTIONAL),
        ("period_ns", 2, F.TYPE_INT64, F.LABEL_OPTIONAL),
        ("seq", 3, F.TYPE_UINT64, F.LABEL_OPTIONAL),
        ("values", 4, F.TYPE_DOUBLE, F.LABEL_REPEATED),
    }


def test_json_block_encoding() -> None:
    v = np.array([0.1, -2.5e-17, np.nan])
    d = json.loads(encode_sample_block_json(-3, 500, 9, v))
    assert (d["t0_ns"], d["period_ns"], d["seq"]) == (-3, 500, 9)
    np.testing.assert_array_equal(np.array(d["values"]), v)  # full precision, NaN kept


def test_block_stream_cuts_and_skips() -> None:
    s = BlockStream(
        "/x", 1000, 10, np.arange(25.0), block_size=10, first_seq=4, skip_seqs=frozenset({5})
    )
    blocks = list(s.blocks())
    assert [(t, q, v.tolist()) for t, q, v in blocks] == [
        (1000, 4, list(np.arange(10.0))),
        (1200, 6, [20.0, 21.0, 22.0, 23.0, 24.0]),
    ]


def test_required_channels() -> None:
    assert required_daq_channels(2) == (
        "base_disp",
        "base_acc",
        "floor1_acc",
        "floor2_acc",
    )


def _write_small(path: Path, encoding: str = "protobuf") -> tuple[np.ndarray, int]:
    v = np.random.default_rng(3).normal(size=1050)
    with RawTrialWriter(path, chunk_size=4096, encoding=encoding) as w:
        w.add_metadata("trial", {"format_version": "1"})
        w.add_channel("/daq/a", {"unit": "g", "sample_rate_hz": "1000.0"})
        w.add_channel("/daq/b", {"unit": "cm", "sample_rate_hz": "1000.0"}, encoding="json")
        w.write_event(5_000, "start", "go")
        nxt = w.write_blocks("/daq/a", 1_000, 1_000_000, v, block_size=100, skip_seqs={3})
        w.write_blocks("/daq/b", 1_000, 1_000_000, v[:200], block_size=100)
        w.end_trial("aborted", "operator stop")
    return v, nxt


def test_writer_file_reads_back_with_mcap_and_protobuf_decoder(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    v, nxt = _write_small(path)
    assert nxt == 11  # 1050 samples in blocks of 100 -> seqs 0..10
    got: dict[str, list[tuple[int, int, int, list[float]]]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        for schema, channel, message in reader.iter_messages():
            assert schema is not None
            assert message.log_time == message.publish_time
            if channel.topic == "/daq/a":
                assert (schema.name, schema.encoding, channel.message_encoding) == (
                    SAMPLE_BLOCK_SCHEMA_NAME,
                    "protobuf",
                    "protobuf",
                )
            elif channel.topic == "/daq/b":
                assert (schema.name, schema.encoding, channel.message_encoding) == (
                    SAMPLE_BLOCK_SCHEMA_NAME,
                    "jsonschema",
                    "json",
                )
            else:
                assert (channel.topic, schema.name) == ("/events", EVENT_SCHEMA_NAME)
                assert json.loads(message.data) == {"event": "start", "text": "go"}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _s, channel, message, msg in reader.iter_decoded_messages(topics=["/daq/a"]):
            assert message.log_time == msg.t0_ns
            got.setdefault(channel.topic, []).append(
                (msg.t0_ns, msg.period_ns, msg.seq, list(msg.values))
            )
    seqs = [s for _, _, s, _ in got["/daq/a"]]
    assert seqs == [0, 1, 2, 4, 5, 6, 7, 8, 9, 10]  # seq 3 dropped
    for t0, per, seq, vals in got["/daq/a"]:
        assert per == 1_000_000 and t0 == 1_000 + seq * 100 * per
        np.testing.assert_array_equal(vals, v[seq * 100 : seq * 100 + 100])
    with open(path, "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    assert meta["trial_end"] == {"status": "aborted", "reason": "operator stop"}
    # trial_end follows every chunk: it vouches for data written before it
    with open(path, "rb") as fh:
        s = make_reader(fh).get_summary()
        assert s is not None
        end_off = next(i.offset for i in s.metadata_indexes if i.name == "trial_end")
        assert all(c.chunk_start_offset < end_off for c in s.chunk_indexes)
        assert len(s.chunk_indexes) > 1


def test_interleaved_writing_is_in_time_order(tmp_path: Path) -> None:
    truth = write_raw_trial(tmp_path / "01-x.mcap", encoding="mixed", chunk_size=32 * 1024)
    with open(truth.path, "rb") as fh:
        times = [m.log_time for _, _, m in make_reader(fh).iter_messages(log_time_order=False)]
    assert times == sorted(times)
    assert len(times) > 300


RERUN = Path(sys.executable).parent / "rerun"


@pytest.mark.parametrize("encoding", ["protobuf", "mixed"])
def test_rerun_mcap_check_accepts_the_file(tmp_path: Path, encoding: str) -> None:
    assert RERUN.exists() or shutil.which("rerun"), "the rerun CLI (from rerun-sdk) is missing"
    truth = write_raw_trial(tmp_path / "01-x.mcap", encoding=encoding, chunk_size=64 * 1024)
    exe = str(RERUN) if RERUN.exists() else "rerun"
    r = subprocess.run(
        [exe, "mcap", "check", str(truth.path)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    rows = [
        ln.split()
        for ln in r.stdout.splitlines()
        if ln.split()[:1] in (["ok"], ["warn"], ["error"])
    ]
    topics = {row[3] for row in rows}
    assert topics == set(truth.topics) | {"/events"}
    assert all(row[0] == "ok" and row[4] == "—" for row in rows), r.stdout


def test_rerun_mcap_check_rejects_a_cut_file(tmp_path: Path) -> None:
    """The independent checker does see the damage the ingest must tolerate."""
    assert RERUN.exists(), f"the rerun CLI (from rerun-sdk) is missing: {RERUN}"
    truth = write_raw_trial(tmp_path / "01-x.mcap", chunk_size=64 * 1024)
    data = truth.path.read_bytes()
    truth.path.write_bytes(data[: len(data) // 2])
    r = subprocess.run(
        [str(RERUN), "mcap", "check", str(truth.path)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert r.returncode != 0
    assert "summary is missing" in r.stdout + r.stderr


def test_writer_errors(tmp_path: Path) -> None:
    path = tmp_path / "e.mcap"
    with RawTrialWriter(path) as w:
        with pytest.raises(ValueError, match="encoding must be one of"):
            w.add_channel("/daq/a", {}, encoding="cbor")
        with pytest.raises(ValueError, match="'/daq/zz' is not registered"):
            w.write_blocks("/daq/zz", 0, 1, np.zeros(3))
        with pytest.raises(TypeError, match=r"metadata 'rig'.*must be a str"):
            w.add_metadata("rig", {"n_stories": 3})  # type: ignore[dict-item]
        w.add_channel("/daq/a", {"unit": "g"})
        with pytest.raises(ValueError, match="already registered"):
            w.add_channel("/daq/a", {"unit": "g"})
        with pytest.raises(ValueError, match="registered with encoding 'protobuf', not 'json'"):
            w.write_blocks("/daq/a", 0, 1, np.zeros(3), encoding="json")
        with pytest.raises(ValueError, match="event must be one of"):
            w.write_event(0, "begin")
        with pytest.raises(ValueError, match="status must be one of"):
            w.end_trial("done")
        with pytest.raises(ValueError, match="period_ns must be > 0"):
            w.write_blocks("/daq/a", 0, 0, np.zeros(3))
    with pytest.raises(FileExistsError):
        RawTrialWriter(path)
    with pytest.raises(ValueError, match="writer is closed"):
        w.write_event(0, "start")
