"""Speed of the Rerun export: ``write_trial_rrd`` (whole signals with ``send_columns``)
against the baseline of logging the same trial sample by sample with ``rec.log``.

A 60 s trial at 500 Hz, 3 floors, experiment and simulation. Prints the medians of a
few repeats and the ratio baseline / send_columns. Run:
``.venv/bin/python benchmarks/bench_rerun_export.py``.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import rerun as rr

from pipeline.data import G_M_S2, Kinematics, SimulationResult, TrialOutcome, TrialResult
from pipeline.report.rerun_export import APPLICATION_ID, write_trial_rrd

FS_HZ = 500.0
T_S = 60.0
N = 3
REPEATS = 3


def make_trial() -> TrialResult:
    rng = np.random.default_rng(0)
    t = np.arange(-1.0, T_S, 1.0 / FS_HZ)
    disp = 0.01 * np.sin(2 * np.pi * np.outer(t, [3.0, 9.0, 13.0]))
    acc = 0.3 * G_M_S2 * rng.standard_normal((t.size, N))
    force = 1000.0 * np.sin(2 * np.pi * 3.0 * t)
    k = Kinematics(
        stem="bench",
        t_s=t,
        rel_disp_m=disp,
        rel_vel_m_s=disp,
        abs_acc_m_s2=acc,
        control_force_N=force,
        base_acc_m_s2=acc[:, 0],
        velocity_estimates_m_s={},
    )
    s = SimulationResult(
        t_s=t, rel_disp_m=disp * 1.1, rel_vel_m_s=disp, abs_acc_m_s2=acc, control_force_N=force
    )
    out = TrialOutcome("bench", "bench.mcap", "B1", "earthquake", "lqr", "processed")
    return TrialResult(outcome=out, kinematics=k, simulation=s)


def baseline_log_loop(path: Path, tr: TrialResult) -> None:
    """The same time series and floor boxes, one ``rec.log`` call per sample."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id="bench-baseline")
    rec.save(path)
    k, s = tr.kinematics, tr.simulation
    assert k is not None and s is not None
    for j, t in enumerate(k.t_s):
        rec.set_time("time", duration=float(t))
        for i in range(N):
            rec.log(f"/exp/floor{i + 1}/rel_disp_cm", rr.Scalars(k.rel_disp_m[j, i] * 100))
            rec.log(f"/exp/floor{i + 1}/abs_acc_g", rr.Scalars(k.abs_acc_m_s2[j, i] / G_M_S2))
            rec.log(f"/sim/floor{i + 1}/rel_disp_cm", rr.Scalars(s.rel_disp_m[j, i] * 100))
            rec.log(f"/sim/floor{i + 1}/abs_acc_g", rr.Scalars(s.abs_acc_m_s2[j, i] / G_M_S2))
        rec.log("/exp/control_force_kN", rr.Scalars(k.control_force_N[j] / 1000))
        rec.log("/sim/control_force_kN", rr.Scalars(s.control_force_N[j] / 1000))
        if j % 10 == 0:  # 50 Hz structure
            for i in range(N):
                rec.log(
                    f"/structure/floor{i + 1}",
                    rr.Boxes3D(centers=[[k.rel_disp_m[j, i] * 50, 0, 0.76 * (i + 1)]]),
                )
    rec.flush()
    rec.disconnect()


def median_time(fn, repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    tr = make_trial()
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        fast = median_time(lambda: write_trial_rrd(folder / "fast.rrd", tr, 50.0, N))
        slow = median_time(lambda: baseline_log_loop(folder / "slow.rrd", replace(tr)), 1)
    n = tr.kinematics.t_s.size if tr.kinematics is not None else 0
    print(f"trial: {n} samples x {N} floors, exp + sim")
    print(f"baseline (rec.log per sample):      {slow:8.3f} s")
    print(f"write_trial_rrd (send_columns):     {fast:8.3f} s")
    print(f"speed-up baseline / send_columns:   {slow / fast:8.1f} x")


if __name__ == "__main__":
    main()
