"""A trial's control law and velocity chain, rebuilt from its records.

The one place that turns what a trial recorded about its controller into the objects
the simulations and the margin models run, and checks that record against what the
controller did (:func:`controller_record_flags`): the law (from the ``controller`` record,
not re-designed) and the analog velocity chain the controller read its velocities
through (from the ``/daq/floor1_vel`` channel metadata). Re-simulation, loop health,
validation and the sweep all take them from here.

Where the records are silent, the defaults are these (kept here only; the keys are
optional in docs/raw-format.md, and a record's keys beyond the format's are kept in its
``extra``):

* the command formulation: :data:`~pipeline.physics.control.BRACE_CANCELLING`
  (``x_cmd = x_c + u / k_h``) when the ``controller`` record has no
  ``command_formulation`` (docs/raw-format.md; every day recorded before the key);
* the modified law's ``y^3`` coefficient: :data:`DEFAULT_Y3_COEFFICIENT`, 1/16
  (Eq. 16), when the ``controller`` record has no ``y3_coefficient``;
* each parameter of the velocity chain, in this order: the config's value
  (:class:`pipeline.config.ResimulateConfig` ``velocity_chain_lowpass_hz``,
  ``velocity_chain_lowpass_order``, ``velocity_differentiator_hz``), else the chain the
  day's data give (:mod:`pipeline.identify.velocity_chain`, the identified model's
  ``velocity_chain``), else the ``floor1_vel`` channel metadata (``chain_lowpass_hz``,
  ``chain_lowpass_order``, ``differentiator_hz``), else the lab's circuit design,
  :data:`DEFAULT_VELOCITY_CHAIN` (50 Hz second-order Butterworth, 100 Hz differentiator
  corner). Never silently: loop health raises ``velocity_chain_assumed`` (topic
  ``/model/velocity_chain``: it marks every simulated cell of the trial, and its
  margins) naming each parameter assumed (:func:`velocity_chain_sources`), and
  ``velocity_chain_mismatch`` where the record's chain disagrees with the identified
  one;
* whose control force the tables show: the piston's ``k_h x_a`` under the paper's
  formulation (:func:`shows_piston_force`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from pipeline.config import ResimulateConfig
from pipeline.data import ControllerMeta, FlagKind, QualityFlag, Trial, VelocityChainEstimate
from pipeline.formats.raw import FORCE_CMD_TOPIC, SWITCHING_TOPIC
from pipeline.physics.control import (
    BRACE_CANCELLING,
    PAPER_FORMULATION,
    ControlLaw,
    LinearFeedback,
    check_command_formulation,
    law_from_metadata,
)
from pipeline.physics.simulate import VelocityChain

__all__ = [
    "CHAIN_ASSUMED",
    "CHAIN_FROM_CONFIG",
    "CHAIN_FROM_RECORD",
    "CHAIN_IDENTIFIED",
    "DEFAULT_VELOCITY_CHAIN",
    "DEFAULT_Y3_COEFFICIENT",
    "GAIN_SCALE_TOL",
    "LAW_ERROR_TOL",
    "RESIDUAL_TOL",
    "command_formulation",
    "controller_law",
    "controller_record_flags",
    "design_gain_margin",
    "recorded_controller_inputs",
    "recorded_velocity_chain",
    "shows_piston_force",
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


def design_gain_margin(controller: ControllerMeta | None) -> float:
    """The ``controller`` record's ``design_gain_margin``, the small-signal gain margin
    the law was designed for (docs/raw-format.md); NaN without a record, without the
    key or for a value that is not a number."""
    text = "" if controller is None else controller.extra.get("design_gain_margin", "")
    try:
        return float(text) if text else math.nan
    except ValueError:
        return math.nan


def shows_piston_force(trial: Trial, day_trials: Sequence[Trial]) -> bool:
    """Whether the trial's control force is reported as the piston's ``k_h x_a``: a
    trial with a ``controller`` record under the paper's command formulation; a trial
    without one (uncontrolled, identification: the actuator locked) when every
    ``controller`` record of the day (``day_trials``) is under the paper's, so that its
    rows are compared with the controlled trials' on one force."""
    if trial.controller is not None:
        return command_formulation(trial.controller) == PAPER_FORMULATION
    formulations = {command_formulation(t.controller) for t in day_trials if t.controller}
    return formulations == {PAPER_FORMULATION}


def trial_law(trial: Trial) -> ControlLaw:
    """The trial's law, rebuilt from its ``controller`` record; ``ValueError`` without
    one."""
    if trial.controller is None:
        raise ValueError(f"{trial.stem}: a controlled trial without controller metadata")
    return controller_law(trial.controller)


#: Where each velocity-chain parameter came from (:func:`velocity_chain_sources`).
CHAIN_FROM_CONFIG, CHAIN_FROM_RECORD, CHAIN_ASSUMED = "config", "record", "assumed"
CHAIN_IDENTIFIED = "identified"


