r"""Identify stage: the rig's structural model, tendons and actuator from the day's runs.

Structure (``kind = "identification"`` runs: white-noise base excitation, actuator
locked, tendons attached)
    1. **Frequency-response functions.** H1 estimates from Welch cross-spectra (Hann
       window, ``welch_segment_s`` long, ``welch_overlap``), base acceleration to floor
       absolute acceleration and to floor relative displacement, with the coherence
       (:func:`welch_frf`). Every segment's spectra are kept for the bootstrap.
    2. **Starting values.** Modal peak picking on the summed acceleration FRF (parabolic
       peak interpolation, half-power damping), quadrature mode shapes, the stiffness
       matrix :math:`K = M \Phi \Omega^2 \Phi^{-1}` projected on the shear-building form,
       refined so the model's frequencies match the picked peaks.
    3. **Physical-model fit.** Story stiffnesses (as tested) and modal damping ratios,
       with the weighed masses, by nonlinear least squares
       (:func:`scipy.optimize.least_squares`) on the complex FRFs in windows around the
       modes (``mode_window_frac``), each bin weighted by its H1 standard error from the
       coherence, :math:`\sigma_H = |H| \sqrt{(1-\gamma^2) / (2 n_d \gamma^2)}`. The model
       is the shear building

       .. math:: H_x(\omega) = -\sum_r \frac{\phi_r \Gamma_r}
                 {\omega_r^2 - \omega^2 + 2 i \zeta_r \omega_r \omega}, \qquad
                 H_a = 1 - \omega^2 H_x ,

       and with ``leakage_correction`` the model is smeared by the Welch window's
       spectral kernel :math:`|W(\nu)|^2` exactly as the estimator smears the true FRF
       (:math:`E[\hat S_{xy}] = |W|^2 * S_{xy}`): with 0.8 % damping the half-power
       bandwidth of the first mode (about 0.04 Hz) is narrower than any practical Welch
       resolution, and an uncorrected fit would over-estimate its damping.
    4. **Uncertainty.** Standard errors from the Jacobian (scaled by the reduced
       chi-square) and from a seeded block bootstrap over the Welch segments (refit per
       replicate); ``IdentifiedModel.stderr`` holds the bootstrap values where computed.

Tendons and actuator (``kind = "actuator_identification"``: table still, actuator
following an open-loop command)
    * k_h = n k_c cos^2(theta) by least squares of the horizontal force on
      ``x_a - x_1`` (both zero-phase low-passed; an offset is fitted too);
    * the actuator path :math:`x_a = g\,e^{-s\tau}/(1 + s/\omega_a)\,x_{cmd}` by complex
      least squares on the command-to-piston H1 FRF (recorded, i.e. raw, channels; the
      ratio of their analog anti-alias filters is divided out), started from the
      magnitude roll-off and the phase slope.

Without an actuator run the tendons' k_h comes from the load cells of the locked
identification run (force on ``x_a - x_1`` there) when they exist, else from the
nominal ``rig`` record; the actuator is :data:`DEFAULT_ACTUATOR`. Both are marked in
the model's ``steps`` as "nominal, not identified".
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so
import scipy.signal as sig

from pipeline.config import IdentifyConfig
from pipeline.data import (
    ActuatorModel,
    FrequencyResponse,
    IdentifiedModel,
    Kinematics,
    ProcessingStep,
    Trial,
)
from pipeline.formats.outputs import NOT_IDENTIFIED, model_summary
from pipeline.physics.models import DEFAULT_ACTUATOR, frame_model, tested_model
from pipeline.physics.structure import (
    StructuralModel,
    modal_damping_matrix,
    shear_stiffness_matrix,
)

log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_ACTUATOR",
    "ActuatorID",
    "ActuatorPathID",
    "IdentificationRun",
    "IdentifyConfig",
    "StructureID",
    "TendonID",
    "WelchFRF",
    "actuator_frf",
    "frame_model",
    "identify_actuator",
    "identify_actuator_path",
    "identify_day",
    "identify_structure",
    "identify_tendon_stiffness",
    "model_summary",
    "shear_building_frf",
    "tested_model",
    "welch_frf",
]


KIND_STRUCTURE = "identification"
KIND_ACTUATOR = "actuator_identification"


# ------------------------------------------------------------------------------ config


# ------------------------------------------------------------------------------- Welch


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


def _segment_spectra(
    x: np.ndarray, Y: np.ndarray, nperseg: int, step: int, window: np.ndarray, sel: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n_seg = 1 + (x.size - nperseg) // step
    starts = step * np.arange(n_seg)
    idx = starts[:, None] + np.arange(nperseg)[None, :]
    xs = x[idx]
    xs = (xs - xs.mean(axis=1, keepdims=True)) * window
    X = np.fft.rfft(xs, axis=1)[:, sel]
    ys = Y[idx]  # (n_seg, nperseg, n_out)
    ys = (ys - ys.mean(axis=1, keepdims=True)) * window[None, :, None]
    Yf = np.fft.rfft(ys, axis=1)[:, sel, :]
    return np.abs(X) ** 2, np.conj(X)[:, :, None] * Yf, np.abs(Yf) ** 2


def welch_frf(
    inputs: Sequence[np.ndarray],
    outputs: Sequence[np.ndarray],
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
        Per run: input ``(N,)`` and outputs ``(N, n_out)`` (or ``(N,)``), finite, on a
        uniform time base at ``fs_hz``.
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
    ys = [np.asarray(y, dtype=float).reshape(len(y), -1) for y in outputs]
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        if x.ndim != 1 or y.shape[0] != x.size:
            raise ValueError(
                f"welch_frf: run {i}: input {x.shape} and outputs {y.shape} differ in length"
            )
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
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


def _leakage_kernel(
    window: np.ndarray, fs_hz: float, *, half_width_bins: int = 5, per_bin: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """Offsets (Hz) and weights (sum 1) of the window's spectral kernel |W(nu)|^2."""
    n = window.size
    df = fs_hz / n
    offs = df * np.arange(-half_width_bins * per_bin, half_width_bins * per_bin + 1) / per_bin
    # W(nu) = sum_n w[n] exp(-2 pi i nu n / fs); |W| is symmetric in nu
    ph = np.exp(-2j * np.pi * np.outer(offs, np.arange(n)) / fs_hz)
    W2 = np.abs(ph @ window) ** 2
    return offs, W2 / W2.sum()


def _h1_sigma(H: np.ndarray, coh: np.ndarray, n_avg: float) -> np.ndarray:
    """Standard error of Re/Im of H1 (Bendat & Piersol): |H| sqrt((1-g2)/(2 n g2))."""
    g2 = np.clip(coh, 1e-6, 1.0 - 1e-9)
    return np.abs(H) * np.sqrt((1.0 - g2) / (2.0 * max(n_avg, 1.0) * g2))


def _block_bootstrap(rng: np.random.Generator, run_of: np.ndarray, block: int) -> np.ndarray:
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


