"""Rerun recordings (``.rrd``, rerun-sdk 0.41) of a trial and of a whole day.

Open one with ``rerun reports/<day>/trials/<stem>.rrd``; the saved blueprint lays the
views out. Every recording uses an explicit :class:`rerun.RecordingStream` (application
id ``shaketable``), one timeline ``time`` (a duration in seconds, zero at the trial's
start event; pre-start samples have negative times), and sends whole signals with
``send_columns`` (no per-sample logging).

Entity paths of a trial recording (``write_trial_rrd``), ``i`` = 1..n_stories:

* ``/exp/floor<i>/rel_disp_cm``, ``/sim/floor<i>/rel_disp_cm`` - relative
  displacement (cm), experiment (reconstructed kinematics) and re-simulation;
* ``/exp/floor<i>/abs_acc_g``, ``/sim/floor<i>/abs_acc_g`` - absolute acceleration (g);
* ``/exp/control_force_kN``, ``/sim/control_force_kN`` - control force on the control
  floor (kN), the one the tables show (:func:`pipeline.data.shown_control_force_N`: the
  piston's ``k_h x_a`` under the paper's command formulation, its series so named);
* ``/exp/base_acc_g`` - the measured table (base) acceleration (g);
* ``/structure/base`` - the table, a static box;
* ``/structure/floor<i>`` - floor ``i`` as a box at height ``i * story_height_m``,
  displaced horizontally (x) by ``exaggeration`` times the measured relative
  displacement, decimated to ``structure_rate_hz`` (default 50 Hz);
* ``/structure/columns`` - the four corner columns as line strips through the floors;
* ``/structure/tendon_force`` - the applied tendon force as an arrow from the tendons' base
  anchor towards floor 1, its length ``|force| / max|force|`` times the tendon length
  (pointing back when the force is negative);
* ``/description`` - a text document stating the exaggeration and these conventions;
* ``/flags/log`` - the trial's quality flags as a text log (level ``WARN``), each entry
  at its flag's start time (``t = 0`` for a flag without a time span);
* ``/flags/marks/<panel>/<j>`` - the span of flag ``j`` (1-based, the trial page's
  order) drawn on the panel of the channel it concerns: a thick orange line at the
  panel's peak level over the flag's span only (no samples elsewhere). Panels:
  ``floor<i>/rel_disp_cm``, ``floor<i>/abs_acc_g``, ``control_force_kN`` and ``base``
  (the table's acceleration); see :func:`flag_panels`.

Series without a simulation (a trial not re-simulated) are simply absent. A series of
more than :data:`~pipeline.report.decimate.RRD_MAX_POINTS` samples (a long run) is sent
as its min/max envelope (:func:`~pipeline.report.decimate.minmax_envelope`; every
bin's peak at its own time; docs/long-runs.md).

A day recording (``write_day_rrd``) holds each trial's top-floor relative displacement
under ``/trials/<stem>/exp/floor<n>/rel_disp_cm`` and ``/trials/<stem>/sim/...``
(``<stem>`` the raw file's stem, escaped as an entity-path part), and its control force
under ``/trials/<stem>/exp/control_force_kN``, all on the same ``time`` timeline (time
in trial), with one plot per excitation block.

Files are written as every output is (:func:`pipeline.io.atomic_target`): recorded to
a temporary file in the target's folder, which is fsync-ed and then replaces the target.
"""

from __future__ import annotations

import contextlib
import logging
import math
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pipeline.data import (
    G_M_S2,
    DayReportInput,
    FlagKind,
    Kinematics,
    QualityFlag,
    SimulationResult,
    TrialResult,
    shown_control_force_N,
)
from pipeline.io import atomic_target
from pipeline.report.decimate import minmax_envelope
from pipeline.report.layout import block_title, law_label

log = logging.getLogger(__name__)

APPLICATION_ID = "shaketable"
TIMELINE = "time"

#: Drawing of the structure (display only, not the rig's dimensions): floor plan
#: half-sizes (m) and slab half-thickness, tendon angle from the horizontal.
FLOOR_HALF_X_M = 0.6
FLOOR_HALF_Y_M = 0.45
SLAB_HALF_Z_M = 0.02
TENDON_ANGLE_DEG = 36.0

