"""The gain at which a controlled trial's loop limit-cycles on the virtual lab's rig, by
direct simulation: the truth side of issue 22's check of the reported gain margins.

The day's true rig, devices and sensors are drawn again from its schedule's seeds
(:func:`limit_cycle_lab`, as :func:`pipeline.lab.day.build_day` draws them); a trial's
law (rebuilt from its ``controller`` record) is scaled by ``c`` (:func:`scaled_law`:
LQR's K; the modified laws' ``u_max``, which scales their small-signal gain). A
:func:`quiet_run` is ``pre_start_s`` quiet seconds, the table still, on the lab's own
trial simulator (:func:`pipeline.lab.frame_trial.simulate_frame_trial` or
:func:`pipeline.lab.trial.simulate_trial`): the controller's ADC noise excites the loop.
Its growth rate is ``ln(RMS[-2, 0 s] / RMS[-13, -11 s]) / 11 s`` of the true applied
force (1/s); a run whose late RMS exceeds :data:`SATURATING_FRACTION` of the scaled
``u_max`` counts as a saturating limit cycle (growth 1/s). :func:`quiet_growth` averages
the runs of :data:`SEEDS`; the loop counts as limit-cycling when that mean growth exceeds
:data:`GROWING_PER_S`. :func:`onset_gain` bisects the onset in log c; the frequency is
the force's spectral peak (above :data:`PEAK_ABOVE_HZ`) in the late window just above
the onset.

A :func:`tap_run` asks the same question without the noise: the loop, scaled by ``c``,
is tapped by the table (a doublet of :data:`TAP_ACC_M_S2`, one table sample each way, at
the start event) on the rig with the controller's ADC noise off
(:func:`without_adc_noise`; its quantization stays); the force above
:data:`PEAK_ABOVE_HZ` decays (a stable loop: to the quantization's floor, about 1 N) or
grows (to the law's limit cycle, whose amplitude rises with ``c``). It is deterministic
(one run a gain) and not fooled by a lightly damped, stable loop that the noise drives
to a large RMS near its margin, as the quiet runs' 2 s windows are. With
:func:`without_friction` (the frame rig's piston friction set to zero) the rig is the
linear loop the pipeline's model describes: on the paper-regime day
(``configs/lab-paper-regime.toml``) the tapped frictionless loop of order 3 starts to
grow between 1.150 and 1.152 (20.25 Hz), the true loop's margin 1.1535 (20.27 Hz); on
the rig as it is, between 1.117 and 1.119: the piston's Coulomb friction
(``F_c tanh(x_p' / v_s)``, a damper of ``F_c / v_s``, 9.4 kN s/m, below ``v_s`` = 1 mm/s,
four times the piston's own) lags the servo at small amplitude. The quiet runs' onset
there, 1.064-1.069, is lower still: the friction at the noise's amplitude, and stable
loops counted near the margin (docs/virtual-lab.md, "A day in the paper's regime").

Nothing here uses the pipeline's loop model (:mod:`pipeline.physics.loop`) or its
identification: only the lab's rig and trial simulators and the law (the controller's
firmware, :mod:`pipeline.physics.control`). ``scripts/frame_limit_cycle.py`` is its CLI;
``tests/e2e/test_frame_limit_cycle.py`` checks the reported margins with it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.lab.day import day_devices
from pipeline.lab.frame_rig import FrameRig
from pipeline.lab.frame_trial import simulate_frame_trial
from pipeline.lab.recording import TrialPlan
from pipeline.lab.rig import TrueRig
from pipeline.lab.schedule import DaySchedule
from pipeline.lab.sensors import DeviceTiming, SensorSpec
from pipeline.lab.trial import simulate_trial
from pipeline.physics.control import ControlLaw, LinearFeedback
from pipeline.physics.ground_motion.motion import GroundMotion

__all__ = [
    "GROWING_PER_S",
    "PEAK_ABOVE_HZ",
    "PRE_START_S",
    "SATURATING_FRACTION",
    "SEEDS",
    "TAP_ACC_M_S2",
    "LimitCycleLab",
    "LimitCycleOnset",
    "QuietRun",
    "TapRun",
    "limit_cycle_lab",
    "onset_gain",
    "quiet_growth",
    "quiet_run",
    "scaled_law",
    "tap_run",
    "without_adc_noise",
    "without_friction",
]

#: Quiet seconds before the start event of every run (the loop's noise-driven build-up).
PRE_START_S = 24.0
#: The noise seeds a growth rate is averaged over.
SEEDS = (5, 6, 7)
#: Mean growth rate (1/s) above which the loop counts as limit-cycling.
GROWING_PER_S = 0.05
#: Late-window force RMS, as a fraction of the scaled ``u_max``, that counts as a
#: saturating limit cycle (issue 17's quiet-window criterion).
SATURATING_FRACTION = 0.05
#: The spectral peak is looked for above this frequency (Hz): above the modes.
PEAK_ABOVE_HZ = 5.0
#: The windows (s, trial time; the start event at 0) whose force RMS the growth compares.
EARLY_WINDOW_S = (-13.0, -11.0)
LATE_WINDOW_S = (-2.0, 0.0)
#: The table's tap of :func:`tap_run`: +a then -a, one table sample each (m/s^2; the
#: table comes back to rest, and the loop's force starts at about 0.3 % of ``u_max``).
TAP_ACC_M_S2 = 0.2
#: :func:`tap_run`'s windows after the tap (s; the start event at 0) and its length.
TAP_EARLY_WINDOW_S = (0.25, 0.75)
TAP_LATE_WINDOW_S = (9.0, 11.0)
TAP_RUN_S = 12.0


@dataclass(frozen=True)
class LimitCycleLab:
    """What the quiet runs run on: the devices' timing, the true rig and the sensors."""

    timing: DeviceTiming
    rig: TrueRig | FrameRig
    sensors: Mapping[str, SensorSpec]


