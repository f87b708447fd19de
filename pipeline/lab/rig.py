r"""The virtual lab's true rig: the nominal rig perturbed as a real one differs from its
drawings, plus the actuator, the shaking table and the analog velocity chain.

Everything here is the *truth*: the processing stages never see it (they get the
nominal values of the ``rig`` metadata record and must identify the rest from the
logs). :func:`perturbed_rig` draws one seeded rig: the frame a shear building with
perturbed story stiffnesses and classical damping as tested, the tendons
``n k_c cos^2(theta)``, the actuator :math:`x_a = g\,e^{-s\tau} / (1 + s/\omega_a)\,
x_{cmd}` (its catalogue values :data:`pipeline.lab.design.CATALOGUE_ACTUATOR`), the
table's acceleration a second-order response to its drive, and the analog velocity
chain (:func:`pipeline.physics.simulate.analog_velocity_filter`). The ranges, the
drawn values and the reasons for them are in docs/virtual-lab.md ("Imperfections,
their values, and why").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.lab.table import (
    TABLE_DAMPING_RATIO_RANGE,
    TABLE_GAIN_RANGE,
    TABLE_NATURAL_HZ_RANGE,
    StrokeError,
    TableDynamics,
)
from pipeline.physics.simulate import ActuatorDynamics, VelocityChain
from pipeline.physics.structure import NOMINAL_RIG, RigParameters, StructuralModel, Tendons

__all__ = [
    "PHYSICS_RATE_HZ",
    "RigPerturbation",
    "StrokeError",
    "TableDynamics",
    "TrueRig",
    "VelocityChain",
    "perturbed_rig",
]

#: The common physics grid of the virtual lab: 4 kHz, an integer number of ns a step.
PHYSICS_RATE_HZ = 4000.0


@dataclass(frozen=True)
class RigPerturbation:
    """How far the true rig may be from nominal (the ranges of :func:`perturbed_rig`)."""

    story_stiffness_rel: float = 0.03
    tendon_stiffness_rel: float = 0.03
    damping_ratio_range: tuple[float, float] = (0.006, 0.010)
    actuator_bandwidth_hz: tuple[float, float] = (55.0, 65.0)
    actuator_delay_s: tuple[float, float] = (0.0015, 0.0025)
    actuator_gain: tuple[float, float] = (1.02, 1.04)
    table_natural_hz: tuple[float, float] = TABLE_NATURAL_HZ_RANGE
    table_damping_ratio: tuple[float, float] = TABLE_DAMPING_RATIO_RANGE
    table_gain: tuple[float, float] = TABLE_GAIN_RANGE


@dataclass(frozen=True)
class TrueRig:
    """The true rig of a virtual lab day.

    ``structure`` holds the true masses (the weighed ones), frame story stiffnesses,
    tendons and modal damping ratios as tested; ``nominal`` is what the lab believes
    (written in the ``rig`` record).
    """

    structure: RigParameters
    actuator: ActuatorDynamics
    table: TableDynamics
    velocity_chain: VelocityChain
    nominal: RigParameters = field(default=NOMINAL_RIG)
    rig_seed: int | None = None

    def frame_model(self) -> StructuralModel:
        """The true frame alone (force on the control floor)."""
        return self.structure.frame_model()

    def tested_model(self) -> StructuralModel:
        """The true structure as tested (tendons attached, actuator locked)."""
        return self.structure.tested_model()

    @property
    def tendon_horizontal_stiffness_N_per_m(self) -> float:
        """True k_h = n k_c cos^2(theta)."""
        return self.structure.tendons.horizontal_stiffness_N_per_m

    @property
    def nominal_tendon_horizontal_stiffness_N_per_m(self) -> float:
        """Nominal k_h, the one the controller divides by."""
        return self.nominal.tendons.horizontal_stiffness_N_per_m

    def truth_dict(self) -> dict[str, object]:
        """The rig part of ``truth/rig.toml`` (SI units, plain types)."""
        s = self.structure
        tested = self.tested_model()
        modal = tested.modal()
        frame_modal = self.frame_model().modal()
        return {
            "rig_seed": -1 if self.rig_seed is None else int(self.rig_seed),
            "structure": {
                "n_stories": s.n_stories,
                "masses_kg": [float(m) for m in s.masses_kg],
                "frame_story_stiffness_N_per_m": [
                    float(k) for k in s.frame_story_stiffness_N_per_m
                ],
                "tested_story_stiffness_N_per_m": [
                    float(k) for k in s.tested_story_stiffness_N_per_m
                ],
                "control_floor": s.tendons.control_floor,
                "damping_ratios": [float(z) for z in s.damping_ratios_tested],
                "damping_C_N_s_per_m": [[float(c) for c in row] for row in s.damping_matrix],
                "frequencies_hz": [float(f) for f in modal.frequencies_hz],
                "frame_frequencies_hz": [float(f) for f in frame_modal.frequencies_hz],
                "frame_damping_ratios": [float(z) for z in frame_modal.damping_ratios],
                "mode_shapes": [[float(v) for v in row] for row in modal.shapes],
            },
            "tendons": {
                "n_tendons": s.tendons.n_tendons,
                "angle_deg": float(s.tendons.angle_deg),
                "stiffness_N_per_m": float(s.tendons.stiffness_N_per_m),
                "horizontal_stiffness_N_per_m": float(self.tendon_horizontal_stiffness_N_per_m),
                "nominal_horizontal_stiffness_N_per_m": float(
                    self.nominal_tendon_horizontal_stiffness_N_per_m
                ),
            },
            "actuator": {
                "bandwidth_hz": float(self.actuator.bandwidth_hz or math.inf),
                "delay_s": float(self.actuator.delay_s),
                "gain": float(self.actuator.gain),
            },
            "table": {
                "natural_hz": self.table.natural_hz,
                "damping_ratio": self.table.damping_ratio,
                "gain": self.table.gain,
                "rate_hz": self.table.rate_hz,
            },
            "velocity_chain": {
                "lowpass_hz": self.velocity_chain.lowpass_hz,
                "lowpass_order": self.velocity_chain.lowpass_order,
                "differentiator_hz": self.velocity_chain.differentiator_hz,
            },
        }


def _uniform(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi))


def perturbed_rig(
    rig_seed: int | None,
    *,
    nominal: RigParameters = NOMINAL_RIG,
    perturbation: RigPerturbation | None = None,
    table_rate_hz: float = 250.0,
    velocity_chain: VelocityChain | None = None,
    physics_rate_hz: float = PHYSICS_RATE_HZ,
) -> TrueRig:
    """Draw the true rig from ``nominal`` with a seeded generator.

    ``rig_seed=None`` gives the nominal structure with the nominal-centre actuator and
    table (no random draw): a reference for checks. The masses are always the
    nominal (weighed) ones. The actuator delay is rounded to the physics step
    (``physics_rate_hz``, 4 kHz by default; the simulator applies it on that grid), so
    the truth is exactly what acts.
    """
    p = perturbation or RigPerturbation()
    chain = velocity_chain or VelocityChain()
    if rig_seed is None:
        mid = lambda r: 0.5 * (r[0] + r[1])  # noqa: E731
        structure = replace(
            nominal, damping_ratios_tested=(mid(p.damping_ratio_range),) * nominal.n_stories
        )
        bw, delay, gain = (
            mid(p.actuator_bandwidth_hz),
            mid(p.actuator_delay_s),
            mid(p.actuator_gain),
        )
        table = TableDynamics(
            mid(p.table_natural_hz), mid(p.table_damping_ratio), mid(p.table_gain), table_rate_hz
        )
    else:
        rng = np.random.default_rng(np.random.SeedSequence([int(rig_seed), 0x716]))
        n = nominal.n_stories
        k = np.asarray(nominal.frame_story_stiffness_N_per_m) * (
            1.0 + rng.uniform(-p.story_stiffness_rel, p.story_stiffness_rel, n)
        )
        kc = nominal.tendons.stiffness_N_per_m * (
            1.0 + rng.uniform(-p.tendon_stiffness_rel, p.tendon_stiffness_rel)
        )
        zeta = rng.uniform(*p.damping_ratio_range, n)
        tendons = Tendons(
            n_tendons=nominal.tendons.n_tendons,
            angle_deg=nominal.tendons.angle_deg,
            stiffness_N_per_m=float(kc),
            control_floor=nominal.tendons.control_floor,
        )
        structure = RigParameters(
            masses_kg=tuple(float(m) for m in nominal.masses_kg),
            frame_story_stiffness_N_per_m=tuple(float(x) for x in k),
            tendons=tendons,
            damping_ratios_tested=tuple(float(z) for z in zeta),
            story_height_m=nominal.story_height_m,
        )
        bw = _uniform(rng, p.actuator_bandwidth_hz)
        delay = _uniform(rng, p.actuator_delay_s)
        gain = _uniform(rng, p.actuator_gain)
        table = TableDynamics(
            natural_hz=_uniform(rng, p.table_natural_hz),
            damping_ratio=_uniform(rng, p.table_damping_ratio),
            gain=_uniform(rng, p.table_gain),
            rate_hz=table_rate_hz,
        )
    delay = round(delay * physics_rate_hz) / physics_rate_hz
    return TrueRig(
        structure=structure,
        actuator=ActuatorDynamics(bandwidth_hz=bw, delay_s=delay, gain=gain),
        table=table,
        velocity_chain=chain,
        nominal=nominal,
        rig_seed=None if rig_seed is None else int(rig_seed),
    )
