"""The day's report: ``index.html``, ``table1.csv``, ``table1.tex`` and a page per trial.

The HTML is rendered from Jinja2 templates kept as files in
``pipeline/report/templates/*.html.jinja`` with autoescaping on for every template, so
metadata text (trial names, notes, operators, excitations: untrusted) always shows as
text. Pages are self-contained (inline CSS, no external URL) and sections collapse
(``<details>``); their plots are interactive (:mod:`pipeline.report.interactive`:
plotly.js from the report folder's ``assets/``, the data in the page as JSON), and a
Content-Security-Policy runs no script but those two files.
Output file names come from the trial's raw-file stem (``outcome.stem``), never from
metadata; every file is written atomically (:mod:`pipeline.io`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jinja2
import jinja2.bccache
import markupsafe
import pandas as pd

from pipeline import compare
from pipeline.compare.peaks import day_shows_piston_force
from pipeline.data import DayReportInput, LoopHealth, TrialResult
from pipeline.io import atomic_write_text, csv_text, safe_join
from pipeline.report import interactive
from pipeline.report.advantage_over_lqr import day_advantage_rows, design_study, shapley_study
from pipeline.report.flags import flag_rows, mark_rows, model_flag_rows, note_links
from pipeline.report.latex import table1_tex
from pipeline.report.law_zero import law_zero_context
from pipeline.report.layout import (
    COLUMNS,
    DECIMALS,
    format_frame,
    law_label,
    scale_label,
    table1_layout,
    table_notes,
)
from pipeline.report.margin_cost import margin_cost_rows
from pipeline.report.model_section import model_context
from pipeline.report.order_trend import order_trend_blocks
from pipeline.report.tree import tree
from pipeline.report.validation_section import validation_context
from pipeline.version import __version__

log = logging.getLogger(__name__)

TEMPLATES_DIR = Path(__file__).with_name("templates")

FEEDBACK_TEXT = {
    "ideal": "ideal feedback: the re-simulated controller saw the simulated states exactly",
    "sensor_model": "sensor-model feedback: the re-simulated controller saw the simulated "
    "states through models of the rig's sensors and signal chain",
}

ERROR_DECIMALS: dict[str, int] = {
    **{c: 3 for c in compare.ERRORS_COLUMNS if c.endswith(("_cm", "_g", "_kN"))},
    **{c: 1 for c in compare.ERRORS_COLUMNS if c.endswith("_pct")},
    **{c: 3 for c in compare.ERRORS_COLUMNS if c.startswith("J_")},
}


#: The templates of a day's pages, with those they extend and import: the ones
#: :func:`template_code` generates ahead for :func:`write_day_report`.
DAY_TEMPLATES: tuple[str, ...] = (
    "trial.html.jinja", "index.html.jinja", "base.html.jinja", "macros.html.jinja",
)  # fmt: skip

#: Templates' Python code generated ahead (:func:`template_code`): template name ->
#: (the checksum of the template text it was generated from, the code's source).
TemplateCode = Mapping[str, tuple[str, str]]


class _CodeGeneratedAhead(jinja2.BytecodeCache):
    """Jinja's bytecode-cache hook serving templates whose Python code was generated
    ahead (:func:`template_code`, on a worker while this process did other work): a
    template is then only compiled by Python here, not parsed and translated again.
    A template whose text is not the one the code was generated from (its checksum
    differs) is compiled as usual. Nothing is stored: not a cache across runs."""

    def __init__(self, code: TemplateCode) -> None:
        self.code = dict(code)

    def get_bucket(
        self, environment: jinja2.Environment, name: str, filename: str | None, source: str
    ) -> jinja2.bccache.Bucket:
        bucket = jinja2.bccache.Bucket(
            environment, self.get_cache_key(name, filename), self.get_source_checksum(source)
        )
        ahead = self.code.get(name)
        if ahead is not None and ahead[0] == bucket.checksum:
            bucket.code = compile(ahead[1], filename or name, "exec")
        return bucket

    def load_bytecode(self, bucket: jinja2.bccache.Bucket) -> None:
        """Nothing stored to load (:meth:`get_bucket` serves the generated code)."""

    def dump_bytecode(self, bucket: jinja2.bccache.Bucket) -> None:
        """Nothing is stored."""


def environment(code: TemplateCode | None = None) -> jinja2.Environment:
    """The Jinja2 environment of the report's templates (autoescape on everywhere);
    ``code``: templates' code generated ahead (:func:`template_code`), used for the
    templates whose text it was generated from."""
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATES_DIR),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        bytecode_cache=_CodeGeneratedAhead(code) if code else None,
    )
    env.filters["law_label"] = law_label
    env.filters["scale_label"] = scale_label
    env.filters["wbr"] = wbr
    return env


def template_code(names: Sequence[str] = DAY_TEMPLATES) -> dict[str, tuple[str, str]]:
    """The Python code Jinja generates for each template ``names`` (parsing and
    translating is most of what compiling a template costs), with the checksum of the
    text it was generated from (:data:`TemplateCode`): made on a worker while the day
    command's main process works, for :func:`environment` there."""
    env = environment()
    assert env.loader is not None
    out = {}
    for name in names:
        source, filename, _ = env.loader.get_source(env, name)
        checksum = jinja2.BytecodeCache().get_source_checksum(source)
        out[name] = (checksum, env.compile(source, name, filename, raw=True))
    return out


