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