def limit_cycle_lab(schedule: DaySchedule) -> LimitCycleLab:
    """The day's devices drawn again from the schedule's seeds (``day.seed``, and
    ``day.rig_seed`` or else the day's seed), as :func:`pipeline.lab.day.build_day`
    draws them without a seed override."""
    rig_seed = schedule.rig_seed if schedule.rig_seed is not None else schedule.seed
    timing, rig, sensors = day_devices(schedule, schedule.seed, rig_seed)
    return LimitCycleLab(timing=timing, rig=rig, sensors=sensors)


def scaled_law(law: ControlLaw, c: float) -> ControlLaw:
    """The law with its small-signal gain scaled by ``c``: LQR's K, else ``u_max``."""
    if isinstance(law, LinearFeedback):
        return dataclasses.replace(law, K=c * np.asarray(law.K))
    return dataclasses.replace(law, u_max_N=c * law.u_max_N)  # type: ignore[type-var]


@dataclass(frozen=True)
class QuietRun:
    """One quiet run: growth rate of the applied force's RMS (1/s; 1.0 when
    ``saturating``), its late-window RMS (N) and spectral peak (Hz)."""

    growth_per_s: float
    late_rms_N: float
    peak_hz: float
    saturating: bool


def _spectral_peak_hz(x: np.ndarray, dt_s: float) -> float:
    """The peak of |FFT| of ``x`` above :data:`PEAK_ABOVE_HZ` (mean removed, Hann,
    zero-padded to 2**18 points)."""
    n = 1 << 18
    mag = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size), n))
    f = np.fft.rfftfreq(n, dt_s)
    band = f > PEAK_ABOVE_HZ
    return float(f[band][np.argmax(mag[band])])


def _run_truth(lab: LimitCycleLab, law: ControlLaw, drive: GroundMotion, pre_start_s: float,
               formulation: str, seed: int) -> pd.DataFrame:  # fmt: skip
    """The truth table of an earthquake trial of ``law`` under the table ``drive`` (0.5 s
    after it) on the lab's trial simulator."""
    timing = lab.timing
    plan = TrialPlan(kind="earthquake", law=law, drive=drive, pre_start_s=pre_start_s,
                     post_s=0.5, command_dt_s=timing.dt_s,
                     command_formulation=formulation)  # fmt: skip
    if isinstance(lab.rig, FrameRig):
        return simulate_frame_trial(lab.rig, lab.sensors, plan, seed=seed, timing=timing).truth
    return simulate_trial(lab.rig, lab.sensors, plan, seed=seed, timing=timing).truth