def wbr(text: str) -> markupsafe.Markup:
    """``text`` escaped, with a line-break opportunity after each ``_`` (long column
    names such as ``exp_peak_rel_disp_cm`` may then wrap in a narrow header)."""
    return markupsafe.Markup("_<wbr>").join(markupsafe.escape(str(text)).split("_"))


def check_stem(stem: str) -> str:
    """``stem`` if it is a plain file name (no folder part, not ``.``/``..``), else raise."""
    if (
        not stem
        or stem in (".", "..")
        or "/" in stem
        or "\\" in stem
        or "\x00" in stem
        or Path(stem).name != stem
    ):
        raise ValueError(f"trial stem {stem!r} is not a plain file name; refusing to write it")
    return stem


def trial_page_path(out_dir: Path, stem: str) -> Path:
    """``<out_dir>/trials/<stem>.html``, refusing anything outside ``out_dir``."""
    return safe_join(out_dir, "trials", f"{check_stem(stem)}.html")


# ------------------------------------------------------------------ loop health


def _num_text(v: float, fmt: str, unit: str = "") -> str:
    """``v`` formatted, ``–`` where NaN, ``∞`` where infinite (no crossing)."""
    f = float(v)
    if math.isnan(f):
        return "–"
    if math.isinf(f):
        return "∞" if f > 0 else "-∞"
    return f"{f:{fmt}}{unit}"


def _design_difference_text(h: LoopHealth) -> str:
    """The identified loop's gain margin minus the design's target, and in % of it."""
    d = h.design_gain_margin_difference
    if not math.isfinite(d):
        return "difference –"
    return f"{d:+.3f}, {100 * d / h.design_gain_margin:+.1f} % of the target"


