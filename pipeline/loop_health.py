r"""Loop health: how a controlled trial's loop behaved, and how close to unstable it is.

For every controlled trial (law not ``none``; the actuator-identification run has no
loop to judge), from the trial, its kinematics and the day's identified model:

* **quiet windows** (:func:`force_windows`): the applied control force where nothing
  excites the rig, ``pre_start`` (the quiet data reconstruction takes,
  :func:`pipeline.reconstruct.channels.quiet_mask`) and ``post_excitation`` (the last
  :data:`POST_WINDOW_S` before the last ``stop`` event): RMS, dominant frequency and
  the share of command samples at +-u_max;
* **saturation** (:func:`saturated_fraction`) and **command against applied force**
  (:func:`force_tracking`: the RMS of their difference, the applied force's lag);
* **margins** (:func:`identified_margins`): the law's small-signal margins on the
  *identified* loop (:mod:`pipeline.physics.loop`; the identified actuator with its
  servo order), the law and velocity chain rebuilt from the trial's records
  (:mod:`pipeline.physics.recorded_controller`; the chain identified from the data
  where the config does not set it).

Flags ``limit_cycle`` (a force in the pre-start window, or after the excitation at the
loop's critical frequency), ``unstable_loop`` (the identified small-signal loop has a
pole outside the unit circle: :func:`unstable_loop_flag`), ``low_margin``,
``velocity_chain_assumed`` and ``velocity_chain_mismatch`` (:func:`chain_mismatch_flag`):
docs/outputs.md ("Loop health") has the thresholds. A processing stage: never the
virtual lab nor truth; :mod:`pipeline.validate` checks it against truth with the same
functions.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from pipeline.config import ReconstructConfig, ResimulateConfig
from pipeline.data import (
    BreakPointMargins,
    FlagKind,
    ForceWindow,
    IdentifiedModel,
    Kinematics,
    LoopHealth,
    ProcessingStep,
    QualityFlag,
    Trial,
    VelocityChainEstimate,
    shown_control_force_N,
)
from pipeline.identify.velocity_chain import chain_phase_stderr_deg, identified_chain
from pipeline.physics.control import ControlLaw
from pipeline.physics.loop import (
    ACTUATOR_INPUT,
    BREAK_POINTS,
    DominantPole,
    LoopMargins,
    LoopSpec,
    below_margin,
    dominant_pole,
    law_margins,
)
from pipeline.physics.models import frame_model, identified_actuator
from pipeline.physics.recorded_controller import (
    CHAIN_ASSUMED,
    command_formulation,
    design_gain_margin,
    recorded_velocity_chain,
    trial_law,
    velocity_chain,
    velocity_chain_sources,
)
from pipeline.physics.simulate import DigitalController
from pipeline.reconstruct.channels import quiet_mask
from pipeline.response import response_samples

__all__ = [
    "HIGH_SENSITIVITY_PEAK",
    "LIMIT_CYCLE_FRACTION",
    "LOW_MARGIN",
    "LOW_PHASE_MARGIN_DEG",
    "MARGIN_SUBSTEPS",
    "MAX_LAG_S",
    "POST_WINDOW_S",
    "SATURATION_RTOL",
    "break_point_margins",
    "chain_assumed_flag",
    "dominant_frequency_hz",
    "excitation_end_s",
    "force_tracking",
    "force_window",
    "force_windows",
    "identified_margins",
    "loop_flags",
    "loop_health",
    "post_excitation_mask",
    "robustness_flags",
    "saturated_fraction",
    "unstable_loop_flag",
]

#: ``limit_cycle``: the pre-start force RMS above this share of u_max.
LIMIT_CYCLE_FRACTION = 0.05
#: ``low_margin``: a small-signal gain margin below this (at either break point).
LOW_MARGIN = 1.5
#: ``low_margin``: a phase margin below this (deg, at either break point).
LOW_PHASE_MARGIN_DEG = 30.0
#: ``low_margin``: a sensitivity peak Ms above this (at either break point; 1 / Ms is
#: the distance of ``L`` from -1, the disk margin's radius).
HIGH_SENSITIVITY_PEAK = 2.0
#: Length of the post-excitation window, at the end of the record (s).
POST_WINDOW_S = 1.0
#: Largest lag searched between the commanded and the applied force (s).
MAX_LAG_S = 0.05
#: A command within this relative distance of u_max counts as saturated.
SATURATION_RTOL = 1e-6
#: Plant steps per controller sample in the margin model: the actuator delay is
#: rounded to ``1 / (rate * MARGIN_SUBSTEPS)`` (31 us at 500 Hz), a continuous delay.
MARGIN_SUBSTEPS = 64
#: The table drive counts as ended where it stays below this share of its peak.
_DRIVE_END_FRACTION = 1e-3
#: Fewest samples a window needs for its statistics.
_MIN_WINDOW_SAMPLES = 50
#: Spectral peaks below this are not taken as the dominant frequency (offsets, drift).
_MIN_DOMINANT_HZ = 0.5
#: After the excitation a force above LIMIT_CYCLE_FRACTION is a limit cycle when its
#: dominant frequency is within this fraction of the loop's critical frequency (the
#: structure's free decay after the drive rings at its modes, well below it).
POST_CRITICAL_TOLERANCE = 0.15
#: A dominant frequency is one whose spectral line stands out: its power at least this
#: many times the median power over the band. Broadband noise (the load cells' on a
#: quiet LQR or locked rig) stays below it: the largest of M periodogram ordinates of
#: white noise exceeds 25 times their median with probability about M exp(-25 ln 2),
#: 6e-5 for M = 2000; the modified laws' quiet-window lines reach 180-950.
DOMINANT_MIN_PROMINENCE = 25.0


# ------------------------------------------------------------------------ windows


def dominant_frequency_hz(x: np.ndarray, fs_hz: float, pad: int = 32) -> float:
    """The spectral peak of ``x`` (mean removed, Hann window, zero-padded ``pad``
    times), refined by a parabola through the log magnitudes at and beside it; NaN
    for fewer than :data:`_MIN_WINDOW_SAMPLES` finite samples, a constant signal, or a
    broadband one (the peak's power below :data:`DOMINANT_MIN_PROMINENCE` times the
    median over the band from :data:`_MIN_DOMINANT_HZ` to Nyquist: no line to name)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size < _MIN_WINDOW_SAMPLES or not np.ptp(x) > 0:
        return math.nan
    n = x.size
    n_fft = 1 << math.ceil(math.log2(n * pad))
    mag = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(n), n_fft))
    df = fs_hz / n_fft
    lo = max(1, math.ceil(_MIN_DOMINANT_HZ / df))
    if lo >= mag.size - 1:
        return math.nan
    k = lo + int(np.argmax(mag[lo:-1]))
    if mag[k] ** 2 < DOMINANT_MIN_PROMINENCE * float(np.median(mag[lo:] ** 2)):
        return math.nan
    a, b, c = np.log(np.maximum(mag[k - 1 : k + 2], 1e-300))
    denom = a - 2 * b + c
    shift = 0.5 * (a - c) / denom if denom < 0 else 0.0
    return float((k + shift) * df)


