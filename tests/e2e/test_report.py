"""The report of the committed day, end to end (the session's ``processed_day``).

* experiment against re-simulation: every earthquake trial, every floor, within 10 %
  (the paper's "generally within 10 %"), from ``table1.csv``;
* the modified bang-bang laws above LQR at equal peak force (the paper's Table 1);
* every ``.rrd`` read back against the parquet files and verified by ``rerun rrd verify``;
* Table 1 digit for digit in ``index.html``, ``table1.csv`` and ``table1.tex``;
* a copy of the day with a script in one trial's notes and ``../../x`` as its name,
  processed and rendered in headless Chromium: Table 1 in the DOM, the script shown
  as text, nothing written outside the output folder.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader

from pipeline.compare import TABLE1_COLUMNS
from pipeline.data import G_M_S2
from pipeline.report.layout import COLUMNS, MISSING, fmt
from pipeline.report.rerun_export import (
    APPLICATION_ID,
    FLOOR_HALF_X_M,
    day_entity,
    decimation_step,
)
from tests.builders.outputs import (
    dump_dom,
    first_points,
    read_rrd_series,
    rerun_cli,
    rewrite_trial,
    scalar_series,
    table1_html_rows,
    table1_tex_rows,
    trial_metadata,
)
from tests.builders.results import page_scripts, parse_tables

pytestmark = pytest.mark.slow

log = logging.getLogger(__name__)

#: The paper: "the differences between experiment and simulation are generally within
#: 10 %, not only for the responses but also for the control forces".
EXP_SIM_TOLERANCE_PCT = 10.0
#: Designs are compared at equal peak applied force (docs/architecture.md), within 3 %
#: (issue 12): the lab designs on the day's identified rig, so the experiments' forces
#: meet the design force up to the loop's noise (the paper's: 1.010 to 1.054 kN).
EQUAL_FORCE_TOLERANCE = 0.03

#: The trial of the crafted copy, and what its metadata says.
TAMPERED_STEM = "05-el-centro-mbb3"
SCRIPT = (
    "<script>document.title='PWNED';"
    "document.body.insertAdjacentHTML('beforeend','<p id=\"pwned\">PWNED</p>')</script>"
)
TAMPERED_NAME = "../../x"


# ------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def out(processed_day) -> Path:
    assert not processed_day.failed, processed_day.failed
    return Path(processed_day.out_dir)


@pytest.fixture(scope="module")
def csv(out: Path) -> pd.DataFrame:
    return pd.read_csv(out / "table1.csv")


@pytest.fixture(scope="module")
def summary(processed_day) -> dict:
    return processed_day.summary


@pytest.fixture(scope="module")
def control_floor(summary: dict) -> int:
    return int(summary["model"].get("control_floor", 1))


@pytest.fixture(scope="module")
def n_floors(summary: dict) -> int:
    return len(summary["model"]["masses_kg"])


def _earthquake_stems(summary: dict) -> list[str]:
    return [t["stem"] for t in summary["trials"] if t["kind"] == "earthquake"]


def _pair(csv: pd.DataFrame, stem: str, floor: int, column: str) -> tuple[float, float]:
    """(exp, sim) of one Table 1 value."""
    rows = csv[(csv["stem"] == stem) & (csv["floor"] == floor)].set_index("source")
    return float(rows.loc["exp", column]), float(rows.loc["sim", column])


# ------------------------------------------------------------------ 1. exp vs sim


def test_every_earthquake_trial_in_table1(csv: pd.DataFrame, summary: dict, n_floors: int) -> None:
    assert tuple(csv.columns[: len(TABLE1_COLUMNS)]) == TABLE1_COLUMNS
    stems = _earthquake_stems(summary)
    assert len(stems) == 14  # El Centro's three trials run three times each
    groups = list(dict.fromkeys(csv["stem"]))  # one row set per repeat group
    assert len(groups) == 8
    runs = [s for g in csv.drop_duplicates("stem")["run_stems"] for s in g.split(";")]
    assert sorted(runs) == sorted(stems)  # every run in its group's row
    assert [s for s in stems if s in groups] == groups  # the first series in the day's order
    for stem in groups:
        rows = csv[csv["stem"] == stem]
        assert sorted(zip(rows["floor"], rows["source"], strict=True)) == sorted(
            (f, s) for f in range(1, n_floors + 1) for s in ("exp", "sim")
        ), stem


def test_experiment_against_simulation_within_10_pct(
    csv: pd.DataFrame, summary: dict, n_floors: int, control_floor: int
) -> None:
    worst = (0.0, "")
    n = 0
    for stem in dict.fromkeys(csv["stem"]):  # a repeat group's means
        for floor in range(1, n_floors + 1):
            columns = ["peak_rel_disp_cm", "peak_abs_acc_g"]
            if floor == control_floor:
                columns.append("peak_control_force_kN")
            for c in columns:
                exp, sim = _pair(csv, stem, floor, c)
                assert exp > 0 and np.isfinite(sim), (stem, floor, c, exp, sim)
                diff = abs(sim - exp) / exp * 100.0
                assert diff <= EXP_SIM_TOLERANCE_PCT, (stem, floor, c, exp, sim, diff)
                worst = max(worst, (diff, f"{stem} floor {floor} {c}"))
                n += 1
            # the force is reported on the control floor only
            other = csv[(csv["stem"] == stem) & (csv["floor"] == floor)]
            assert other["peak_control_force_kN"].isna().all() == (floor != control_floor)
    assert n == 8 * (2 * n_floors + 1)
    log.info("worst experiment-vs-simulation peak difference: %.2f %% (%s)", *worst)


def test_errors_csv_agrees_with_table1(out: Path, csv: pd.DataFrame, control_floor: int) -> None:
    """errors.csv is per run; Table 1's row of a repeat group is its runs' mean."""
    errs = pd.read_csv(out / "errors.csv")
    eq = errs[errs["kind"] == "earthquake"].set_index(["stem", "floor"])
    groups = csv.drop_duplicates("stem").set_index("stem")["run_stems"].str.split(";")
    assert sorted(s for runs in groups for s in runs) == sorted(set(eq.index.get_level_values(0)))
    for stem, runs in groups.items():
        for floor in range(1, int(csv["floor"].max()) + 1):
            for q, col in (
                ("rel_disp_cm", "disp"),
                ("abs_acc_g", "acc"),
                ("control_force_kN", "force"),
            ):
                if q == "control_force_kN" and floor != control_floor:
                    continue
                exp, sim = _pair(csv, str(stem), floor, f"peak_{q}")
                recs = eq.loc[[(s, floor) for s in runs]]
                assert_allclose(recs[f"exp_peak_{q}"].mean(), exp, rtol=1e-12)
                assert_allclose(recs[f"sim_peak_{q}"].mean(), sim, rtol=1e-12)
                if len(runs) == 1:
                    diff = float(recs[f"peak_{col}_diff_pct"].iloc[0])
                    assert_allclose(diff, (sim - exp) / exp * 100, rtol=1e-9)


# ------------------------------------------------------------------ 2. MBB vs LQR


def _law_rows(csv: pd.DataFrame, floor: int) -> pd.DataFrame:
    return csv[csv["floor"] == floor]


def mbb_against_lqr(csv: pd.DataFrame, top: int, control_floor: int) -> pd.DataFrame:
    """Per excitation block, source and modified bang-bang trial: its top-floor
    reductions and peak force beside LQR's."""
    rows = []
    for (exc, scale), block in csv.groupby(["excitation", "excitation_scale"], sort=False):
        for source in ("exp", "sim"):
            b = block[block["source"] == source]
            lqr_top = b[(b["law"] == "lqr") & (b["floor"] == top)]
            lqr_cf = b[(b["law"] == "lqr") & (b["floor"] == control_floor)]
            assert len(lqr_top) == 1, f"{exc} x {scale}: {len(lqr_top)} LQR trials"
            for stem in b[b["law"] == "modified_bang_bang"]["stem"].unique():
                m_top = b[(b["stem"] == stem) & (b["floor"] == top)].iloc[0]
                m_cf = b[(b["stem"] == stem) & (b["floor"] == control_floor)].iloc[0]
                rows.append(
                    {
                        "excitation": exc,
                        "scale": scale,
                        "source": source,
                        "stem": stem,
                        "order": int(m_top["order"]),
                        "mbb_disp_red": m_top["disp_reduction_pct"],
                        "lqr_disp_red": lqr_top["disp_reduction_pct"].iloc[0],
                        "mbb_acc_red": m_top["acc_reduction_pct"],
                        "lqr_acc_red": lqr_top["acc_reduction_pct"].iloc[0],
                        "mbb_force_kN": m_cf["peak_control_force_kN"],
                        "lqr_force_kN": lqr_cf["peak_control_force_kN"].iloc[0],
                    }
                )
    return pd.DataFrame(rows)