EXP_COLOR = (30, 30, 30)
FLAG_COLOR = (240, 140, 0)
SIM_COLOR = (220, 40, 40)
FLOOR_COLOR = (70, 110, 200)
COLUMN_COLOR = (120, 120, 120)
TENDON_COLOR = (230, 140, 20)


def _time(t_s: np.ndarray) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=np.asarray(t_s, dtype=np.float64))


def _f64(a: np.ndarray) -> np.ndarray:
    """A held signal (single precision, :data:`~pipeline.data.SAMPLE_DTYPE`) in float64,
    to be scaled to its plotted unit in double (the values of the Parquet column times
    the factor)."""
    return np.asarray(a, dtype=np.float64)


def _series_style(rec: rr.RecordingStream, path: str, name: str, color: Sequence[int]) -> None:
    rec.log(path, rr.SeriesLines(colors=[list(color)], names=[name], widths=[1.5]), static=True)


def _send_scalars(rec: rr.RecordingStream, path: str, t_s: np.ndarray, values: np.ndarray) -> None:
    """One series; longer than :data:`~pipeline.report.decimate.RRD_MAX_POINTS` samples,
    as its min/max envelope (a long run stays a readable recording)."""
    t_s, values = minmax_envelope(t_s, values)
    rec.send_columns(
        path,
        indexes=[_time(t_s)],
        columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)),
    )


def _send_source(
    rec: rr.RecordingStream, source: str, obj: Kinematics | SimulationResult, n_stories: int
) -> None:
    label = "experiment" if source == "exp" else "simulation"
    color = EXP_COLOR if source == "exp" else SIM_COLOR
    for i in range(n_stories):
        floor = i + 1
        p = f"/{source}/floor{floor}/rel_disp_cm"
        _series_style(rec, p, f"{label} floor {floor}", color)
        _send_scalars(rec, p, obj.t_s, _f64(obj.rel_disp_m[:, i]) * 100.0)
        p = f"/{source}/floor{floor}/abs_acc_g"
        _series_style(rec, p, f"{label} floor {floor}", color)
        _send_scalars(rec, p, obj.t_s, _f64(obj.abs_acc_m_s2[:, i]) / G_M_S2)
    p = f"/{source}/control_force_kN"
    what = "control force" if obj.piston_force_N is None else "piston force k_h x_a"
    _series_style(rec, p, f"{label} {what}", color)
    _send_scalars(rec, p, obj.t_s, _f64(shown_control_force_N(obj)) / 1000.0)


def decimation_step(t_s: np.ndarray, rate_hz: float) -> int:
    """Every how many samples to keep to bring ``t_s`` down to about ``rate_hz``."""
    if t_s.size < 2:
        return 1
    fs = 1.0 / float(np.median(np.diff(t_s)))
    return max(1, round(fs / rate_hz))


#: Time rows of the 3D structure sent per ``send_columns`` call: a long run's structure
#: is built and encoded a block at a time (its corner strips alone are 35 MB on 60 min
#: at 50 Hz; docs/long-runs.md), the recording the same rows.
STRUCTURE_BLOCK_ROWS = 16_384


