"""The structure fit's candidate models and the choice between them.

:func:`shear_candidate` (the shear building fitted by
:func:`~pipeline.identify.structure.identify_structure`) and :func:`general_candidate`
(the general model of :mod:`pipeline.identify.general_model`, started from the shear
fit) as :class:`CandidateFit`; :func:`model_selection` (:func:`choose_model`, the one
criterion, also the actuator's servo order's) keeps the shear building where it
suffices (its reduced chi-square within the fit-quality limit), else the one with the
lower Bayesian information criterion of the weighted complex FRF residual with its scale
estimated, ``BIC = N ln(chi2 / N) + p ln N`` (``N`` real residuals, ``p`` parameters;
the weights are the H1 standard errors). The scale is estimated because those errors
are themselves estimates: on clean shear-rig days the reduced chi-square is 1.1-1.3,
and with ``chi2 + p ln N`` (the scale taken as known) that 10-30 % understatement of the
noise alone made the general model win on a shear rig. :func:`equivalent_story_stiffness`
gives a general stiffness as the shear building with the same natural frequencies.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so
import scipy.stats as sst

from pipeline.data import ParameterCovariance
from pipeline.identify.general_model import GeneralStructureProblem, complex_modes
from pipeline.identify.quality import MAX_REDUCED_CHI2
from pipeline.identify.shear_model import StructureProblem, modal_params
from pipeline.identify.spectra import (
    WelchFRF,
    delta_method_covariance,
    delta_method_stderr,
    h1_sigma,
    jacobian_stderr,
    stated_covariance,
)
from pipeline.physics.structure import (
    StructuralModel,
    modal_damping_matrix,
    shear_stiffness_matrix,
)

log = logging.getLogger(__name__)

__all__ = [
    "JACKKNIFED",
    "CandidateFit",
    "FitCriteria",
    "GeneralReplicate",
    "MapItems",
    "ShearReplicate",
    "StartItems",
    "bic",
    "choose_model",
    "equivalent_story_stiffness",
    "fit_shear",
    "frame_stiffness",
    "general_candidate",
    "general_jackknife",
    "general_jacobian_errors",
    "general_replicate",
    "map_in_order",
    "model_selection",
    "parameter_covariance",
    "shear_candidate",
    "shear_replicate",
    "start_in_order",
    "started_map",
    "story_stiffness_read_off",
]


@dataclass(frozen=True)
class CandidateFit:
    """One candidate model's fit: its problem and parameters, the masses (the given
    ones, or for the general model with its fitted mass ratios), the structure as tested
    (``K`` with the added stiffness, ``C``), its modes, the story stiffnesses of the
    shear building (the equivalent one for the general model, added stiffness out), the
    Jacobian and bootstrap errors, the weighted chi-square, its number of parameters and
    residuals, the model's own ``fit`` entries, and the Jacobian covariance of
    ``theta`` (scaled by the reduced chi-square, :func:`jacobian_stderr`)."""

    name: str
    problem: StructureProblem
    theta: np.ndarray
    masses_kg: np.ndarray
    K: np.ndarray
    C: np.ndarray
    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    mode_shapes: np.ndarray
    story_stiffness_N_per_m: np.ndarray
    se_jac: dict[str, np.ndarray]
    se_boot: dict[str, np.ndarray]
    chi2: float
    chi2_total: float
    n_params: int
    n_residuals: int
    fit: Mapping[str, Any] = field(default_factory=dict)
    cov_theta: np.ndarray | None = None

    @property
    def bic(self) -> float:
        """Bayesian information criterion of the weighted complex residual, its scale
        estimated: ``N ln(chi2 / N) + p ln N`` (module docstring)."""
        return bic(self.chi2_total, self.n_params, self.n_residuals)


def shear_candidate(
    prob: StructureProblem,
    res: so.OptimizeResult,
    se_jac: dict[str, np.ndarray],
    se_boot: dict[str, np.ndarray],
    chi2: float,
    cov_theta: np.ndarray,
    control_floor: int,
) -> CandidateFit:
    """The shear-building fit as a candidate of the model choice: its matrices (classical
    damping), modal properties, errors, chi-square and ``theta``'s covariance (as
    :func:`jacobian_stderr` gave it to the errors)."""
    k, zeta = prob.params(res.x)
    K = shear_stiffness_matrix(k) + prob.added_K
    C = modal_damping_matrix(np.diag(prob.m), K, zeta)
    modal = StructuralModel(M=np.diag(prob.m), K=K, C=C, control_floor=control_floor).modal()
    return CandidateFit(
        name="shear",
        problem=prob,
        theta=res.x,
        masses_kg=np.asarray(prob.m, float),
        K=K,
        C=C,
        frequencies_hz=modal.frequencies_hz,
        damping_ratios=zeta,
        mode_shapes=modal.shapes,
        story_stiffness_N_per_m=k,
        se_jac=se_jac,
        se_boot=se_boot,
        chi2=chi2,
        chi2_total=float(2.0 * res.cost),
        n_params=int(res.x.size),
        n_residuals=int(res.fun.size),
        cov_theta=cov_theta,
    )


def equivalent_story_stiffness(
    masses_kg: np.ndarray, K: np.ndarray, start_N_per_m: np.ndarray
) -> np.ndarray:
    """The story stiffnesses of the shear building with ``masses_kg`` whose undamped
    natural frequencies are those of ``(K, diag(masses_kg))`` (the nearest to
    ``start_N_per_m``): what the general model's stiffness is as a shear building,
    comparable with the story stiffnesses of the shear model."""
    m = np.asarray(masses_kg, float)
    w2 = sla.eigh(np.asarray(K, float), np.diag(m), eigvals_only=True)
    target = np.sqrt(np.maximum(w2, 0.0))
    zero = np.zeros((m.size, m.size))

    def res(theta: np.ndarray) -> np.ndarray:
        # a trial step of the solver far off (a zero or overflowing frequency) is a
        # large residual, not a warning
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            r = np.log(modal_params(m, np.exp(theta), zero)[0] / target)
        return np.where(np.isfinite(r), r, 1e3)

    out = so.least_squares(res, np.log(start_N_per_m), method="lm", xtol=1e-14, ftol=1e-14)
    return np.exp(out.x)


def story_stiffness_read_off(K: np.ndarray) -> np.ndarray:
    """The story stiffnesses (N/m) read off a stiffness matrix as if it were a shear
    building's: ``k_1 = K_11 + K_12``, ``k_(i+1) = -K_(i,i+1)`` (exact for a shear
    building; for a frame the nearest shear building to start
    :func:`equivalent_story_stiffness` from)."""
    K = np.asarray(K, float)
    first = K[0, 0] + (K[0, 1] if K.shape[0] > 1 else 0.0)
    return np.append(first, -np.diag(K, 1))


def frame_stiffness(
    masses_kg: np.ndarray,
    locked_brace_N_per_m: float,
    control_floor: int,
    *,
    tested_K: np.ndarray | None = None,
    tested_story_N_per_m: np.ndarray | None = None,
) -> tuple[np.ndarray | None, np.ndarray]:
    """The frame alone from the structure as tested: ``(frame K, story stiffnesses)``
    (N/m). Given the general model's full stiffness ``tested_K``: it less the locked
    brace at the control floor, and the story stiffnesses of its equivalent shear
    building (:func:`equivalent_story_stiffness`, started from the frame K's own
    :func:`story_stiffness_read_off`, the branch nearest the K itself). Else the shear
    model's ``tested_story_N_per_m``, story 1 less the brace when the tendons act on
    floor 1 (elsewhere the fit holds the brace apart), and ``None`` for K. Nothing is
    checked (a caller that must refuse a non-positive frame does)."""
    c = int(control_floor) - 1
    if tested_K is not None:
        frame_K = np.array(tested_K, float)
        frame_K[c, c] -= locked_brace_N_per_m
        start = story_stiffness_read_off(frame_K)
        return frame_K, equivalent_story_stiffness(np.asarray(masses_kg, float), frame_K, start)
    if tested_story_N_per_m is None:
        raise ValueError("frame_stiffness: give tested_K or tested_story_N_per_m")
    story = np.array(tested_story_N_per_m, float)
    if c == 0:
        story[0] -= locked_brace_N_per_m
    return None, story


def general_candidate(
    shear_prob: StructureProblem,
    theta_shear: np.ndarray,
    H: np.ndarray,
    sigma: np.ndarray,
    kernel: tuple[np.ndarray, np.ndarray] | None,
    control_floor: int,
    jacobian_errors: bool = True,
) -> CandidateFit:
    """The general model (:mod:`pipeline.identify.general_model`) fitted from the shear
    fit's structure (no dashpot), with Jacobian standard errors (delta method,
    :func:`general_jacobian_errors`; with ``jacobian_errors=False`` left empty, for a
    fit whose errors may not be used)."""
    m, added_K = shear_prob.m, shear_prob.added_K
    k, zeta = shear_prob.params(theta_shear)
    K0 = shear_stiffness_matrix(k) + added_K
    c = control_floor - 1
    prob = GeneralStructureProblem(
        m,
        added_K,
        tuple("abs_acc" if a else "rel_disp" for a in shear_prob.is_acc),
        shear_prob.floors,
        shear_prob.f,
        shear_prob.mask,
        kernel,
        control_floor,
        k_scale=float(np.mean(np.diag(K0))),
        c_scale=float(2.0 * np.mean(zeta) * math.sqrt(K0[c, c] * m[c])),
    )
    theta0 = prob.theta_from(K0, zeta, 0.0)
    res = so.least_squares(prob.residual, theta0, args=(H, sigma), method="trf", x_scale=1.0)
    if not res.success:
        log.warning("identify_structure (general model): no convergence: %s", res.message)
    cov, _se, chi2 = jacobian_stderr(res)
    K, C, _zeta_modal, c_d = prob.matrices(res.x)
    masses = prob.masses(res.x)
    freqs, damping, shapes = complex_modes(np.diag(masses), K, C)

    story = _equivalent_story(prob, K)
    general = CandidateFit(
        name="general",
        problem=prob,
        theta=res.x,
        masses_kg=masses,
        K=K,
        C=C,
        frequencies_hz=freqs,
        damping_ratios=damping,
        mode_shapes=np.real(shapes),
        story_stiffness_N_per_m=story(res.x),
        se_jac={},
        se_boot={},
        chi2=chi2,
        chi2_total=float(2.0 * res.cost),
        n_params=int(res.x.size),
        n_residuals=int(res.fun.size),
        fit={
            "parameters": "Cholesky factor of K as tested (log diagonal), log modal damping "
            "ratio, dashpot at the control floor, log mass ratio of each other floor to the "
            "control floor (weighed ratios the start)",
            "mass_ratios_to_given": (masses / m).tolist(),
            "cost": float(res.cost),
            "reduced_chi2": chi2,
            "nfev": int(res.nfev),
            "success": bool(res.success),
            "dashpot_N_s_per_m": float(c_d),
            "stiffness_K_N_per_m": K.tolist(),
        },
        cov_theta=cov,
    )
    if not jacobian_errors:
        return general
    return dataclasses.replace(general, se_jac=general_jacobian_errors(general))


def _equivalent_story(
    prob: GeneralStructureProblem, K: np.ndarray
) -> Callable[[np.ndarray], np.ndarray]:
    """The equivalent shear building's story stiffnesses (N/m) of ``prob``'s parameters,
    its solve started from the story reading of ``K`` (as tested), the fit's."""
    # started from the stiffness's own story reading, not the shear fit's stiffnesses:
    # a general K has several shear buildings with its frequencies, and on the 5-story
    # frame rig the shear fit's (chi2_red 80) led to another (+190 % on story 1)
    k_start = story_stiffness_read_off(K - prob.added_K)

    def story(theta: np.ndarray) -> np.ndarray:
        return equivalent_story_stiffness(
            prob.masses(theta), prob.matrices(theta)[0] - prob.added_K, k_start
        )

    return story