@pytest.fixture(scope="module", params=["committed", "second"])
def day_csv(request: pytest.FixtureRequest, csv: pd.DataFrame) -> pd.DataFrame:
    """Table 1 of the committed day, and of the second day (another seed, another
    draw of the rig): the comparison must not hang on one draw."""
    if request.param == "committed":
        return csv
    second = request.getfixturevalue("processed_second_day")
    assert not second.failed, second.failed
    return pd.read_csv(Path(second.out_dir) / "table1.csv")


def test_mbb_beats_lqr_at_equal_force(
    day_csv: pd.DataFrame, n_floors: int, control_floor: int, record_property
) -> None:
    """The paper's Table 1: at equal peak force, every modified bang-bang trial reduces
    the top floor's peak displacement and peak acceleration more than LQR does, in
    the experiment and in the re-simulation."""
    cmp = mbb_against_lqr(day_csv, n_floors, control_floor)
    assert len(cmp) == 2 * 4  # El Centro: order 3; Corralitos: orders 1, 2, 3
    assert set(cmp["order"]) == {1, 2, 3}
    record_property("mbb_vs_lqr", cmp.round(2).to_dict("records"))
    for r in cmp.to_dict("records"):
        log.info(
            "%s %s: modified bang-bang %.1f / %.1f %%, LQR %.1f / %.1f %% (disp / acc), "
            "forces %.3f / %.3f kN",
            r["stem"], r["source"], r["mbb_disp_red"], r["mbb_acc_red"], r["lqr_disp_red"],
            r["lqr_acc_red"], r["mbb_force_kN"], r["lqr_force_kN"],
        )  # fmt: skip
        ratio = r["mbb_force_kN"] / r["lqr_force_kN"]
        assert abs(ratio - 1) <= EQUAL_FORCE_TOLERANCE, ("peak forces not equal", r)
        assert r["mbb_disp_red"] > r["lqr_disp_red"], ("displacement", r)
        assert r["mbb_acc_red"] > r["lqr_acc_red"], ("acceleration", r)