def loop_health_context(h: LoopHealth | None) -> dict[str, Any] | None:
    """A trial's loop health as texts: the quiet windows (rows), the scalar rows, and
    its flags' kinds."""
    if h is None:
        return None
    windows = [
        {
            "label": {"pre_start": "before the start event",
                      "post_excitation": "after the excitation"}.get(w.label, w.label),
            "span": f"{w.t_start_s:.2f} to {w.t_end_s:.2f} s",
            "rms": _num_text(w.force_rms_N, ".1f"),
            "pct": _num_text(100.0 * w.force_rms_N / h.u_max_N, ".1f"),
            "hz": _num_text(w.dominant_hz, ".2f"),
            "sat": _num_text(100.0 * w.saturated_fraction, ".1f"),
        }
        for w in h.windows
    ]  # fmt: skip
    rows = [
        ("u_max (N)", _num_text(h.u_max_N, ".0f")),
        ("Command at ±u_max, whole record (%)", _num_text(100 * h.saturated_fraction, ".2f")),
        ("Commanded force RMS after the start (N)", _num_text(h.force_cmd_rms_N, ".1f")),
        ("Applied − commanded force RMS (N)", _num_text(h.force_rms_error_N, ".1f")),
        ("Applied force lag behind the command (ms)", _num_text(1e3 * h.force_lag_s, ".2f")),
        ("Gain margin, identified loop", _num_text(h.gain_margin, ".3f")),
        ("Phase margin (deg)", _num_text(h.phase_margin_deg, ".1f")),
        ("Gain crossover (Hz)", _num_text(h.crossover_hz, ".2f")),
        ("Critical frequency, phase −180° (Hz)", _num_text(h.critical_hz, ".2f")),
    ]  # fmt: skip
    for m in h.margins:  # both break points: GM, PM, Ms (docs/outputs.md)
        where = m.break_point.replace("_", " ")
        rows.append((
            f"At the {where}: GM / PM (deg) / Ms",
            f"{_num_text(m.gain_margin, '.2f')} at {_num_text(m.critical_hz, '.2f')} Hz / "
            f"{_num_text(m.phase_margin_deg, '.1f')} / {_num_text(m.sensitivity_peak, '.2f')} "
            f"at {_num_text(m.sensitivity_peak_hz, '.2f')} Hz",
        ))  # fmt: skip
    if math.isfinite(h.design_gain_margin):
        rows.append((
            "Designed for a gain margin of (controller record)",
            f"{h.design_gain_margin:g}; the identified loop gives "
            f"{_num_text(h.gain_margin, '.3f')} ({_design_difference_text(h)})",
        ))  # fmt: skip
    if h.margin_error:
        rows.append(("Margins not computed", h.margin_error))
    pre = h.window("pre_start")
    return {
        "windows": windows,
        "rows": rows,
        "kinds": sorted({f.kind for f in h.flags}),
        "gain_margin": _num_text(h.gain_margin, ".2f"),
        "design_margin": (
            f"{h.design_gain_margin:g} ({_design_difference_text(h)})"
            if math.isfinite(h.design_gain_margin)
            else "–"
        ),
        "phase_margin": _num_text(h.phase_margin_deg, ".1f"),
        "critical_hz": _num_text(h.critical_hz, ".2f"),
        "pre_rms": _num_text(pre.force_rms_N, ".0f") if pre else "–",
        "pre_pct": _num_text(100.0 * pre.force_rms_N / h.u_max_N, ".1f") if pre else "–",
        "pre_hz": _num_text(pre.dominant_hz, ".2f") if pre else "–",
        "sat": _num_text(100 * h.saturated_fraction, ".2f"),
        "lag_ms": _num_text(1e3 * h.force_lag_s, ".2f"),
    }


# ------------------------------------------------------------------ trials


#: Page titles of trials that are not earthquake tests (their law is ``none``, but an
#: actuator identification drives the actuator open loop: "Without control" misleads).
KIND_TITLES: dict[str, str] = {
    "identification": "System identification (actuator locked)",
    "actuator_identification": "Actuator identification (open-loop test command)",
}


def _floors(floors: tuple[int, ...]) -> str:
    return ("floor " if len(floors) == 1 else "floors ") + ", ".join(str(f) for f in floors)


def _layout_rows(r: TrialResult) -> list[tuple[str, str]]:
    """The trial's sensor layout where it is not the full one: floors without a
    displacement transducer (docs/sensor-layouts.md), no analog velocity channels."""
    k = r.kinematics
    if k is None:
        return []
    rows = []
    if k.floors_without_displacement:
        how = (
            "estimated by the Kalman filter through the identified model"
            if k.model_estimated_floors
            else "not estimated (no identified model)"
        )
        rows.append(
            (
                "No displacement transducer",
                f"{_floors(k.floors_without_displacement)}: displacement and velocity {how}",
            )
        )
    if "analog" not in k.velocity_estimates_m_s:
        rows.append(
            ("Analog velocity channels", "not recorded on every floor (no analog estimate)")
        )
    return rows


