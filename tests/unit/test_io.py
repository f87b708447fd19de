"""Tests of pipeline.io: hashing, atomic writes, JSON conversion, safe paths."""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pandas.testing import assert_frame_equal

from pipeline.io import (
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_parquet_columns,
    atomic_write_text,
    csv_text,
    safe_join,
    sha256_file,
    to_jsonable,
)


def _all_files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


def _strict_loads(text: str) -> object:
    def no_constants(name: str) -> None:
        raise AssertionError(f"JSON holds the non-standard constant {name}")

    return json.loads(text, parse_constant=no_constants)


# --------------------------------------------------------------------------- hashing


def test_sha256_file_matches_bytes_across_chunks(tmp_path: Path) -> None:
    data = np.random.default_rng(0).integers(0, 256, size=3 * (1 << 20) + 17, dtype=np.uint8)
    path = tmp_path / "blob.bin"
    path.write_bytes(data.tobytes())
    assert sha256_file(path) == hashlib.sha256(data.tobytes()).hexdigest()
    assert sha256_file(str(path)) == hashlib.sha256(data.tobytes()).hexdigest()
    with pytest.raises(FileNotFoundError):
        sha256_file(tmp_path / "missing.bin")


# --------------------------------------------------------------------- atomic writes


def test_atomic_write_bytes_and_text(tmp_path: Path) -> None:
    target = tmp_path / "new" / "deeper" / "out.bin"
    atomic_write_bytes(target, b"\x00\x01hello")
    assert target.read_bytes() == b"\x00\x01hello"
    atomic_write_bytes(target, bytearray(b"second"))  # replace
    assert target.read_bytes() == b"second"
    text_path = tmp_path / "new" / "t.txt"
    atomic_write_text(text_path, "héllo\r\nworld\n")
    assert text_path.read_bytes() == "héllo\r\nworld\n".encode()
    atomic_write_text(text_path, "x", encoding="utf-16")
    assert text_path.read_text(encoding="utf-16") == "x"
    assert _all_files(tmp_path) == ["new/deeper/out.bin", "new/t.txt"]


def test_atomic_write_mode(tmp_path: Path) -> None:
    target = tmp_path / "m.txt"
    atomic_write_text(target, "a")
    umask = os.umask(0o022)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask
    target.chmod(0o600)
    atomic_write_text(target, "b")  # an existing file keeps its mode
    assert target.stat().st_mode & 0o777 == 0o600


def test_atomic_write_failure_leaves_old_file_and_no_temp(tmp_path: Path) -> None:
    target = tmp_path / "table.parquet"
    good = {"a": np.array([1.0, 2.0]), "n": np.array([1, 2])}
    atomic_write_parquet_columns(target, good, chunk_rows=1)
    before = target.read_bytes()
    bad = {"a": np.array([object(), object()])}  # pyarrow cannot convert
    with pytest.raises(Exception, match="object"):
        atomic_write_parquet_columns(target, bad, chunk_rows=1)
    assert target.read_bytes() == before
    assert _all_files(tmp_path) == ["table.parquet"]
    with pytest.raises(TypeError, match="str"):
        atomic_write_bytes(target, "not bytes")  # type: ignore[arg-type]
    assert target.read_bytes() == before
    assert _all_files(tmp_path) == ["table.parquet"]


def test_atomic_write_parquet_columns_roundtrip(tmp_path: Path) -> None:
    """Integer and float columns (NaN written as null) read back as their frame, in
    row groups of ``chunk_rows``; bad columns are refused, naming the file."""
    import pyarrow.parquet as pq

    columns = {"floor": np.array([1, 2, 3]), "peak_disp_cm": np.array([0.45, 1.10, np.nan])}
    path = tmp_path / "out" / "peaks.parquet"
    atomic_write_parquet_columns(path, columns, chunk_rows=2)
    assert_frame_equal(pd.read_parquet(path), pd.DataFrame(columns))
    assert pq.ParquetFile(path).metadata.num_row_groups == 2
    assert pq.read_table(path).column("peak_disp_cm").null_count == 1
    assert _all_files(tmp_path) == ["out/peaks.parquet"]
    single = {"peak_disp_cm": np.array([0.45, 1.10], dtype=np.float32)}
    atomic_write_parquet_columns(path, single, chunk_rows=5, dtype=np.dtype(float))
    back = pd.read_parquet(path)["peak_disp_cm"].to_numpy()
    assert (
        back.dtype == np.float64
        and back.tobytes() == single["peak_disp_cm"].astype(float).tobytes()
    )
    for bad, chunk_rows, what in (({"a": np.zeros(2), "b": np.zeros(3)}, 1, "one length"),
                                  ({"a": np.zeros(2)}, 0, "chunk_rows >= 1"),
                                  ({"a": np.zeros(0)}, 1, "no rows")):  # fmt: skip
        with pytest.raises(ValueError, match=f"peaks.parquet: .*{what}"):
            atomic_write_parquet_columns(path, bad, chunk_rows=chunk_rows)


