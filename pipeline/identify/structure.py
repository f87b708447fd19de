"""The structure fit from white-noise base-excitation runs: :func:`identify_structure`
pools the runs, measures the H1 FRFs, fits the shear building of
:mod:`pipeline.identify.shear_model` (and the general model,
:mod:`pipeline.identify.model_choice`) by weighted complex least squares, with Jacobian
and bootstrap standard errors; the method is described in :mod:`pipeline.identify`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize as so
import scipy.signal as sig

from pipeline.config import IdentifyConfig
from pipeline.data import FrequencyResponse, ParameterCovariance
from pipeline.identify.model_choice import (
    CandidateFit,
    MapItems,
    ShearReplicate,
    equivalent_story_stiffness,
    fit_shear,
    general_candidate,
    general_jackknife,
    general_jacobian_errors,
    map_in_order,
    model_selection,
    parameter_covariance,
    shear_candidate,
    shear_replicate,
)
from pipeline.identify.shear_model import StructureProblem, modal_params
from pipeline.identify.spectra import (
    WelchFRF,
    block_bootstrap,
    damping_resolution,
    delta_method_stderr,
    h1_sigma,
    jacobian_stderr,
    leakage_kernel,
    local_birge_ratios,
    residual_spectrum,
    stated_and_statistical,
    welch_frf,
)
from pipeline.physics.structure import (
    StructuralModel,
    shear_stiffness_matrix,
)

log = logging.getLogger(__name__)

__all__ = [
    "IdentificationRun",
    "StructureFit",
    "StructureID",
    "equivalent_story_stiffness",
    "fit_structure",
    "identify_structure",
]


# ---------------------------------------------------------------- inputs and result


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
        return np.hstack(self.output_blocks()), self.output_kinds()

    def output_blocks(self) -> tuple[np.ndarray, ...]:
        """The outputs ``[abs_acc..., rel_disp...]`` as column blocks, not stacked (no
        copy of the signals)."""
        blocks = (self.abs_acc_m_s2, self.rel_disp_m)
        return tuple(np.asarray(y, float) for y in blocks if y is not None)

    def output_kinds(self) -> tuple[str, ...]:
        """The kinds of :meth:`outputs`' columns."""
        kinds: list[str] = []
        if self.abs_acc_m_s2 is not None:
            kinds += ["abs_acc"] * self.n_stories
        if self.rel_disp_m is not None:
            kinds += ["rel_disp"] * self.n_stories
        return tuple(kinds)


