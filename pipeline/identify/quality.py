"""Fit quality of the day's identification: the ``fit_quality`` flags of the model.

Each fit is judged against fixed thresholds (docs/outputs.md, "Quality flags", gives
them with what the committed day and a second generated day reach):

* the structure fit (``/model/structure``): its reduced chi-square (the weighted
  residual against the H1 estimates' own scatter: about 1 when the shear-building model
  explains the measured FRFs) above :data:`MAX_REDUCED_CHI2`, a least-squares run that
  did not converge, or a relative standard error above :data:`MAX_REL_STDERR` of a
  story stiffness, damping ratio or natural frequency;
* the actuator path (``/model/actuator``): its reduced chi-square, the relative
  standard error of its gain or bandwidth, or a standard error of its delay above
  :data:`MAX_DELAY_STDERR_S` (half the validation's 0.5 ms target: a relative error
  means nothing for a delay of a millisecond). Servo order 2's valve and oil column
  (natural frequencies and damping ratios) lie above the command's band, which
  resolves them only to 5-30 %: they are shown with their standard errors but not
  flagged, since the in-band response they shape is what the fit's chi-square judges;
* the tendons (``/model/tendons``): the coefficient of determination of the force on
  ``x_a - x_c`` below :data:`MIN_TENDON_R2`, or the relative standard error of k_h;
* the velocity chain (``/model/velocity_chain``): its reduced chi-square, or a gain
  further from 1 than :data:`MAX_CHAIN_GAIN_ERROR` and 3 standard errors (a channel's
  sensitivity is wrong: the gain is reported, never absorbed into the chain).

The structure also gets a ``damping_unresolved`` flag per mode whose half-power
bandwidth ``2 zeta f`` is narrower than the FRF can resolve (Welch ``df`` times the
window's equivalent noise bandwidth in bins; a quarter of that where the fit models the
window's leakage, :func:`pipeline.identify.spectra.damping_resolution`), with the
numbers and the reason (record too short, or Welch segment too short); that mode's
damping is published with a NaN standard error.

A part taken from nominal values (no actuator run) is not judged: the model's steps
say so already ("nominal, not identified").
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from pipeline.data import FlagKind, IdentifiedModel, QualityFlag, find_step
from pipeline.formats.outputs import NOT_IDENTIFIED

__all__ = [
    "MAX_CHAIN_GAIN_ERROR",
    "MAX_DELAY_STDERR_S",
    "MAX_REDUCED_CHI2",
    "MAX_REL_STDERR",
    "MIN_TENDON_R2",
    "fit_flags",
]

#: A fit's reduced chi-square above this is flagged (clean days: at most 1.25).
MAX_REDUCED_CHI2 = 3.0
#: Relative standard errors above these are flagged (clean days: at most 0.07 %, 6 %,
#: 0.02 %, 0.07 % and 0.04 %).
MAX_REL_STDERR: Mapping[str, float] = {
    "story_stiffness_N_per_m": 0.02,
    "damping_ratios": 0.30,
    "frequencies_hz": 0.01,
    "actuator": 0.05,
    "tendon_horizontal_stiffness_N_per_m": 0.02,
}
#: The actuator delay's standard error above this (s) is flagged.
MAX_DELAY_STDERR_S = 0.25e-3
#: The tendons' force-on-stretch fit below this R^2 is flagged (clean days: 0.99998).
MIN_TENDON_R2 = 0.99
#: The velocity chain's gain further from 1 than this (or 3 of its standard errors, if
#: more) is flagged (committed day: 0.0024, its standard error 0.0012).
MAX_CHAIN_GAIN_ERROR = 0.02


def _flag(topic: str, what: str, value: float, limit: float, key: str) -> QualityFlag:
    return QualityFlag(
        FlagKind.FIT_QUALITY,
        topic,
        detail=f"{what} {value:.4g} (limit {limit:g})",
        values=((key, float(value)), ("limit", float(limit))),
    )


def _chi2_flags(topic: str, what: str, params: Mapping[str, Any]) -> list[QualityFlag]:
    out = []
    chi2 = params.get("reduced_chi2")
    if isinstance(chi2, int | float) and not float(chi2) <= MAX_REDUCED_CHI2:
        out.append(_flag(topic, f"{what} reduced chi-square", float(chi2), MAX_REDUCED_CHI2,
                         "reduced_chi2"))  # fmt: skip
    if params.get("success") is False:
        out.append(QualityFlag(FlagKind.FIT_QUALITY, topic, detail=f"{what}: least squares did not "
                               "converge", values=(("success", 0.0),)))  # fmt: skip
    return out


def _rel_stderr(value: Any, stderr: Any) -> np.ndarray:
    v = np.atleast_1d(np.asarray(value, dtype=float))
    e = np.atleast_1d(np.asarray(stderr, dtype=float))
    if e.shape != v.shape:
        return np.zeros(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(e / v)


def _stderr_flags(topic: str, label: str, key: str, value: Any, stderr: Any) -> list[QualityFlag]:
    if stderr is None:
        return []
    rel = _rel_stderr(value, stderr)
    limit = MAX_REL_STDERR[key]
    out = []
    for i, r in enumerate(rel):
        if np.isfinite(r) and r > limit:
            part = f"{label} {i + 1}" if rel.size > 1 else label
            out.append(_flag(topic, f"{part}: relative standard error", float(r), limit,
                             "rel_stderr"))  # fmt: skip
    return out


def _unresolved_damping_flags(topic: str, params: Mapping[str, Any]) -> list[QualityFlag]:
    """``damping_unresolved``: a mode whose half-power bandwidth is below the FRF's
    resolution (its damping is published with a NaN standard error)."""
    res = params.get("damping_resolution")
    if not isinstance(res, Mapping):
        return []
    out = []
    for m in res.get("modes", ()):
        if m.get("resolved", True):
            continue
        out.append(
            QualityFlag(
                FlagKind.DAMPING_UNRESOLVED,
                topic,
                detail=f"mode {m['mode']} damping not resolved: {m['reason']}",
                values=(
                    ("mode", float(m["mode"])),
                    ("half_power_bandwidth_hz", float(m["half_power_bandwidth_hz"])),
                    ("resolution_hz", float(res["resolution_hz"])),
                    ("segment_needed_s", float(m["segment_needed_s"])),
                ),
            )
        )
    return out


def _structure_flags(model: IdentifiedModel) -> list[QualityFlag]:
    topic = "/model/structure"
    step = find_step(model.steps, "identify_structure")
    flags = _chi2_flags(topic, "structure fit", step.params) if step is not None else []
    if step is not None:
        flags += _unresolved_damping_flags(topic, step.params)
    for key, label in (
        ("story_stiffness_N_per_m", "story stiffness"),
        ("damping_ratios", "damping ratio"),
        ("frequencies_hz", "natural frequency"),
    ):
        flags += _stderr_flags(topic, label, key, getattr(model, key), model.stderr.get(key))
    return flags


def _actuator_flags(model: IdentifiedModel) -> list[QualityFlag]:
    step = find_step(model.steps, "identify_actuator")
    if step is None or step.params.get("status") == NOT_IDENTIFIED:
        return []
    topic = "/model/actuator"
    flags = _chi2_flags(topic, "actuator path fit", step.params)
    a = model.actuator
    for label, value, se in (
        ("actuator gain", a.gain, a.gain_stderr),
        ("actuator bandwidth", a.bandwidth_hz, a.bandwidth_hz_stderr),
    ):
        flags += _stderr_flags(topic, label, "actuator", value, se)
    se = a.delay_s_stderr
    if se is not None and math.isfinite(se) and se > MAX_DELAY_STDERR_S:
        flags.append(_flag(topic, "actuator delay: standard error (s)", float(se),
                           MAX_DELAY_STDERR_S, "stderr_s"))  # fmt: skip
    return flags


def _tendon_flags(model: IdentifiedModel) -> list[QualityFlag]:
    step = find_step(model.steps, "identify_tendons")
    if step is None or step.params.get("status") == NOT_IDENTIFIED:
        return []
    topic = "/model/tendons"
    flags = []
    r2 = step.params.get("r2")
    if isinstance(r2, int | float) and not (math.isfinite(r2) and r2 >= MIN_TENDON_R2):
        flags.append(_flag(topic, "tendon force on stretch R^2", float(r2), MIN_TENDON_R2, "r2"))
    key = "tendon_horizontal_stiffness_N_per_m"
    flags += _stderr_flags(
        topic, "tendon k_h", key, model.tendon_horizontal_stiffness_N_per_m, model.stderr.get(key)
    )
    return flags


def _velocity_chain_flags(model: IdentifiedModel) -> list[QualityFlag]:
    vc, step = model.velocity_chain, find_step(model.steps, "identify_velocity_chain")
    if vc is None or step is None:
        return []
    topic = "/model/velocity_chain"
    flags = _chi2_flags(topic, "velocity chain fit", step.params)
    limit = max(3.0 * vc.gain_stderr, MAX_CHAIN_GAIN_ERROR)
    if not abs(vc.gain - 1.0) <= limit:
        flags.append(QualityFlag(
            FlagKind.FIT_QUALITY, topic, values=(("gain", vc.gain), ("limit", limit)),
            detail=f"velocity chain gain {vc.gain:.4f} (limit 1 +- {limit:.3g}): a velocity "
            "or displacement channel's sensitivity is not the recorded one",
        ))  # fmt: skip
    return flags


def fit_flags(model: IdentifiedModel) -> tuple[QualityFlag, ...]:
    """The ``fit_quality`` flags of an identified model (module docstring)."""
    return (*_structure_flags(model), *_actuator_flags(model), *_tendon_flags(model),
            *_velocity_chain_flags(model))  # fmt: skip
