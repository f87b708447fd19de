"""The study's figures: Fig. 1 (reduction against peak control force, the paper's values
starred) and the Fig. 2-style histories (relative displacement against the uncontrolled
run's, and the control force, per law).

The page draws them in the browser (:func:`fig1_figure`, :func:`fig2_figure`: plotly
figures of :mod:`pipeline.report.interactive`, embedded as data, the scripts in the
study folder's ``assets/``); ``shaketable paper --figures pdf|png|svg`` also writes them
as static figures for a manuscript (:func:`write_figures`, matplotlib, no date in the
files). Both draw the same curves (:func:`fig1_lines`, :func:`paper_stars`,
:func:`fig2_panels`); forces in kN in the paper's convention (tendon force).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from pipeline.paper.config import PaperConfig
from pipeline.paper.study import PAPER_REDUCTIONS_PCT, StudyResult, horizontal_per_paper_force
from pipeline.report import interactive as iplot
from pipeline.report.decimate import minmax_envelope

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "FIG2_LAWS",
    "FIG2_POINTS",
    "FIGURE_NAMES",
    "Fig1Line",
    "Fig2Panel",
    "PaperStars",
    "check_format",
    "fig1_figure",
    "fig1_lines",
    "fig2_figure",
    "fig2_panels",
    "paper_stars",
    "write_figures",
]

#: Per law label: its name, colour (matplotlib's tab colours C0-C4) and whether dashed.
LAW_STYLE: dict[str, tuple[str, str, bool]] = {
    "lqr": ("LQR", "#1f77b4", False),
    "bang_bang": ("bang-bang", "#d62728", False),
    "modified_bang_bang1": ("modified, 1st order", "#2ca02c", True),
    "modified_bang_bang2": ("modified, 2nd order", "#9467bd", True),
    "modified_bang_bang3": ("modified, 3rd order", "#ff7f0e", False),
}
#: The uncontrolled run's colour in Fig. 2 (grey, behind the law's).
UNCONTROLLED_COLOR = "#b3b3b3"
#: The laws of Fig. 2, one row each, top to bottom.
FIG2_LAWS = ("lqr", "bang_bang", "modified_bang_bang3")
#: A Fig. 2 curve is the min/max envelope of at most this many points (every peak kept):
#: the default 12 s at 1 kHz in bins of 5 samples, so that a zoom into a second still
#: shows bang-bang's switching at a few milliseconds.
FIG2_POINTS = 6000
#: The figure files of ``--figures FMT``: ``<name>.<FMT>``.
FIGURE_NAMES = ("fig1", "fig2")


@dataclass(frozen=True)
class Fig1Line:
    """One law's Fig. 1 curve: reductions (%) against its peak control force (kN)."""

    label: str  # "lqr", "bang_bang", "modified_bang_bang<order>"
    name: str
    color: str
    dashed: bool
    peak_force_kN: np.ndarray
    disp_reduction_pct: np.ndarray
    acc_reduction_pct: np.ndarray


@dataclass(frozen=True)
class PaperStars:
    """The paper's reductions at its design force (kN), one star per law it gives."""

    force_kN: float
    names: tuple[str, ...]
    colors: tuple[str, ...]
    disp_reduction_pct: tuple[float, ...]
    acc_reduction_pct: tuple[float, ...]


@dataclass(frozen=True)
class Fig2Panel:
    """One law's row of Fig. 2 over the configured window: time (s), its relative
    displacement (mm) and control force (kN, paper's convention)."""

    label: str
    name: str
    color: str
    t_s: np.ndarray
    rel_disp_mm: np.ndarray
    control_force_kN: np.ndarray


def _label(law: str, order: Any) -> str:
    return f"{law}{'' if order is None or pd.isna(order) else int(order)}"


def fig1_lines(fig1: pd.DataFrame) -> list[Fig1Line]:
    """The curves of ``fig1.csv``'s frame, one per law and order, in its order."""
    lines = []
    for (law, order), df in fig1.groupby(["law", "order"], dropna=False, sort=False):
        label = _label(str(law), order)
        name, color, dashed = LAW_STYLE[label]
        lines.append(
            Fig1Line(
                label=label,
                name=name,
                color=color,
                dashed=dashed,
                peak_force_kN=df["peak_force_kN"].to_numpy(dtype=float),
                disp_reduction_pct=df["disp_reduction_pct"].to_numpy(dtype=float),
                acc_reduction_pct=df["acc_reduction_pct"].to_numpy(dtype=float),
            )
        )
    return lines


def paper_stars(cfg: PaperConfig) -> PaperStars:
    """The paper's values (:data:`pipeline.paper.study.PAPER_REDUCTIONS_PCT`) at the
    design force."""
    styles = [LAW_STYLE[_label(law, order)] for law, order in PAPER_REDUCTIONS_PCT]
    return PaperStars(
        force_kN=cfg.force.design_force_kN,
        names=tuple(s[0] for s in styles),
        colors=tuple(s[1] for s in styles),
        disp_reduction_pct=tuple(v[0] for v in PAPER_REDUCTIONS_PCT.values()),
        acc_reduction_pct=tuple(v[1] for v in PAPER_REDUCTIONS_PCT.values()),
    )