def _send_structure(
    rec: rr.RecordingStream,
    k: Kinematics,
    exaggeration: float,
    n_stories: int,
    story_height_m: float,
    rate_hz: float,
    control_floor: int = 1,
) -> int:
    """The 3D structure, decimated; returns the number of time rows sent. The tendon
    arrow runs from its base anchor to the near edge of ``control_floor``."""
    step = decimation_step(k.t_s, rate_hz)
    t = k.t_s[::step]
    x = np.nan_to_num(_f64(k.rel_disp_m[::step, :n_stories]), nan=0.0) * exaggeration  # (m, n)
    f_kn = np.nan_to_num(_f64(k.control_force_N[::step]), nan=0.0) / 1000.0
    peak = float(np.max(np.abs(f_kn))) if f_kn.size else 0.0
    rec.log("/structure", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        "/structure/base",
        rr.Boxes3D(
            centers=[[0.0, 0.0, -SLAB_HALF_Z_M]],
            half_sizes=[[FLOOR_HALF_X_M * 1.3, FLOOR_HALF_Y_M * 1.3, SLAB_HALF_Z_M]],
            colors=[[90, 90, 90]],
            fill_mode="solid",
        ),
        static=True,
    )
    for i in range(n_stories):
        rec.log(
            f"/structure/floor{i + 1}",
            rr.Boxes3D(
                half_sizes=[[FLOOR_HALF_X_M, FLOOR_HALF_Y_M, SLAB_HALF_Z_M]],
                colors=[list(FLOOR_COLOR)],
                fill_mode="solid",
                labels=[f"floor {i + 1}"],
            ),
            static=True,
        )
    rec.log(
        "/structure/columns",
        rr.LineStrips3D.from_fields(colors=[list(COLUMN_COLOR)], radii=[0.01]),
        static=True,
    )
    rec.log(
        "/structure/tendon_force",
        rr.Arrows3D.from_fields(colors=[list(TENDON_COLOR)], radii=[0.015]),
        static=True,
    )
    for a in range(0, t.size, STRUCTURE_BLOCK_ROWS):
        sl = slice(a, a + STRUCTURE_BLOCK_ROWS)
        _send_structure_rows(rec, t[sl], x[sl], f_kn[sl], peak, n_stories, story_height_m,
                             control_floor)  # fmt: skip
    return int(t.size)


def _send_structure_rows(
    rec: rr.RecordingStream,
    t: np.ndarray,
    x: np.ndarray,
    f_kn: np.ndarray,
    peak_kn: float,
    n_stories: int,
    story_height_m: float,
    control_floor: int,
) -> None:
    """One block of the structure's time rows: the floors' centres, the columns' corner
    strips and the tendon arrow (``x``: the floors' drawn displacements, ``(m, n)``;
    ``f_kn``: the force, its length scaled to ``peak_kn``)."""
    n_t = t.size
    tcol = [_time(t)]
    for i in range(n_stories):
        centers = np.zeros((n_t, 3))
        centers[:, 0] = x[:, i]
        centers[:, 2] = (i + 1) * story_height_m
        rec.send_columns(
            f"/structure/floor{i + 1}", indexes=tcol, columns=rr.Boxes3D.columns(centers=centers)
        )

    # columns: 4 corner strips per time row, each through base + every floor
    corners = [(sx * FLOOR_HALF_X_M, sy * FLOOR_HALF_Y_M) for sx in (-1, 1) for sy in (-1, 1)]
    z = np.arange(n_stories + 1) * story_height_m
    xs = np.concatenate([np.zeros((n_t, 1)), x], axis=1)  # (n_t, n+1)
    strips = np.empty((n_t, 4, n_stories + 1, 3), dtype=np.float32)  # stored as float32
    for c, (cx, cy) in enumerate(corners):
        strips[:, c, :, 0] = xs + cx
        strips[:, c, :, 1] = cy
        strips[:, c, :, 2] = z[None, :]
    rec.send_columns(
        "/structure/columns",
        indexes=tcol,
        # a 3D array takes the SDK's pure-numpy path (a list of strips is ~10x slower)
        columns=rr.LineStrips3D.columns(strips=strips.reshape(n_t * 4, n_stories + 1, 3)).partition(
            [4] * n_t
        ),
    )

    # tendon force arrow: from the base anchor towards the control floor's near edge
    h = min(max(control_floor, 1), n_stories) * story_height_m
    anchor = np.array([-FLOOR_HALF_X_M - h / math.tan(math.radians(TENDON_ANGLE_DEG)),
                       0.0, 0.0])  # fmt: skip
    target = np.zeros((n_t, 3))
    target[:, 0] = x[:, min(max(control_floor, 1), n_stories) - 1] - FLOOR_HALF_X_M
    target[:, 2] = h
    d = target - anchor  # the tendon, base anchor to the control floor
    scale = (f_kn / peak_kn)[:, None] if peak_kn > 0 else np.zeros((n_t, 1))
    rec.send_columns(
        "/structure/tendon_force",
        indexes=tcol,
        columns=rr.Arrows3D.columns(vectors=d * scale, origins=np.tile(anchor, (n_t, 1))),
    )


