"""The data objects passed between the pipeline's stages.

Every object here is a frozen dataclass (and :class:`FlagKind`, from
:mod:`pipeline.flag_kinds`, the enumeration of the quality flags' kinds); stages return
new objects and never mutate their inputs. Units are SI inside the code and are part of
every field name (``_m``, ``_m_s``, ``_m_s2``, ``_N``, ``_kg``, ``_s``, ``_hz``). Arrays
are NumPy ``float64`` unless a field says otherwise; the per-sample signals the stages
hand on (the samples of a :class:`Trial`, every array of :class:`Kinematics` and
:class:`SimulationResult` but ``t_s``) are held in :data:`SAMPLE_DTYPE`, and every stage
computes in ``float64``.

Data flow (see ``docs/architecture.md``)::

    raw/<day>/*.mcap --ingest--> Trial --reconstruct--> Kinematics
        --identify--> IdentifiedModel --resimulate--> SimulationResult
        --compare--> pandas tables --report--> reports/<day>/
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.flag_kinds import FlagKind

#: Standard gravity, m/s^2 (the paper's unit "g").
G_M_S2 = 9.80665

#: The dtype the per-sample signals are held in between and inside the stages (the trial's samples
#: ``Channel.values_si``, ``Trial.daq`` and its aligned controller and table signals; the
#: kinematics' estimates; the re-simulation's outputs): single precision. Its relative rounding,
#: 6e-8, is below the quantization of any DAQ's ADC (a 16-bit ADC's step is 3e-5 of its range, a
#: 24-bit one's 1.2e-7, the rounding at most 6e-8 of it), far below the transducers' noise and five
#: orders of magnitude below the estimates' errors against the truth; it halves what a long run
#: holds (docs/long-runs.md). Time bases stay ``float64`` (a 1 ms step an hour into a trial needs
#: more than float32's 24 bits), every stage computes in ``float64`` (the signals are converted
#: where they are read, a column or a block at a time), and the Parquet outputs hold doubles.
SAMPLE_DTYPE = np.float32

#: Conversions from the raw format's engineering units to SI.
UNIT_TO_SI: Mapping[str, float] = {
    "cm": 0.01, "mm": 0.001, "m": 1.0, "g": G_M_S2, "m/s^2": 1.0, "m/s2": 1.0,
    "cm/s": 0.01, "m/s": 1.0, "kN": 1000.0, "N": 1.0,
}  # fmt: skip


@dataclass(frozen=True)
class ProcessingStep:
    """A structured provenance record: one processing step that succeeded."""

    name: str
    params: Mapping[str, Any] = field(default_factory=dict)


def find_step(steps: Iterable[ProcessingStep], name: str) -> ProcessingStep | None:
    """The first of ``steps`` (a result's provenance) named ``name``; None if none is."""
    return next((s for s in steps if s.name == name), None)


# ----------------------------------------------------------------------------- ingest


@dataclass(frozen=True)
class QualityFlag:
    """One data-quality problem, where it is, and how big.

    ``kind`` is a :class:`FlagKind` (a text given is converted, and an unknown one
    refused). ``str(flag)`` is the short form written to ``summary.json`` and the
    pages, for example ``"lost_blocks /daq/floor2_vel at 4.0-4.3 s"``. ``values`` holds
    the flag's numbers (name, value) beside the text, and :meth:`as_dict` all fields,
    JSON-ready. A trial's flags from every stage are collected in :class:`TrialFlags`.
    """

    kind: FlagKind
    topic: str | None = None
    t_start_s: float | None = None
    t_end_s: float | None = None
    count: int = 0
    detail: str = ""
    values: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.kind, FlagKind):
            try:
                kind = FlagKind(self.kind)
            except ValueError:
                known = ", ".join(k.value for k in FlagKind)
                raise ValueError(f"unknown flag kind {self.kind!r} (known: {known})") from None
            object.__setattr__(self, "kind", kind)

    def as_dict(self) -> dict[str, Any]:
        """Every field, JSON-ready (``values`` as a mapping; non-finite numbers None)."""

        def num(v: float | None) -> float | None:
            return None if v is None or not np.isfinite(v) else float(v)

        return {
            "kind": self.kind.value,
            "topic": self.topic,
            "t_start_s": num(self.t_start_s),
            "t_end_s": num(self.t_end_s),
            "count": int(self.count),
            "detail": self.detail,
            "values": {str(k): num(v) for k, v in self.values},
            "text": str(self),
        }

    def __str__(self) -> str:
        parts = [self.kind.value]
        if self.topic:
            parts.append(self.topic)
        if self.t_start_s is not None and self.t_end_s is not None:
            a, b = round(self.t_start_s, 1) + 0.0, round(self.t_end_s, 1) + 0.0  # no "-0.0"
            sep = " to " if a < 0 or b < 0 else "-"  # "at -2.0 to 0.0 s", not "-2.0-0.0"
            parts.append(f"at {a:.1f}{sep}{b:.1f} s")
        if self.count:
            parts.append(f"({self.count} samples)")
        if self.detail:
            parts.append(f"- {self.detail}")
        return " ".join(parts)


