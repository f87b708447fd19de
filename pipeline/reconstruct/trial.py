"""``reconstruct(trial, config)``: one trial's DAQ channels to :class:`~pipeline.data.Kinematics`.

A short sequence of named phases, each returning its result and its
:class:`~pipeline.data.ProcessingStep` (the order of the steps is the order of the
list in :mod:`pipeline.reconstruct`): time base and quiet window, motion sensors
(offsets, anti-alias compensation), relative displacement and drift, the velocity
estimates (:mod:`.velocity`), the acceleration checks (:mod:`.checks`), the control
force and actuator displacement (:mod:`.forces`).

Memory (:mod:`pipeline.memory`, docs/long-runs.md) is :func:`reconstruct`'s business:
it orders the phases so that the acceleration checks run before the Kalman passes and
drops the transducers' samples, the double-precision accelerations and relative
displacement as soon as the phases that read them are done; the relative displacement
is made column-major so that each floor's filters read their column without a copy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.config import ReconstructConfig
from pipeline.data import SAMPLE_DTYPE, Kinematics, ProcessingStep, Trial
from pipeline.reconstruct.channels import (
    MotionSensors,
    TrialChannels,
    motion_sensors,
    quiet_mask,
    raw_relative_displacement,
)
from pipeline.reconstruct.checks import acceleration_checks, innovation_flags, load_cell_checks
from pipeline.reconstruct.forces import actuator_displacement, control_force
from pipeline.reconstruct.signal_checks import signal_checks
from pipeline.reconstruct.signals import remove_linear_drift
from pipeline.reconstruct.velocity import analog_estimate, chain_estimates, kalman_estimates


def _time_base(trial: Trial) -> tuple[np.ndarray, float]:
    """The trial's DAQ time base and rate, checked to be uniform."""
    t = np.asarray(trial.t_s, dtype=float)
    if t.ndim != 1 or t.size < 4:
        raise ValueError(f"trial {trial.stem!r}: time base must be 1-D with >= 4 samples")
    dt = np.diff(t)
    fs = trial.daq_rate_hz
    if np.max(np.abs(dt * fs - 1.0)) > 1e-3:
        raise ValueError(
            f"trial {trial.stem!r}: DAQ time base is not uniform "
            f"(steps {dt.min():.6g}-{dt.max():.6g} s)"
        )
    return t, fs


def _quiet_window(
    trial: Trial, t: np.ndarray, config: ReconstructConfig
) -> tuple[np.ndarray, ProcessingStep]:
    """The quiet samples before the start event (enough of them) and their step."""
    quiet = quiet_mask(t, config)
    n_quiet = int(quiet.sum())
    if n_quiet < config.min_quiet_samples:
        raise ValueError(
            f"trial {trial.stem!r}: {n_quiet} quiet samples before the start event, need "
            f">= {config.min_quiet_samples} (ReconstructConfig.min_quiet_samples) for offsets "
            "and noise"
        )
    return quiet, ProcessingStep(
        "quiet_window",
        {
            "t_start_s": float(t[quiet][0]),
            "t_end_s": float(t[quiet][-1]),
            "n_samples": n_quiet,
            "guard_s": config.quiet_guard_s,
        },
    )