#: Issue 12's targets were set and met under the brace-cancelling command formulation;
#: the committed day, rebuilt under the paper's (issue 22, raw/2026-12-12 at 8b3a90b),
#: keeps the laws' order but not the size of the lead: best modified over LQR, top floor,
#: displacement / acceleration points, exp (sim): El Centro +0.64 / +0.67 (+1.03 /
#: +1.00), stand-in +1.97 / +1.56 (+1.79 / +1.38). Its design (alpha for a gain margin
#: of 1.75, gamma 0.4: both chosen on the brace-cancelling loop, docs/virtual-lab.md)
#: is what is outdated, not the targets.
PAPER_FORMULATION_MISSES_TARGETS = (
    "issue 12's targets (3 / 2 points) are not met under the paper's command formulation: "
    "the lab's design is to be redone for it (then the day rebuilt and this mark removed)"
)


def test_best_mbb_margin_over_lqr_meets_the_lab_targets(
    request: pytest.FixtureRequest, day_csv: pd.DataFrame
) -> None:
    """Issue 12's targets, on both days, experiment and simulation: the best modified
    law beats LQR in the top-floor peaks by at least 3 points in displacement on each
    record and by at least 2 points in acceleration under El Centro (by more than 0
    under the stand-in record), from cells no data flag marks (``low_margin`` on the
    simulated cells is the loop's robustness, not the data's). Under the paper's
    command formulation (the committed day) the targets are an expected failure
    (:data:`PAPER_FORMULATION_MISSES_TARGETS`; strict: meeting them fails the test
    until the mark is removed), the laws' order asserted all the same."""
    from pipeline.compare import modified_law_advantage
    from pipeline.physics.control import PAPER_FORMULATION
    from tests.builders.outputs import day_command_formulation
    from tests.builders.table_marks import assert_only_low_margin_on_sim

    m = modified_law_advantage(day_csv)
    assert len(m) == 4  # two records x two sources
    assert_only_low_margin_on_sim(day_csv)
    for r in m.to_dict("records"):
        assert r["disp_margin_pts"] > 0 and r["acc_margin_pts"] > 0, r
    which = request.node.callspec.params["day_csv"]
    day = request.getfixturevalue("committed_day" if which == "committed" else "second_day")
    if day_command_formulation(day) == PAPER_FORMULATION:
        request.applymarker(pytest.mark.xfail(strict=True, reason=PAPER_FORMULATION_MISSES_TARGETS))
    for r in m.to_dict("records"):
        assert r["disp_margin_pts"] >= 3.0, r
        el_centro = str(r["excitation"]).startswith("El Centro")
        assert r["acc_margin_pts"] >= (2.0 if el_centro else 0.0), r


# ------------------------------------------------------------------ 3. rrd files


def _processed(summary: dict) -> list[str]:
    return [t["stem"] for t in summary["trials"] if t["status"] == "processed"]


def _shown_force_kN(frame: pd.DataFrame) -> np.ndarray:
    """The force the recordings show (kN): the piston's ``k_h x_a`` where the parquet
    carries it (the paper's command formulation), the applied tendon force otherwise
    (docs/outputs.md, ``pipeline.data.shown_control_force_N``)."""
    column = "piston_force_N" if "piston_force_N" in frame else "control_force_N"
    return frame[column].to_numpy() / 1000.0


def test_rrd_files_verify(committed_day: Path, out: Path, summary: dict, tmp_path: Path) -> None:
    paths = [out / "trials" / f"{s}.rrd" for s in _processed(summary)] + [out / "day.rrd"]
    assert len(paths) == len(list(committed_day.glob("*.mcap"))) + 1  # every trial, the day
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    procs = [
        (
            p,
            subprocess.Popen(
                [rerun_cli(), "rrd", "verify", str(p)],
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                env=env,
                cwd=tmp_path,
            ),
        )
        for p in paths
    ]
    failed = []
    for p, proc in procs:
        text, _ = proc.communicate(timeout=300)
        if proc.returncode != 0:
            failed.append((p.name, text[-1000:]))
    assert failed == []