@dataclass(frozen=True)
class TrialFlags:
    """Every quality flag of one trial, from every stage, in the order they were raised
    (ingest; the duplicate trial id; reconstruction, re-simulation and the model's fits;
    loop health), each once: a flag whose text is already there is not added again. The
    flags stay objects through the run; they become text (``str(flag)``) only where
    ``summary.json`` and the pages are written."""

    flags: tuple[QualityFlag, ...] = ()

    def __post_init__(self) -> None:
        first: dict[str, QualityFlag] = {}
        for f in self.flags:
            first.setdefault(str(f), f)
        if len(first) != len(self.flags):
            object.__setattr__(self, "flags", tuple(first.values()))

    def __iter__(self) -> Iterator[QualityFlag]:
        return iter(self.flags)

    def __len__(self) -> int:
        return len(self.flags)

    def __getitem__(self, i: int) -> QualityFlag:
        return self.flags[i]

    def __bool__(self) -> bool:
        return bool(self.flags)

    def merged(self, *more: Iterable[QualityFlag]) -> TrialFlags:
        """These flags followed by those of ``more`` not among them (by text)."""
        added = [f for group in more for f in group]
        return TrialFlags((*self.flags, *added)) if added else self

    def of_kind(self, *kinds: FlagKind) -> TrialFlags:
        """The flags of the given kinds, in order."""
        return TrialFlags(tuple(f for f in self.flags if f.kind in kinds))

    def texts(self) -> list[str]:
        """The flags' short forms (``str(flag)``), as ``summary.json``'s ``flags``."""
        return [str(f) for f in self.flags]


@dataclass(frozen=True)
class ChannelInfo:
    """Channel metadata of one topic, parsed from its MCAP channel metadata.

    Fields that a topic does not carry (controller and table topics carry only
    ``unit`` and ``sample_rate_hz``) are ``None``.
    """

    topic: str
    unit: str
    sample_rate_hz: float
    quantity: str | None = None  # displacement | acceleration | velocity | force | command
    location: str | None = None  # base | floor1..floorN | actuator | tendon1..tendonK
    frame: str | None = None  # absolute | relative
    sensitivity: float | None = None  # engineering units per volt
    offset_v: float | None = None
    range_v: float | None = None  # full scale is +-range_v
    lowpass_hz: float | None = None  # analog anti-alias Butterworth ahead of the ADC
    lowpass_order: int | None = None
    direction: float | None = None  # tendon load cells: +1 or -1
    extra: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Channel:
    """One sampled signal at its own sample instants.

    ``t_s`` is on the trial time base (seconds, zero at the ``start`` event, lab
    clock); ``values_si`` is in SI units (m, m/s, m/s^2, N); ``valid`` is ``False``
    where a sample was lost, clipped or not finite (``values_si`` is NaN there for
    lost and non-finite samples, and holds the clipped value for clipped ones).
    ``values_si`` is :data:`SAMPLE_DTYPE` (``t_s`` is ``float64``).
    """

    info: ChannelInfo
    t_s: np.ndarray
    values_si: np.ndarray
    valid: np.ndarray  # bool

    @property
    def topic(self) -> str:
        return self.info.topic


@dataclass(frozen=True)
class Event:
    """An ``/events`` message: its time on the trial time base (s), kind and text."""

    t_s: float
    event: str  # start | stop | abort | marker
    text: str