def trial_blueprint(
    n_stories: int,
    exaggeration: float,
    has_sim: bool,
    marks: Mapping[str, Sequence[str]] | None = None,
) -> rrb.Blueprint:
    """The trial recording's layout: the 3D structure, the force, the table's
    acceleration and the flags' text log on the left, per-floor displacement and
    acceleration (experiment against simulation) on the right; ``marks`` (panel ->
    flag-span entities, :func:`flag_panels`) adds each flag's span to its panel."""
    marks = marks or {}
    sources = ("exp", "sim") if has_sim else ("exp",)
    plots: list[rrb.TimeSeriesView] = []
    for floor in range(n_stories, 0, -1):  # top floor first, as the building stands
        for q, title in (("rel_disp_cm", "relative displacement (cm)"),
                         ("abs_acc_g", "absolute acceleration (g)")):  # fmt: skip
            plots.append(
                rrb.TimeSeriesView(
                    name=f"Floor {floor} {title}",
                    origin="/",
                    contents=[f"/{s}/floor{floor}/{q}" for s in sources]
                    + list(marks.get(f"floor{floor}/{q}", ())),
                )
            )
    structure = rrb.Spatial3DView(
        name=f"Structure (displacement × {exaggeration:g})", origin="/structure"
    )
    force = rrb.TimeSeriesView(
        name="Control force (kN)",
        origin="/",
        contents=[f"/{s}/control_force_kN" for s in sources]
        + list(marks.get("control_force_kN", ())),
    )
    base = rrb.TimeSeriesView(
        name="Table acceleration (g)",
        origin="/",
        contents=["/exp/base_acc_g", *marks.get("base", ())],
    )
    log_view = rrb.TextLogView(origin="/flags", name="Quality flags")
    left = rrb.Vertical(
        structure,
        force,
        base,
        rrb.Tabs(log_view, rrb.TextDocumentView(origin="/description", name="About")),
        row_shares=[3, 2, 1, 1],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, rrb.Grid(*plots, grid_columns=2), column_shares=[2, 3]),
        collapse_panels=True,
    )


# ------------------------------------------------------------------------- flags

_DAQ_PANEL = re.compile(r"^/daq/(?:floor(\d+)_(disp|acc)|(base)_(?:disp|acc)|tendon\d+_force)$")
_SIM_PANEL = re.compile(r"^/sim/(?:floor(\d+)/(rel_disp_cm|abs_acc_g)|control_force_kN)$")
#: Trial-wide kinds drawn on the control force's panel (the loop's health).
_FORCE_KINDS = frozenset({FlagKind.LIMIT_CYCLE, FlagKind.LOW_MARGIN, FlagKind.UNSTABLE_LOOP})


def flag_panels(flag: QualityFlag, n_stories: int) -> tuple[str, ...]:
    """The panels (``floor<i>/rel_disp_cm``, ``floor<i>/abs_acc_g``,
    ``control_force_kN``, ``base``) of the channel a flag concerns: a floor's
    displacement transducer or accelerometer, the table's sensors, the load cells; a
    simulated signal's own panel; both sensors of the place for ``sensor_consistency``;
    the control force for ``limit_cycle``, ``unstable_loop`` and ``low_margin``; none
    otherwise."""
    if flag.kind in _FORCE_KINDS:
        return ("control_force_kN",)
    topic = flag.topic or ""
    out: list[str] = []
    m = _DAQ_PANEL.match(topic)
    if m:
        if m.group(3):
            out.append("base")
        elif m.group(1):
            q = {"disp": "rel_disp_cm", "acc": "abs_acc_g"}[m.group(2)]
            out.append(f"floor{m.group(1)}/{q}")
            if flag.kind == FlagKind.SENSOR_CONSISTENCY:
                out.append(f"floor{m.group(1)}/rel_disp_cm")
        else:
            out.append("control_force_kN")
    m = _SIM_PANEL.match(topic)
    if m:
        out.append(f"floor{m.group(1)}/{m.group(2)}" if m.group(1) else "control_force_kN")
    return tuple(p for p in dict.fromkeys(out) if not p.startswith("floor") or
                 int(p[5:].split("/")[0]) <= n_stories)  # fmt: skip


