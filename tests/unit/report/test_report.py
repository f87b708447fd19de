"""The day report: files, HTML/CSV/LaTeX agreement, escaping, safe paths, self-containment."""

from __future__ import annotations

import hashlib
import pickle
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from pipeline.compare import (
    CRITERIA_COLUMNS,
    ORDER_TREND_COLUMNS,
    TABLE1_COLUMNS,
    errors_table,
    table1,
)
from pipeline.data import G_M_S2
from pipeline.report import write_day_report
from pipeline.report.html import DAY_TEMPLATES, environment, template_code
from pipeline.report.interactive import VENDORED_DIR, asset_names, plotly_js, vendored_plotly
from pipeline.report.latex import escape_latex
from pipeline.report.layout import COLUMNS, MISSING, fmt, law_label, ordinal, scale_label
from tests.builders.outputs import TEX_MARK, unmarked
from tests.builders.results import (
    DEFAULT_SPECS,
    TRICKY_EXCITATION,
    make_day_input,
    page_plots,
    page_scripts,
    parse_tables,
)

STEMS = [s.stem for s in DEFAULT_SPECS]


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    root = tmp_path_factory.mktemp("rep")
    out = root / "a" / "b" / "out"
    paths = write_day_report(out, make_day_input().day)
    return out, paths


@pytest.fixture(scope="module")
def index(report: tuple[Path, list[Path]]) -> str:
    return (report[0] / "index.html").read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def csv(report: tuple[Path, list[Path]]) -> pd.DataFrame:
    return pd.read_csv(report[0] / "table1.csv")


def _csv_row(csv: pd.DataFrame, stem: str, floor: int, source: str) -> pd.Series | None:
    m = csv[(csv["stem"] == stem) & (csv["floor"] == floor) & (csv["source"] == source)]
    return None if m.empty else m.iloc[0]


def html_table1_rows(index: str) -> list[tuple[str, int, list[tuple[str, dict[str, str]]]]]:
    """(stem, floor, the ten numeric cells) of every data row of Table 1."""
    rows = parse_tables(index)["table1"]
    out = []
    for r in rows:
        cells = [c for c in r if "num" in c[1].get("class", "")]
        if len(cells) != 11:
            continue  # header and block-title rows
        # the row's stem: from a data-q cell, or from the trial label link order
        out.append((cells[0][0], [(unmarked(t, a), a) for t, a in cells[1:]]))
    stems_floors = re.findall(r'<tr data-stem="([^"]+)" data-floor="(\d+)">', index)
    assert len(stems_floors) == len(out)
    return [(s, int(f), cells) for (s, f), (_, cells) in zip(stems_floors, out, strict=True)]


def tex_rows(tex: str) -> list[list[str]]:
    rows = []
    for line in tex.splitlines():
        if not line.endswith(r"\\") or "multicolumn" in line or "Simu." in line:
            continue
        cells = [TEX_MARK.sub("", c.strip()) for c in re.split(r"(?<!\\)&", line[:-2])]
        rows.append(cells)
    return rows


# ------------------------------------------------------------------------ files


def test_files_written(report: tuple[Path, list[Path]]) -> None:
    out, paths = report
    want = {out / "index.html", out / "table1.csv", out / "table1.tex", out / "criteria.csv"}
    want.add(out / "margin_over_lqr.csv")
    want |= {out / "order_trend.csv"}
    want |= {out / "trials" / f"{s}.html" for s in STEMS}
    want |= {out / n for n in asset_names().values()}  # the plots' scripts
    assert {p.resolve() for p in paths} == {p.resolve() for p in want}
    assert paths[-1].name == "index.html"
    for p in want:
        assert p.is_file() and p.stat().st_size > 0
    # atomic writes leave no temporary files behind
    assert sorted(p.name for p in out.rglob(".*")) == []


def test_nothing_outside_out_dir(report: tuple[Path, list[Path]]) -> None:
    out, _ = report
    root = out.parent.parent.parent  # T04's name is "../../x"
    outside = [p for p in root.rglob("*") if p.is_file() and not p.is_relative_to(out)]
    assert outside == []
    assert not any(p.name.startswith("x") for p in root.rglob("*"))


