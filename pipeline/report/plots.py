"""Report figures, rendered off-screen (matplotlib's Agg canvas, no pyplot state) and
embedded in the HTML as base64 PNG ``data:`` URIs so the report is self-contained."""

from __future__ import annotations

import base64
import io

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, NullFormatter, NullLocator

from pipeline.data import G_M_S2, FrequencyResponse, LoopHealth, TrialResult, shown_control_force_N
from pipeline.response import response_rows

EXP_STYLE = {"color": "black", "linewidth": 0.9, "label": "experiment"}
REF_STYLE = {"color": "0.65", "linewidth": 0.8, "label": "uncontrolled"}
SIM_STYLE = {"color": "tab:red", "linewidth": 0.9, "linestyle": "--", "label": "simulation"}


def figure_png_b64(fig: Figure, dpi: int = 100) -> str:
    """A figure as a base64-encoded PNG (no timestamp metadata: reproducible bytes)."""
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    # fast zlib level: line plots compress well anyway, and encoding dominated
    fig.savefig(
        buf, format="png", dpi=dpi, metadata={"Software": None}, pil_kwargs={"compress_level": 2}
    )
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _after_start(t: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    """The samples with ``t >= 0`` (views where they are one run, the usual case)."""
    m = response_rows(t)
    return (np.asarray(t)[m], *(np.asarray(y)[m] for y in ys))


#: Time histories longer than this are drawn as a min/max envelope of this many bins
#: (a few per pixel column: the picture is the same, the rendering much faster).
ENVELOPE_BINS = 1500


def envelope(
    t: np.ndarray, y: np.ndarray, n_bins: int = ENVELOPE_BINS
) -> tuple[np.ndarray, np.ndarray]:
    """Min/max envelope of ``y`` in ``n_bins`` equal bins (two points a bin, at the
    bin's mid time); NaN-aware. Short signals are returned unchanged."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.size <= 2 * n_bins:
        return t, y
    starts = np.linspace(0, y.size, n_bins + 1).astype(int)[:-1]
    with np.errstate(invalid="ignore"):
        lo = np.fmin.reduceat(y, starts)
        hi = np.fmax.reduceat(y, starts)
    ends = np.append(starts[1:], y.size) - 1
    tm = 0.5 * (t[starts] + t[ends])
    return np.repeat(tm, 2), np.column_stack([lo, hi]).ravel()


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


def time_histories_png(
    result: TrialResult,
    floor: int | None = None,
    *,
    control_floor: int = 1,
    reference: TrialResult | None = None,
) -> str | None:
    """The paper's Fig. 4 for one trial: top-floor relative displacement and absolute
    acceleration and the control force on the control floor (the piston's ``k_h x_a``
    under the paper's command formulation), experiment against
    simulation, over ``t >= 0``; ``None`` without kinematics.

    ``reference``: the uncontrolled trial of the same excitation, drawn (experiment)
    in grey behind, so the reduction shows.
    """
    k, s = result.kinematics, result.simulation
    if k is None:
        return None
    i = (floor if floor is not None else k.n_stories) - 1
    ref = reference.kinematics if reference is not None else None
    force_label = (
        f"control force, floor {control_floor} (kN)"
        if k.piston_force_N is None
        else "piston force k_h x_a (kN)"
    )
    # fixed margins: a constrained layout costs as much as drawing the figure
    fig = Figure(figsize=(10.0, 7.0))
    fig.subplots_adjust(left=0.08, right=0.985, top=0.985, bottom=0.07, hspace=0.08)
    axes = fig.subplots(3, 1, sharex=True)
    series = [
        (f"floor {i + 1} rel. displacement (cm)", lambda o: o.rel_disp_m[:, i] * 100.0),
        (f"floor {i + 1} abs. acceleration (g)", lambda o: o.abs_acc_m_s2[:, i] / G_M_S2),
        (force_label, lambda o: shown_control_force_N(o) / 1000.0),
    ]
    for j, (ax, (label, get)) in enumerate(zip(axes, series, strict=True)):
        # one full-length signal at a time (a long run's are 3.6 M samples each)
        if ref is not None and ref.rel_disp_m.shape[1] > i and j < 2:
            tr, yr = _after_start(ref.t_s, get(ref))
            ax.plot(*envelope(tr, yr), **REF_STYLE)
            del tr, yr
        t, y = _after_start(k.t_s, get(k))
        ax.plot(*envelope(t, y), **EXP_STYLE)
        peak = np.nanmax(np.abs(y)) if y.size and np.isfinite(y).any() else float("nan")
        del t, y
        if s is not None:
            ts, ys = _after_start(s.t_s, get(s))
            ax.plot(*envelope(ts, ys), **SIM_STYLE)
            del ts, ys
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, linewidth=0.3)
        if np.isfinite(peak):
            ax.text(0.005, 0.97, f"experiment peak {peak:.3f}", transform=ax.transAxes,
                    fontsize=8, va="top", ha="left")  # fmt: skip
    handles, labels = axes[0].get_legend_handles_labels()
    if ref is not None and reference is not None:
        labels = [
            f"uncontrolled ({reference.outcome.stem}), experiment" if lb == REF_STYLE["label"]
            else lb for lb in labels
        ]  # fmt: skip
    axes[0].legend(handles, labels, loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    return figure_png_b64(fig)


#: Bins of a measured FRF with a lower coherence are drawn faint (unexcited or noisy).
COHERENCE_FAINT = 0.5


def frf_png(frf: FrequencyResponse) -> str:
    """Magnitude and phase of a measured frequency response with the model's beside it
    (and the coherence when there is one; measured bins with a coherence below
    :data:`COHERENCE_FAINT` are drawn faint: there the estimate is noise)."""
    n_rows = 3 if frf.coherence is not None else 2
    fig = Figure(figsize=(10.0, 2.4 * n_rows))
    fig.subplots_adjust(
        left=0.08,
        right=0.985,
        top=1 - 0.3 / (2.4 * n_rows),
        bottom=0.5 / (2.4 * n_rows),
        hspace=0.1,
    )
    axes = fig.subplots(n_rows, 1, sharex=True)
    f_all = np.asarray(frf.f_hz, dtype=float)
    idx = frf_plot_index(f_all)
    f_hz = f_all[idx]
    measured = np.asarray(frf.measured).reshape(len(f_all), -1)[idx]
    model = None if frf.model is None else np.asarray(frf.model).reshape(len(f_all), -1)[idx]
    coh = None if frf.coherence is None else np.asarray(frf.coherence).reshape(len(f_all), -1)[idx]
    for j in range(measured.shape[1]):
        name = frf.output_names[j] if j < len(frf.output_names) else f"output {j + 1}"
        color = f"C{j % 10}"
        mag = np.abs(measured[:, j])
        phase = np.degrees(np.angle(measured[:, j]))
        good = np.ones(len(f_hz), dtype=bool)
        if coh is not None:
            good = coh[:, j if coh.shape[1] > 1 else 0] >= COHERENCE_FAINT
        if not good.all():
            axes[0].loglog(f_hz, mag, color=color, lw=0.6, alpha=0.25)
            axes[1].semilogx(f_hz, phase, color=color, lw=0.6, alpha=0.25)
        axes[0].loglog(f_hz, np.where(good, mag, np.nan), color=color, lw=0.9, label=name)
        axes[1].semilogx(f_hz, np.where(good, phase, np.nan), color=color, lw=0.9)
        if model is not None:
            axes[0].loglog(f_hz, np.abs(model[:, j]), color="k", lw=0.9, ls="--", alpha=0.8)
            axes[1].semilogx(
                f_hz, np.degrees(np.angle(model[:, j])), color="k", lw=0.9, ls="--", alpha=0.8
            )
    if coh is not None:
        axes[2].semilogx(f_hz, coh, color="0.3", lw=0.9)
        axes[2].axhline(COHERENCE_FAINT, color="0.6", lw=0.6, ls=":")
        axes[2].set_ylabel("coherence" if coh.shape[1] > 1 or measured.shape[1] == 1
                           else "coherence (lowest\nover the outputs)")  # fmt: skip
        axes[2].set_ylim(0, 1.05)
    axes[0].set_ylabel("magnitude")
    axes[1].set_ylabel("phase (deg)")
    axes[-1].set_xlabel("frequency (Hz)")
    title = f"{frf.input_name} → outputs: measured (solid), model (black dashed)"
    if coh is not None:
        title += f"; faint: coherence < {COHERENCE_FAINT:g}"
    axes[0].set_title(title, fontsize=9)
    axes[0].legend(fontsize=7, loc="lower left")
    # plain tick labels: the default log-axis labels go through mathtext, which costs
    # more than the rest of the figure
    plain = FuncFormatter(lambda v, _pos: f"{v:g}")
    for ax in axes:
        ax.grid(True, which="both", linewidth=0.3)
        ax.xaxis.set_major_formatter(plain)
        ax.xaxis.set_minor_formatter(NullFormatter())
    axes[0].yaxis.set_major_formatter(plain)
    axes[0].yaxis.set_minor_formatter(NullFormatter())
    return figure_png_b64(fig)


def loop_png(health: LoopHealth) -> str | None:
    """The identified loop's frequency response ``L(e^{jwT})`` (law's small-signal gain
    times the loop from the force command to the controller's inputs): Bode magnitude
    and phase with the gain crossover and the critical (phase -180 degrees) frequency
    marked, and the Nyquist plot near -1; ``None`` without a response."""
    f = np.asarray(health.f_hz, dtype=float)
    L = np.asarray(health.loop_response, dtype=complex)
    if f.size < 2 or L.size != f.size:
        return None
    fig = Figure(figsize=(10.0, 4.6))
    fig.subplots_adjust(left=0.08, right=0.985, top=0.93, bottom=0.11, wspace=0.25, hspace=0.1)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.6, 1.0))
    ax_mag = fig.add_subplot(grid[0, 0])
    ax_ph = fig.add_subplot(grid[1, 0], sharex=ax_mag)
    ax_ny = fig.add_subplot(grid[:, 1])
    mag = np.abs(L)
    phase = np.degrees(np.unwrap(np.angle(L)))
    ax_mag.loglog(f, mag, color="black", lw=0.9)
    ax_mag.axhline(1.0, color="0.5", lw=0.6, ls=":")
    ax_ph.semilogx(f, phase, color="black", lw=0.9)
    gm = health.gain_margin
    for k in range(-3, 2):
        ax_ph.axhline(-180.0 + 360.0 * k, color="0.5", lw=0.6, ls=":")
    ax_ph.set_ylim(max(phase.min(), -540.0) - 20.0, min(phase.max(), 180.0) + 20.0)
    for freq, color, label in (
        (health.crossover_hz, "tab:blue", "gain crossover"),
        (health.critical_hz, "tab:red", "critical (phase -180°)"),
    ):
        if np.isfinite(freq):
            for ax in (ax_mag, ax_ph):
                ax.axvline(freq, lw=0.8, ls="--", color=color)
            ax_mag.plot([], [], lw=0.8, ls="--", color=color, label=f"{label} {freq:.2f} Hz")
    ax_mag.set_ylabel("|L|")
    ax_ph.set_ylabel("phase of L (deg)")
    ax_ph.set_xlabel("frequency (Hz)")
    ax_mag.legend(fontsize=7, loc="lower left")
    pm = health.phase_margin_deg
    ax_mag.set_title(f"identified loop: gain margin {gm:.2f}, phase margin {pm:.1f}°", fontsize=9)
    ax_ny.plot(L.real, L.imag, color="black", lw=0.9, label="L, 0 to Nyquist frequency")
    ax_ny.plot([-1.0], [0.0], "x", color="tab:red", ms=8, label="-1")
    if np.isfinite(gm) and gm > 0:
        ax_ny.plot([-1.0 / gm], [0.0], "o", color="tab:red", ms=4, mfc="none",
                   label=f"-1 / gain margin ({health.critical_hz:.2f} Hz)")  # fmt: skip
    theta = np.linspace(0, 2 * np.pi, 200)
    ax_ny.plot(np.cos(theta), np.sin(theta), color="0.7", lw=0.5, ls=":")
    r = 2.5 * max(1.0, 1.0 / gm if np.isfinite(gm) and gm > 0 else 1.0)
    ax_ny.set_xlim(-r, r)
    ax_ny.set_ylim(-r, r)
    ax_ny.set_aspect("equal", adjustable="box")
    ax_ny.set_xlabel("Re L")
    ax_ny.set_ylabel("Im L")
    ax_ny.set_title("Nyquist (near -1)", fontsize=9)
    ax_ny.legend(fontsize=7, loc="upper right")
    plain = FuncFormatter(lambda v, _pos: f"{v:g}")
    for ax in (ax_mag, ax_ph):
        ax.grid(True, which="major", linewidth=0.3)
        ax.xaxis.set_major_formatter(plain)
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax_mag.yaxis.set_major_formatter(plain)
    ax_mag.yaxis.set_minor_formatter(NullFormatter())
    # no minor ticks on the log axes: unlabelled, and most of the figure's drawing time
    for axis in (ax_mag.xaxis, ax_mag.yaxis, ax_ph.xaxis):
        axis.set_minor_locator(NullLocator())
    ax_mag.tick_params(labelbottom=False)
    ax_ny.grid(True, linewidth=0.3)
    return figure_png_b64(fig)


def residual_spectrum_png(residual_spectrum: dict) -> str | None:
    """The fits' binned normalised residual against frequency (the identified-model
    section): per fit (``structure``, ``actuator``) a panel of the band means of
    ``|r|^2 / 2`` per output and combined, on a log scale with the line 1 (the model
    explains the data to its noise). ``None`` without a fit to show."""
    fits = [
        (name, spec)
        for name, spec in residual_spectrum.items()
        if isinstance(spec, dict) and spec.get("band_edges_hz")
    ]
    if not fits:
        return None
    fig = Figure(figsize=(9.0, 2.6 * len(fits)), layout="constrained")
    for k, (name, spec) in enumerate(fits):
        ax = fig.add_subplot(len(fits), 1, k + 1)
        edges = np.asarray(spec["band_edges_hz"], float)
        mid = 0.5 * (edges[:-1] + edges[1:])

        def values(v: list) -> np.ndarray:
            return np.array([np.nan if x is None else float(x) for x in v])

        outputs = spec.get("outputs", {})
        if len(outputs) > 1:
            for out, v in outputs.items():
                ax.plot(mid, values(v), marker=".", linewidth=0.7, label=out)
        ax.plot(mid, values(spec["combined"]), "k-", marker="o", linewidth=1.4, label="combined")
        ax.axhline(1.0, color="0.5", linestyle=":", linewidth=1.0)
        ax.set_yscale("log")
        ax.set_xlim(edges[0], edges[-1])
        ax.set_ylabel("mean |r|² / 2")
        ax.set_title(f"{name} fit: normalised residual by frequency band", fontsize=9)
        ax.legend(fontsize=7, ncol=4, loc="upper right")
        ax.grid(True, which="both", alpha=0.3)
    ax.set_xlabel("frequency (Hz)")
    return figure_png_b64(fig)
