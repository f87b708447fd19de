r"""Identify stage: the rig's structural model, tendons and actuator from the day's runs.

Structure (``kind = "identification"`` runs: white-noise base excitation, actuator
locked, tendons attached)
    1. **Frequency-response functions.** H1 estimates from Welch cross-spectra (Hann
       window, ``welch_segment_s`` long, ``welch_overlap``), base acceleration to floor
       absolute acceleration and to floor relative displacement, with the coherence
       (:func:`welch_frf`). Every segment's spectra are kept for the bootstrap.
    2. **Starting values.** Modal peak picking on the summed acceleration FRF (parabolic
       peak interpolation, half-power damping), quadrature mode shapes, the stiffness
       matrix :math:`K = M \Phi \Omega^2 \Phi^{-1}` projected on the shear-building form,
       refined so the model's frequencies match the picked peaks.
    3. **Physical-model fit.** Story stiffnesses (as tested) and modal damping ratios,
       with the weighed masses, by nonlinear least squares
       (:func:`scipy.optimize.least_squares`) on the complex FRFs in windows around the
       modes (``mode_window_frac``), each bin weighted by its H1 standard error from the
       coherence, :math:`\sigma_H = |H| \sqrt{(1-\gamma^2) / (2 n_d \gamma^2)}`. The model
       is the shear building

       .. math:: H_x(\omega) = -\sum_r \frac{\phi_r \Gamma_r}
                 {\omega_r^2 - \omega^2 + 2 i \zeta_r \omega_r \omega}, \qquad
                 H_a = 1 - \omega^2 H_x ,

       and with ``leakage_correction`` the model is smeared by the Welch window's
       spectral kernel :math:`|W(\nu)|^2` exactly as the estimator smears the true FRF
       (:math:`E[\hat S_{xy}] = |W|^2 * S_{xy}`): with 0.8 % damping the half-power
       bandwidth of the first mode (about 0.04 Hz) is narrower than any practical Welch
       resolution, and an uncorrected fit would over-estimate its damping.
    4. **Uncertainty.** Statistical standard errors from a seeded block bootstrap over
       the Welch segments (refit per replicate), or the Jacobian's without one; the
       stated errors (``IdentifiedModel.stderr``) are those times the fit's Birge ratio
       :math:`\sqrt{\max(1, \chi^2_{red})}` (:func:`~pipeline.identify.spectra.birge_ratio`,
       structure and actuator fits each by their own), so that they include the
       model-form error the misfit shows; the statistical ones are kept as
       ``<name>_statistical``. A mode whose half-power bandwidth :math:`2 \zeta f` is
       below the FRF's resolution (Welch bin times the window's equivalent noise
       bandwidth) has its damping published with a NaN standard error and a
       ``damping_unresolved`` flag giving the reason
       (:func:`~pipeline.identify.spectra.damping_resolution`).

Tendons and actuator (``kind = "actuator_identification"``: table still, actuator
following an open-loop command)
    * k_h = n k_c cos^2(theta) by least squares of the horizontal force on
      ``x_a - x_1`` (both zero-phase low-passed; an offset is fitted too);
    * the actuator path :math:`x_a = g\,e^{-s\tau}/(1 + s/\omega_a)\,x_{cmd}` by complex
      least squares on the command-to-piston H1 FRF (recorded, i.e. raw, channels; the
      ratio of their analog anti-alias filters is divided out), started from the
      magnitude roll-off and the phase slope.

Masses (:mod:`~pipeline.identify.mass_scale`)
    Base excitation fixes only :math:`M^{-1}K` and :math:`M^{-1}C`. The general model
    fits the floors' mass ratios to the control floor (the symmetry of :math:`K` fixes
    them); the actuator run's floor accelerations per measured control force (table at
    rest) fix the absolute scale :math:`s`. Where :math:`s` differs from 1 by more than
    5 stated standard errors and 0.5 % the structure is fitted again on the scaled
    masses (:math:`K`, :math:`C` scale with them) and the scale's error goes into the
    masses' and stiffnesses' stated errors; else the weighed masses stay and the
    ``identify_mass_scale`` step says why.

Without an actuator run the tendons' k_h comes from the load cells of the locked
identification run (force on ``x_a - x_1`` there) when they exist, else from the
nominal ``rig`` record; the actuator is :data:`DEFAULT_ACTUATOR`. Both are marked in
the model's ``steps`` as "nominal, not identified".

Modules, in the order the data flow through them: :mod:`~pipeline.identify.spectra`
(Welch H1 estimates, leakage kernel, H1 standard error, segment bootstrap),
:mod:`~pipeline.identify.shear_model` (the shear-building FRF model and its
least-squares problem), :mod:`~pipeline.identify.structure` (the structure fit),
:mod:`~pipeline.identify.actuator` (the actuator path, fitted and then bootstrapped),
:mod:`~pipeline.identify.tendons` (the tendons' k_h),
:mod:`~pipeline.identify.mass_scale` (the masses' scale from the control force),
:mod:`~pipeline.identify.velocity_chain` (the analog velocity chain, each floor's
displacement to its velocity channel) and :mod:`~pipeline.identify.day`
(:func:`identify_day`: the runs, the fits, the model).
"""

from pipeline.config import IdentifyConfig
from pipeline.formats.outputs import NOT_IDENTIFIED, model_summary
from pipeline.identify.actuator import (
    ActuatorID,
    ActuatorPathID,
    actuator_frf,
    identify_actuator,
    identify_actuator_path,
)
from pipeline.identify.day import KIND_ACTUATOR, KIND_STRUCTURE, identify_day
from pipeline.identify.shear_model import shear_building_frf
from pipeline.identify.spectra import WelchFRF, welch_frf
from pipeline.identify.structure import IdentificationRun, StructureID, identify_structure
from pipeline.identify.tendons import TendonID, identify_tendon_stiffness
from pipeline.identify.velocity_chain import identify_velocity_chain
from pipeline.physics.models import DEFAULT_ACTUATOR, frame_model, tested_model

__all__ = [
    "DEFAULT_ACTUATOR",
    "KIND_ACTUATOR",
    "KIND_STRUCTURE",
    "NOT_IDENTIFIED",
    "ActuatorID",
    "ActuatorPathID",
    "IdentificationRun",
    "IdentifyConfig",
    "StructureID",
    "TendonID",
    "WelchFRF",
    "actuator_frf",
    "frame_model",
    "identify_actuator",
    "identify_actuator_path",
    "identify_day",
    "identify_structure",
    "identify_tendon_stiffness",
    "identify_velocity_chain",
    "model_summary",
    "shear_building_frf",
    "tested_model",
    "welch_frf",
]
