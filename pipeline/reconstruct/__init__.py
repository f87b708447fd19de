"""Reconstruct stage: a trial's DAQ channels to relative kinematics per floor.

The stage turns an ingested :class:`~pipeline.data.Trial` into
:class:`~pipeline.data.Kinematics`: relative displacement, relative velocity (several
estimates) and absolute acceleration per floor, the base acceleration, the actuator
displacement and the horizontal control force, all on the DAQ time base.

What it does, in order (each step leaves a :class:`~pipeline.data.ProcessingStep`):

1. **Quiet window and offsets.** Samples before the ``start`` event (``t < 0``, minus a
   short guard) are the quiet data. Every channel used has its quiet-data median
   removed (a transducer's zero is never exact).
2. **Anti-alias compensation.** Every DAQ channel went through an analog Butterworth
   anti-alias filter ahead of the ADC (``lowpass_hz``, ``lowpass_order`` in the channel
   metadata). Offline its phase lag and magnitude droop are divided out in the
   frequency domain (:func:`compensate_anti_alias`), so the estimates line up with the
   physical motion. The analog velocity channels are kept as recorded (offset only).
3. **Relative displacement** ``floor<i>_disp - base_disp``, quiet median removed. The
   magnetostrictive transducers measure absolute position and do not drift, so no
   drift correction is needed in principle; with ``drift="auto"`` a linear trend is
   removed only when the record ends in a quiet segment (after the ``stop`` event,
   as quiet as the pre-start data), estimated from the medians of the pre-start and
   the final quiet segment (:func:`remove_linear_drift`). Real response is never
   high-passed. This difference is the Kalman filter's measurement (below); the
   smoothed Kalman displacement, which also uses the accelerometers, is the best
   estimate (``rel_disp_m``; both in ``Kinematics.displacement_estimates_m``).
4. **Relative velocity**, several ways (keys of ``Kinematics.velocity_estimates_m_s``):

   - ``chain_causal``: the lab's analog chain done digitally and causally, a
     Butterworth low-pass followed by the band-limited differentiator
     ``s / (1 + s / w_d)`` (bilinear transform), on the *uncompensated* relative
     displacement: what a real-time controller sees (:func:`chain_velocity`);
   - ``chain_zero_phase``: offline version, zero-phase low-pass (``sosfiltfilt``) of
     the compensated displacement and a central difference;
   - ``kalman_filtered`` / ``kalman_smoothed``: a Kalman filter per floor with state
     ``[relative displacement, relative velocity, accelerometer bias]``, input the
     relative acceleration (floor minus base accelerometer), measurement the relative
     displacement, exact discretisation at the DAQ rate (first-order hold of the
     input by default), noise covariances from the quiet data; then a
     Rauch-Tung-Striebel smoother that keeps the input term (:func:`kalman_velocity`).
     ``rel_vel_m_s`` is the smoothed estimate;
   - ``analog``: the lab's analog velocity channels as recorded (offset removed).

5. **Absolute acceleration** from the compensated accelerometers, with a consistency
   check against the second derivative of the compensated absolute displacement in a
   common band (ratio of RMS values, per floor and base); a channel at its noise level
   (band-limited RMS below ``check_min_snr`` times the quiet one) is recorded but not
   judged.
6. **Control force** from the tendon load cells:
   ``sum_j direction_j cos(theta) (T_j - T_j0)`` with ``T_j0`` the quiet-data median.

Samples that are NaN (lost blocks, clipping) stay NaN in the displacement and
acceleration outputs; the Kalman filter skips a missing measurement (prediction only)
and a missing input (zero input, process noise inflated by the input's variance), so
its velocity bridges short gaps. The chain estimates are NaN on the missing samples.

The Kalman filter and smoother (:func:`filter_and_smooth`) are compiled loops (numba)
in O(N) memory; the filter is the math of filterpy's ``KalmanFilter.predict``/``update``
(Joseph-form covariance update), so the two agree to rounding (tested to 1e-12).

Modules, in the order the data flow through them: :mod:`.channels` (quiet window,
channel lookup, offsets, compensation), :mod:`.signals` (one-channel steps:
anti-alias compensation, the velocity chain, drift removal), :mod:`.kalman` (the
compiled filter and smoother), :mod:`.velocity` (the estimates of a trial),
:mod:`.checks` (accelerometers vs displacements), :mod:`.forces` (control force,
actuator displacement), :mod:`.trial` (:func:`reconstruct`, the phases in order) and
:mod:`.unmeasured_floors` (a floor without a displacement transducer, estimated
through the identified model; run by the day command after identification).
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