def _panel_signal(k: Kinematics, panel: str) -> np.ndarray:
    """The experiment's signal shown on a panel (its plotted units)."""
    if panel == "base":
        return np.asarray(k.base_acc_m_s2, float) / G_M_S2
    if panel == "control_force_kN":
        return np.asarray(shown_control_force_N(k), float) / 1000.0
    floor, q = panel[5:].split("/")
    i = int(floor) - 1
    if q == "rel_disp_cm":
        return np.asarray(k.rel_disp_m[:, i], float) * 100.0
    return np.asarray(k.abs_acc_m_s2[:, i], float) / G_M_S2


@dataclass(frozen=True)
class _FlagSpan:
    """One flag's span drawn on one panel."""

    path: str
    panel: str
    name: str
    t_s: np.ndarray
    level: float


def _flag_spans(result: TrialResult, n_stories: int) -> list[_FlagSpan]:
    """The span marks of a trial's flags (:func:`flag_panels`), at 1.05 times the
    panel's experiment peak, on the experiment's samples inside the span."""
    k = result.kinematics
    assert k is not None
    t = np.asarray(k.t_s, float)
    out = []
    for j, f in enumerate(result.flags, start=1):
        if f.t_start_s is None or f.t_end_s is None:
            continue
        inside = (t >= f.t_start_s) & (t <= f.t_end_s)
        if not inside.any():  # a span shorter than a sample: its nearest one
            inside[int(np.argmin(np.abs(t - f.t_start_s)))] = True
        for panel in flag_panels(f, n_stories):
            v = _panel_signal(k, panel)
            level = float(np.nanmax(np.abs(v))) if np.any(np.isfinite(v)) else 1.0
            path = f"/flags/marks/{panel}/{j}"
            out.append(_FlagSpan(path, panel, f"flag {j}: {f.kind}", t[inside], 1.05 * level))
    return out


def _send_flags(rec: rr.RecordingStream, result: TrialResult, spans: Sequence[_FlagSpan]) -> None:
    """The flags' text log (each at its start, ``t = 0`` without one) and span marks."""
    flags = result.flags
    if flags:
        t_log = np.array([f.t_start_s if f.t_start_s is not None else 0.0 for f in flags])
        order = np.argsort(t_log, kind="stable")
        rec.send_columns(
            "/flags/log",
            indexes=[_time(t_log[order])],
            columns=rr.TextLog.columns(
                text=[f"[{j + 1}] {flags[j]}" for j in order], level=["WARN"] * len(flags)
            ),
        )
    for sp in spans:
        style = rr.SeriesLines(colors=[list(FLAG_COLOR)], names=[sp.name], widths=[4.0])
        rec.log(sp.path, style, static=True)
        _send_scalars(rec, sp.path, sp.t_s, np.full(sp.t_s.size, sp.level))


