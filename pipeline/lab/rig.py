r"""The virtual lab's true rig: the nominal rig perturbed as a real one differs from its
drawings, plus the actuator, the shaking table and the analog velocity chain.

Everything here is the *truth*: the processing stages never see it (they get the
nominal values of the ``rig`` metadata record and must identify the rest from the
logs). :func:`perturbed_rig` draws one seeded rig; the values and the reasons for them
are in ``docs/virtual-lab.md``.

Models
------
* Frame: shear building, the weighed masses, story stiffnesses nominal x (1 + e_i),
  e_i uniform in +-3 %; classical (modal) damping with ratios uniform in 0.6-1.0 %
  for the structure as tested (tendons attached, actuator locked).
* Tendons: n k_c cos^2(theta), k_c nominal x (1 + e), e uniform in +-3 %.
* Actuator (servo-hydraulic, displacement controlled): piston displacement
  :math:`x_a = g\,e^{-s\tau} / (1 + s/\omega_a)\, x_{cmd}`, bandwidth 55-65 Hz, pure
  delay 1.5-2.5 ms (rounded to the physics step), gain about 1.03 (the force overshoot
  of the paper's experiments); its catalogue values are
  :data:`pipeline.lab.design.CATALOGUE_ACTUATOR`.
* Table: its acceleration tracks the drive through
  :math:`g_t \omega_t^2 / (s^2 + 2\zeta_t\omega_t s + \omega_t^2)`, about 35 Hz,
  damping about 0.7, gain about 0.98; velocity and displacement are its integrals.
* Analog velocity chain (what the controller reads as velocity): Butterworth low-pass
  then band-limited differentiator, :func:`pipeline.physics.simulate.analog_velocity_filter`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numba
import numpy as np

from pipeline.physics.discretise import discretise
from pipeline.physics.simulate import ActuatorDynamics, VelocityChain
from pipeline.physics.structure import NOMINAL_RIG, RigParameters, StructuralModel, Tendons

__all__ = [
    "PHYSICS_RATE_HZ",
    "PHYSICS_STEP_NS",
    "RigPerturbation",
    "StrokeError",
    "TableDynamics",
    "TrueRig",
    "VelocityChain",
    "perturbed_rig",
]

#: The common physics grid of the virtual lab: 4 kHz, an integer number of ns a step.
PHYSICS_RATE_HZ = 4000.0
PHYSICS_STEP_NS = 250_000


@dataclass(frozen=True)
class TableDynamics:
    r"""The shaking table: a displacement-controlled servo-hydraulic table.

    The table controller turns its drive (the high-passed acceleration target, held
    between its samples: zero-order hold at ``rate_hz``) into a displacement reference
    :math:`d_{ref}`, its exact double integral, and the table's displacement tracks it:
    :math:`d(s) = g\,\omega^2 / (s^2 + 2\zeta\omega s + \omega^2)\; d_{ref}(s)`,
    :math:`\omega = 2\pi f`; so its acceleration is the same transfer of the drive.
    The drive's compensation (:func:`pipeline.lab.trial.compensate_drive`) makes the
    reference start and end at rest; ``stroke_m`` is the actuator's stroke (+-): a
    trial whose table displacement would exceed it is refused at generation
    (:class:`StrokeError`), so the table never reaches its end stops.
    """

    natural_hz: float = 35.0
    damping_ratio: float = 0.7
    gain: float = 0.98
    rate_hz: float = 250.0
    stroke_m: float = 0.125

    def __post_init__(self) -> None:
        for name in ("natural_hz", "damping_ratio", "gain", "rate_hz", "stroke_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"table {name} must be finite and > 0, got {v!r}")

    def state_space(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` of ``s = [d, v, a, a']`` (table displacement, velocity,
        acceleration and its rate) driven by the drive acceleration (m/s^2)."""
        w = 2.0 * math.pi * self.natural_hz
        A = np.zeros((4, 4))
        A[0, 1] = 1.0
        A[1, 2] = 1.0
        A[2, 3] = 1.0
        A[3, 2] = -w * w
        A[3, 3] = -2.0 * self.damping_ratio * w
        b = np.array([0.0, 0.0, 0.0, self.gain * w * w])
        return A, b

    def respond(self, drive_m_s2: np.ndarray, h_s: float) -> np.ndarray:
        """Table motion on a grid of step ``h_s`` for a drive that is constant over each
        step (exact zero-order-hold discretization).

        Returns ``(N, 3)``: displacement (m), velocity (m/s), acceleration (m/s^2) at
        the grid instants; sample ``k`` is the state at ``t_k`` with the drive
        ``drive[k]`` acting on ``[t_k, t_{k+1})``; the state at t_0 is rest.
        """
        A, b = self.state_space()
        d = discretise(A, h_s, zoh=b)
        Phi, g = d.transition, d.zoh_gain
        drive = np.ascontiguousarray(drive_m_s2, dtype=float)
        states = np.empty((drive.size, 4))
        _run_lti(Phi, g, drive, states)
        return states[:, :3].copy()

    def check_stroke(self, displacement_m: np.ndarray) -> None:
        """Raise :class:`StrokeError` if the table displacement leaves ``+-stroke_m``."""
        needed_m = float(np.max(np.abs(displacement_m), initial=0.0))
        if needed_m > self.stroke_m:
            raise StrokeError(needed_m, self.stroke_m)


class StrokeError(ValueError):
    """A table drive that needs more than the table's stroke."""

    def __init__(self, needed_m: float, available_m: float, *, trial: str | None = None,
                 excitation: str | None = None) -> None:  # fmt: skip
        self.needed_m = needed_m
        self.available_m = available_m
        where = "" if trial is None else f"trial {trial!r}"
        if excitation is not None:
            where += f" (excitation {excitation!r})"
        super().__init__(
            (f"{where}: " if where else "")
            + f"the table drive needs a stroke of +-{needed_m * 1e3:.1f} mm, the table has "
            f"+-{available_m * 1e3:.1f} mm (table stroke_m); lower the excitation's "
            "amplitude or its low-frequency content"
        )


@numba.njit(cache=True)
def _run_lti(Phi, g, u, out):  # pragma: no cover - compiled
    """``out[0] = 0``; ``out[k+1] = Phi out[k] + g u[k]``."""
    ns = Phi.shape[0]
    s = np.zeros(ns)
    snew = np.zeros(ns)
    for k in range(u.shape[0]):
        for m in range(ns):
            out[k, m] = s[m]
        for m in range(ns):
            acc = g[m] * u[k]
            for r in range(ns):
                acc += Phi[m, r] * s[r]
            snew[m] = acc
        for m in range(ns):
            s[m] = snew[m]


@dataclass(frozen=True)
class RigPerturbation:
    """How far the true rig may be from nominal (the ranges of :func:`perturbed_rig`)."""

    story_stiffness_rel: float = 0.03
    tendon_stiffness_rel: float = 0.03
    damping_ratio_range: tuple[float, float] = (0.006, 0.010)
    actuator_bandwidth_hz: tuple[float, float] = (55.0, 65.0)
    actuator_delay_s: tuple[float, float] = (0.0015, 0.0025)
    actuator_gain: tuple[float, float] = (1.02, 1.04)
    table_natural_hz: tuple[float, float] = (32.0, 38.0)
    table_damping_ratio: tuple[float, float] = (0.65, 0.75)
    table_gain: tuple[float, float] = (0.97, 0.99)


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