@pytest.mark.parametrize(
    "stem",
    [
        "01-white-noise-id", "02-actuator-id", "03-el-centro-none", "04-el-centro-lqr",
        "05-el-centro-mbb3", "06-corralitos-none", "07-corralitos-lqr", "08-corralitos-mbb1",
        "09-corralitos-mbb2", "10-corralitos-mbb3",
    ],
)  # fmt: skip
def test_trial_rrd_against_parquet(out: Path, summary: dict, n_floors: int, stem: str) -> None:
    assert stem in _processed(summary)
    path = out / "trials" / f"{stem}.rrd"
    kin = pd.read_parquet(out / "trials" / stem / "kinematics.parquet")
    sim = pd.read_parquet(out / "trials" / stem / "simulation.parquet")
    data = read_rrd_series(path)

    want = {"/description", "/exp/base_acc_g", "/structure", "/structure/base"}
    want |= {"/structure/columns", "/structure/tendon_force"}
    want |= {f"/{s}/control_force_kN" for s in ("exp", "sim")}
    for i in range(1, n_floors + 1):
        want |= {f"/{s}/floor{i}/{q}" for s in ("exp", "sim") for q in ("rel_disp_cm", "abs_acc_g")}
        want.add(f"/structure/floor{i}")
    flags = next(t["flags"] for t in summary["trials"] if t["stem"] == stem)
    flag_entities = {e for e in data if e.startswith("/flags/")}
    assert ("/flags/log" in flag_entities) == bool(flags)  # every flag in the text log
    if flags:
        _, texts = data["/flags/log"]["TextLog:text"]
        assert sorted(v[0].split("] ", 1)[1] for v in texts.to_pylist()) == sorted(flags)
    assert set(data) - {"/__properties"} - flag_entities == want

    for source, frame in (("exp", kin), ("sim", sim)):
        t_s = frame["t_s"].to_numpy()
        for i in range(1, n_floors + 1):
            for q, col, factor in (
                ("rel_disp_cm", f"floor{i}_rel_disp_m", 100.0),
                ("abs_acc_g", f"floor{i}_abs_acc_m_s2", 1.0 / G_M_S2),
            ):
                t, v = scalar_series(data, f"/{source}/floor{i}/{q}")
                assert t.size == len(frame), (source, i, q)  # every sample, pre-start too
                assert_allclose(t, t_s, atol=1e-9)
                assert_allclose(v, frame[col].to_numpy() * factor, rtol=1e-12, atol=1e-15)
        t, v = scalar_series(data, f"/{source}/control_force_kN")
        assert t.size == len(frame)
        assert_allclose(v, _shown_force_kN(frame), rtol=1e-12)

    # the 3D structure: decimated, floors displaced by exaggeration x displacement
    exag = float(summary["provenance"]["config"]["report"]["rerun_exaggeration"])
    t_s = kin["t_s"].to_numpy()
    step = decimation_step(t_s, 50.0)
    n_t = math.ceil(t_s.size / step)
    for i in range(1, n_floors + 1):
        tb, _ = data[f"/structure/floor{i}"]["Boxes3D:centers"]
        assert tb is not None and tb.size == n_t
        assert_allclose(tb, t_s[::step], atol=1e-9)
        c = first_points(data, f"/structure/floor{i}", "Boxes3D:centers")
        disp = np.nan_to_num(kin[f"floor{i}_rel_disp_m"].to_numpy()[::step])
        assert_allclose(c[:, 0], exag * disp, rtol=1e-6, atol=1e-6)
    ta, _ = data["/structure/tendon_force"]["Arrows3D:vectors"]
    assert ta is not None and ta.size == n_t
    v = first_points(data, "/structure/tendon_force", "Arrows3D:vectors")
    o = first_points(data, "/structure/tendon_force", "Arrows3D:origins")
    f = np.nan_to_num(kin["control_force_N"].to_numpy()[::step])
    j = int(np.argmax(np.abs(f)))
    tip = o[j] + np.sign(f[j]) * v[j]  # at the peak force the arrow spans the tendon
    x1 = exag * np.nan_to_num(kin["floor1_rel_disp_m"].to_numpy()[::step])[j]
    assert_allclose(tip[[0, 1]], [x1 - FLOOR_HALF_X_M, 0.0], atol=1e-5)

    reader = RrdReader(path)
    (rec,) = reader.recordings()
    assert rec.application_id == APPLICATION_ID and rec.recording_id == stem
    assert len(reader.blueprints()) == 1