def saturated_fraction(cmd_N: np.ndarray | None, u_max_N: float) -> float:
    """Share of the finite command samples at +-u_max (NaN without any)."""
    if cmd_N is None or not (math.isfinite(u_max_N) and u_max_N > 0):
        return math.nan
    c = np.asarray(cmd_N, float)
    c = c[np.isfinite(c)]
    if c.size == 0:
        return math.nan
    return float(np.mean(np.abs(c) >= u_max_N * (1.0 - SATURATION_RTOL)))


def force_window(
    label: str,
    t_s: np.ndarray,
    force_N: np.ndarray,
    mask: np.ndarray,
    cmd_N: np.ndarray | None = None,
    u_max_N: float = math.nan,
) -> ForceWindow | None:
    """The force statistics of the samples ``mask`` (``None`` with fewer than
    :data:`_MIN_WINDOW_SAMPLES` finite ones). Used on the reconstructed force and, by
    validation, on the true one."""
    t = np.asarray(t_s, float)
    f = np.asarray(force_N, float)
    ok = np.asarray(mask, bool) & np.isfinite(f)
    if int(ok.sum()) < _MIN_WINDOW_SAMPLES:
        return None
    fs = 1.0 / float(np.median(np.diff(t)))
    x = f[ok]
    return ForceWindow(
        label=label,
        t_start_s=float(t[ok][0]),
        t_end_s=float(t[ok][-1]),
        n_samples=int(ok.sum()),
        force_rms_N=float(np.sqrt(np.mean(x * x))),
        dominant_hz=dominant_frequency_hz(x, fs),
        saturated_fraction=saturated_fraction(
            None if cmd_N is None else np.asarray(cmd_N, float)[ok], u_max_N
        ),
    )


