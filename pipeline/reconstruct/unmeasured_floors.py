"""Floors without a displacement transducer: displacement and velocity estimated by a
Kalman filter through the day's identified model.

Reconstruction estimates every floor that has a displacement transducer on its own
(:mod:`pipeline.reconstruct.velocity`); a floor with an accelerometer but no
transducer has no such correction, and double integration alone drifts. Once the
day's model is identified, the equation of motion ties that floor's displacement to
the measured accelerations and to the other floors' displacements::

    M x'' + C x' + K x = d u - M 1 a_g,       a_abs = x'' + 1 a_g

with ``u`` the measured control force (the load cells, so ``K`` is the frame's) and
``a_g`` the measured base acceleration. :func:`estimate_unmeasured_floors` runs a
steady-state Kalman filter and Rauch-Tung-Striebel smoother on it: state
``[x, x']``, inputs ``[a_g, u]`` discretised with a first-order hold
(:mod:`pipeline.physics.discretise`), measurements every floor's absolute acceleration
and the measured floors' displacements, process noise a white acceleration on every
floor whose intensity maximises the likelihood of the trial's own innovations
(:func:`_tune_process_noise`). A missing measurement is a prediction only, a missing
input is interpolated. Only the unmeasured floors take this estimate; every floor's is
kept as ``model_kalman_smoothed``. docs/sensor-layouts.md ("Estimate through the
model") has the details.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize
from numba import njit

from pipeline.config import ReconstructConfig
from pipeline.data import FlagKind, IdentifiedModel, Kinematics, ProcessingStep, QualityFlag, Trial
from pipeline.physics.discretise import discretise, van_loan
from pipeline.physics.models import frame_model
from pipeline.reconstruct.channels import quantisation_step, quiet_mask, quiet_variance
from pipeline.reconstruct.signals import fill_nan
from pipeline.reconstruct.trial import as_sample_dtype

__all__ = ["MODEL_VELOCITY_METHOD", "estimate_unmeasured_floors"]

#: The velocity-estimate key of the model-based smoothed estimate (every floor).
MODEL_VELOCITY_METHOD = "model_kalman_smoothed"
#: Search range of ``log10 q`` (q in m^2/s^3) for the maximum-likelihood process noise.
LOG10_Q_RANGE = (-10.0, 2.0)
#: At most this many samples (from the start of the record) enter the likelihood.
TUNE_MAX_SAMPLES = 200_000


@dataclass(frozen=True)
class _FrameFilterModel:
    """``z_{k+1} = Phi z_k + G0 w_k + G1 w_{k+1} + noise``, ``y_k = H z_k + D w_k``."""

    Phi: np.ndarray
    G0: np.ndarray
    G1: np.ndarray
    Qunit: np.ndarray  # process-noise covariance for q = 1
    H: np.ndarray
    D: np.ndarray
    R: np.ndarray  # (m,) measurement variances


def _steady_gain(dm: _FrameFilterModel, q: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady-state prior covariance ``P``, gain ``K`` and innovation covariance ``S``."""
    Q = q * dm.Qunit + 1e-30 * np.eye(dm.Phi.shape[0])
    P = scipy.linalg.solve_discrete_are(dm.Phi.T, dm.H.T, Q, np.diag(dm.R))
    P = 0.5 * (P + P.T)
    S = dm.H @ P @ dm.H.T + np.diag(dm.R)
    K = np.linalg.solve(S, dm.H @ P).T
    return P, K, S


@njit(cache=True)
def _filter_kernel(Phi, G0, G1, K, H, D, y, w, xf, innov):  # pragma: no cover - compiled
    """Steady-state filter from rest: ``xf[k]`` the posterior, ``innov[k]`` the
    innovation when ``innov`` has rows (NaN rows of ``y``: prediction only)."""
    N, n = xf.shape
    m = H.shape[0]
    keep = innov.shape[0] > 0
    x = np.zeros(n)
    xn = np.zeros(n)
    e = np.zeros(m)
    for k in range(N):
        ok = True
        for j in range(m):
            if not np.isfinite(y[k, j]):
                ok = False
        if ok:
            for j in range(m):
                acc = y[k, j]
                for i in range(n):
                    acc -= H[j, i] * x[i]
                for i in range(w.shape[1]):
                    acc -= D[j, i] * w[k, i]
                e[j] = acc
            for i in range(n):
                acc = x[i]
                for j in range(m):
                    acc += K[i, j] * e[j]
                x[i] = acc
        if keep:
            for j in range(m):
                innov[k, j] = e[j] if ok else np.nan
        for i in range(n):
            xf[k, i] = x[i]
        if k + 1 < N:
            for i in range(n):
                acc = 0.0
                for r in range(n):
                    acc += Phi[i, r] * x[r]
                for r in range(w.shape[1]):
                    acc += G0[i, r] * w[k, r] + G1[i, r] * w[k + 1, r]
                xn[i] = acc
            for i in range(n):
                x[i] = xn[i]