def trial_context(r: TrialResult) -> dict[str, Any]:
    """Metadata of one trial for the templates (texts; escaped by the templates)."""
    m, c = r.meta, r.controller
    order = c.order if c is not None else None
    law = m.control_law if m is not None else r.outcome.law
    meta_rows: list[tuple[str, str]] = [
        ("Trial id", m.trial_id if m else r.outcome.trial_id),
        ("Raw file", r.outcome.file),
        ("Status", r.outcome.status),
        ("Kind", m.kind if m else r.outcome.kind),
        ("Control law", law_label(law, order)),
    ]
    if m is not None:
        meta_rows += [
            ("Name", m.name),
            ("Excitation", m.excitation),
            ("Excitation source", m.excitation_source),
            ("Excitation scale", f"{m.excitation_scale:g} ({scale_label(m.excitation_scale)})"),
            ("Started at", m.started_at),
            ("Operator", m.operator),
            ("Notes", m.notes),
        ]
        meta_rows += [(f"Trial {k}", str(v)) for k, v in m.extra.items()]
    if c is not None:
        meta_rows += [
            ("Controller rate (Hz)", f"{c.sample_rate_hz:g}"),
            ("Controller delay (samples)", str(c.delay_samples)),
            ("u_max (kN)", f"{c.u_max_N / 1000.0:.3f}"),
        ]
        if c.alpha is not None:
            meta_rows.append(("alpha", f"{c.alpha:.6g}"))
        meta_rows += [(f"Controller {k}", str(v)) for k, v in c.extra.items()]
    if r.simulation is not None:
        meta_rows.append(("Re-simulation feedback", r.simulation.feedback))
    meta_rows += _layout_rows(r)
    kind = m.kind if m else r.outcome.kind
    return {
        "stem": r.outcome.stem,
        "title": KIND_TITLES.get(kind, law_label(law, order)),
        "trial_id": m.trial_id if m else r.outcome.trial_id,
        "name": m.name if m else "",
        "law": law,
        "law_label": law_label(law, order),
        "status": r.outcome.status,
        "error": r.outcome.error,
        "flags": r.flags.texts(),
        "meta_rows": meta_rows,
        "file": r.outcome.file,
        "loop_health": loop_health_context(r.loop_health),
    }


def _frame_context(df: pd.DataFrame, decimals: dict[str, int]) -> dict[str, Any]:
    return {"columns": list(df.columns), "rows": format_frame(df, decimals)}


#: Columns a trial's page leaves out of its tables (they are in its metadata; the
#: intervals of the simulated values are in Table 1 and ``table1.csv``).
TRIAL_PAGE_DROP: tuple[str, ...] = (
    "excitation", "excitation_scale", "stem", "name", "trial_id", "kind", "law", "order",
    *compare.TABLE1_INTERVAL_COLUMNS,
)  # fmt: skip
#: Columns the index's experiment-versus-simulation table leaves out (the RMS values
#: and the trial's kind and law are in ``errors.csv`` and on the trial's page).
INDEX_ERRORS_DROP: tuple[str, ...] = (
    "stem", "kind", "exp_rms_rel_disp_cm", "sim_rms_rel_disp_cm",
    "exp_rms_abs_acc_g", "sim_rms_abs_acc_g",
)  # fmt: skip

PEAK_DECIMALS: dict[str, int] = {**DECIMALS, "rms_rel_disp_cm": 3, "rms_abs_acc_g": 3,
                                 "rms_control_force_kN": 3, "excitation_scale": 3}  # fmt: skip