def test_atomic_write_rejects_non_file_target(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not a file name"):
        atomic_write_bytes(tmp_path / "..", b"x")


# ---------------------------------------------------------------------------- JSON


@dataclass(frozen=True)
class _Point:
    x: float
    label: str


def test_json_nan_numpy_and_sorted(tmp_path: Path) -> None:
    obj = {
        "z": float("nan"),
        "a": np.float32(1.5),
        "i": np.int64(7),
        "flag": np.bool_(True),
        "arr": np.array([1.0, np.nan, np.inf]),
        "ints": np.arange(3, dtype=np.int16),
        "nested": {"t": (1, -np.inf, "s"), "p": Path("reports/day1")},
        "pt": _Point(np.float64(2.0), "p"),
        1: "int key",
    }
    path = tmp_path / "summary.json"
    atomic_write_json(path, obj)
    text = path.read_text()
    loaded = _strict_loads(text)
    assert loaded == {
        "z": None,
        "a": 1.5,
        "i": 7,
        "flag": True,
        "arr": [1.0, None, None],
        "ints": [0, 1, 2],
        "nested": {"t": [1, None, "s"], "p": "reports/day1"},
        "pt": {"x": 2.0, "label": "p"},
        "1": "int key",
    }
    assert text == json.dumps(loaded, sort_keys=True, indent=2) + "\n"
    assert list(json.loads(text)) == sorted(loaded)  # keys written sorted
    assert _all_files(tmp_path) == ["summary.json"]


def test_to_jsonable_rejects_unknown_types() -> None:
    with pytest.raises(TypeError, match=r"\$\.a\[1\]: cannot write an object of type set"):
        to_jsonable({"a": [1, {2}]})
    with pytest.raises(TypeError, match="complex"):
        to_jsonable(np.array([1j]))
    with pytest.raises(TypeError, match="two keys map to the JSON key '1'"):
        to_jsonable({1: "a", "1": "b"})
    assert to_jsonable({float("nan"): 1, None: 2, True: 3}) == {"nan": 1, "null": 2, "true": 3}


def test_atomic_write_json_unsupported_writes_nothing(tmp_path: Path) -> None:
    path = tmp_path / "x.json"
    with pytest.raises(TypeError, match="object"):
        atomic_write_json(path, {"a": object()})
    assert not path.exists()
    assert _all_files(tmp_path) == []


# ---------------------------------------------------------------------------- paths


def test_safe_join_inside(tmp_path: Path) -> None:
    root = tmp_path / "reports"
    assert safe_join(root, "day1", "trials", "t01.rrd") == (
        root.resolve() / "day1" / "trials" / "t01.rrd"
    )
    assert safe_join(root, "a/../b") == root.resolve() / "b"
    assert safe_join(root) == root.resolve()


@pytest.mark.parametrize(
    ("parts", "match"),
    [
        (("../../x",), "escapes"),
        (("a", "..", "..", "x"), "escapes"),
        (("..",), "escapes"),
        (("/etc/passwd",), "absolute"),
        (("ok", "/abs"), "absolute"),
        (("a\x00b",), "NUL"),
    ],
)
def test_safe_join_rejects(tmp_path: Path, parts: tuple[str, ...], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        safe_join(tmp_path, *parts)


def test_safe_join_rejects_symlink_out(tmp_path: Path) -> None:
    root = tmp_path / "root"
    outside = tmp_path / "outside"
    root.mkdir()
    outside.mkdir()
    (root / "link").symlink_to(outside, target_is_directory=True)
    with pytest.raises(ValueError, match="escapes"):
        safe_join(root, "link", "file.txt")


def test_csv_text_neutralises_formulas_in_text_cells_only() -> None:
    """CSV injection: text cells starting with = + - @ (or a tab / CR) are quoted with a
    leading apostrophe; numbers, including negative ones, and safe text are untouched."""
    df = pd.DataFrame(
        {
            "name": ["el-centro-lqr", '=HYPERLINK("http://x","y")', "+1", "-cmd", "@SUM(A1)",
                     "\tx", None],
            "label": pd.array(["a", "b", "c", "d", "e", "f", "=g"], dtype="string"),
            "value_cm": [-1.5, 2.0, -0.0, 3.25, -4.0, 5.0, float("nan")],
            "floor": [1, 2, 3, 1, 2, 3, 1],
        }
    )  # fmt: skip
    text = csv_text(df)
    back = pd.read_csv(io.StringIO(text), keep_default_na=False, dtype=str)
    assert back["name"].tolist() == [
        "el-centro-lqr", '\'=HYPERLINK("http://x","y")', "'+1", "'-cmd", "'@SUM(A1)", "'\tx", "",
    ]  # fmt: skip
    assert back["label"].tolist() == ["a", "b", "c", "d", "e", "f", "'=g"]
    assert back["value_cm"].tolist() == ["-1.5", "2.0", "-0.0", "3.25", "-4.0", "5.0", ""]
    assert back["floor"].tolist() == ["1", "2", "3", "1", "2", "3", "1"]
    assert text.endswith("\n") and "\r\n" not in text
    assert df["name"].iloc[1].startswith("=")  # the caller's frame is not changed


def test_parquet_files_are_written_without_dictionary_pages(tmp_path: Path) -> None:
    """PARQUET_WRITE_OPTIONS: float signals are written without a dictionary page,
    byte-stream-split (parquet_write_options), and read back exactly, bit for bit,
    from a frame and from row groups alike; other columns are encoded as before."""
    import pyarrow.parquet as pq

    rng = np.random.default_rng(7)
    x = rng.normal(size=3000)
    x[[3, 99]] = [np.nan, -0.0]
    df = pd.DataFrame({"t_s": np.arange(3000) / 1000.0, "x_m": x})
    cols = {c: df[c].to_numpy() for c in df.columns}
    for name, chunk_rows in (("one.parquet", 3000), ("groups.parquet", 1000)):
        atomic_write_parquet_columns(tmp_path / name, cols, chunk_rows=chunk_rows)
        meta = pq.ParquetFile(tmp_path / name).metadata
        assert meta.num_row_groups == 3000 // chunk_rows
        for g in range(meta.num_row_groups):
            for c in range(meta.num_columns):
                column = meta.row_group(g).column(c)
                assert not column.has_dictionary_page
                assert "BYTE_STREAM_SPLIT" in column.encodings
        back = pd.read_parquet(tmp_path / name)
        assert_frame_equal(back, df)
        assert back["x_m"].to_numpy().tobytes() == x.tobytes()  # the same bits (NaN, -0.0)
    mixed = {**cols, "n": np.arange(3000), "ok": np.ones(3000, dtype=bool)}
    atomic_write_parquet_columns(tmp_path / "mixed.parquet", mixed, chunk_rows=3000)
    assert_frame_equal(pd.read_parquet(tmp_path / "mixed.parquet"), pd.DataFrame(mixed))
    meta = pq.ParquetFile(tmp_path / "mixed.parquet").metadata.row_group(0)
    split = {meta.column(c).path_in_schema: "BYTE_STREAM_SPLIT" in meta.column(c).encodings
             for c in range(meta.num_columns)}  # fmt: skip
    assert split == {"t_s": True, "x_m": True, "n": False, "ok": False}


def test_folder_syncs_deferred_syncs_each_folder_once_at_the_end(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import pipeline.io as io_module

    synced: list[Path] = []
    monkeypatch.setattr(io_module, "_fsync_dir", synced.append)
    a, b = tmp_path / "a", tmp_path / "b"
    atomic_write_text(a / "1.txt", "x")
    assert synced == [a]  # outside a block: after each rename
    synced.clear()
    with io_module.folder_syncs_deferred():
        atomic_write_text(a / "2.txt", "x")
        atomic_write_text(b / "3.txt", "x")
        with io_module.folder_syncs_deferred():  # nested: the outer block syncs
            atomic_write_text(a / "4.txt", "x")
        assert synced == []
    assert synced == [a, b]
    synced.clear()
    with pytest.raises(RuntimeError), io_module.folder_syncs_deferred():
        atomic_write_text(b / "5.txt", "x")
        raise RuntimeError("stop")
    assert synced == [b]  # synced when the block raises too
    atomic_write_text(a / "6.txt", "x")
    assert synced == [b, a]
    assert (a / "4.txt").read_text() == "x" and (b / "5.txt").read_text() == "x"


def test_deferred_block_finishes_writes_in_order_and_raises_the_first_failed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Within a block the fsync and rename run on a background thread, in the order
    written (the same target twice: the second text stays); a write whose fsync fails
    there is raised at the block's end, its target untouched and no temporary left."""
    import pipeline.io as io_module

    target, other = tmp_path / "page.html", tmp_path / "other.html"
    atomic_write_text(target, "old")
    with io_module.folder_syncs_deferred():
        for k in range(20):
            atomic_write_text(target, f"text {k}")
    assert target.read_text() == "text 19"

    real_fsync = os.fsync

    def fsync(fd: int) -> None:  # the disk fills under other.html's temporary file
        if Path(os.readlink(f"/proc/self/fd/{fd}")).name.startswith(".other.html."):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_fsync(fd)

    monkeypatch.setattr(io_module.os, "fsync", fsync)
    with pytest.raises(OSError, match="No space left"), io_module.folder_syncs_deferred():
        atomic_write_text(other, "lost")
        atomic_write_text(target, "kept")  # a later write is still finished
    assert not other.exists() and target.read_text() == "kept"
    assert [p.name for p in tmp_path.iterdir()] == ["page.html"]
