r"""The virtual lab's frame rig (``[rig] kind = "frame"``): a rig outside the pipeline's
model class, written independently of the pipeline's models.

It imports nothing of ``pipeline.physics.simulate``, ``models``, ``structure``, ``loop``
nor ``pipeline.identify`` (``tests/unit/test_architecture.py`` checks it); the lab's
sensors, table, DAQ and writer are shared with the shear rig
(:mod:`pipeline.lab.recording`). ``docs/virtual-lab.md`` ("The frame rig") has the values
and the reasons.

Models
------
* Frame: a plane frame of one bay, two column lines, Euler-Bernoulli columns and beams
  with the joints' rotations as degrees of freedom, axially rigid members (a floor moves
  as one), statically condensed to the floors' lateral displacements
  (:func:`condensed_lateral_stiffness`): the stiffness matrix is full, floors that are
  not adjacent are coupled through the beams. The columns are sized so that the frame's
  natural frequencies with the weighed masses are those of the drawing (the rig record's
  shear frame, its story stiffnesses perturbed +-3 % as the shear rig's are), the beams
  so that the largest coupling between non-adjacent floors is 3.5-4.5 % of the mean
  story stiffness (:func:`size_frame`).
* Masses: the dynamic masses are 2-3 % above the weighed ones in the rig record
  (connections, sensors, cables, the tendon assembly, a share of the columns).
* Damping: Rayleigh damping of the frame alone (ratios 0.6-1.0 % at its first and last
  modes) plus a local dashpot from the control floor to the table (the tendon assembly
  and its guides) adding 0.2-0.4 % to the first mode: non-classical.
* Tendons: ``n k_c cos^2(theta)``, ``k_c`` nominal x (1 + e), e in +-3 %.
* Actuator: :class:`pipeline.lab.servo.ServoHydraulic`.
* Accelerometers: 1/f (pink) noise beside the white noise of their sensor spec.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg as sla
import scipy.optimize as opt
import scipy.signal as sig

from pipeline.lab.servo import ServoHydraulic
from pipeline.lab.table import (
    TABLE_DAMPING_RATIO_RANGE,
    TABLE_GAIN_RANGE,
    TABLE_NATURAL_HZ_RANGE,
    TableDynamics,
)

__all__ = [
    "FREQUENCY_TOLERANCE",
    "ComplexModes",
    "FrameMembers",
    "FramePerturbation",
    "FrameRig",
    "VelocityChainFilters",
    "complex_modes",
    "condensed_lateral_stiffness",
    "draw_frame_rig",
    "equivalent_story_stiffness",
    "nonadjacent_coupling",
    "second_order_state_matrix",
    "size_frame",
]

#: Column lines of the plane frame (one bay).
_COLUMN_LINES = 2
#: How far (relative) the sized frame's natural frequencies may lie from the drawing's
#: (:func:`size_frame`). Three stories match exactly (1e-9); the five-story nominal rig
#: with the drawn 3.5-4.5 % coupling comes within 1.6-2.4 % and no closer (flexible
#: beams spread the frequencies wider than a shear building's), so 3 %: the spread of
#: the drawing's own story stiffnesses (+-3 %, +-1.5 % in frequency) twice over. The
#: truth holds the frame's own frequencies, whatever the drawing's.
FREQUENCY_TOLERANCE = 0.03


# ------------------------------------------------------------------------- the frame


def _column_element(EI: float, h: float) -> np.ndarray:
    """Euler-Bernoulli bending stiffness on ``[u_bottom, theta_bottom, u_top, theta_top]``."""
    return (EI / h**3) * np.array([
        [12.0, 6.0 * h, -12.0, 6.0 * h],
        [6.0 * h, 4.0 * h * h, -6.0 * h, 2.0 * h * h],
        [-12.0, -6.0 * h, 12.0, -6.0 * h],
        [6.0 * h, 2.0 * h * h, -6.0 * h, 4.0 * h * h],
    ])  # fmt: skip


def _assembled(column_EI: np.ndarray, beam_EI: np.ndarray, h: float, bay: float) -> np.ndarray:
    """The frame's stiffness on ``[u_1..u_n, theta_(1,1), theta_(1,2), .., theta_(n,2)]``
    (floor lateral displacements, then each floor's joint rotations, column line by
    line); the base is fixed."""
    n = column_EI.size
    K = np.zeros((3 * n, 3 * n))

    def rot(floor: int, line: int) -> int:  # floor 1..n
        return n + _COLUMN_LINES * (floor - 1) + line

    for story in range(1, n + 1):
        ke = _column_element(float(column_EI[story - 1]), h)
        for line in range(_COLUMN_LINES):
            dofs = [story - 2 if story > 1 else -1, rot(story - 1, line) if story > 1 else -1,
                    story - 1, rot(story, line)]  # fmt: skip
            for a, da in enumerate(dofs):
                for b, db in enumerate(dofs):
                    if da >= 0 and db >= 0:
                        K[da, db] += ke[a, b]
    for floor in range(1, n + 1):
        kb = float(beam_EI[floor - 1]) / bay
        i, j = rot(floor, 0), rot(floor, 1)
        K[i, i] += 4.0 * kb
        K[j, j] += 4.0 * kb
        K[i, j] += 2.0 * kb
        K[j, i] += 2.0 * kb
    return K


def condensed_lateral_stiffness(
    column_EI_N_m2: Sequence[float], beam_EI_N_m2: Sequence[float], *, story_height_m: float,
    bay_width_m: float, rigid_beams: bool = False,
) -> np.ndarray:  # fmt: skip
    r"""The frame's lateral stiffness (N/m) on the floors' displacements, floor 1 first.

    ``column_EI_N_m2[i]`` is the bending stiffness of each of the two columns of story
    ``i + 1``, ``beam_EI_N_m2[i]`` the beam's at floor ``i + 1``. The joint rotations are
    condensed out: :math:`K = K_{uu} - K_{u\theta} K_{\theta\theta}^{-1} K_{\theta u}`.
    ``rigid_beams``: the rotations held at zero instead (a shear building, story
    stiffness ``2 x 12 EI / h^3``).
    """
    col = np.asarray(column_EI_N_m2, float)
    beam = np.asarray(beam_EI_N_m2, float)
    if col.ndim != 1 or col.size == 0 or col.shape != beam.shape:
        raise ValueError("column_EI_N_m2 and beam_EI_N_m2 need one entry per story each")
    if not (np.all(col > 0) and np.all(beam > 0) and story_height_m > 0 and bay_width_m > 0):
        raise ValueError("member stiffnesses, story height and bay width must be > 0")
    n = col.size
    K = _assembled(col, beam, float(story_height_m), float(bay_width_m))
    Kuu, Kut, Ktt = K[:n, :n], K[:n, n:], K[n:, n:]
    Kc = Kuu if rigid_beams else Kuu - Kut @ np.linalg.solve(Ktt, Kut.T)
    return 0.5 * (Kc + Kc.T)


def nonadjacent_coupling(
    K: np.ndarray, story_stiffness_N_per_m: Sequence[float] | np.ndarray
) -> float:
    """The largest coupling between floors that are not adjacent, ``|K_ij|`` for
    ``|i - j| >= 2``, over the mean story stiffness (0 below three stories)."""
    n = K.shape[0]
    far = [abs(K[i, j]) for i in range(n) for j in range(n) if abs(i - j) >= 2]
    return max(far, default=0.0) / float(np.mean(story_stiffness_N_per_m))


def _natural_rad_s(K: np.ndarray, masses_kg: np.ndarray) -> np.ndarray:
    return np.sqrt(sla.eigh(K, np.diag(masses_kg), eigvals_only=True))


@dataclass(frozen=True)
class FrameMembers:
    """The frame's members: each column's EI per story, the beam's EI per floor, the
    story height and the bay width; ``beam_column_ratio`` is ``(EI_b / L) / (EI_c / h)``
    (beam over the column below)."""

    column_EI_N_m2: tuple[float, ...]
    beam_EI_N_m2: tuple[float, ...]
    story_height_m: float
    bay_width_m: float
    beam_column_ratio: float

    def stiffness(self) -> np.ndarray:
        return condensed_lateral_stiffness(
            self.column_EI_N_m2, self.beam_EI_N_m2, story_height_m=self.story_height_m,
            bay_width_m=self.bay_width_m,
        )  # fmt: skip


def _members(col: np.ndarray, ratio: float, h: float, bay: float) -> FrameMembers:
    return FrameMembers(
        column_EI_N_m2=tuple(float(c) for c in col),
        beam_EI_N_m2=tuple(float(ratio * c * bay / h) for c in col),
        story_height_m=h, bay_width_m=bay, beam_column_ratio=float(ratio),
    )  # fmt: skip


def size_frame(
    masses_kg: Sequence[float] | np.ndarray,
    story_stiffness_N_per_m: Sequence[float] | np.ndarray, *, coupling: float,
    story_height_m: float, bay_width_m: float = 1.5, ratio_if_no_coupling: float = 3.0,
    frequency_tolerance: float = FREQUENCY_TOLERANCE,
) -> FrameMembers:  # fmt: skip
    """Members whose frame has the natural frequencies of the shear drawing (columns of
    story stiffness ``story_stiffness_N_per_m``, rigid beams) with ``masses_kg``, and a
    largest non-adjacent coupling of ``coupling`` (:func:`nonadjacent_coupling`; below
    three stories the beams are ``ratio_if_no_coupling`` times the columns).

    The columns fit the drawing's frequencies in least squares (of their logarithms);
    the fit is accepted when every frequency is within ``frequency_tolerance``
    (relative) of the drawing's. A frame of three stories matches them exactly; one of
    five with beams flexible enough for 3.5-4.5 % coupling cannot have a shear
    building's frequency spacing (its first mode comes out 1-2.5 % low, its top mode
    1-2 % high: :data:`FREQUENCY_TOLERANCE`)."""
    m = np.asarray(masses_kg, float)
    k = np.asarray(story_stiffness_N_per_m, float)
    h, bay = float(story_height_m), float(bay_width_m)
    drawing_EI = k * h**3 / (12.0 * _COLUMN_LINES)
    target = _natural_rad_s(
        condensed_lateral_stiffness(drawing_EI, drawing_EI, story_height_m=h, bay_width_m=bay,
                                    rigid_beams=True), m)  # fmt: skip

    def fit(ratio: float) -> FrameMembers | None:
        """The members with beams ``ratio`` times the columns; None if no column sizes
        give the drawing's frequencies (beams too flexible for its frequency ratios)."""

        def resid(log_scale: np.ndarray) -> np.ndarray:
            K = _members(drawing_EI * np.exp(log_scale), ratio, h, bay).stiffness()
            return np.log(_natural_rad_s(K, m) / target)

        x0 = np.full(k.size, math.log((4.0 + 6.0 * ratio) / (1.0 + 6.0 * ratio)))
        sol = opt.least_squares(resid, x0, xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if np.max(np.abs(sol.fun)) > math.log1p(frequency_tolerance):
            return None
        return _members(drawing_EI * np.exp(sol.x), ratio, h, bay)

    if k.size < 3:
        members = fit(ratio_if_no_coupling)
    else:

        def excess(log_ratio: float) -> float:  # the coupling falls as the beams stiffen
            fitted = fit(math.exp(log_ratio))
            return 1.0 if fitted is None else nonadjacent_coupling(fitted.stiffness(), k) - coupling

        log_ratio = opt.brentq(excess, math.log(0.5), math.log(200.0), xtol=1e-12)
        members = fit(math.exp(log_ratio))
    if members is None or (k.size >= 3 and abs(
            nonadjacent_coupling(members.stiffness(), k) - coupling) > 1e-6):  # fmt: skip
        raise ValueError(
            f"no frame has the drawing's frequencies and a non-adjacent coupling of "
            f"{coupling:.3g} (story stiffnesses {k.tolist()} N/m, masses {m.tolist()} kg)"
        )
    return members


def equivalent_story_stiffness(
    K: np.ndarray, masses_kg: Sequence[float], start_N_per_m: Sequence[float] | np.ndarray, *,
    story_height_m: float = 1.0,
) -> np.ndarray:  # fmt: skip
    """The story stiffnesses of the shear building with ``masses_kg`` that has the natural
    frequencies of ``K`` (the nearest such building to ``start_N_per_m``): what a shear
    model with the true masses would identify from the frequencies alone."""
    m = np.asarray(masses_kg, float)
    k0 = np.asarray(start_N_per_m, float)
    target = _natural_rad_s(K, m)
    h = float(story_height_m)

    def resid(log_k: np.ndarray) -> np.ndarray:
        EI = np.exp(log_k) * h**3 / (12.0 * _COLUMN_LINES)
        shear = condensed_lateral_stiffness(EI, EI, story_height_m=h, bay_width_m=1.0,
                                            rigid_beams=True)  # fmt: skip
        return np.log(_natural_rad_s(shear, m) / target)

    sol = opt.least_squares(resid, np.log(k0), xtol=1e-14, ftol=1e-14, gtol=1e-14)
    if np.max(np.abs(sol.fun)) > 1e-9:
        raise ValueError("no shear building with these masses has the frame's frequencies")
    return np.exp(sol.x)


# ------------------------------------------------------------------------- modes


@dataclass(frozen=True)
class ComplexModes:
    """Complex modes of a damped system: natural frequencies ``|lambda| / 2 pi`` (Hz),
    damping ratios ``-Re(lambda) / |lambda|``, shapes (columns, floor 1 first) scaled to
    1 at the top floor."""

    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    shapes: np.ndarray


def complex_modes(A: np.ndarray, n_floors: int, n_modes: int) -> ComplexModes:
    """The ``n_modes`` lowest oscillating modes of ``s' = A s`` whose first ``n_floors``
    states are the floors' displacements."""
    lam, vec = np.linalg.eig(A)
    keep = lam.imag > 0
    lam, vec = lam[keep], vec[:, keep]
    order = np.argsort(np.abs(lam))[:n_modes]
    lam, vec = lam[order], vec[:n_floors, order]
    wn = np.abs(lam)
    return ComplexModes(frequencies_hz=wn / (2.0 * math.pi), damping_ratios=-lam.real / wn,
                        shapes=vec / vec[-1, :])  # fmt: skip


def second_order_state_matrix(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The state matrix of ``M q'' + C q' + K q = 0`` for the state ``[q, q']``."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])


# ---------------------------------------------------------------- velocity chain


@dataclass(frozen=True)
class VelocityChainFilters:
    """The lab's analog velocity chain (its electronics, known to the lab): a
    Butterworth low-pass, then the band-limited differentiator
    ``s / (1 + s / (2 pi differentiator_hz))``, driven by a floor's displacement."""

    lowpass_hz: float = 50.0
    lowpass_order: int = 2
    differentiator_hz: float = 100.0

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """``(a, b, c, d)``: ``xi' = a xi + b x``, velocity ``c xi + d x``."""
        z, p, k = sig.butter(self.lowpass_order, 2 * math.pi * self.lowpass_hz, analog=True,
                             output="zpk")  # fmt: skip
        wd = 2.0 * math.pi * self.differentiator_hz
        a, b, c, d = sig.zpk2ss(np.append(z, 0.0), np.append(p, -wd), k * wd)
        return a, b.ravel(), c.ravel(), float(np.ravel(d)[0])


# ------------------------------------------------------------------------- the rig


@dataclass(frozen=True)
class FramePerturbation:
    """The frame rig's tolerances: every true value is drawn uniformly in its range."""

    story_stiffness_rel: float = 0.03
    tendon_stiffness_rel: float = 0.03
    nonadjacent_coupling: tuple[float, float] = (0.035, 0.045)
    mass_excess: tuple[float, float] = (0.02, 0.03)
    damping_ratio_range: tuple[float, float] = (0.005, 0.008)
    dashpot_mode1_damping: tuple[float, float] = (0.002, 0.003)
    valve_natural_hz: tuple[float, float] = (150.0, 180.0)
    valve_damping_ratio: tuple[float, float] = (0.65, 0.75)
    servo_crossover_hz: tuple[float, float] = (40.0, 48.0)
    feedback_gain: tuple[float, float] = (0.96, 0.98)
    oil_over_tendons: tuple[float, float] = (7.0, 9.0)
    piston_mass_kg: tuple[float, float] = (3.0, 4.0)
    piston_damping_ratio: tuple[float, float] = (0.2, 0.3)
    command_delay_s: tuple[float, float] = (0.001, 0.0015)
    friction_N: tuple[float, float] = (8.0, 12.0)
    pink_level_g_per_sqrt_hz: tuple[float, float] = (0.07e-3, 0.13e-3)


@dataclass(frozen=True)
class FrameRig:
    """The true frame rig of a virtual-lab day (everything here is truth).

    ``weighed_masses_kg`` are the rig record's; ``masses_kg`` the dynamic ones. The
    damping is Rayleigh (``rayleigh_mass_1_per_s`` M + ``rayleigh_stiffness_s`` K) plus
    ``dashpot_N_s_per_m`` from the control floor to the table. ``pink_level_g_per_sqrt_hz``
    maps each accelerometer to its 1/f noise: one-sided PSD ``level^2 / f`` above
    ``pink_f_min_hz`` (flat below).
    """

    weighed_masses_kg: tuple[float, ...]
    masses_kg: tuple[float, ...]
    members: FrameMembers
    drawing_story_stiffness_N_per_m: tuple[float, ...]
    rayleigh_ratios: tuple[float, float]
    dashpot_N_s_per_m: float
    control_floor: int
    n_tendons: int
    tendon_angle_deg: float
    tendon_stiffness_N_per_m: float
    nominal_tendon_horizontal_stiffness_N_per_m: float
    servo: ServoHydraulic
    table: TableDynamics
    velocity_chain: VelocityChainFilters = field(default_factory=VelocityChainFilters)
    pink_level_g_per_sqrt_hz: tuple[tuple[str, float], ...] = ()
    pink_f_min_hz: float = 0.01
    substeps: int = 4
    rig_seed: int | None = None

    @property
    def n_stories(self) -> int:
        return len(self.masses_kg)

    @property
    def cos_theta(self) -> float:
        return math.cos(math.radians(self.tendon_angle_deg))

    @property
    def tendon_horizontal_stiffness_N_per_m(self) -> float:
        """True k_h = n k_c cos^2(theta)."""
        return self.n_tendons * self.tendon_stiffness_N_per_m * self.cos_theta**2

    @cached_property
    def K(self) -> np.ndarray:
        """The frame's condensed lateral stiffness (N/m), without the tendons."""
        return self.members.stiffness()

    @property
    def M(self) -> np.ndarray:
        return np.diag(self.masses_kg)

    @cached_property
    def rayleigh_coefficients(self) -> tuple[float, float]:
        """``(a, b)`` of ``a M + b K``: the ratios at the frame's first and last modes."""
        w = _natural_rad_s(self.K, np.asarray(self.masses_kg))
        z1, zn = self.rayleigh_ratios
        if w.size == 1:
            return 0.0, 2.0 * z1 / float(w[0])
        A = np.array([[1.0 / (2.0 * w[0]), w[0] / 2.0], [1.0 / (2.0 * w[-1]), w[-1] / 2.0]])
        a, b = np.linalg.solve(A, np.array([z1, zn]))
        return float(a), float(b)

    @cached_property
    def C(self) -> np.ndarray:
        """The damping matrix (N s/m): Rayleigh plus the dashpot at the control floor."""
        a, b = self.rayleigh_coefficients
        C = a * self.M + b * self.K
        c = self.control_floor - 1
        C[c, c] += self.dashpot_N_s_per_m
        return C

    def locked_stiffness(self) -> np.ndarray:
        """The static stiffness as tested (the locked actuator's series brace added)."""
        K = self.K.copy()
        c = self.control_floor - 1
        K[c, c] += self.servo.series_stiffness_N_per_m(self.tendon_horizontal_stiffness_N_per_m)
        return K

    def frame_modes(self) -> ComplexModes:
        """The frame alone (no tendons), complex modes."""
        return complex_modes(second_order_state_matrix(self.M, self.C, self.K), self.n_stories,
                             self.n_stories)  # fmt: skip


def _u(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    return float(rng.uniform(*lo_hi))


def draw_frame_rig(
    rig_seed: int, *, weighed_masses_kg: Sequence[float],
    story_stiffness_N_per_m: Sequence[float], n_tendons: int, tendon_angle_deg: float,
    tendon_stiffness_N_per_m: float, control_floor: int, story_height_m: float,
    table_rate_hz: float = 250.0, physics_rate_hz: float = 4000.0,
    perturbation: FramePerturbation | None = None,
) -> FrameRig:  # fmt: skip
    """Draw the true frame rig from the rig record's nominal values (the weighed masses,
    the drawing's story stiffnesses, the tendons) with a seeded generator. The command
    delay is rounded to the physics step (``physics_rate_hz``)."""
    p = perturbation or FramePerturbation()
    rng = np.random.default_rng(np.random.SeedSequence([int(rig_seed), 0xF7A3E]))
    m_w = np.asarray(weighed_masses_kg, float)
    n = m_w.size
    k = np.asarray(story_stiffness_N_per_m, float) * (
        1.0 + rng.uniform(-p.story_stiffness_rel, p.story_stiffness_rel, n)
    )
    members = size_frame(m_w, k, coupling=_u(rng, p.nonadjacent_coupling),
                         story_height_m=story_height_m)  # fmt: skip
    masses = m_w * (1.0 + rng.uniform(*p.mass_excess, n))
    zeta = (_u(rng, p.damping_ratio_range), _u(rng, p.damping_ratio_range))
    kc = tendon_stiffness_N_per_m * (1.0 + rng.uniform(-p.tendon_stiffness_rel,
                                                       p.tendon_stiffness_rel))  # fmt: skip
    cos2 = math.cos(math.radians(tendon_angle_deg)) ** 2
    kh = n_tendons * kc * cos2
    mp = _u(rng, p.piston_mass_kg)
    oil = _u(rng, p.oil_over_tendons) * n_tendons * tendon_stiffness_N_per_m * cos2
    servo = ServoHydraulic(
        valve_natural_hz=_u(rng, p.valve_natural_hz),
        valve_damping_ratio=_u(rng, p.valve_damping_ratio),
        loop_gain_1_per_s=2.0 * math.pi * _u(rng, p.servo_crossover_hz),
        feedback_gain=_u(rng, p.feedback_gain),
        oil_stiffness_N_per_m=oil,
        piston_mass_kg=mp,
        piston_damping_N_s_per_m=2.0 * _u(rng, p.piston_damping_ratio) * math.sqrt((oil + kh) * mp),
        command_delay_s=round(_u(rng, p.command_delay_s) * physics_rate_hz) / physics_rate_hz,
        friction_N=_u(rng, p.friction_N),
    )  # fmt: skip
    table = TableDynamics(natural_hz=_u(rng, TABLE_NATURAL_HZ_RANGE),
                          damping_ratio=_u(rng, TABLE_DAMPING_RATIO_RANGE),
                          gain=_u(rng, TABLE_GAIN_RANGE), rate_hz=table_rate_hz)  # fmt: skip
    accelerometers = ["base_acc", *(f"floor{i + 1}_acc" for i in range(n))]
    pink = tuple((name, _u(rng, p.pink_level_g_per_sqrt_hz)) for name in accelerometers)
    # the dashpot: its share of the first mode's damping, on the frame alone
    K = members.stiffness()
    w2, phi = sla.eigh(K, np.diag(masses))
    c = control_floor - 1
    mu1 = float(phi[:, 0] @ (masses * phi[:, 0]))
    dashpot = 2.0 * math.sqrt(w2[0]) * mu1 * _u(rng, p.dashpot_mode1_damping) / phi[c, 0] ** 2
    return FrameRig(
        weighed_masses_kg=tuple(float(x) for x in m_w), masses_kg=tuple(float(x) for x in masses),
        members=members, drawing_story_stiffness_N_per_m=tuple(float(x) for x in k),
        rayleigh_ratios=zeta, dashpot_N_s_per_m=float(dashpot), control_floor=int(control_floor),
        n_tendons=int(n_tendons), tendon_angle_deg=float(tendon_angle_deg),
        tendon_stiffness_N_per_m=float(kc),
        nominal_tendon_horizontal_stiffness_N_per_m=n_tendons * tendon_stiffness_N_per_m * cos2,
        servo=servo, table=table, pink_level_g_per_sqrt_hz=pink, rig_seed=int(rig_seed),
    )  # fmt: skip