def test_day_rrd_against_parquet(out: Path, summary: dict, n_floors: int) -> None:
    data = read_rrd_series(out / "day.rrd")
    stems = _processed(summary)
    leaf = f"floor{n_floors}/rel_disp_cm"
    want = set()
    for stem in stems:
        want |= {day_entity(stem, s, leaf) for s in ("exp", "sim")}
        want.add(day_entity(stem, "exp", "control_force_kN"))
    assert set(data) - {"/__properties"} == want
    for stem in stems:
        kin = pd.read_parquet(out / "trials" / stem / "kinematics.parquet")
        sim = pd.read_parquet(out / "trials" / stem / "simulation.parquet")
        for source, frame in (("exp", kin), ("sim", sim)):
            t, v = scalar_series(data, day_entity(stem, source, leaf))
            assert t.size == len(frame)
            assert_allclose(t, frame["t_s"].to_numpy(), atol=1e-9)
            assert_allclose(v, frame[f"floor{n_floors}_rel_disp_m"].to_numpy() * 100, rtol=1e-12)
        t, v = scalar_series(data, day_entity(stem, "exp", "control_force_kN"))
        assert_allclose(v, _shown_force_kN(kin), rtol=1e-12)
    (rec,) = RrdReader(out / "day.rrd").recordings()
    assert rec.recording_id == f"day-{summary['day']}"


# ------------------------------------------------------------------ 4. HTML, CSV, LaTeX


def _check_table1_html(html: str, csv: pd.DataFrame, control_floor: int, n_floors: int) -> int:
    rows = table1_html_rows(html)
    assert len(rows) == len(csv) // 2  # one row per (trial, floor); exp and sim side by side
    checked = 0
    for stem, floor, cells in rows:
        assert len(cells) == len(COLUMNS)
        for (text, attrs), (quantity, source, decimals) in zip(cells, COLUMNS, strict=True):
            shown = "data-q" in attrs
            if quantity.endswith("_reduction_pct"):
                law = csv[csv["stem"] == stem]["law"].iloc[0]
                assert shown == (law != "none"), (stem, floor, quantity)  # every floor
            elif quantity == "peak_control_force_kN":
                assert shown == (floor == control_floor)
            else:
                assert shown
            if not shown:
                assert text == ""
                continue
            assert (attrs["data-q"], attrs["data-source"]) == (quantity, source)
            m = csv[(csv["stem"] == stem) & (csv["floor"] == floor) & (csv["source"] == source)]
            assert len(m) == 1
            want = fmt(m.iloc[0][quantity], decimals)
            assert want != MISSING, (stem, floor, quantity, source)  # every value exists
            assert text == want, (stem, floor, quantity, source)
            checked += 1
    return checked


def test_table1_html_csv_tex_agree(
    out: Path, csv: pd.DataFrame, control_floor: int, n_floors: int
) -> None:
    html = (out / "index.html").read_text(encoding="utf-8")
    checked = _check_table1_html(html, csv, control_floor, n_floors)
    # 8 trials x (3 floors x 4 values + 2 forces) + 6 controlled x 3 floors x 4 reductions
    assert checked == 8 * (4 * n_floors + 2) + 6 * 4 * n_floors
    tex = (out / "table1.tex").read_text(encoding="utf-8")
    tex_rows = table1_tex_rows(tex)
    html_rows = table1_html_rows(html)
    assert len(tex_rows) == len(html_rows)
    for cells, (_stem, floor, hcells) in zip(tex_rows, html_rows, strict=True):
        assert len(cells) == 12, cells
        assert cells[1] == str(floor)
        assert cells[2:] == ["--" if c[0] == MISSING else c[0] for c in hcells]
    # a spot value: the uncontrolled El Centro top floor, experiment, in all three (the
    # mean of its three runs, its spread after it in the LaTeX)
    r = csv[(csv["stem"] == "03-el-centro-none") & (csv["floor"] == 3) & (csv["source"] == "exp")]
    text = fmt(r["peak_rel_disp_cm"].iloc[0], 3)
    sd = fmt(r["peak_rel_disp_cm_sd"].iloc[0], 3)
    assert "Without control (mean of 3 runs) & 1 & " in tex
    assert f"& {text}\\,($s$\\,{sd}) &" in tex and f">{text}<" in html


# ------------------------------------------------------------------ 5. hostile metadata


def _snapshot(root: Path, skip: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in root.rglob("*")
        if p.is_file() and not p.is_relative_to(skip)
    }


@pytest.fixture(scope="module")
def tampered(
    committed_day: Path, out: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, Path, dict, dict]:
    """The committed day with one trial's name and notes hostile, processed (the stage
    cache of the committed day's run reused: only the changed trial is recomputed)."""
    from pipeline import process_day

    root = tmp_path_factory.mktemp("tampered")
    raw = root / "raw" / committed_day.name
    raw.mkdir(parents=True)
    for p in committed_day.iterdir():
        if p.is_file() and p.name != f"{TAMPERED_STEM}.mcap":
            shutil.copy2(p, raw / p.name)
    if (committed_day / "truth").is_dir():
        shutil.copytree(committed_day / "truth", raw / "truth")
    counts = rewrite_trial(
        committed_day / f"{TAMPERED_STEM}.mcap",
        raw / f"{TAMPERED_STEM}.mcap",
        {"notes": SCRIPT, "name": TAMPERED_NAME},
    )
    report = root / "a" / "b" / "report"
    if (out / ".cache").is_dir():
        shutil.copytree(out / ".cache", report / ".cache")
    before = _snapshot(root, report)
    work = root / "cwd"
    work.mkdir()
    old_cwd = Path.cwd()
    os.chdir(work)
    try:
        res = process_day(raw, report, use_cache=True)
    finally:
        os.chdir(old_cwd)
    after = _snapshot(root, report)
    return (
        report,
        raw,
        {"counts": counts, "summary": res.summary},
        {"before": before, "after": after},
    )