def test_bad_stem_refused(tmp_path: Path) -> None:
    day = make_day_input().day
    tr = day.trials[3]
    bad = replace(day, trials=(replace(tr, outcome=replace(tr.outcome, stem="../evil")),))
    with pytest.raises(ValueError, match=r"'\.\./evil' is not a plain file name"):
        write_day_report(tmp_path / "out", bad)
    assert list(tmp_path.rglob("*evil*")) == []


def test_duplicate_stems_refused(tmp_path: Path) -> None:
    day = make_day_input().day
    dup = replace(day, trials=(day.trials[1], day.trials[1]))
    with pytest.raises(ValueError, match="share the stem"):
        write_day_report(tmp_path / "out", dup)


def test_rewrite_is_identical(tmp_path: Path) -> None:
    day = make_day_input(DEFAULT_SPECS[:3]).day  # an FRF, a reference, a reduction
    paths = write_day_report(tmp_path / "one", day)
    again = write_day_report(tmp_path / "two", day)
    for p, q in zip(paths, again, strict=True):
        assert p.name == q.name
        assert p.read_bytes() == q.read_bytes(), p.name


def test_templates_generated_ahead_make_the_same_pages(tmp_path: Path) -> None:
    """The templates' code generated ahead (in another process: pickled) renders the
    same files; code is used only for the template text it was generated from."""
    day = make_day_input(DEFAULT_SPECS[:3]).day
    paths = write_day_report(tmp_path / "one", day)
    code = pickle.loads(pickle.dumps(template_code()))
    assert set(code) == set(DAY_TEMPLATES)
    again = write_day_report(tmp_path / "two", day, templates=code)
    for p, q in zip(paths, again, strict=True):
        assert p.read_bytes() == q.read_bytes(), p.name
    name = "index.html.jinja"
    planted = {name: (code[name][0], "raise RuntimeError('the code generated ahead')")}
    with pytest.raises(RuntimeError, match="generated ahead"):
        environment(planted).get_template(name)
    stale = {name: ("0" * 40, planted[name][1])}  # of another text: compiled here
    assert environment(stale).get_template(name).render is not None


# ------------------------------------------------------------------------ CSV


def test_csv_is_table1(csv: pd.DataFrame) -> None:
    df = table1(make_day_input().day)
    assert tuple(csv.columns[:12]) == TABLE1_COLUMNS
    assert list(csv.columns) == list(df.columns)
    assert len(csv) == len(df)
    for c in df.columns:
        if df[c].dtype.kind == "f":
            assert_allclose(csv[c].to_numpy(float), df[c].to_numpy(float), rtol=1e-15)
        elif c == "order":
            assert csv[c].isna().tolist() == df[c].isna().tolist()
            assert_allclose(csv[c].dropna(), df[c].dropna().astype(float))
        else:
            assert csv[c].fillna("").astype(str).tolist() == df[c].astype(str).tolist(), c


def test_csv_values_as_constructed(csv: pd.DataFrame) -> None:
    r = _csv_row(csv, "2026-12-12_03_el_lqr", 3, "exp")
    assert r is not None
    assert_allclose(r["peak_rel_disp_cm"], 1.2)
    assert_allclose(r["disp_reduction_pct"], 40.0)
    assert_allclose(r["acc_reduction_pct"], 25.0)
    r = _csv_row(csv, "2026-12-12_02_el_none", 1, "sim")
    assert r is not None
    assert_allclose(r["peak_control_force_kN"], 0.55)
    assert np.isnan(r["disp_reduction_pct"])  # empty in the file


# ------------------------------------------------------------------------ HTML vs CSV vs TeX