def recorded_velocity_chain(trial: Trial) -> VelocityChain | None:
    """The chain the ``floor1_vel`` channel metadata state (None unless all three keys
    are there)."""
    ch = trial.channels.get(VELOCITY_CHAIN_TOPIC)
    rec = dict(ch.info.extra) if ch is not None else {}
    keys = ("chain_lowpass_hz", "chain_lowpass_order", "differentiator_hz")
    if not all(k in rec for k in keys):
        return None
    return VelocityChain(float(rec[keys[0]]), int(float(rec[keys[1]])), float(rec[keys[2]]))


def velocity_chain_sources(
    trial: Trial,
    config: ResimulateConfig | None = None,
    identified: VelocityChainEstimate | None = None,
) -> tuple[VelocityChain, dict[str, str]]:
    """The analog velocity chain the trial's controller read through and, per parameter
    (``lowpass_hz``, ``lowpass_order``, ``differentiator_hz``), where it came from: the
    config's value (:data:`CHAIN_FROM_CONFIG`), else the chain identified from the day's
    data (``identified``, :data:`CHAIN_IDENTIFIED`), else the ``floor1_vel`` channel
    metadata (:data:`CHAIN_FROM_RECORD`), else :data:`DEFAULT_VELOCITY_CHAIN`
    (:data:`CHAIN_ASSUMED`: loop health flags it, ``velocity_chain_assumed``)."""
    cfg = config or ResimulateConfig()
    ch = trial.channels.get(VELOCITY_CHAIN_TOPIC)
    recorded = dict(ch.info.extra) if ch is not None else {}
    sources: dict[str, str] = {}
    ident = {} if identified is None else {
        "chain_lowpass_hz": identified.lowpass_hz,
        "chain_lowpass_order": identified.lowpass_order,
        "differentiator_hz": identified.differentiator_hz,
    }  # fmt: skip

    def pick(name: str, cfg_value: float | None, key: str, default: float) -> float:
        if cfg_value is not None:
            sources[name] = CHAIN_FROM_CONFIG
            return float(cfg_value)
        if key in ident:
            sources[name] = CHAIN_IDENTIFIED
            return float(ident[key])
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


def velocity_chain(
    trial: Trial,
    config: ResimulateConfig | None = None,
    identified: VelocityChainEstimate | None = None,
) -> VelocityChain:
    """The analog velocity chain the trial's controller read through: per parameter
    the config's value, else the identified chain, else the ``floor1_vel`` channel
    metadata, else :data:`DEFAULT_VELOCITY_CHAIN` (module docstring;
    :func:`velocity_chain_sources` says which)."""
    return velocity_chain_sources(trial, config, identified)[0]


#: ``controller_record`` when the recorded gains (``gain_K``, or ``switching_row``
#: against ``/controller/switching``) reproduce the recorded output only scaled by a
#: factor further than this from 1 (least squares over the response). Measured on the
#: clean committed (frame) and shear days: 0.9975-0.9978 (LQR), 0.995-0.996 (the
#: switching function); the noise of the DAQ's channels against the controller's own
#: readings biases it below 1 by their noise-to-signal power.
GAIN_SCALE_TOL = 0.05
#: ... or when the scaled prediction leaves an RMS residual above this fraction of the
#: recorded output's RMS (measured: 0.071-0.073 LQR, 0.085-0.099 switching function:
#: the DAQ's noise, its anti-alias lag and the instants between the devices' samples).
RESIDUAL_TOL = 0.3
#: ... or when the recorded law (``alpha``, ``order``, ``u_max_kN``) applied to the
#: recorded switching function misses ``/controller/force_cmd`` by more than this
#: fraction of ``u_max`` (the topic's resolution: single-precision samples, measured
#: 6.4e-8 of ``u_max``).
LAW_ERROR_TOL = 1e-4

#: The pre-start samples that fix a channel's zero must be at least this many.
_MIN_QUIET_SAMPLES = 10


def _zeroed(trial: Trial, name: str) -> np.ndarray | None:
    """DAQ channel ``name`` on the DAQ base, its quiet pre-start mean removed."""
    v = trial.daq.get(name)
    if v is None:
        return None
    v = np.asarray(v, dtype=float)
    pre = (trial.t_s < 0) & np.isfinite(v)
    return v - float(np.mean(v[pre])) if np.count_nonzero(pre) >= _MIN_QUIET_SAMPLES else v


def recorded_controller_inputs(trial: Trial, t_s: np.ndarray) -> np.ndarray | None:
    """What the controller reads (docs/raw-format.md), as the DAQ recorded it, at the
    instants ``t_s``: ``z = [x_1..x_n (m), x'_1..x'_n (m/s)]``, each floor's
    displacement transducer minus the base's and the analog velocity channels, their
    pre-start zeros removed, linearly interpolated; one row an instant (NaN where the
    DAQ has no sample). None when a channel is missing."""
    n = trial.rig.n_stories
    base = _zeroed(trial, "base_disp")
    cols: list[np.ndarray] = []
    for name in [f"floor{i}_disp" for i in range(1, n + 1)]:
        x = _zeroed(trial, name)
        if x is None or base is None:
            return None
        cols.append(x - base)
    for name in [f"floor{i}_vel" for i in range(1, n + 1)]:
        v = _zeroed(trial, name)
        if v is None:
            return None
        cols.append(v)
    return np.column_stack([np.interp(t_s, trial.t_s, c, left=np.nan, right=np.nan) for c in cols])


