"""Interactive plots of the HTML pages: plotly.js figures drawn in the browser.

Each plot is a ``<div class="plot">`` followed by its figure as JSON in a
``<script type="application/json" class="plot-data">`` block (data, not a script: the
pages' Content-Security-Policy runs only the two scripts of the report folder's
``assets/``). Arrays travel as little-endian float32 in base64 (``{"f4": "..."}``),
long time histories as the min/max envelope of :mod:`pipeline.report.decimate` (every
peak kept). ``assets/plotly-<version>.min.js`` (plotly.js's basic bundle from the npm
registry, vendored in ``assets/`` by ``scripts/vendor-plotly-js.sh``: every trace the
pages draw is a scatter) and ``assets/plots-<hash>.js`` (the page driver,
``templates/plot_driver.js.jinja``) are written once per report folder
(:func:`write_assets`), so the pages work offline.

Texts that come from metadata (trial ids, channel names) are HTML-escaped before they
reach plotly, which reads a few HTML tags in labels.
"""

from __future__ import annotations

import base64
import functools
import hashlib
import html
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import markupsafe
import numpy as np

from pipeline.data import G_M_S2, FrequencyResponse, LoopHealth, shown_control_force_N
from pipeline.io import atomic_write_bytes
from pipeline.report.decimate import minmax_envelope
from pipeline.response import response_rows

#: The report folder's sub-folder of scripts.
ASSETS_DIR = "assets"
#: The page driver's template (plain JavaScript; loaded through the template folder so
#: that it is part of the code version).
DRIVER_TEMPLATE = Path(__file__).with_name("templates") / "plot_driver.js.jinja"
#: Points a time history is drawn with at most (the min/max envelope of half as many
#: bins): a few per pixel column of a page-wide plot, the day's pages and plotly.js
#: within 8 MB (docs/outputs.md).
TIME_POINTS = 2000
#: Bins of a measured FRF with a lower coherence are drawn faint (unexcited or noisy).
COHERENCE_FAINT = 0.5

EXP_COLOR, SIM_COLOR, REF_COLOR = "#000000", "#d62728", "#a6a6a6"
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf")


class Histories(Protocol):
    """What a time-history plot reads: :class:`pipeline.data.Kinematics`,
    :class:`pipeline.data.SimulationResult`, or a processed day's Parquet columns
    (:class:`pipeline.report.figures.TableHistories`)."""

    @property
    def t_s(self) -> np.ndarray: ...
    @property
    def rel_disp_m(self) -> np.ndarray: ...
    @property
    def abs_acc_m_s2(self) -> np.ndarray: ...
    @property
    def control_force_N(self) -> np.ndarray: ...
    @property
    def piston_force_N(self) -> np.ndarray | None: ...


#: The Fig. 4 panels: label and the values shown (cm, g, kN) of a floor index ``i``.
def history_panels(i: int, control_floor: int, piston: bool = False) -> list[tuple[str, Any]]:
    """The three panels of the paper's Fig. 4 for floor index ``i`` (0-based): axis
    label and a function of a :class:`Histories` giving the values in cm, g and kN; the
    force the tables show (:func:`pipeline.data.shown_control_force_N`: with ``piston``
    the piston's ``k_h x_a``, the paper's command formulation)."""
    force_label = (
        "piston force k_h x_a (kN)" if piston else f"control force, floor {control_floor} (kN)"
    )
    return [
        (f"floor {i + 1} rel. displacement (cm)", lambda o: o.rel_disp_m[:, i] * 100.0),
        (f"floor {i + 1} abs. acceleration (g)", lambda o: o.abs_acc_m_s2[:, i] / G_M_S2),
        (force_label, lambda o: shown_control_force_N(o) / 1000.0),
    ]