@dataclass(frozen=True)
class TrialMeta:
    """The ``trial`` metadata record. Free text (``name``, ``operator``, ``notes``,
    ``excitation``) is untrusted: escape it in HTML and never use it as a path."""

    format_version: str
    trial_id: str
    sequence: int
    name: str
    started_at: str
    kind: str  # identification | earthquake | actuator_identification
    excitation: str
    excitation_scale: float
    control_law: str  # none | lqr | bang_bang | modified_bang_bang
    excitation_source: str = ""
    operator: str = ""
    notes: str = ""
    extra: Mapping[str, str] = field(default_factory=dict)  # unknown keys, kept as read
    #: ``repeat_of`` / ``repeat_index`` (docs/raw-format.md): the repeat group's name and
    #: the run's number in it (1-based); ``""`` / None for a trial not marked as a repeat.
    repeat_of: str = ""
    repeat_index: int | None = None


@dataclass(frozen=True)
class ControllerMeta:
    """The ``controller`` metadata record, in SI (``u_max_N``)."""

    law: str
    sample_rate_hz: float
    delay_samples: int
    u_max_N: float
    gain_K: np.ndarray | None = None  # LQR: u = -K z, z = [x (m); x' (m/s)] relative
    switching_row: np.ndarray | None = None  # bang-bang laws: v = b z
    order: int | None = None  # modified bang-bang
    alpha: float | None = None  # modified bang-bang, units of v
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    extra: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class RigMeta:
    """The ``rig`` metadata record (nominal values, SI)."""

    n_stories: int
    floor_masses_kg: tuple[float, ...]
    n_tendons: int
    tendon_angle_deg: float
    tendon_stiffness_N_per_m: float  # each tendon, nominal
    control_floor: int  # 1-based
    extra: Mapping[str, str] = field(default_factory=dict)  # unknown keys, kept as read

    @property
    def tendon_horizontal_stiffness_N_per_m(self) -> float:
        """Nominal k_h = n k_c cos^2(theta)."""
        c = np.cos(np.deg2rad(self.tendon_angle_deg))
        return float(self.n_tendons * self.tendon_stiffness_N_per_m * c * c)


@dataclass(frozen=True)
class Trial:
    """One trial as ingested: engineering units (SI), one time base, quality flags.

    ``t_s`` is the DAQ time base (seconds, zero at the ``start`` event; samples
    before the start event have negative times and are the quiet data used for
    offsets and noise). ``daq`` maps a DAQ channel name (``floor1_disp``, ...) to its
    SI values on ``t_s`` (NaN where not valid). ``controller_force_cmd_N`` and
    ``table_drive_m_s2`` are the controller's and the table controller's signals
    brought onto ``t_s`` (zero-order hold for the controller's held output, linear
    interpolation for the table drive); NaN where the source had no sample.
    ``channels`` keeps every topic at its own sample instants.
    """

    path: Path
    stem: str
    file_sha256: str
    meta: TrialMeta
    rig: RigMeta
    controller: ControllerMeta | None
    status: str  # completed | aborted | cut_off
    end_reason: str
    start_time_ns: int  # lab clock of trial time zero
    t_s: np.ndarray
    daq: Mapping[str, np.ndarray]
    channels: Mapping[str, Channel]
    controller_force_cmd_N: np.ndarray | None
    controller_switching: np.ndarray | None
    table_drive_m_s2: np.ndarray | None
    events: tuple[Event, ...]
    flags: tuple[QualityFlag, ...]
    steps: tuple[ProcessingStep, ...] = ()

    @property
    def daq_rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.t_s)))

    def info(self, name: str) -> ChannelInfo:
        """Channel metadata of DAQ channel ``name`` (``floor1_disp``)."""
        return self.channels[f"/daq/{name}"].info


# ----------------------------------------------------------------------- reconstruct


