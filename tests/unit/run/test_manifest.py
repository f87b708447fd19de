"""The manifest: stale outputs removed, never a file outside the output folder."""

from __future__ import annotations

from pathlib import Path

from pipeline.run.manifest import remove_stale


def test_remove_stale_deletes_only_old_outputs_inside(tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / "trials" / "old").mkdir(parents=True)
    (out / "trials" / "old" / "kinematics.parquet").write_text("x")
    (out / "keep.csv").write_text("y")
    (tmp_path / "victim").write_text("z")
    previous = {"trials/old/kinematics.parquet": {}, "keep.csv": {}, "../victim": {}}
    remove_stale(out, previous, {"keep.csv"})
    assert not (out / "trials" / "old").exists()
    assert (out / "keep.csv").exists()
    assert (tmp_path / "victim").exists()


def test_dependency_versions_are_those_importlib_metadata_finds() -> None:
    from importlib import metadata

    from pipeline.run.cache import _DEPENDENCIES, _dependency_versions

    expected = []
    for name in _DEPENDENCIES:
        try:
            expected.append(f"{name}=={metadata.version(name)}")
        except metadata.PackageNotFoundError:
            expected.append(f"{name}==absent")
    assert _dependency_versions() == expected


def test_code_version_hashes_every_source_and_template_in_path_order() -> None:
    import hashlib

    import pipeline
    from pipeline.run.cache import _dependency_versions, code_version
    from pipeline.version import __version__

    root = Path(pipeline.__file__).parent
    h = hashlib.sha256(__version__.encode())
    h.update("\n".join(_dependency_versions()).encode())
    for p in sorted(root.rglob("*")):  # the definition, written the slow way
        if p.suffix in (".py", ".jinja", ".css") and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    assert code_version() == h.hexdigest()[:16]


def test_a_file_is_hashed_again_once_its_content_can_have_changed(tmp_path: Path) -> None:
    import hashlib
    import os

    from pipeline.run import folders

    p = tmp_path / "a.mcap"
    p.write_bytes(b"first")
    assert folders.file_sha256(p) == hashlib.sha256(b"first").hexdigest()
    st = p.stat()
    # same size, the modification time set back: the status-change time still moves
    p.write_bytes(b"other")
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert folders.file_sha256(p) == hashlib.sha256(b"other").hexdigest()


def test_recorded_hashes_are_used_only_for_files_as_they_were(tmp_path: Path) -> None:
    import hashlib

    from pipeline.run import folders

    day = tmp_path / "day"
    day.mkdir()
    (day / "01-a.mcap").write_bytes(b"one")
    (day / "02-b.mcap").write_bytes(b"two")
    files = folders.day_files(day)
    folders.input_hashes(day, files)
    records = folders.input_hash_records(day, files)
    assert sorted(records) == ["01-a.mcap", "02-b.mcap"]  # no folder named
    assert records["01-a.mcap"][5] == hashlib.sha256(b"one").hexdigest()
    folders._SHA256_BY_PATH.clear()  # a new process: only the manifest's records known
    # a record that still matches the file's identity is trusted (not read again) ...
    records["01-a.mcap"][5] = "recorded"
    # ... one that does not is not: the file is read
    records["02-b.mcap"][2] += 1  # another size than the file's
    outside = {"../elsewhere.mcap": [*records["01-a.mcap"][:5], "x"]}  # leaves the day
    folders.remember_input_hashes(day, {**records, **outside, "bad": ["x"], 3: [1]})
    assert str((tmp_path / "elsewhere.mcap").absolute()) not in folders._SHA256_BY_PATH
    hashes, truth = folders.input_hashes(day, files)
    assert hashes == {"01-a.mcap": "recorded", "02-b.mcap": hashlib.sha256(b"two").hexdigest()}
    assert truth == {}
    folders._SHA256_BY_PATH.clear()
