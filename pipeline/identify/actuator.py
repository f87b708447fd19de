r"""The tendons and the actuator, from an actuator-identification run (table still,
actuator following an open-loop command).

* The actuator path by complex least squares on the command-to-piston H1 FRF
  (:func:`identify_actuator_path`; recorded, i.e. raw, channels, the ratio of their
  analog anti-alias filters divided out), in both servo orders of
  :class:`~pipeline.physics.actuator.ActuatorDynamics` (one implementation of the
  model: its frequency response is what is fitted): order 1,
  :math:`x_a = g\,e^{-s\tau}/(1 + s/\omega_a)\,x_{cmd}` (:func:`actuator_frf`),
  started from the magnitude roll-off and the phase slope; order 2, the second-order
  servo valve in the displacement loop and the oil column in series with the tendons
  (the series compliance given, from the locked brace; the control floor's measured
  response to the command closes the control-structure interaction), started from the
  order-1 fit, its parameters bounded. The order is chosen by the structure's criterion
  (:func:`pipeline.identify.model_choice.choose_model`): order 1 where its reduced
  chi-square is within the fit-quality limit, else the lower BIC. Jacobian and
  block-bootstrap standard errors (the bootstrap of the chosen order alone: the choice
  needs only the fits), Birge-inflated.
* With the force, the tendons' k_h (:mod:`pipeline.identify.tendons`,
  :func:`identify_actuator`).
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize as so

from pipeline.config import IdentifyConfig
from pipeline.data import ActuatorModel, FrequencyResponse, ParameterCovariance, Trial
from pipeline.identify.model_choice import MapItems, bic, choose_model, map_in_order
from pipeline.identify.spectra import (
    BAND_CONSISTENCY_BANDS,
    WelchFRF,
    band_consistency_stderr,
    block_bootstrap,
    delta_method_covariance,
    delta_method_stderr,
    h1_sigma,
    jacobian_stderr,
    residual_spectrum,
    stated_and_statistical,
    stated_covariance,
    welch_frf,
)
from pipeline.identify.stacked_fit import least_squares_stacked
from pipeline.identify.tendons import TendonID, identify_tendon_stiffness
from pipeline.physics.actuator import ORDER2_FIELDS, actuator_frf, order2_frequency_responses
from pipeline.physics.models import actuator_dynamics
from pipeline.reconstruct.signals import analog_butterworth_response

log = logging.getLogger(__name__)

__all__ = [
    "ORDER1_BOUNDS",
    "ORDER2_BOUNDS",
    "ORDER2_PARAMS",
    "ActuatorID",
    "ActuatorPathID",
    "ServoFit",
    "actuator_frf",
    "channel_lowpass",
    "identify_actuator",
    "identify_actuator_path",
    "lowpass_response",
]


# ------------------------------------------------------------------- model, results


def lowpass_response(f_hz: np.ndarray, lowpass: tuple[float, int] | None) -> np.ndarray:
    """The analog anti-alias filter ``(lowpass_hz, order)`` at ``f_hz``; 1 without one."""
    if lowpass is None:
        return np.ones(np.shape(f_hz), dtype=complex)
    return analog_butterworth_response(f_hz, *lowpass)


def channel_lowpass(trial: Trial, name: str) -> tuple[float, int] | None:
    """``(lowpass_hz, order)`` of DAQ channel ``name``'s anti-alias filter; None: none."""
    ch = trial.channels.get(f"/daq/{name}")
    if ch is None or ch.info.lowpass_hz is None:
        return None
    return float(ch.info.lowpass_hz), int(ch.info.lowpass_order or 1)


