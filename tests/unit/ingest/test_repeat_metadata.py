"""The ``trial`` record's optional ``repeat_of`` / ``repeat_index`` (docs/raw-format.md)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.ingest.errors import IngestError
from pipeline.ingest.metadata import parse_trial

TRIAL = {
    "format_version": "1",
    "trial_id": "2026-12-12/12",
    "sequence": "12",
    "name": "el-centro-lqr-r2",
    "started_at": "2026-12-12T12:15:00Z",
    "kind": "earthquake",
    "excitation": "El Centro 1940 N-S",
    "excitation_scale": "0.25",
    "control_law": "lqr",
}
PATH = Path("12-el-centro-lqr-r2.mcap")


def test_a_repeat_s_group_and_index_are_read() -> None:
    meta = parse_trial(PATH, {**TRIAL, "repeat_of": "el-centro-lqr", "repeat_index": "2"})
    assert (meta.repeat_of, meta.repeat_index) == ("el-centro-lqr", 2)
    assert "repeat_of" not in meta.extra and "repeat_index" not in meta.extra
    plain = parse_trial(PATH, TRIAL)
    assert (plain.repeat_of, plain.repeat_index) == ("", None)


@pytest.mark.parametrize(
    ("keys", "match"),
    [
        ({"repeat_of": "el-centro-lqr"}, "a repeat needs both keys, no 'repeat_index'"),
        ({"repeat_index": "2"}, "a repeat needs both keys, no 'repeat_of'"),
        ({"repeat_of": " ", "repeat_index": "2"}, "key 'repeat_of' is empty"),
        ({"repeat_of": "x", "repeat_index": "0"}, r"key 'repeat_index': 0 < 1"),
        ({"repeat_of": "x", "repeat_index": "1.5"}, "'1.5' is not an integer"),
    ],
)
def test_a_bad_repeat_is_an_ingest_error(keys: dict[str, str], match: str) -> None:
    with pytest.raises(IngestError, match=match):
        parse_trial(PATH, {**TRIAL, **keys})