def excitation_end_s(trial: Trial) -> float | None:
    """The last instant the table drive is above a thousandth of its peak (``None``
    without a drive, or a drive that is zero throughout)."""
    d = trial.table_drive_m_s2
    if d is None:
        return None
    a = np.abs(np.nan_to_num(np.asarray(d, float)))
    peak = float(a.max()) if a.size else 0.0
    if not peak > 0:
        return None
    return float(trial.t_s[np.flatnonzero(a > _DRIVE_END_FRACTION * peak)[-1]])


def post_excitation_mask(trial: Trial, t_s: np.ndarray) -> np.ndarray:
    """The last :data:`POST_WINDOW_S` before the last ``stop`` event (the record's end
    without one), after the end of the table drive."""
    t = np.asarray(t_s, float)
    stops = [e.t_s for e in trial.events if e.event == "stop"]
    end = min(max(stops), float(t[-1])) if stops else float(t[-1])
    mask = (t >= end - POST_WINDOW_S) & (t <= end) & (t > 0.0)
    drive_end = excitation_end_s(trial)
    if drive_end is not None:
        mask &= t > drive_end
    return mask


def force_windows(
    trial: Trial, kin: Kinematics, reconstruct_cfg: ReconstructConfig | None = None
) -> tuple[ForceWindow, ...]:
    """The ``pre_start`` and ``post_excitation`` windows of the applied force (those
    with enough samples)."""
    cfg = reconstruct_cfg or ReconstructConfig()
    u_max = trial.controller.u_max_N if trial.controller is not None else math.nan
    cmd = trial.controller_force_cmd_N
    t, f = kin.t_s, kin.control_force_N
    out = (
        force_window("pre_start", t, f, quiet_mask(t, cfg), cmd, u_max),
        force_window("post_excitation", t, f, post_excitation_mask(trial, t), cmd, u_max),
    )
    return tuple(w for w in out if w is not None)


# ------------------------------------------------------------------ command tracking


@dataclass(frozen=True)
class ForceTracking:
    """Commanded against applied force after the start event."""

    cmd_rms_N: float
    rms_error_N: float
    lag_s: float


def peak_lag(a: np.ndarray, b: np.ndarray, max_lag: int) -> float:
    """The lag (samples, sub-sample refined) at which ``b`` best matches ``a`` shifted:
    ``b[n] ~ a[n - lag]``."""
    n = a.size
    n_fft = 1 << math.ceil(math.log2(2 * n))
    xc = np.fft.irfft(np.conj(np.fft.rfft(a, n_fft)) * np.fft.rfft(b, n_fft), n_fft)
    lags = np.arange(-max_lag, max_lag + 1)
    vals = xc[lags % n_fft]
    k = int(np.argmax(vals))
    if 0 < k < vals.size - 1:
        y0, y1, y2 = vals[k - 1 : k + 2]
        denom = y0 - 2 * y1 + y2
        shift = 0.5 * (y0 - y2) / denom if denom < 0 else 0.0
        return float(lags[k] + shift)
    return float(lags[k])


def force_tracking(trial: Trial, kin: Kinematics) -> ForceTracking:
    """RMS of (applied - commanded) force and the applied force's lag, over the
    samples after the start event where both are finite (NaN without a command). The
    applied force is the one that follows the command: the piston's ``k_h x_a`` under
    the paper's command formulation (``x_cmd = u / k_h``), else the tendon force
    (:func:`~pipeline.data.shown_control_force_N`)."""
    nan = math.nan
    cmd = trial.controller_force_cmd_N
    if cmd is None:
        return ForceTracking(nan, nan, nan)
    t = kin.t_s
    c = np.asarray(cmd, float)
    f = np.asarray(shown_control_force_N(kin), float)
    ok = response_samples(t) & np.isfinite(c) & np.isfinite(f)
    if int(ok.sum()) < _MIN_WINDOW_SAMPLES:
        return ForceTracking(nan, nan, nan)
    c, f = c[ok], f[ok]
    fs = 1.0 / float(np.median(np.diff(t)))
    lag = nan
    if np.ptp(c) > 0 and np.ptp(f) > 0:
        max_lag = max(1, round(MAX_LAG_S * fs))
        lag = peak_lag(c - c.mean(), f - f.mean(), max_lag) / fs
    return ForceTracking(
        cmd_rms_N=float(np.sqrt(np.mean(c * c))),
        rms_error_N=float(np.sqrt(np.mean((f - c) ** 2))),
        lag_s=lag,
    )


