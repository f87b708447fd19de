"""A trial's control law and velocity chain, rebuilt from its records.

The one place that turns what a trial recorded about its controller into the objects
the simulations and the margin models run: the law (from the ``controller`` record,
not re-designed) and the analog velocity chain the controller read its velocities
through (from the ``/daq/floor1_vel`` channel metadata). Re-simulation, loop health,
validation and the sweep all take them from here.

Where the records are silent, the defaults are these (kept here only; the keys are
not in docs/raw-format.md, a record's unknown keys are kept in its ``extra``):

* the command formulation: :data:`~pipeline.physics.control.BRACE_CANCELLING`
  (``x_cmd = x_c + u / k_h``) when the ``controller`` record has no
  ``command_formulation`` (docs/raw-format.md; every day recorded before the key);
* the modified law's ``y^3`` coefficient: :data:`DEFAULT_Y3_COEFFICIENT`, 1/16
  (Eq. 16), when the ``controller`` record has no ``y3_coefficient``;
* each parameter of the velocity chain, in this order: the config's value
  (:class:`pipeline.config.ResimulateConfig` ``velocity_chain_lowpass_hz``,
  ``velocity_chain_lowpass_order``, ``velocity_differentiator_hz``), else the
  ``floor1_vel`` channel metadata (``chain_lowpass_hz``, ``chain_lowpass_order``,
  ``differentiator_hz``), else the lab's circuit design, :data:`DEFAULT_VELOCITY_CHAIN`
  (50 Hz second-order Butterworth, 100 Hz differentiator corner). Never silently:
  loop health raises ``velocity_chain_assumed`` (topic ``/model/velocity_chain``: it
  marks every simulated cell of the trial, and its margins) naming each parameter
  assumed (:func:`velocity_chain_sources`).
"""

from __future__ import annotations

from pipeline.config import ResimulateConfig
from pipeline.data import ControllerMeta, Trial
from pipeline.physics.control import (
    BRACE_CANCELLING,
    ControlLaw,
    check_command_formulation,
    law_from_metadata,
)
from pipeline.physics.simulate import VelocityChain

__all__ = [
    "CHAIN_ASSUMED",
    "CHAIN_FROM_CONFIG",
    "CHAIN_FROM_RECORD",
    "DEFAULT_VELOCITY_CHAIN",
    "DEFAULT_Y3_COEFFICIENT",
    "command_formulation",
    "controller_law",
    "trial_law",
    "velocity_chain",
    "velocity_chain_sources",
]

#: The modified law's ``y^3`` coefficient when the ``controller`` record does not state
#: it (Eq. 16; the 3/16 printed in Eq. 19 only when recorded).
DEFAULT_Y3_COEFFICIENT = 1.0 / 16.0
#: The velocity chain where neither the config nor the channel metadata give it: the
#: lab's circuit design (:class:`~pipeline.physics.simulate.VelocityChain`'s defaults).
DEFAULT_VELOCITY_CHAIN = VelocityChain()
#: The channel whose metadata describe the analog velocity chain.
VELOCITY_CHAIN_TOPIC = "/daq/floor1_vel"


def controller_law(controller: ControllerMeta) -> ControlLaw:
    """The law of a ``controller`` record, rebuilt (not re-designed)."""
    return law_from_metadata(
        controller.law,
        u_max_N=controller.u_max_N,
        gain_K=controller.gain_K,
        switching_row=controller.switching_row,
        order=controller.order,
        alpha=controller.alpha,
        y3_coefficient=float(controller.extra.get("y3_coefficient", DEFAULT_Y3_COEFFICIENT)),
    )


def command_formulation(controller: ControllerMeta | None) -> str:
    """The ``controller`` record's ``command_formulation``; without the key (or without a
    record) :data:`~pipeline.physics.control.BRACE_CANCELLING`; ``ValueError`` for an
    unknown value."""
    if controller is None:
        return BRACE_CANCELLING
    return check_command_formulation(
        controller.extra.get("command_formulation", BRACE_CANCELLING),
        "controller record's command_formulation",
    )


def trial_law(trial: Trial) -> ControlLaw:
    """The trial's law, rebuilt from its ``controller`` record; ``ValueError`` without
    one."""
    if trial.controller is None:
        raise ValueError(f"{trial.stem}: a controlled trial without controller metadata")
    return controller_law(trial.controller)


#: Where each velocity-chain parameter came from (:func:`velocity_chain_sources`).
CHAIN_FROM_CONFIG, CHAIN_FROM_RECORD, CHAIN_ASSUMED = "config", "record", "assumed"


def velocity_chain_sources(
    trial: Trial, config: ResimulateConfig | None = None
) -> tuple[VelocityChain, dict[str, str]]:
    """The analog velocity chain the trial's controller read through and, per parameter
    (``lowpass_hz``, ``lowpass_order``, ``differentiator_hz``), where it came from: the
    config's value (:data:`CHAIN_FROM_CONFIG`), else the ``floor1_vel`` channel metadata
    (:data:`CHAIN_FROM_RECORD`), else :data:`DEFAULT_VELOCITY_CHAIN`
    (:data:`CHAIN_ASSUMED`: loop health flags it, ``velocity_chain_assumed``)."""
    cfg = config or ResimulateConfig()
    ch = trial.channels.get(VELOCITY_CHAIN_TOPIC)
    recorded = dict(ch.info.extra) if ch is not None else {}
    sources: dict[str, str] = {}

    def pick(name: str, cfg_value: float | None, key: str, default: float) -> float:
        if cfg_value is not None:
            sources[name] = CHAIN_FROM_CONFIG
            return float(cfg_value)
        if key in recorded:
            sources[name] = CHAIN_FROM_RECORD
            return float(recorded[key])
        sources[name] = CHAIN_ASSUMED
        return float(default)

    d = DEFAULT_VELOCITY_CHAIN
    chain = VelocityChain(
        lowpass_hz=pick("lowpass_hz", cfg.velocity_chain_lowpass_hz, "chain_lowpass_hz",
                        d.lowpass_hz),
        lowpass_order=int(pick("lowpass_order", cfg.velocity_chain_lowpass_order,
                               "chain_lowpass_order", d.lowpass_order)),
        differentiator_hz=pick("differentiator_hz", cfg.velocity_differentiator_hz,
                               "differentiator_hz", d.differentiator_hz),
    )  # fmt: skip
    return chain, sources


def velocity_chain(trial: Trial, config: ResimulateConfig | None = None) -> VelocityChain:
    """The analog velocity chain the trial's controller read through: per parameter
    the config's value, else the ``floor1_vel`` channel metadata, else
    :data:`DEFAULT_VELOCITY_CHAIN` (module docstring; :func:`velocity_chain_sources`
    says which)."""
    return velocity_chain_sources(trial, config)[0]