@njit(cache=True)
def _smoother_kernel(Phi, G0, G1, Cs, w, x):  # pragma: no cover - compiled
    """Steady-state RTS in place: ``x`` holds the filtered states and becomes the
    smoothed ones, ``xs[k] = xf[k] + Cs (xs[k+1] - xp[k+1])`` with the prior
    ``xp[k+1] = Phi xf[k] + G0 w[k] + G1 w[k+1]`` recomputed (not stored)."""
    N, n = x.shape
    d = np.empty(n)
    for k in range(N - 2, -1, -1):
        for i in range(n):
            acc = 0.0
            for r in range(n):
                acc += Phi[i, r] * x[k, r]
            for r in range(w.shape[1]):
                acc += G0[i, r] * w[k, r] + G1[i, r] * w[k + 1, r]
            d[i] = x[k + 1, i] - acc
        for i in range(n):
            acc = x[k, i]
            for r in range(n):
                acc += Cs[i, r] * d[r]
            x[k, i] = acc


def _run_filter(
    dm: _FrameFilterModel, K: np.ndarray, y: np.ndarray, w: np.ndarray, innovations: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Filtered states ``(N, 2n)`` and (``innovations``) the innovations, else an
    empty ``(0, m)`` array."""
    N, n, m = y.shape[0], dm.Phi.shape[0], dm.H.shape[0]
    xf = np.empty((N, n))
    innov = np.empty((N if innovations else 0, m))
    _filter_kernel(dm.Phi, dm.G0, dm.G1, K, dm.H, dm.D, y, w, xf, innov)
    return xf, innov


def _neg_log_likelihood(dm: _FrameFilterModel, q: float, y: np.ndarray, w: np.ndarray) -> float:
    """Mean negative log-likelihood (per valid sample, constant dropped) of the
    steady-state filter's innovations with process-noise intensity ``q``."""
    try:
        _, K, S = _steady_gain(dm, q)
    except (np.linalg.LinAlgError, ValueError):
        return math.inf
    _, e = _run_filter(dm, K, y, w, innovations=True)
    e = e[np.all(np.isfinite(e), axis=1)]
    if e.shape[0] == 0:
        return math.inf
    sign, logdet = np.linalg.slogdet(S)
    if sign <= 0:
        return math.inf
    Sinv = np.linalg.inv(S)
    return float(logdet + np.mean(np.einsum("ki,ij,kj->k", e, Sinv, e)))


def _tune_process_noise(dm: _FrameFilterModel, y: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """The maximum-likelihood ``q`` over :data:`LOG10_Q_RANGE`, and its cost."""
    ys, ws = y[:TUNE_MAX_SAMPLES], w[:TUNE_MAX_SAMPLES]
    res = scipy.optimize.minimize_scalar(
        lambda lq: _neg_log_likelihood(dm, 10.0**lq, ys, ws),
        bounds=LOG10_Q_RANGE,
        method="bounded",
        options={"xatol": 0.02},
    )
    return float(10.0**res.x), float(res.fun)


def _measurement_variances(
    trial: Trial, kin: Kinematics, measured: list[int], quiet: np.ndarray, config: ReconstructConfig
) -> np.ndarray:
    """Quiet-window variances of the measurements, the ADC quantisation as a floor."""
    base_d = quantisation_step(trial, "base_disp", config.adc_bits)
    diff = kin.displacement_estimates_m["difference"]
    out = []
    for i in measured:
        lsb = quantisation_step(trial, f"floor{i + 1}_disp", config.adc_bits)
        out.append(max(quiet_variance(diff[:, i], quiet), (lsb**2 + base_d**2) / 12.0))
    for i in range(kin.n_stories):
        lsb = quantisation_step(trial, f"floor{i + 1}_acc", config.adc_bits)
        out.append(max(quiet_variance(kin.abs_acc_m_s2[:, i], quiet), lsb**2 / 12.0))
    R = np.asarray(out, float)
    if not np.all(R > 0):
        raise ValueError(
            f"trial {trial.stem!r}: a measurement for the model-based estimate has zero "
            "quiet variance and no quantisation metadata (range_v, sensitivity)"
        )
    return R


def _frame_filter_model(
    trial: Trial, kin: Kinematics, model: IdentifiedModel, measured: list[int], fs: float,
    config: ReconstructConfig,
) -> _FrameFilterModel:  # fmt: skip
    """The identified frame, discretised, with the trial's measurement map."""
    frame = frame_model(model)
    ss = frame.state_space()
    n = frame.n
    Bw = np.column_stack([ss.E, ss.B])  # inputs [a_g, u]
    G = np.vstack([np.zeros((n, n)), np.eye(n)])  # white acceleration on every floor
    T = 1.0 / fs
    held = discretise(ss.A, T, foh=Bw)
    _, Qunit = van_loan(ss.A, G @ G.T, T)
    Phi, G0, G1 = held.transition, held.foh_gain_start, held.foh_gain_end
    Cacc, Dacc, _ = frame.output_map("abs_acc")
    Hd = np.hstack([np.eye(n), np.zeros((n, n))])[measured]
    H = np.vstack([Hd, Cacc])
    D = np.zeros((H.shape[0], 2))
    D[len(measured) :, 1] = Dacc
    quiet = quiet_mask(np.asarray(kin.t_s, float), config)
    R = _measurement_variances(trial, kin, measured, quiet, config)
    return _FrameFilterModel(Phi, G0, G1, Qunit, H, D, R)


def _inputs(kin: Kinematics) -> tuple[np.ndarray, int]:
    ag, bad_a = fill_nan(np.asarray(kin.base_acc_m_s2, float))
    u, bad_u = fill_nan(np.asarray(kin.control_force_N, float))
    return np.column_stack([ag, u]), int(bad_a.sum() + bad_u.sum())


def estimate_unmeasured_floors(
    trial: Trial,
    kin: Kinematics,
    model: IdentifiedModel,
    config: ReconstructConfig = ReconstructConfig(),
) -> Kinematics:
    """The trial's kinematics with the floors that have no displacement transducer
    estimated through the identified model (module docstring); ``kin`` itself when
    every floor has one or they are estimated already.

    Raises
    ------
    ValueError
        The model's number of stories differs from the trial's, or a measurement has
        no noise level.
    """
    if not kin.needs_model_estimate:
        return kin
    n = kin.n_stories
    if model.masses_kg.size != n:
        raise ValueError(
            f"trial {trial.stem!r}: {n} stories, the identified model {model.masses_kg.size}"
        )
    missing = [f - 1 for f in kin.floors_without_displacement]
    measured = [i for i in range(n) if i not in missing]
    t = np.asarray(kin.t_s, float)
    fs = float(1.0 / np.median(np.diff(t)))
    dm = _frame_filter_model(trial, kin, model, measured, fs, config)
    diff = kin.displacement_estimates_m["difference"]
    y = np.column_stack([diff[:, measured], kin.abs_acc_m_s2]) if measured else kin.abs_acc_m_s2
    y = np.ascontiguousarray(y, float)
    w, n_filled = _inputs(kin)
    q, cost = _tune_process_noise(dm, y, w)
    P, K, S = _steady_gain(dm, q)
    x, _ = _run_filter(dm, K, y, w)
    v_filtered = x[:, [n + i for i in missing]].copy()
    Pf = P - K @ S @ K.T
    Cs = np.linalg.solve(P, dm.Phi @ Pf).T  # Pf Phi^T P^-1 (P symmetric)
    _smoother_kernel(dm.Phi, dm.G0, dm.G1, np.ascontiguousarray(Cs), w, x)  # x: smoothed
    step = _step(kin, measured, missing, dm, q, cost, P, Pf, n_filled, y)
    return _with_estimate(kin, missing, v_filtered, x, step)


def _with_estimate(
    kin: Kinematics,
    missing: list[int],
    v_filtered: np.ndarray,
    xs: np.ndarray,
    step: ProcessingStep,
) -> Kinematics:
    """``kin`` with the missing floors taken from the smoothed states ``xs`` (and the
    filtered velocities ``v_filtered``, one column per missing floor)."""
    n = kin.n_stories
    rel_disp = np.array(kin.rel_disp_m)  # copies, in the dtype the samples are held in
    rel_vel = np.array(kin.rel_vel_m_s)

    def copied(estimates: Mapping[str, np.ndarray], primary: np.ndarray, new: np.ndarray
               ) -> dict[str, np.ndarray]:  # fmt: skip
        """Each estimate copied in its own dtype; the one that is ``primary`` (the
        smoothed estimate, one array in :func:`~pipeline.reconstruct.reconstruct`)
        is ``new``, the updated primary."""
        return {k: new if v is primary else np.array(v) for k, v in estimates.items()}

    vel = copied(kin.velocity_estimates_m_s, kin.rel_vel_m_s, rel_vel)
    disp = copied(kin.displacement_estimates_m, kin.rel_disp_m, rel_disp)
    for j, i in enumerate(missing):
        rel_disp[:, i] = xs[:, i]
        rel_vel[:, i] = xs[:, n + i]
        if "kalman_smoothed" in vel:  # (rel_vel itself, as reconstructed: the same values)
            vel["kalman_smoothed"][:, i] = xs[:, n + i]
        if "kalman_filtered" in vel:
            vel["kalman_filtered"][:, i] = v_filtered[:, j]
        if "kalman_smoothed" in disp:
            disp["kalman_smoothed"][:, i] = xs[:, i]
    vel[MODEL_VELOCITY_METHOD] = as_sample_dtype(xs[:, n:])
    return dataclasses.replace(
        kin,
        rel_disp_m=rel_disp,
        rel_vel_m_s=rel_vel,
        velocity_estimates_m_s=vel,
        displacement_estimates_m=disp,
        steps=(*kin.steps, step),
        flags=(*kin.flags, *_estimate_flags(step)),
        model_estimated_floors=tuple(i + 1 for i in missing),
    )


def _estimate_flags(step: ProcessingStep) -> tuple[QualityFlag, ...]:
    """A ``model_estimate`` flag on each estimated floor's (absent) displacement
    topic: the report says, on the trial page and in Table 1, that the floor's values
    are the model-based estimate."""
    p = step.params
    out = []
    for j, floor in enumerate(p["floors"]):
        d_std, v_std = p["steady_state_disp_std_m"][j], p["steady_state_vel_std_m_s"][j]
        out.append(
            QualityFlag(
                FlagKind.MODEL_ESTIMATE,
                f"/daq/floor{floor}_disp",
                detail=f"floor{floor} has no displacement transducer: its displacement and "
                "velocity are estimated by the Kalman filter through the identified model "
                f"(filter standard deviation {d_std * 1e6:.3g} um, {v_std * 1e3:.3g} mm/s)",
                values=(
                    ("q_m2_s3", float(p["q_m2_s3"])),
                    ("disp_std_m", float(d_std)),
                    ("vel_std_m_s", float(v_std)),
                ),
            )
        )
    return tuple(out)


def _step(
    kin: Kinematics, measured: list[int], missing: list[int], dm: _FrameFilterModel, q: float,
    cost: float, P: np.ndarray, Pf: np.ndarray, n_filled: int, y: np.ndarray,
) -> ProcessingStep:  # fmt: skip
    n = kin.n_stories
    return ProcessingStep(
        "model_based_estimate",
        {
            "floors": [i + 1 for i in missing],
            "model": "identified frame (K, C, M), inputs base acceleration and the "
            "measured control force, first-order hold",
            "state": "[x_1..x_n (m), x'_1..x'_n (m/s)] relative",
            "measurements": [f"floor{i + 1}_rel_disp" for i in measured]
            + [f"floor{i + 1}_abs_acc" for i in range(n)],
            "measurement_var": [float(r) for r in dm.R],
            "process_noise": "white acceleration on every floor, intensity q (m^2/s^3), "
            "maximum likelihood",
            "q_m2_s3": q,
            "neg_log_likelihood_per_sample": cost,
            "filter": "steady-state Kalman filter + RTS smoother",
            "steady_state_disp_std_m": [float(math.sqrt(max(Pf[i, i], 0.0))) for i in missing],
            "steady_state_vel_std_m_s": [
                float(math.sqrt(max(Pf[n + i, n + i], 0.0))) for i in missing
            ],
            "prior_vel_std_m_s": [float(math.sqrt(max(P[n + i, n + i], 0.0))) for i in missing],
            "n_missing_measurements": int(np.sum(~np.all(np.isfinite(y), axis=1))),
            "n_inputs_interpolated": n_filled,
        },
    )