def _window(t_s: np.ndarray, cfg: PaperConfig) -> np.ndarray:
    return (t_s >= cfg.plots.fig2_t0_s) & (t_s <= cfg.plots.fig2_t1_s)


def fig2_panels(cfg: PaperConfig, study: StudyResult) -> tuple[Fig2Panel, list[Fig2Panel]]:
    """The uncontrolled run and the :data:`FIG2_LAWS` over the window
    ``[plots.fig2_t0_s, plots.fig2_t1_s]``: displacement of the (single) story in mm,
    control force in the paper's convention in kN (the uncontrolled one: zero)."""
    to_paper_kN = 1e3 * horizontal_per_paper_force(cfg)

    def panel(label: str, name: str, color: str) -> Fig2Panel:
        r = study.runs[label]
        sel = _window(r.t_s, cfg)
        return Fig2Panel(
            label=label,
            name=name,
            color=color,
            t_s=np.asarray(r.t_s[sel], dtype=float),
            rel_disp_mm=1e3 * r.rel_disp_m[sel, 0],
            control_force_kN=r.control_force_N[sel] / to_paper_kN,
        )

    laws = [panel(label, LAW_STYLE[label][0], LAW_STYLE[label][1]) for label in FIG2_LAWS]
    return panel("none", "uncontrolled", UNCONTROLLED_COLOR), laws


# ----------------------------------------------------------------- the page's plots


def fig1_figure(cfg: PaperConfig, fig1: pd.DataFrame) -> dict[str, Any]:
    """Fig. 1 as a plotly figure: displacement (left) and acceleration (right)
    reduction against peak control force, one curve per law (both panels' curves
    switched together from the legend), the paper's values as stars; the two panels
    share their force axis (a zoom of one zooms both)."""
    stars = paper_stars(cfg)
    data: list[dict[str, Any]] = []
    layout: dict[str, Any] = {"hovermode": "closest"}
    panels = (
        ("disp_reduction_pct", "peak relative displacement reduction (%)"),
        ("acc_reduction_pct", "peak absolute acceleration reduction (%)"),
    )
    for k, (column, title) in enumerate(panels):
        sx = "" if k == 0 else "2"
        layout[f"xaxis{sx}"] = iplot.axis_layout(
            "peak control force (kN, paper's convention)",
            anchor=f"y{sx}",
            domain=[0.0, 0.45] if k == 0 else [0.55, 1.0],
            **({} if k == 0 else {"matches": "x"}),
        )
        layout[f"yaxis{sx}"] = iplot.axis_layout(title, anchor=f"x{sx}")
        for line in fig1_lines(fig1):
            data.append(
                iplot.line_trace(
                    line.peak_force_kN,
                    getattr(line, column),
                    line.name,
                    line.color,
                    line={"width": 1.5, "dash": "dash" if line.dashed else "solid"},
                    mode="lines+markers",
                    marker={"size": 5},
                    xaxis=f"x{sx}",
                    yaxis=f"y{sx}",
                    legendgroup=line.label,
                    showlegend=k == 0,
                    hovertemplate=f"{iplot.text(line.name)}: %{{y:.1f}} % at %{{x:.3f}} kN"
                    "<extra></extra>",
                )
            )
        data.append(
            {
                "type": "scatter",
                "mode": "markers",
                "name": iplot.text(f"paper, at {stars.force_kN:g} kN"),
                "x": iplot.f4([stars.force_kN] * len(stars.names)),
                "y": iplot.f4(getattr(stars, column)),
                "text": [iplot.text(n) for n in stars.names],
                "xaxis": f"x{sx}",
                "yaxis": f"y{sx}",
                "marker": {
                    "symbol": "star",
                    "size": 14,
                    "color": list(stars.colors),
                    "line": {"color": "#000000", "width": 1},
                },
                "legendgroup": "paper",
                "showlegend": k == 0,
                "hovertemplate": "paper, %{text}: %{y:.1f} %<extra></extra>",
            }
        )
    return iplot.figure_spec(data, layout, 420)


