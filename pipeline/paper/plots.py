"""The study's figures as base64 PNGs for the page: Fig. 1 curves and Fig. 2-style histories."""

from __future__ import annotations

import base64
import io
from typing import Any

import pandas as pd

from pipeline.paper.config import PaperConfig
from pipeline.paper.study import PAPER_REDUCTIONS_PCT, StudyResult, horizontal_per_paper_force

__all__ = ["plot_fig1", "plot_fig2"]


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


_STYLE = {
    "lqr": ("LQR", "C0", "-"),
    "bang_bang": ("bang-bang", "C3", "-"),
    "modified_bang_bang1": ("modified, 1st order", "C2", "--"),
    "modified_bang_bang2": ("modified, 2nd order", "C4", "--"),
    "modified_bang_bang3": ("modified, 3rd order", "C1", "-"),
}


def plot_fig1(cfg: PaperConfig, fig1: pd.DataFrame) -> str:
    """Fig. 1 (peak response reductions against peak control force, the paper's values
    starred) as a base64 PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    for (law, order), df in fig1.groupby(["law", "order"], dropna=False, sort=False):
        label = f"{law}{'' if pd.isna(order) else int(order)}"
        name, color, ls = _STYLE[label]
        axes[0].plot(
            df.peak_force_kN, df.disp_reduction_pct, ls, color=color, marker=".", label=name
        )
        axes[1].plot(
            df.peak_force_kN, df.acc_reduction_pct, ls, color=color, marker=".", label=name
        )
    for (law, order), (pd_, pa) in PAPER_REDUCTIONS_PCT.items():
        label = f"{law}{'' if order is None else order}"
        _, color, _ = _STYLE[label]
        fk = cfg.force.design_force_kN
        axes[0].plot([fk], [pd_], "*", color=color, ms=12, mec="k")
        axes[1].plot([fk], [pa], "*", color=color, ms=12, mec="k")
    axes[0].set_ylabel("peak relative displacement reduction (%)")
    axes[1].set_ylabel("peak absolute acceleration reduction (%)")
    for ax in axes:
        ax.set_xlabel("peak control force (kN, paper's convention)")
        ax.grid(alpha=0.3)
    axes[0].plot([], [], "*", color="grey", mec="k", ms=12, label="paper, at 1.59 kN")
    axes[0].legend(fontsize=8)
    fig.suptitle("Fig. 1: peak response reduction versus peak control force")
    out = _png(fig)
    plt.close(fig)
    return out


def plot_fig2(cfg: PaperConfig, study: StudyResult) -> str:
    """Fig. 2-style histories over the configured window, as a base64 PNG: per law
    (LQR, bang-bang, modified of order 3) the relative displacement against the
    uncontrolled run's, and the control force in the paper's convention."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = ["lqr", "bang_bang", "modified_bang_bang3"]
    fig, axes = plt.subplots(len(labels), 2, figsize=(11, 7), sharex=True)
    t0, t1 = cfg.plots.fig2_t0_s, cfg.plots.fig2_t1_s
    r0 = study.runs["none"]
    sel0 = (r0.t_s >= t0) & (r0.t_s <= t1)
    to_paper = horizontal_per_paper_force(cfg)
    for i, label in enumerate(labels):
        r = study.runs[label]
        sel = (r.t_s >= t0) & (r.t_s <= t1)
        name, color, _ = _STYLE[label]
        ax = axes[i, 0]
        ax.plot(
            r0.t_s[sel0], 1e3 * r0.rel_disp_m[sel0, 0], color="0.7", lw=0.8, label="uncontrolled"
        )
        ax.plot(r.t_s[sel], 1e3 * r.rel_disp_m[sel, 0], color=color, lw=1.0, label=name)
        ax.set_ylabel("rel. disp. (mm)")
        ax.legend(fontsize=8, loc="upper right")
        ax = axes[i, 1]
        ax.plot(r.t_s[sel], r.control_force_N[sel] / to_paper / 1e3, color=color, lw=0.6)
        ax.set_ylabel("control force (kN)")
        ax.set_title(name, fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    fig.suptitle("Fig. 2-style: relative displacement and control force (paper's convention)")
    out = _png(fig)
    plt.close(fig)
    return out
