"""The day's records of its actuator-identification run (:mod:`pipeline.identify.day`):
the tendons and the actuator with their ``identify_tendons`` and ``identify_actuator``
processing steps, errors and FRF (:class:`TendonsAndActuator`,
:func:`tendons_and_actuator`), and the actuator path's fits as a worker process runs them
(:func:`actuator_fit_or_error`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pipeline.data import (
    ActuatorModel,
    FrequencyResponse,
    ParameterCovariance,
    ProcessingStep,
    RigMeta,
    Trial,
)
from pipeline.identify.actuator import (
    ORDER2_PARAMS,
    ActuatorID,
    ActuatorPathFit,
    fit_actuator_path,
)

__all__ = ["TendonsAndActuator", "actuator_fit_or_error", "tendons_and_actuator"]


@dataclass(frozen=True)
class TendonsAndActuator:
    """The tendons' k_h (and its standard error, if any), the actuator, their
    ``identify_tendons`` and ``identify_actuator`` records, the actuator's standard
    errors and its FRF (by trial stem)."""

    k_h: float
    k_h_stderr: float | None
    actuator: ActuatorModel
    steps: tuple[ProcessingStep, ProcessingStep]
    stderr: Mapping[str, float | None]
    frfs: Mapping[str, tuple[FrequencyResponse, ...]]
    covariance: ParameterCovariance | None = None
    residual_spectrum: Mapping[str, Any] | None = None


def actuator_fit_or_error(kwargs: dict[str, Any]) -> ActuatorPathFit | Exception:
    """``fit_actuator_path(**kwargs)`` (the fits and the choice, the bootstrap's refits
    still to run), or the exception it raised (returned, to be raised as it is where the
    result is waited for); top level: a worker runs it."""
    try:
        return fit_actuator_path(**kwargs)
    except Exception as exc:  # raised again by the caller, in its own process
        return exc


def tendons_and_actuator(at: Trial, rig: RigMeta, aid: ActuatorID) -> TendonsAndActuator:
    """The tendons and the actuator identified from the actuator run ``at``, with their
    ``identify_tendons`` and ``identify_actuator`` records."""
    actuator = aid.path.actuator
    assert aid.tendons is not None
    kh, kh_se = aid.tendons.k_h_N_per_m, aid.tendons.k_h_stderr_N_per_m
    tendons_step = ProcessingStep(
        "identify_tendons",
        {
            "source": at.stem,
            "method": aid.tendons.method,
            "k_h_N_per_m": kh,
            "stderr_N_per_m": kh_se,
            "offset_N": aid.tendons.offset_N,
            "r2": aid.tendons.r2,
            "nominal_k_h_N_per_m": rig.tendon_horizontal_stiffness_N_per_m,
        },
    )
    actuator_step = ProcessingStep(
        "identify_actuator",
        {
            "source": at.stem,
            "model": "gain exp(-s delay) / (1 + s / (2 pi bandwidth))"
            if actuator.servo_order == 1
            else "servo of order 2: a second-order valve in the displacement loop, the "
            "oil column in series with the tendons (pipeline.physics.actuator)",
            "bandwidth_hz": actuator.bandwidth_hz,
            "delay_s": actuator.delay_s,
            "gain": actuator.gain,
            "initial": dict(aid.path.initial),
            **aid.path.fit,
        },
    )
    order2 = {f"actuator_{k}": getattr(actuator, f"{k}_stderr") for k in ORDER2_PARAMS[2:6]}
    return TendonsAndActuator(
        k_h=kh,
        k_h_stderr=kh_se,
        actuator=actuator,
        steps=(tendons_step, actuator_step),
        stderr={
            "actuator_bandwidth_hz": actuator.bandwidth_hz_stderr,
            "actuator_delay_s": actuator.delay_s_stderr,
            "actuator_gain": actuator.gain_stderr,
            **(order2 if actuator.servo_order == 2 else {}),
            **{f"actuator_{k}_statistical": v for k, v in aid.path.stderr_statistical.items()},
        },
        frfs={at.stem: (aid.path.frf,)},
        covariance=aid.path.covariance,
        residual_spectrum=aid.path.residual_spectrum,
    )