# ------------------------------------------------------------------------- margins


def identified_margins(
    trial: Trial, model: IdentifiedModel, law: ControlLaw, cfg: ResimulateConfig | None = None
) -> tuple[LoopMargins, LoopSpec]:
    """The law's small-signal margins on the identified loop (module docstring)."""
    c = trial.controller
    assert c is not None
    spec = LoopSpec(
        model=frame_model(model),
        tendon_horizontal_stiffness_N_per_m=model.tendon_horizontal_stiffness_N_per_m,
        command_stiffness_N_per_m=trial.rig.tendon_horizontal_stiffness_N_per_m,
        actuator=identified_actuator(model),
        controller=DigitalController(
            rate_hz=c.sample_rate_hz, delay_samples=c.delay_samples, substeps=MARGIN_SUBSTEPS
        ),
        velocity_chain=velocity_chain(trial, cfg, model.velocity_chain),
        command_formulation=command_formulation(c),
    )
    return law_margins(spec, law), spec


# --------------------------------------------------------------------------- flags


def _post_limit_cycle(post: ForceWindow, u_max_N: float, critical_hz: float) -> QualityFlag:
    return QualityFlag(
        FlagKind.LIMIT_CYCLE,
        t_start_s=post.t_start_s,
        t_end_s=post.t_end_s,
        values=(
            ("force_rms_N", post.force_rms_N),
            ("fraction_of_u_max", post.force_rms_N / u_max_N),
            ("dominant_hz", post.dominant_hz),
            ("critical_hz", critical_hz),
            ("u_max_N", u_max_N),
        ),
        detail=f"applied force {post.force_rms_N:.0f} N RMS "
        f"({100 * post.force_rms_N / u_max_N:.0f} % of u_max {u_max_N:.0f} N) at "
        f"{post.dominant_hz:.2f} Hz after the excitation, at the loop's critical frequency "
        f"{critical_hz:.2f} Hz (limit {100 * LIMIT_CYCLE_FRACTION:g} %)",
    )


def unstable_loop_flag(pole: DominantPole | None, gain_margin: float) -> QualityFlag | None:
    """``unstable_loop`` when the identified small-signal loop's dominant pole
    (:func:`pipeline.physics.loop.dominant_pole`) lies outside the unit circle: the law's
    gain at rest destabilises the loop (its gain margin below 1), so on the rig it grows
    from any noise until the law's saturation bounds it (a limit cycle); None otherwise."""
    if pole is None or not pole.modulus > 1.0:
        return None
    return QualityFlag(
        FlagKind.UNSTABLE_LOOP,
        values=(
            ("pole_modulus", pole.modulus),
            ("growth_per_s", pole.growth_per_s),
            ("frequency_hz", pole.frequency_hz),
            ("gain_margin", gain_margin),
        ),
        detail=f"the identified loop is unstable at rest: closed-loop pole |z| = "
        f"{pole.modulus:.4f} at {pole.frequency_hz:.2f} Hz, growing {pole.growth_per_s:.2f} "
        f"1/s (gain margin {gain_margin:.2f} < 1)",
    )