@dataclass(frozen=True)
class StructureID:
    """Result of :func:`identify_structure`.

    ``story_stiffness_N_per_m`` are the fitted shear-building story stiffnesses (as
    tested when ``added_stiffness_N_per_m`` is 0); ``damping_ratios`` the modal ratios of
    the fitted structure, ``damping_C`` the matching classical damping matrix;
    ``frequencies_hz`` and ``mode_shapes`` (columns, 1 at the top floor) of the fitted
    structure. ``stderr`` holds the stated standard errors: the statistical ones
    (``stderr_statistical``: the bootstrap's where computed, else the Jacobian's) times
    the fit's Birge ratio ``sqrt(max(1, chi2_red))``, and NaN for the damping ratio of a
    mode the record does not resolve (``damping_resolution``); both statistical sets are
    in ``stderr_jacobian`` (scaled by chi2_red) / ``stderr_bootstrap``.
    ``structure_model`` is the model the data chose ("shear" or "general", by BIC;
    ``fit["model_selection"]``); ``stiffness_K_N_per_m`` the fitted stiffness matrix as
    tested (with the added stiffness); for the general model ``story_stiffness_N_per_m``
    is the equivalent shear building's (:func:`equivalent_story_stiffness`),
    ``frequencies_hz``, ``damping_ratios`` those of its complex modes and
    ``mode_shapes`` their real parts, and ``masses_kg`` the given masses with its
    fitted ratios (the control floor's the given one; ``stderr["masses_kg"]``).
    ``covariance``: the chosen fit's parameters and
    their stated covariance (:func:`~pipeline.identify.model_choice.parameter_covariance`);
    ``residual_spectrum``: its normalised residual against frequency, binned
    (:func:`~pipeline.identify.spectra.residual_spectrum`).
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
    stderr_statistical: Mapping[str, np.ndarray]
    damping_resolution: Mapping[str, Any]
    initial: Mapping[str, Any]
    fit: Mapping[str, Any]
    frf: Mapping[str, tuple[FrequencyResponse, ...]] = field(default_factory=dict)
    structure_model: str = "shear"
    stiffness_K_N_per_m: np.ndarray | None = None
    covariance: ParameterCovariance | None = None
    residual_spectrum: Mapping[str, Any] = field(default_factory=dict)

    def model(self) -> StructuralModel:
        """The fitted structure as a :class:`StructuralModel`."""
        if self.stiffness_K_N_per_m is not None:
            K = np.array(self.stiffness_K_N_per_m, float)
        else:
            K = shear_stiffness_matrix(self.story_stiffness_N_per_m)
            c = self.control_floor - 1
            K[c, c] += self.added_stiffness_N_per_m
        return StructuralModel(
            M=np.diag(self.masses_kg), K=K, C=self.damping_C, control_floor=self.control_floor
        )


# ------------------------------------------------------------- starting values, fit


#: Two local maxima closer than this fraction of their frequency (or 3 bins) are one
#: mode whose peak the estimate's noise split (modes of a shear building of up to 8
#: stories are 10 % or more apart); the less prominent one is not a mode.
PEAK_MIN_SEPARATION_FRAC = 0.04


def _pick_peaks(f: np.ndarray, S: np.ndarray, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (parabolic interpolation) and half-power damping of the n most
    prominent peaks of the magnitude ``S`` that are at least
    :data:`PEAK_MIN_SEPARATION_FRAC` apart, sorted by frequency."""
    idx, props = sig.find_peaks(S, prominence=0.0)
    df = f[1] - f[0]
    chosen: list[int] = []
    for i in idx[np.argsort(props["prominences"], kind="stable")[::-1]]:
        if len(chosen) == n_modes:
            break
        if all(abs(f[i] - f[c]) > max(3 * df, PEAK_MIN_SEPARATION_FRAC * f[c]) for c in chosen):
            chosen.append(int(i))
    if len(chosen) < n_modes:
        raise ValueError(
            f"found only {len(chosen)} resonance peak(s) in the FRF, expected "
            f"{n_modes}: check the band and the excitation"
        )
    top = np.sort(np.asarray(chosen))
    freqs, zetas = [], []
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
        w1, _, _ = modal_params(masses, np.ones(n), np.zeros((n, n)))
        k0 = np.full(n, ((2 * np.pi * f_peaks[0]) / w1[0]) ** 2)
    logk0 = np.log(k0)

    def res(theta: np.ndarray) -> np.ndarray:
        wn, _, _ = modal_params(masses, np.exp(theta), added_K)
        return np.concatenate([wn / (2 * np.pi) / f_peaks - 1.0, 0.02 * (theta - logk0)])

    out = so.least_squares(res, logk0, method="lm")
    return np.exp(out.x), method + ", refined to the peak frequencies"


# ------------------------------------------------------------------------ the phases


@dataclass(frozen=True)
class _MeasuredFRFs:
    """The pooled H1 estimate of base acceleration to the outputs: ``H`` and
    ``coherence`` ``(n_f, n_out)``, the H1 standard error ``sigma`` and the effective
    number of averages ``n_avg``; ``welch`` keeps every segment for the bootstrap."""

    welch: WelchFRF
    H: np.ndarray
    coherence: np.ndarray
    sigma: np.ndarray
    n_avg: float

    @property
    def f_hz(self) -> np.ndarray:
        return self.welch.f_hz


@dataclass(frozen=True)
class _StartingValues:
    """Picked peaks (``f_peaks``, half-power ``zeta_peaks``) and the story stiffnesses
    ``k0`` derived from them by ``method``."""

    f_peaks: np.ndarray
    zeta_peaks: np.ndarray
    k0: np.ndarray
    method: str

    @property
    def theta0(self) -> np.ndarray:
        return np.concatenate([np.log(self.k0), np.log(self.zeta_peaks)])

    def record(self) -> dict[str, Any]:
        """The ``initial`` entry of :class:`StructureID`."""
        return {
            "method": "peak picking (parabolic), half-power damping; " + self.method,
            "frequencies_hz": self.f_peaks.tolist(),
            "damping_ratios": self.zeta_peaks.tolist(),
            "story_stiffness_N_per_m": self.k0.tolist(),
        }