@dataclass(frozen=True)
class Kinematics:
    """Reconstructed relative kinematics of one trial on its DAQ time base.

    Arrays are ``(n_samples, n_stories)`` except ``t_s``, ``control_force_N`` and
    ``base_acc_m_s2`` (``(n_samples,)``); all but ``t_s`` (float64) are held in
    :data:`SAMPLE_DTYPE`. ``rel_vel_m_s`` is the best estimate
    (Kalman RTS smoothed); every velocity estimate is kept in
    ``velocity_estimates_m_s`` under ``kalman_smoothed``, ``kalman_filtered``,
    ``chain_causal``, ``chain_zero_phase`` and ``analog``. ``rel_disp_m`` is the best
    displacement estimate (Kalman RTS smoothed, NaN where the measurement is); the
    estimates are in ``displacement_estimates_m`` under ``kalman_smoothed`` and
    ``difference`` (floor minus base transducer, compensated, offset and drift removed).
    """

    stem: str
    t_s: np.ndarray
    rel_disp_m: np.ndarray
    rel_vel_m_s: np.ndarray
    abs_acc_m_s2: np.ndarray
    control_force_N: np.ndarray
    base_acc_m_s2: np.ndarray
    velocity_estimates_m_s: Mapping[str, np.ndarray]
    actuator_disp_m: np.ndarray | None = None
    steps: tuple[ProcessingStep, ...] = ()
    #: The reconstruction's cross-checks that failed (``sensor_consistency``,
    #: ``kalman_innovation``); the ingest flags stay on the :class:`Trial`.
    flags: tuple[QualityFlag, ...] = ()
    displacement_estimates_m: Mapping[str, np.ndarray] = field(default_factory=dict)
    #: 1-based floors without a displacement transducer: their ``rel_disp_m`` and
    #: ``rel_vel_m_s`` are NaN as reconstructed, and are estimated through the
    #: identified model once there is one (:mod:`pipeline.reconstruct.unmeasured_floors`).
    floors_without_displacement: tuple[int, ...] = ()
    #: The floors whose displacement and velocity are that model-based estimate
    #: (``floors_without_displacement`` once estimated, else empty).
    model_estimated_floors: tuple[int, ...] = ()
    #: The piston's force ``k_h x_a`` (N) under the paper's command formulation: the
    #: applied tendon force ``control_force_N`` plus ``k_h x_c`` (``x_c`` the control
    #: floor's displacement, ``k_h`` the identified tendon stiffness), set by the day
    #: command after identification (:func:`pipeline.reconstruct.forces.with_piston_force`);
    #: None under the brace-cancelling formulation. :func:`shown_control_force_N`.
    piston_force_N: np.ndarray | None = None

    @property
    def n_stories(self) -> int:
        return int(self.rel_disp_m.shape[1])

    @property
    def needs_model_estimate(self) -> bool:
        """Floors without a displacement transducer still to be estimated."""
        return bool(self.floors_without_displacement) and not self.model_estimated_floors


# -------------------------------------------------------------------------- identify


@dataclass(frozen=True)
class ActuatorModel:
    """Actuator path, command to piston: ``servo_order`` 1, ``x_a = gain * exp(-s delay)
    / (1 + s / (2 pi bandwidth)) x_cmd``; 2, a second-order servo valve
    (``valve_natural_hz``, ``valve_damping_ratio``) in the displacement loop of
    crossover ``bandwidth_hz``, and the oil column in series with the tendons
    (``series_compliance_ratio`` = k_h / (k_h + k_oil), dimensionless; the piston on it
    resonating at ``oil_column_hz`` with ``oil_column_damping_ratio``), as
    :class:`pipeline.physics.actuator.ActuatorDynamics` defines it. The order-2 fields
    are ``None`` (and the ratio 0) for order 1."""

    bandwidth_hz: float
    delay_s: float
    gain: float = 1.0
    bandwidth_hz_stderr: float | None = None
    delay_s_stderr: float | None = None
    gain_stderr: float | None = None
    servo_order: int = 1
    valve_natural_hz: float | None = None
    valve_damping_ratio: float | None = None
    oil_column_hz: float | None = None
    oil_column_damping_ratio: float | None = None
    series_compliance_ratio: float = 0.0
    valve_natural_hz_stderr: float | None = None
    valve_damping_ratio_stderr: float | None = None
    oil_column_hz_stderr: float | None = None
    oil_column_damping_ratio_stderr: float | None = None