def general_jacobian_errors(general: CandidateFit) -> dict[str, np.ndarray]:
    """The general candidate's Jacobian standard errors, by the delta method from its
    parameters' covariance: story stiffnesses (the equivalent shear building's), damping
    ratios, frequencies, the stiffness matrix's upper triangle, the dashpot, the masses."""
    prob, x, cov = general.problem, general.theta, general.cov_theta
    assert isinstance(prob, GeneralStructureProblem) and cov is not None
    iu = np.triu_indices(prob.m.size)
    return {
        "story_stiffness_N_per_m": delta_method_stderr(_equivalent_story(prob, general.K), x, cov),
        "damping_ratios": delta_method_stderr(prob.damping, x, cov),
        "frequencies_hz": delta_method_stderr(prob.frequencies, x, cov),
        "stiffness_K_N_per_m": delta_method_stderr(lambda t: prob.matrices(t)[0][iu], x, cov),
        "dashpot_N_s_per_m": delta_method_stderr(lambda t: prob.matrices(t)[3], x, cov),
        "masses_kg": delta_method_stderr(prob.masses, x, cov),
    }


def bic(chi2_total: float, n_params: int, n_residuals: int) -> float:
    """Bayesian information criterion of a weighted residual, its scale estimated:
    ``N ln(chi2 / N) + p ln N`` (module docstring)."""
    n = n_residuals
    return n * math.log(chi2_total / n) + n_params * math.log(n)