def quiet_run(lab: LimitCycleLab, law: ControlLaw, c: float, formulation: str, seed: int,
              pre_start_s: float = PRE_START_S) -> QuietRun:  # fmt: skip
    """Run the law scaled by ``c`` for ``pre_start_s`` quiet seconds (a 0.5 s still
    drive after them) on the lab's trial simulator, with the controller's command
    ``formulation`` and noise ``seed``; the true applied force's growth (module
    docstring)."""
    timing = lab.timing
    quiet = GroundMotion(name="quiet", dt_s=1.0 / timing.table_rate_hz,
                         acc_m_s2=np.zeros(int(0.5 * timing.table_rate_hz)),
                         source="zeros")  # fmt: skip
    scaled = scaled_law(law, c)
    truth = _run_truth(lab, scaled, quiet, pre_start_s, formulation, seed)
    t = truth["t_s"].to_numpy(float)
    f = truth["control_force_N"].to_numpy(float)
    f = f - np.mean(f[(t > 1.0 - pre_start_s) & (t < 2.0 - pre_start_s)])  # the pretension

    def window(a_b: tuple[float, float]) -> np.ndarray:
        return f[(t >= a_b[0]) & (t < a_b[1])]

    late = window(LATE_WINDOW_S)
    late_rms = float(np.sqrt(np.mean(late**2)))
    early_rms = float(np.sqrt(np.mean(window(EARLY_WINDOW_S) ** 2)))
    growth = math.log(late_rms / early_rms) / (LATE_WINDOW_S[1] - EARLY_WINDOW_S[1])
    saturating = bool(late_rms > SATURATING_FRACTION * scaled.u_max_N)
    peak = _spectral_peak_hz(late, float(np.median(np.diff(t))))
    return QuietRun(growth_per_s=max(growth, 1.0) if saturating else growth,
                    late_rms_N=late_rms, peak_hz=peak, saturating=saturating)  # fmt: skip


def quiet_growth(lab: LimitCycleLab, law: ControlLaw, c: float, formulation: str,
                 seeds: Sequence[int] = SEEDS) -> tuple[float, float]:  # fmt: skip
    """``(growth rate 1/s, spectral peak Hz)``, each the mean over the runs of ``seeds``."""
    runs = [quiet_run(lab, law, c, formulation, s) for s in seeds]
    return (float(np.mean([r.growth_per_s for r in runs])),
            float(np.mean([r.peak_hz for r in runs])))  # fmt: skip


@dataclass(frozen=True)
class LimitCycleOnset:
    """The bisected onset: the loop is quiet at ``c_quiet`` and limit-cycles at
    ``c_growing`` (at ``frequency_hz``, the spectral peak there; NaN if no step grew);
    ``steps`` holds every ``(c, growth 1/s, peak Hz)`` tried, in order."""

    c_quiet: float
    c_growing: float
    frequency_hz: float
    steps: tuple[tuple[float, float, float], ...]

    @property
    def gain(self) -> float:
        """The onset gain: the geometric mean of the bracket."""
        return math.sqrt(self.c_quiet * self.c_growing)


def onset_gain(lab: LimitCycleLab, law: ControlLaw, formulation: str, *, lo: float = 0.5,
               hi: float = 4.0, n_steps: int = 9, seeds: Sequence[int] = SEEDS,
               on_step: Callable[[float, float, float], None] | None = None,
               tap: bool = False, tap_acc_m_s2: float = TAP_ACC_M_S2,
               ) -> LimitCycleOnset:  # fmt: skip
    """Bisect (in log c, between ``lo`` and ``hi``, ``n_steps`` steps) the gain factor
    at which the law's loop starts to limit-cycle (:func:`quiet_growth` above
    :data:`GROWING_PER_S`; with ``tap``, :func:`tap_run` on :func:`without_adc_noise`'s
    lab growing at all); ``on_step(c, growth, peak)`` after every step."""
    steps: list[tuple[float, float, float]] = []
    f_hi = math.nan
    tapped = without_adc_noise(lab) if tap else lab
    for _ in range(n_steps):
        mid = math.sqrt(lo * hi)
        if tap:
            run = tap_run(tapped, law, mid, formulation, seeds[0], tap_acc_m_s2)
            growth, peak, grows = run.growth_per_s, run.peak_hz, run.growth_per_s > 0.0
        else:
            growth, peak = quiet_growth(lab, law, mid, formulation, seeds)
            grows = growth > GROWING_PER_S
        steps.append((mid, growth, peak))
        if on_step is not None:
            on_step(mid, growth, peak)
        if grows:
            hi, f_hi = mid, peak
        else:
            lo = mid
    return LimitCycleOnset(c_quiet=lo, c_growing=hi, frequency_hz=f_hi, steps=tuple(steps))