def after_start(t: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    """The samples with ``t >= 0`` (the response window of :mod:`pipeline.response`)."""
    m = response_rows(t)
    return (np.asarray(t)[m], *(np.asarray(y)[m] for y in ys))


def f4(values: Any) -> dict[str, str]:
    """An array as little-endian float32 in base64 (NaN kept: a gap in a line)."""
    a = np.ascontiguousarray(np.asarray(values, dtype="<f4").ravel())
    return {"f4": base64.b64encode(a.tobytes()).decode("ascii")}


def text(s: object) -> str:
    """A label for plotly: HTML-escaped (plotly reads ``<b>``, ``<a>`` ... in labels)."""
    return html.escape(str(s), quote=False)


def line_trace(x: Any, y: Any, name: str, color: str, **kw: Any) -> dict[str, Any]:
    """A plotly line trace of ``x``, ``y`` (float32) named ``name`` (escaped); ``line``
    updates the line's style, other keywords go into the trace."""
    trace: dict[str, Any] = {
        "type": "scatter",
        "mode": "lines",
        "name": text(name),
        "x": f4(x),
        "y": f4(y),
        "line": {"color": color, "width": 1},
    }
    line = kw.pop("line", None)
    if line:
        trace["line"].update(line)
    trace.update(kw)
    return trace


def axis_layout(title: str, **kw: Any) -> dict[str, Any]:
    """A plotly axis titled ``title`` (escaped), with a light grid; ``kw`` added."""
    return {
        "title": {"text": text(title), "font": {"size": 11}},
        "showgrid": True,
        "gridcolor": "#e6e6e6",
        "zeroline": False,
        "automargin": True,
        **kw,
    }


def stacked_domains(n: int, gap: float = 0.04) -> list[list[float]]:
    """``n`` vertical domains top to bottom, ``gap`` apart."""
    h = (1.0 - gap * (n - 1)) / n
    return [[1.0 - (k + 1) * h - k * gap, 1.0 - k * (h + gap)] for k in range(n)]


def figure_spec(data: list[dict], layout: dict[str, Any], height_px: int) -> dict[str, Any]:
    """A plotly figure of ``data`` with the pages' common layout, ``layout`` over it."""
    base = {
        "height": height_px,
        "margin": {"l": 70, "r": 20, "t": 30, "b": 45},
        "hovermode": "x",
        "legend": {
            "orientation": "h",
            "y": 1.0,
            "yanchor": "bottom",
            "x": 0.0,
            "xanchor": "left",
            "font": {"size": 10},
        },
        "font": {"size": 11},
        "plot_bgcolor": "#ffffff",
    }
    return {"data": data, "layout": {**base, **layout}}


def time_histories_figure(
    exp: Histories,
    sim: Histories | None,
    ref: Histories | None,
    *,
    n_stories: int,
    control_floor: int = 1,
    ref_label: str = "",
    max_points: int = TIME_POINTS,
) -> dict[str, Any]:
    """The paper's Fig. 4 for one trial as a plotly figure: top-floor relative
    displacement (cm), absolute acceleration (g) and the control force on the control
    floor (kN) over the whole record (the quiet pre-start window left of the start
    event's dotted line; the peak written beside is over ``t >= 0``), experiment
    (black) against simulation (red dashed),
    the uncontrolled trial ``ref`` (experiment, grey) behind the first two; one time
    axis for the three panels; each curve the min/max envelope of ``max_points``."""
    i = n_stories - 1
    data: list[dict] = []
    layout: dict[str, Any] = {"xaxis": axis_layout("time (s)", anchor="y3")}
    annotations = []
    domains = stacked_domains(3)
    panels = history_panels(i, control_floor, exp.piston_force_N is not None)
    for j, (label, get) in enumerate(panels):
        yname = "y" if j == 0 else f"y{j + 1}"
        layout["yaxis" if j == 0 else f"yaxis{j + 1}"] = axis_layout(
            label, domain=domains[j], anchor="x"
        )
        curves: list[tuple[Histories, str, str, str, dict[str, str]]] = []
        if ref is not None and ref.rel_disp_m.shape[1] > i and j < 2:
            curves.append((ref, "ref", f"uncontrolled ({ref_label}), experiment", REF_COLOR, {}))
        curves.append((exp, "exp", "experiment", EXP_COLOR, {}))
        if sim is not None:
            curves.append((sim, "sim", "simulation", SIM_COLOR, {"dash": "dash"}))
        for series, group, name, color, line in curves:
            t, y = np.asarray(series.t_s, dtype=float), np.asarray(get(series), dtype=float)
            _, y_response = after_start(t, y)
            if group == "exp" and y_response.size and np.isfinite(y_response).any():
                annotations.append(
                    {
                        "text": f"experiment peak {np.nanmax(np.abs(y_response)):.3f}",
                        "xref": "paper",
                        "yref": f"{yname} domain",
                        "x": 0.005,
                        "y": 0.98,
                        "showarrow": False,
                        "xanchor": "left",
                        "yanchor": "top",
                        "font": {"size": 10},
                    }
                )
            te, ye = minmax_envelope(t, y, max_points)
            data.append(
                line_trace(
                    te,
                    ye,
                    name,
                    color,
                    line=line,
                    yaxis=yname,
                    legendgroup=group,
                    showlegend=j == 0,
                )
            )
    layout["annotations"] = annotations
    # the start event: the quiet pre-start window (where a loop that oscillates shows
    # before any excitation) lies left of it
    layout["shapes"] = [
        {
            "type": "line",
            "xref": "x",
            "yref": "paper",
            "x0": 0.0,
            "x1": 0.0,
            "y0": 0.0,
            "y1": 1.0,
            "line": {"color": "#7f7f7f", "width": 1, "dash": "dot"},
        }
    ]
    return figure_spec(data, layout, 620)


def _frf_rows(frf: FrequencyResponse) -> tuple[np.ndarray, np.ndarray, Any, Any]:
    """The bins drawn (:func:`frf_plot_index`) of ``f``, measured, model, coherence."""
    f_all = np.asarray(frf.f_hz, dtype=float)
    idx = frf_plot_index(f_all)
    n = len(f_all)
    measured = np.asarray(frf.measured).reshape(n, -1)[idx]
    model = None if frf.model is None else np.asarray(frf.model).reshape(n, -1)[idx]
    coh = None if frf.coherence is None else np.asarray(frf.coherence).reshape(n, -1)[idx]
    return f_all[idx], measured, model, coh


def frf_plot_index(
    f_hz: np.ndarray, f_dense_max_hz: float = 25.0, f_max_hz: float = 100.0, n_sparse: int = 300
) -> np.ndarray:
    """Bins of a frequency response to draw: every bin up to ``f_dense_max_hz`` (the
    modes: their peaks are a bin or two wide), log-spaced ones above, none beyond
    ``f_max_hz``."""
    f_hz = np.asarray(f_hz, dtype=float)
    dense = np.flatnonzero((f_hz > 0) & (f_hz <= f_dense_max_hz))
    high = np.flatnonzero((f_hz > f_dense_max_hz) & (f_hz <= f_max_hz))
    if high.size > n_sparse:
        pick = np.unique(np.geomspace(1, high.size, n_sparse).astype(int) - 1)
        high = high[pick]
    return np.concatenate([dense, high])


def frf_figure(frf: FrequencyResponse) -> dict[str, Any]:
    """Magnitude and phase (deg) of a measured frequency response per output, the
    model's beside it (black dashed), and the coherence when there is one; measured
    bins with a coherence below :data:`COHERENCE_FAINT` drawn faint (noise there)."""
    f_hz, measured, model, coh = _frf_rows(frf)
    n_rows = 3 if coh is not None else 2
    domains = stacked_domains(n_rows)
    layout: dict[str, Any] = {
        "xaxis": axis_layout("frequency (Hz)", type="log", anchor=f"y{n_rows}")
    }
    layout["yaxis"] = axis_layout("magnitude", type="log", domain=domains[0], anchor="x")
    layout["yaxis2"] = axis_layout("phase (deg)", domain=domains[1], anchor="x")
    data: list[dict] = []
    for j in range(measured.shape[1]):
        name = frf.output_names[j] if j < len(frf.output_names) else f"output {j + 1}"
        color = PALETTE[j % len(PALETTE)]
        h = measured[:, j]
        good = np.ones(len(f_hz), dtype=bool)
        if coh is not None:
            good = coh[:, j if coh.shape[1] > 1 else 0] >= COHERENCE_FAINT
        mag, ph = np.abs(h), np.degrees(np.angle(h))
        for axis, v in (("y", mag), ("y2", ph)):
            if not good.all():
                data.append(
                    line_trace(
                        f_hz,
                        np.where(good, np.nan, v),
                        f"{name} (coherence < {COHERENCE_FAINT:g})",
                        color,
                        opacity=0.3,
                        yaxis=axis,
                        legendgroup=f"o{j}",
                        showlegend=False,
                    )
                )
            data.append(
                line_trace(
                    f_hz,
                    np.where(good, v, np.nan),
                    name,
                    color,
                    yaxis=axis,
                    legendgroup=f"o{j}",
                    showlegend=axis == "y",
                )
            )
        if model is not None:
            m = model[:, j]
            for axis, v in (("y", np.abs(m)), ("y2", np.degrees(np.angle(m)))):
                data.append(
                    line_trace(
                        f_hz,
                        v,
                        "model",
                        "#000000",
                        line={"dash": "dash"},
                        opacity=0.8,
                        yaxis=axis,
                        legendgroup="model",
                        showlegend=j == 0 and axis == "y",
                    )
                )
    if coh is not None:
        title = "coherence" if coh.shape[1] > 1 or measured.shape[1] == 1 else "coherence (lowest)"
        layout["yaxis3"] = axis_layout(title, domain=domains[2], anchor="x", range=[0, 1.05])
        for j in range(coh.shape[1]):
            data.append(
                line_trace(
                    f_hz,
                    coh[:, j],
                    f"coherence {j + 1}",
                    "#4d4d4d",
                    yaxis="y3",
                    legendgroup="coherence",
                    showlegend=j == 0,
                )
            )
    layout["title"] = {
        "text": text(f"{frf.input_name} → outputs: measured (solid), model (black dashed)"),
        "font": {"size": 11},
    }
    layout["margin"] = {"l": 70, "r": 20, "t": 60, "b": 45}
    return figure_spec(data, layout, 250 * n_rows)


def _nyquist_traces(f: np.ndarray, L: np.ndarray, health: LoopHealth) -> list[dict[str, Any]]:
    """The Nyquist plot's traces (axes ``x2``, ``y3``): ``L`` with its frequencies on
    hover, -1, ``-1 / gain margin`` and the unit circle."""
    gm = health.gain_margin
    data: list[dict[str, Any]] = []
    data.append(
        line_trace(
            L.real,
            L.imag,
            "L, 0 to Nyquist frequency",
            EXP_COLOR,
            xaxis="x2",
            yaxis="y3",
            text=f4(f),
            hovertemplate="Re %{x:.3g}, Im %{y:.3g}<br>%{text:.3g} Hz<extra></extra>",
        )
    )
    marks = [(-1.0, "−1", "x", 10)]
    if np.isfinite(gm) and gm > 0:
        marks.append(
            (-1.0 / gm, f"−1 / gain margin ({health.critical_hz:.2f} Hz)", "circle-open", 7)
        )
    for re_, name, symbol, size in marks:
        data.append(
            {
                "type": "scatter",
                "mode": "markers",
                "name": text(name),
                "x": [re_],
                "y": [0.0],
                "xaxis": "x2",
                "yaxis": "y3",
                "marker": {"symbol": symbol, "size": size, "color": "#d62728"},
            }
        )
    theta = np.linspace(0, 2 * np.pi, 200)
    data.append(
        line_trace(
            np.cos(theta),
            np.sin(theta),
            "unit circle",
            "#b3b3b3",
            line={"dash": "dot"},
            xaxis="x2",
            yaxis="y3",
            hoverinfo="skip",
        )
    )
    return data


def loop_figure(health: LoopHealth) -> dict[str, Any] | None:
    """The identified loop ``L(e^{jwT})``: Bode magnitude and phase (deg, unwrapped) with
    the gain crossover and the critical (phase -180 degrees) frequency, and the Nyquist
    plot near -1 with the unit circle and ``-1 / gain margin``; ``None`` without a
    response."""
    f = np.asarray(health.f_hz, dtype=float)
    L = np.asarray(health.loop_response, dtype=complex)
    if f.size < 2 or L.size != f.size:
        return None
    drawn = frf_plot_index(f, f_max_hz=np.inf)
    f, L = f[drawn], L[drawn]
    mag, phase = np.abs(L), np.degrees(np.unwrap(np.angle(L)))
    gm = health.gain_margin
    layout: dict[str, Any] = {
        "xaxis": axis_layout("frequency (Hz)", type="log", domain=[0.0, 0.58], anchor="y2"),
        "yaxis": axis_layout("|L|", type="log", domain=[0.53, 1.0], anchor="x"),
        "yaxis2": axis_layout("phase of L (deg)", domain=[0.0, 0.47], anchor="x"),
        "xaxis2": axis_layout("Re L", domain=[0.68, 1.0], anchor="y3"),
        "yaxis3": axis_layout("Im L", anchor="x2", scaleanchor="x2", scaleratio=1),
        "hovermode": "closest",
        "title": {
            "text": f"identified loop: gain margin {gm:.2f}, phase margin "
            f"{health.phase_margin_deg:.1f}°",
            "font": {"size": 11},
        },
        "margin": {"l": 70, "r": 20, "t": 60, "b": 45},
    }
    data = [
        line_trace(f, mag, "|L|", EXP_COLOR, legendgroup="L", showlegend=False),
        line_trace(
            f, phase, "phase of L", EXP_COLOR, yaxis="y2", legendgroup="L", showlegend=False
        ),
    ]
    one = {"dash": "dot", "color": "#808080"}
    data.append(
        line_trace(f[[0, -1]], [1.0, 1.0], "|L| = 1", "#808080", line=one, showlegend=False)
    )
    for k in range(-3, 2):
        data.append(
            line_trace(
                f[[0, -1]],
                [-180.0 + 360.0 * k] * 2,
                "−180° + k 360°",
                "#808080",
                line=one,
                yaxis="y2",
                showlegend=False,
                hoverinfo="skip",
            )
        )
    for freq, color, label in (
        (health.crossover_hz, "#1f77b4", "gain crossover"),
        (health.critical_hz, "#d62728", "critical (phase −180°)"),
    ):
        if np.isfinite(freq):
            name = f"{label} {freq:.2f} Hz"
            data.append(
                line_trace(
                    [freq, freq],
                    [mag.min(), mag.max()],
                    name,
                    color,
                    line={"dash": "dash"},
                    legendgroup=label,
                )
            )
            data.append(
                line_trace(
                    [freq, freq],
                    [phase.min(), phase.max()],
                    name,
                    color,
                    yaxis="y2",
                    line={"dash": "dash"},
                    legendgroup=label,
                    showlegend=False,
                )
            )
    data += _nyquist_traces(f, L, health)
    r = 2.5 * max(1.0, 1.0 / gm if np.isfinite(gm) and gm > 0 else 1.0)
    layout["xaxis2"]["range"] = [-r, r]
    layout["yaxis3"]["range"] = [-r, r]
    return figure_spec(data, layout, 460)


def band_values(v: Sequence[Any]) -> np.ndarray:
    """A residual-spectrum list of band values as floats (``None``: NaN, no bins)."""
    return np.array([np.nan if x is None else float(x) for x in v])


def residual_fits(residual_spectrum: Mapping[str, Any]) -> list[tuple[str, Mapping[str, Any]]]:
    """The fits of ``model.residual_spectrum`` that have bands: ``(name, spec)``."""
    return [
        (str(name), spec)
        for name, spec in residual_spectrum.items()
        if isinstance(spec, Mapping) and spec.get("band_edges_hz")
    ]


def residual_spectrum_figure(residual_spectrum: Mapping[str, Any]) -> dict[str, Any] | None:
    """The fits' binned normalised residual against frequency (the identified-model
    section): per fit (``structure``, ``actuator``) a panel of the band means of
    ``|r|^2 / 2`` per output and combined, on a log scale with the line 1 (the model
    explains the data to its noise). ``None`` without a fit to show."""
    fits = residual_fits(residual_spectrum)
    if not fits:
        return None
    domains = stacked_domains(len(fits), 0.1)
    data: list[dict] = []
    layout: dict[str, Any] = {"annotations": [], "hovermode": "closest"}
    for k, (name, spec) in enumerate(fits):
        sx = "" if k == 0 else str(k + 1)
        edges = np.asarray(spec["band_edges_hz"], float)
        mid = 0.5 * (edges[:-1] + edges[1:])
        layout[f"xaxis{sx}"] = axis_layout(
            "frequency (Hz)", anchor=f"y{sx}", range=[edges[0], edges[-1]]
        )
        layout[f"yaxis{sx}"] = axis_layout(
            "mean |r|² / 2", type="log", domain=domains[k], anchor=f"x{sx}"
        )
        layout["annotations"].append(
            {
                "text": text(f"{name} fit: normalised residual by frequency band"),
                "xref": "paper",
                "x": 0.5,
                "yref": f"y{sx} domain",
                "y": 1.0,
                "yanchor": "bottom",
                "showarrow": False,
            }
        )
        outputs = spec.get("outputs", {})
        curves = list(outputs.items()) if len(outputs) > 1 else []
        for j, (out, v) in enumerate(curves):
            data.append(
                line_trace(
                    mid,
                    band_values(v),
                    f"{name}: {out}",
                    PALETTE[j % len(PALETTE)],
                    mode="lines+markers",
                    xaxis=f"x{sx}",
                    yaxis=f"y{sx}",
                )
            )
        data.append(
            line_trace(
                mid,
                band_values(spec["combined"]),
                f"{name}: combined",
                "#000000",
                line={"width": 2},
                mode="lines+markers",
                xaxis=f"x{sx}",
                yaxis=f"y{sx}",
            )
        )
        data.append(
            line_trace(
                edges[[0, -1]],
                [1.0, 1.0],
                "1: explained to its noise",
                "#808080",
                line={"dash": "dot"},
                xaxis=f"x{sx}",
                yaxis=f"y{sx}",
                showlegend=k == 0,
                legendgroup="one",
            )
        )
    return figure_spec(data, layout, 280 * len(fits))


# ------------------------------------------------------------------ pages and assets


def plot_block(figure: Mapping[str, Any] | None, plot_id: str, xkind: str) -> markupsafe.Markup:
    """A plot on a page: its ``div`` and its figure as a JSON data block (``<``, ``>``
    and ``&`` escaped, so nothing in it ends the block). ``xkind`` (``time``,
    ``frequency`` or ``value``) says which zoom of the page's address applies to it
    (``#t=0,1``, ``#f=1,10``, ``#x=1,2``: docs/outputs.md)."""
    if figure is None:
        return markupsafe.Markup("")
    blob = json.dumps(figure, separators=(",", ":"), allow_nan=False)
    blob = blob.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    pid = markupsafe.escape(plot_id)
    return markupsafe.Markup(
        f'<div class="plot" id="{pid}" data-xkind="{markupsafe.escape(xkind)}"></div>\n'
        f'<script type="application/json" class="plot-data" data-for="{pid}">{blob}</script>\n'
    )


#: The vendored plotly.js and its record (version, npm tarball, integrity, sha256).
VENDORED_DIR = Path(__file__).with_name("assets")


@functools.cache
def vendored_plotly() -> dict[str, str]:
    """The record of the vendored plotly.js (``assets/vendored.json``)."""
    doc = json.loads((VENDORED_DIR / "vendored.json").read_text(encoding="utf-8"))
    return dict(doc["plotly.js"])


@functools.cache
def plotly_js() -> tuple[str, bytes]:
    """The vendored plotly.js: its version and its bytes (read once a process)."""
    record = vendored_plotly()
    return record["version"], (VENDORED_DIR / record["file"]).read_bytes()


@functools.cache
def driver_js() -> bytes:
    """The page driver's source (``templates/plot_driver.js.jinja``)."""
    return DRIVER_TEMPLATE.read_bytes()


def asset_names() -> dict[str, str]:
    """The assets' paths relative to the report folder: ``plotly``, ``driver``."""
    version, _ = plotly_js()
    digest = hashlib.sha256(driver_js()).hexdigest()[:12]
    return {
        "plotly": f"{ASSETS_DIR}/plotly-{version}.min.js",
        "driver": f"{ASSETS_DIR}/plots-{digest}.js",
    }


def write_assets(folder: Path) -> list[Path]:
    """Write the plotting scripts into ``folder/assets/`` where missing or different
    (atomically); returns their paths (written or already there)."""
    names = asset_names()
    paths = []
    for key, data in (("plotly", plotly_js()[1]), ("driver", driver_js())):
        path = Path(folder) / names[key]
        if not (path.is_file() and path.stat().st_size == len(data) and path.read_bytes() == data):
            atomic_write_bytes(path, data)
        paths.append(path)
    return paths


def script_tags(prefix: str = "") -> markupsafe.Markup:
    """The two ``<script src>`` tags of a page ``prefix`` (``""``, ``"../"``) below the
    report folder."""
    names = asset_names()
    return markupsafe.Markup(
        "".join(
            f'<script src="{markupsafe.escape(prefix + names[k])}"></script>\n'
            for k in ("plotly", "driver")
        )
    )