def _check_runs(
    runs: Sequence[IdentificationRun], masses_kg: Sequence[float] | np.ndarray
) -> tuple[np.ndarray, float, tuple[str, ...]]:
    """``(masses, fs_hz, output kinds)`` of runs that can be pooled; raises otherwise."""
    if not runs:
        raise ValueError("identify_structure: no identification runs given")
    m = np.asarray(masses_kg, dtype=float)
    n = m.size
    if not (np.all(np.isfinite(m)) and np.all(m > 0)):
        raise ValueError(f"identify_structure: masses_kg must be positive, got {m.tolist()}")
    fs = runs[0].fs_hz
    kinds0 = runs[0].output_kinds()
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
        if r.output_kinds() != kinds0:
            raise ValueError(
                f"identify_structure: run {r.label!r} has other outputs than run {runs[0].label!r}"
            )
    return m, fs, kinds0


def _measure_frfs(
    runs: Sequence[IdentificationRun], fs: float, cfg: IdentifyConfig
) -> _MeasuredFRFs:
    """Welch H1 of base acceleration to every output, pooled over the runs."""
    wf = welch_frf(
        [r.base_acc_m_s2 for r in runs],
        [r.output_blocks() for r in runs],
        fs,
        segment_s=cfg.welch_segment_s,
        overlap=cfg.welch_overlap,
        band_hz=cfg.band_hz,
    )
    H, coh = wf.estimate()
    n_avg = wf.n_effective
    sigma = h1_sigma(H, coh, n_avg)
    return _MeasuredFRFs(welch=wf, H=H, coherence=coh, sigma=sigma, n_avg=n_avg)


def _quadrature_shapes(
    f: np.ndarray,
    Hd_est: np.ndarray,
    use: np.ndarray,
    floors: np.ndarray,
    f_peaks: np.ndarray,
    n: int,
) -> np.ndarray:
    """Mode shapes ``(n, n_modes)`` from the displacement FRFs at the picked peaks
    (phase of the top floor removed, real part, 1 at the top floor)."""
    shapes = np.empty((n, n))
    for r_, fr in enumerate(f_peaks):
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
    return shapes


def _starting_values(
    meas: _MeasuredFRFs,
    kinds: tuple[str, ...],
    floors: np.ndarray,
    masses: np.ndarray,
    added_K: np.ndarray,
) -> _StartingValues:
    """Peak picking on the acceleration FRF (or omega^2 |H_x|), quadrature mode shapes
    and the stiffnesses they imply."""
    f, H = meas.f_hz, meas.H
    n = masses.size
    w2 = (2 * np.pi * f[:, None]) ** 2
    is_acc = np.array([k == "abs_acc" for k in kinds])
    Hd_est = np.where(is_acc, (H - 1.0) / (-w2), H)  # relative displacement FRF estimates
    use = is_acc if is_acc.any() else ~is_acc
    S = np.sum(np.abs(Hd_est[:, use]) * w2, axis=1)
    f_pk, z_pk = _pick_peaks(f, S, n)
    shapes = _quadrature_shapes(f, Hd_est, use, floors, f_pk, n)
    k0, init_method = _initial_stiffness(masses, added_K, f_pk, shapes)
    return _StartingValues(f_peaks=f_pk, zeta_peaks=z_pk, k0=k0, method=init_method)


def _fit_mask(
    f: np.ndarray, coh: np.ndarray, f_peaks: np.ndarray, cfg: IdentifyConfig, n: int
) -> np.ndarray:
    """The bins fitted ``(n_f, n_out)``: in a mode window and coherent enough."""
    if cfg.mode_window_frac is None:
        in_win = np.ones(f.size, dtype=bool)
    else:
        in_win = np.zeros(f.size, dtype=bool)
        for fr in f_peaks:
            in_win |= np.abs(f - fr) <= cfg.mode_window_frac * fr
    mask = in_win[:, None] & (coh >= cfg.coherence_min)
    if mask.sum() < 2 * n + 2:
        raise ValueError(
            f"identify_structure: only {int(mask.sum())} FRF bins with coherence "
            f">= {cfg.coherence_min} in the mode windows: too little excitation "
            "or too much noise"
        )
    return mask


def _jacobian_errors(
    prob: StructureProblem, res: so.OptimizeResult
) -> tuple[dict[str, np.ndarray], float, np.ndarray]:
    """Jacobian standard errors (frequencies by the delta method), the reduced
    chi-square of the fit and the covariance of its ``theta``."""
    n = prob.n
    theta = res.x
    cov, se_theta, chi2 = jacobian_stderr(res)
    k, zeta = prob.params(theta)
    se_f = delta_method_stderr(prob.frequencies, theta, cov)
    se_jac = {
        "story_stiffness_N_per_m": k * se_theta[:n],
        "damping_ratios": zeta * se_theta[n:],
        "frequencies_hz": se_f,
    }
    return se_jac, chi2, cov