def without_adc_noise(lab: LimitCycleLab) -> LimitCycleLab:
    """The lab with every sensor's white noise off (the controller's ADC noise is its
    displacement and velocity channels'; their quantization stays)."""
    quiet = {k: dataclasses.replace(s, noise_rms_eng=0.0) for k, s in lab.sensors.items()}
    return dataclasses.replace(lab, sensors=quiet)


def without_friction(lab: LimitCycleLab) -> LimitCycleLab:
    """The frame rig's lab with the piston's Coulomb friction set to zero (the rig then
    linear: the loop the pipeline's model describes); ``TypeError`` for the shear rig
    (it has no friction)."""
    if not isinstance(lab.rig, FrameRig):
        raise TypeError("without_friction: only the frame rig's piston has friction")
    servo = dataclasses.replace(lab.rig.servo, friction_N=0.0)
    return dataclasses.replace(lab, rig=dataclasses.replace(lab.rig, servo=servo))


@dataclass(frozen=True)
class TapRun:
    """One tap: the force's RMS above :data:`PEAK_ABOVE_HZ` in the early and the late
    window after it (N), its growth ``ln(late / early) / (late mid - early mid)`` (1/s;
    positive: the loop grows) and the late window's spectral peak (Hz)."""

    early_rms_N: float
    late_rms_N: float
    growth_per_s: float
    peak_hz: float


def tap_run(lab: LimitCycleLab, law: ControlLaw, c: float, formulation: str,
            seed: int = SEEDS[0], tap_acc_m_s2: float = TAP_ACC_M_S2) -> TapRun:  # fmt: skip
    """Tap the loop of the law scaled by ``c`` through the table (module docstring; a
    doublet of ``tap_acc_m_s2``) on the lab's trial simulator and follow the force for
    :data:`TAP_RUN_S` (use it on :func:`without_adc_noise`'s lab: the noise would hide
    the decay). The tap must set the force well above the loop's own quantization
    cycle (the ADC's steps times the law's gain: about 20 N for the committed day's LQR,
    1 N for the paper-regime day's modified laws) and below the force at which the law
    departs from its small-signal gain (the modified laws' softening)."""
    timing = lab.timing
    acc = np.zeros(round(TAP_RUN_S * timing.table_rate_hz))
    acc[0], acc[1] = tap_acc_m_s2, -tap_acc_m_s2
    tap = GroundMotion(name="tap", dt_s=1.0 / timing.table_rate_hz, acc_m_s2=acc,
                       source="a table doublet")  # fmt: skip
    truth = _run_truth(lab, scaled_law(law, c), tap, 1.0, formulation, seed)
    t = truth["t_s"].to_numpy(float)
    after = t >= 0.0
    t, f = t[after], truth["control_force_N"].to_numpy(float)[after]
    dt_s = float(np.median(np.diff(t)))
    spectrum = np.fft.rfft(f - f.mean())
    spectrum[np.fft.rfftfreq(f.size, dt_s) < PEAK_ABOVE_HZ] = 0.0
    high = np.fft.irfft(spectrum, f.size)

    def window(a_b: tuple[float, float]) -> np.ndarray:
        return high[(t >= a_b[0]) & (t < a_b[1])]

    early, late = window(TAP_EARLY_WINDOW_S), window(TAP_LATE_WINDOW_S)
    early_rms, late_rms = (float(np.sqrt(np.mean(w**2))) for w in (early, late))
    span_s = 0.5 * (sum(TAP_LATE_WINDOW_S) - sum(TAP_EARLY_WINDOW_S))
    return TapRun(early_rms_N=early_rms, late_rms_N=late_rms,
                  growth_per_s=math.log(late_rms / early_rms) / span_s,
                  peak_hz=_spectral_peak_hz(late, dt_s))  # fmt: skip