#: The columns of the day page's benchmark-criteria tables (one table per record).
CRITERIA_PAGE_COLUMNS: tuple[str, ...] = (
    "trial_id", "law", "order", "source", "normalisation", "force_matched_to",
    *(name for name, _ in compare.CRITERIA),
)  # fmt: skip


def criteria_blocks(criteria: pd.DataFrame) -> list[dict[str, Any]]:
    """The benchmark criteria (``criteria.csv``) as the day page shows them: one table
    per (record, scale), ``{"record": text, "frame": ...}``; 3 decimals, 4 for the
    force and power criteria (of the order of 0.01 and 0.001)."""
    decimals = {name: 4 if name in ("J5", "J6", "J9", "J10") else 3 for name, _ in compare.CRITERIA}
    blocks = []
    for (record, scale), rows in criteria.groupby(["excitation", "excitation_scale"], sort=False):
        label = f"{record} x {scale:g}" if scale != 1 else str(record)
        frame = rows[list(CRITERIA_PAGE_COLUMNS)].astype({"order": "object"})
        blocks.append({"record": label, "frame": _frame_context(frame, decimals)})
    return blocks


# ------------------------------------------------------------------ writer


def _write_tables(out_dir: Path, texts: Mapping[str, str]) -> list[Path]:
    """Each ``{file name: text}`` written atomically into ``out_dir``, in order."""
    paths = []
    for name, text in texts.items():
        path = out_dir / name
        atomic_write_text(path, text)
        paths.append(path)
    return paths


@dataclass(frozen=True)
class FigureJob:
    """What one trial page's figures need: the trial, its reference and the control floor."""

    result: TrialResult
    reference: TrialResult | None
    control_floor: int


def figure_jobs(day: DayReportInput) -> list[FigureJob]:
    """One :class:`FigureJob` per trial of the day."""
    control_floor = day.model.control_floor if day.model is not None else 1
    return [
        FigureJob(r, compare.find_reference(day, r) if r.meta is not None else None, control_floor)
        for r in day.trials
    ]


#: A trial page's plots (HTML blocks of :func:`interactive.plot_block`): the histories,
#: the FRF plots (``label``, ``plot``), the loop's Bode/Nyquist plot.
TrialFigures = tuple[markupsafe.Markup | None, list[dict[str, Any]], markupsafe.Markup | None]


def render_trial_figures(job: FigureJob) -> TrialFigures:
    """A trial page's interactive plots: the Fig. 4-style histories, the FRF plots
    and the identified loop's Bode and Nyquist plot (controlled trials)."""
    r, ref = job.result, job.reference
    figure = None
    if r.kinematics is not None:
        spec = interactive.time_histories_figure(
            r.kinematics,
            r.simulation,
            ref.kinematics if ref is not None else None,
            n_stories=r.kinematics.n_stories,
            control_floor=job.control_floor,
            ref_label=ref.outcome.stem if ref is not None else "",
        )
        figure = interactive.plot_block(spec, "plot-histories", "time")
    frfs = [
        {
            "label": f.label,
            "plot": interactive.plot_block(
                interactive.frf_figure(f), f"plot-frf-{k + 1}", "frequency"
            ),
        }
        for k, f in enumerate(r.frf)
    ]
    health = r.loop_health
    loop = None
    if health is not None:
        loop = interactive.plot_block(interactive.loop_figure(health), "plot-loop", "frequency")
    return figure, frfs, loop


def _figures_of(job: FigureJob, plots: bool) -> TrialFigures:
    """A trial page's figures: none with ``plots`` off."""
    return render_trial_figures(job) if plots else (None, [], None)