#: How independent refits run: ``map_items(fn, items)`` is ``[fn(x) for x in items]``,
#: in order, here (:func:`map_in_order`) or in worker processes (the day command's
#: executor; ``fn`` is then a top-level function and the items are pickled).
MapItems = Callable[[Callable[[Any], Any], Sequence[Any]], list[Any]]


def map_in_order(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    """``[fn(x) for x in items]``: the default :data:`MapItems`, in this process."""
    return [fn(x) for x in items]


#: How independent work starts while this process goes on: ``start_items(fn, items)``
#: begins ``[fn(x) for x in items]`` and returns a function that waits for that list,
#: in order: here, when waited for (:func:`start_in_order`), or in worker processes
#: (the day command's executor, :func:`pipeline.run.jobs.executor_start`; ``fn`` is then
#: a top-level function and the items are pickled).
StartItems = Callable[[Callable[[Any], Any], Sequence[Any]], Callable[[], list[Any]]]


def start_in_order(fn: Callable[[Any], Any], items: Sequence[Any]) -> Callable[[], list[Any]]:
    """The default :data:`StartItems`: ``[fn(x) for x in items]`` in this process, run
    when waited for."""
    return functools.partial(map_in_order, fn, list(items))


def started_map(start_items: StartItems) -> MapItems:
    """The :data:`MapItems` of ``start_items``: the items started, then waited for."""

    def map_items(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
        return start_items(fn, items)()

    return map_items


def fit_shear(
    problem: StructureProblem,
    theta0: np.ndarray,
    H: np.ndarray,
    sigma: np.ndarray,
    max_nfev: int | None = None,
) -> so.OptimizeResult:
    """The shear model's weighted least-squares fit to ``H`` (``sigma`` its errors)
    from ``theta0`` (log stiffnesses, log damping ratios)."""
    return so.least_squares(
        problem.residual, theta0, args=(H, sigma), method="trf", x_scale=1.0, max_nfev=max_nfev
    )


@dataclass(frozen=True)
class ShearReplicate:
    """One bootstrap replicate of the shear fit: its resampled FRF ``H`` and errors
    ``sigma``, refitted from ``theta``."""

    problem: StructureProblem
    theta: np.ndarray
    H: np.ndarray
    sigma: np.ndarray


def shear_replicate(job: ShearReplicate) -> np.ndarray:
    """A bootstrap replicate's refit (at most 50 evaluations): its story stiffnesses
    (N/m), damping ratios and frequencies (Hz), end to end."""
    rb = fit_shear(job.problem, job.theta, job.H, job.sigma, max_nfev=50)
    kb, zb = job.problem.params(rb.x)
    return np.concatenate([kb, zb, job.problem.frequencies(rb.x)])


@dataclass(frozen=True)
class GeneralReplicate:
    """One jackknife replicate of the general fit: the FRF ``H`` and errors ``sigma``
    without a block of segments, refitted from ``theta`` (at most ``max_nfev``
    evaluations); ``k0`` the story stiffnesses the equivalent ones start from (N/m)."""

    problem: GeneralStructureProblem
    theta: np.ndarray
    H: np.ndarray
    sigma: np.ndarray
    max_nfev: int
    k0: np.ndarray


def general_replicate(job: GeneralReplicate) -> np.ndarray:
    """A jackknife replicate's refit: its equivalent story stiffnesses (N/m), damping
    ratios, frequencies (Hz) and masses (kg): the parameters of :data:`JACKKNIFED`,
    end to end."""
    prob = job.problem
    rb = so.least_squares(prob.residual, job.theta, args=(job.H, job.sigma), method="trf",
                          x_scale=1.0, max_nfev=job.max_nfev)  # fmt: skip
    Kb = prob.matrices(rb.x)[0] - prob.added_K
    return np.concatenate([equivalent_story_stiffness(prob.masses(rb.x), Kb, job.k0),
                           prob.damping(rb.x), prob.frequencies(rb.x),
                           prob.masses(rb.x)])  # fmt: skip


#: The general model's errors :func:`general_jackknife` resamples, in its replicates'
#: order. The masses (the ratios to the control floor) are among them: with the
#: Jacobian's alone, on the frame days the upper floors' masses were 0.2-0.5 % off
#: against stated errors of 0.12-0.18 % (z down to -2.8).
JACKKNIFED = ("story_stiffness_N_per_m", "damping_ratios", "frequencies_hz", "masses_kg")


def general_jackknife(
    general: CandidateFit,
    welch: WelchFRF,
    n_avg: float,
    block: int,
    max_nfev: int = 10,
    map_items: MapItems = map_in_order,
) -> dict[str, np.ndarray]:
    """The general model's statistical errors by a delete-one-block jackknife over the
    Welch segments: the segments, run by run, in contiguous blocks of ``block`` (the
    overlap's reach), each block left out in turn and the model refitted from its
    solution (at most ``max_nfev`` evaluations); ``sqrt((g - 1) / g sum (x_i - mean)^2)``
    over the ``g`` replicates times ``t_0.975(g - 1) / z_0.975`` (the replicates' few
    degrees of freedom: a 2-sigma interval is Student's 95 % one), floored by the
    Jacobian's (taken back to the data's scatter), for the parameters of
    :data:`JACKKNIFED`; the other errors (the stiffness matrix, the dashpot) are the
    Jacobian's. Empty with fewer than 3 blocks.

    The Jacobian treats the H1 bins as independent; the window and the leakage kernel
    correlate neighbouring bins, and on the shear fit, where both are computed, the
    bootstrap over segments is 1.0-3.1 times the Jacobian. A replicate's refit is as
    dear as the fit (a bootstrap's 20 of them would double a day's identification), so
    the general model resamples by blocks. The refits run through ``map_items``
    (:data:`MapItems`)."""
    prob = general.problem
    assert isinstance(prob, GeneralStructureProblem)
    groups = [
        idx[i : i + block]
        for run in np.unique(welch.run_of_segment)
        for idx in [np.flatnonzero(welch.run_of_segment == run)]
        for i in range(0, idx.size, block)
    ]
    if len(groups) < 3:
        return {}
    k0 = general.story_stiffness_N_per_m
    jobs = []
    for left_out in groups:
        keep = np.setdiff1d(np.arange(welch.n_segments), left_out)
        Hb, cohb = welch.estimate(keep)
        sb = h1_sigma(Hb, cohb, n_avg * keep.size / welch.n_segments)
        jobs.append(GeneralReplicate(prob, general.theta, Hb, sb, max_nfev, k0))
    D = np.array(map_items(general_replicate, jobs))
    g = D.shape[0]
    # a standard deviation from g replicates is itself uncertain (g - 1 degrees of
    # freedom): stated so that +-1.96 of it is Student's 95 % interval (2.2x for g = 3)
    small_sample = float(sst.t.ppf(0.975, g - 1) / sst.norm.ppf(0.975))
    jack = small_sample * np.sqrt((g - 1) / g * np.sum((D - D.mean(axis=0)) ** 2, axis=0))
    n = prob.m.size
    unscale = 1.0 / math.sqrt(general.chi2) if general.chi2 > 0 else math.nan
    # the rest (the stiffness matrix, the dashpot) keep the Jacobian's
    out = {key: np.asarray(v, float) * unscale for key, v in general.se_jac.items()}
    for j, key in enumerate(JACKKNIFED):
        out[key] = np.maximum(jack[j * n : (j + 1) * n], out[key])
    return out


class FitCriteria(Protocol):
    """What the model choice reads of a candidate fit: its ``name``, reduced
    chi-square ``chi2``, weighted ``chi2_total``, ``n_params``, ``n_residuals`` and
    ``bic``."""

    @property
    def name(self) -> str: ...
    @property
    def chi2(self) -> float: ...
    @property
    def chi2_total(self) -> float: ...
    @property
    def n_params(self) -> int: ...
    @property
    def n_residuals(self) -> int: ...
    @property
    def bic(self) -> float: ...


def choose_model(simpler: FitCriteria, richer: FitCriteria, simpler_text: str) -> dict[str, Any]:
    """The documented choice between two fits of the same residuals: ``simpler`` where
    it suffices (its reduced chi-square within the fit-quality limit
    :data:`~pipeline.identify.quality.MAX_REDUCED_CHI2` that judges every fit), else the
    one with the lower BIC (:func:`bic`). ``simpler_text`` names the simpler model in the
    recorded criterion. Used by the structure (:func:`model_selection`) and the
    actuator's servo order (:mod:`pipeline.identify.actuator`)."""
    suffices = simpler.chi2 <= MAX_REDUCED_CHI2

    def entry(c: FitCriteria) -> dict[str, Any]:
        return {
            "bic": c.bic,
            "chi2": c.chi2_total,
            "reduced_chi2": c.chi2,
            "n_params": c.n_params,
        }

    return {
        "criterion": f"{simpler_text} where its reduced chi-square is at most "
        f"{MAX_REDUCED_CHI2:g} (the fit-quality limit), else the lower BIC = N ln(chi2 / N) "
        "+ p ln N of the weighted complex FRF residual (sigma: the H1 standard errors, "
        "their scale estimated)",
        "n_residuals": simpler.n_residuals,
        simpler.name: entry(simpler),
        richer.name: entry(richer),
        f"{simpler.name}_suffices": suffices,
        "chosen": richer.name if not suffices and richer.bic < simpler.bic else simpler.name,
    }


def model_selection(shear: CandidateFit, general: CandidateFit) -> dict[str, Any]:
    """Both candidates' criteria and the one chosen (:func:`choose_model`): the shear
    building where it suffices, else the one with the lower BIC. Measured: on shear-rig
    days the shear fit's reduced chi-square is 1.1-1.6 and a general model's extra
    freedom absorbs the residual of the DAQ's own dynamics (at 200 Hz it won on BIC and
    moved the stiffnesses by 2 %); on frame days it is 40 or more."""
    return choose_model(shear, general, "the shear building")


def parameter_covariance(
    chosen: CandidateFit, stated: Mapping[str, np.ndarray]
) -> ParameterCovariance | None:
    """The chosen fit's parameters of the structure as tested and their covariance as
    stated (:func:`~pipeline.identify.spectra.stated_covariance`, by the delta method
    from ``theta``'s): the shear model's story stiffnesses and modal damping ratios,
    the general model's stiffness (upper triangle), the ratios of its classical damping
    and its dashpot (names as :class:`~pipeline.data.ParameterCovariance` says).
    ``stated``: the fit's stated standard errors (their scale where given)."""
    if chosen.cov_theta is None:
        return None
    prob = chosen.problem
    n = prob.n
    if isinstance(prob, GeneralStructureProblem):
        gp = prob
        iu = np.triu_indices(n)

        def g(theta: np.ndarray) -> np.ndarray:
            K, _C, zeta, c_d = gp.matrices(theta)
            return np.concatenate([K[iu], zeta, [c_d]])

        names = (
            *(f"tested_stiffness_K_N_per_m[{i},{j}]" for i, j in zip(*iu, strict=True)),
            *(f"damping_ratios[{r}]" for r in range(n)),
            "dashpot_N_s_per_m",
        )
        sd = np.concatenate(
            [
                np.asarray(stated.get("stiffness_K_N_per_m", np.full(iu[0].size, np.nan))),
                np.full(n + 1, np.nan),
            ]
        )
    else:

        def g(theta: np.ndarray) -> np.ndarray:
            return np.concatenate(prob.params(theta))

        names = (
            *(f"tested_story_stiffness_N_per_m[{i}]" for i in range(n)),
            *(f"damping_ratios[{r}]" for r in range(n)),
        )
        sd = np.concatenate(
            [np.asarray(stated["story_stiffness_N_per_m"]), np.asarray(stated["damping_ratios"])]
        )
    cov_p = delta_method_covariance(g, chosen.theta, chosen.cov_theta)
    cov = stated_covariance(cov_p, chosen.chi2, np.asarray(sd, float))
    return ParameterCovariance(names=names, values=g(chosen.theta), covariance=cov)