@dataclass(frozen=True)
class VelocityChainEstimate:
    """The analog velocity chain identified from the data (:mod:`pipeline.identify.
    velocity_chain`): displacement to velocity channel, ``gain s B_n(lowpass_hz) / (1 + s /
    (2 pi differentiator_hz))`` (``gain`` 1 where the sensitivity is right: reported, not
    absorbed); stated errors, the ``covariance`` of ``(lowpass_hz, differentiator_hz,
    gain)``, the fit's reduced chi-square, band (Hz), the floors and runs pooled."""

    lowpass_hz: float
    lowpass_order: int
    differentiator_hz: float
    gain: float
    lowpass_hz_stderr: float
    differentiator_hz_stderr: float
    gain_stderr: float
    covariance: np.ndarray
    reduced_chi2: float
    band_hz: tuple[float, float]
    floors: tuple[int, ...]
    source_trials: tuple[str, ...]


@dataclass(frozen=True)
class ParameterCovariance:
    """The identified parameters' joint covariance, as stated (the fits' Jacobian
    correlations, each standard deviation the stated one: statistical x Birge ratio).

    ``names`` say what each entry of ``values`` (the central values) is, in SI units:
    ``tested_story_stiffness_N_per_m[i]`` (shear model) or
    ``tested_stiffness_K_N_per_m[i,j]`` (general model, upper triangle) of the
    structure as tested, ``damping_ratios[r]`` (the modal ratios of its classical
    damping), ``dashpot_N_s_per_m`` (general model), ``tendon_horizontal_stiffness_N_per_m``,
    ``locked_brace_stiffness_N_per_m`` and ``actuator.<field>`` (an
    :class:`ActuatorModel` field). ``covariance`` is block diagonal: one block a fit
    (structure, tendons, locked brace, actuator).
    """

    names: tuple[str, ...]
    values: np.ndarray
    covariance: np.ndarray


@dataclass(frozen=True)
class IdentifiedModel:
    """The rig as identified from the day's runs.

    ``story_stiffness_N_per_m`` is the frame alone; ``tendon_horizontal_stiffness_N_per_m``
    is n k_c cos^2(theta); ``frequencies_hz``, ``damping_ratios`` and
    ``mode_shapes`` are of the structure as tested (tendons attached, actuator
    locked). ``damping_C`` is the identified damping matrix (N s/m).
    ``stderr`` holds standard errors keyed like the fields (stated: the statistical ones,
    ``<key>_statistical``, times the fit's Birge ratio). ``structure_model`` is the
    structural model the data chose, "shear" (the stiffness is the shear building of
    ``story_stiffness_N_per_m``) or "general" (``stiffness_K_N_per_m``, the frame's full
    symmetric stiffness, N/m; ``story_stiffness_N_per_m`` then that of the equivalent
    shear building); ``stiffness_K_N_per_m`` is ``None`` for the shear model.
    ``locked_brace_stiffness_N_per_m`` is the horizontal stiffness the structure feels
    from the tendons with the actuator locked, where it differs from ``k_h`` (the tendons
    in series with the actuator's oil column and mounts; ``None``: it is ``k_h``,
    :func:`pipeline.identify.day.identify_day`).
    ``weighed_masses_kg`` are the rig record's masses (``None``: not recorded);
    ``mass_scale`` the dynamic masses over them as fitted from the measured control
    force (:mod:`pipeline.identify.mass_scale`; ``None``: not measured) and
    ``mass_scale_used`` whether ``masses_kg``, the stiffness and the damping carry it
    (else the weighed masses stand, with the general model's fitted ratios if chosen).
    """

    masses_kg: np.ndarray
    story_stiffness_N_per_m: np.ndarray
    tendon_horizontal_stiffness_N_per_m: float
    damping_C: np.ndarray
    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    mode_shapes: np.ndarray  # columns, normalised to 1 at the top floor
    actuator: ActuatorModel
    control_floor: int = 1
    stderr: Mapping[str, Any] = field(default_factory=dict)
    source_trials: tuple[str, ...] = ()
    steps: tuple[ProcessingStep, ...] = ()
    #: Identification fits beyond their documented thresholds (``fit_quality``).
    flags: tuple[QualityFlag, ...] = ()
    structure_model: str = "shear"
    stiffness_K_N_per_m: np.ndarray | None = None
    locked_brace_stiffness_N_per_m: float | None = None
    weighed_masses_kg: np.ndarray | None = None
    mass_scale: float | None = None
    mass_scale_used: bool = False
    #: The parameters' joint covariance, to draw models from (``None``: not identified).
    covariance: ParameterCovariance | None = None
    #: The fits' binned normalised residual against frequency, JSON-ready, by fit
    #: (``structure``, ``actuator``; :func:`pipeline.identify.spectra.residual_spectrum`).
    residual_spectrum: Mapping[str, Any] = field(default_factory=dict)
    velocity_chain: VelocityChainEstimate | None = None  # from the data; None: not identified

    @property
    def locked_brace_N_per_m(self) -> float:
        """The tendons' horizontal stiffness as the structure feels it with the actuator
        locked: ``locked_brace_stiffness_N_per_m``, else ``k_h``."""
        b = self.locked_brace_stiffness_N_per_m
        return self.tendon_horizontal_stiffness_N_per_m if b is None else float(b)