def _relative_displacement(
    sensors: MotionSensors, quiet: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``floor<i>_disp - base_disp`` (compensated) with its quiet median removed, and
    that median per floor (NaN for a floor without a displacement transducer)."""
    base = sensors.base_disp.x
    # column-major (each floor's column contiguous); NaN on a floor without a transducer
    rel_disp = np.full((base.size, len(sensors.floor_disp)), np.nan, order="F")
    for i, d in enumerate(sensors.floor_disp):
        if d is not None:
            np.subtract(d.x, base, out=rel_disp[:, i])
    rel_off = np.full(rel_disp.shape[1], np.nan)
    measured = [i for i, d in enumerate(sensors.floor_disp) if d is not None]
    if measured:
        rel_off[measured] = np.nanmedian(rel_disp[quiet][:, measured], axis=0)
    rel_disp -= rel_off
    return rel_disp, rel_off


def _offsets_step(sensors: MotionSensors, rel_off: np.ndarray) -> ProcessingStep:
    return ProcessingStep(
        "offsets",
        {
            "method": "quiet-data median",
            "offsets_si": {c.name: float(c.offset) for c in sensors.in_read_order()},
            "relative_displacement_offsets_m": [
                float(v) if np.isfinite(v) else None for v in rel_off
            ],
        },
    )


def _anti_alias_step(sensors: MotionSensors, config: ReconstructConfig) -> ProcessingStep:
    read = sensors.in_read_order()
    return ProcessingStep(
        "anti_alias_compensation",
        {
            "enabled": config.compensate_anti_alias,
            "method": "divide by analog Butterworth H(jw), log-magnitude/phase taper",
            "pass_fraction": config.aa_pass_fraction,
            "stop_fraction": config.aa_stop_fraction,
            "pad_s": config.aa_pad_s,
            "channels": {c.name: dict(c.compensation) for c in read if c.compensation is not None},
            "no_metadata": [c.name for c in read if c.no_metadata],
        },
    )


def _remove_drift(
    trial: Trial, rel_disp: np.ndarray, t: np.ndarray, quiet: np.ndarray, config: ReconstructConfig
) -> tuple[np.ndarray, ProcessingStep]:
    """Relative displacement with a linear drift removed per floor where
    ``drift="auto"`` finds a final quiet segment (after the last ``stop`` event), and
    the ``relative_displacement`` step."""
    n_st = rel_disp.shape[1]
    drift_info: list[dict[str, Any]] = []
    if config.drift == "auto":
        rel_disp = rel_disp.copy(order="K")  # (column-major, as made)
        stops = [e.t_s for e in trial.events if e.event == "stop"]
        tail = t >= t[-1] - config.drift_tail_s
        if stops:
            tail &= t > max(stops)
        for i in range(n_st):
            if not np.isfinite(rel_disp[:, i]).any():  # no displacement transducer
                drift_info.append({"skipped": "no displacement transducer"})
                continue
            rel_disp[:, i], info = remove_linear_drift(
                rel_disp[:, i],
                t,
                quiet,
                tail,
                config.drift_quiet_factor,
                config.min_quiet_samples,
            )
            drift_info.append(info)
    return rel_disp, ProcessingStep(
        "relative_displacement",
        {
            "method": "floor<i>_disp - base_disp",
            "drift": config.drift,
            "drift_per_floor": drift_info,
            "n_nan": [int(np.sum(~np.isfinite(rel_disp[:, i]))) for i in range(n_st)],
        },
    )


def as_sample_dtype(a: np.ndarray) -> np.ndarray:
    """``a`` as the kinematics hold their samples (:data:`~pipeline.data.SAMPLE_DTYPE`):
    every estimate is computed in float64 and held in single precision, a relative
    rounding of 6e-8, five orders of magnitude below the estimates' errors against the
    truth and 2^-8 of a 16-bit ADC step (docs/long-runs.md)."""
    return np.asarray(a, dtype=SAMPLE_DTYPE)


def reconstruct(trial: Trial, config: ReconstructConfig = ReconstructConfig()) -> Kinematics:
    """Reconstruct relative kinematics and control force of one trial.

    Parameters
    ----------
    trial
        The ingested trial (DAQ channels in SI on ``trial.t_s``; ``t < 0`` is quiet).
    config
        Settings; see :class:`ReconstructConfig`.

    Returns
    -------
    Kinematics
        ``rel_vel_m_s`` and ``rel_disp_m`` are the Kalman-smoothed estimates; every
        estimate is in ``velocity_estimates_m_s`` (``analog`` only if every
        ``floor<i>_vel`` channel exists) and ``displacement_estimates_m``
        (``kalman_smoothed``, ``difference``). NaN samples of the inputs stay NaN in
        displacement and acceleration.

    Raises
    ------
    ValueError
        A needed channel is missing, the time base is not uniform, there is too little
        quiet data, or a load cell has no ``direction``.
    """
    t, fs = _time_base(trial)
    n_st = int(trial.rig.n_stories)
    quiet, quiet_step = _quiet_window(trial, t, config)
    # glitches repaired (and mains lines notched, if asked) before any phase reads them
    trial, signal_steps, signal_flags = signal_checks(trial, quiet, config.mains_notch)
    channels = TrialChannels(trial, config, quiet, fs)
    sensors = motion_sensors(channels, n_st)
    rel_disp, rel_off = _relative_displacement(sensors, quiet)
    rel_disp, disp_step = _remove_drift(trial, rel_disp, t, quiet, config)
    rel_raw = raw_relative_displacement(channels, sensors)
    v_causal, v_zero, chain_step = chain_estimates(rel_raw, rel_disp, fs, config)
    del rel_raw
    places = [("base", sensors.base_disp.x, sensors.base_acc.x)] + [
        (f"floor{i + 1}", disp.x, sensors.floor_acc[i].x)
        for i, disp in enumerate(sensors.floor_disp)
        if disp is not None
    ]
    check_steps, check_flags = acceleration_checks(trial.stem, places, t, fs, quiet, config)
    # the transducers' samples are in rel_disp now: not held through the Kalman passes
    del places
    sensors = sensors.without_displacement_samples()
    v_kf, v_ks, d_ks, kalman_step = kalman_estimates(trial, sensors, rel_disp, quiet, fs, config)
    # what the kinematics keep of the sensors and the relative displacement, held; the
    # double-precision arrays dropped before the channels still to be read
    sensor_steps = [_offsets_step(sensors, rel_off), _anti_alias_step(sensors, config)]
    no_displacement = sensors.floors_without_displacement
    abs_acc = np.empty((t.size, n_st), dtype=SAMPLE_DTYPE)
    for i, c in enumerate(sensors.floor_acc):
        abs_acc[:, i] = c.x
    base_acc, difference = as_sample_dtype(sensors.base_acc.x), as_sample_dtype(rel_disp)
    del sensors, rel_disp
    analog, analog_step = analog_estimate(channels, n_st)  # held already
    force, force_step = control_force(trial, channels)
    load_cell_step, load_cell_flags = load_cell_checks(trial, t, fs, config)
    force = as_sample_dtype(force)
    actuator, actuator_step = actuator_displacement(channels)

    estimates: dict[str, np.ndarray] = {
        "kalman_smoothed": v_ks,
        "kalman_filtered": v_kf,
        "chain_causal": v_causal,
        "chain_zero_phase": v_zero,
    }
    if analog is not None:
        estimates["analog"] = analog
    steps = [
        quiet_step,
        *signal_steps,
        *sensor_steps,
        disp_step,
        chain_step,
        kalman_step,
        analog_step,
        *check_steps,
        force_step,
        load_cell_step,
    ]
    if actuator_step is not None:
        steps.append(actuator_step)
    return Kinematics(
        stem=trial.stem,
        t_s=t,  # the trial's own time array, not copied
        rel_disp_m=d_ks,
        rel_vel_m_s=v_ks,
        abs_acc_m_s2=abs_acc,
        control_force_N=force,
        base_acc_m_s2=base_acc,
        velocity_estimates_m_s=estimates,
        displacement_estimates_m={"kalman_smoothed": d_ks, "difference": difference},
        actuator_disp_m=None if actuator is None else as_sample_dtype(actuator),
        steps=(*trial.steps, *steps),
        flags=(*signal_flags, *check_flags, *load_cell_flags, *innovation_flags(kalman_step)),
        floors_without_displacement=no_displacement,
    )
