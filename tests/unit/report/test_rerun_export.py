"""Rerun recordings read back with the SDK's reader and checked by ``rerun rrd verify``."""

from __future__ import annotations

import math
import os
import pickle
import subprocess
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader

from pipeline.data import G_M_S2, QualityFlag, TrialResult
from pipeline.report import rerun_export
from pipeline.report.rerun_export import (
    APPLICATION_ID,
    FLOOR_HALF_X_M,
    day_entity,
    decimation_step,
    write_day_rrd,
    write_trial_rrd,
)
from tests.builders.outputs import rerun_cli
from tests.builders.results import FS_HZ, make_day_input, with_flags

EXAG = 50.0
H = 0.76


def read_rrd(path: Path) -> dict[str, dict[str, tuple[np.ndarray | None, list[object]]]]:
    """entity -> component -> (times in s or None for static, values per row)."""
    out: dict[str, dict[str, tuple[np.ndarray | None, list[object]]]] = {}
    chunks = sorted(
        RrdReader(path).stream().to_chunks(), key=lambda c: (c.entity_path, c.is_static)
    )
    for c in chunks:
        rb = c.to_record_batch()
        names = rb.schema.names
        t = None
        if "time" in names:
            t = rb.column("time").cast(pa.int64()).to_numpy().astype(float) / 1e9
        for name in names:
            if name in ("time", "rerun.controls.RowId") or name.startswith("log_"):
                continue
            vals = rb.column(name).to_pylist()
            comp = out.setdefault(c.entity_path, {})
            if name in comp and t is not None and comp[name][0] is not None:
                t0, v0 = comp[name]
                assert t0 is not None
                comp[name] = (np.concatenate([t0, t]), v0 + vals)
            else:
                comp[name] = (t, vals)
    # sort temporal data by time
    for comp in out.values():
        for name, (t, vals) in list(comp.items()):
            if t is not None:
                order = np.argsort(t, kind="stable")
                comp[name] = (t[order], [vals[i] for i in order])
    return out


