r"""The analog velocity chain the controller reads through, identified from the day's data.

Each floor with a displacement transducer and an analog velocity channel gives the
chain's frequency response, displacement relative to the base to analog velocity
(:func:`chain_spectra`), from the run's kinematics: the transducers' difference as
reconstruction compensated it and the velocity channel as recorded, the analog filter
left on each divided out (:func:`as_reconstructed`), as the ratio of their H1 responses
to the run's excitation (the actuator command in an actuator run, the base acceleration
in an identification run; the reference's own filter cancels), so that neither
channel's noise biases it (an H1 from the noisy displacement would be biased low where
the displacement is small: measured 6-14 % at 30 Hz on the committed day).
The model (:func:`fit_velocity_chain`) is
:math:`g\,s\,B_n(s/\omega_{lp})/(1 + s/\omega_d)`, :class:`~pipeline.physics.simulate.
VelocityChain`'s response times a gain ``g`` (1 where the channel's sensitivity is
right: reported, never absorbed), fitted by weighted complex least squares over the
coherent bins of every run and floor pooled (the floors share one chain: the controller
reads every floor's channel through it), for ``n`` = 1..4; the order is chosen by
:func:`~pipeline.identify.model_choice.choose_model` (the lowest order that suffices,
else the lower BIC, one order against the next), the stated errors are the delete-group
jackknife's over the Welch segments (:data:`JACKKNIFE_GROUPS`), at least the Jacobian's
times the Birge ratio.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize as so

from pipeline.config import IdentifyConfig
from pipeline.data import (
    FrequencyResponse,
    Kinematics,
    ProcessingStep,
    Trial,
    VelocityChainEstimate,
    find_step,
)
from pipeline.identify.actuator import channel_lowpass, lowpass_response
from pipeline.identify.model_choice import bic, choose_model
from pipeline.identify.spectra import (
    WelchFRF,
    delta_method_covariance,
    h1_sigma,
    jacobian_stderr,
    longest_true_run,
    stated_and_statistical,
    stated_covariance,
    welch_frf,
)
from pipeline.physics.simulate import VelocityChain
from pipeline.reconstruct.signals import anti_alias_correction
from pipeline.response import response_samples

log = logging.getLogger(__name__)

__all__ = [
    "CHAIN_ORDERS",
    "JACKKNIFE_GROUPS",
    "ChainFit",
    "ChainSpectrum",
    "chain_phase_stderr_deg",
    "chain_spectra",
    "fit_velocity_chain",
    "identified_chain",
    "identify_velocity_chain",
]

#: The low-pass orders fitted.
CHAIN_ORDERS = (1, 2, 3, 4)
#: The delete-group jackknife's groups: each run's segments split into this many
#: contiguous blocks, group ``g`` deleting block ``g`` of every run.
JACKKNIFE_GROUPS = 10
#: The reference the chain's responses are taken against, by run kind.
REFERENCE_CHANNEL = {"actuator_identification": "actuator_cmd", "identification": "base_acc"}
#: Bounds of the fitted ``(log gain, log lowpass_hz, log differentiator_hz)``.
BOUNDS = (np.log([0.05, 1.0, 1.0]), np.log([20.0, 1e4, 1e5]))


@dataclass(frozen=True)
class ChainSpectrum:
    """One run's spectra for the chain: the Welch estimate of the reference to the
    columns ``[floor{i} displacement relative to the base, floor{i}_vel, ...]``
    (``floors`` in order), the analog filters left on them ``aa`` (same columns, at
    ``welch.f_hz``: :func:`as_reconstructed`)."""

    stem: str
    floors: tuple[int, ...]
    welch: WelchFRF
    aa: np.ndarray

    def responses(
        self, segments: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(H, coherence, rel_sigma)`` ``(n_f, n_floors)``: the chain's measured
        response per floor (displacement to velocity, filters divided out), the lower of
        the two channels' coherences with the reference and the ratio's relative H1
        standard error (from ``segments``; all: None)."""
        Hr, coh = self.welch.estimate(segments)
        Hr = Hr / self.aa
        d, v = Hr[:, 0::2], Hr[:, 1::2]
        n_avg = self.welch.n_effective
        rel = np.hypot(
            h1_sigma(np.ones_like(d), coh[:, 0::2], n_avg),
            h1_sigma(np.ones_like(v), coh[:, 1::2], n_avg),
        )
        return v / d, np.minimum(coh[:, 0::2], coh[:, 1::2]), rel

    def floor_only(self, floor: int) -> ChainSpectrum:
        """These spectra of ``floor`` alone (one of :attr:`floors`)."""
        c = self.floors.index(floor)
        cols = [2 * c, 2 * c + 1]
        w = dataclasses.replace(self.welch, Sxy_seg=self.welch.Sxy_seg[:, :, cols],
                                Syy_seg=self.welch.Syy_seg[:, :, cols])  # fmt: skip
        return ChainSpectrum(self.stem, (floor,), w, self.aa[:, cols])


