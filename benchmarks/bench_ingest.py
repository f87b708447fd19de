"""Ingest throughput: :func:`pipeline.ingest.read_trial` against mcap's generic decoders.

Usage::

    .venv/bin/python benchmarks/bench_ingest.py [raw/2026-12-12] [--repeats 3]

Reads every ``*.mcap`` of the day folder. If the folder does not exist, a synthetic day
of similar size is written to a temporary folder first (9 trials, 15 DAQ channels at
1 kHz plus controller and table topics, 35-60 s each, protobuf blocks of 100 samples;
``--encoding json`` for JSON blocks).

Throughput is MB/s of sample payload (8 bytes per sample, every sample-block message
of every file), median of ``--repeats`` runs of the whole day; also given per MB of the
raw files as stored (zstd-compressed chunks: about a third of the payload). The
baseline decodes
every message with ``mcap.reader.make_reader(...).iter_decoded_messages()`` and
``mcap_protobuf.decoder.DecoderFactory`` (plus ``json.loads`` for JSON channels) into
Python lists per topic, which is what a straightforward reader would do. Also timed,
as the floor any reader of these files pays: mcap's reader alone
(``iter_messages()``: the records walked and the chunks decompressed, nothing decoded)
and the chunks' zstd decompression alone. Every time is given as wall and CPU
(``process_time``) seconds: on a shared machine the CPU figure is the one to compare.
Target (issue 24): the project's ingest >= 300 MB/s of payload on protobuf blocks.
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import struct
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mcap.decoder import DecoderFactory as McapDecoderFactory  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.records import Schema  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory  # noqa: E402

from pipeline.ingest import read_trial  # noqa: E402


class _JsonDecoderFactory(McapDecoderFactory):
    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


def baseline_read(path: Path) -> int:
    """Decode every message with mcap's generic decoders into lists; returns #samples."""
    values: dict[str, list[float]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(
            fh, decoder_factories=[ProtobufDecoderFactory(), _JsonDecoderFactory()]
        )
        for _schema, channel, _message, msg in reader.iter_decoded_messages():
            if channel.topic == "/events":
                continue
            v = msg["values"] if isinstance(msg, dict) else msg.values
            values.setdefault(channel.topic, []).extend(v)
    return sum(len(v) for v in values.values())


def mcap_read_alone(path: Path) -> int:
    """mcap's reader without decoding: every message's bytes; returns #bytes."""
    n = 0
    with open(path, "rb") as fh:
        for _schema, _channel, message in make_reader(fh).iter_messages():
            n += len(message.data)
    return n


def _chunks(path: Path) -> list[tuple[bytes, int]]:
    """The file's zstd chunk payloads with their uncompressed sizes (top-level records)."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk

    data = path.read_bytes()
    out, off = [], 8
    while off + 9 <= len(data):
        op, ln = struct.unpack_from("<BQ", data, off)
        if op == 0x06:  # CHUNK
            chunk = Chunk.read(ReadDataStream(io.BytesIO(data[off + 9 : off + 9 + ln])))
            if chunk.compression == "zstd":
                out.append((chunk.data, chunk.uncompressed_size))
        if op == 0x02:  # FOOTER
            break
        off += 9 + ln
    return out


def project_read(path: Path) -> int:
    trial = read_trial(path)
    return sum(int(ch.t_s.size) for ch in trial.channels.values())


def synthetic_day(folder: Path, encoding: str) -> None:
    from tests.builders.raw_files import write_raw_trial as write_synthetic_trial

    durations = [35.0, 60.0, 45.0, 50.0, 40.0, 55.0, 38.0, 58.0, 47.0]
    laws = [
        "none",
        "none",
        "lqr",
        "bang_bang",
        "modified_bang_bang",
        "modified_bang_bang",
        "modified_bang_bang",
        "lqr",
        "none",
    ]
    for k, (dur, law) in enumerate(zip(durations, laws, strict=True), start=1):
        write_synthetic_trial(
            folder / f"{k:02d}-synthetic-{law}.mcap",
            duration_s=dur,
            control_law=law,
            trial_id=f"synthetic/{k:02d}",
            sequence=k,
            encoding=encoding,
            seed=k,
        )


def timed(fn: Callable[[Path], int], files: list[Path], repeats: int) -> tuple[float, float, int]:
    """Median wall and CPU seconds of ``fn`` over every file, and its last count."""
    wall, cpu = [], []
    n = 0
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        n = sum(fn(p) for p in files)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu), n


def _zstd_alone(files: list[Path], repeats: int) -> tuple[float, float]:
    import zstandard

    chunks = [c for p in files for c in _chunks(p)]

    def run(_: Path) -> int:
        dctx = zstandard.ZstdDecompressor()
        return sum(len(dctx.decompress(d, max_output_size=n)) for d, n in chunks)

    wall, cpu, _ = timed(run, files[:1], repeats)
    return wall, cpu


def _line(what: str, wall: float, cpu: float, payload_mb: float) -> str:
    return (
        f"{what:58s} wall {wall:.3f} s {payload_mb / wall:7.1f} MB/s   "
        f"CPU {cpu:.3f} s {payload_mb / cpu:7.1f} MB/s"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("day", nargs="?", default="raw/2026-12-12")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--encoding", choices=["protobuf", "json"], default="protobuf")
    args = ap.parse_args(argv)

    day = Path(args.day)
    tmp: tempfile.TemporaryDirectory[str] | None = None
    if not day.is_dir():
        tmp = tempfile.TemporaryDirectory(prefix="bench-ingest-")
        day = Path(tmp.name)
        t = time.perf_counter()
        synthetic_day(day, args.encoding)
        print(
            f"{args.day} not found: wrote a synthetic day ({args.encoding}) to {day} "
            f"in {time.perf_counter() - t:.1f} s"
        )
    try:
        files = sorted(day.glob("*.mcap"))
        if not files:
            print(f"no .mcap files in {day}", file=sys.stderr)
            return 2
        size_mb = sum(p.stat().st_size for p in files) / 1e6
        project_read(files[0])  # warm imports
        t_base, c_base, n_base = timed(baseline_read, files, args.repeats)
        t_mcap, c_mcap, _ = timed(mcap_read_alone, files, args.repeats)
        t_zstd, c_zstd = _zstd_alone(files, args.repeats)
        t_proj, c_proj, n_proj = timed(project_read, files, args.repeats)
        payload_mb = n_base * 8 / 1e6
        print(
            f"{len(files)} files, {size_mb:.1f} MB on disk, {n_base} samples "
            f"= {payload_mb:.1f} MB of sample payload (project ingest placed {n_proj}); "
            f"MB/s of payload, medians of {args.repeats} runs"
        )
        rows = [
            ("baseline (mcap iter_decoded_messages + decoders -> lists)", t_base, c_base),
            ("mcap reader alone (iter_messages, nothing decoded)", t_mcap, c_mcap),
            ("zstd decompression of the chunks alone", t_zstd, c_zstd),
            ("project (pipeline.ingest.read_trial, full Trial)", t_proj, c_proj),
        ]
        for what, wall, cpu in rows:
            print(_line(what, wall, cpu, payload_mb))
        print(
            f"project: {size_mb / t_proj:.1f} MB/s of raw files (wall); ratio "
            f"project/baseline {t_base / t_proj:.1f}x wall, {c_base / c_proj:.1f}x CPU; "
            f"project/mcap reader alone {c_mcap / c_proj:.2f}x CPU"
        )
        target = 300.0
        ok = payload_mb / t_proj >= target
        print(
            f"target >= {target:.0f} MB/s: {'met' if ok else 'NOT met'} (wall; CPU "
            f"{payload_mb / c_proj:.0f} MB/s, zstd alone allows {payload_mb / c_zstd:.0f})"
        )
    finally:
        if tmp is not None:
            tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
