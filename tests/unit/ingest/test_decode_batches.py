"""The protobuf decoder's batched pass: several topics decoded at once give what each
decoded alone gives, bit for bit, whatever the blocks' layout (ragged value counts,
varints of changing length, empty blocks, omitted fields)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.ingest.decode import Blocks, decode_pb_blocks, decode_pb_topics


def _varint(v: int) -> bytes:
    out = bytearray()
    while True:
        b, v = v & 0x7F, v >> 7
        out.append(b | (0x80 if v else 0))
        if not v:
            return bytes(out)


def _block(t0: int, period: int, seq: int, values: np.ndarray, with_values: bool) -> bytes:
    body = b"\x08" + _varint(t0) + b"\x10" + _varint(period) + b"\x18" + _varint(seq)
    raw = values.astype("<f8").tobytes()
    return body + (b"\x22" + _varint(len(raw)) + raw if with_values else b"")


def _topic(rng: np.random.Generator) -> tuple[list[int], list[bytes], list[np.ndarray]]:
    m = int(rng.integers(1, 30))
    payloads, values = [], []
    for i in range(m):
        n = int(rng.choice([0, 1, 3, 100, 100, 100]))
        v = rng.normal(size=n)
        t0 = int(rng.choice([5, 127, 128, 2**20, 2**40])) + i  # varints of 1 to 6 bytes
        payloads.append(_block(t0, 1_000_000, i * int(rng.choice([1, 200])), v, n > 0))
        values.append(v)
    return list(range(m)), payloads, values


def _same(a: Blocks, b: Blocks) -> None:
    for name in ("t0_ns", "period_ns", "seq", "count", "values"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(x, y)
    assert a.bad == b.bad == ()


@pytest.mark.parametrize("seed", range(20))
def test_topics_decoded_together_are_those_decoded_alone(seed: int) -> None:
    rng = np.random.default_rng(seed)
    topics = [_topic(rng) for _ in range(int(rng.integers(1, 6)))]
    together = decode_pb_topics([(lt, pl) for lt, pl, _ in topics])
    assert together is not None
    for (lt, pl, values), blk in zip(topics, together, strict=True):
        _same(decode_pb_blocks(lt, pl), blk)
        np.testing.assert_array_equal(blk.values, np.concatenate(values))  # the doubles sent
        assert blk.count.tolist() == [v.size for v in values]


def test_a_topic_the_batched_pass_cannot_read_makes_it_decline() -> None:
    rng = np.random.default_rng(0)
    good = _topic(rng)
    cut = (good[0], [good[1][0][:-3], *good[1][1:]])  # a block cut short
    assert decode_pb_topics([good[:2], cut]) is None
    alone = decode_pb_blocks(*cut)
    assert len(alone.bad) == 1 and alone.bad[0][1].startswith("protobuf:")