@dataclass(frozen=True)
class _StemRows:
    """A day table's rows as a trial page shows them, by the trial's stem: texts
    (:func:`~pipeline.report.layout.format_frame`, the same texts row by row as of each
    trial's rows alone), without the columns of :data:`TRIAL_PAGE_DROP` (the page shows
    its metadata above the tables: no need to repeat it per row)."""

    columns: list[str]
    rows: dict[str, list[list[str]]]

    @classmethod
    def of(cls, df: pd.DataFrame, decimals: dict[str, int]) -> _StemRows:
        """``df``'s rows by its ``stem`` column, in order."""
        shown = df[[c for c in df.columns if c not in TRIAL_PAGE_DROP and c != "stem"]]
        rows: dict[str, list[list[str]]] = {}
        for stem, row in zip(df["stem"].tolist(), format_frame(shown, decimals), strict=True):
            rows.setdefault(stem, []).append(row)
        return cls(list(shown.columns), rows)

    def context(self, stem: str) -> dict[str, Any]:
        """The rows of ``stem`` as :func:`_frame_context` gives them."""
        return {"columns": self.columns, "rows": self.rows.get(stem, [])}


@dataclass(frozen=True)
class _TrialPages:
    """What every trial page of a day shares: the template, the common texts, the
    day's peaks and errors (as texts, by stem), the marks and trial ids."""

    page: jinja2.Template
    common: Mapping[str, Any]
    peaks: _StemRows
    errors: _StemRows
    marks: Mapping[Any, Any]
    stem_ids: Mapping[str, str]

    def write(
        self, out_dir: Path, job: FigureJob, ctx: dict[str, Any], figures: TrialFigures
    ) -> tuple[Path, bool]:
        """Write one trial's page; returns its path and whether it has plots."""
        r, ref = job.result, job.reference
        stem = r.outcome.stem
        figure, frfs, loop_figure = figures
        ctx["reference"] = (
            {"stem": ref.outcome.stem, "label": trial_context(ref)["trial_id"]} if ref else None
        )
        ctx["flag_rows"] = flag_rows(r, self.marks, self.stem_ids)
        ctx["mark_rows"] = mark_rows(r, self.marks, self.stem_ids)
        has_plots = bool(figure or frfs or loop_figure)
        html = self.page.render(
            **self.common,
            trial=ctx,
            peaks=self.peaks.context(stem),
            errors=self.errors.context(stem),
            figure=figure,
            frfs=frfs,
            loop_figure=loop_figure,
            scripts=interactive.script_tags("../") if has_plots else None,
        )
        path = trial_page_path(out_dir, stem)
        atomic_write_text(path, html)
        return path, has_plots


def _check_stems(day: DayReportInput) -> None:
    """``ValueError`` if a trial's stem is not a plain file name, or two trials share one."""
    stems = [r.outcome.stem for r in day.trials]
    for s in stems:
        check_stem(s)
    dupes = sorted({s for s in stems if stems.count(s) > 1})
    if dupes:
        raise ValueError(f"trials share the stem(s) {dupes}: each needs its own page")