def assert_same_recording(a: Path, b: Path) -> None:
    """``rerun rrd compare --unordered`` finds the two recordings the same."""
    res = subprocess.run(
        [rerun_cli(), "rrd", "compare", "--unordered", str(a), str(b)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stdout + res.stderr


def scalars(data: dict, entity: str) -> tuple[np.ndarray, np.ndarray]:
    t, vals = data[entity]["Scalars:scalars"]
    assert t is not None
    assert all(len(v) == 1 for v in vals)
    return t, np.array([v[0] for v in vals], dtype=float)


@pytest.fixture(scope="module")
def day_trials() -> dict[str, TrialResult]:
    return {t.outcome.stem: t for t in make_day_input().day.trials}


@pytest.fixture(scope="module")
def mbb3(tmp_path_factory: pytest.TempPathFactory, day_trials: dict[str, TrialResult]):
    tr = day_trials["2026-12-12_05_el_mbb3"]  # simulation on its own 400 Hz time base
    path = tmp_path_factory.mktemp("rrd") / f"{tr.outcome.stem}.rrd"
    assert write_trial_rrd(path, tr, EXAG, 3, story_height_m=H) == path
    return path, tr, read_rrd(path)


def test_trial_entity_paths(mbb3) -> None:
    _, _, data = mbb3
    want = {"/description", "/exp/base_acc_g", "/exp/control_force_kN", "/sim/control_force_kN"}
    want |= {"/structure", "/structure/base", "/structure/columns", "/structure/tendon_force"}
    for i in (1, 2, 3):
        want |= {f"/{s}/floor{i}/{q}" for s in ("exp", "sim") for q in ("rel_disp_cm", "abs_acc_g")}
        want.add(f"/structure/floor{i}")
    assert want <= set(data)
    assert set(data) - want <= {"/__properties"}


def test_trial_signals_read_back(mbb3) -> None:
    _, tr, data = mbb3
    k, s = tr.kinematics, tr.simulation
    assert k is not None and s is not None
    for i in range(3):
        t, v = scalars(data, f"/exp/floor{i + 1}/rel_disp_cm")
        assert t.size == k.t_s.size  # every sample, pre-start included
        assert_allclose(t, k.t_s, atol=1e-9)
        assert_allclose(v, k.rel_disp_m[:, i] * 100, rtol=1e-12)
        t, v = scalars(data, f"/sim/floor{i + 1}/abs_acc_g")
        assert t.size == s.t_s.size == 2 * k.t_s.size
        assert_allclose(t, s.t_s, atol=1e-9)
        assert_allclose(v, s.abs_acc_m_s2[:, i] / G_M_S2, rtol=1e-12)
    t, v = scalars(data, "/exp/control_force_kN")
    assert_allclose(v, k.control_force_N / 1000, rtol=1e-12)
    # a known value: the experiment's top-floor peak after the start is 0.8 cm
    t, v = scalars(data, "/exp/floor3/rel_disp_cm")
    assert_allclose(np.max(np.abs(v[t >= 0])), 0.8, rtol=1e-12)
    # series styles are static
    names = data["/sim/floor3/rel_disp_cm"]["SeriesLines:names"]
    assert names[0] is None and names[1] == [["simulation floor 3"]]


def test_structure_read_back(mbb3) -> None:
    _, tr, data = mbb3
    k = tr.kinematics
    assert k is not None
    step = decimation_step(k.t_s, 50.0)
    assert step == round(FS_HZ / 50.0) == 4
    n_t = math.ceil(k.t_s.size / step)
    for i in range(3):
        t, centers = data[f"/structure/floor{i + 1}"]["Boxes3D:centers"]
        assert t is not None and t.size == n_t
        assert_allclose(t, k.t_s[::step], atol=1e-9)
        c = np.array([row[0] for row in centers])
        assert_allclose(c[:, 0], EXAG * k.rel_disp_m[::step, i], rtol=1e-6, atol=1e-7)
        assert_allclose(c[:, 2], (i + 1) * H, rtol=1e-6)
        hs = data[f"/structure/floor{i + 1}"]["Boxes3D:half_sizes"]
        assert hs[0] is None  # static
    t, strips = data["/structure/columns"]["LineStrips3D:strips"]
    assert t is not None and t.size == n_t
    assert all(len(row) == 4 for row in strips)  # four columns per instant
    assert all(len(strip) == 4 for row in strips for strip in row)  # base + 3 floors
    top = np.array([row[0][3] for row in strips])
    assert_allclose(top[:, 0], EXAG * k.rel_disp_m[::step, 2] - FLOOR_HALF_X_M, atol=1e-6)
    t, vec = data["/structure/tendon_force"]["Arrows3D:vectors"]
    _, origins = data["/structure/tendon_force"]["Arrows3D:origins"]
    v = np.array([row[0] for row in vec])
    o = np.array([row[0] for row in origins])
    f = k.control_force_N[::step]
    j = int(np.argmax(f))
    # at the peak force the arrow reaches floor 1's edge
    tip = o[j] + v[j]
    assert_allclose(tip, [EXAG * k.rel_disp_m[::step][j, 0] - FLOOR_HALF_X_M, 0, H], atol=1e-5)
    zero = int(np.argmin(np.abs(f)))
    assert np.linalg.norm(v[zero]) < 1e-6 * np.linalg.norm(v[j]) + 1e-9


def test_structure_sent_in_blocks_is_the_same_structure(
    mbb3, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A long run's 3D structure is sent a block of time rows at a time (memory); with
    blocks of 7 rows the recording holds the same rows, values and times as in one."""
    _, tr, whole = mbb3
    monkeypatch.setattr(rerun_export, "STRUCTURE_BLOCK_ROWS", 7)
    path = tmp_path / "blocks.rrd"
    write_trial_rrd(path, tr, EXAG, 3, story_height_m=H)
    blocks = read_rrd(path)
    n_t = whole["/structure/columns"]["LineStrips3D:strips"][0].size
    assert n_t > 10 * 7  # many blocks
    entities = [f"/structure/floor{i}" for i in (1, 2, 3)]
    entities += ["/structure/columns", "/structure/tendon_force"]
    for e in entities:
        assert set(blocks[e]) == set(whole[e]), e
        for comp, (t, vals) in whole[e].items():
            tb, vb = blocks[e][comp]
            if t is None:
                assert tb is None and vb == vals, (e, comp)
            else:
                assert tb is not None
                np.testing.assert_array_equal(tb, t)
                assert vb == vals, (e, comp)


def test_recording_and_blueprint(mbb3) -> None:
    path, tr, _ = mbb3
    r = RrdReader(path)
    (rec,) = r.recordings()
    assert rec.application_id == APPLICATION_ID
    assert rec.recording_id == tr.outcome.stem
    (bp,) = r.blueprints()
    assert bp.application_id == APPLICATION_ID
    entities = {c.entity_path for c in r.stream(store=bp).to_chunks()}
    views = {e for e in entities if e.startswith("/view/") and e.count("/") == 2}
    # 6 floor plots, force, table acceleration, 3D, flags' text log, description
    assert len(views) == 2 * 3 + 5
    # the file has a footer/manifest: the lazy store opens without a fallback
    assert len(r.store()) > 0


def test_rrd_verify(mbb3, tmp_path: Path) -> None:
    path, _, _ = mbb3
    res = subprocess.run(
        [rerun_cli(), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stdout + res.stderr


def test_trial_without_simulation(tmp_path: Path, day_trials: dict[str, TrialResult]) -> None:
    tr = day_trials["2026-12-12_08_nr_lqr_quarter"]
    path = write_trial_rrd(tmp_path / "t.rrd", tr, 10.0, 3)
    data = read_rrd(path)
    assert not any(e.startswith("/sim") for e in data)
    assert "/exp/floor3/rel_disp_cm" in data
    assert [p.name for p in tmp_path.iterdir()] == ["t.rrd"]  # no temporary file left


def test_trial_bad_input(tmp_path: Path, day_trials: dict[str, TrialResult]) -> None:
    broken = day_trials["2026-12-12_09_broken"]
    with pytest.raises(ValueError, match=r"2026-12-12_09_broken.*no kinematics"):
        write_trial_rrd(tmp_path / "b.rrd", broken, 10.0, 3)
    ok = day_trials["2026-12-12_02_el_none"]
    with pytest.raises(ValueError, match="exaggeration must be > 0"):
        write_trial_rrd(tmp_path / "b.rrd", ok, 0.0, 3)
    with pytest.raises(ValueError, match="n_stories=4"):
        write_trial_rrd(tmp_path / "b.rrd", ok, 10.0, 4)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_recording_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, day_trials: dict[str, TrialResult], monkeypatch: pytest.MonkeyPatch
) -> None:
    """An error while a trial's or the day's recording is logged leaves ``path`` as it
    was and no temporary file; the next write replaces it."""
    tr = day_trials["2026-12-12_08_nr_lqr_quarter"]
    path = write_trial_rrd(tmp_path / "t.rrd", tr, 10.0, 3)
    before = path.read_bytes()

    def fail(*args: object) -> None:
        raise RuntimeError("disk gone")

    monkeypatch.setattr(rerun_export, "_send_flags", fail)
    with pytest.raises(RuntimeError, match="disk gone"):
        write_trial_rrd(path, tr, 10.0, 3)
    monkeypatch.setattr(rerun_export, "_palette", fail)
    with pytest.raises(RuntimeError, match="disk gone"):
        write_day_rrd(path, make_day_input().day)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["t.rrd"]
    monkeypatch.undo()
    write_day_rrd(path, make_day_input().day)
    assert RrdReader(path).recordings()[0].recording_id == "day-2026-12-12"
    assert [p.name for p in tmp_path.iterdir()] == ["t.rrd"]


def test_recordings_are_fsynced_before_they_replace_the_target(
    tmp_path: Path, day_trials: dict[str, TrialResult], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A trial's and the day's recordings are written as every output is
    (:func:`pipeline.io.atomic_target`): the whole file fsync-ed, then renamed, then its
    folder fsync-ed, so a power loss cannot leave a named but empty recording."""
    import os

    from pipeline import io as pio

    synced: list[str] = []
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        name = os.readlink(f"/proc/self/fd/{fd}")
        synced.append(Path(name).name if not os.path.isdir(name) else "<folder>")
        real_fsync(fd)

    monkeypatch.setattr(pio.os, "fsync", fsync)
    tr = day_trials["2026-12-12_08_nr_lqr_quarter"]
    path = write_trial_rrd(tmp_path / "t.rrd", tr, 10.0, 3)
    write_day_rrd(tmp_path / "day.rrd", make_day_input().day)
    files = [n for n in synced if n != "<folder>"]
    assert len(files) == 2 and all(n.endswith(".tmp") for n in files), synced
    assert synced.count("<folder>") == 2  # after each rename
    assert path.stat().st_size > 0 and RrdReader(path).recordings()


def test_day_rrd(tmp_path: Path) -> None:
    day = make_day_input().day
    path = write_day_rrd(tmp_path / "day.rrd", day)
    data = read_rrd(path)
    r = RrdReader(path)
    assert r.recordings()[0].recording_id == "day-2026-12-12"
    with_k = [t for t in day.trials if t.kinematics is not None]
    assert len(with_k) == 8
    for tr in with_k:
        k = tr.kinematics
        assert k is not None
        t, v = scalars(data, day_entity(tr.outcome.stem, "exp", "floor3/rel_disp_cm"))
        assert_allclose(t, k.t_s, atol=1e-9)  # time in trial, for every trial
        assert_allclose(v, k.rel_disp_m[:, 2] * 100, rtol=1e-12)
        sim_path = day_entity(tr.outcome.stem, "sim", "floor3/rel_disp_cm")
        assert (sim_path in data) == (tr.simulation is not None)
    assert not any("09_broken" in e for e in data)
    res = subprocess.run(
        [rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stdout + res.stderr


def test_day_recording_written_elsewhere_is_the_day_rrd(tmp_path: Path) -> None:
    """The day recording's record (what a worker gets: the trials' top-floor series
    only, pickled) writes the recording write_day_rrd writes of the day itself."""
    day = make_day_input().day
    here = write_day_rrd(tmp_path / "here.rrd", day)
    record = rerun_export.day_recording(tmp_path / "there.rrd", day)
    sent = pickle.dumps(record)
    assert len(sent) < len(pickle.dumps(day)) / 3
    there = rerun_export.write_day_recording(pickle.loads(sent))
    assert_same_recording(here, there)


# ------------------------------------------------------------------ flags


def view_contents(path: Path) -> dict[str, list[str]]:
    """Blueprint view name -> the entities in its contents query."""
    r = RrdReader(path)
    (bp,) = r.blueprints()
    names: dict[str, str] = {}
    contents: dict[str, list[str]] = {}
    for c in r.stream(store=bp).to_chunks():
        rb = c.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            names[c.entity_path] = rb.column("ViewBlueprint:display_name").to_pylist()[-1][0]
        if "ViewContents:query" in rb.schema.names:
            view = c.entity_path.rsplit("/", 1)[0]
            contents[view] = rb.column("ViewContents:query").to_pylist()[-1]
    return {names[v]: q for v, q in contents.items() if v in names}


@pytest.fixture(scope="module")
def flagged(tmp_path_factory: pytest.TempPathFactory, day_trials: dict[str, TrialResult]):
    """T03 (its own lost_blocks flag on /daq/floor2_vel at 4.0-4.3 s) with a clipped
    floor-3 accelerometer, a sensor-consistency flag on floor 2, a limit cycle before
    the start and a low margin (no span)."""
    tr = day_trials["2026-12-12_03_el_lqr"]
    extra = (
        QualityFlag("clipped", "/daq/floor3_acc", 1.0, 1.5, count=100),
        QualityFlag("sensor_consistency", "/daq/floor2_acc", 2.0, 2.5, detail="ratio 0.3"),
        QualityFlag("limit_cycle", None, -0.5, 0.0, detail="419 N RMS at 18 Hz"),
        QualityFlag("low_margin", detail="gain margin 0.67"),
    )
    tr = with_flags(tr, *extra)
    path = tmp_path_factory.mktemp("flags") / "t03.rrd"
    write_trial_rrd(path, tr, EXAG, 3, story_height_m=H)
    return path, tr, read_rrd(path)


def test_flags_text_log_at_their_start(flagged) -> None:
    _, tr, data = flagged
    t, texts = data["/flags/log"]["TextLog:text"]
    _, levels = data["/flags/log"]["TextLog:level"]
    assert t is not None
    # in time order; a flag without a span at the start event (t = 0)
    assert_allclose(t, [-0.5, 0.0, 1.0, 2.0, 4.0], atol=1e-9)
    want = [str(tr.flags[i]) for i in (3, 4, 1, 2, 0)]
    assert [v[0] for v in texts] == [
        f"[{i + 1}] {w}" for i, w in zip((3, 4, 1, 2, 0), want, strict=True)
    ]
    assert all(v == ["WARN"] for v in levels)


def test_flags_spans_on_their_channels_panels(flagged) -> None:
    path, tr, data = flagged
    k = tr.kinematics
    assert k is not None
    marks = {e for e in data if e.startswith("/flags/marks/")}
    assert marks == {
        "/flags/marks/floor3/abs_acc_g/2",
        "/flags/marks/floor2/abs_acc_g/3",
        "/flags/marks/floor2/rel_disp_cm/3",
        "/flags/marks/control_force_kN/4",
    }  # lost_blocks on a velocity channel and low_margin (no span): the log only
    t, v = scalars(data, "/flags/marks/floor3/abs_acc_g/2")
    inside = (k.t_s >= 1.0) & (k.t_s <= 1.5)
    assert_allclose(t, k.t_s[inside], atol=1e-9)  # samples over the span only
    peak = np.max(np.abs(k.abs_acc_m_s2[:, 2])) / G_M_S2
    assert_allclose(v, 1.05 * peak, rtol=1e-12)
    t, _ = scalars(data, "/flags/marks/control_force_kN/4")
    assert t.min() >= -0.5 - 1e-9 and t.max() <= 1e-9
    views = view_contents(path)
    assert "/flags/marks/floor3/abs_acc_g/2" in views["Floor 3 absolute acceleration (g)"]
    assert "/flags/marks/floor2/rel_disp_cm/3" in views["Floor 2 relative displacement (cm)"]
    assert "/flags/marks/control_force_kN/4" in views["Control force (kN)"]
    assert "/exp/base_acc_g" in views["Table acceleration (g)"]


def test_flagged_recording_verifies(flagged, tmp_path: Path) -> None:
    path, _, _ = flagged
    res = subprocess.run(
        [rerun_cli(), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stdout + res.stderr


def test_tendon_arrow_ends_at_the_control_floor(tmp_path: Path, day_trials) -> None:
    """A rig whose tendons pull on floor 2 (the ``rig`` record's control floor): at the
    peak force the arrow's tip is floor 2's near edge, at twice the story height."""
    tr = day_trials["2026-12-12_05_el_mbb3"]
    path = tmp_path / "cf2.rrd"
    write_trial_rrd(path, tr, EXAG, 3, story_height_m=H, control_floor=2)
    data = read_rrd(path)
    k = tr.kinematics
    assert k is not None
    step = decimation_step(k.t_s, 50.0)
    _, vec = data["/structure/tendon_force"]["Arrows3D:vectors"]
    _, origins = data["/structure/tendon_force"]["Arrows3D:origins"]
    v = np.array([row[0] for row in vec])
    o = np.array([row[0] for row in origins])
    j = int(np.argmax(k.control_force_N[::step]))
    tip = o[j] + v[j]
    assert_allclose(tip, [EXAG * k.rel_disp_m[::step][j, 1] - FLOOR_HALF_X_M, 0, 2 * H], atol=1e-5)
    assert_allclose(o[j], [-FLOOR_HALF_X_M - 2 * H / math.tan(math.radians(36.0)), 0, 0],
                    atol=1e-6)  # fmt: skip


def test_trial_recording_of_its_recorded_part_is_the_same(flagged, tmp_path: Path) -> None:
    """An RrdJob's result (run.jobs.recorded_part: what a worker gets, pickled) writes
    the recording the whole result writes, flags and spans included, in a much
    smaller pickle."""
    from pipeline.run.jobs import recorded_part

    whole_path, tr, _ = flagged
    part = recorded_part(tr)
    sent = pickle.dumps(part)
    assert len(sent) < 0.8 * len(pickle.dumps(tr))
    there = write_trial_rrd(tmp_path / "part.rrd", pickle.loads(sent), EXAG, 3, story_height_m=H)
    assert_same_recording(whole_path, there)