def test_tampered_copy_is_faithful(tampered, committed_day: Path) -> None:
    _, raw, info, _ = tampered
    counts = info["counts"]
    assert counts["blocks"] > 1000 and counts["events"] >= 1 and counts["metadata"] == 4
    md = trial_metadata(raw / f"{TAMPERED_STEM}.mcap")
    orig = trial_metadata(committed_day / f"{TAMPERED_STEM}.mcap")
    assert md["trial"] == {**orig["trial"], "notes": SCRIPT, "name": TAMPERED_NAME}
    assert {k: v for k, v in md.items() if k != "trial"} == {
        k: v for k, v in orig.items() if k != "trial"
    }
    assert all(t["status"] == "processed" for t in info["summary"]["trials"])


def test_tampered_nothing_outside_out_dir(tampered) -> None:
    report, _, _, snaps = tampered
    assert snaps["after"] == snaps["before"]  # raw copy untouched, nothing new, cwd empty
    root = report.parents[2]
    assert not any(p.name == "x" or p.name.startswith("x.") for p in root.rglob("*"))
    names = {p.name for p in (report / "trials").iterdir()}
    assert f"{TAMPERED_STEM}.html" in names and f"{TAMPERED_STEM}.rrd" in names


def test_tampered_day_in_browser(
    tampered, csv: pd.DataFrame, control_floor: int, n_floors: int, tmp_path: Path
) -> None:
    report, _, _, _ = tampered
    tcsv = pd.read_csv(report / "table1.csv")
    # the same numbers as the committed day (only metadata text changed)
    numeric = [c for c in TABLE1_COLUMNS if c.endswith(("_cm", "_g", "_kN", "_pct"))]
    assert_allclose(tcsv[numeric].to_numpy(float), csv[numeric].to_numpy(float), rtol=1e-12)
    assert tcsv[tcsv["stem"] == TAMPERED_STEM]["name"].eq(TAMPERED_NAME).all()

    index = dump_dom(report / "index.html", tmp_path / "profile")
    page = dump_dom(report / "trials" / f"{TAMPERED_STEM}.html", tmp_path / "profile")
    want = 8 * (4 * n_floors + 2) + 6 * 4 * n_floors
    assert _check_table1_html(index, tcsv, control_floor, n_floors) == want
    for dom in (index, page):
        page_scripts(dom)  # no script element but the report's own reached the DOM
        assert '<p id="pwned">' not in dom  # the element the script would add
        title = dom.split("<title>", 1)[1].split("</title>", 1)[0]
        assert "PWNED" not in title
    # shown as text on the trial's page: the notes and the name
    escaped = SCRIPT.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    assert escaped in page
    assert f'<pre class="text">{TAMPERED_NAME}</pre>' in page


# ------------------------------------------------------------------ 6. flags and marks

#: Flag kinds a clean day may carry: the loop-health ones (issue 12; ``low_margin`` also
#: below 30 deg phase margin or above Ms 2, which the day's designs reach).
LOOP_KINDS = {"limit_cycle", "low_margin"}
SIGN_FLIP = "law_zero_sign_flip"
#: The cross-checks of issues 11 and 20 that a clean day must not trip.
CHECK_KINDS = {
    "sensor_consistency",
    "kalman_innovation",
    "fit_quality",
    "resim_error",
    "glitch",
    "mains_line",
    "zero_drift",
}


def _row_marks(csv: pd.DataFrame) -> dict[tuple[str, int, str], list[tuple[str, str]]]:
    from pipeline.formats.outputs import parse_cell_flags

    return {
        (r.stem, int(r.floor), r.source): parse_cell_flags(r.flags)
        for r in csv.itertuples()
        if isinstance(r.flags, str) and r.flags
    }


def _kinds(trial: dict) -> set[str]:
    """The kinds of a ``summary.json`` trial entry's flags."""
    return {q["kind"] for q in trial["quality_flags"]}


@pytest.fixture(scope="module", params=["committed", "second"])
def clean_day(request: pytest.FixtureRequest, processed_day) -> tuple[Path, dict]:
    day = (
        processed_day
        if request.param == "committed"
        else request.getfixturevalue("processed_second_day")
    )
    assert not day.failed, day.failed
    return Path(day.out_dir), day.summary