def _span_panels(spans: Sequence[_FlagSpan]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for sp in spans:
        out.setdefault(sp.panel, []).append(sp.path)
    return out


@contextlib.contextmanager
def _saved_to(
    rec: rr.RecordingStream, path: Path, blueprint: rrb.Blueprint, name: str
) -> Iterator[None]:
    """``rec`` saved, with ``blueprint`` and the recording name ``name``, to a temporary
    file beside ``path`` while the block logs to it; then flushed, disconnected, and
    fsync-ed and renamed to ``path`` as every output is (:func:`pipeline.io.atomic_target`).
    On an error the stream is disconnected and the temporary file removed: ``path`` is
    untouched."""
    with atomic_target(path) as tmp:
        try:
            rec.save(tmp, default_blueprint=blueprint)
            rec.send_recording_name(name)
            yield
            rec.flush()
        finally:
            rec.disconnect()


def write_trial_rrd(
    path: Path,
    result: TrialResult,
    exaggeration: float,
    n_stories: int,
    story_height_m: float = 0.76,
    *,
    structure_rate_hz: float = 50.0,
    control_floor: int = 1,
) -> Path:
    """Write one trial's Rerun recording, with its blueprint, to ``path``.

    Parameters
    ----------
    path
        The ``.rrd`` file, e.g. ``reports/<day>/trials/<stem>.rrd``; its folder must exist.
    result
        The trial; it needs kinematics (a simulation is optional).
    exaggeration
        Factor on the measured displacement in the 3D view (> 0), stated in the
        view's name and in ``/description``.
    n_stories
        Number of stories drawn and plotted (at most the kinematics' floors).
    story_height_m
        Drawn story height (display only).
    structure_rate_hz
        Rate the 3D structure is decimated to.
    control_floor
        The floor the tendons pull on (the ``rig`` record's, 1-based): the force arrow's end.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        If the trial has no kinematics or a parameter is out of range.
    """
    path = Path(path)
    stem = result.outcome.stem
    k, s = result.kinematics, result.simulation
    if k is None:
        raise ValueError(f"trial {stem!r} has no kinematics: nothing to record in {path}")
    if not exaggeration > 0:
        raise ValueError(f"exaggeration must be > 0, got {exaggeration}")
    if not story_height_m > 0:
        raise ValueError(f"story_height_m must be > 0, got {story_height_m}")
    if not 1 <= n_stories <= k.n_stories:
        raise ValueError(
            f"n_stories={n_stories} for trial {stem!r}, whose kinematics have {k.n_stories} floors"
        )
    if s is not None and s.rel_disp_m.shape[1] < n_stories:
        raise ValueError(
            f"n_stories={n_stories} for trial {stem!r}, whose simulation has "
            f"{s.rel_disp_m.shape[1]} floors"
        )
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=stem)
    spans = _flag_spans(result, n_stories)
    blueprint = trial_blueprint(n_stories, exaggeration, s is not None, _span_panels(spans))
    title = stem if result.meta is None else f"{result.meta.trial_id} {stem}"
    with _saved_to(rec, path, blueprint, title):
        rec.log(
            "/description",
            rr.TextDocument(
                f"Trial {stem}. Floors move by {exaggeration:g} x the measured relative "
                f"displacement (drawn story height {story_height_m:g} m); the arrow is the "
                "control force, its length scaled to the peak force. Black: experiment, "
                "red dashed: re-simulation. Timeline `time`: seconds from the start event."
            ),
            static=True,
        )
        _send_source(rec, "exp", k, n_stories)
        rec.log("/exp/base_acc_g", rr.SeriesLines(names=["table acceleration"]), static=True)
        _send_scalars(rec, "/exp/base_acc_g", k.t_s, _f64(k.base_acc_m_s2) / G_M_S2)
        if s is not None:
            _send_source(rec, "sim", s, n_stories)
        n_rows = _send_structure(rec, k, exaggeration, n_stories, story_height_m,
                                 structure_rate_hz, control_floor)  # fmt: skip
        _send_flags(rec, result, spans)
    log.debug("wrote %s (%d structure rows)", path, n_rows)
    return path


def day_entity(stem: str, source: str, leaf: str) -> str:
    """``/trials/<stem>/<source>/<leaf>``, the stem escaped as one entity-path part."""
    return f"/trials/{rr.escape_entity_path_part(stem)}/{source}/{leaf}"


@dataclass(frozen=True)
class DayTrialSeries:
    """What the day recording shows of one trial: its entity-path stem, the plot it
    is in (``block``), its label, and its top floor's relative displacement (m,
    experiment and re-simulation: the held columns) and shown control force (N,
    :func:`pipeline.data.shown_control_force_N`) with their times (s)."""

    stem: str
    block: str
    label: str
    top_floor: int
    t_s: np.ndarray
    top_disp_m: np.ndarray
    force_N: np.ndarray
    sim_t_s: np.ndarray | None = None
    sim_top_disp_m: np.ndarray | None = None


@dataclass(frozen=True)
class DayRecording:
    """A day recording to write (:func:`write_day_recording`): its file, the day's
    name and the series of its trials (:func:`day_recording`), a small picklable
    record (the trials' other signals left out), so that a worker can write it."""

    path: Path
    day: str
    trials: tuple[DayTrialSeries, ...]