def fig2_figure(cfg: PaperConfig, study: StudyResult) -> dict[str, Any]:
    """Fig. 2-style histories as a plotly figure: per law of :data:`FIG2_LAWS` a row,
    its relative displacement (mm) against the uncontrolled run's (grey, left) and its
    control force (kN, right); one time axis for all six panels (zoom one, all follow;
    the y axes then fit the window), each curve the min/max envelope of
    :data:`FIG2_POINTS`; a legend entry switches a law's two curves."""
    none, laws = fig2_panels(cfg, study)
    domains = iplot.stacked_domains(len(laws))
    n_rows = len(laws)
    layout: dict[str, Any] = {
        "xaxis": iplot.axis_layout("time (s)", anchor=f"y{2 * n_rows - 1}", domain=[0.0, 0.47]),
        "xaxis2": iplot.axis_layout(
            "time (s)", anchor=f"y{2 * n_rows}", domain=[0.53, 1.0], matches="x"
        ),
        "annotations": [],
    }
    data: list[dict[str, Any]] = []
    for i, p in enumerate(laws):
        y_disp = "y" if i == 0 else f"y{2 * i + 1}"
        y_force = f"y{2 * i + 2}"
        layout[f"yaxis{2 * i + 1 if i else ''}"] = iplot.axis_layout(
            "rel. disp. (mm)", domain=domains[i], anchor="x"
        )
        layout[f"yaxis{2 * i + 2}"] = iplot.axis_layout(
            "control force (kN)", domain=domains[i], anchor="x2"
        )
        layout["annotations"].append(
            {
                "text": iplot.text(p.name),
                "xref": "x2 domain",
                "yref": f"{y_force} domain",
                "x": 0.5,
                "y": 1.0,
                "xanchor": "center",
                "yanchor": "bottom",
                "showarrow": False,
                "font": {"size": 10},
            }
        )
        curves = [
            (none, none.rel_disp_mm, "x", y_disp, 0.8),
            (p, p.rel_disp_mm, "x", y_disp, 1.0),
            (p, p.control_force_kN, "x2", y_force, 0.6),
        ]
        for k, (panel, values, xaxis, yaxis, width) in enumerate(curves):
            t, y = minmax_envelope(panel.t_s, values, FIG2_POINTS)
            data.append(
                iplot.line_trace(
                    t,
                    y,
                    panel.name,
                    panel.color,
                    line={"width": width},
                    xaxis=xaxis,
                    yaxis=yaxis,
                    legendgroup=panel.label,
                    showlegend=(k == 1) or (k == 0 and i == 0),
                )
            )
    return iplot.figure_spec(data, layout, 640)


# ---------------------------------------------------------- static figures on demand


def _fig1_static(cfg: PaperConfig, fig1: pd.DataFrame) -> Figure:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2, sharex=True)
    stars = paper_stars(cfg)
    for line in fig1_lines(fig1):
        for ax, y in zip(axes, (line.disp_reduction_pct, line.acc_reduction_pct), strict=True):
            ax.plot(
                line.peak_force_kN,
                y,
                "--" if line.dashed else "-",
                color=line.color,
                marker=".",
                label=line.name,
            )
    for ax, values in zip(axes, (stars.disp_reduction_pct, stars.acc_reduction_pct), strict=True):
        for color, v in zip(stars.colors, values, strict=True):
            ax.plot([stars.force_kN], [v], "*", color=color, ms=12, mec="k")
        ax.set_xlabel("peak control force (kN, paper's convention)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("peak relative displacement reduction (%)")
    axes[1].set_ylabel("peak absolute acceleration reduction (%)")
    axes[0].plot(
        [], [], "*", color="grey", mec="k", ms=12, label=f"paper, at {stars.force_kN:g} kN"
    )
    axes[0].legend(fontsize=8)
    fig.suptitle("Fig. 1: peak response reduction versus peak control force")
    return fig


def _fig2_static(cfg: PaperConfig, study: StudyResult) -> Figure:
    from matplotlib.figure import Figure

    none, laws = fig2_panels(cfg, study)
    fig = Figure(figsize=(11, 7), layout="constrained")
    axes = fig.subplots(len(laws), 2, sharex=True, squeeze=False)
    for i, p in enumerate(laws):
        ax = axes[i, 0]
        ax.plot(none.t_s, none.rel_disp_mm, color="0.7", lw=0.8, label=none.name)
        ax.plot(p.t_s, p.rel_disp_mm, color=p.color, lw=1.0, label=p.name)
        ax.set_ylabel("rel. disp. (mm)")
        ax.legend(fontsize=8, loc="upper right")
        ax = axes[i, 1]
        ax.plot(p.t_s, p.control_force_kN, color=p.color, lw=0.6)
        ax.set_ylabel("control force (kN)")
        ax.set_title(p.name, fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    fig.suptitle("Fig. 2-style: relative displacement and control force (paper's convention)")
    return fig


def check_format(fmt: str) -> None:
    """Raise :class:`pipeline.errors.UsageError` unless ``fmt`` is a static figure
    format (:data:`pipeline.report.figures.FORMATS`)."""
    from pipeline.errors import UsageError
    from pipeline.report.figures import FORMATS

    if fmt not in FORMATS:
        raise UsageError(f"--figures {fmt!r}: one of {', '.join(FORMATS)}")


def write_figures(
    cfg: PaperConfig, fig1: pd.DataFrame, study: StudyResult, out: Path, fmt: str
) -> list[Path]:
    """Write Fig. 1 and Fig. 2 as static figures ``out/fig1.<fmt>``, ``out/fig2.<fmt>``
    (``fmt`` one of :data:`pipeline.report.figures.FORMATS`; every sample drawn, no
    date in the files: the same study gives the same bytes); returns the files."""
    from pipeline.io import atomic_target
    from pipeline.report.plots import save_figure

    check_format(fmt)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fig in zip(
        FIGURE_NAMES, (_fig1_static(cfg, fig1), _fig2_static(cfg, study)), strict=True
    ):
        path = out / f"{name}.{fmt}"
        with atomic_target(path) as tmp:
            save_figure(fig, tmp, fmt)
        written.append(path)
    return written
