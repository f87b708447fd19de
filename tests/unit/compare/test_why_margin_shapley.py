"""scripts/why_margin.py's Shapley attribution on a small case (4 s of El Centro x 1/4,
the ideal loop, two stages), against what the physics says of it."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def _script():
    spec = importlib.util.spec_from_file_location("why_margin", ROOT / "scripts" / "why_margin.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["why_margin"] = module  # its dataclasses, and the pool's workers, find it
    spec.loader.exec_module(module)
    return module


def test_small_case_on_the_ideal_loop(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """Stages ``gain margin 1.75`` and ``y3 1/16`` on the ideal loop: that loop never
    reaches -180 degrees, so the margin stage leaves Eq. 17's alpha and changes
    nothing (Shapley value 0, a null player), and the coefficient's value is its change
    alone; they sum to the change from the paper's idealisation (the printed 3/16) to
    1/16, which lowers the modified law's margin over LQR (the 3/16 is a stronger law at
    the same u_max). A second run takes every evaluation from the cache."""
    wm = _script()
    cache, out = tmp_path / "cache.json", tmp_path / "shapley.json"
    argv = ["--records", "el_centro", "--stages", "gain margin 1.75,y3 1/16", "--duration",
            "4", "--jobs", "1", "--cache", str(cache), "--json", str(out)]  # fmt: skip
    assert wm.main(argv) == 0
    doc = json.loads(out.read_text())
    assert doc["stages"] == ["gain margin 1.75", "y3 1/16"]
    (row,) = doc["rows"]
    phi, alone = row["shapley"], row["alone"]
    base, lab = row["paper_idealisation"], row["lab_design"]
    for i in range(2):
        assert phi["gain margin 1.75"][i] == pytest.approx(0.0, abs=1e-9)
        assert phi["y3 1/16"][i] == pytest.approx(alone["y3 1/16"][i], abs=1e-9)
        assert phi["gain margin 1.75"][i] + phi["y3 1/16"][i] == pytest.approx(
            lab[i] - base[i], abs=1e-9
        )
    assert phi["y3 1/16"][0] < -0.5 and phi["y3 1/16"][1] < 0  # the 3/16 adds points
    entries = json.loads(cache.read_text())
    assert len(entries) == 1 + 4  # LQR once (no loop stage), the modified law per subset
    assert all(e.get("gain_margin", float("inf")) == float("inf") for e in entries.values())
    printed = capsys.readouterr().out
    assert "| el_centro | acceleration_energy |" in printed
    cache.write_text(cache.read_text())  # unchanged: a second run computes nothing
    mtime = cache.stat().st_mtime_ns
    assert wm.main(argv) == 0 and cache.stat().st_mtime_ns == mtime
    assert json.loads(out.read_text()) == doc
