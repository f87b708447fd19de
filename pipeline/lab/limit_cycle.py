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
    "LimitCycleLab",
    "LimitCycleOnset",
    "QuietRun",
    "limit_cycle_lab",
    "onset_gain",
    "quiet_growth",
    "quiet_run",
    "scaled_law",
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
    plan = TrialPlan(kind="earthquake", law=scaled, drive=quiet, pre_start_s=pre_start_s,
                     post_s=0.5, command_dt_s=timing.dt_s,
                     command_formulation=formulation)  # fmt: skip
    if isinstance(lab.rig, FrameRig):
        truth = simulate_frame_trial(lab.rig, lab.sensors, plan, seed=seed, timing=timing).truth
    else:
        truth = simulate_trial(lab.rig, lab.sensors, plan, seed=seed, timing=timing).truth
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
               ) -> LimitCycleOnset:  # fmt: skip
    """Bisect (in log c, between ``lo`` and ``hi``, ``n_steps`` steps) the gain factor
    at which the law's loop starts to limit-cycle (:func:`quiet_growth` above
    :data:`GROWING_PER_S`); ``on_step(c, growth, peak)`` after every step."""
    steps: list[tuple[float, float, float]] = []
    f_hi = math.nan
    for _ in range(n_steps):
        mid = math.sqrt(lo * hi)
        growth, peak = quiet_growth(lab, law, mid, formulation, seeds)
        steps.append((mid, growth, peak))
        if on_step is not None:
            on_step(mid, growth, peak)
        if growth > GROWING_PER_S:
            hi, f_hi = mid, peak
        else:
            lo = mid
    return LimitCycleOnset(c_quiet=lo, c_growing=hi, frequency_hz=f_hi, steps=tuple(steps))
