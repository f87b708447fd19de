"""The kinds of the quality flags: :class:`FlagKind`, the vocabulary every stage's
:class:`~pipeline.data.QualityFlag` is drawn from (docs/faults.md lists what makes each
ingest kind, docs/outputs.md "Quality flags" the rest). Re-exported by
:mod:`pipeline.data`, where the flags themselves live.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["FlagKind"]


class FlagKind(StrEnum):
    """The kind of a :class:`QualityFlag`; its text is the kind's documented name
    (``str(FlagKind.LOST_BLOCKS) == "lost_blocks"``; docs/faults.md lists what makes
    each ingest kind, docs/outputs.md "Quality flags" the cross-checks)."""

    # ingest (pipeline.ingest)
    #: Blocks of a topic never received (a gap in the seqs, or dropped).
    LOST_BLOCKS = "lost_blocks"
    #: Saturated samples: an ADC's top or bottom code, full scale, or a run held at the
    #: channel's extreme.
    CLIPPED = "clipped"
    NONFINITE = "nonfinite"
    #: The file ends before its trial did.
    CUT_OFF = "cut_off"
    ABORTED = "aborted"
    BAD_METADATA = "bad_metadata"
    #: A trial_id another file of the day uses too.
    DUPLICATE_TRIAL_ID = "duplicate_trial_id"
    SHORT_PRE_START = "short_pre_start"
    DECODE_ERROR = "decode_error"
    #: A seq received twice with the same contents (the data are whole: no mark).
    DUPLICATE_BLOCKS = "duplicate_blocks"
    #: A seq received with different contents: every copy dropped.
    CONFLICTING_BLOCKS = "conflicting_blocks"
    #: A block dropped for its timestamp (overlap, wrong period_ns, off the grid, out of
    #: seq order), or a forward clock jump.
    TIMING = "timing"
    #: Time zero taken from the first DAQ sample.
    NO_START_EVENT = "no_start_event"
    # reconstruct (pipeline.reconstruct)
    #: An accelerometer against its displacement transducer.
    SENSOR_CONSISTENCY = "sensor_consistency"
    #: The Kalman filter's innovations against their predicted variance.
    KALMAN_INNOVATION = "kalman_innovation"
    #: Not a fault: a floor without a displacement transducer, estimated through the
    #: identified model (its topic is ``/daq/floor<i>_disp``).
    MODEL_ESTIMATE = "model_estimate"
    # identify (pipeline.identify.quality)
    #: An identification fit beyond its threshold (on the model; topic
    #: ``/model/structure``, ``/model/actuator`` or ``/model/tendons``).
    FIT_QUALITY = "fit_quality"
    #: A mode's half-power band narrower than the FRF can resolve (topic
    #: ``/model/structure``): its damping is published without a standard error.
    DAMPING_UNRESOLVED = "damping_unresolved"
    # resimulate (pipeline.resimulate)
    #: Experiment against re-simulation beyond its threshold (topic: the simulated
    #: signal, ``/sim/floor<i>/rel_disp_cm``, ``/sim/floor<i>/abs_acc_g`` or
    #: ``/sim/control_force_kN``).
    RESIM_ERROR = "resim_error"
    # loop health (pipeline.loop_health)
    #: The quiet pre-start force above 5 % of u_max.
    LIMIT_CYCLE = "limit_cycle"
    #: The identified loop's robustness below a threshold at a break point (gain margin
    #: below 1.5, phase margin below 30 deg, sensitivity peak above 2).
    LOW_MARGIN = "low_margin"
    #: The identified small-signal loop closed by the law's gain at rest has a pole
    #: outside the unit circle: the loop is unstable at rest (its gain margin below 1).
    UNSTABLE_LOOP = "unstable_loop"
    # record checks (issue 20, part 2: pipeline.ingest.record_checks,
    # pipeline.physics.recorded_controller, pipeline.run.record_checks)
    #: The ``controller`` record does not reproduce ``/controller/force_cmd`` (or
    #: ``/controller/switching``) from the controller's recorded inputs: gains, alpha or
    #: the law (marks the simulated cells).
    CONTROLLER_RECORD = "controller_record"
    #: The ``rig`` record against the data (masses against the measured control force,
    #: tendon geometry against the identified k_h) or against the day's other trials.
    RIG_RECORD = "rig_record"
    #: The record ends before its excitation does, whatever ``trial_end`` says.
    TRUNCATED = "truncated"
    #: A topic the trial's kind needs is not in the file (``/table/drive``,
    #: ``/controller/force_cmd``, ``/controller/switching``): what it feeds is null.
    MISSING_TOPIC = "missing_topic"
    #: The events contradict the data: a stop before the start, shaking inside the
    #: quiet window before the start.
    EVENT_ORDER = "event_order"
    #: Not a fault: which uncontrolled trial of a record is the reductions' reference
    #: when there are several (marks no cell).
    REFERENCE_CHOICE = "reference_choice"
    #: The day's model could not be identified (topic ``/model/structure``): the trial's
    #: simulated cells are empty, its measured ones stand.
    NO_MODEL = "no_model"
    #: A parameter of the velocity chain the controller read through was neither in the
    #: config nor in the ``floor1_vel`` record: the lab's default was assumed (topic
    #: ``/model/velocity_chain``: marks every simulated cell and the margins).
    VELOCITY_CHAIN_ASSUMED = "velocity_chain_assumed"
    #: The ``floor1_vel`` record's chain's phase at the loop's critical frequency is beyond
    #: max(3 sigma, 3 deg) of the identified chain's (marks like ``velocity_chain_assumed``).
    VELOCITY_CHAIN_MISMATCH = "velocity_chain_mismatch"
    # signal cross-checks from the sensors' physics (pipeline.reconstruct.signal_checks)
    #: Samples that change faster than the channel's anti-alias filter allows (repaired).
    GLITCH = "glitch"
    #: A 50/60 Hz mains line or harmonic above the channel's noise floor.
    MAINS_LINE = "mains_line"
    #: A displacement's (relative to the base) or load cell's zero that moved between
    #: the quiet windows before and after the excitation.
    ZERO_DRIFT = "zero_drift"