# ------------------------------------------------------------------------ resimulate


@dataclass(frozen=True)
class ModelDrawPeaks:
    """A trial re-simulated with models drawn from the identified covariance
    (:func:`pipeline.resimulate.model_draw_peaks`): per draw (rows) the peak relative
    displacement (m) and absolute acceleration (m/s^2) of every floor (columns) and the
    peak control force (N, :func:`shown_control_force_N`'s), over ``t >= 0``; ``seed``
    and the number of draws made them."""

    rel_disp_m: np.ndarray
    abs_acc_m_s2: np.ndarray
    control_force_N: np.ndarray
    seed: int


@dataclass(frozen=True)
class SimulationResult:
    """A closed-loop simulation on a time base (same shapes as :class:`Kinematics`; the
    re-simulation holds its outputs in :data:`SAMPLE_DTYPE`, ``t_s`` in float64)."""

    t_s: np.ndarray
    rel_disp_m: np.ndarray
    rel_vel_m_s: np.ndarray
    abs_acc_m_s2: np.ndarray
    control_force_N: np.ndarray
    force_cmd_N: np.ndarray | None = None
    stem: str = ""
    feedback: str = "ideal"  # ideal | sensor_model
    steps: tuple[ProcessingStep, ...] = ()
    #: Experiment against re-simulation beyond the documented thresholds (``resim_error``).
    flags: tuple[QualityFlag, ...] = ()
    #: The peaks of the same trial re-simulated with drawn models (earthquake trials).
    model_draws: ModelDrawPeaks | None = None
    #: The piston's force ``k_h x_a`` (N) of the re-simulation, where the trial's
    #: kinematics carry the piston force (the paper's command formulation); else None.
    piston_force_N: np.ndarray | None = None


def shown_control_force_N(obj: Kinematics | SimulationResult) -> np.ndarray:
    """The control force Table 1, the error and criteria tables, the plots and the
    recordings show (N): the piston's force ``k_h x_a`` where the trial has it (the
    paper's command formulation, the law's force), else the applied tendon force
    ``control_force_N`` (the brace-cancelling formulation, where the two are the law's
    force alike)."""
    return obj.control_force_N if obj.piston_force_N is None else obj.piston_force_N


# ----------------------------------------------------------------------- loop health


@dataclass(frozen=True)
class ForceWindow:
    """The applied control force in one window without excitation (loop health).

    ``label`` is ``pre_start`` (the quiet data before the start event) or
    ``post_excitation`` (the end of the record, after the table drive stopped);
    ``dominant_hz`` is the force's spectral peak (NaN when it cannot be told);
    ``saturated_fraction`` the share of the window's command samples at +-u_max.
    """

    label: str
    t_start_s: float
    t_end_s: float
    n_samples: int
    force_rms_N: float
    dominant_hz: float
    saturated_fraction: float


@dataclass(frozen=True)
class BreakPointMargins:
    """The small-signal margins of a controlled trial's identified loop broken at one
    point (``break_point``: ``law_output`` or ``actuator_input``,
    :data:`pipeline.physics.loop.BREAK_POINTS`): gain margin, phase margin (deg), the
    sensitivity peak Ms = max |1 / (1 + L)| and their frequencies (Hz; inf margins and
    NaN frequencies where there is no crossing)."""

    break_point: str
    gain_margin: float
    phase_margin_deg: float
    sensitivity_peak: float
    critical_hz: float
    crossover_hz: float
    sensitivity_peak_hz: float


