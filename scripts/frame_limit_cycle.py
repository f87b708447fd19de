#!/usr/bin/env python3
"""The gain at which a controlled trial's loop limit-cycles on the virtual lab's rig, by
direct simulation: the law's gain stepped until a quiet run's force grows.

    python scripts/frame_limit_cycle.py CONFIG DAY STEM [STEM ...] [--out-dir OUT]
        [--tap] [--no-friction]

CONFIG is the lab schedule the day DAY was built from (its true rig is drawn again from
the schedule's seeds); each STEM's law is rebuilt from its controller record, scaled by
c and run quiet on the lab's own trial simulator; the onset is bisected in log c
between 0.5 and 4 (:mod:`pipeline.lab.limit_cycle`, which says how). With ``--out-dir``
(the day's processed output) each result is printed beside the reported gain margin and
critical frequency (``summary.json`` ``loop_health``) that issue 22 compares it with.
``--tap``: the onset by tapping the loop without the ADC noise
(:func:`pipeline.lab.limit_cycle.tap_run`; ``--tap-acc``: the tap's size);
``--no-friction``: on the frame rig with its piston friction off
(:func:`pipeline.lab.limit_cycle.without_friction`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pipeline.ingest import read_trial
from pipeline.lab.limit_cycle import (
    TAP_ACC_M_S2,
    limit_cycle_lab,
    onset_gain,
    without_friction,
)
from pipeline.lab.schedule import load_schedule
from pipeline.physics.recorded_controller import command_formulation, trial_law


def main() -> None:
    """Bisect the onset gain of every STEM; print each step and the result."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", type=Path)
    ap.add_argument("day", type=Path)
    ap.add_argument("stems", nargs="+")
    ap.add_argument("--out-dir", type=Path, default=None,
                    help="the day's processed output, for the reported margins")  # fmt: skip
    ap.add_argument("--tap", action="store_true",
                    help="tap the loop without the ADC noise instead of quiet runs")  # fmt: skip
    ap.add_argument("--tap-acc", type=float, default=TAP_ACC_M_S2,
                    help="the tap's table acceleration, m/s^2 (default %(default)s)")  # fmt: skip
    ap.add_argument("--no-friction", action="store_true",
                    help="the frame rig with its piston friction off")  # fmt: skip
    args = ap.parse_args()
    lab = limit_cycle_lab(load_schedule(args.config))
    if args.no_friction:
        lab = without_friction(lab)
    reported = {}
    if args.out_dir is not None:
        summary = json.loads((args.out_dir / "summary.json").read_text(encoding="utf-8"))
        reported = {t["stem"]: t.get("loop_health") or {} for t in summary["trials"]}
    for stem in args.stems:
        trial = read_trial(args.day / f"{stem}.mcap")
        onset = onset_gain(
            lab, trial_law(trial), command_formulation(trial.controller),
            on_step=lambda c, g, f, stem=stem: print(
                f"{stem}: c = {c:.4f}, growth {g:+.3f} 1/s, peak {f:.2f} Hz", flush=True),
            tap=args.tap, tap_acc_m_s2=args.tap_acc,
        )  # fmt: skip
        line = (f"{stem}: limit cycle from c = {onset.c_quiet:.4f} to {onset.c_growing:.4f}, "
                f"at {onset.frequency_hz:.2f} Hz")  # fmt: skip
        lh = reported.get(stem, {})
        if lh.get("gain_margin") is not None:
            gm, fc = float(lh["gain_margin"]), float(lh["critical_hz"])
            line += (f"; reported GM {gm:.4f} at {fc:.2f} Hz: onset/GM - 1 = "
                     f"{onset.gain / gm - 1:+.2%}, "
                     f"f/fc - 1 = {onset.frequency_hz / fc - 1:+.2%}")  # fmt: skip
        print(line, flush=True)


if __name__ == "__main__":
    main()