def write_day_report(
    out_dir: Path,
    day: DayReportInput,
    *,
    plots: bool = True,
    templates: TemplateCode | None = None,
) -> list[Path]:
    """Write the day's report into ``out_dir``; ``ValueError`` if a trial's stem is not a
    plain file name, or two trials share a stem.

    Parameters
    ----------
    out_dir
        The output folder (created if needed), e.g. ``reports/<day>``.
    day
        The processed day.
    plots
        Draw the pages' plots (``[report] plots``); ``False`` writes the pages without
        them (the tables and flags are all there).
    templates
        The templates' code generated ahead (:func:`template_code`), if it was; else
        the templates are compiled here.

    Returns
    -------
    list of pathlib.Path
        The files written: ``table1.csv``, ``table1.tex``, ``margin_over_lqr.csv``,
        ``order_trend.csv``, the plotting scripts ``assets/*.js`` (with ``plots``),
        ``trials/<stem>.html`` per trial, ``criteria.csv``, ``index.html`` (last).
    """
    out_dir = Path(out_dir)
    _check_stems(day)
    out_dir.mkdir(parents=True, exist_ok=True)
    env = environment(templates)
    control_floor = day.model.control_floor if day.model is not None else 1

    t1 = compare.table1(day)
    piston = day_shows_piston_force(day)
    peaks = compare.peaks_table(day)
    errs = compare.errors_table(day)
    marks = compare.with_sign_marks(compare.table1_marks(day), day)
    stem_ids = {r.outcome.stem: trial_context(r)["trial_id"] for r in day.trials}
    group_marks = compare.repeat_marks(marks, compare.table1_groups(day))
    blocks = table1_layout(t1, control_floor, group_marks, stem_ids)
    notes = table_notes(blocks)
    trend = compare.day_order_trend(day)
    written: list[Path] = []

    written += _write_tables(out_dir, {"table1.csv": csv_text(t1),
                                       "table1.tex": table1_tex(blocks, day.day, piston),
                                       "margin_over_lqr.csv":
                                           csv_text(compare.day_law_advantage(day)),
                                       "order_trend.csv": csv_text(trend)})  # fmt: skip

    feedback = str(day.settings.get("feedback", "unknown"))
    common = {
        "day": day.day,
        "version": __version__,
        "feedback": feedback,
        "feedback_text": FEEDBACK_TEXT.get(feedback, "not recorded"),
    }
    trials = [trial_context(r) for r in day.trials]
    index_err_cols = [c for c in errs.columns if c not in INDEX_ERRORS_DROP]
    pages = _TrialPages(env.get_template("trial.html.jinja"), common,
                        _StemRows.of(peaks, PEAK_DECIMALS), _StemRows.of(errs, ERROR_DECIMALS),
                        marks, stem_ids)  # fmt: skip
    drawn = False
    for job, ctx in zip(figure_jobs(day), trials, strict=True):
        path, has_plots = pages.write(out_dir, job, ctx, _figures_of(job, plots))
        written.append(path)
        drawn |= has_plots

    # the tables that simulate, after the trial pages: their simulations may have been
    # started on the day command's workers (compare.start_equal_rms, start_margin_cost)
    criteria = compare.benchmark_criteria(day)
    written += _write_tables(out_dir, {"criteria.csv": csv_text(criteria)})
    model = model_context(day.model, compare.propagated_uncertainty(day), plots=plots)
    index = env.get_template("index.html.jinja").render(
        **common,
        blocks=blocks,
        notes=notes,
        note_links=note_links(notes, day.trials),
        model_flags=model_flag_rows(day.model),
        columns=COLUMNS,
        control_floor=control_floor,
        piston_force=piston,
        trials=trials,
        loop_trials=[t for t in trials if t["loop_health"] is not None],
        advantage_rows=day_advantage_rows(compare.day_law_advantage(day)),
        law_zero=law_zero_context(day),
        repeats=bool((t1["n_runs"] > 1).any()) if len(t1) else False,
        order_trend=order_trend_blocks(
            t1,
            {t["stem"]: t["loop_health"]["gain_margin"] for t in trials if t["loop_health"]},
            trend,
        ),
        margin_cost=margin_cost_rows(day),
        design_study=design_study(),
        shapley_study=shapley_study(),
        failed=[t for t in trials if t["status"] != "processed"],
        model=model,
        validation=tree(day.validation) if day.validation else None,
        validation_summary=validation_context(day.validation),
        provenance=tree(day.provenance) if day.provenance else None,
        errors=_frame_context(errs[index_err_cols], ERROR_DECIMALS),
        criteria=criteria_blocks(criteria),
        criteria_names=compare.CRITERIA,
        settings=tree(dict(day.settings)) if day.settings else None,
        scripts=interactive.script_tags() if model and model["residual_figure"] else None,
    )
    if drawn or (model and model["residual_figure"]):
        written[:0] = interactive.write_assets(out_dir)  # before the pages that load them
    index_path = out_dir / "index.html"
    atomic_write_text(index_path, index)
    written.append(index_path)
    log.info("wrote the report of %s: %d files in %s", day.day, len(written), out_dir)
    return written