def test_html_table1_agrees_with_csv(index: str, csv: pd.DataFrame) -> None:
    rows = html_table1_rows(index)
    assert len(rows) == 8 * 3  # the failed T09 too, without values
    n_checked = 0
    for stem, floor, cells in rows:
        assert len(cells) == len(COLUMNS)
        for (text, attrs), (quantity, source, decimals) in zip(cells, COLUMNS, strict=True):
            if "data-q" not in attrs:
                assert text == ""
                continue
            assert attrs["data-q"] == quantity and attrs["data-source"] == source
            r = _csv_row(csv, stem, floor, source)
            want = MISSING if r is None else fmt(r[quantity], decimals)
            assert text == want, (stem, floor, quantity, source)
            n_checked += 1
    # per trial: 4 values x 3 floors + 2 forces; 4 reductions on every floor (issue 22)
    # except for the uncontrolled trials' reductions
    assert n_checked == 8 * (4 * 3 + 2) + 6 * 4 * 3


def test_html_table1_spot_values(index: str) -> None:
    rows = {(s, f): [c[0] for c in cells] for s, f, cells in html_table1_rows(index)}
    assert rows[("2026-12-12_03_el_lqr", 3)] == [
        "1.200", "1.200", "45.5", "40.0", "0.300", "0.300", "31.8", "25.0", "", "",
    ]  # fmt: skip
    assert rows[("2026-12-12_03_el_lqr", 1)][-2:] == ["1.000", "1.000"]
    assert rows[("2026-12-12_04_el_mbb1", 3)][2:4] == ["50.0", "50.0"]
    # not re-simulated, no uncontrolled reference at scale 1/4
    assert rows[("2026-12-12_08_nr_lqr_quarter", 3)][:4] == [MISSING, "0.300", MISSING, MISSING]


def test_html_table1_layout(index: str) -> None:
    t = parse_tables(index)["table1"]
    headers = " | ".join(c[0] for r in t[:3] for c in r)
    for h in (
        "Control algorithm",
        "Relative displacement",
        "Absolute acceleration",
        "Values (cm)",
        "Reduction (%)",
        "Values (g)",
        "Max. actuator force (kN)",
    ):
        assert h in headers
    assert [c[0] for c in t[2]] == ["Simu.", "Exp."] * 5
    titles = [r[0][0] for r in t if len(r) == 1]
    assert titles == [
        "1/4-scaled El Centro 1940 N-S input",
        f"1/2-scaled {TRICKY_EXCITATION} input",
        f"1/4-scaled {TRICKY_EXCITATION} input",
    ]
    labels = [c[0] for r in t for c in r if "label" in c[1].get("class", "")]
    assert labels == [
        "Without control T02",
        "Linear control (LQR) T03",
        "Linear control (LQR) T09",
        "Modified B-B control, 1st order T04",
        "Modified B-B control, 3rd order T05",
        "Without control T06",
        "Linear control (LQR) T07",
        "Linear control (LQR) T08",
    ]


def test_tex_agrees_with_html(report: tuple[Path, list[Path]], index: str) -> None:
    tex = (report[0] / "table1.tex").read_text(encoding="utf-8")
    rows = tex_rows(tex)
    html_rows = html_table1_rows(index)
    assert len(rows) == len(html_rows)
    for cells, (_stem, floor, hcells) in zip(rows, html_rows, strict=True):
        assert len(cells) == 12, cells
        assert cells[1] == str(floor)
        want = ["--" if c[0] == MISSING else c[0] for c in hcells]
        assert cells[2:] == want


def test_tex_booktabs_and_escaping(report: tuple[Path, list[Path]]) -> None:
    tex = (report[0] / "table1.tex").read_text(encoding="utf-8")
    for rule in (r"\toprule", r"\midrule", r"\bottomrule", r"\begin{tabular}", r"\end{tabular}"):
        assert rule in tex
    assert tex.index(r"\toprule") < tex.index(r"\midrule") < tex.index(r"\bottomrule")
    assert escape_latex(TRICKY_EXCITATION) in tex
    assert (
        escape_latex(TRICKY_EXCITATION)
        == r"Northridge \textless{}b\textgreater{}Sylmar\textless{}/b\textgreater{} \& 50\% "
        r"\#1\_x \{y\} \textasciitilde{}z\textasciicircum{}"
    )
    assert "<" not in tex and ">" not in tex
    # every row has exactly 11 column separators
    for line in tex.splitlines():
        if line.endswith(r"\\") and not line.startswith(r"\multicolumn{12}"):
            if "multicolumn" in line:
                continue
            assert len(re.findall(r"(?<!\\)&", line)) == 11, line
    assert "Modified B-B control, 3rd order & 1 & 0.180 & 0.200" in tex