def test_clean_day_no_new_flags_no_marks(clean_day) -> None:
    """Neither the committed nor the second day trips a cross-check; Table 1 carries
    marks only where a loop-health flag marks a trial: ``low_margin`` its simulated
    cells (docs/outputs.md, "Marks in Table 1"), ``limit_cycle`` every cell."""
    out, summary = clean_day
    kinds = {q["kind"] for t in summary["trials"] for q in t["quality_flags"]}
    assert kinds <= LOOP_KINDS, kinds
    assert summary["model"]["flags"] == []
    loop_stems = {t["stem"] for t in summary["trials"] if t["flags"]}
    # the trials all of whose cells a flag marks (low_margin marks the simulated ones)
    whole = {t["stem"] for t in summary["trials"] if _kinds(t) - {"low_margin"}}
    csv = pd.read_csv(out / "table1.csv")
    # a brace-cancelling day's reductions whose sign the law-zero reference flips are
    # marked too (docs/outputs.md, "The law-zero reference"; tests/unit/compare/test_law_zero.py)
    marks = {k: v for k, v in ((k, [e for e in v if e[1] != SIGN_FLIP])
                               for k, v in _row_marks(csv).items()) if v}  # fmt: skip
    marked_rows = {(s, f, src) for s in loop_stems & set(csv["stem"])
                   for f in range(1, int(csv["floor"].max()) + 1)
                   for src in (("exp", "sim") if s in whole else ("sim",))}  # fmt: skip
    assert set(marks) == marked_rows
    assert {k for entries in marks.values() for _, k in entries} <= LOOP_KINDS
    html = (out / "index.html").read_text(encoding="utf-8")
    for stem, floor, cells in table1_html_rows(html):
        for _text, attrs in cells:
            if attrs.get("data-flags") == SIGN_FLIP:
                continue
            marked = (stem, floor, attrs.get("data-source")) in marked_rows
            assert ("data-marks" in attrs) == (marked and "data-q" in attrs), (stem, floor, attrs)
    if not loop_stems:
        assert r"\textsuperscript" not in (out / "table1.tex").read_text(encoding="utf-8")


#: The crafted fault: two blocks (0.5 s, 3.0-3.5 s, the strong motion) of the floor-3
#: accelerometer of the uncontrolled El Centro trial held at the ADC's top code, as a
#: 16-bit two's-complement converter on +-10 V saturates (+10 V - 1 LSB).
FAULT_STEM = "03-el-centro-none"
FAULT_TOPIC = "/daq/floor3_acc"
FAULT_SEQS = {20, 21}
TOP_CODE_V = 10.0 - 20.0 / 2**16


@pytest.fixture(scope="module")
def faulted(committed_day: Path, out: Path, tmp_path_factory: pytest.TempPathFactory):
    """The committed day with the fault rewritten into one raw file, processed with the
    committed day's stage cache (only the faulted trial's stages are recomputed)."""
    from pipeline import process_day

    root = tmp_path_factory.mktemp("faulted")
    raw = root / "raw" / committed_day.name
    raw.mkdir(parents=True)
    for p in committed_day.iterdir():
        if p.is_file() and p.name != f"{FAULT_STEM}.mcap":
            shutil.copy2(p, raw / p.name)

    def hold(topic: str, seq: int, values: np.ndarray) -> np.ndarray:
        return (
            np.full_like(values, TOP_CODE_V)
            if topic == FAULT_TOPIC and seq in FAULT_SEQS
            else values
        )

    counts = rewrite_trial(
        committed_day / f"{FAULT_STEM}.mcap", raw / f"{FAULT_STEM}.mcap", {}, hold
    )
    assert counts["edited"] == len(FAULT_SEQS)
    report = root / "report"
    if (out / ".cache").is_dir():
        shutil.copytree(out / ".cache", report / ".cache")
    res = process_day(raw, report, use_cache=True)
    assert not res.failed, res.failed
    return report, res.summary


def _expected_fault_cells(report: Path, csv: pd.DataFrame) -> set[tuple[str, int, str, str]]:
    """The cells computed from the faulted channel: the trial's floor-3 acceleration
    (and displacement, when it is the Kalman estimate that uses the accelerometers),
    and the same reductions of the trials measured against it."""
    kin = pd.read_parquet(report / "trials" / FAULT_STEM / "kinematics.parquet")
    kalman = "floor3_rel_disp_kalman_smoothed_m" in kin and np.array_equal(
        kin["floor3_rel_disp_kalman_smoothed_m"], kin["floor3_rel_disp_m"], equal_nan=True
    )
    peaks = ["peak_abs_acc_g", *(["peak_rel_disp_cm"] if kalman else [])]
    reductions = ["acc_reduction_pct", *(["disp_reduction_pct"] if kalman else [])]
    want = {(FAULT_STEM, 3, "exp", c) for c in peaks}
    block = csv[csv["stem"] == FAULT_STEM].iloc[0]
    dependents = csv[
        (csv["excitation"] == block["excitation"])
        & (csv["excitation_scale"] == block["excitation_scale"])
        & (csv["law"] != "none")
    ]["stem"].unique()
    assert len(dependents) == 2
    want |= {(s, 3, "exp", c) for s in dependents for c in reductions}
    return want


