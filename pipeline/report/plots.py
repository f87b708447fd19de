"""Static figures for a manuscript (``shaketable figures``, :mod:`pipeline.report.figures`),
rendered off-screen with matplotlib (the Agg canvas, no pyplot state): the paper's
Fig. 4 per trial and the fits' residual spectrum. The HTML pages draw theirs in the
browser (:mod:`pipeline.report.interactive`); a day's run renders none of these."""

from __future__ import annotations

import os

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pipeline.report.decimate import minmax_envelope
from pipeline.report.interactive import (
    Histories,
    after_start,
    band_values,
    history_panels,
    residual_fits,
)


def save_figure(fig: Figure, path: str | os.PathLike[str], fmt: str, dpi: int = 200) -> None:
    """Write ``fig`` to ``path`` as ``fmt`` (pdf, png, svg), without the creation-date
    metadata, so the same data give the same bytes."""
    FigureCanvasAgg(fig)
    metadata = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}.get(fmt, {"Software": None})
    with matplotlib.rc_context({"svg.hashsalt": "shaketable"}):  # stable SVG ids
        fig.savefig(path, format=fmt, dpi=dpi, metadata=metadata)


#: A manuscript figure's curves: the min/max envelope of this many points (finer than
#: print, every peak kept).
FIGURE_POINTS = 20_000


def time_histories(
    exp: Histories,
    sim: Histories | None,
    ref: Histories | None,
    *,
    n_stories: int,
    control_floor: int = 1,
    ref_label: str = "",
) -> Figure:
    """The paper's Fig. 4 for one trial: top-floor relative displacement and absolute
    acceleration and the control force on the control floor, experiment (black)
    against simulation (red dashed), over ``t >= 0``; ``ref``, the uncontrolled trial
    of the same excitation (experiment), in grey behind the first two."""
    i = n_stories - 1
    # fixed margins: a constrained layout costs as much as drawing the figure
    fig = Figure(figsize=(10.0, 7.0))
    fig.subplots_adjust(left=0.08, right=0.985, top=0.985, bottom=0.07, hspace=0.08)
    axes = fig.subplots(3, 1, sharex=True)
    ref_name = f"uncontrolled ({ref_label}), experiment"
    for j, (ax, (label, get)) in enumerate(
        zip(axes, history_panels(i, control_floor, exp.piston_force_N is not None), strict=True)
    ):
        if ref is not None and ref.rel_disp_m.shape[1] > i and j < 2:
            tr, yr = after_start(ref.t_s, get(ref))
            ax.plot(
                *minmax_envelope(tr, yr, FIGURE_POINTS), color="0.65", linewidth=0.8, label=ref_name
            )
        t, y = after_start(exp.t_s, get(exp))
        ax.plot(
            *minmax_envelope(t, y, FIGURE_POINTS), color="black", linewidth=0.9, label="experiment"
        )
        peak = np.nanmax(np.abs(y)) if y.size and np.isfinite(y).any() else float("nan")
        if sim is not None:
            ts, ys = after_start(sim.t_s, get(sim))
            ax.plot(
                *minmax_envelope(ts, ys, FIGURE_POINTS),
                color="tab:red",
                linewidth=0.9,
                linestyle="--",
                label="simulation",
            )
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, linewidth=0.3)
        if np.isfinite(peak):
            ax.text(
                0.005,
                0.97,
                f"experiment peak {peak:.3f}",
                transform=ax.transAxes,
                fontsize=8,
                va="top",
                ha="left",
            )
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    return fig


def residual_spectrum(residual_spectrum: dict) -> Figure | None:
    """The day page's residual-spectrum plot
    (:func:`pipeline.report.interactive.residual_spectrum_figure`) as a static figure;
    ``None`` without a fit to show."""
    fits = residual_fits(residual_spectrum)
    if not fits:
        return None
    fig = Figure(figsize=(9.0, 2.6 * len(fits)), layout="constrained")
    for k, (name, spec) in enumerate(fits):
        ax = fig.add_subplot(len(fits), 1, k + 1)
        edges = np.asarray(spec["band_edges_hz"], float)
        mid = 0.5 * (edges[:-1] + edges[1:])

        outputs = spec.get("outputs", {})
        if len(outputs) > 1:
            for out, v in outputs.items():
                ax.plot(mid, band_values(v), marker=".", linewidth=0.7, label=out)
        ax.plot(
            mid, band_values(spec["combined"]), "k-", marker="o", linewidth=1.4, label="combined"
        )
        ax.axhline(1.0, color="0.5", linestyle=":", linewidth=1.0)
        ax.set_yscale("log")
        ax.set_xlim(edges[0], edges[-1])
        ax.set_ylabel("mean |r|² / 2")
        ax.set_title(f"{name} fit: normalised residual by frequency band", fontsize=9)
        ax.legend(fontsize=7, ncol=4, loc="upper right")
        ax.grid(True, which="both", alpha=0.3)
    ax.set_xlabel("frequency (Hz)")
    return fig