def loop_flags(
    windows: tuple[ForceWindow, ...], u_max_N: float, gain_margin: float, critical_hz: float,
    margins: tuple[BreakPointMargins, ...] = (), pole: DominantPole | None = None,
) -> tuple[QualityFlag, ...]:  # fmt: skip
    """``limit_cycle`` (pre-start force RMS above :data:`LIMIT_CYCLE_FRACTION` of
    u_max; or after the excitation, where the structure still rings, the same at a
    dominant frequency within :data:`POST_CRITICAL_TOLERANCE` of the loop's critical
    frequency: the loop's own oscillation, not the structure's free decay; its time
    span the window), ``unstable_loop`` (:func:`unstable_loop_flag` of ``pole``) and
    ``low_margin`` (:func:`robustness_flags` of ``margins``; without them, the
    law-output ``gain_margin`` below :data:`LOW_MARGIN`)."""
    flags: list[QualityFlag] = []
    unstable = unstable_loop_flag(pole, gain_margin)
    if unstable is not None:
        flags.append(unstable)
    pre = next((w for w in windows if w.label == "pre_start"), None)
    post = next((w for w in windows if w.label == "post_excitation"), None)
    pre_cycle = pre is not None and pre.force_rms_N > LIMIT_CYCLE_FRACTION * u_max_N
    if (
        not pre_cycle
        and post is not None
        and post.force_rms_N > LIMIT_CYCLE_FRACTION * u_max_N
        and math.isfinite(post.dominant_hz)
        and math.isfinite(critical_hz)
        and abs(post.dominant_hz / critical_hz - 1.0) <= POST_CRITICAL_TOLERANCE
    ):
        flags.append(_post_limit_cycle(post, u_max_N, critical_hz))
    if pre is not None and pre_cycle:
        values = (
            ("force_rms_N", pre.force_rms_N),
            ("fraction_of_u_max", pre.force_rms_N / u_max_N),
            ("dominant_hz", pre.dominant_hz),
            ("u_max_N", u_max_N),
        )
        flags.append(
            QualityFlag(
                FlagKind.LIMIT_CYCLE,
                t_start_s=pre.t_start_s,
                t_end_s=pre.t_end_s,
                values=values,
                detail=f"applied force {pre.force_rms_N:.0f} N RMS "
                f"({100 * pre.force_rms_N / u_max_N:.0f} % of u_max {u_max_N:.0f} N) "
                + (
                    f"at {pre.dominant_hz:.2f} Hz"
                    if math.isfinite(pre.dominant_hz)
                    else "broadband (no dominant frequency)"
                )
                + " before the start event (limit "
                f"{100 * LIMIT_CYCLE_FRACTION:g} %)",
            )
        )
    if margins:
        flags.extend(robustness_flags(margins))
    elif below_margin(gain_margin, LOW_MARGIN):
        at = f" (critical {critical_hz:.2f} Hz)" if math.isfinite(critical_hz) else ""
        flags.append(
            QualityFlag(
                FlagKind.LOW_MARGIN,
                values=(("gain_margin", gain_margin), ("critical_hz", critical_hz)),
                detail=f"small-signal gain margin {gain_margin:.2f} < {LOW_MARGIN:g} on the "
                f"identified loop{at}",
            )
        )
    return tuple(flags)


def robustness_flags(margins: tuple[BreakPointMargins, ...]) -> tuple[QualityFlag, ...]:
    """One ``low_margin`` flag per break point whose loop fails a robustness threshold:
    gain margin below :data:`LOW_MARGIN`, phase margin (its magnitude: the angle from
    -1 at the gain crossover) below :data:`LOW_PHASE_MARGIN_DEG`, sensitivity peak above
    :data:`HIGH_SENSITIVITY_PEAK`
    (docs/outputs.md, "Loop health"); its values give each number
    (``at_actuator_input`` 1 for the actuator input, 0 for the law output)."""
    flags: list[QualityFlag] = []
    for m in margins:
        failed: list[str] = []
        if below_margin(m.gain_margin, LOW_MARGIN):
            at = f" at {m.critical_hz:.2f} Hz" if math.isfinite(m.critical_hz) else ""
            failed.append(f"gain margin {m.gain_margin:.2f} < {LOW_MARGIN:g}{at}")
        # python-control's convention: a crossover above -180 deg (between -180 and -360,
        # as the brace-cancelling command's floor feedback gives at the actuator input)
        # has a negative phase margin; its distance from -1 is |PM|
        if abs(m.phase_margin_deg) < LOW_PHASE_MARGIN_DEG:
            failed.append(
                f"phase margin {m.phase_margin_deg:.1f} deg, |PM| < {LOW_PHASE_MARGIN_DEG:g}"
            )
        if m.sensitivity_peak > HIGH_SENSITIVITY_PEAK:
            failed.append(
                f"sensitivity peak Ms {m.sensitivity_peak:.2f} > {HIGH_SENSITIVITY_PEAK:g} at "
                f"{m.sensitivity_peak_hz:.2f} Hz"
            )
        if not failed:
            continue
        values = (
            ("at_actuator_input", 1.0 if m.break_point == ACTUATOR_INPUT else 0.0),
            ("gain_margin", m.gain_margin),
            ("critical_hz", m.critical_hz),
            ("phase_margin_deg", m.phase_margin_deg),
            ("sensitivity_peak", m.sensitivity_peak),
            ("sensitivity_peak_hz", m.sensitivity_peak_hz),
        )
        where = m.break_point.replace("_", " ")
        detail = f"identified loop broken at the {where}: " + "; ".join(failed)
        flags.append(QualityFlag(FlagKind.LOW_MARGIN, values=values, detail=detail))
    return tuple(flags)