def test_escape_latex_backslash() -> None:
    assert escape_latex(r"a\b") == r"a\textbackslash{}b"
    assert escape_latex("$x$") == r"\$x\$"


# ------------------------------------------------------------------------ escaping


def test_script_in_metadata_is_text(report: tuple[Path, list[Path]], index: str) -> None:
    out, _ = report
    pages = [index] + [p.read_text(encoding="utf-8") for p in (out / "trials").glob("*.html")]
    for html in pages:
        page_scripts(html)  # only the report's own scripts and plot data
        assert "<b>Sylmar" not in html
        for figure in page_plots(html).values():  # labels reach plotly escaped
            names = [str(t.get("name", "")) for t in figure["data"]]
            assert not any("<" in n or ">" in n for n in names), names
    t04 = (out / "trials" / "2026-12-12_04_el_mbb1.html").read_text(encoding="utf-8")
    assert "&lt;script&gt;document.title=&#39;PWNED&#39;" in t04  # notes
    assert "O&#39;Brien &amp; &lt;Co&gt;" in t04  # operator
    assert "../../x" in t04  # the name, as text
    t05 = (out / "trials" / "2026-12-12_05_el_mbb3.html").read_text(encoding="utf-8")
    assert "&lt;script&gt;document.title" in t05  # name
    assert "Northridge &lt;b&gt;Sylmar&lt;/b&gt; &amp; 50%" in index
    assert "&lt;i&gt;truth&lt;/i&gt;" in index  # validation strings too
    assert "decode_error: &lt;bad&gt; chunk CRC" in index  # failure messages too


# ------------------------------------------------------------------------ self-contained


def test_self_contained(report: tuple[Path, list[Path]]) -> None:
    out, _ = report
    for p in [out / "index.html", *(out / "trials").glob("*.html")]:
        html = p.read_text(encoding="utf-8")
        assert "http://" not in html and "https://" not in html, p.name
        assert "<link" not in html
        for src in re.findall(r'src="([^"]*)"', html):
            assert src.endswith(".js") and (p.parent / src).is_file(), (p.name, src)
        assert "<style>" in html
        assert "script-src 'self'" in html  # no inline script runs
    assets = sorted(p.name for p in (out / "assets").iterdir())
    assert assets == sorted(Path(n).name for n in asset_names().values())
    assert (out / asset_names()["plotly"]).read_bytes() == plotly_js()[1]
    wn = (out / "trials" / "2026-12-12_01_wn.html").read_text(encoding="utf-8")
    plots = page_plots(wn)
    assert sorted(plots) == ["plot-frf-1", "plot-histories"]
    assert 'class="frf"' in wn
    broken = (out / "trials" / "2026-12-12_09_broken.html").read_text(encoding="utf-8")
    assert "src=" not in broken and 'id="error"' in broken


def test_vendored_plotly_is_the_recorded_npm_file() -> None:
    """The pages' plotly.js is the npm basic bundle recorded in assets/vendored.json:
    its bytes hash to the recorded sha256, and its banner names the version."""
    record = vendored_plotly()
    version, data = plotly_js()
    assert record["package"] == "plotly.js-basic-dist-min"
    assert hashlib.sha256(data).hexdigest() == record["sha256"]
    assert f"plotly.js (basic - minified) v{version}".encode() in data[:200]
    licence = (VENDORED_DIR / "plotly-basic.LICENSE").read_text(encoding="utf-8")
    assert licence.startswith("MIT License")


def test_every_plot_uses_a_trace_of_the_basic_bundle(report: tuple[Path, list[Path]]) -> None:
    """The basic bundle draws scatter, bar and pie traces only: every trace of every page
    is one of them (another type would not render)."""
    out, _ = report
    types = set()
    for page in out.rglob("*.html"):
        for fig in page_plots(page.read_text(encoding="utf-8")).values():
            types |= {tr.get("type", "scatter") for tr in fig["data"]}
    assert types and types <= {"scatter", "bar", "pie"}, types