@dataclass(frozen=True)
class ActuatorPathID:
    """Result of :func:`identify_actuator_path`. The actuator's ``*_stderr`` are the
    stated errors: ``stderr_statistical`` (bootstrap where computed, else Jacobian)
    times the fit's Birge ratio ``sqrt(max(1, chi2_red))``, or where larger the
    sub-bands' consistency (:func:`~pipeline.identify.spectra.band_consistency_stderr`,
    model-form error; in ``fit["stderr_band_consistency"]``); ``covariance`` their joint
    stated covariance (``actuator.<field>``), ``residual_spectrum`` the chosen fit's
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
class ActuatorID:
    """Result of :func:`identify_actuator`: the path and (with a force) the tendons."""

    path: ActuatorPathID
    tendons: TendonID | None


# --------------------------------------------------------------- the actuator path


@dataclass(frozen=True)
class _ActuatorSpectrum:
    """The command-to-piston H1 estimate: ``H`` and ``coherence`` at ``f_hz`` (the
    analog filters' ratio ``filt`` divided out), the bins ``keep`` coherent enough to
    fit; ``welch`` keeps every segment for the bootstrap. ``floor`` (with a floor
    displacement) is the command-to-control-floor estimate on the same segments, ``Hc``
    its FRF (the command's filter divided out by ``floor_filt``)."""

    welch: WelchFRF
    filt: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    keep: np.ndarray
    n_avg: float
    floor: WelchFRF | None = None
    floor_filt: np.ndarray | None = None
    Hc: np.ndarray | None = None

    @property
    def f_hz(self) -> np.ndarray:
        return self.welch.f_hz

    def floor_kept(self, segs: np.ndarray | None = None) -> np.ndarray | None:
        """The floor's FRF at the kept bins (from the segments ``segs``; all: None)."""
        if self.floor is None or self.floor_filt is None:
            return None
        Hc = self.floor.estimate(segs)[0][:, 0] / self.floor_filt
        return Hc[self.keep]


def _actuator_spectrum(
    cmd_m: np.ndarray,
    actuator_disp_m: np.ndarray,
    floor_disp_m: np.ndarray | None,
    fs_hz: float,
    lowpass: tuple[tuple[float, int] | None, tuple[float, int] | None],
    cfg: IdentifyConfig,
    label: str,
) -> _ActuatorSpectrum:
    """Welch H1 of command to piston (and to the control floor), filters divided out
    (``lowpass``: the command's and the piston's); raises without enough coherent bins."""
    cmd_lowpass, disp_lowpass = lowpass
    band = (cfg.actuator_band_hz[0], min(cfg.actuator_band_hz[1], 0.45 * fs_hz))

    def welch(out: np.ndarray) -> WelchFRF:
        return welch_frf(
            [np.asarray(cmd_m, float)],
            [np.asarray(out, float)],
            fs_hz,
            segment_s=cfg.actuator_segment_s,
            overlap=cfg.welch_overlap,
            band_hz=band,
        )

    wf = welch(actuator_disp_m)
    f = wf.f_hz
    filt = lowpass_response(f, disp_lowpass) / lowpass_response(f, cmd_lowpass)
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
    spec = _ActuatorSpectrum(welch=wf, filt=filt, H=H, coherence=coh, keep=keep, n_avg=n_avg)
    if floor_disp_m is None:
        return spec
    floor_filt = 1.0 / lowpass_response(f, cmd_lowpass)
    floor = welch(floor_disp_m)
    Hc = floor.estimate()[0][:, 0] / floor_filt
    return dataclasses.replace(spec, floor=floor, floor_filt=floor_filt, Hc=Hc)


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


#: Bounds of the order-1 fit's parameters ``(log gain, log bandwidth_hz, delay_s)``:
#: gain 0.01-100, bandwidth 0.01 Hz-100 kHz, delay +-0.1 s. The residual is evaluated
#: at the parameters clipped to them (identical inside), so that a step of the
#: Levenberg-Marquardt search far outside cannot overflow (seed 20270105 of the frame
#: rig did: ``math.exp`` of a log-bandwidth above 709).
ORDER1_BOUNDS = (
    np.array([math.log(0.01), math.log(0.01), -0.1]),
    np.array([math.log(100.0), math.log(1e5), 0.1]),
)


def _actuator_residual(
    theta: np.ndarray, fk: np.ndarray, Hm: np.ndarray, s: np.ndarray
) -> np.ndarray:
    """Weighted residual of ``theta = (log gain, log bandwidth_hz, delay_s)`` (clipped
    to :data:`ORDER1_BOUNDS`)."""
    th = np.clip(theta, *ORDER1_BOUNDS)
    r = (actuator_frf(fk, math.exp(th[0]), math.exp(th[1]), th[2]) - Hm) / s
    return np.concatenate([r.real, r.imag])


def _fit_actuator_frf(
    theta0: np.ndarray, fk: np.ndarray, Hk: np.ndarray, sigma: np.ndarray
) -> so.OptimizeResult:
    """Levenberg-Marquardt fit of :func:`actuator_frf` to ``Hk`` at ``fk``; the result
    clipped to :data:`ORDER1_BOUNDS`."""
    res = so.least_squares(
        _actuator_residual,
        np.clip(theta0, *ORDER1_BOUNDS),
        args=(fk, Hk, sigma),
        method="lm",
        x_scale=np.array([1.0, 1.0, 1e-3]),
    )
    res.x = np.clip(res.x, *ORDER1_BOUNDS)
    return res


#: The order-2 fit's parameters, in order: logs of all but the delay (s).
ORDER2_PARAMS = ORDER2_FIELDS
#: Their bounds (the logs' where a log is fitted): gain 0.1-10, loop crossover
#: 0.5-2000 Hz, valve and oil column 5-5000 Hz, damping ratios 0.02-5, delay 0-50 ms.
ORDER2_BOUNDS = (
    np.array([*np.log([0.1, 0.5, 5.0, 0.02, 5.0, 0.02]), 0.0]),
    np.array([*np.log([10.0, 2000.0, 5000.0, 5.0, 5000.0, 5.0]), 0.05]),
)


def _order2_responses(
    thetas: np.ndarray, fk: np.ndarray, Hc: np.ndarray | None, compliance_ratio: float
) -> np.ndarray:
    """The order-2 actuator's FRFs ``(k, fk.size)`` at ``fk`` of the fit's ``k``
    parameter vectors ``thetas`` (:data:`ORDER2_PARAMS`), ``Hc`` the control floor's."""
    params = np.array([_order2_params(theta) for theta in thetas])
    return order2_frequency_responses(fk, params, series_compliance_ratio=compliance_ratio,
                                      floor_over_cmd=Hc)  # fmt: skip


def _order2_params(theta: np.ndarray) -> np.ndarray:
    """The order-2 fit's parameters (:data:`ORDER2_PARAMS`) of ``theta``."""
    return np.array([*np.exp(theta[:6]), theta[6]])


def _fit_order2(
    theta0: np.ndarray,
    fk: np.ndarray,
    Hk: np.ndarray,
    sigma: np.ndarray,
    Hc: np.ndarray | None,
    compliance_ratio: float,
) -> so.OptimizeResult:
    """Bounded (trust-region) fit of the order-2 actuator's FRF to ``Hk`` at ``fk``,
    the control floor's FRF ``Hc`` driving the series compliance."""

    def residuals(thetas: np.ndarray) -> np.ndarray:
        r = (_order2_responses(thetas, fk, Hc, compliance_ratio) - Hk) / sigma
        return np.concatenate([r.real, r.imag], axis=1)

    return least_squares_stacked(
        residuals,
        np.clip(theta0, ORDER2_BOUNDS[0] + 1e-9, ORDER2_BOUNDS[1] - 1e-9),
        bounds=ORDER2_BOUNDS,
        method="trf",
        x_scale=np.array([1.0] * 6 + [1e-3]),
    )


def _order2_start(order1: ActuatorModel) -> np.ndarray:
    """Where the order-2 fit starts, from the order-1 fit: the same gain, the loop's
    crossover at 0.3 of the order-1 bandwidth, the valve and the oil column at 1.2 and
    1.3 times it (damping 0.7 and 0.5), half the delay (the rest was the servo's lag).
    Measured on the frame day: four such starts from 0.25 to 0.5 times reach the same
    optimum."""
    fa, tau = order1.bandwidth_hz, max(order1.delay_s, 0.0)
    return np.array(
        [*np.log([order1.gain, 0.3 * fa, 1.2 * fa, 0.7, 1.3 * fa, 0.5]), min(0.5 * tau, 0.04)]
    )


#: A bootstrap replicate of the actuator's FRF: ``(H, sigma, Hc)``, the kept bins'
#: FRF, its H1 errors and the control floor's FRF (or None).
Replicate = tuple[np.ndarray, np.ndarray, np.ndarray | None]


def _bootstrap_replicates(spec: _ActuatorSpectrum, cfg: IdentifyConfig) -> tuple[Replicate, ...]:
    """The seeded block bootstrap's replicates over the Welch segments (the same for
    either servo order); none with ``n_bootstrap = 0`` or 2 segments or fewer."""
    wf, keep = spec.welch, spec.keep
    if not (cfg.n_bootstrap > 0 and wf.n_segments > 2):
        return ()
    rng = np.random.default_rng(cfg.seed + 1)
    block = max(1, round(1.0 / (1.0 - cfg.welch_overlap)))
    replicates: list[Replicate] = []
    for _ in range(cfg.n_bootstrap):
        segs = block_bootstrap(rng, wf.run_of_segment, block)
        Hb, cb = wf.estimate(segs)
        Hbk = Hb[keep, 0] / spec.filt[keep]
        replicates.append((Hbk, h1_sigma(Hbk, cb[keep, 0], spec.n_avg), spec.floor_kept(segs)))
    return tuple(replicates)


def _bootstrap_stderr(refits: Sequence[np.ndarray], names: tuple[str, ...]) -> dict[str, float]:
    """The standard deviations of the replicates' refitted parameters ``names``; empty
    without replicates."""
    if not refits:
        return {}
    sd = np.array(refits).std(axis=0, ddof=1)
    return {k: float(v) for k, v in zip(names, sd, strict=True)}


@dataclass(frozen=True)
class ServoFit:
    """One servo order's fit: its actuator, Jacobian, bootstrap, statistical and stated
    errors (keyed like the actuator's fields), the weighted chi-square (reduced and
    total), its parameters and residuals (:class:`~pipeline.identify.model_choice.
    FitCriteria`, ``name`` ``order_1`` or ``order_2``)."""

    name: str
    actuator: ActuatorModel
    stderr_jacobian: Mapping[str, float]
    stderr_bootstrap: Mapping[str, float]
    stderr_statistical: Mapping[str, float]
    chi2: float
    chi2_total: float
    n_params: int
    n_residuals: int
    birge: float
    #: The fit's parameters (``actuator.<field>``) with their stated covariance.
    covariance: ParameterCovariance | None = None

    @property
    def bic(self) -> float:
        """:func:`pipeline.identify.model_choice.bic` of the fit."""
        return bic(self.chi2_total, self.n_params, self.n_residuals)


def _servo_fit(
    name: str,
    res: so.OptimizeResult,
    params: Mapping[str, float],
    se_jac: Mapping[str, float],
    se_boot: Mapping[str, float],
    compliance_ratio: float | None,
) -> ServoFit:
    """A :class:`ServoFit` from a fit's result, parameters and errors; order 2 with a
    ``compliance_ratio`` (``None``: order 1)."""
    _cov, _se, chi2 = jacobian_stderr(res)
    stated, statistical, birge = stated_and_statistical(se_boot, se_jac, chi2)
    p, se = {k: float(v) for k, v in params.items()}, {k: float(v) for k, v in stated.items()}
    act = ActuatorModel(
        bandwidth_hz=p["bandwidth_hz"],
        delay_s=p["delay_s"],
        gain=p["gain"],
        bandwidth_hz_stderr=se["bandwidth_hz"],
        delay_s_stderr=se["delay_s"],
        gain_stderr=se["gain"],
    )
    if compliance_ratio is not None:
        act = dataclasses.replace(
            act,
            servo_order=2,
            valve_natural_hz=p["valve_natural_hz"],
            valve_damping_ratio=p["valve_damping_ratio"],
            oil_column_hz=p["oil_column_hz"],
            oil_column_damping_ratio=p["oil_column_damping_ratio"],
            series_compliance_ratio=float(compliance_ratio),
            valve_natural_hz_stderr=se["valve_natural_hz"],
            valve_damping_ratio_stderr=se["valve_damping_ratio"],
            oil_column_hz_stderr=se["oil_column_hz"],
            oil_column_damping_ratio_stderr=se["oil_column_damping_ratio"],
        )
    return ServoFit(
        name=name,
        actuator=act,
        stderr_jacobian=dict(se_jac),
        stderr_bootstrap=dict(se_boot),
        stderr_statistical={k: float(v) for k, v in statistical.items()},
        chi2=chi2,
        chi2_total=float(2.0 * res.cost),
        n_params=int(res.x.size),
        n_residuals=int(res.fun.size),
        birge=birge,
    )


@dataclass(frozen=True)
class _ServoResult:
    """One servo order's fit before its bootstrap: the least-squares result, its
    parameters, Jacobian errors, ``theta``'s covariance and reduced chi-square; a
    bootstrap replicate's ``refit`` (a partial of a top-level function: a worker can run
    it) and the names of what it gives; order 2 with its ``compliance_ratio`` (``None``:
    order 1, its stated errors floored by ``se_band``)."""

    name: str
    res: so.OptimizeResult
    params: Mapping[str, float]
    se_jac: Mapping[str, float]
    cov_theta: np.ndarray
    chi2: float
    refit: Callable[[Replicate], np.ndarray]
    names: tuple[str, ...]
    compliance_ratio: float | None = None
    se_band: Mapping[str, float] = field(default_factory=dict)

    def servo_fit(self, se_boot: Mapping[str, float]) -> ServoFit:
        """The :class:`ServoFit` with the bootstrap's errors ``se_boot`` (empty: none)."""
        return _servo_fit(self.name, self.res, self.params, self.se_jac, se_boot,
                          self.compliance_ratio)  # fmt: skip


def _bootstrapped(sr: _ServoResult, se_boot: Mapping[str, float]) -> ServoFit:
    """The order's :class:`ServoFit` with its bootstrap's errors ``se_boot``, its stated
    errors (order 1: at least the sub-bands' consistency) and their covariance."""
    fit = sr.servo_fit(se_boot)
    if sr.compliance_ratio is None:
        a, se_band = fit.actuator, sr.se_band
        floored = dataclasses.replace(
            a,
            gain_stderr=max(float(a.gain_stderr or 0.0), se_band["gain"]),
            bandwidth_hz_stderr=max(float(a.bandwidth_hz_stderr or 0.0), se_band["bandwidth_hz"]),
            delay_s_stderr=max(float(a.delay_s_stderr or 0.0), se_band["delay_s"]),
        )
        cov = _actuator_covariance(_order1_params, sr.res.x, sr.cov_theta, sr.chi2, floored,
                                   ORDER1_PARAMS)  # fmt: skip
        return dataclasses.replace(fit, actuator=floored, covariance=cov)
    # drawn: the in-band parameters' marginal; the valve and the oil column, above the
    # command's band and resolved only to 5-30 %, are held (a linear draw of them can
    # go negative, and the sims within the band hardly feel them)
    in_band = [ORDER2_PARAMS.index(k) for k in ORDER1_PARAMS]
    covariance = _actuator_covariance(lambda t: _order2_params(t)[in_band], sr.res.x,
                                      sr.cov_theta, sr.chi2, fit.actuator,
                                      ORDER1_PARAMS)  # fmt: skip
    return dataclasses.replace(fit, covariance=covariance)


def _order1_refit(theta: np.ndarray, fk: np.ndarray, replicate: Replicate) -> np.ndarray:
    """A bootstrap replicate's order-1 gain, bandwidth (Hz) and delay (s), refitted from
    ``theta`` (top level: a worker process can run it)."""
    rb = _fit_actuator_frf(theta, fk, replicate[0], replicate[1])
    return np.array([math.exp(rb.x[0]), math.exp(rb.x[1]), rb.x[2]])


def _order1_fit(spec: _ActuatorSpectrum) -> tuple[_ServoResult, tuple[float, float, float]]:
    """The order-1 fit, with the sub-bands' consistency errors
    (:func:`_actuator_band_errors`) that floor its stated errors, and where it started."""
    fk, Hk = spec.f_hz[spec.keep], spec.H[spec.keep]
    g0, fa0, tau0 = _actuator_start(fk, Hk)
    theta0 = np.array([math.log(g0), math.log(fa0), tau0])
    sigma = h1_sigma(Hk, spec.coherence[spec.keep], spec.n_avg)
    res = _fit_actuator_frf(theta0, fk, Hk, sigma)
    cov_theta, se, chi2 = jacobian_stderr(res)
    g, fa, tau = math.exp(res.x[0]), math.exp(res.x[1]), float(res.x[2])
    se_jac = {"gain": g * se[0], "bandwidth_hz": fa * se[1], "delay_s": float(se[2])}
    params = {"bandwidth_hz": fa, "delay_s": tau, "gain": g}
    # stated: the larger of the statistical x Birge and the sub-bands' consistency
    se_band = _actuator_band_errors(spec, res.x, sigma)
    refit = functools.partial(_order1_refit, res.x, fk)
    return _ServoResult("order_1", res, params, se_jac, cov_theta, chi2, refit, ORDER1_PARAMS,
                        se_band=se_band), (g0, fa0, tau0)  # fmt: skip


def _order2_refit(
    theta: np.ndarray, fk: np.ndarray, compliance_ratio: float, replicate: Replicate
) -> np.ndarray:
    """A bootstrap replicate's order-2 parameters, refitted from ``theta`` (top level:
    a worker process can run it)."""
    Hb, sb, Hcb = replicate
    Hcb = Hcb if compliance_ratio > 0 else None
    return _order2_params(_fit_order2(theta, fk, Hb, sb, Hcb, compliance_ratio).x)


def _order2_fit(
    spec: _ActuatorSpectrum, order1: ActuatorModel, compliance_ratio: float
) -> _ServoResult:
    """The order-2 fit, started from the order-1 fit (:func:`_order2_start`)."""
    fk, Hk = spec.f_hz[spec.keep], spec.H[spec.keep]
    Hc = spec.floor_kept() if compliance_ratio > 0 else None
    sigma = h1_sigma(Hk, spec.coherence[spec.keep], spec.n_avg)
    res = _fit_order2(_order2_start(order1), fk, Hk, sigma, Hc, compliance_ratio)
    if not res.success:
        log.warning("identify_actuator_path (servo order 2): no convergence: %s", res.message)
    cov, _se, chi2 = jacobian_stderr(res)
    se_jac = dict(zip(ORDER2_PARAMS, delta_method_stderr(_order2_params, res.x, cov), strict=True))
    refit = functools.partial(_order2_refit, res.x, fk, compliance_ratio)
    params = dict(zip(ORDER2_PARAMS, _order2_params(res.x), strict=True))
    return _ServoResult("order_2", res, params, se_jac, cov, chi2, refit, ORDER2_PARAMS,
                        compliance_ratio=compliance_ratio)  # fmt: skip


def _actuator_band_errors(
    spec: _ActuatorSpectrum, theta: np.ndarray, sigma: np.ndarray
) -> dict[str, float]:
    """The model-form standard errors of gain, bandwidth and delay from the consistency
    of the fit over disjoint sub-bands (:func:`band_consistency_stderr`), refit per band
    from ``theta``; ``sigma`` the fitted bins' H1 standard errors."""
    fk, Hk = spec.f_hz[spec.keep], spec.H[spec.keep]

    def refit(bins: slice) -> np.ndarray:
        x = _fit_actuator_frf(theta, fk[bins], Hk[bins], sigma[bins]).x
        return np.array([math.exp(x[0]), math.exp(x[1]), x[2]])

    sd = band_consistency_stderr(refit, fk.size)
    return {"gain": float(sd[0]), "bandwidth_hz": float(sd[1]), "delay_s": float(sd[2])}


@dataclass(frozen=True)
class ActuatorPathFit:
    """The actuator path fitted in both servo orders and one chosen, before the chosen
    order's bootstrap (:func:`fit_actuator_path`): ``replicates``, the bootstrap's
    resampled FRFs, each refitted by ``refit`` (picklable: a worker can run it) before
    :func:`finish_actuator_path` makes the :class:`ActuatorPathID`."""

    spec: _ActuatorSpectrum
    config: IdentifyConfig
    orders: tuple[_ServoResult, _ServoResult]
    selection: Mapping[str, Any]
    initial: Mapping[str, float]
    lowpass: tuple[tuple[float, int] | None, tuple[float, int] | None]
    series_compliance_ratio: float
    label: str
    replicates: tuple[Replicate, ...]

    @property
    def chosen(self) -> _ServoResult:
        """The chosen servo order's fit."""
        return next(o for o in self.orders if o.name == self.selection["chosen"])

    @property
    def refit(self) -> Callable[[Replicate], np.ndarray]:
        """A bootstrap replicate's refit in the chosen order: its parameters."""
        return self.chosen.refit


def fit_actuator_path(
    cmd_m: np.ndarray,
    actuator_disp_m: np.ndarray,
    fs_hz: float,
    *,
    floor_disp_m: np.ndarray | None = None,
    series_compliance_ratio: float = 0.0,
    cmd_lowpass: tuple[float, int] | None = None,
    disp_lowpass: tuple[float, int] | None = None,
    config: IdentifyConfig | None = None,
    label: str = "actuator",
) -> ActuatorPathFit:
    """The actuator path's fits in both servo orders and the choice, with the chosen
    order's bootstrap replicates, not yet refitted (:class:`ActuatorPathFit`).

    Parameters
    ----------
    cmd_m, actuator_disp_m
        The command and the piston displacement, ``(N,)``, finite, uniform at ``fs_hz``.
    floor_disp_m
        The control floor's relative displacement on the same samples (anti-alias
        compensated), needed for the series compliance; ``None``: none.
    series_compliance_ratio
        ``k_h / (k_h + k_oil)`` of the order-2 model (``1 -`` the locked brace over
        ``k_h``; 0: a rigid oil column).
    cmd_lowpass, disp_lowpass
        ``(lowpass_hz, order)`` of the analog Butterworth each recorded signal went
        through (``None``: none, or already compensated); their ratio is divided out
        of the measured FRF.
    config
        ``actuator_segment_s``, ``actuator_band_hz``, ``coherence_min``,
        ``n_bootstrap``, ``seed``.

    """
    cfg = config or IdentifyConfig()
    floor = floor_disp_m if series_compliance_ratio > 0 else None
    lowpass = (cmd_lowpass, disp_lowpass)
    spec = _actuator_spectrum(cmd_m, actuator_disp_m, floor, fs_hz, lowpass, cfg, label)
    order1, (g0, fa0, tau0) = _order1_fit(spec)
    fit1 = order1.servo_fit({})
    order2 = _order2_fit(spec, fit1.actuator, series_compliance_ratio)
    selection = choose_model(fit1, order2.servo_fit({}), "the servo of order 1 (a first-order lag)")
    initial = {"gain": g0, "bandwidth_hz": fa0, "delay_s": tau0}
    # the chosen order's bootstrap alone (the choice needs the fits, not their errors)
    return ActuatorPathFit(spec, cfg, (order1, order2), selection, initial, lowpass,
                           series_compliance_ratio, label,
                           _bootstrap_replicates(spec, cfg))  # fmt: skip


def identify_actuator_path(
    cmd_m: np.ndarray,
    actuator_disp_m: np.ndarray,
    fs_hz: float,
    *,
    map_items: MapItems = map_in_order,
    **fit_args: Any,
) -> ActuatorPathID:
    """Fit the actuator path in both servo orders and choose one (module docstring):
    :func:`fit_actuator_path` (``fit_args``: its keywords), the chosen order's bootstrap
    refits through ``map_items`` (default: here, in order), :func:`finish_actuator_path`.
    Returns the chosen order's actuator with its stated errors, both orders' fits and
    the choice (``fit["servo_order_selection"]``)."""
    fitted = fit_actuator_path(cmd_m, actuator_disp_m, fs_hz, **fit_args)
    return finish_actuator_path(fitted, map_items(fitted.refit, fitted.replicates))


def finish_actuator_path(fitted: ActuatorPathFit, refits: Sequence[np.ndarray]) -> ActuatorPathID:
    """The :class:`ActuatorPathID` of ``fitted`` from its replicates' ``refits`` (in
    the replicates' order): the chosen order's bootstrap errors, its stated errors, the
    model's FRF and residual spectrum, the fit's record."""
    spec, cfg, selection, label = fitted.spec, fitted.config, fitted.selection, fitted.label
    (cmd_lowpass, disp_lowpass), compliance = fitted.lowpass, fitted.series_compliance_ratio
    f, H, coh, keep = spec.f_hz, spec.H, spec.coherence, spec.keep
    fk = f[keep]
    se_band = fitted.orders[0].se_band
    fit2 = fitted.orders[1].servo_fit({})
    chosen = _bootstrapped(fitted.chosen, _bootstrap_stderr(refits, fitted.chosen.names))
    order2 = chosen.name == fit2.name
    act = chosen.actuator
    model = (
        actuator_dynamics(act).frequency_response(f, spec.Hc)
        if order2
        else actuator_frf(f, act.gain, act.bandwidth_hz, act.delay_s)
    )
    frf = FrequencyResponse(
        label="actuator command to piston displacement",
        f_hz=f.copy(),
        measured=H[:, None],
        input_name="actuator_cmd",
        output_names=("actuator_disp",),
        model=model[:, None],
        coherence=coh.copy(),
    )
    Hk = H[keep]
    residual = (model[keep] - Hk) / h1_sigma(Hk, coh[keep], spec.n_avg)
    residuals = residual_spectrum(fk, residual[:, None], np.ones((fk.size, 1), bool),
                                  (float(fk[0]), float(fk[-1])), ["actuator_disp"])  # fmt: skip
    log.info("identified actuator (%s): servo order %d, gain %.4f, bandwidth %.2f Hz, delay "
             "%.2f ms", label, act.servo_order, act.gain, act.bandwidth_hz,
             1e3 * act.delay_s)  # fmt: skip
    se_boot = chosen.stderr_bootstrap
    return ActuatorPathID(
        actuator=act,
        frf=frf,
        stderr_jacobian=chosen.stderr_jacobian,
        stderr_bootstrap=se_boot,
        stderr_statistical=chosen.stderr_statistical,
        initial=dict(fitted.initial),
        fit={
            "method": "weighted complex least squares on the H1 FRF (scipy least_squares, lm;"
            " order 2: trf, bounded)",
            "band_hz": [float(fk[0]), float(fk[-1])],
            "n_bins_used": int(keep.sum()),
            "df_hz": float(spec.welch.df_hz),
            "n_segments": spec.welch.n_segments,
            "reduced_chi2": chosen.chi2,
            "birge_ratio": chosen.birge,
            "stderr_statistical": "bootstrap over Welch segments" if se_boot else "Jacobian",
            "stderr_band_consistency": se_band,
            "stderr": "statistical x birge_ratio; order 1: at least stderr_band_consistency "
            f"(the order-1 fit over {BAND_CONSISTENCY_BANDS} sub-bands)",
            "cmd_lowpass": list(cmd_lowpass) if cmd_lowpass else None,
            "disp_lowpass": list(disp_lowpass) if disp_lowpass else None,
            "n_bootstrap": int(cfg.n_bootstrap) if se_boot else 0,
            "servo_order_selection": dict(selection),
            "order_2": {
                **{k: getattr(fit2.actuator, k) for k in ORDER2_PARAMS},
                "series_compliance_ratio": compliance,
                "reduced_chi2": fit2.chi2,
            },
        },
        covariance=chosen.covariance,
        residual_spectrum=residuals,
    )


#: The actuator parameters of the covariance, in order (:class:`ActuatorModel` fields).
#: The order-1 fit's parameters, in the order of :func:`_order1_params`.
ORDER1_PARAMS = ("gain", "bandwidth_hz", "delay_s")


def _order1_params(theta: np.ndarray) -> np.ndarray:
    """Gain, bandwidth (Hz) and delay (s) of the order-1 fit's ``theta = (log gain,
    log bandwidth_hz, delay_s)``."""
    return np.array([math.exp(theta[0]), math.exp(theta[1]), theta[2]])


def _actuator_covariance(
    params: Callable[[np.ndarray], np.ndarray],
    theta: np.ndarray,
    cov_theta: np.ndarray,
    chi2: float,
    stated: ActuatorModel,
    names: tuple[str, ...],
) -> ParameterCovariance:
    """The fit's actuator parameters ``names`` (``params(theta)``) with their covariance
    by the delta method from ``theta``'s, scaled to the stated errors of ``stated``
    (:func:`~pipeline.identify.spectra.stated_covariance`)."""
    cov = delta_method_covariance(params, theta, cov_theta)
    sd = np.array([float(getattr(stated, f"{k}_stderr") or np.nan) for k in names])
    return ParameterCovariance(
        names=tuple(f"actuator.{k}" for k in names),
        values=params(theta),
        covariance=stated_covariance(cov, chi2, sd),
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
    series_compliance_ratio: float = 0.0,
    config: IdentifyConfig | None = None,
    label: str = "actuator",
) -> ActuatorID:
    """Identify the actuator path and, given the force and floor displacement, k_h.

    ``actuator_disp_for_force_m`` is the piston displacement on the same footing as
    ``force_N`` and ``floor_disp_m`` (e.g. anti-alias compensated); default
    ``actuator_disp_m``. See :func:`identify_actuator_path` (``floor_disp_m`` and
    ``series_compliance_ratio`` go to it) and :func:`identify_tendon_stiffness`.
    """
    path = identify_actuator_path(
        cmd_m,
        actuator_disp_m,
        fs_hz,
        floor_disp_m=floor_disp_m,
        series_compliance_ratio=series_compliance_ratio,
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
