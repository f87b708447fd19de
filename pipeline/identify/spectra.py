"""Spectral estimation for the identify stage: Welch H1 frequency responses pooled over
runs (every segment's spectra kept), the Welch window's leakage kernel, the H1 standard
error from the coherence, the moving-block bootstrap over segments, and the Jacobian
standard errors of a least-squares fit (shared by the structure and actuator fits).
"""

from __future__ import annotations

import functools
import itertools
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize as so
import scipy.signal as sig

log = logging.getLogger(__name__)

__all__ = [
    "BAND_CONSISTENCY_BANDS",
    "LEAKAGE_CORRECTED_MIN_FRACTION",
    "WelchFRF",
    "band_consistency_stderr",
    "birge_ratio",
    "block_bootstrap",
    "damping_resolution",
    "delta_method_covariance",
    "delta_method_stderr",
    "equivalent_noise_bandwidth_bins",
    "h1_sigma",
    "jacobian_stderr",
    "leakage_kernel",
    "local_birge_ratios",
    "longest_true_run",
    "residual_spectrum",
    "stated_and_statistical",
    "stated_covariance",
    "welch_frf",
]


@dataclass(frozen=True)
class WelchFRF:
    """H1 frequency responses of one input to several outputs, by Welch averaging.

    Only the bins in the requested band are kept. ``Sxx_seg`` ``(n_seg, n_f)``,
    ``Sxy_seg`` and ``Syy_seg`` ``(n_seg, n_f, n_out)`` are the per-segment
    (unnormalised) spectra; ``run_of_segment`` says which run each segment came from.
    """

    f_hz: np.ndarray
    Sxx_seg: np.ndarray
    Sxy_seg: np.ndarray
    Syy_seg: np.ndarray
    fs_hz: float
    nperseg: int
    overlap: float
    window: np.ndarray
    run_of_segment: np.ndarray

    @property
    def n_segments(self) -> int:
        return int(self.Sxx_seg.shape[0])

    @property
    def n_effective(self) -> float:
        """Equivalent number of independent averages (Welch 1967: overlapping
        segments of one run are correlated through the window)."""
        step = max(1, round(self.nperseg * (1.0 - self.overlap)))
        w = self.window
        w2 = float(np.sum(w * w))
        rho = [
            float(np.sum(w[: w.size - j * step] * w[j * step :])) ** 2 / w2**2
            for j in range(1, math.ceil(w.size / step))
        ]
        n_eff = 0.0
        for run in np.unique(self.run_of_segment):
            k = int(np.sum(self.run_of_segment == run))
            corr = 1.0 + 2.0 * sum((1.0 - (j + 1) / k) * r for j, r in enumerate(rho) if j + 1 < k)
            n_eff += k / corr
        return n_eff

    @property
    def df_hz(self) -> float:
        return self.fs_hz / self.nperseg

    def estimate(self, segments: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(H1, coherence)`` from all segments or from the given segment indices."""
        if segments is None:
            sxx, sxy, syy = self.Sxx_seg.sum(0), self.Sxy_seg.sum(0), self.Syy_seg.sum(0)
        else:
            sxx = self.Sxx_seg[segments].sum(0)
            sxy = self.Sxy_seg[segments].sum(0)
            syy = self.Syy_seg[segments].sum(0)
        H = sxy / sxx[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            coh = np.abs(sxy) ** 2 / (sxx[:, None] * syy)
        return H, np.nan_to_num(np.clip(coh, 0.0, 1.0))

    def subset_runs(self, run: int) -> WelchFRF:
        """The same estimate from one run's segments only."""
        keep = self.run_of_segment == run
        return WelchFRF(
            self.f_hz,
            self.Sxx_seg[keep],
            self.Sxy_seg[keep],
            self.Syy_seg[keep],
            self.fs_hz,
            self.nperseg,
            self.overlap,
            self.window,
            self.run_of_segment[keep],
        )


#: Segments transformed at once hold at most about this many samples (memory: a long
#: run's segments are never all copied at once, and a batch's few working copies stay
#: small; each segment's spectra do not depend on the batch).
_BATCH_SAMPLES = 1 << 20
#: A run of at most this many segment samples (all series) keeps its spectra laid out
#: frequency-major, as its one-shot transform once left them, a longer one
#: segment-major: the layout sets the order of the sums over segments, and so their
#: last bits (the committed days' results are those of these layouts).
_FREQUENCY_MAJOR_SAMPLES = 1 << 24


def _segment_spectra(
    x: np.ndarray,
    Y: Sequence[np.ndarray],
    nperseg: int,
    step: int,
    window: np.ndarray,
    sel: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-segment auto and cross spectra in the band ``sel``, the segments taken a
    batch at a time (each segment's transform is independent of the batch). ``Y`` are
    the outputs' column blocks ``(N, n_i)``, side by side (never stacked whole)."""
    n_seg = 1 + (x.size - nperseg) // step
    n_out = sum(y.shape[1] for y in Y)
    if n_seg * nperseg * (n_out + 1) <= _FREQUENCY_MAJOR_SAMPLES:
        sxx = np.empty((sel.size, n_seg)).T
        sxy = np.empty((sel.size, n_seg, n_out), dtype=complex).transpose(1, 0, 2)
        syy = np.empty((sel.size, n_seg, n_out)).transpose(1, 0, 2)
    else:
        sxx = np.empty((n_seg, sel.size))
        sxy = np.empty((n_seg, sel.size, n_out), dtype=complex)
        syy = np.empty((n_seg, sel.size, n_out))
    batch = max(1, _BATCH_SAMPLES // (nperseg * (n_out + 1)))
    offsets = np.arange(nperseg)[None, :]
    wy = window[None, :, None]
    for a in range(0, n_seg, batch):
        b = min(n_seg, a + batch)
        idx = step * np.arange(a, b)[:, None] + offsets
        xs = x[idx]
        xs -= xs.mean(axis=1, keepdims=True)
        xs *= window
        X = np.fft.rfft(xs, axis=1)[:, sel]
        del xs
        ys = np.empty((b - a, nperseg, n_out))  # (batch, nperseg, n_out)
        c = 0
        for y in Y:
            ys[:, :, c : c + y.shape[1]] = y[idx]
            c += y.shape[1]
        ys -= ys.mean(axis=1, keepdims=True)
        ys *= wy
        Yf = np.fft.rfft(ys, axis=1)[:, sel, :]
        del ys
        sxx[a:b] = np.abs(X) ** 2
        np.multiply(np.conj(X)[:, :, None], Yf, out=sxy[a:b])
        syy[a:b] = np.abs(Yf) ** 2
    return sxx, sxy, syy


def _output_blocks(y: np.ndarray | Sequence[np.ndarray]) -> list[np.ndarray]:
    """A run's outputs as 2-D column blocks: one array ``(N, n_out)`` or ``(N,)``, or a
    tuple of such blocks standing side by side."""
    blocks = list(y) if isinstance(y, tuple) else [y]
    return [np.asarray(b, dtype=float).reshape(len(b), -1) for b in blocks]


def welch_frf(
    inputs: Sequence[np.ndarray],
    outputs: Sequence[np.ndarray | Sequence[np.ndarray]],
    fs_hz: float,
    *,
    segment_s: float,
    overlap: float = 0.5,
    band_hz: tuple[float, float] = (0.0, math.inf),
) -> WelchFRF:
    """Welch H1 estimate of input -> outputs, pooled over several runs.

    Equivalent to ``scipy.signal.csd`` / ``welch`` (Hann window, constant detrend per
    segment) summed over runs; the segments of each run are kept separately.

    Parameters
    ----------
    inputs, outputs
        Per run: input ``(N,)`` and outputs ``(N, n_out)`` (or ``(N,)``, or a tuple of
        such column blocks, side by side), finite, on a uniform time base at ``fs_hz``.
    segment_s
        Segment length (s); reduced to a quarter of the shortest run if longer.
    overlap
        Fraction of overlap of consecutive segments.
    band_hz
        Keep the bins with ``band_hz[0] <= f <= band_hz[1]``.
    """
    if len(inputs) != len(outputs) or not inputs:
        raise ValueError("welch_frf: give one output array per input array (at least one run)")
    xs = [np.asarray(x, dtype=float) for x in inputs]
    ys = [_output_blocks(y) for y in outputs]
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        shapes = [b.shape for b in y]
        if x.ndim != 1 or not y or any(b.shape[0] != x.size for b in y):
            raise ValueError(
                f"welch_frf: run {i}: input {x.shape} and outputs {shapes} differ in length"
            )
        if not (np.all(np.isfinite(x)) and all(np.all(np.isfinite(b)) for b in y)):
            raise ValueError(f"welch_frf: run {i} has non-finite samples")
    n_min = min(x.size for x in xs)
    nperseg = round(segment_s * fs_hz)
    if nperseg > n_min // 4:
        reduced = max(n_min // 4, 1)
        log.info(
            "Welch segment %d samples > a quarter of the shortest run (%d); using %d",
            nperseg,
            n_min,
            reduced,
        )
        nperseg = reduced
    if nperseg < 64:
        raise ValueError(f"welch_frf: runs too short for a spectral estimate ({n_min} samples)")
    step = max(1, round(nperseg * (1.0 - overlap)))
    window = sig.get_window("hann", nperseg)
    f_all = np.fft.rfftfreq(nperseg, 1.0 / fs_hz)
    sel = np.flatnonzero((f_all >= band_hz[0]) & (f_all <= band_hz[1]) & (f_all > 0))
    if sel.size < 3:
        raise ValueError(
            f"welch_frf: band {band_hz} Hz holds fewer than 3 bins at "
            f"{fs_hz / nperseg:.4g} Hz resolution"
        )
    parts = [
        _segment_spectra(x, y, nperseg, step, window, sel) for x, y in zip(xs, ys, strict=True)
    ]
    run_of = np.concatenate([np.full(p[0].shape[0], i) for i, p in enumerate(parts)])
    return WelchFRF(
        f_hz=f_all[sel],
        Sxx_seg=np.concatenate([p[0] for p in parts]),
        Sxy_seg=np.concatenate([p[1] for p in parts]),
        Syy_seg=np.concatenate([p[2] for p in parts]),
        fs_hz=float(fs_hz),
        nperseg=nperseg,
        overlap=float(overlap),
        window=window,
        run_of_segment=run_of,
    )


def longest_true_run(mask: np.ndarray) -> slice:
    """The longest run of True in ``mask`` (empty for none): the gap-free stretch of a
    run the spectra are taken over."""
    if not mask.any():
        return slice(0, 0)
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    i = int(np.argmax(ends - starts))
    return slice(int(starts[i]), int(ends[i]))


def leakage_kernel(
    window: np.ndarray, fs_hz: float, *, half_width_bins: int = 5, per_bin: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """Offsets (Hz) and weights (sum 1) of the window's spectral kernel |W(nu)|^2
    (read-only arrays, made once a process for each window and rate: the structure's
    fit, its refit on the scaled masses and the masses' scale share one)."""
    w = np.ascontiguousarray(window, dtype=float)
    return _leakage_kernel(w.tobytes(), float(fs_hz), int(half_width_bins), int(per_bin))


@functools.lru_cache(maxsize=8)
def _leakage_kernel(
    window_bytes: bytes, fs_hz: float, half_width_bins: int, per_bin: int
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`leakage_kernel` of the window given by its float64 bytes."""
    window = np.frombuffer(window_bytes, dtype=float)
    n = window.size
    df = fs_hz / n
    offs = df * np.arange(-half_width_bins * per_bin, half_width_bins * per_bin + 1) / per_bin
    # W(nu) = sum_n w[n] exp(-2 pi i nu n / fs); |W| is symmetric in nu
    ph = np.exp(-2j * np.pi * np.outer(offs, np.arange(n)) / fs_hz)
    W2 = np.abs(ph @ window) ** 2
    weights = W2 / W2.sum()
    offs.setflags(write=False)
    weights.setflags(write=False)
    return offs, weights


def h1_sigma(H: np.ndarray, coh: np.ndarray, n_avg: float) -> np.ndarray:
    """Standard error of Re/Im of H1 (Bendat & Piersol): |H| sqrt((1-g2)/(2 n g2))."""
    g2 = np.clip(coh, 1e-6, 1.0 - 1e-9)
    return np.abs(H) * np.sqrt((1.0 - g2) / (2.0 * max(n_avg, 1.0) * g2))


def block_bootstrap(rng: np.random.Generator, run_of: np.ndarray, block: int) -> np.ndarray:
    """Segment indices of one moving-block bootstrap replicate, drawn per run."""
    out = []
    for run in np.unique(run_of):
        idx = np.flatnonzero(run_of == run)
        n = idx.size
        b = max(1, min(block, n))
        n_blocks = math.ceil(n / b)
        starts = rng.integers(0, n - b + 1, n_blocks)
        pick = (starts[:, None] + np.arange(b)[None, :]).ravel()[:n]
        out.append(idx[pick])
    return np.concatenate(out)


def birge_ratio(reduced_chi2: float) -> float:
    """``sqrt(max(1, reduced_chi2))``: the factor that widens a fit's statistical standard
    errors to cover the misfit its reduced chi-square shows (Birge 1932). A fit whose
    residuals are as large as the data's own scatter (chi2_red <= 1) keeps its errors;
    a non-finite chi-square gives NaN (no honest error can be stated)."""
    if not math.isfinite(reduced_chi2):
        return math.nan
    return math.sqrt(max(1.0, float(reduced_chi2)))


#: Disjoint contiguous sub-bands of :func:`band_consistency_stderr`: each must hold
#: enough bins to determine every parameter of the fit; three measured on the actuator
#: test (0.75-54 Hz, 209 bins: 70 a band).
BAND_CONSISTENCY_BANDS = 3


def band_consistency_stderr(
    refit: Callable[[slice], np.ndarray], n_bins: int, n_bands: int = BAND_CONSISTENCY_BANDS
) -> np.ndarray:
    """The standard error of a frequency-domain fit's parameters from the consistency of
    its sub-bands: ``refit(bins)`` fits the model to the contiguous slice ``bins`` of the
    ``n_bins`` fitted bins alone and returns the parameters; the sub-band estimates' sample
    standard deviation over ``sqrt(n_bands)`` is returned (a jackknife over disjoint
    bands: the error of their mean, which the full fit's estimate is).

    A model that describes the data has the same parameters in every band up to the
    statistical error, and then this is the statistical error again. A model that does
    not (unmodelled dynamics, an estimator's bias or a compensated filter's residual that
    changes across the band) gets a band-dependent estimate, and the scatter counts it:
    model-form error that a reduced chi-square near 1 does not show, because each band's
    misfit is absorbed by the parameters."""
    edges = np.linspace(0, n_bins, n_bands + 1).round().astype(int)
    est = np.array([np.ravel(refit(slice(int(a), int(b)))) for a, b in itertools.pairwise(edges)])
    return est.std(axis=0, ddof=1) / math.sqrt(n_bands)


#: :func:`local_birge_ratios` judges a mode on the bins within this many half-power
#: bandwidths ``2 zeta f`` of its frequency (each side), and on at least
#: :data:`LOCAL_BIRGE_MIN_BINS` bins each side.
LOCAL_BIRGE_HALF_POWER_BANDS = 2.0
LOCAL_BIRGE_MIN_BINS = 3


def local_birge_ratios(
    f_hz: np.ndarray,
    weighted_residual: np.ndarray,
    mask: np.ndarray,
    frequencies_hz: np.ndarray,
    damping_ratios: np.ndarray,
) -> np.ndarray:
    """Each mode's Birge ratio :func:`birge_ratio` of the fit's residual near its
    resonance alone: the reduced chi-square of the weighted complex residual
    ``weighted_residual`` ``(n_f, n_out)`` (model minus measured over the H1 standard
    error, at ``f_hz``; entries where ``mask`` is false are not fitted) over the bins
    within :data:`LOCAL_BIRGE_HALF_POWER_BANDS` half-power bandwidths of the mode
    (at least :data:`LOCAL_BIRGE_MIN_BINS` bins each side), two real degrees of freedom
    a complex residual. 1 for a mode with no fitted bin.

    A mode's frequency and damping are set by the few bins around its peak; a model
    that misses the peak's shape there (non-classical damping, an unmodelled coupling)
    leaves a local misfit that the reduced chi-square over the whole band, mostly bins
    the model explains, dilutes. Widening that mode's errors by its local ratio states
    that model-form error where it acts."""
    f = np.asarray(f_hz, float)
    df = float(np.median(np.diff(f))) if f.size > 1 else 0.0
    r2 = np.where(mask, np.abs(weighted_residual) ** 2, 0.0)
    out = np.ones(len(frequencies_hz))
    for i, (fr, z) in enumerate(zip(frequencies_hz, damping_ratios, strict=True)):
        half = max(LOCAL_BIRGE_HALF_POWER_BANDS * 2.0 * float(z) * float(fr),
                   LOCAL_BIRGE_MIN_BINS * df)  # fmt: skip
        near = np.abs(f - float(fr)) <= half
        n = int(mask[near].sum())
        if n > 0:
            out[i] = birge_ratio(float(r2[near].sum()) / (2.0 * n))
    return out


def stated_and_statistical(
    bootstrap: Mapping[str, Any], jacobian: Mapping[str, Any], reduced_chi2: float
) -> tuple[dict[str, Any], dict[str, Any], float]:
    """``(stated, statistical, birge)`` standard errors of one fit.

    ``statistical`` are the bootstrap errors where computed, else the Jacobian ones
    (which :func:`jacobian_stderr` scaled by the reduced chi-square) taken back to the
    data's own scatter; ``stated`` are those times :func:`birge_ratio`, so that a fit
    whose model cannot explain the data (chi2_red > 1) states errors that include the
    model-form error."""
    birge = birge_ratio(reduced_chi2)
    if bootstrap:
        statistical = {k: np.asarray(v, float) for k, v in bootstrap.items()}
    else:
        unscale = 1.0 / math.sqrt(reduced_chi2) if reduced_chi2 > 0 else math.nan
        statistical = {k: np.asarray(v, float) * unscale for k, v in jacobian.items()}
    stated = {k: v * birge for k, v in statistical.items()}
    return stated, statistical, birge


def equivalent_noise_bandwidth_bins(window: np.ndarray) -> float:
    """The window's equivalent noise bandwidth in frequency bins,
    ``N sum w^2 / (sum w)^2`` (1.5 for a Hann window)."""
    w = np.asarray(window, dtype=float)
    return float(w.size * np.sum(w * w) / np.sum(w) ** 2)


def delta_method_stderr(
    g: Callable[[np.ndarray], Any], theta: np.ndarray, cov: np.ndarray, eps: float = 1e-6
) -> np.ndarray:
    """Standard errors of ``g(theta)`` (flattened) by the delta method: the central
    difference Jacobian ``J`` of ``g`` (step ``eps`` in each parameter) and
    ``sqrt(diag(J cov J^T))``."""
    J = _central_jacobian(g, theta, eps)
    return np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", J, cov, J), 0.0))


def _central_jacobian(g: Callable[[np.ndarray], Any], theta: np.ndarray, eps: float) -> np.ndarray:
    """The central-difference Jacobian of ``g`` (flattened), step ``eps`` a parameter."""
    return np.column_stack(
        [
            (np.ravel(g(theta + eps * e)) - np.ravel(g(theta - eps * e))) / (2 * eps)
            for e in np.eye(theta.size)
        ]
    )


def delta_method_covariance(
    g: Callable[[np.ndarray], Any], theta: np.ndarray, cov: np.ndarray, eps: float = 1e-6
) -> np.ndarray:
    """Covariance of ``g(theta)`` (flattened) by the delta method, ``J cov J^T``, with
    ``J`` the central-difference Jacobian of ``g`` (as :func:`delta_method_stderr`)."""
    J = _central_jacobian(g, theta, eps)
    out: np.ndarray = J @ cov @ J.T
    return 0.5 * (out + out.T)


def stated_covariance(
    cov_jacobian: np.ndarray, reduced_chi2: float, stated_sd: np.ndarray
) -> np.ndarray:
    """The covariance behind a fit's stated errors: the Jacobian covariance (which
    :func:`jacobian_stderr` scaled by the reduced chi-square) taken to the stated scale
    (``birge_ratio**2 / chi2_red``, :func:`stated_and_statistical`), then each standard
    deviation set to the stated one ``stated_sd`` where that is finite (the bootstrap's
    times the Birge ratio), the Jacobian's correlations kept."""
    cov = np.asarray(cov_jacobian, float)
    scale = birge_ratio(reduced_chi2) ** 2 / reduced_chi2 if reduced_chi2 > 0 else 1.0
    base = cov * scale
    sd_base = np.sqrt(np.maximum(np.diag(base), 0.0))
    sd = np.where(np.isfinite(stated_sd), np.asarray(stated_sd, float), sd_base)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = base / np.outer(sd_base, sd_base)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    return corr * np.outer(sd, sd)


def jacobian_stderr(res: so.OptimizeResult) -> tuple[np.ndarray, np.ndarray, float]:
    """Covariance of the parameters (scaled by the reduced chi-square) and chi2_red."""
    J = res.jac
    dof = max(J.shape[0] - J.shape[1], 1)
    chi2 = float(2.0 * res.cost / dof)
    cov = np.linalg.pinv(J.T @ J) * chi2
    return cov, np.sqrt(np.diag(cov)), chi2


#: Frequency bands of :func:`residual_spectrum` over a fit's band.
RESIDUAL_SPECTRUM_BANDS = 24


def residual_spectrum(
    f_hz: np.ndarray,
    residual: np.ndarray,
    fitted: np.ndarray,
    band_hz: tuple[float, float],
    names: Sequence[str],
    n_bands: int = RESIDUAL_SPECTRUM_BANDS,
) -> dict[str, Any]:
    """A fit's normalised residual against frequency, binned (JSON-ready).

    ``residual`` ``(n_f, n_out)`` is ``(model - measured) / sigma`` (complex; sigma the
    H1 standard error of Re and Im), ``fitted`` ``(n_f, n_out)`` the bins the fit used.
    Per band of ``n_bands`` equal bands over ``band_hz`` and per output (``names``),
    and combined over the outputs: the mean of ``|r|^2 / 2`` over the fitted bins
    (the band's reduced chi-square: 1 where the model explains the data to its noise,
    ``None`` for a band without fitted bins), and the number of values averaged."""
    f = np.asarray(f_hz, float)
    r2 = np.abs(np.asarray(residual).reshape(f.size, -1)) ** 2 / 2.0
    used = np.asarray(fitted, bool).reshape(f.size, -1)
    edges = np.linspace(float(band_hz[0]), float(band_hz[1]), n_bands + 1)
    band = np.clip(np.searchsorted(edges, f, side="right") - 1, 0, n_bands - 1)
    inside = (f >= edges[0]) & (f <= edges[-1])

    def means(cols: np.ndarray) -> tuple[list[float | None], list[int]]:
        vals: list[float | None] = []
        counts: list[int] = []
        for b in range(n_bands):
            sel = used[:, cols] & ((band == b) & inside)[:, None]
            k = int(sel.sum())
            counts.append(k)
            vals.append(float(r2[:, cols][sel].mean()) if k else None)
        return vals, counts

    per_output = {}
    for j, name in enumerate(names):
        per_output[str(name)] = means(np.array([j]))[0]
    combined, counts = means(np.arange(used.shape[1]))
    return {
        "quantity": "mean |r|^2 / 2 of the normalised residual r = (model - measured) / "
        "sigma over the fitted bins of each band (1: the model explains the data to its "
        "noise)",
        "band_edges_hz": edges.tolist(),
        "combined": combined,
        "n_values": counts,
        "outputs": per_output,
    }


#: With the leakage correction on, the fit models the window's smearing of the FRF (the
#: model is convolved with the window's kernel, :func:`leakage_kernel`), so a mode
#: narrower than one resolution cell is still resolved, down to this fraction of it.
#: Measured: the committed day's mode 1 has a half-power band of 0.49 of the cell and its
#: damping is found within 6 % of truth; below a quarter cell the smeared peak is the
#: window's own shape and the damping is no longer identifiable from it.
LEAKAGE_CORRECTED_MIN_FRACTION = 0.25


def damping_resolution(
    frequencies_hz: np.ndarray,
    damping_ratios: np.ndarray,
    wf: WelchFRF,
    shortest_run_s: float,
    segment_s: float,
    leakage_corrected: bool = False,
) -> dict[str, Any]:
    """Whether the FRF resolves each mode's half-power bandwidth ``2 zeta f``.

    The resolution is the Welch bin ``df`` times the window's equivalent noise
    bandwidth in bins (1.5 for Hann): a mode narrower than that is smeared by the
    window, and its damping is biased high by more than the fit's statistics say,
    unless the fit models the smearing (``leakage_corrected``: then down to
    :data:`LEAKAGE_CORRECTED_MIN_FRACTION` of the resolution). Per mode: ``resolved``,
    and for an unresolved one the segment it would need and the reason: the record is
    too short (that segment is longer than a quarter of the shortest run, the longest
    :func:`welch_frf` uses) or the configured ``welch_segment_s`` is."""
    enbw = equivalent_noise_bandwidth_bins(wf.window)
    fraction = LEAKAGE_CORRECTED_MIN_FRACTION if leakage_corrected else 1.0
    resolution = fraction * enbw * wf.df_hz
    bandwidth = 2.0 * np.asarray(damping_ratios, float) * np.asarray(frequencies_hz, float)
    modes = []
    for r, (f, bw) in enumerate(zip(frequencies_hz, bandwidth, strict=True)):
        resolved = bool(bw >= resolution)
        item: dict[str, Any] = {
            "mode": r + 1,
            "frequency_hz": float(f),
            "half_power_bandwidth_hz": float(bw),
            "resolved": resolved,
        }
        if not resolved:
            need_s = fraction * enbw / bw if bw > 0 else math.inf
            item["segment_needed_s"] = float(need_s)
            if need_s > shortest_run_s / 4.0:
                item["reason"] = (
                    f"record too short: a {need_s:.4g} s Welch segment would resolve the "
                    f"{bw:.4g} Hz half-power band; four of them need {4 * need_s:.4g} s, "
                    f"the shortest identification run is {shortest_run_s:.4g} s"
                )
            else:
                item["reason"] = (
                    f"Welch segment too short: {1.0 / wf.df_hz:.4g} s (welch_segment_s "
                    f"{segment_s:g}) gives {resolution:.4g} Hz resolution; "
                    f"{need_s:.4g} s would resolve the {bw:.4g} Hz half-power band"
                )
        modes.append(item)
    return {
        "resolution_hz": float(resolution),
        "df_hz": float(wf.df_hz),
        "enbw_bins": float(enbw),
        "criterion": "half-power bandwidth 2 zeta f >= df x window ENBW (bins)"
        + (
            f" x {LEAKAGE_CORRECTED_MIN_FRACTION:g} (the fit models the window's leakage)"
            if leakage_corrected
            else ""
        ),
        "modes": modes,
    }