def day_recording(path: Path, day: DayReportInput) -> DayRecording:
    """What :func:`write_day_rrd` records of ``day``: each trial with kinematics, its
    top floor's series and its plot."""
    series = []
    for r in day.trials:
        k, m = r.kinematics, r.meta
        if k is None:
            continue
        block = block_title(m.excitation, m.excitation_scale) if m else "other"
        if m is not None and m.kind != "earthquake":
            block = f"{m.kind} trials"
        stem = r.outcome.stem
        tag = m.trial_id if m is not None else stem
        order = r.controller.order if r.controller is not None else None
        label = f"{tag} {law_label(r.outcome.law if m is None else m.control_law, order)}"
        n = k.n_stories
        s = r.simulation
        series.append(
            DayTrialSeries(
                stem, block, label, n, k.t_s, k.rel_disp_m[:, n - 1].copy(),
                shown_control_force_N(k),
                None if s is None else s.t_s,
                None if s is None else s.rel_disp_m[:, n - 1].copy(),
            )
        )  # fmt: skip
    return DayRecording(Path(path), day.day, tuple(series))


def write_day_rrd(path: Path, day: DayReportInput) -> Path:
    """One recording of the whole day to compare trials on one time-in-trial timeline.

    Each trial with kinematics contributes its top-floor relative displacement
    (experiment and, where re-simulated, simulation) and its control force; the
    blueprint has one plot per excitation block (experiment and simulation) and one of
    the control forces (:func:`write_day_recording` of :func:`day_recording`).
    """
    return write_day_recording(day_recording(path, day))


def write_day_recording(recording: DayRecording) -> Path:
    """Write the day recording ``recording`` (:func:`write_day_rrd`); returns its path."""
    path = recording.path
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"day-{recording.day}")
    blocks: dict[str, list[str]] = {}
    forces: list[str] = []
    for ts in recording.trials:
        leaf = f"floor{ts.top_floor}/rel_disp_cm"
        blocks.setdefault(ts.block, []).append(day_entity(ts.stem, "exp", leaf))
        if ts.sim_t_s is not None:
            blocks[ts.block].append(day_entity(ts.stem, "sim", leaf))
        forces.append(day_entity(ts.stem, "exp", "control_force_kN"))
    views = [
        rrb.TimeSeriesView(name=f"Top floor displacement (cm): {title}", origin="/", contents=c)
        for title, c in blocks.items()
    ]
    views.append(rrb.TimeSeriesView(name="Control force (kN)", origin="/", contents=forces))
    blueprint = rrb.Blueprint(rrb.Vertical(*views), collapse_panels=True)
    with _saved_to(rec, path, blueprint, f"day {recording.day}"):
        for j, ts in enumerate(recording.trials):
            color = [int(c * 255) for c in _palette(j)]
            p = day_entity(ts.stem, "exp", f"floor{ts.top_floor}/rel_disp_cm")
            _series_style(rec, p, f"{ts.label} (exp)", color)
            _send_scalars(rec, p, ts.t_s, _f64(ts.top_disp_m) * 100.0)
            p = day_entity(ts.stem, "exp", "control_force_kN")
            _series_style(rec, p, f"{ts.label} (exp)", color)
            _send_scalars(rec, p, ts.t_s, _f64(ts.force_N) / 1000.0)
            if ts.sim_t_s is not None and ts.sim_top_disp_m is not None:
                p = day_entity(ts.stem, "sim", f"floor{ts.top_floor}/rel_disp_cm")
                rec.log(
                    p,
                    rr.SeriesLines(colors=[color], names=[f"{ts.label} (sim)"], widths=[0.8]),
                    static=True,
                )
                _send_scalars(rec, p, ts.sim_t_s, _f64(ts.sim_top_disp_m) * 100.0)
    return path


def _palette(j: int) -> tuple[float, float, float]:
    tab10 = (
        (0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
        (0.58, 0.4, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5),
        (0.74, 0.74, 0.13), (0.09, 0.75, 0.81),
    )  # fmt: skip
    return tab10[j % len(tab10)]
