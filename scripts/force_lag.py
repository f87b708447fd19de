#!/usr/bin/env python3
"""The applied (piston) force's lag behind the controller's command: measured,
re-simulated and, on a virtual-lab day, true; and where the controller's ticks fall
between the DAQ grid's instants.

    python scripts/force_lag.py DAY OUT [STEM ...]

DAY is a raw day folder, OUT its processed output (``shaketable run DAY --out OUT``).
For every controlled trial (or the STEMs given) it prints, in ms:

* ``tick_to_grid``: how long after the controller's tick the zero-order hold of its
  command onto the DAQ grid changes (docs/raw-format.md: the command comes onto the
  DAQ base by zero-order hold, so on the grid it changes at the first DAQ instant at
  or after the tick);
* ``measured``: the lag of the reconstructed piston force (``kinematics.parquet``)
  behind the recorded command on the grid, by loop health's cross-correlation
  (:func:`pipeline.loop_health.peak_lag`) over the response window;
* ``simulated``: the same of the re-simulation's piston force behind its own command
  (``simulation.parquet``);
* ``true``: the same of the virtual lab's true piston force (``k_h x_a``, the true
  actuator displacement of ``truth/<stem>.parquet`` times the identified ``k_h``),
  where the day has a ``truth/`` folder.

A validation tool (it reads ``truth/``), not part of processing.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.formats.raw import FORCE_CMD_TOPIC
from pipeline.ingest import read_trial
from pipeline.loop_health import MAX_LAG_S, peak_lag


def _lag_ms(t_s: np.ndarray, cmd: np.ndarray, force: np.ndarray) -> float:
    """Lag (ms) of ``force`` behind ``cmd`` over ``t >= 0`` where both are finite."""
    ok = (t_s >= 0.0) & np.isfinite(cmd) & np.isfinite(force)
    c, f = cmd[ok], force[ok]
    if c.size < 100 or np.ptp(c) == 0.0 or np.ptp(f) == 0.0:
        return math.nan
    fs = 1.0 / float(np.median(np.diff(t_s[ok])))
    return 1e3 * peak_lag(c - c.mean(), f - f.mean(), max(1, round(MAX_LAG_S * fs))) / fs


def _tick_to_grid_ms(t_ctrl_s: np.ndarray, t_grid_s: np.ndarray) -> float:
    """How long (ms, median over the ticks) after each controller tick the next DAQ
    grid instant comes (0 when they coincide)."""
    i = np.searchsorted(t_grid_s, t_ctrl_s - 1e-9, side="left")
    i = i[i < t_grid_s.size]
    return float(1e3 * np.median(t_grid_s[i] - t_ctrl_s[: i.size]))


def main() -> None:
    """Parse the arguments and print one line per controlled trial."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("day", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("stems", nargs="*")
    args = ap.parse_args()
    summary = json.loads((args.out / "summary.json").read_text())
    k_h = float(summary["model"]["tendon_horizontal_stiffness_N_per_m"])
    stems = args.stems or sorted(
        t["stem"] for t in summary["trials"] if t.get("loop_health") is not None
    )
    print(f"{'trial':28s} {'tick_to_grid':>12s} {'measured':>9s} {'simulated':>9s} {'true':>7s}")
    for stem in stems:
        trial = read_trial(args.day / f"{stem}.mcap")
        cmd = trial.controller_force_cmd_N
        if cmd is None:
            continue
        tick = _tick_to_grid_ms(trial.channels[FORCE_CMD_TOPIC].t_s, trial.t_s)
        kin = pd.read_parquet(args.out / "trials" / stem / "kinematics.parquet")
        measured = _lag_ms(trial.t_s, cmd, kin["piston_force_N"].to_numpy())
        sim = pd.read_parquet(args.out / "trials" / stem / "simulation.parquet")
        simulated = _lag_ms(
            sim["t_s"].to_numpy(), sim["force_cmd_N"].to_numpy(), sim["piston_force_N"].to_numpy()
        )
        true = math.nan
        truth = args.day / "truth" / f"{stem}.parquet"
        if truth.is_file():
            tr = pd.read_parquet(truth, columns=["t_s", "actuator_disp_m"])
            t = tr["t_s"].to_numpy()
            held = np.interp(t, trial.t_s, np.nan_to_num(cmd))
            true = _lag_ms(t, held, k_h * tr["actuator_disp_m"].to_numpy())
        print(f"{stem:28s} {tick:12.2f} {measured:9.2f} {simulated:9.2f} {true:7.2f}")


if __name__ == "__main__":
    main()