def as_reconstructed(kin: Kinematics, trial: Trial, name: str, f_hz: np.ndarray) -> np.ndarray:
    """The analog filter left on DAQ channel ``name`` as ``kin`` holds it, at ``f_hz``:
    its anti-alias Butterworth times the reconstruction's correction where its
    ``anti_alias_compensation`` step compensated the channel
    (:func:`~pipeline.reconstruct.signals.anti_alias_correction`: 1 up to its pass
    fraction of the corner), else the Butterworth alone (1 without metadata)."""
    lowpass = channel_lowpass(trial, name)
    h = lowpass_response(f_hz, lowpass)
    found = find_step(kin.steps, "anti_alias_compensation")
    step = found.params if found is not None else {}
    done = step.get("channels", {}) if step.get("enabled") else {}
    if lowpass is None or name not in done:
        return h
    c = done[name]
    return h * anti_alias_correction(
        f_hz,
        float(c["lowpass_hz"]),
        int(c["lowpass_order"]),
        float(step["pass_fraction"]),
        float(step["stop_fraction"]),
    )


def chain_spectra(trial: Trial, kin: Kinematics, cfg: IdentifyConfig) -> ChainSpectrum | None:
    """The run's :class:`ChainSpectrum` from its kinematics (the displacement
    transducers' difference, compensated, and the analog velocity channels as recorded)
    over its response (``t >= 0``; the longest stretch where every signal is finite), or
    None without the reference, the analog velocities or a floor with a displacement
    transducer. The difference is taken to carry the floor transducer's filter
    (``base_disp``'s is the same on a rig whose transducers are alike)."""
    name = REFERENCE_CHANNEL.get(trial.meta.kind, "")
    ref = kin.base_acc_m_s2 if name == "base_acc" else trial.daq.get(name)
    disp = kin.displacement_estimates_m.get("difference")
    vel = kin.velocity_estimates_m_s.get("analog")
    skip = set(kin.floors_without_displacement)
    floors = tuple(i for i in range(1, kin.n_stories + 1) if i not in skip)
    if ref is None or disp is None or vel is None or not floors:
        return None
    cols = np.column_stack(
        [np.asarray(a[:, i - 1], np.float64) for i in floors for a in (disp, vel)]
    )
    ref = np.asarray(ref, np.float64)
    ok = response_samples(kin.t_s) & np.isfinite(ref) & np.all(np.isfinite(cols), axis=1)
    sl = longest_true_run(ok)
    if sl.stop - sl.start < 64:
        return None
    fs = float(1.0 / np.median(np.diff(kin.t_s)))
    welch = welch_frf(
        [ref[sl]],
        [cols[sl]],
        fs,
        segment_s=cfg.actuator_segment_s,
        overlap=cfg.welch_overlap,
        band_hz=(cfg.actuator_band_hz[0], min(cfg.actuator_band_hz[1], 0.45 * fs)),
    )
    names = [f"floor{i}_{q}" for i in floors for q in ("disp", "vel")]
    aa = np.column_stack([as_reconstructed(kin, trial, nm, welch.f_hz) for nm in names])
    return ChainSpectrum(stem=trial.stem, floors=floors, welch=welch, aa=aa)


@dataclass(frozen=True)
class ChainFit:
    """One low-pass order's fit: ``theta = (log gain, log lowpass_hz, log
    differentiator_hz)``, its Jacobian covariance, reduced and total chi-square
    (:class:`~pipeline.identify.model_choice.FitCriteria`, ``name`` ``order_<n>``)."""

    order: int
    theta: np.ndarray
    cov_theta: np.ndarray
    chi2: float
    chi2_total: float
    n_params: int
    n_residuals: int

    @property
    def name(self) -> str:
        return f"order_{self.order}"

    @property
    def bic(self) -> float:
        """:func:`pipeline.identify.model_choice.bic` of the fit."""
        return bic(self.chi2_total, self.n_params, self.n_residuals)