def break_point_margins(spec: LoopSpec, law: ControlLaw) -> tuple[BreakPointMargins, ...]:
    """GM, PM and Ms of ``law`` on the loop ``spec`` broken at the law's output and at
    the actuator's input (:data:`pipeline.physics.loop.BREAK_POINTS`)."""
    out: list[BreakPointMargins] = []
    for at in BREAK_POINTS:
        m = law_margins(spec, law, at)
        out.append(
            BreakPointMargins(
                break_point=at,
                gain_margin=m.gain_margin,
                phase_margin_deg=m.phase_margin_deg,
                sensitivity_peak=m.sensitivity_peak,
                critical_hz=m.critical_hz,
                crossover_hz=m.crossover_hz,
                sensitivity_peak_hz=m.sensitivity_peak_hz,
            )
        )
    return tuple(out)


#: The topic of ``velocity_chain_assumed``: a model input, so it marks every simulated
#: cell (:func:`pipeline.compare.marks.topic_cells`).
VELOCITY_CHAIN_TOPIC = "/model/velocity_chain"


def chain_assumed_flag(
    trial: Trial,
    cfg: ResimulateConfig | None = None,
    identified: VelocityChainEstimate | None = None,
) -> QualityFlag | None:
    """``velocity_chain_assumed`` when a parameter of the trial's velocity chain came from
    neither the config, the data (``identified``) nor the ``floor1_vel`` record (None
    when every one did)."""
    chain, sources = velocity_chain_sources(trial, cfg, identified)
    assumed = [name for name, src in sources.items() if src == CHAIN_ASSUMED]
    if not assumed:
        return None
    values = tuple((name, float(getattr(chain, name))) for name in assumed)
    text = ", ".join(f"{name} = {v:g}" for name, v in values)
    return QualityFlag(
        FlagKind.VELOCITY_CHAIN_ASSUMED, topic=VELOCITY_CHAIN_TOPIC, values=values,
        detail=f"velocity chain not in the records nor the config, the lab's default "
        f"assumed for re-simulation and margins: {text}",
    )  # fmt: skip


#: ``velocity_chain_mismatch`` when the record's chain's phase at the loop's critical
#: frequency is further than the larger of this many standard errors of the identified
#: chain's phase and :data:`CHAIN_MISMATCH_MIN_DEG` from it.
CHAIN_MISMATCH_SIGMAS = 3.0
CHAIN_MISMATCH_MIN_DEG = 3.0