def test_time_history_plot_holds_the_signals(report: tuple[Path, list[Path]]) -> None:
    """The page's Fig. 4 plot carries the top floor's samples from the first, pre-start
    one (fewer than the envelope's points: all of them), in cm, g and kN, to float32
    precision; the experiment's peak (over the response window t >= 0) is the one
    written beside it, and the start event is a line at t = 0."""
    out, _ = report
    day = make_day_input().day
    r = next(x for x in day.trials if x.outcome.stem == "2026-12-12_04_el_mbb1")
    k, s = r.kinematics, r.simulation
    assert k is not None and s is not None
    fig = page_plots((out / "trials" / "2026-12-12_04_el_mbb1.html").read_text("utf-8"))
    traces = fig["plot-histories"]["data"]
    axes = {"y": 0, "y2": 1, "y3": 2}
    exp = {axes[t.get("yaxis", "y")]: t for t in traces if t["legendgroup"] == "exp"}
    sim = {axes[t.get("yaxis", "y")]: t for t in traces if t["legendgroup"] == "sim"}
    m = k.t_s >= 0
    assert (~m).sum() > 0 and m.sum() == 800  # pre-start samples, then the response
    top = k.n_stories - 1
    expected = [k.rel_disp_m[:, top] * 100, k.abs_acc_m_s2[:, top] / G_M_S2,
                k.control_force_N / 1000]  # fmt: skip
    for j, y in enumerate(expected):
        assert_allclose(exp[j]["x"], k.t_s, rtol=1e-7, atol=1e-6)
        assert_allclose(exp[j]["y"], y, rtol=1e-6, atol=1e-9)
    assert_allclose(sim[0]["y"], s.rel_disp_m[:, top] * 100, rtol=1e-6, atol=1e-9)
    peaks = [a["text"] for a in fig["plot-histories"]["layout"]["annotations"]]
    assert peaks[0] == f"experiment peak {np.abs(expected[0][m]).max():.3f}"
    (start,) = fig["plot-histories"]["layout"]["shapes"]
    assert start["x0"] == start["x1"] == 0.0
    assert any(t["legendgroup"] == "ref" for t in traces)  # the uncontrolled trial behind


def test_collapsible_sections(index: str) -> None:
    ids = re.findall(r'<details[^>]*id="([^"]+)"', index)
    for sec in ("section-table1", "section-model", "section-validation", "section-errors",
                "section-quality", "section-failed", "section-provenance"):  # fmt: skip
        assert sec in ids
    assert index.count("<summary>") == len(ids)


# ------------------------------------------------------------------------ sections


def test_model_section(index: str) -> None:
    t = parse_tables(index)
    per = {r[0][0]: [c[0] for c in r[1:]] for r in t["model-per-index"][1:]}
    assert per["Natural frequency (Hz), as tested"] == ["3.100 ± 0.010", "8.900 ± 0.020",
                                                        "13.200 ± 0.030"]  # fmt: skip
    assert per["Damping ratio (%), as tested"] == ["0.80", "0.70", "0.60"]
    assert per["Story stiffness, frame alone (kN/m)"] == ["1307.0", "910.0", "1345.0"]
    sc = {r[0][0]: r[1][0] for r in t["model-scalars"]}
    assert sc["Tendon horizontal stiffness n k_c cos²θ (kN/m)"] == "573.0"
    assert sc["Actuator bandwidth (Hz)"] == "18.50 ± 0.30"
    assert sc["Actuator delay (ms)"] == "4.00 ± 0.20"


def test_validation_rendered_generically(index: str, tmp_path: Path) -> None:
    t = parse_tables(index)
    assert "validation" in t
    text = " ".join(c[0] for r in t["validation"] for c in r)
    assert "disp_rms_err_pct" in text and "1.25" in text and "3.12, 8.95, 13.1" in text
    write_day_report(tmp_path, make_day_input(DEFAULT_SPECS[1:3], validation=False).day)
    html = (tmp_path / "index.html").read_text(encoding="utf-8")
    assert "section-validation" not in html