def _residual(
    theta: np.ndarray, order: int, f: np.ndarray, H: np.ndarray, s: np.ndarray
) -> np.ndarray:
    th = np.clip(theta, *BOUNDS)
    chain = VelocityChain(math.exp(th[1]), order, math.exp(th[2]))
    r = (math.exp(th[0]) * chain.frequency_response(f) - H) / s
    return np.concatenate([r.real, r.imag])


def _fit_order(
    order: int, f: np.ndarray, H: np.ndarray, s: np.ndarray, starts: Sequence[np.ndarray]
) -> ChainFit:
    """The best of the Levenberg-Marquardt fits of low-pass ``order`` from ``starts``."""
    best: so.OptimizeResult | None = None
    for theta0 in starts:
        res = so.least_squares(
            _residual, np.clip(theta0, *BOUNDS), args=(order, f, H, s), method="lm"
        )
        if best is None or res.cost < best.cost:
            best = res
    assert best is not None
    best.x = np.clip(best.x, *BOUNDS)
    cov, _se, chi2 = jacobian_stderr(best)
    return ChainFit(order, best.x, cov, chi2, float(2.0 * best.cost), 3, int(best.fun.size))


def _starts(f: np.ndarray) -> list[np.ndarray]:
    """Where the fits start: the low-pass at 1 and 3 times the band's top, the
    differentiator's corner at twice the low-pass's, gain 1."""
    top = float(f.max())
    return [np.log([1.0, m * top, 2.0 * m * top]) for m in (1.0, 3.0)]