def test_fault_flagged_with_numbers(faulted) -> None:
    _, summary = faulted
    entry = next(t for t in summary["trials"] if t["stem"] == FAULT_STEM)
    assert entry["status"] == "processed"
    clipped = [q for q in entry["quality_flags"] if q["kind"] == "clipped"]
    assert len(clipped) == 1 and clipped[0]["topic"] == FAULT_TOPIC
    assert clipped[0]["count"] == 500
    assert_allclose([clipped[0]["t_start_s"], clipped[0]["t_end_s"]], [3.0, 3.5], atol=0.01)
    assert clipped[0]["text"] in entry["flags"]
    for t in summary["trials"]:  # the other trials carry no new flag
        if t["stem"] != FAULT_STEM:
            assert _kinds(t) <= LOOP_KINDS


def test_fault_marks_exactly_the_affected_cells(faulted, csv: pd.DataFrame) -> None:
    report, summary = faulted
    fcsv = pd.read_csv(report / "table1.csv")
    want = _expected_fault_cells(report, fcsv)
    loop_stems = {t["stem"] for t in summary["trials"] if _kinds(t) & LOOP_KINDS}
    got = {
        (stem, floor, source, col)
        for (stem, floor, source), entries in _row_marks(fcsv).items()
        for col, kind in entries
        if kind not in LOOP_KINDS
    }
    assert got == want
    assert {k for entries in _row_marks(fcsv).values() for _, k in entries} <= LOOP_KINDS | {
        "clipped"
    }
    # every value the fault does not reach is bit-identical to the clean day's
    value_cols = [c for c in TABLE1_COLUMNS if c.endswith(("_cm", "_g", "_kN", "_pct"))]
    assert list(fcsv["stem"]) == list(csv["stem"])
    for i in range(len(csv)):
        key = (csv["stem"][i], int(csv["floor"][i]), csv["source"][i])
        for c in value_cols:
            a, b = csv[c][i], fcsv[c][i]
            if (*key, c) in want:
                continue
            assert (np.isnan(a) and np.isnan(b)) or a == b, (key, c, a, b)
    # the faulted peak leaves the held samples out: below the top code's 2.5 g
    r = fcsv[(fcsv["stem"] == FAULT_STEM) & (fcsv["floor"] == 3) & (fcsv["source"] == "exp")]
    assert float(r["peak_abs_acc_g"].iloc[0]) < 1.0

    # index.html: the same cells (reductions shown on the top floor: floor 3) marked
    html = (report / "index.html").read_text(encoding="utf-8")
    shown = set()
    letters = set()
    for stem, floor, cells in table1_html_rows(html):
        for _text, attrs in cells:
            kinds = set(attrs.get("data-flags", "").split())
            if "clipped" in kinds:
                shown.add((stem, floor, attrs["data-source"], attrs["data-q"]))
                letters |= set(attrs["data-marks"].split())
            elif kinds:
                assert stem in loop_stems and kinds <= LOOP_KINDS
    assert shown == want
    (letter,) = {n for n in letters if f'<li id="note-{n}" data-kind="clipped">' in html}
    assert f'href="trials/{FAULT_STEM}.html#flag-1"' in html

    # table1.tex: the same letters on the same cells
    tex = (report / "table1.tex").read_text(encoding="utf-8")
    tex_rows = table1_tex_rows(tex, marks=True)
    html_rows = table1_html_rows(html)
    assert len(tex_rows) == len(html_rows)
    for cells, (_stem, _floor, hcells) in zip(tex_rows, html_rows, strict=True):
        for (text, marks), (htext, attrs) in zip(cells[2:], hcells, strict=True):
            assert text == ("--" if htext == MISSING else htext)
            assert marks == ",".join(attrs.get("data-marks", "").split())
    assert rf"\textsuperscript{{{letter}}}~" in tex.split(r"\end{tabular}", 1)[1]


def test_fault_on_trial_page_and_recording(faulted) -> None:
    report, _ = faulted
    page = (report / "trials" / f"{FAULT_STEM}.html").read_text(encoding="utf-8")
    assert '<tr id="flag-1" class="flag" data-kind="clipped">' in page
    flags = parse_tables(page)["flags"]
    row = [c[0] for c in flags[1]]
    assert row[1:5] == ["clipped", FAULT_TOPIC, "3.00-3.50 s", "500"]
    marks = parse_tables(page)["table1-marks"]
    assert ["3", "exp", "peak_abs_acc_g", "clipped"] in [[c[0] for c in r][:4] for r in marks]
    data = read_rrd_series(report / "trials" / f"{FAULT_STEM}.rrd")
    t, v = scalar_series(data, "/flags/marks/floor3/abs_acc_g/1")
    assert t.min() >= 3.0 - 0.01 and t.max() <= 3.5 + 0.01 and np.all(v == v[0])
    tl, texts = data["/flags/log"]["TextLog:text"]
    assert tl is not None and np.all(np.diff(tl) >= 0)  # the log in time order
    logged = [v[0] for v in texts.to_pylist()]
    (i,) = [j for j, text in enumerate(logged) if text.startswith("[1] clipped /daq/floor3_acc")]
    assert abs(tl[i] - 3.0) < 0.01  # at the clipped flag's start