def _bootstrap_errors(
    prob: StructureProblem,
    theta: np.ndarray,
    meas: _MeasuredFRFs,
    cfg: IdentifyConfig,
    map_items: MapItems = map_in_order,
) -> dict[str, np.ndarray]:
    """Standard errors from a seeded block bootstrap over the Welch segments, refit per
    replicate from ``theta`` (the refits through ``map_items``); empty with
    ``n_bootstrap = 0``."""
    if cfg.n_bootstrap <= 0:
        return {}
    n = prob.n
    wf = meas.welch
    rng = np.random.default_rng(cfg.seed)
    block = max(1, round(1.0 / (1.0 - cfg.welch_overlap)))
    jobs = []
    for _ in range(cfg.n_bootstrap):
        segs = block_bootstrap(rng, wf.run_of_segment, block)
        Hb, cohb = wf.estimate(segs)
        jobs.append(ShearReplicate(prob, theta, Hb, h1_sigma(Hb, cohb, meas.n_avg)))
    D = np.array(map_items(shear_replicate, jobs))
    sd = D.std(axis=0, ddof=1) if D.shape[0] > 1 else np.full(D.shape[1], np.nan)
    return {
        "story_stiffness_N_per_m": sd[:n],
        "damping_ratios": sd[n : 2 * n],
        "frequencies_hz": sd[2 * n :],
    }


#: (kind, label, unit in the output names) of the FRFs shown per run.
_FRF_KINDS = (
    ("abs_acc", "base acceleration to floor absolute acceleration", "acc"),
    (
        "rel_disp",
        "base acceleration to floor relative displacement (m per m/s^2)",
        "rel_disp",
    ),
)


def _run_frfs(
    runs: Sequence[IdentificationRun],
    wf: WelchFRF,
    prob: StructureProblem,
    theta: np.ndarray,
    kinds: tuple[str, ...],
    floors: np.ndarray,
) -> dict[str, tuple[FrequencyResponse, ...]]:
    """Measured (each run on its own) vs model FRFs over the whole band, by run label."""
    f = wf.f_hz
    frf: dict[str, tuple[FrequencyResponse, ...]] = {}
    for ri, r in enumerate(runs):
        Hr, cr = wf.subset_runs(ri).estimate()
        Hm = prob.model(theta, f)
        items = []
        for kind, label, unit in _FRF_KINDS:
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
    return frf


def _residual_spectrum(
    chosen: CandidateFit,
    meas: _MeasuredFRFs,
    kinds: tuple[str, ...],
    floors: np.ndarray,
    cfg: IdentifyConfig,
) -> dict[str, Any]:
    """The chosen fit's normalised residual on the bins it fitted, binned per output
    (:func:`~pipeline.identify.spectra.residual_spectrum`)."""
    prob = chosen.problem
    r = np.zeros(meas.H.shape, complex)
    rows = prob.rows
    r[rows] = (prob.model(chosen.theta) - meas.H[rows]) / meas.sigma[rows]
    units = dict((k, u) for k, _label, u in _FRF_KINDS)
    names = [f"floor{floors[j] + 1}_{units[k]}" for j, k in enumerate(kinds)]
    return residual_spectrum(meas.f_hz, r, prob.mask, cfg.band_hz, names)