def _pooled(
    specs: Sequence[ChainSpectrum],
    coherence_min: float,
    segments: Sequence[np.ndarray | None] | None = None,
    keep: Sequence[np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    """The kept bins of every run and floor, concatenated: ``(f, H, sigma, keep)``
    (``keep`` per run, ``(n_f, n_floors)``; given, reused, e.g. by the jackknife)."""
    fs, Hs, ss, keeps = [], [], [], []
    for j, sp in enumerate(specs):
        segs = None if segments is None else segments[j]
        H, coh, rel = sp.responses(segs)
        k = coh >= coherence_min if keep is None else keep[j]
        sigma = np.abs(H) * rel
        for c in range(H.shape[1]):
            fs.append(sp.welch.f_hz[k[:, c]])
            Hs.append(H[k[:, c], c])
            ss.append(sigma[k[:, c], c])
        keeps.append(k)
    return np.concatenate(fs), np.concatenate(Hs), np.concatenate(ss), keeps


def _params(theta: np.ndarray) -> np.ndarray:
    """``(lowpass_hz, differentiator_hz, gain)`` of ``theta``."""
    return np.exp(theta[[1, 2, 0]])


def _jackknife(
    specs: Sequence[ChainSpectrum], coherence_min: float, keep: Sequence[np.ndarray], fit: ChainFit
) -> np.ndarray | None:
    """The delete-group jackknife's standard errors of ``(lowpass_hz, differentiator_hz,
    gain)``: each run's Welch segments split into up to :data:`JACKKNIFE_GROUPS`
    contiguous blocks, group ``g`` deleting block ``g`` of every run, refitted from
    ``fit`` on the same bins ``keep``; None with fewer than 2 groups (one segment a run)."""
    n_groups = min(JACKKNIFE_GROUPS, max(sp.welch.n_segments for sp in specs))
    if n_groups < 2:
        return None
    blocks = [np.array_split(np.arange(sp.welch.n_segments), n_groups) for sp in specs]
    reps = []
    for g in range(n_groups):
        segs = [
            np.setdiff1d(np.arange(sp.welch.n_segments), b[g])
            for sp, b in zip(specs, blocks, strict=True)
        ]
        f, H, s, _ = _pooled(specs, coherence_min, segs, keep)
        reps.append(_params(_fit_order(fit.order, f, H, s, [fit.theta]).theta))
    return np.sqrt((n_groups - 1) * np.var(np.array(reps), axis=0))


def _per_floor(
    specs: Sequence[ChainSpectrum], coherence_min: float, fit: ChainFit
) -> dict[str, dict[str, float]]:
    """The chosen order fitted to each floor's bins alone, from the pooled ``fit``:
    ``(lowpass_hz, differentiator_hz, gain)`` with their Jacobian errors times the
    Birge ratio, and the reduced chi-square, by floor (whether the floors share one
    chain); a floor with fewer than 8 coherent bins is left out."""
    out: dict[str, dict[str, float]] = {}
    for floor in sorted({fl for sp in specs for fl in sp.floors}):
        one = [sp.floor_only(floor) for sp in specs if floor in sp.floors]
        f, H, s, _ = _pooled(one, coherence_min)
        if f.size < 8:
            continue
        ff = _fit_order(fit.order, f, H, s, [fit.theta])
        cov = delta_method_covariance(_params, ff.theta, ff.cov_theta) * max(1.0, ff.chi2) / ff.chi2
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
        names = ("lowpass_hz", "differentiator_hz", "gain")
        out[f"floor{floor}"] = {
            **{k: float(v) for k, v in zip(names, _params(ff.theta), strict=True)},
            **{f"{k}_stderr": float(v) for k, v in zip(names, se, strict=True)},
            "reduced_chi2": ff.chi2,
        }
    return out


def fit_velocity_chain(
    specs: Sequence[ChainSpectrum], cfg: IdentifyConfig
) -> tuple[VelocityChainEstimate, dict[str, object]]:
    """The chain fitted to the runs' spectra (module docstring): the estimate and the
    record of the fit (every order's criteria, the choice, the jackknife); raises
    without 8 coherent bins."""
    f, H, s, keep = _pooled(specs, cfg.coherence_min)
    if f.size < 8:
        raise ValueError(
            f"identify_velocity_chain: only {f.size} bins with coherence >= "
            f"{cfg.coherence_min} in {', '.join(sp.stem for sp in specs)}"
        )
    fits = {n: _fit_order(n, f, H, s, _starts(f)) for n in CHAIN_ORDERS}
    chosen, selections = fits[CHAIN_ORDERS[0]], []
    for n in CHAIN_ORDERS[1:]:
        sel = choose_model(chosen, fits[n], f"the low-pass of order {chosen.order}")
        selections.append(sel)
        chosen = fits[n] if sel["chosen"] == fits[n].name else chosen
    jack = _jackknife(specs, cfg.coherence_min, keep, chosen)
    names = ("lowpass_hz", "differentiator_hz", "gain")
    p = _params(chosen.theta)
    cov_jac = delta_method_covariance(_params, chosen.theta, chosen.cov_theta)
    se_jac = dict(zip(names, np.sqrt(np.maximum(np.diag(cov_jac), 0.0)), strict=True))
    jack_se = {} if jack is None else dict(zip(names, map(float, jack), strict=True))
    stated, _statistical, birge = stated_and_statistical(jack_se, se_jac, chosen.chi2)
    cov = stated_covariance(cov_jac, chosen.chi2, np.array([float(stated[k]) for k in names]))
    se = np.sqrt(np.diag(cov))
    floors = tuple(sorted({fl for sp in specs for fl in sp.floors}))
    est = VelocityChainEstimate(
        lowpass_hz=float(p[0]),
        lowpass_order=chosen.order,
        differentiator_hz=float(p[1]),
        gain=float(p[2]),
        lowpass_hz_stderr=float(se[0]),
        differentiator_hz_stderr=float(se[1]),
        gain_stderr=float(se[2]),
        covariance=cov,
        reduced_chi2=float(chosen.chi2),
        band_hz=(float(f.min()), float(f.max())),
        floors=floors,
        source_trials=tuple(sp.stem for sp in specs),
    )
    record: dict[str, object] = {
        "model": "gain s B_n(lowpass_hz) / (1 + s / (2 pi differentiator_hz)), displacement "
        "relative to the base to the velocity channel, filters divided out",
        "method": "weighted complex least squares on the ratio of the channels' H1 "
        "responses to the run's excitation, every run and floor pooled (scipy least_squares, lm)",
        "n_bins_used": int(f.size),
        "orders": {
            fit.name: {
                "lowpass_hz": float(math.exp(fit.theta[1])),
                "differentiator_hz": float(math.exp(fit.theta[2])),
                "gain": float(math.exp(fit.theta[0])),
                "reduced_chi2": fit.chi2,
                "bic": fit.bic,
            }
            for fit in fits.values()
        },
        "order_selection": selections,
        "per_floor": _per_floor(specs, cfg.coherence_min, chosen),
        "stderr": f"the delete-group jackknife's ({JACKKNIFE_GROUPS} groups of Welch "
        "segments) times the Birge ratio; the Jacobian's correlations",
        "stderr_jackknife": jack_se,
        "birge_ratio": birge,
    }
    return est, record


def identified_chain(est: VelocityChainEstimate) -> VelocityChain:
    """The identified chain as the simulations and margins run it (without its gain)."""
    return VelocityChain(est.lowpass_hz, est.lowpass_order, est.differentiator_hz)


def chain_phase_stderr_deg(est: VelocityChainEstimate, f_hz: float) -> float:
    """The standard error (deg) of the identified chain's phase at ``f_hz``, by the
    delta method from its covariance (the gain does not move the phase)."""

    def phase(lp: float, fd: float) -> float:
        return VelocityChain(lp, est.lowpass_order, fd).phase_deg(f_hz)

    p0 = phase(est.lowpass_hz, est.differentiator_hz)
    h_lp, h_fd = 1e-6 * est.lowpass_hz, 1e-6 * est.differentiator_hz
    grad = np.array(
        [
            (phase(est.lowpass_hz + h_lp, est.differentiator_hz) - p0) / h_lp,
            (phase(est.lowpass_hz, est.differentiator_hz + h_fd) - p0) / h_fd,
        ]
    )
    var = float(grad @ np.asarray(est.covariance)[:2, :2] @ grad)
    return math.sqrt(max(var, 0.0))


def _frf(sp: ChainSpectrum, est: VelocityChainEstimate) -> FrequencyResponse:
    """The run's measured chain response per floor with the identified one beside it."""
    H, coh, _rel = sp.responses()
    chain = identified_chain(est)
    model = est.gain * chain.frequency_response(sp.welch.f_hz)
    return FrequencyResponse(
        label="velocity chain: floor displacement to analog velocity",
        f_hz=sp.welch.f_hz.copy(),
        measured=H,
        input_name="floor_disp",
        output_names=tuple(f"floor{i}_vel" for i in sp.floors),
        model=np.repeat(model[:, None], len(sp.floors), axis=1),
        coherence=coh,
    )


def identify_velocity_chain(
    trials: Sequence[Trial], kinematics: Mapping[str, Kinematics], cfg: IdentifyConfig
) -> tuple[VelocityChainEstimate | None, ProcessingStep, Mapping[str, FrequencyResponse]]:
    """The chain from the runs ``trials`` (identification and actuator runs) and their
    ``kinematics`` by stem, the ``identify_velocity_chain`` record and each run's FRF by
    stem; ``None`` (the record says why) without the signals or coherent bins."""
    specs = [
        sp
        for t in trials
        if t.stem in kinematics and (sp := chain_spectra(t, kinematics[t.stem], cfg)) is not None
    ]
    if not specs:
        why = "no run with its reference, the analog velocities and a displacement transducer"
        return (
            None,
            ProcessingStep("identify_velocity_chain", {"status": "not_identified", "reason": why}),
            {},
        )
    try:
        est, record = fit_velocity_chain(specs, cfg)
    except ValueError as e:
        log.warning("%s", e)
        return (
            None,
            ProcessingStep(
                "identify_velocity_chain", {"status": "not_identified", "reason": str(e)}
            ),
            {},
        )
    log.info(
        "identified velocity chain: low-pass %.2f +- %.2f Hz order %d, differentiator %.1f +- "
        "%.1f Hz, gain %.4f",
        est.lowpass_hz,
        est.lowpass_hz_stderr,
        est.lowpass_order,
        est.differentiator_hz,
        est.differentiator_hz_stderr,
        est.gain,
    )
    step = ProcessingStep(
        "identify_velocity_chain",
        {
            "sources": list(est.source_trials),
            "floors": list(est.floors),
            "lowpass_hz": est.lowpass_hz,
            "lowpass_order": est.lowpass_order,
            "differentiator_hz": est.differentiator_hz,
            "gain": est.gain,
            "reduced_chi2": est.reduced_chi2,
            "band_hz": list(est.band_hz),
            **record,
        },
    )
    return est, step, {sp.stem: _frf(sp, est) for sp in specs}
