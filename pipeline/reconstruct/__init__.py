"""Reconstruct stage: a trial's DAQ channels to relative kinematics per floor.

The stage turns an ingested :class:`~pipeline.data.Trial` into
:class:`~pipeline.data.Kinematics` on the DAQ time base, each step leaving a
:class:`~pipeline.data.ProcessingStep`:

1. **Quiet window and offsets**: the samples before the ``start`` event (minus a
   guard) are the quiet data; every channel has its quiet-data median removed.
2. **Anti-alias compensation**: the analog Butterworth ahead of each ADC (channel
   metadata) is divided out in the frequency domain (:func:`compensate_anti_alias`);
   the analog velocity channels are kept as recorded.
3. **Relative displacement** ``floor<i>_disp - base_disp``; with ``drift="auto"`` a
   linear trend is removed only when the record ends quiet (:func:`remove_linear_drift`),
   real response is never high-passed. It is the Kalman filter's measurement; the
   smoothed Kalman displacement is the best estimate (``rel_disp_m``).
4. **Relative velocity** (``Kinematics.velocity_estimates_m_s``): ``chain_causal``
   (the lab's analog chain done digitally on the uncompensated displacement, what a
   real-time controller sees: :func:`chain_velocity`), ``chain_zero_phase``,
   ``kalman_filtered`` / ``kalman_smoothed`` (state ``[displacement, velocity,
   accelerometer bias]``, input the relative acceleration, noise covariances from the
   quiet data, an RTS smoother that keeps the input term: :func:`kalman_velocity`;
   ``rel_vel_m_s`` is the smoothed one) and ``analog`` (the channels as recorded).
5. **Absolute acceleration** from the compensated accelerometers, checked against the
   displacements (:mod:`.checks`).
6. **Control force** from the tendon load cells (:mod:`.forces`).

NaN samples (lost blocks, clipping) stay NaN in displacement and acceleration; the
Kalman filter predicts across a missing measurement or input, so its velocity bridges
short gaps. docs/architecture.md ("Reconstruction") lists the modules.
"""

from __future__ import annotations

from pipeline.config import ReconstructConfig
from pipeline.reconstruct.forces import control_force_from_tensions
from pipeline.reconstruct.kalman import (
    KalmanModel,
    KalmanResult,
    filter_and_smooth,
    kalman_inputs,
    kalman_model,
    kalman_velocity,
)
from pipeline.reconstruct.signals import (
    anti_alias_correction,
    chain_velocity,
    compensate_anti_alias,
    remove_linear_drift,
)
from pipeline.reconstruct.trial import reconstruct

__all__ = [
    "KalmanModel",
    "KalmanResult",
    "ReconstructConfig",
    "anti_alias_correction",
    "chain_velocity",
    "compensate_anti_alias",
    "control_force_from_tensions",
    "filter_and_smooth",
    "kalman_inputs",
    "kalman_model",
    "kalman_velocity",
    "reconstruct",
    "remove_linear_drift",
]