def _fit_record(
    cfg: IdentifyConfig,
    kinds: tuple[str, ...],
    f_peaks: np.ndarray,
    wf: WelchFRF,
    mask: np.ndarray,
    res: so.OptimizeResult,
    chi2: float,
) -> dict[str, Any]:
    """The ``fit`` entry of :class:`StructureID`."""
    return {
        "method": "weighted complex least squares on H1 FRFs (scipy least_squares, trf)",
        "parameters": "log story stiffness, log modal damping ratio",
        "outputs": list(kinds),
        "band_hz": [float(cfg.band_hz[0]), float(cfg.band_hz[1])],
        "mode_windows_hz": [
            [
                float(fr * (1 - (cfg.mode_window_frac or 0))),
                float(fr * (1 + (cfg.mode_window_frac or 0))),
            ]
            for fr in f_peaks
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


# ------------------------------------------------------------------------ the fit


def _widen_by_local_misfit(
    chosen: CandidateFit, meas: _MeasuredFRFs, stated: dict[str, Any],
    statistical: Mapping[str, Any], birge: float,
) -> np.ndarray:  # fmt: skip
    """Each mode's frequency and damping ratio stated with the larger of the fit's Birge
    ratio and the mode's own (:func:`~pipeline.identify.spectra.local_birge_ratios`,
    model-form error near its resonance); updates ``stated`` in place and returns the
    local ratios."""
    prob = chosen.problem
    rows = prob.rows
    resid = (prob.model(chosen.theta) - meas.H[rows]) / meas.sigma[rows]
    local = local_birge_ratios(prob.f[rows], resid, prob.mask[rows], chosen.frequencies_hz,
                               chosen.damping_ratios)  # fmt: skip
    factor = np.maximum(local, birge)
    for key in ("frequencies_hz", "damping_ratios"):
        stated[key] = np.asarray(statistical[key], float) * factor
    return local


@dataclass(frozen=True)
class StructureFit:
    """The structure fit before its errors (:func:`fit_structure`): what
    :func:`identify_structure` goes on from, and the chosen candidate's matrices
    (``chosen.masses_kg``, ``chosen.K``, ``chosen.C``: the identified values)."""

    runs: tuple[IdentificationRun, ...]
    config: IdentifyConfig
    fs_hz: float
    kinds: tuple[str, ...]
    floors: np.ndarray
    meas: _MeasuredFRFs
    start: _StartingValues
    res: so.OptimizeResult  # the shear fit's
    chosen: CandidateFit  # its se_boot still empty
    fit: dict[str, Any]
    added_stiffness_N_per_m: float
    control_floor: int


def fit_structure(
    runs: Sequence[IdentificationRun],
    masses_kg: Sequence[float] | np.ndarray,
    *,
    config: IdentifyConfig | None = None,
    added_stiffness_N_per_m: float = 0.0,
    control_floor: int = 1,
    jacobian_errors: bool = True,
) -> StructureFit:
    """The structure's fit from white-noise base-excitation runs, without its errors'
    refits: FRFs, starting values, the shear fit and, with ``general_model``, the
    general candidate and the choice. The values :func:`identify_structure` gives
    (which goes on from this) are ``StructureFit.chosen``'s.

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
    jacobian_errors
        False: the general candidate's Jacobian errors (its delta method, most of a
        fit's cost after the fit) are left empty, for a fit whose errors may not be
        used; :func:`identify_structure` computes them when it goes on from it.

    Raises
    ------
    ValueError
        No runs, runs of different rates or sizes, too few resonance peaks, or no bin
        with enough coherence.
    """
    cfg = config or IdentifyConfig()
    m, fs, kinds = _check_runs(runs, masses_kg)
    n = m.size
    added_K = np.zeros((n, n))
    added_K[control_floor - 1, control_floor - 1] = added_stiffness_N_per_m
    floors = np.array([i % n for i in range(len(kinds))])
    meas = _measure_frfs(runs, fs, cfg)
    f = meas.f_hz
    start = _starting_values(meas, kinds, floors, m, added_K)
    mask = _fit_mask(f, meas.coherence, start.f_peaks, cfg, n)

    kernel = leakage_kernel(meas.welch.window, fs) if cfg.leakage_correction else None
    prob = StructureProblem(m, added_K, kinds, floors, f, mask, kernel)
    res = fit_shear(prob, start.theta0, meas.H, meas.sigma)
    if not res.success:
        log.warning("identify_structure: least squares did not converge: %s", res.message)
    se_jac, chi2, cov_theta = _jacobian_errors(prob, res)
    shear = shear_candidate(prob, res, se_jac, {}, chi2, cov_theta, control_floor)
    fit = _fit_record(cfg, kinds, start.f_peaks, meas.welch, mask, res, chi2)
    chosen = shear
    if cfg.general_model:
        general = general_candidate(prob, res.x, meas.H, meas.sigma, kernel, control_floor,
                                    jacobian_errors)  # fmt: skip
        selection = model_selection(shear, general)
        fit["model_selection"] = selection
        if selection["chosen"] == "general":
            chosen = general
            fit.update(general.fit)
    return StructureFit(tuple(runs), cfg, fs, kinds, floors, meas, start, res, chosen, fit,
                        float(added_stiffness_N_per_m), control_floor)  # fmt: skip


def identify_structure(
    runs: Sequence[IdentificationRun],
    masses_kg: Sequence[float] | np.ndarray,
    *,
    config: IdentifyConfig | None = None,
    added_stiffness_N_per_m: float = 0.0,
    control_floor: int = 1,
    map_items: MapItems = map_in_order,
    fitted: StructureFit | None = None,
) -> StructureID:
    """Identify a shear-building model from white-noise base-excitation runs: the fit
    (:func:`fit_structure`, or ``fitted``, its result for these arguments), then its
    errors (the bootstrap's or the general model's jackknife refits through
    ``map_items``: default here, in order; the day command passes its executor's
    workers), the errors' scale and the FRFs. Raises ValueError as
    :func:`fit_structure` does."""
    sf = fitted or fit_structure(runs, masses_kg, config=config, control_floor=control_floor,
                                 added_stiffness_N_per_m=added_stiffness_N_per_m)  # fmt: skip
    runs, cfg, fs, kinds, floors, meas, start, chosen = (
        sf.runs, sf.config, sf.fs_hz, sf.kinds, sf.floors, sf.meas, sf.start, sf.chosen
    )  # fmt: skip
    fit, added, control_floor = dict(sf.fit), sf.added_stiffness_N_per_m, sf.control_floor
    if chosen.name == "general" and not chosen.se_jac:  # fit_structure(jacobian_errors=False)
        chosen = dataclasses.replace(chosen, se_jac=general_jacobian_errors(chosen))
    if chosen.name == "shear":
        se_boot = _bootstrap_errors(chosen.problem, sf.res.x, meas, cfg, map_items)
        chosen = dataclasses.replace(chosen, se_boot=se_boot)
    else:
        block = max(1, round(1.0 / (1.0 - cfg.welch_overlap)))
        jack = general_jackknife(chosen, meas.welch, meas.n_avg, block, map_items=map_items)
        chosen = dataclasses.replace(chosen, se_boot=jack)
    se_stated, se_stat, birge = stated_and_statistical(chosen.se_boot, chosen.se_jac, chosen.chi2)
    local_birge = _widen_by_local_misfit(chosen, meas, se_stated, se_stat, birge)
    resolution = damping_resolution(
        chosen.frequencies_hz,
        chosen.damping_ratios,
        meas.welch,
        min(r.base_acc_m_s2.size for r in runs) / fs,
        cfg.welch_segment_s,
        leakage_corrected=bool(cfg.leakage_correction),
    )
    unresolved = [md["mode"] - 1 for md in resolution["modes"] if not md["resolved"]]
    if unresolved:
        se_stated["damping_ratios"] = se_stated["damping_ratios"].copy()
        se_stated["damping_ratios"][unresolved] = np.nan
    fit["structure_model"] = chosen.name
    fit["birge_ratio"] = birge
    fit["local_birge_ratios"] = local_birge.tolist()
    resampled = "jackknife over blocks of" if chosen.name == "general" else "bootstrap over"
    fit["stderr_statistical"] = f"{resampled} Welch segments" if chosen.se_boot else "Jacobian"
    frf = _run_frfs(runs, meas.welch, chosen.problem, chosen.theta, kinds, floors)
    residuals = _residual_spectrum(chosen, meas, kinds, floors, cfg)
    log.info(
        "identified structure (%s model): f = %s Hz, zeta = %s, k = %s N/m",
        chosen.name,
        np.round(chosen.frequencies_hz, 4),
        np.round(chosen.damping_ratios, 5),
        np.round(chosen.story_stiffness_N_per_m, 0),
    )
    return StructureID(
        masses_kg=chosen.masses_kg,
        story_stiffness_N_per_m=chosen.story_stiffness_N_per_m,
        damping_ratios=chosen.damping_ratios,
        damping_C=chosen.C,
        frequencies_hz=chosen.frequencies_hz,
        mode_shapes=chosen.mode_shapes,
        added_stiffness_N_per_m=added,
        control_floor=control_floor,
        stderr=se_stated,
        stderr_jacobian=chosen.se_jac,
        stderr_bootstrap=chosen.se_boot,
        stderr_statistical=se_stat,
        damping_resolution=resolution,
        initial=start.record(),
        fit=fit,
        frf=frf,
        structure_model=chosen.name,
        stiffness_K_N_per_m=chosen.K,
        covariance=parameter_covariance(chosen, se_stated),
        residual_spectrum=residuals,
    )
