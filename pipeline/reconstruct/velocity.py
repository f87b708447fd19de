"""The relative-velocity estimates of a trial, one phase per method.

- :func:`chain_estimates`: the lab's analog chain done digitally, causal (on the
  uncompensated displacement) and zero-phase (on the compensated one);
- :func:`kalman_estimates`: the Kalman filter and RTS smoother per floor, noise
  covariances from the quiet data with the ADC quantisation as a floor;
- :func:`analog_estimate`: the lab's analog velocity channels as recorded.

Each returns its estimates and its :class:`~pipeline.data.ProcessingStep`.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from pipeline.config import ReconstructConfig
from pipeline.data import SAMPLE_DTYPE, ProcessingStep, Trial
from pipeline.formats.raw import DAQ_PREFIX
from pipeline.ingest.timebase import measured_on_grid
from pipeline.reconstruct.channels import (
    MotionSensors,
    TrialChannels,
    quantisation_step,
    quiet_variance,
)
from pipeline.reconstruct.checks import (
    CHECK_END_GUARD_S,
    INNOVATION_MAX_NIS,
    INNOVATION_WINDOW_S,
)
from pipeline.reconstruct.kalman import (
    KalmanResult,
    innovation_stats,
    kalman_model,
    kalman_velocity,
)
from pipeline.reconstruct.signals import chain_velocity
from pipeline.response import response_samples

#: The stage's logger (its records keep the name they had as one module).
log = logging.getLogger("pipeline.reconstruct")


def chain_estimates(
    rel_disp_raw: np.ndarray, rel_disp: np.ndarray, fs: float, config: ReconstructConfig
) -> tuple[np.ndarray, np.ndarray, ProcessingStep]:
    """Causal and zero-phase chain velocities ``(n, n_stories)``, held in
    :data:`~pipeline.data.SAMPLE_DTYPE`, and their step."""
    n_st = rel_disp.shape[1]
    chain_kw: dict[str, float] = {
        "lowpass_hz": config.chain_lowpass_hz,
        "lowpass_order": config.chain_lowpass_order,
        "diff_corner_hz": config.chain_diff_corner_hz,
    }
    chain_args = (config.chain_lowpass_hz, config.chain_lowpass_order, config.chain_diff_corner_hz)

    def chain(x: np.ndarray, zero_phase: bool) -> np.ndarray:
        if not np.isfinite(x).any():  # a floor without a displacement transducer
            return np.full(x.shape, np.nan)
        return chain_velocity(x, fs, *chain_args, zero_phase=zero_phase)

    # computed a floor at a time in float64, held as the kinematics hold their estimates
    v_causal = np.empty(rel_disp.shape, dtype=SAMPLE_DTYPE)
    v_zero = np.empty(rel_disp.shape, dtype=SAMPLE_DTYPE)
    for i in range(n_st):
        v_causal[:, i] = chain(rel_disp_raw[:, i], False)
        v_zero[:, i] = chain(rel_disp[:, i], True)
    step = ProcessingStep(
        "velocity_chain",
        {
            **chain_kw,
            "causal_input": "uncompensated relative displacement",
            "causal": "Butterworth sosfilt + bilinear s/(1+s/wd)",
            "zero_phase": "Butterworth sosfiltfilt + central difference",
        },
    )
    return v_causal, v_zero, step


def _measured_instants(trial: Trial, floor: int) -> np.ndarray | None:
    """The grid instants holding own samples of ``floor<floor>_disp`` and ``base_disp``
    where either is recorded slower than the DAQ grid on every k-th of its instants
    (ingest's ``polyphase`` interpolation; :func:`pipeline.ingest.timebase.measured_on_grid`);
    ``None`` when both are at the grid's rate (every instant is measured)."""
    fs = trial.daq_rate_hz
    mask: np.ndarray | None = None
    for name in (f"floor{floor}_disp", "base_disp"):
        ch = trial.channels.get(DAQ_PREFIX + name)
        if ch is None or not ch.info.sample_rate_hz < fs * (1.0 - 1e-6):
            continue
        m = measured_on_grid(ch, trial.t_s)
        if m.any():  # instants coincide (else it was interpolated linearly: use them all)
            mask = m if mask is None else mask & m
    return mask


def _kalman_floor(
    trial: Trial,
    floor: int,
    rel_disp: np.ndarray,
    rel_acc: np.ndarray,
    base_lsb: tuple[float, float],
    quiet: np.ndarray,
    fs: float,
    config: ReconstructConfig,
    filtered_velocity_out: np.ndarray | None = None,
) -> tuple[KalmanResult, dict[str, Any]]:
    """Kalman filter and smoother of floor ``floor`` (1-based) and its recorded
    parameters; ``base_lsb`` is the quantisation step of ``base_disp`` and
    ``base_acc``; ``filtered_velocity_out`` receives the filtered velocity
    (:func:`~pipeline.reconstruct.kalman.kalman_velocity`)."""
    lsb_base_d, lsb_base_a = base_lsb
    measured = _measured_instants(trial, floor)
    if measured is not None:  # a displacement channel slower than the grid: its own samples
        rel_disp = np.where(measured, rel_disp, np.nan)
    lsb_d = quantisation_step(trial, f"floor{floor}_disp", config.adc_bits)
    lsb_a = quantisation_step(trial, f"floor{floor}_acc", config.adc_bits)
    floor_r = (lsb_d**2 + lsb_base_d**2) / 12.0
    floor_q = (lsb_a**2 + lsb_base_a**2) / 12.0
    meas_var = max(quiet_variance(rel_disp, quiet), floor_r)
    acc_var = max(quiet_variance(rel_acc, quiet), floor_q)
    if not meas_var > 0:
        raise ValueError(
            f"trial {trial.stem!r}: floor{floor} relative displacement has zero quiet "
            "variance and no quantisation metadata (range_v, sensitivity)"
        )
    model = kalman_model(
        fs, meas_var, acc_var, config.kalman_bias_rw_m2_s5, config.kalman_input_hold
    )
    res = kalman_velocity(
        rel_disp,
        rel_acc,
        model,
        config.kalman_vel_initial_std_m_s,
        config.kalman_bias_initial_std_m_s2,
        filtered_velocity_out=filtered_velocity_out,
    )
    t = np.asarray(trial.t_s, dtype=float)
    innovation = innovation_stats(
        rel_disp,
        res,
        meas_var,
        t,
        response_samples(t) & (t <= t[-1] - CHECK_END_GUARD_S),
        INNOVATION_WINDOW_S,
        INNOVATION_MAX_NIS,
    )
    instants = (
        "every grid instant"
        if measured is None
        else f"the displacement channels' own samples ({int(measured.sum())} instants)"
    )
    params = {
        "meas_var_m2": meas_var,
        "acc_var_m2_s4": acc_var,
        "quantisation_floor_meas_var_m2": floor_r,
        "quantisation_floor_acc_var_m2_s4": floor_q,
        "final_bias_m_s2": float(res.x_smoothed[-1, 2]),
        "n_missing_measurements": int(np.sum(~np.isfinite(rel_disp))),
        "n_missing_inputs": int(np.sum(~np.isfinite(rel_acc))),
        "measurement_instants": instants,
        "innovation": innovation.as_params(),
    }
    return res, params


def kalman_estimates(
    trial: Trial,
    sensors: MotionSensors,
    rel_disp: np.ndarray,
    quiet: np.ndarray,
    fs: float,
    config: ReconstructConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, ProcessingStep]:
    """Filtered and smoothed Kalman velocities, the smoothed displacement (each ``(n,
    n_stories)``) and their step.

    Input per floor: floor minus base acceleration (compensated); measurement: the
    relative displacement ``rel_disp`` (compensated, drift handled). The smoothed
    displacement is NaN where the measurement is (a gap is not filled in).
    """
    N, n_st = rel_disp.shape
    # computed in float64 a floor at a time, held as the kinematics hold their samples
    v_kf, v_ks, d_ks = (np.empty((N, n_st), SAMPLE_DTYPE) for _ in range(3))
    kalman_params: list[dict[str, Any]] = []
    base_lsb = (
        quantisation_step(trial, "base_disp", config.adc_bits),
        quantisation_step(trial, "base_acc", config.adc_bits),
    )
    for i in range(n_st):
        if sensors.floor_disp[i] is None:  # estimated later, through the identified model
            v_kf[:, i] = v_ks[:, i] = d_ks[:, i] = np.nan
            kalman_params.append({"floor": i + 1, "skipped": "no displacement transducer"})
            continue
        rel_acc = sensors.floor_acc[i].x - sensors.base_acc.x
        # the filtered velocity straight into its column; the smoother then in place
        res, params = _kalman_floor(
            trial, i + 1, rel_disp[:, i], rel_acc, base_lsb, quiet, fs, config, v_kf[:, i]
        )
        v_ks[:, i] = res.x_smoothed[:, 1]
        d_ks[:, i] = np.where(np.isfinite(rel_disp[:, i]), res.x_smoothed[:, 0], np.nan)
        kalman_params.append(params)
        del res, rel_acc  # not held through the next floor's filter (long runs)
    step = ProcessingStep(
        "velocity_kalman",
        {
            "state": "[rel_disp_m, rel_vel_m_s, acc_bias_m_s2]",
            "input": "floor acc - base acc (compensated)",
            "measurement": "relative displacement (compensated)",
            "hold": config.kalman_input_hold,
            "bias_rw_m2_s5": config.kalman_bias_rw_m2_s5,
            "smoother": "RTS with input term",
            "displacement": "smoothed state d (NaN where the measurement is missing)",
            "floors": kalman_params,
        },
    )
    return v_kf, v_ks, d_ks, step


def analog_estimate(
    channels: TrialChannels, n_stories: int
) -> tuple[np.ndarray | None, ProcessingStep]:
    """The ``floor<i>_vel`` channels (quiet median removed only) and their step;
    ``None`` unless every floor has one."""
    analog_names = [f"floor{i}_vel" for i in range(1, n_stories + 1)]
    if all(channels.has(nm) for nm in analog_names):
        n = channels.trial.t_s.size  # held as the kinematics hold their estimates
        analog = np.empty((n, n_stories), dtype=SAMPLE_DTYPE)
        for i, nm in enumerate(analog_names):
            analog[:, i] = channels.get(nm, "analog velocity", compensate=False).x
        return analog, ProcessingStep(
            "velocity_analog",
            {"channels": analog_names, "processing": "quiet median removed only"},
        )
    missing = [nm for nm in analog_names if not channels.has(nm)]
    log.info("trial %s: no analog velocity estimate, missing %s", channels.trial.stem, missing)
    return None, ProcessingStep("velocity_analog", {"skipped": True, "missing": missing})