def test_quality_failed_provenance_feedback(index: str) -> None:
    t = parse_tables(index)
    trials = {r[0][0]: [c[0] for c in r] for r in t["trials"][1:]}
    assert "lost_blocks /daq/floor2_vel at 4.0-4.3 s" in trials["T03"][4]
    assert trials["T09"][3] == "failed"
    failed = [[c[0] for c in r] for r in t["failed"][1:]]
    assert failed == [["T09", "2026-12-12_09_broken.mcap",
                       "decode_error: <bad> chunk CRC in /daq/floor1_disp"]]  # fmt: skip
    prov = " ".join(c[0] for r in t["provenance"] for c in r)
    assert "0.1.0+g1234abc" in prov and "ab" * 32 in prov and "cd" * 32 in prov
    assert '<strong id="feedback">sensor_model</strong>' in index


def test_errors_table_in_html(index: str) -> None:
    t = parse_tables(index)["errors"]
    header = [c[0] for c in t[0]]
    df = errors_table(make_day_input().day)
    assert len(t) - 1 == len(df)
    j = header.index("J_rms_disp")
    row = next(r for r in t[1:] if r[0][0] == "T03" and r[header.index("floor")][0] == "3")
    assert row[j][0] == f"{2 * np.sin(np.pi / 20):.3f}"
    row = next(r for r in t[1:] if r[0][0] == "T02" and r[header.index("floor")][0] == "3")
    assert row[header.index("peak_disp_diff_pct")][0] == "10.0"


def test_empty_day(tmp_path: Path) -> None:
    day = replace(make_day_input(specs=()).day, model=None, provenance={}, validation={})
    paths = write_day_report(tmp_path, day)
    assert [p.name for p in paths] == [
        "table1.csv", "table1.tex", "margin_over_lqr.csv", "order_trend.csv", "criteria.csv",
        "index.html",
    ]  # fmt: skip
    assert list(pd.read_csv(tmp_path / "order_trend.csv").columns) == list(ORDER_TREND_COLUMNS)
    html = (tmp_path / "index.html").read_text(encoding="utf-8")
    assert "No processed earthquake trials" in html and "No model was identified" in html
    assert "None: no controlled earthquake trial with an uncontrolled reference" in html
    assert list(pd.read_csv(tmp_path / "criteria.csv").columns) == list(CRITERIA_COLUMNS)
    assert list(pd.read_csv(tmp_path / "table1.csv").columns[:12]) == list(TABLE1_COLUMNS)


def test_labels() -> None:
    assert [ordinal(n) for n in (1, 2, 3, 4, 11, 12, 13, 21, 22)] == [
        "1st", "2nd", "3rd", "4th", "11th", "12th", "13th", "21st", "22nd",
    ]  # fmt: skip
    assert law_label("modified_bang_bang", 2) == "Modified B-B control, 2nd order"
    assert law_label("something_new") == "something_new"
    assert [scale_label(s) for s in (0.25, 0.5, 1.0, 2.0 / 3.0, 0.37)] == [
        "1/4", "1/2", "1", "2/3", "0.37",
    ]  # fmt: skip
    assert fmt(float("nan"), 3) == MISSING and fmt(None, 1) == MISSING
    assert fmt(1.23456, 3) == "1.235"


def test_plots_off_writes_pages_without_figures(
    report: tuple[Path, list[Path]], tmp_path: Path
) -> None:
    """``[report] plots = false``: the same pages and tables, no embedded figures."""
    out = tmp_path / "noplots"
    paths = write_day_report(out, make_day_input().day, plots=False)
    with_plots = report[0]
    assert sorted(p.relative_to(out) for p in paths) == sorted(
        p.relative_to(with_plots) for p in report[1] if p.parent.name != "assets"
    )
    pages = [p for p in paths if p.parent.name == "trials" and p.suffix == ".html"]
    with_figures = [
        p.name for p in pages if 'class="plot-data"' in (with_plots / "trials" / p.name).read_text()
    ]
    assert len(with_figures) >= len(pages) - 1 > 0  # all but the broken trial
    assert all("<script" not in p.read_text(encoding="utf-8") for p in pages)
    assert not (out / "assets").exists()
    assert (out / "table1.csv").read_bytes() == (with_plots / "table1.csv").read_bytes()