def chain_mismatch_flag(
    trial: Trial, identified: VelocityChainEstimate | None, critical_hz: float
) -> QualityFlag | None:
    """``velocity_chain_mismatch`` where the ``floor1_vel`` record states a chain whose
    phase at ``critical_hz`` (the loop's, law output) differs from the identified
    chain's by more than max(:data:`CHAIN_MISMATCH_SIGMAS` sigma,
    :data:`CHAIN_MISMATCH_MIN_DEG`); None without a record, an identified chain or a
    finite frequency."""
    recorded = recorded_velocity_chain(trial)
    if recorded is None or identified is None or not math.isfinite(critical_hz):
        return None
    diff = recorded.phase_deg(critical_hz) - identified_chain(identified).phase_deg(critical_hz)
    sigma = chain_phase_stderr_deg(identified, critical_hz)
    limit = max(CHAIN_MISMATCH_SIGMAS * sigma, CHAIN_MISMATCH_MIN_DEG)
    if abs(diff) <= limit:
        return None
    return QualityFlag(
        FlagKind.VELOCITY_CHAIN_MISMATCH, topic=VELOCITY_CHAIN_TOPIC,
        values=(("phase_difference_deg", diff), ("limit_deg", limit),
                ("critical_hz", critical_hz), ("phase_stderr_deg", sigma)),
        detail=f"the floor1_vel record's chain ({recorded.lowpass_hz:g} Hz order "
        f"{recorded.lowpass_order}, differentiator {recorded.differentiator_hz:g} Hz) is "
        f"{diff:+.1f} deg off the identified one ({identified.lowpass_hz:.1f} Hz order "
        f"{identified.lowpass_order}, {identified.differentiator_hz:.0f} Hz) at "
        f"{critical_hz:.1f} Hz (limit {limit:.1f} deg): re-simulation and margins use the "
        "identified chain where the config does not set it",
    )  # fmt: skip


# ------------------------------------------------------------------------ the stage


def loop_health(
    trial: Trial,
    kin: Kinematics,
    model: IdentifiedModel,
    reconstruct_cfg: ReconstructConfig | None = None,
    resimulate_cfg: ResimulateConfig | None = None,
) -> LoopHealth | None:
    """The loop health of one trial (module docstring); ``None`` for a trial without a
    loop (law ``none``: uncontrolled, identification and the open-loop actuator run)."""
    if trial.meta.control_law == "none" or trial.meta.kind == "actuator_identification":
        return None
    law = trial_law(trial)
    u_max = float(law.u_max_N)
    windows = force_windows(trial, kin, reconstruct_cfg)
    track = force_tracking(trial, kin)
    nan = math.nan
    try:
        margins, spec = identified_margins(trial, model, law, resimulate_cfg)
        f_hz = np.asarray(margins.f_hz, float)
        response = np.asarray(margins.loop_response, complex)
        gm, pm, f_c, f_crit = (margins.gain_margin, margins.phase_margin_deg,
                               margins.crossover_hz, margins.critical_hz)  # fmt: skip
        error = ""
        chain = spec.velocity_chain
        break_points = break_point_margins(spec, law)
        pole = dominant_pole(spec, law)
    except (ValueError, TypeError, np.linalg.LinAlgError) as exc:
        f_hz, response = np.zeros(0), np.zeros(0, complex)
        gm, pm, f_c, f_crit = nan, nan, nan, nan
        error = f"{type(exc).__name__}: {exc}"
        chain = None
        break_points = ()
        pole = None
    identified = model.velocity_chain
    chain_flags = (chain_assumed_flag(trial, resimulate_cfg, identified),
                   chain_mismatch_flag(trial, identified, f_crit))  # fmt: skip
    step = ProcessingStep(
        "loop_health",
        {
            "quiet_windows": [w.label for w in windows],
            "limit_cycle_fraction_of_u_max": LIMIT_CYCLE_FRACTION,
            "low_margin": LOW_MARGIN,
            "low_phase_margin_deg": LOW_PHASE_MARGIN_DEG,
            "high_sensitivity_peak": HIGH_SENSITIVITY_PEAK,
            "loop": "identified frame, k_h and actuator; controller rate and delay from its "
            "metadata; nominal k_h of the rig record; velocities through the analog chain",
            "velocity_chain": None if chain is None else dataclasses.asdict(chain),
            "margin_error": error,
        },
    )
    return LoopHealth(
        stem=trial.stem,
        law=trial.meta.control_law,
        u_max_N=u_max,
        windows=windows,
        saturated_fraction=saturated_fraction(trial.controller_force_cmd_N, u_max),
        force_cmd_rms_N=track.cmd_rms_N,
        force_rms_error_N=track.rms_error_N,
        force_lag_s=track.lag_s,
        gain_margin=gm,
        phase_margin_deg=pm,
        crossover_hz=f_c,
        critical_hz=f_crit,
        f_hz=f_hz,
        loop_response=response,
        margin_error=error,
        margins=break_points,
        design_gain_margin=design_gain_margin(trial.controller),
        flags=loop_flags(windows, u_max, gm, f_crit, break_points, pole)
        + tuple(f for f in chain_flags if f is not None),
        steps=(step,),
    )
