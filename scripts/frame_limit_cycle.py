#!/usr/bin/env python3
"""The gain at which a controlled trial's loop limit-cycles on the virtual lab's rig, by
direct simulation: the law's gain stepped until a quiet run's force grows.

    python scripts/frame_limit_cycle.py CONFIG DAY STEM [STEM ...]

CONFIG is the lab schedule the day DAY was built from (its true rig is drawn again from
the schedule's seeds); each STEM's law is rebuilt from its controller record and scaled
by c (LQR: K; the modified laws: u_max, which scales their small-signal gain). A run is
``pre_start`` quiet seconds (the ADC noise excites the loop, the table still) on the
lab's own trial simulator (``pipeline.lab.frame_trial`` or ``trial``); its growth rate is
``ln(RMS[-2, 0] / RMS[-13, -11]) / 11`` of the true applied force (1/s), averaged over
three noise seeds, and a run whose late RMS exceeds 5 % of the scaled u_max counts as
saturating. The onset is bisected (in log c, between 0.5 and 4) on growth > 0.05 1/s;
the frequency is the force's spectral peak just above the onset. Issue 22 compares it
with the reported gain margin (``summary.json`` ``loop_health.gain_margin``) and its
critical frequency.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import numpy as np

from pipeline.ingest import read_trial
from pipeline.lab.day import true_rig
from pipeline.lab.frame_rig import FrameRig
from pipeline.lab.frame_trial import simulate_frame_trial
from pipeline.lab.recording import TrialPlan
from pipeline.lab.schedule import load_schedule
from pipeline.lab.sensors import DeviceTiming, default_sensor_specs, with_rate_antialias
from pipeline.lab.trial import simulate_trial
from pipeline.physics.control import ControlLaw, LinearFeedback
from pipeline.physics.ground_motion.motion import GroundMotion
from pipeline.physics.recorded_controller import command_formulation, trial_law

PRE_START_S = 24.0
SEEDS = (5, 6, 7)
GROWING_PER_S = 0.05


def _scaled(law: ControlLaw, c: float) -> ControlLaw:
    if isinstance(law, LinearFeedback):
        return dataclasses.replace(law, K=c * np.asarray(law.K))
    return dataclasses.replace(law, u_max_N=c * law.u_max_N)  # type: ignore[type-var]


def main() -> None:
    """Bisect the onset gain of every STEM; print each step and the result."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", type=Path)
    ap.add_argument("day", type=Path)
    ap.add_argument("stems", nargs="+")
    args = ap.parse_args()
    schedule = load_schedule(args.config)
    timing = DeviceTiming.for_rates(
        daq_rate_hz=schedule.daq_rate_hz, controller_rate_hz=schedule.controller_rate_hz,
        controller_delay_samples=schedule.controller_delay_samples,
        channel_rates_hz=schedule.channel_rates_hz,
    )  # fmt: skip
    rig_seed = schedule.rig_seed if schedule.rig_seed is not None else schedule.seed
    rig = true_rig(schedule, rig_seed, timing)
    nom = schedule.rig
    rng = np.random.default_rng(np.random.SeedSequence([schedule.seed, 0x5E5]))
    sensors = default_sensor_specs(nom.n_stories, nom.tendons.n_tendons, rng)
    sensors = {n: with_rate_antialias(s, timing.channel_rate_hz(n)) for n, s in sensors.items()}
    n_quiet = int(0.5 * timing.table_rate_hz)
    quiet = GroundMotion(name="quiet", dt_s=1.0 / timing.table_rate_hz,
                         acc_m_s2=np.zeros(n_quiet), source="zeros")  # fmt: skip

    def run(law: ControlLaw, c: float, formulation: str, seed: int) -> tuple[float, float]:
        plan = TrialPlan(kind="earthquake", law=_scaled(law, c), drive=quiet,
                         pre_start_s=PRE_START_S, post_s=0.5, command_dt_s=timing.dt_s,
                         command_formulation=formulation)  # fmt: skip
        sim = simulate_frame_trial if isinstance(rig, FrameRig) else simulate_trial
        truth = sim(rig, sensors, plan, seed=seed, timing=timing).truth  # type: ignore[arg-type]
        t = truth["t_s"].to_numpy(float)
        f = truth["control_force_N"].to_numpy(float)
        f = f - np.mean(f[(t > 1.0 - PRE_START_S) & (t < 2.0 - PRE_START_S)])

        def rms(a: float, b: float) -> float:
            return float(np.sqrt(np.mean(f[(t >= a) & (t < b)] ** 2)))

        late = rms(-2.0, 0.0)
        rate = math.log(late / rms(-13.0, -11.0)) / 11.0
        if late > 0.05 * _scaled(law, c).u_max_N:
            rate = max(rate, 1.0)  # a saturating limit cycle
        seg = f[(t >= -2.0) & (t < 0.0)]
        n = 1 << 18
        mag = np.abs(np.fft.rfft((seg - seg.mean()) * np.hanning(seg.size), n))
        fr = np.fft.rfftfreq(n, float(np.median(np.diff(t))))
        band = fr > 5.0
        return rate, float(fr[band][np.argmax(mag[band])])

    for stem in args.stems:
        trial = read_trial(args.day / f"{stem}.mcap")
        law, form = trial_law(trial), command_formulation(trial.controller)
        lo, hi, f_hi = 0.5, 4.0, math.nan
        for _ in range(9):
            mid = math.sqrt(lo * hi)
            runs = [run(law, mid, form, s) for s in SEEDS]
            rate = float(np.mean([r[0] for r in runs]))
            peak = float(np.mean([r[1] for r in runs]))
            print(f"{stem}: c = {mid:.4f}, growth {rate:+.3f} 1/s, peak {peak:.2f} Hz", flush=True)
            if rate > GROWING_PER_S:
                hi, f_hi = mid, peak
            else:
                lo = mid
        print(f"{stem}: limit cycle from c = {lo:.4f} to {hi:.4f}, at {f_hi:.2f} Hz", flush=True)


if __name__ == "__main__":
    main()