def _scale_fit(recorded: np.ndarray, predicted: np.ndarray) -> tuple[float, float]:
    """``(a, r)``: the least-squares ``recorded ~ a predicted`` and its RMS residual
    over the recorded RMS."""
    a = float(recorded @ predicted) / float(predicted @ predicted)
    r = float(np.sqrt(np.mean((recorded - a * predicted) ** 2) / np.mean(recorded**2)))
    return a, r


def _fit_flag(what: str, topic: str, a: float, r: float, n: int) -> QualityFlag | None:
    """The flag of a gains fit beyond :data:`GAIN_SCALE_TOL` or :data:`RESIDUAL_TOL`."""
    if abs(a - 1.0) <= GAIN_SCALE_TOL and r <= RESIDUAL_TOL:
        return None
    return QualityFlag(
        FlagKind.CONTROLLER_RECORD,
        topic,
        count=n,
        detail=f"the recorded {what}, on the controller's recorded inputs, reproduce {topic} "
        f"only as {a:.3f} x the prediction (limit 1 +- {GAIN_SCALE_TOL:g}) with an RMS "
        f"residual of {100 * r:.1f} % (limit {100 * RESIDUAL_TOL:g} %): the record's "
        f"{what} are not the controller's",
        values=(("gain_scale", a), ("residual_fraction", r)),
    )


def _law_flag(law: ControlLaw, v: np.ndarray, u: np.ndarray, u_max_N: float) -> QualityFlag | None:
    """The recorded law applied to the recorded switching function against the command."""
    unit = dataclasses.replace(law, b=np.ones(1))  # type: ignore[type-var]
    err = float(np.max(np.abs(unit.force(v[:, None]) - u))) / u_max_N
    if err <= LAW_ERROR_TOL:
        return None
    return QualityFlag(
        FlagKind.CONTROLLER_RECORD,
        FORCE_CMD_TOPIC,
        count=int(v.size),
        detail=f"the recorded law ({law.name}, alpha, order, u_max) on {SWITCHING_TOPIC} "
        f"misses {FORCE_CMD_TOPIC} by up to {err:.3g} u_max (limit {LAW_ERROR_TOL:g}): "
        "the record's alpha or law is not the controller's",
        values=(("law_error_fraction", err),),
    )


def controller_record_flags(trial: Trial) -> tuple[QualityFlag, ...]:
    """The ``controller`` record checked against what the controller did: its law,
    re-evaluated on the controller's recorded inputs (:func:`recorded_controller_inputs`
    at the controller's own instants, after the start), must reproduce
    ``/controller/force_cmd`` (and ``switching_row`` the ``/controller/switching``
    topic); otherwise a ``controller_record`` flag naming the gains or the law/alpha,
    with its numbers (:data:`GAIN_SCALE_TOL`, :data:`RESIDUAL_TOL`,
    :data:`LAW_ERROR_TOL`). Nothing to check (no controller, no command topic, a
    motion channel missing) gives no flag here (``missing_topic`` says what is missing)."""
    c = trial.controller
    cmd = trial.channels.get(FORCE_CMD_TOPIC)
    if c is None or c.law == "none" or cmd is None or cmd.t_s.size == 0:
        return ()
    try:
        law = controller_law(c)
    except ValueError as exc:
        return (QualityFlag(FlagKind.CONTROLLER_RECORD, FORCE_CMD_TOPIC, detail=str(exc)),)
    t = np.asarray(cmd.t_s, dtype=float)
    u = np.asarray(cmd.values_si, dtype=float)
    z = recorded_controller_inputs(trial, t)
    if z is None:
        return ()
    ok = (t >= 0) & np.isfinite(u) & np.all(np.isfinite(z), axis=1)
    if not np.any(u[ok] != 0):
        return ()
    sw = trial.channels.get(SWITCHING_TOPIC)
    if isinstance(law, LinearFeedback) or sw is None or sw.t_s.size != t.size:
        pred = np.asarray(law.force(z), dtype=float)
        m = ok & (np.abs(u) < 0.999 * law.u_max_N) & (pred != 0)
        if not m.any():
            return ()
        what = "gains" if isinstance(law, LinearFeedback) else "law and gains"
        flag = _fit_flag(what, FORCE_CMD_TOPIC, *_scale_fit(u[m], pred[m]), int(m.sum()))
        return (flag,) if flag is not None else ()
    v = np.asarray(sw.values_si, dtype=float)
    b = np.asarray(c.switching_row, dtype=float)
    m = ok & np.isfinite(v)
    flags = [
        _fit_flag("switching_row", SWITCHING_TOPIC, *_scale_fit(v[m], z[m] @ b), int(m.sum())),
        _law_flag(law, v[m], u[m], law.u_max_N),
    ]
    return tuple(f for f in flags if f is not None)
