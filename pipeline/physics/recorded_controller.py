"""A trial's control law and velocity chain, rebuilt from its records.

The one place that turns what a trial recorded about its controller into the objects
the simulations and the margin models run: the law (from the ``controller`` record,
not re-designed) and the analog velocity chain the controller read its velocities
through (from the ``/daq/floor1_vel`` channel metadata). Re-simulation, loop health,
validation and the sweep all take them from here.

Where the records are silent, the defaults are these (kept here only; the keys are
not in docs/raw-format.md, a record's unknown keys are kept in its ``extra``):

* the modified law's ``y^3`` coefficient: :data:`DEFAULT_Y3_COEFFICIENT`, 1/16
  (Eq. 16), when the ``controller`` record has no ``y3_coefficient``;
* each parameter of the velocity chain, in this order: the config's value
  (:class:`pipeline.config.ResimulateConfig` ``velocity_chain_lowpass_hz``,
  ``velocity_chain_lowpass_order``, ``velocity_differentiator_hz``), else the
  ``floor1_vel`` channel metadata (``chain_lowpass_hz``, ``chain_lowpass_order``,
  ``differentiator_hz``), else the lab's circuit design, :data:`DEFAULT_VELOCITY_CHAIN`
  (50 Hz second-order Butterworth, 100 Hz differentiator corner).
"""

from __future__ import annotations

from pipeline.config import ResimulateConfig
from pipeline.data import ControllerMeta, Trial
from pipeline.physics.control import ControlLaw, law_from_metadata
from pipeline.physics.simulate import VelocityChain

__all__ = [
    "DEFAULT_VELOCITY_CHAIN",
    "DEFAULT_Y3_COEFFICIENT",
    "controller_law",
    "trial_law",
    "velocity_chain",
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


def trial_law(trial: Trial) -> ControlLaw:
    """The trial's law, rebuilt from its ``controller`` record; ``ValueError`` without
    one."""
    if trial.controller is None:
        raise ValueError(f"{trial.stem}: a controlled trial without controller metadata")
    return controller_law(trial.controller)


def velocity_chain(trial: Trial, config: ResimulateConfig | None = None) -> VelocityChain:
    """The analog velocity chain the trial's controller read through: per parameter
    the config's value, else the ``floor1_vel`` channel metadata, else
    :data:`DEFAULT_VELOCITY_CHAIN` (module docstring)."""
    cfg = config or ResimulateConfig()
    ch = trial.channels.get(VELOCITY_CHAIN_TOPIC)
    recorded = dict(ch.info.extra) if ch is not None else {}

    def pick(cfg_value: float | None, key: str, default: float) -> float:
        if cfg_value is not None:
            return float(cfg_value)
        return float(recorded[key]) if key in recorded else float(default)

    d = DEFAULT_VELOCITY_CHAIN
    return VelocityChain(
        lowpass_hz=pick(cfg.velocity_chain_lowpass_hz, "chain_lowpass_hz", d.lowpass_hz),
        lowpass_order=int(
            pick(cfg.velocity_chain_lowpass_order, "chain_lowpass_order", d.lowpass_order)
        ),
        differentiator_hz=pick(
            cfg.velocity_differentiator_hz, "differentiator_hz", d.differentiator_hz
        ),
    )
