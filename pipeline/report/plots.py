"""Report figures, rendered off-screen (matplotlib's Agg canvas, no pyplot state) and
embedded in the HTML as base64 PNG ``data:`` URIs so the report is self-contained."""

from __future__ import annotations

import base64
import io

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pipeline.data import G_M_S2, FrequencyResponse, TrialResult

EXP_STYLE = {"color": "black", "linewidth": 0.9, "label": "experiment"}
SIM_STYLE = {"color": "tab:red", "linewidth": 0.9, "linestyle": "--", "label": "simulation"}


def figure_png_b64(fig: Figure, dpi: int = 100) -> str:
    """A figure as a base64-encoded PNG (no timestamp metadata: reproducible bytes)."""
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _after_start(t: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    m = np.asarray(t) >= 0.0
    return (np.asarray(t)[m], *(np.asarray(y)[m] for y in ys))


def time_histories_png(result: TrialResult, floor: int | None = None) -> str | None:
    """Top-floor displacement, acceleration and the control force, experiment against
    simulation (the paper's Fig. 4), over ``t >= 0``; ``None`` without kinematics."""
    k, s = result.kinematics, result.simulation
    if k is None:
        return None
    i = (floor if floor is not None else k.n_stories) - 1
    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    series = [
        (f"relative displacement, floor {i + 1} (cm)", lambda o: o.rel_disp_m[:, i] * 100.0),
        (f"absolute acceleration, floor {i + 1} (g)", lambda o: o.abs_acc_m_s2[:, i] / G_M_S2),
        ("control force (kN)", lambda o: o.control_force_N / 1000.0),
    ]
    for ax, (label, get) in zip(axes, series, strict=True):
        t, y = _after_start(k.t_s, get(k))
        ax.plot(t, y, **EXP_STYLE)
        if s is not None:
            ts, ys = _after_start(s.t_s, get(s))
            ax.plot(ts, ys, **SIM_STYLE)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, linewidth=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    return figure_png_b64(fig)


def frf_png(frf: FrequencyResponse) -> str:
    """Magnitude and phase of a measured frequency response with the model's beside it
    (and the coherence when there is one)."""
    n_rows = 3 if frf.coherence is not None else 2
    fig = Figure(figsize=(8.0, 2.4 * n_rows), layout="constrained")
    axes = fig.subplots(n_rows, 1, sharex=True)
    measured = np.asarray(frf.measured).reshape(len(frf.f_hz), -1)
    model = None if frf.model is None else np.asarray(frf.model).reshape(len(frf.f_hz), -1)
    for j in range(measured.shape[1]):
        name = frf.output_names[j] if j < len(frf.output_names) else f"output {j + 1}"
        color = f"C{j % 10}"
        axes[0].loglog(frf.f_hz, np.abs(measured[:, j]), color=color, lw=0.9, label=name)
        axes[1].semilogx(frf.f_hz, np.degrees(np.angle(measured[:, j])), color=color, lw=0.9)
        if model is not None:
            axes[0].loglog(frf.f_hz, np.abs(model[:, j]), color=color, lw=1.2, ls="--")
            axes[1].semilogx(
                frf.f_hz, np.degrees(np.angle(model[:, j])), color=color, lw=1.2, ls="--"
            )
    if frf.coherence is not None:
        coh = np.asarray(frf.coherence).reshape(len(frf.f_hz), -1)
        axes[2].semilogx(frf.f_hz, coh, lw=0.9)
        axes[2].set_ylabel("coherence")
        axes[2].set_ylim(0, 1.05)
    axes[0].set_ylabel("magnitude")
    axes[1].set_ylabel("phase (deg)")
    axes[-1].set_xlabel("frequency (Hz)")
    axes[0].set_title(f"{frf.input_name} → outputs: measured (solid), model (dashed)", fontsize=9)
    axes[0].legend(fontsize=7, loc="lower left")
    for ax in axes:
        ax.grid(True, which="both", linewidth=0.3)
    return figure_png_b64(fig)