@dataclass(frozen=True)
class LoopHealth:
    """How one controlled trial's loop behaved (:mod:`pipeline.loop_health`).

    ``windows``: the quiet windows (:class:`ForceWindow`, ``pre_start`` first);
    ``saturated_fraction``: share of the record's command samples at +-u_max;
    ``force_*``: the commanded against the applied force after the start event
    (``force_lag_s`` > 0: the applied force lags); the margins are the law's
    small-signal ones on the identified loop (python-control's conventions; inf where
    there is no crossing, NaN frequencies then), ``f_hz`` and ``loop_response`` the
    loop's frequency response ``L(e^{jwT})`` for the plots; ``margin_error`` says why
    there are no margins. ``flags`` are ``limit_cycle`` and ``low_margin``.
    """

    stem: str
    law: str
    u_max_N: float
    windows: tuple[ForceWindow, ...]
    saturated_fraction: float
    force_cmd_rms_N: float
    force_rms_error_N: float
    force_lag_s: float
    gain_margin: float
    phase_margin_deg: float
    crossover_hz: float
    critical_hz: float
    f_hz: np.ndarray
    loop_response: np.ndarray  # complex
    margin_error: str = ""
    #: the margins at every break point (law output first), GM, PM and Ms
    margins: tuple[BreakPointMargins, ...] = ()
    #: the gain margin the law was designed for (the ``controller`` record's
    #: ``design_gain_margin``; NaN: not recorded)
    design_gain_margin: float = math.nan
    flags: tuple[QualityFlag, ...] = ()
    steps: tuple[ProcessingStep, ...] = ()

    def window(self, label: str) -> ForceWindow | None:
        """The window called ``label`` (``pre_start``, ``post_excitation``), if any."""
        return next((w for w in self.windows if w.label == label), None)

    @property
    def design_gain_margin_difference(self) -> float:
        """The identified loop's gain margin (at the law's output, where the design sets
        it) minus the one the law was designed for (``design_gain_margin``): negative
        when the identified loop gives less than the design's target; NaN without a
        recorded target or a finite margin."""
        return self.gain_margin - self.design_gain_margin


@dataclass(frozen=True)
class TrialOutcome:
    """What the pipeline made of one raw file: processed, or failed with a reason, and
    every quality flag its stages raised (:class:`TrialFlags`)."""

    stem: str
    file: str
    trial_id: str
    kind: str
    law: str
    status: str  # processed | failed
    flags: TrialFlags = TrialFlags()
    error: str = ""


# --------------------------------------------------------------------- compare/report


@dataclass(frozen=True)
class FrequencyResponse:
    """A measured frequency response (identification runs), with the model's beside it.

    ``measured`` and ``model`` are complex ``(n_freq, n_outputs)``; ``coherence`` real.
    """

    label: str
    f_hz: np.ndarray
    measured: np.ndarray
    input_name: str
    output_names: tuple[str, ...]
    model: np.ndarray | None = None
    coherence: np.ndarray | None = None


@dataclass(frozen=True)
class TrialResult:
    """Everything the pipeline made of one trial, for comparison and reporting.

    For a failed trial only ``outcome`` (with its ``error``) and whatever metadata
    could be read are set.
    """

    outcome: TrialOutcome
    meta: TrialMeta | None = None
    controller: ControllerMeta | None = None
    kinematics: Kinematics | None = None
    simulation: SimulationResult | None = None
    frf: tuple[FrequencyResponse, ...] = ()
    loop_health: LoopHealth | None = None
    #: the ``rig`` record (nominal values; the ``k_h`` the controller divides by)
    rig: RigMeta | None = None

    @property
    def flags(self) -> TrialFlags:
        """Every quality flag of the trial (those of its outcome)."""
        return self.outcome.flags


@dataclass(frozen=True)
class DayReportInput:
    """What the report stage needs for one processed day.

    ``validation`` and ``provenance`` are JSON-ready dicts (``validation`` empty where
    the day has no truth). ``settings`` holds report-relevant settings such as
    ``feedback`` ("ideal" or "sensor_model") and ``rerun_exaggeration``.
    """

    day: str
    trials: tuple[TrialResult, ...]
    model: IdentifiedModel | None
    validation: Mapping[str, Any] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)
    settings: Mapping[str, Any] = field(default_factory=dict)
