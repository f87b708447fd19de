r"""The tendons and the actuator, from an actuator-identification run (table still,
actuator following an open-loop command).

* The actuator path :math:`x_a = g\,e^{-s\tau}/(1 + s/\omega_a)\,x_{cmd}`
  (:func:`actuator_frf`) by complex least squares on the command-to-piston H1 FRF
  (:func:`identify_actuator_path`; recorded, i.e. raw, channels, the ratio of their
  analog anti-alias filters divided out), started from the magnitude roll-off and the
  phase slope, with Jacobian and block-bootstrap standard errors.
* The tendons' k_h = n k_c cos^2(theta) by least squares of the horizontal force on
  ``x_a - x_1``, both zero-phase low-passed, with an offset
  (:func:`identify_tendon_stiffness`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize as so
import scipy.signal as sig

from pipeline.config import IdentifyConfig
from pipeline.data import ActuatorModel, FrequencyResponse, ParameterCovariance
from pipeline.identify.spectra import (
    WelchFRF,
    block_bootstrap,
    delta_method_covariance,
    h1_sigma,
    jacobian_stderr,
    residual_spectrum,
    stated_and_statistical,
    stated_covariance,
    welch_frf,
)
from pipeline.reconstruct.signals import analog_butterworth_response

log = logging.getLogger(__name__)

__all__ = [
    "ActuatorID",
    "ActuatorPathID",
    "TendonID",
    "actuator_frf",
    "identify_actuator",
    "identify_actuator_path",
    "identify_tendon_stiffness",
]


# ------------------------------------------------------------------- model, results


def _filter_response(f_hz: np.ndarray, lowpass: tuple[float, int] | None) -> np.ndarray:
    """The analog anti-alias filter ``(lowpass_hz, order)`` at ``f_hz``; 1 without one."""
    if lowpass is None:
        return np.ones(np.shape(f_hz), dtype=complex)
    return analog_butterworth_response(f_hz, *lowpass)


def actuator_frf(f_hz: np.ndarray, gain: float, bandwidth_hz: float, delay_s: float) -> np.ndarray:
    """``gain exp(-i w delay) / (1 + i f / bandwidth)`` at ``f_hz``."""
    f = np.asarray(f_hz, dtype=float)
    return gain * np.exp(-2j * np.pi * f * delay_s) / (1.0 + 1j * f / bandwidth_hz)


@dataclass(frozen=True)
class ActuatorPathID:
    """Result of :func:`identify_actuator_path`. The actuator's ``*_stderr`` are the
    stated errors: ``stderr_statistical`` (bootstrap where computed, else Jacobian)
    times the fit's Birge ratio ``sqrt(max(1, chi2_red))``; ``covariance`` their joint
    stated covariance (``actuator.<field>``), ``residual_spectrum`` the fit's
    normalised residual against frequency, binned."""

    actuator: ActuatorModel
    frf: FrequencyResponse
    stderr_jacobian: Mapping[str, float]
    stderr_bootstrap: Mapping[str, float]
    stderr_statistical: Mapping[str, float]
    initial: Mapping[str, float]
    fit: Mapping[str, Any]
    covariance: ParameterCovariance | None = None
    residual_spectrum: Mapping[str, Any] = field(default_factory=dict)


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


# --------------------------------------------------------------- the actuator path


@dataclass(frozen=True)
class _ActuatorSpectrum:
    """The command-to-piston H1 estimate: ``H`` and ``coherence`` at ``f_hz`` (the
    analog filters' ratio ``filt`` divided out), the bins ``keep`` coherent enough to
    fit; ``welch`` keeps every segment for the bootstrap."""

    welch: WelchFRF
    filt: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    keep: np.ndarray
    n_avg: float

    @property
    def f_hz(self) -> np.ndarray:
        return self.welch.f_hz


def _actuator_spectrum(
    cmd_m: np.ndarray,
    actuator_disp_m: np.ndarray,
    fs_hz: float,
    cmd_lowpass: tuple[float, int] | None,
    disp_lowpass: tuple[float, int] | None,
    cfg: IdentifyConfig,
    label: str,
) -> _ActuatorSpectrum:
    """Welch H1 of command to piston, filters divided out; raises without enough
    coherent bins."""
    wf = welch_frf(
        [np.asarray(cmd_m, float)],
        [np.asarray(actuator_disp_m, float)],
        fs_hz,
        segment_s=cfg.actuator_segment_s,
        overlap=cfg.welch_overlap,
        band_hz=(cfg.actuator_band_hz[0], min(cfg.actuator_band_hz[1], 0.45 * fs_hz)),
    )
    f = wf.f_hz
    filt = _filter_response(f, disp_lowpass) / _filter_response(f, cmd_lowpass)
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
    return _ActuatorSpectrum(welch=wf, filt=filt, H=H, coherence=coh, keep=keep, n_avg=n_avg)


def _actuator_start(fk: np.ndarray, Hk: np.ndarray) -> tuple[float, float, float]:
    """``(gain, bandwidth_hz, delay_s)`` to start from: the gain from the lowest bins,
    the bandwidth from the roll-off, the delay from the phase slope left after the lag."""
    g0 = float(np.median(np.abs(Hk[: max(3, fk.size // 10)])))
    y = g0**2 / np.abs(Hk) ** 2 - 1.0
    slope = float(np.sum(y * fk**2) / np.sum(fk**4))
    fa0 = 1.0 / math.sqrt(slope) if slope > 0 else float(fk[-1])
    fa0 = float(np.clip(fa0, 0.5 * fk[0] + 1e-3, 10.0 * fk[-1]))
    ph = np.unwrap(np.angle(Hk)) + np.arctan(fk / fa0)
    tau0 = float(-np.sum(ph * 2 * np.pi * fk) / np.sum((2 * np.pi * fk) ** 2))
    return g0, fa0, tau0


def _actuator_residual(
    theta: np.ndarray, fk: np.ndarray, Hm: np.ndarray, s: np.ndarray
) -> np.ndarray:
    """Weighted residual of ``theta = (log gain, log bandwidth_hz, delay_s)``."""
    r = (actuator_frf(fk, math.exp(theta[0]), math.exp(theta[1]), theta[2]) - Hm) / s
    return np.concatenate([r.real, r.imag])


def _fit_actuator_frf(
    theta0: np.ndarray, fk: np.ndarray, Hk: np.ndarray, sigma: np.ndarray
) -> so.OptimizeResult:
    """Levenberg-Marquardt fit of :func:`actuator_frf` to ``Hk`` at ``fk``."""
    return so.least_squares(
        _actuator_residual,
        theta0,
        args=(fk, Hk, sigma),
        method="lm",
        x_scale=np.array([1.0, 1.0, 1e-3]),
    )


def _actuator_bootstrap(
    spec: _ActuatorSpectrum, theta: np.ndarray, cfg: IdentifyConfig
) -> dict[str, float]:
    """Standard errors from a seeded block bootstrap over the Welch segments (refit per
    replicate from ``theta``); empty with ``n_bootstrap = 0`` or 2 segments or fewer."""
    wf, keep = spec.welch, spec.keep
    if not (cfg.n_bootstrap > 0 and wf.n_segments > 2):
        return {}
    fk = spec.f_hz[keep]
    rng = np.random.default_rng(cfg.seed + 1)
    block = max(1, round(1.0 / (1.0 - cfg.welch_overlap)))
    draws = []
    for _ in range(cfg.n_bootstrap):
        segs = block_bootstrap(rng, wf.run_of_segment, block)
        Hb, cb = wf.estimate(segs)
        Hbk = Hb[keep, 0] / spec.filt[keep]
        rb = _fit_actuator_frf(theta, fk, Hbk, h1_sigma(Hbk, cb[keep, 0], spec.n_avg))
        draws.append([math.exp(rb.x[0]), math.exp(rb.x[1]), rb.x[2]])
    sd = np.array(draws).std(axis=0, ddof=1)
    return {"gain": float(sd[0]), "bandwidth_hz": float(sd[1]), "delay_s": float(sd[2])}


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
    spec = _actuator_spectrum(cmd_m, actuator_disp_m, fs_hz, cmd_lowpass, disp_lowpass, cfg, label)
    f, H, coh, keep = spec.f_hz, spec.H, spec.coherence, spec.keep
    fk, Hk = f[keep], H[keep]
    g0, fa0, tau0 = _actuator_start(fk, Hk)
    theta0 = np.array([math.log(g0), math.log(fa0), tau0])
    res = _fit_actuator_frf(theta0, fk, Hk, h1_sigma(Hk, coh[keep], spec.n_avg))
    cov_theta, se, chi2 = jacobian_stderr(res)
    g, fa, tau = math.exp(res.x[0]), math.exp(res.x[1]), float(res.x[2])
    se_jac = {"gain": g * se[0], "bandwidth_hz": fa * se[1], "delay_s": float(se[2])}
    se_boot = _actuator_bootstrap(spec, res.x, cfg)
    stated, statistical, birge = stated_and_statistical(se_boot, se_jac, chi2)
    se_use = {k: float(v) for k, v in stated.items()}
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
    sigma_k = h1_sigma(Hk, coh[keep], spec.n_avg)
    residual = (actuator_frf(fk, g, fa, tau) - Hk) / sigma_k
    residuals = residual_spectrum(
        fk,
        residual[:, None],
        np.ones((fk.size, 1), bool),
        (float(fk[0]), float(fk[-1])),
        ["actuator_disp"],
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
        stderr_statistical={k: float(v) for k, v in statistical.items()},
        initial={"gain": g0, "bandwidth_hz": fa0, "delay_s": tau0},
        fit={
            "method": "weighted complex least squares on the H1 FRF (scipy least_squares, lm)",
            "band_hz": [float(fk[0]), float(fk[-1])],
            "n_bins_used": int(keep.sum()),
            "df_hz": float(spec.welch.df_hz),
            "n_segments": spec.welch.n_segments,
            "reduced_chi2": chi2,
            "birge_ratio": birge,
            "stderr_statistical": "bootstrap over Welch segments" if se_boot else "Jacobian",
            "cmd_lowpass": list(cmd_lowpass) if cmd_lowpass else None,
            "disp_lowpass": list(disp_lowpass) if disp_lowpass else None,
            "n_bootstrap": int(cfg.n_bootstrap) if se_boot else 0,
        },
        covariance=_actuator_covariance(res.x, cov_theta, chi2, stated),
        residual_spectrum=residuals,
    )


#: The actuator parameters of the covariance, in order (:class:`ActuatorModel` fields).
_ACTUATOR_PARAMETERS = ("bandwidth_hz", "delay_s", "gain")


def _actuator_covariance(
    theta: np.ndarray, cov_theta: np.ndarray, chi2: float, stated: Mapping[str, Any]
) -> ParameterCovariance:
    """Bandwidth, delay and gain with their stated covariance, by the delta method from
    the fit's ``theta = (log gain, log bandwidth_hz, delay_s)``."""

    def g(t: np.ndarray) -> np.ndarray:
        return np.array([math.exp(t[1]), t[2], math.exp(t[0])])

    cov = delta_method_covariance(g, theta, cov_theta)
    sd = np.array([float(stated[k]) for k in _ACTUATOR_PARAMETERS])
    return ParameterCovariance(
        names=tuple(f"actuator.{k}" for k in _ACTUATOR_PARAMETERS),
        values=g(theta),
        covariance=stated_covariance(cov, chi2, sd),
    )


# ------------------------------------------------------------------------ the tendons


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