# ------------------------------------------------------------------ structural model


def _modal_params(
    masses_kg: np.ndarray, story_k: np.ndarray, added_K: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(omega_n, phi, gamma)``: mass-normalised modes and participation phi^T M 1."""
    M = np.diag(masses_kg)
    K = shear_stiffness_matrix(story_k) + added_K
    w2, phi = sla.eigh(K, M)
    gamma = phi.T @ masses_kg
    return np.sqrt(np.maximum(w2, 0.0)), phi, gamma


def _h_disp(
    f_hz: np.ndarray, wn: np.ndarray, zeta: np.ndarray, phi: np.ndarray, gamma: np.ndarray
) -> np.ndarray:
    """Base acceleration -> relative displacement, ``(n_f, n)``, modal superposition."""
    w = 2.0 * np.pi * np.asarray(f_hz, dtype=float)[..., None]
    denom = wn**2 - w**2 + 2j * zeta * wn * w
    return -(1.0 / denom) @ (phi * gamma).T


def shear_building_frf(
    f_hz: np.ndarray,
    masses_kg: Sequence[float] | np.ndarray,
    story_stiffness_N_per_m: Sequence[float] | np.ndarray,
    damping_ratios: Sequence[float] | np.ndarray,
    *,
    added_stiffness_N_per_m: float = 0.0,
    control_floor: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """FRFs of a classically damped shear building under base acceleration.

    Returns ``(H_abs_acc, H_rel_disp)``, each ``(n_f, n)``: floor absolute acceleration
    per unit base acceleration, and floor relative displacement (m) per unit base
    acceleration (m/s^2). ``added_stiffness_N_per_m`` is a grounded spring at
    ``control_floor`` (locked tendons); ``damping_ratios`` are the modal ratios of the
    structure with it.
    """
    m = np.asarray(masses_kg, dtype=float)
    added = np.zeros((m.size, m.size))
    added[control_floor - 1, control_floor - 1] = added_stiffness_N_per_m
    wn, phi, gamma = _modal_params(m, np.asarray(story_stiffness_N_per_m, float), added)
    Hd = _h_disp(np.asarray(f_hz, float), wn, np.asarray(damping_ratios, float), phi, gamma)
    w2 = (2.0 * np.pi * np.asarray(f_hz, float)[:, None]) ** 2
    return 1.0 - w2 * Hd, Hd


@dataclass(frozen=True)
class IdentificationRun:
    """One white-noise identification run, on a uniform time base (``t >= 0`` part).

    ``abs_acc_m_s2`` and ``rel_disp_m`` are ``(N, n_stories)``; either may be ``None``
    (not both). All arrays finite.
    """

    label: str
    fs_hz: float
    base_acc_m_s2: np.ndarray
    abs_acc_m_s2: np.ndarray | None = None
    rel_disp_m: np.ndarray | None = None

    def __post_init__(self) -> None:
        x = np.asarray(self.base_acc_m_s2, dtype=float)
        if x.ndim != 1:
            raise ValueError(f"run {self.label!r}: base_acc_m_s2 must be 1-D, got {x.shape}")
        if self.abs_acc_m_s2 is None and self.rel_disp_m is None:
            raise ValueError(f"run {self.label!r}: give abs_acc_m_s2 and/or rel_disp_m")
        for name in ("abs_acc_m_s2", "rel_disp_m"):
            y = getattr(self, name)
            if y is None:
                continue
            y = np.asarray(y, dtype=float)
            if y.ndim != 2 or y.shape[0] != x.size:
                raise ValueError(
                    f"run {self.label!r}: {name} must be ({x.size}, n_stories), got {y.shape}"
                )
            if not np.all(np.isfinite(y)):
                raise ValueError(f"run {self.label!r}: {name} has non-finite samples")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"run {self.label!r}: base_acc_m_s2 has non-finite samples")
        if not self.fs_hz > 0:
            raise ValueError(f"run {self.label!r}: fs_hz must be > 0, got {self.fs_hz}")

    @property
    def n_stories(self) -> int:
        y = self.abs_acc_m_s2 if self.abs_acc_m_s2 is not None else self.rel_disp_m
        assert y is not None
        return int(np.shape(y)[1])

    def outputs(self) -> tuple[np.ndarray, tuple[str, ...]]:
        """Stacked outputs ``[abs_acc..., rel_disp...]`` and their kinds."""
        cols, kinds = [], []
        if self.abs_acc_m_s2 is not None:
            cols.append(np.asarray(self.abs_acc_m_s2, float))
            kinds += ["abs_acc"] * self.n_stories
        if self.rel_disp_m is not None:
            cols.append(np.asarray(self.rel_disp_m, float))
            kinds += ["rel_disp"] * self.n_stories
        return np.hstack(cols), tuple(kinds)


@dataclass(frozen=True)
class StructureID:
    """Result of :func:`identify_structure`.

    ``story_stiffness_N_per_m`` are the fitted shear-building story stiffnesses (as
    tested when ``added_stiffness_N_per_m`` is 0); ``damping_ratios`` the modal ratios of
    the fitted structure, ``damping_C`` the matching classical damping matrix;
    ``frequencies_hz`` and ``mode_shapes`` (columns, 1 at the top floor) of the fitted
    structure. ``stderr`` holds the bootstrap standard errors where computed, else the
    Jacobian ones; both sets are in ``stderr_jacobian`` / ``stderr_bootstrap``.
    """

    masses_kg: np.ndarray
    story_stiffness_N_per_m: np.ndarray
    damping_ratios: np.ndarray
    damping_C: np.ndarray
    frequencies_hz: np.ndarray
    mode_shapes: np.ndarray
    added_stiffness_N_per_m: float
    control_floor: int
    stderr: Mapping[str, np.ndarray]
    stderr_jacobian: Mapping[str, np.ndarray]
    stderr_bootstrap: Mapping[str, np.ndarray]
    initial: Mapping[str, Any]
    fit: Mapping[str, Any]
    frf: Mapping[str, tuple[FrequencyResponse, ...]] = field(default_factory=dict)

    def model(self) -> StructuralModel:
        """The fitted structure as a :class:`StructuralModel`."""
        K = shear_stiffness_matrix(self.story_stiffness_N_per_m)
        c = self.control_floor - 1
        K[c, c] += self.added_stiffness_N_per_m
        return StructuralModel(
            M=np.diag(self.masses_kg), K=K, C=self.damping_C, control_floor=self.control_floor
        )


class _StructureProblem:
    """Weighted complex least squares of the shear-building FRF model."""

    def __init__(
        self,
        masses: np.ndarray,
        added_K: np.ndarray,
        kinds: tuple[str, ...],
        floors: np.ndarray,
        f_hz: np.ndarray,
        mask: np.ndarray,
        kernel: tuple[np.ndarray, np.ndarray] | None,
    ) -> None:
        self.m = masses
        self.n = masses.size
        self.added_K = added_K
        self.is_acc = np.array([k == "abs_acc" for k in kinds])
        self.floors = floors
        self.f = f_hz
        self.mask = mask
        self.kernel = kernel
        rows = np.flatnonzero(mask.any(axis=1))
        self.rows = rows

    def params(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.exp(theta[: self.n]), np.exp(theta[self.n :])

    def model(self, theta: np.ndarray, f_hz: np.ndarray | None = None) -> np.ndarray:
        """Model FRF ``(n_f, n_out)`` at ``f_hz`` (default: the fitted rows)."""
        f = self.f[self.rows] if f_hz is None else np.asarray(f_hz, float)
        k, zeta = self.params(theta)
        wn, phi, gamma = _modal_params(self.m, k, self.added_K)
        if self.kernel is None:
            ff = f[:, None]
            wts = np.ones((1,))
        else:
            offs, wts = self.kernel
            ff = f[:, None] - offs[None, :]
        w = 2.0 * np.pi * ff[..., None]  # (n_f, n_k, 1)
        inv = 1.0 / (wn**2 - w**2 + 2j * zeta * wn * w)  # (n_f, n_k, n_modes)
        A = np.einsum("fkr,k->fr", inv, wts)  # kernel-smoothed modal terms
        B = np.einsum("fkr,k->fr", inv * w**2, wts)
        P = (phi * gamma).T  # (n_modes, n)
        Hd = -A @ P  # relative displacement per base acceleration
        Ha = 1.0 + B @ P  # absolute acceleration: 1 - w^2 H_d
        return np.where(self.is_acc, Ha[:, self.floors], Hd[:, self.floors])

    def residual(self, theta: np.ndarray, H: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        r = (self.model(theta) - H[self.rows]) / sigma[self.rows]
        r = r[self.mask[self.rows]]
        return np.concatenate([r.real, r.imag])

    def frequencies(self, theta: np.ndarray) -> np.ndarray:
        k, _ = self.params(theta)
        wn, _, _ = _modal_params(self.m, k, self.added_K)
        return wn / (2.0 * np.pi)


def _pick_peaks(f: np.ndarray, S: np.ndarray, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (parabolic interpolation) and half-power damping of the n biggest
    peaks of the magnitude ``S``, sorted by frequency."""
    idx, props = sig.find_peaks(S, prominence=0.0)
    if idx.size < n_modes:
        raise ValueError(
            f"found only {idx.size} resonance peak(s) in the FRF, expected "
            f"{n_modes}: check the band and the excitation"
        )
    top = np.sort(idx[np.argsort(props["prominences"])[::-1][:n_modes]])
    freqs, zetas = [], []
    df = f[1] - f[0]
    for i in top:
        fi = f[i]
        if 0 < i < S.size - 1:
            a, b, c = np.log(S[i - 1 : i + 2])
            den = a - 2 * b + c
            if den < 0:
                fi = f[i] + 0.5 * df * (a - c) / den
        half = S[i] / math.sqrt(2.0)
        lo = i
        while lo > 0 and S[lo] > half:
            lo -= 1
        hi = i
        while hi < S.size - 1 and S[hi] > half:
            hi += 1
        f_lo = np.interp(half, [S[lo], S[lo + 1]], [f[lo], f[lo + 1]]) if S[lo] <= half else f[lo]
        f_hi = np.interp(half, [S[hi], S[hi - 1]], [f[hi], f[hi - 1]]) if S[hi] <= half else f[hi]
        freqs.append(fi)
        zetas.append((f_hi - f_lo) / (2.0 * fi))
    return np.array(freqs), np.clip(np.array(zetas), 0.002, 0.1)


def _shear_basis(n: int, i: int) -> np.ndarray:
    """Stiffness matrix of story ``i`` (0-based) alone, unit stiffness."""
    B = np.zeros((n, n))
    B[i, i] = 1.0
    if i > 0:
        B[i - 1, i - 1] = 1.0
        B[i - 1, i] = B[i, i - 1] = -1.0
    return B


def _initial_stiffness(
    masses: np.ndarray, added_K: np.ndarray, f_peaks: np.ndarray, shapes: np.ndarray
) -> tuple[np.ndarray, str]:
    """Story stiffnesses from ``K = M Phi Omega^2 Phi^-1`` (shear form, least squares),
    refined so the model frequencies match the peaks. Falls back to a uniform start."""
    n = masses.size
    M = np.diag(masses)
    method = "K = M Phi Omega^2 Phi^-1, shear projection"
    k0: np.ndarray | None = None
    if np.all(np.isfinite(shapes)) and np.linalg.cond(shapes) < 1e6:
        Kest = M @ shapes @ np.diag((2 * np.pi * f_peaks) ** 2) @ np.linalg.inv(shapes)
        Kest = 0.5 * (Kest + Kest.T) - added_K
        basis = np.stack([_shear_basis(n, i).ravel() for i in range(n)], axis=1)
        sol, *_ = np.linalg.lstsq(basis, Kest.ravel(), rcond=None)
        if np.all(sol > 0):
            k0 = sol
    if k0 is None:
        method = "uniform story stiffness scaled to the first peak"
        w1, _, _ = _modal_params(masses, np.ones(n), np.zeros((n, n)))
        k0 = np.full(n, ((2 * np.pi * f_peaks[0]) / w1[0]) ** 2)
    logk0 = np.log(k0)

    def res(theta: np.ndarray) -> np.ndarray:
        wn, _, _ = _modal_params(masses, np.exp(theta), added_K)
        return np.concatenate([wn / (2 * np.pi) / f_peaks - 1.0, 0.02 * (theta - logk0)])

    out = so.least_squares(res, logk0, method="lm")
    return np.exp(out.x), method + ", refined to the peak frequencies"


def _fit_structure(
    problem: _StructureProblem,
    theta0: np.ndarray,
    H: np.ndarray,
    sigma: np.ndarray,
    max_nfev: int | None = None,
) -> so.OptimizeResult:
    return so.least_squares(
        problem.residual, theta0, args=(H, sigma), method="trf", x_scale=1.0, max_nfev=max_nfev
    )


def _jacobian_stderr(res: so.OptimizeResult) -> tuple[np.ndarray, np.ndarray, float]:
    """Covariance of the parameters (scaled by the reduced chi-square) and chi2_red."""
    J = res.jac
    dof = max(J.shape[0] - J.shape[1], 1)
    chi2 = float(2.0 * res.cost / dof)
    cov = np.linalg.pinv(J.T @ J) * chi2
    return cov, np.sqrt(np.diag(cov)), chi2


def identify_structure(
    runs: Sequence[IdentificationRun],
    masses_kg: Sequence[float] | np.ndarray,
    *,
    config: IdentifyConfig | None = None,
    added_stiffness_N_per_m: float = 0.0,
    control_floor: int = 1,
) -> StructureID:
    """Identify a shear-building model from white-noise base-excitation runs.

    Parameters
    ----------
    runs
        The identification runs (same sample rate); see :class:`IdentificationRun`.
    masses_kg
        The weighed floor masses (kg), floor 1 first.
    config
        Settings (:class:`IdentifyConfig`).
    added_stiffness_N_per_m
        A known grounded spring at ``control_floor`` (for example the tendons' k_h when
        the control floor is not floor 1). With 0 (default) the fitted story
        stiffnesses are those of the structure as tested.
    control_floor
        1-based floor of ``added_stiffness_N_per_m``.

    Returns
    -------
    StructureID

    Raises
    ------
    ValueError
        No runs, runs of different rates or sizes, too few resonance peaks, or no bin
        with enough coherence.
    """
    cfg = config or IdentifyConfig()
    if not runs:
        raise ValueError("identify_structure: no identification runs given")
    m = np.asarray(masses_kg, dtype=float)
    n = m.size
    if not (np.all(np.isfinite(m)) and np.all(m > 0)):
        raise ValueError(f"identify_structure: masses_kg must be positive, got {m.tolist()}")
    fs = runs[0].fs_hz
    kinds0 = runs[0].outputs()[1]
    for r in runs:
        if abs(r.fs_hz - fs) > 1e-9 * fs:
            raise ValueError(
                f"identify_structure: run {r.label!r} at {r.fs_hz} Hz, "
                f"run {runs[0].label!r} at {fs} Hz: resample to one rate first"
            )
        if r.n_stories != n:
            raise ValueError(
                f"identify_structure: run {r.label!r} has {r.n_stories} floors "
                f"but masses_kg has {n}"
            )
        if r.outputs()[1] != kinds0:
            raise ValueError(
                f"identify_structure: run {r.label!r} has other outputs than run {runs[0].label!r}"
            )
    added_K = np.zeros((n, n))
    added_K[control_floor - 1, control_floor - 1] = added_stiffness_N_per_m
    outs = [r.outputs()[0] for r in runs]
    kinds = kinds0
    floors = np.array([i % n for i in range(len(kinds))])
    wf = welch_frf(
        [r.base_acc_m_s2 for r in runs],
        outs,
        fs,
        segment_s=cfg.welch_segment_s,
        overlap=cfg.welch_overlap,
        band_hz=cfg.band_hz,
    )
    H, coh = wf.estimate()
    f = wf.f_hz
    n_avg = wf.n_effective
    sigma = _h1_sigma(H, coh, n_avg)

    # -- starting values: peak picking on the acceleration FRF (or omega^2 |H_x|)
    w2 = (2 * np.pi * f[:, None]) ** 2
    is_acc = np.array([k == "abs_acc" for k in kinds])
    Hd_est = np.where(is_acc, (H - 1.0) / (-w2), H)  # relative displacement FRF estimates
    use = is_acc if is_acc.any() else ~is_acc
    S = np.sum(np.abs(Hd_est[:, use]) * w2, axis=1)
    f_pk, z_pk = _pick_peaks(f, S, n)
    shapes = np.empty((n, n))
    for r_, fr in enumerate(f_pk):
        i = int(np.argmin(np.abs(f - fr)))
        v = np.zeros(n, dtype=complex)
        cnt = np.zeros(n)
        for o in np.flatnonzero(use):
            v[floors[o]] += Hd_est[i, o]
            cnt[floors[o]] += 1
        v = v / np.maximum(cnt, 1)
        v = v * np.exp(-1j * np.angle(v[-1]))
        top = v.real[-1]
        shapes[:, r_] = v.real / top if abs(top) > 1e-300 else np.nan
    k0, init_method = _initial_stiffness(m, added_K, f_pk, shapes)
    theta0 = np.concatenate([np.log(k0), np.log(z_pk)])

    # -- fit mask: mode windows, band, coherence
    if cfg.mode_window_frac is None:
        in_win = np.ones(f.size, dtype=bool)
    else:
        in_win = np.zeros(f.size, dtype=bool)
        for fr in f_pk:
            in_win |= np.abs(f - fr) <= cfg.mode_window_frac * fr
    mask = in_win[:, None] & (coh >= cfg.coherence_min)
    if mask.sum() < 2 * n + 2:
        raise ValueError(
            f"identify_structure: only {int(mask.sum())} FRF bins with coherence "
            f">= {cfg.coherence_min} in the mode windows: too little excitation "
            "or too much noise"
        )
    kernel = _leakage_kernel(wf.window, fs) if cfg.leakage_correction else None
    prob = _StructureProblem(m, added_K, kinds, floors, f, mask, kernel)
    res = _fit_structure(prob, theta0, H, sigma)
    if not res.success:
        log.warning("identify_structure: least squares did not converge: %s", res.message)
    theta = res.x
    cov, se_theta, chi2 = _jacobian_stderr(res)
    k, zeta = prob.params(theta)
    # delta method for the frequencies
    eps = 1e-6
    Jf = np.column_stack(
        [
            (prob.frequencies(theta + eps * e) - prob.frequencies(theta - eps * e)) / (2 * eps)
            for e in np.eye(theta.size)
        ]
    )
    se_f = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", Jf, cov, Jf), 0.0))
    se_jac = {
        "story_stiffness_N_per_m": k * se_theta[:n],
        "damping_ratios": zeta * se_theta[n:],
        "frequencies_hz": se_f,
    }

    # -- bootstrap over Welch segments
    se_boot: dict[str, np.ndarray] = {}
    if cfg.n_bootstrap > 0:
        rng = np.random.default_rng(cfg.seed)
        block = max(1, round(1.0 / (1.0 - cfg.welch_overlap)))
        draws = []
        for _ in range(cfg.n_bootstrap):
            segs = _block_bootstrap(rng, wf.run_of_segment, block)
            Hb, cohb = wf.estimate(segs)
            rb = _fit_structure(prob, theta, Hb, _h1_sigma(Hb, cohb, n_avg), max_nfev=50)
            kb, zb = prob.params(rb.x)
            draws.append(np.concatenate([kb, zb, prob.frequencies(rb.x)]))
        D = np.array(draws)
        sd = D.std(axis=0, ddof=1) if D.shape[0] > 1 else np.full(D.shape[1], np.nan)
        se_boot = {
            "story_stiffness_N_per_m": sd[:n],
            "damping_ratios": sd[n : 2 * n],
            "frequencies_hz": sd[2 * n :],
        }

    K = shear_stiffness_matrix(k) + added_K
    C = modal_damping_matrix(np.diag(m), K, zeta)
    fitted = StructuralModel(M=np.diag(m), K=K, C=C, control_floor=control_floor)
    modal = fitted.modal()

    # -- measured vs model FRFs per run (whole band)
    frf: dict[str, tuple[FrequencyResponse, ...]] = {}
    for ri, r in enumerate(runs):
        Hr, cr = wf.subset_runs(ri).estimate()
        Hm = prob.model(theta, f)
        items = []
        for kind, label, unit in (
            ("abs_acc", "base acceleration to floor absolute acceleration", "acc"),
            (
                "rel_disp",
                "base acceleration to floor relative displacement (m per m/s^2)",
                "rel_disp",
            ),
        ):
            cols = [j for j, kk in enumerate(kinds) if kk == kind]
            if not cols:
                continue
            items.append(
                FrequencyResponse(
                    label=label,
                    f_hz=f.copy(),
                    measured=Hr[:, cols],
                    input_name="base_acc",
                    output_names=tuple(f"floor{floors[j] + 1}_{unit}" for j in cols),
                    model=Hm[:, cols],
                    coherence=cr[:, cols].min(axis=1),
                )
            )
        frf[r.label] = tuple(items)

    fit_info = {
        "method": "weighted complex least squares on H1 FRFs (scipy least_squares, trf)",
        "parameters": "log story stiffness, log modal damping ratio",
        "outputs": list(kinds),
        "band_hz": [float(cfg.band_hz[0]), float(cfg.band_hz[1])],
        "mode_windows_hz": [
            [
                float(fr * (1 - (cfg.mode_window_frac or 0))),
                float(fr * (1 + (cfg.mode_window_frac or 0))),
            ]
            for fr in f_pk
        ]
        if cfg.mode_window_frac is not None
        else None,
        "df_hz": float(wf.df_hz),
        "nperseg": wf.nperseg,
        "n_segments": wf.n_segments,
        "n_bins_used": int(mask.sum()),
        "leakage_correction": bool(cfg.leakage_correction),
        "cost": float(res.cost),
        "reduced_chi2": chi2,
        "nfev": int(res.nfev),
        "success": bool(res.success),
        "n_bootstrap": int(cfg.n_bootstrap),
        "seed": int(cfg.seed),
    }
    initial = {
        "method": "peak picking (parabolic), half-power damping; " + init_method,
        "frequencies_hz": f_pk.tolist(),
        "damping_ratios": z_pk.tolist(),
        "story_stiffness_N_per_m": k0.tolist(),
    }
    log.info(
        "identified structure: f = %s Hz, zeta = %s, k = %s N/m",
        np.round(modal.frequencies_hz, 4),
        np.round(zeta, 5),
        np.round(k, 0),
    )
    return StructureID(
        masses_kg=m,
        story_stiffness_N_per_m=k,
        damping_ratios=zeta,
        damping_C=C,
        frequencies_hz=modal.frequencies_hz,
        mode_shapes=modal.shapes,
        added_stiffness_N_per_m=float(added_stiffness_N_per_m),
        control_floor=control_floor,
        stderr=se_boot or se_jac,
        stderr_jacobian=se_jac,
        stderr_bootstrap=se_boot,
        initial=initial,
        fit=fit_info,
        frf=frf,
    )


# ---------------------------------------------------------------------- the actuator


def _butter_response(f_hz: np.ndarray, lowpass: tuple[float, int] | None) -> np.ndarray:
    if lowpass is None:
        return np.ones(np.shape(f_hz), dtype=complex)
    fc, order = lowpass
    b, a = sig.butter(int(order), 2.0 * np.pi * float(fc), analog=True)
    _, h = sig.freqs(b, a, worN=2.0 * np.pi * np.asarray(f_hz, float))
    return np.asarray(h)


def actuator_frf(f_hz: np.ndarray, gain: float, bandwidth_hz: float, delay_s: float) -> np.ndarray:
    """``gain exp(-i w delay) / (1 + i f / bandwidth)`` at ``f_hz``."""
    f = np.asarray(f_hz, dtype=float)
    return gain * np.exp(-2j * np.pi * f * delay_s) / (1.0 + 1j * f / bandwidth_hz)


@dataclass(frozen=True)
class ActuatorPathID:
    """Result of :func:`identify_actuator_path`."""

    actuator: ActuatorModel
    frf: FrequencyResponse
    stderr_jacobian: Mapping[str, float]
    stderr_bootstrap: Mapping[str, float]
    initial: Mapping[str, float]
    fit: Mapping[str, Any]


@dataclass(frozen=True)
class TendonID:
    """Result of :func:`identify_tendon_stiffness`: ``F = k_h (x_a - x_c) + offset``."""

    k_h_N_per_m: float
    k_h_stderr_N_per_m: float
    offset_N: float
    r2: float
    n_samples: int
    method: str


@dataclass(frozen=True)
class ActuatorID:
    """Result of :func:`identify_actuator`: the path and (with a force) the tendons."""

    path: ActuatorPathID
    tendons: TendonID | None


def identify_actuator_path(
    cmd_m: np.ndarray,
    actuator_disp_m: np.ndarray,
    fs_hz: float,
    *,
    cmd_lowpass: tuple[float, int] | None = None,
    disp_lowpass: tuple[float, int] | None = None,
    config: IdentifyConfig | None = None,
    label: str = "actuator",
) -> ActuatorPathID:
    """Fit ``x_a = gain exp(-s delay) / (1 + s / (2 pi bandwidth)) x_cmd``.

    Parameters
    ----------
    cmd_m, actuator_disp_m
        The command and the piston displacement, ``(N,)``, finite, uniform at ``fs_hz``.
    cmd_lowpass, disp_lowpass
        ``(lowpass_hz, order)`` of the analog Butterworth each recorded signal went
        through (``None``: none, or already compensated); their ratio is divided out
        of the measured FRF.
    config
        ``actuator_segment_s``, ``actuator_band_hz``, ``coherence_min``,
        ``n_bootstrap``, ``seed``.

    Returns
    -------
    ActuatorPathID
        Bandwidth, delay and gain with Jacobian (and bootstrap) standard errors.
    """
    cfg = config or IdentifyConfig()
    wf = welch_frf(
        [np.asarray(cmd_m, float)],
        [np.asarray(actuator_disp_m, float)],
        fs_hz,
        segment_s=cfg.actuator_segment_s,
        overlap=cfg.welch_overlap,
        band_hz=(cfg.actuator_band_hz[0], min(cfg.actuator_band_hz[1], 0.45 * fs_hz)),
    )
    f = wf.f_hz
    filt = _butter_response(f, disp_lowpass) / _butter_response(f, cmd_lowpass)
    Hraw, coh2 = wf.estimate()
    H = Hraw[:, 0] / filt
    coh = coh2[:, 0]
    keep = coh >= cfg.coherence_min
    if keep.sum() < 6:
        raise ValueError(
            f"identify_actuator_path ({label}): only {int(keep.sum())} bins with "
            f"coherence >= {cfg.coherence_min} in {cfg.actuator_band_hz} Hz: the "
            "command does not excite the actuator"
        )
    n_avg = wf.n_effective

    # starting values: gain from the lowest bins, bandwidth from the roll-off, delay from
    # the phase slope left after the lag
    fk, Hk = f[keep], H[keep]
    g0 = float(np.median(np.abs(Hk[: max(3, fk.size // 10)])))
    y = g0**2 / np.abs(Hk) ** 2 - 1.0
    slope = float(np.sum(y * fk**2) / np.sum(fk**4))
    fa0 = 1.0 / math.sqrt(slope) if slope > 0 else float(fk[-1])
    fa0 = float(np.clip(fa0, 0.5 * fk[0] + 1e-3, 10.0 * fk[-1]))
    ph = np.unwrap(np.angle(Hk)) + np.arctan(fk / fa0)
    tau0 = float(-np.sum(ph * 2 * np.pi * fk) / np.sum((2 * np.pi * fk) ** 2))
    theta0 = np.array([math.log(g0), math.log(fa0), tau0])

    def residual(theta: np.ndarray, Hm: np.ndarray, s: np.ndarray) -> np.ndarray:
        r = (actuator_frf(fk, math.exp(theta[0]), math.exp(theta[1]), theta[2]) - Hm) / s
        return np.concatenate([r.real, r.imag])

    sig_k = _h1_sigma(Hk, coh[keep], n_avg)
    res = so.least_squares(
        residual, theta0, args=(Hk, sig_k), method="lm", x_scale=np.array([1.0, 1.0, 1e-3])
    )
    _cov, se, chi2 = _jacobian_stderr(res)
    g, fa, tau = math.exp(res.x[0]), math.exp(res.x[1]), float(res.x[2])
    se_jac = {"gain": g * se[0], "bandwidth_hz": fa * se[1], "delay_s": float(se[2])}
    se_boot: dict[str, float] = {}
    if cfg.n_bootstrap > 0 and wf.n_segments > 2:
        rng = np.random.default_rng(cfg.seed + 1)
        block = max(1, round(1.0 / (1.0 - cfg.welch_overlap)))
        draws = []
        for _ in range(cfg.n_bootstrap):
            segs = _block_bootstrap(rng, wf.run_of_segment, block)
            Hb, cb = wf.estimate(segs)
            Hbk = Hb[keep, 0] / filt[keep]
            rb = so.least_squares(
                residual,
                res.x,
                args=(Hbk, _h1_sigma(Hbk, cb[keep, 0], n_avg)),
                method="lm",
                x_scale=np.array([1.0, 1.0, 1e-3]),
            )
            draws.append([math.exp(rb.x[0]), math.exp(rb.x[1]), rb.x[2]])
        sd = np.array(draws).std(axis=0, ddof=1)
        se_boot = {"gain": float(sd[0]), "bandwidth_hz": float(sd[1]), "delay_s": float(sd[2])}
    se_use = se_boot or se_jac
    act = ActuatorModel(
        bandwidth_hz=fa,
        delay_s=tau,
        gain=g,
        bandwidth_hz_stderr=float(se_use["bandwidth_hz"]),
        delay_s_stderr=float(se_use["delay_s"]),
        gain_stderr=float(se_use["gain"]),
    )
    frf = FrequencyResponse(
        label="actuator command to piston displacement",
        f_hz=f.copy(),
        measured=H[:, None],
        input_name="actuator_cmd",
        output_names=("actuator_disp",),
        model=actuator_frf(f, g, fa, tau)[:, None],
        coherence=coh.copy(),
    )
    log.info(
        "identified actuator (%s): gain %.4f, bandwidth %.2f Hz, delay %.2f ms",
        label,
        g,
        fa,
        1e3 * tau,
    )
    return ActuatorPathID(
        actuator=act,
        frf=frf,
        stderr_jacobian=se_jac,
        stderr_bootstrap=se_boot,
        initial={"gain": g0, "bandwidth_hz": fa0, "delay_s": tau0},
        fit={
            "method": "weighted complex least squares on the H1 FRF (scipy least_squares, lm)",
            "band_hz": [float(fk[0]), float(fk[-1])],
            "n_bins_used": int(keep.sum()),
            "df_hz": float(wf.df_hz),
            "n_segments": wf.n_segments,
            "reduced_chi2": chi2,
            "cmd_lowpass": list(cmd_lowpass) if cmd_lowpass else None,
            "disp_lowpass": list(disp_lowpass) if disp_lowpass else None,
            "n_bootstrap": int(cfg.n_bootstrap) if se_boot else 0,
        },
    )


def identify_tendon_stiffness(
    force_N: np.ndarray,
    actuator_disp_m: np.ndarray | None,
    floor_disp_m: np.ndarray,
    fs_hz: float,
    *,
    config: IdentifyConfig | None = None,
) -> TendonID:
    """k_h by least squares of ``F = k_h (x_a - x_c) + offset``.

    Both sides are zero-phase low-passed at ``config.tendon_lowpass_hz`` first (the
    relation is static, so it is untouched, and the transducer noise on ``x_a - x_c``
    that would bias the slope low is removed). ``actuator_disp_m=None`` means a locked
    actuator (``x_a = 0``). The standard error allows for the residuals' serial
    correlation (AR(1) effective sample size).
    """
    cfg = config or IdentifyConfig()
    F = np.asarray(force_N, dtype=float)
    xc = np.asarray(floor_disp_m, dtype=float)
    xa = np.zeros_like(xc) if actuator_disp_m is None else np.asarray(actuator_disp_m, float)
    if not (F.shape == xc.shape == xa.shape and F.ndim == 1):
        raise ValueError(
            f"identify_tendon_stiffness: force {F.shape}, actuator {xa.shape} and "
            f"floor {xc.shape} must be equal 1-D shapes"
        )
    d = xa - xc
    ok = np.isfinite(F) & np.isfinite(d)
    F, d = F[ok], d[ok]
    if F.size < 100:
        raise ValueError(f"identify_tendon_stiffness: only {F.size} finite samples")
    if cfg.tendon_lowpass_hz < 0.45 * fs_hz and F.size > 60:
        sos = sig.butter(4, cfg.tendon_lowpass_hz, fs=fs_hz, output="sos")
        F = sig.sosfiltfilt(sos, F)
        d = sig.sosfiltfilt(sos, d)
    A = np.column_stack([d, np.ones_like(d)])
    coef, *_ = np.linalg.lstsq(A, F, rcond=None)
    r = F - A @ coef
    if np.std(d) <= 0:
        raise ValueError("identify_tendon_stiffness: x_a - x_c does not vary")
    rho = float(np.corrcoef(r[:-1], r[1:])[0, 1]) if r.size > 2 and np.std(r) > 0 else 0.0
    rho = float(np.clip(rho, 0.0, 0.999))
    n_eff = max(F.size * (1 - rho) / (1 + rho), 3.0)
    s2 = float(np.sum(r**2) / max(n_eff - 2, 1.0)) * n_eff / F.size
    se = math.sqrt(s2 / np.sum((d - d.mean()) ** 2) * F.size / n_eff)
    r2 = 1.0 - float(np.sum(r**2) / np.sum((F - F.mean()) ** 2))
    return TendonID(
        k_h_N_per_m=float(coef[0]),
        k_h_stderr_N_per_m=se,
        offset_N=float(coef[1]),
        r2=r2,
        n_samples=int(F.size),
        method=f"least squares F on (x_a - x_c) + offset, zero-phase low-pass "
        f"{cfg.tendon_lowpass_hz:g} Hz",
    )


def identify_actuator(
    cmd_m: np.ndarray,
    actuator_disp_m: np.ndarray,
    fs_hz: float,
    *,
    force_N: np.ndarray | None = None,
    floor_disp_m: np.ndarray | None = None,
    actuator_disp_for_force_m: np.ndarray | None = None,
    cmd_lowpass: tuple[float, int] | None = None,
    disp_lowpass: tuple[float, int] | None = None,
    config: IdentifyConfig | None = None,
    label: str = "actuator",
) -> ActuatorID:
    """Identify the actuator path and, given the force and floor displacement, k_h.

    ``actuator_disp_for_force_m`` is the piston displacement on the same footing as
    ``force_N`` and ``floor_disp_m`` (e.g. anti-alias compensated); default
    ``actuator_disp_m``. See :func:`identify_actuator_path` and
    :func:`identify_tendon_stiffness`.
    """
    path = identify_actuator_path(
        cmd_m,
        actuator_disp_m,
        fs_hz,
        cmd_lowpass=cmd_lowpass,
        disp_lowpass=disp_lowpass,
        config=config,
        label=label,
    )
    tendons = None
    if force_N is not None and floor_disp_m is not None:
        xa = actuator_disp_m if actuator_disp_for_force_m is None else actuator_disp_for_force_m
        tendons = identify_tendon_stiffness(force_N, xa, floor_disp_m, fs_hz, config=config)
    return ActuatorID(path=path, tendons=tendons)


# ------------------------------------------------------------------------- the day


def _longest_finite(mask: np.ndarray) -> slice:
    """The longest run of True in ``mask``."""
    if not mask.any():
        return slice(0, 0)
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    i = int(np.argmax(ends - starts))
    return slice(int(starts[i]), int(ends[i]))


def _span(kin: Kinematics, arrays: Sequence[np.ndarray | None], what: str) -> slice:
    """Samples with t >= 0 where every array is finite (longest such stretch)."""
    ok = np.asarray(kin.t_s) >= -1e-12
    for a in arrays:
        if a is None:
            continue
        a = np.asarray(a, float)
        ok &= np.all(np.isfinite(a.reshape(a.shape[0], -1)), axis=1)
    sl = _longest_finite(ok)
    n_ok, n_all = sl.stop - sl.start, int((np.asarray(kin.t_s) >= -1e-12).sum())
    if n_ok < n_all:
        log.warning(
            "%s %s: using the longest gap-free stretch, %d of %d samples after start",
            what,
            kin.stem,
            n_ok,
            n_all,
        )
    return sl


def _lowpass_of(trial: Trial, name: str) -> tuple[float, int] | None:
    ch = trial.channels.get(f"/daq/{name}")
    if ch is None or ch.info.lowpass_hz is None:
        return None
    return float(ch.info.lowpass_hz), int(ch.info.lowpass_order or 1)


def _fs(kin: Kinematics) -> float:
    return float(1.0 / np.median(np.diff(kin.t_s)))


def _describe(trials: Sequence[Trial]) -> str:
    return ", ".join(f"{t.stem}.mcap ({t.meta.kind})" for t in trials) or "(no trials)"


def identify_day(
    trials: Sequence[Trial],
    kinematics: Mapping[str, Kinematics],
    config: IdentifyConfig | None = None,
) -> tuple[IdentifiedModel, dict[str, tuple[FrequencyResponse, ...]]]:
    """Identify the day's rig from its identification and actuator-identification runs.

    Parameters
    ----------
    trials
        The day's ingested trials (any kinds; the ones of ``kind`` "identification"
        and "actuator_identification" are used; masses and control floor from the
        ``rig`` record).
    kinematics
        Reconstructed kinematics by trial stem (needed for the runs used).
    config
        Settings (:class:`IdentifyConfig`).

    Returns
    -------
    model, frfs
        The :class:`IdentifiedModel` (frame story stiffnesses, tendons' k_h, damping C,
        tested frequencies, damping ratios and mode shapes, actuator, standard errors,
        source trials, steps) and the measured-vs-model FRFs by trial stem.

    Raises
    ------
    ValueError
        No identification run (the message lists the day's files and kinds), or the
        kinematics of a run used is missing.
    """
    cfg = config or IdentifyConfig()
    id_trials = sorted(
        (t for t in trials if t.meta.kind == KIND_STRUCTURE), key=lambda t: t.meta.sequence
    )
    if not id_trials:
        raise ValueError(
            "identify_day: no identification run (kind 'identification') among "
            f"the day's trials: {_describe(trials)}"
        )
    act_trials = sorted(
        (t for t in trials if t.meta.kind == KIND_ACTUATOR), key=lambda t: t.meta.sequence
    )
    for t in (*id_trials, *act_trials[:1]):
        if t.stem not in kinematics:
            raise ValueError(
                f"identify_day: no reconstructed kinematics for {t.stem}.mcap "
                f"({t.meta.kind}); have: {', '.join(sorted(kinematics)) or 'none'}"
            )
    rig = id_trials[0].rig
    for t in (*id_trials, *act_trials):
        if t.rig.floor_masses_kg != rig.floor_masses_kg or t.rig.control_floor != rig.control_floor:
            log.warning(
                "identify_day: %s has another rig record than %s; using %s's",
                t.stem,
                id_trials[0].stem,
                id_trials[0].stem,
            )
    masses = np.asarray(rig.floor_masses_kg, dtype=float)
    c = int(rig.control_floor)
    steps: list[ProcessingStep] = []
    frfs: dict[str, tuple[FrequencyResponse, ...]] = {}
    stderr: dict[str, Any] = {}

    # -- tendons and actuator
    kh: float
    kh_se: float | None = None
    actuator: ActuatorModel
    if act_trials:
        at = act_trials[0]
        if len(act_trials) > 1:
            log.info("identify_day: %d actuator runs; using %s", len(act_trials), at.stem)
        kin = kinematics[at.stem]
        fs = _fs(kin)
        cmd = at.daq.get("actuator_cmd")
        raw_xa = at.daq.get("actuator_disp")
        if cmd is None or raw_xa is None:
            raise ValueError(
                f"identify_day: {at.stem}.mcap ({KIND_ACTUATOR}) lacks DAQ channel "
                f"{'actuator_cmd' if cmd is None else 'actuator_disp'}"
            )
        xa_kin = kin.actuator_disp_m if kin.actuator_disp_m is not None else raw_xa
        sl = _span(
            kin,
            [cmd, raw_xa, xa_kin, kin.control_force_N, kin.rel_disp_m[:, c - 1]],
            "actuator run",
        )
        aid = identify_actuator(
            cmd[sl],
            raw_xa[sl],
            fs,
            force_N=kin.control_force_N[sl],
            floor_disp_m=kin.rel_disp_m[sl, c - 1],
            actuator_disp_for_force_m=xa_kin[sl],
            cmd_lowpass=_lowpass_of(at, "actuator_cmd"),
            disp_lowpass=_lowpass_of(at, "actuator_disp"),
            config=cfg,
            label=at.stem,
        )
        actuator = aid.path.actuator
        assert aid.tendons is not None
        kh, kh_se = aid.tendons.k_h_N_per_m, aid.tendons.k_h_stderr_N_per_m
        frfs[at.stem] = (aid.path.frf,)
        steps.append(
            ProcessingStep(
                "identify_tendons",
                {
                    "source": at.stem,
                    "method": aid.tendons.method,
                    "k_h_N_per_m": kh,
                    "stderr_N_per_m": kh_se,
                    "offset_N": aid.tendons.offset_N,
                    "r2": aid.tendons.r2,
                    "nominal_k_h_N_per_m": rig.tendon_horizontal_stiffness_N_per_m,
                },
            )
        )
        steps.append(
            ProcessingStep(
                "identify_actuator",
                {
                    "source": at.stem,
                    "model": "gain exp(-s delay) / (1 + s / (2 pi bandwidth))",
                    "bandwidth_hz": actuator.bandwidth_hz,
                    "delay_s": actuator.delay_s,
                    "gain": actuator.gain,
                    "initial": dict(aid.path.initial),
                    **aid.path.fit,
                },
            )
        )
        stderr["actuator_bandwidth_hz"] = actuator.bandwidth_hz_stderr
        stderr["actuator_delay_s"] = actuator.delay_s_stderr
        stderr["actuator_gain"] = actuator.gain_stderr
    else:
        log.warning(
            "identify_day: no actuator identification run (kind %r) among %s: the "
            "actuator is the documented default and k_h is not identified from it",
            KIND_ACTUATOR,
            _describe(trials),
        )
        actuator = DEFAULT_ACTUATOR
        kh = rig.tendon_horizontal_stiffness_N_per_m
        kh_source = "nominal rig record"
        if cfg.kh_from_locked_tendons:
            t0 = id_trials[0]
            kin = kinematics[t0.stem]
            F = kin.control_force_N
            if np.any(np.isfinite(F)) and np.nanstd(F) > 0:
                sl = _span(kin, [F, kin.rel_disp_m[:, c - 1]], "locked-tendon k_h")
                xa = None if kin.actuator_disp_m is None else kin.actuator_disp_m[sl]
                if xa is not None and not np.all(np.isfinite(xa)):
                    xa = None
                try:
                    td = identify_tendon_stiffness(
                        F[sl], xa, kin.rel_disp_m[sl, c - 1], _fs(kin), config=cfg
                    )
                except ValueError as exc:
                    log.warning("identify_day: k_h from %s's load cells failed: %s", t0.stem, exc)
                else:
                    kh, kh_se = td.k_h_N_per_m, td.k_h_stderr_N_per_m
                    kh_source = f"load cells of the locked identification run {t0.stem}"
        steps.append(
            ProcessingStep(
                "identify_tendons",
                {
                    "status": NOT_IDENTIFIED
                    if kh_source == "nominal rig record"
                    else "from locked tendons (no actuator run)",
                    "source": kh_source,
                    "k_h_N_per_m": kh,
                },
            )
        )
        steps.append(
            ProcessingStep(
                "identify_actuator",
                {
                    "status": NOT_IDENTIFIED,
                    "reason": "no actuator_identification run",
                    "bandwidth_hz": actuator.bandwidth_hz,
                    "delay_s": actuator.delay_s,
                    "gain": actuator.gain,
                },
            )
        )
    if kh_se is not None:
        stderr["tendon_horizontal_stiffness_N_per_m"] = kh_se

    # -- structure
    runs = []
    for t in id_trials:
        kin = kinematics[t.stem]
        sl = _span(kin, [kin.base_acc_m_s2, kin.abs_acc_m_s2, kin.rel_disp_m], "identification run")
        runs.append(
            IdentificationRun(
                label=t.stem,
                fs_hz=_fs(kin),
                base_acc_m_s2=kin.base_acc_m_s2[sl],
                abs_acc_m_s2=kin.abs_acc_m_s2[sl],
                rel_disp_m=kin.rel_disp_m[sl],
            )
        )
    added = 0.0 if c == 1 else kh
    sid = identify_structure(
        runs, masses, config=cfg, added_stiffness_N_per_m=added, control_floor=c
    )
    k_fit = np.asarray(sid.story_stiffness_N_per_m, float)
    se_k = np.asarray(sid.stderr["story_stiffness_N_per_m"], float)
    if c == 1:
        k_frame = k_fit.copy()
        k_frame[0] -= kh
        se_frame = se_k.copy()
        se_frame[0] = math.hypot(se_k[0], kh_se or 0.0)
        stderr["tested_story_stiffness_N_per_m"] = se_k
    else:
        k_frame, se_frame = k_fit, se_k
    if np.any(k_frame <= 0):
        raise ValueError(
            f"identify_day: frame story stiffness {k_frame.tolist()} N/m is not "
            f"positive (tested {k_fit.tolist()}, k_h {kh:.6g} N/m)"
        )
    stderr["story_stiffness_N_per_m"] = se_frame
    stderr["frequencies_hz"] = sid.stderr["frequencies_hz"]
    stderr["damping_ratios"] = sid.stderr["damping_ratios"]
    for key, val in sid.stderr_jacobian.items():
        stderr[f"{key}_jacobian"] = val
    frfs.update(sid.frf)
    steps.insert(
        0,
        ProcessingStep(
            "identify_structure",
            {
                "sources": [t.stem for t in id_trials],
                "initial": dict(sid.initial),
                **sid.fit,
                "tested_story_stiffness_N_per_m": k_fit.tolist(),
                "stderr": "bootstrap over Welch segments" if sid.stderr_bootstrap else "Jacobian",
            },
        ),
    )
    model = IdentifiedModel(
        masses_kg=masses,
        story_stiffness_N_per_m=k_frame,
        tendon_horizontal_stiffness_N_per_m=float(kh),
        damping_C=sid.damping_C,
        frequencies_hz=sid.frequencies_hz,
        damping_ratios=sid.damping_ratios,
        mode_shapes=sid.mode_shapes,
        actuator=actuator,
        control_floor=c,
        stderr=stderr,
        source_trials=tuple(t.stem for t in (*id_trials, *act_trials[:1])),
        steps=tuple(steps),
    )
    return model, frfs


# ------------------------------------------------------------------ model helpers
