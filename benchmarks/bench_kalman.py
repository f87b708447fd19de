"""Benchmark: the production Kalman filter + RTS smoother against filterpy.

Timed: :func:`pipeline.reconstruct.kalman.kalman_velocity` as reconstruction calls it
(``pipeline/reconstruct/velocity.py``: the config's initial uncertainties, the filtered
velocity written into a single-precision kinematics column, the smoother in place,
covariances checkpointed). Baseline (measured in the same run): filterpy's
``KalmanFilter`` driven by a per-step ``predict``/``update`` loop, followed by the
plain NumPy RTS smoother of ``tests/builders/filterpy_reference.py`` (filterpy's own
``rts_smoother`` drops the ``B u`` input term, so it is not a valid baseline). The
estimates (filtered and smoothed states, the displacement's prior and its variance)
must agree to 1e-12 of each state's scale. Target: the production path at least 100
times faster.

The trial is a real one from ``raw/2026-12-12`` when that folder exists and
``pipeline.ingest.read_trial`` is importable, otherwise the synthetic trial of
``tests/builders/trials.py`` (60 s at 1 kHz).

Run: ``.venv/bin/python benchmarks/bench_kalman.py [--repeats N] [--duration S]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.data import SAMPLE_DTYPE, Trial  # noqa: E402
from pipeline.reconstruct import (  # noqa: E402
    ReconstructConfig,
    compensate_anti_alias,
    kalman_inputs,
    kalman_model,
    kalman_velocity,
)
from pipeline.reconstruct.channels import quiet_mask as _quiet_mask  # noqa: E402
from tests.builders.filterpy_reference import filterpy_filter, rts_smoother_numpy  # noqa: E402


def _load_trial(duration_s: float, day: Path = ROOT / "raw" / "2026-12-12") -> tuple[Trial, str]:
    if day.is_dir():
        try:
            from pipeline.ingest import read_trial

            files = sorted(day.glob("*.mcap"))
            if files:
                return read_trial(files[-1]), f"real trial {files[-1].name}"
        except Exception as exc:  # optional: the ingest stage may not exist yet
            print(f"(could not read a real trial: {exc!r}; using the synthetic one)")
    from tests.builders.trials import SyntheticSpec
    from tests.builders.trials import make_trial_and_truth as make_trial

    trial, _ = make_trial(SyntheticSpec(duration_s=duration_s, excitation_s=duration_s - 5.0))
    return trial, f"synthetic trial, {duration_s:.0f} s"


def _floor_inputs(trial: Trial, floor: int) -> tuple[np.ndarray, np.ndarray, Any]:
    """Compensated relative displacement and acceleration of one floor, and its model."""
    cfg = ReconstructConfig()
    fs = trial.daq_rate_hz
    quiet = _quiet_mask(trial.t_s, cfg)

    def get(name: str) -> np.ndarray:
        x = np.asarray(trial.daq[name], dtype=float)
        x = x - np.nanmedian(x[quiet])
        info = trial.info(name)
        if info.lowpass_hz is not None and info.lowpass_order is not None:
            x = compensate_anti_alias(x, fs, info.lowpass_hz, info.lowpass_order)
        return x

    z = get(f"floor{floor}_disp") - get("base_disp")
    a = get(f"floor{floor}_acc") - get("base_acc")
    model = kalman_model(
        fs,
        float(np.nanvar(z[quiet])),
        float(np.nanvar(a[quiet])),
        cfg.kalman_bias_rw_m2_s5,
        cfg.kalman_input_hold,
    )
    return z, a, model


def _median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    times = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="repeats of the production path")
    p.add_argument("--baseline-repeats", type=int, default=3, help="repeats of filterpy")
    p.add_argument("--duration", type=float, default=60.0, help="synthetic record (s)")
    p.add_argument("--floor", type=int, default=3)
    p.add_argument(
        "--raw-day", type=Path, default=ROOT / "raw" / "2026-12-12", help="a lab day folder"
    )
    args = p.parse_args(argv)

    trial, label = _load_trial(args.duration, args.raw_day)
    z, a, model = _floor_inputs(trial, args.floor)
    cfg = ReconstructConfig()
    vel_std, bias_std = cfg.kalman_vel_initial_std_m_s, cfg.kalman_bias_initial_std_m_s2
    print(f"{label}: {z.size} samples at {trial.daq_rate_hz:.0f} Hz, floor {args.floor}")
    v_filtered = np.empty((z.size, 3), SAMPLE_DTYPE)  # the kinematics' velocity columns

    def production() -> Any:
        return kalman_velocity(
            z, a, model, vel_std, bias_std, filtered_velocity_out=v_filtered[:, args.floor - 1]
        )

    def baseline() -> tuple[np.ndarray, ...]:
        u = kalman_inputs(a, model.hold)
        ok = np.isfinite(a)
        x0 = np.array([z[np.isfinite(z)][0], 0.0, 0.0])
        P0 = np.diag([model.R, vel_std**2, bias_std**2])
        xf, Pf, xp, Pp = filterpy_filter(z, u, model, x0, P0, float(np.var(a[ok])))
        xs, _ = rts_smoother_numpy(xf, Pf, xp, Pp, model.F)
        return xf, xs, xp[:, 0], Pp[:, 0, 0]

    production()  # compile (or load the numba cache) outside the timing
    t_ours, r_ours = _median_time(production, args.repeats)
    t_base, r_base = _median_time(baseline, args.baseline_repeats)
    full = kalman_velocity(z, a, model, vel_std, bias_std)  # the same, x_filtered kept
    assert full.x_filtered is not None
    same = np.array_equal(full.x_smoothed, r_ours.x_smoothed) and np.array_equal(
        full.x_filtered[:, 1].astype(SAMPLE_DTYPE), v_filtered[:, args.floor - 1]
    )
    diffs = {}
    for name, got, exp in zip(
        ("x_filtered", "x_smoothed", "x_prior_disp", "var_prior_disp"),
        (full.x_filtered, full.x_smoothed, full.x_prior_disp_m, full.var_prior_disp_m2),
        r_base,
        strict=True,
    ):
        scale = np.atleast_1d(np.max(np.abs(exp), axis=0))
        scale[scale == 0] = 1.0
        diffs[name] = float(np.max(np.abs(got - exp) / scale))
    agree = same and all(v <= 1e-12 for v in diffs.values())
    print(f"production kalman_velocity: median {t_ours * 1e3:9.2f} ms ({args.repeats} runs)")
    print(
        f"filterpy predict/update loop + NumPy RTS: median {t_base * 1e3:9.2f} ms "
        f"({args.baseline_repeats} runs)"
    )
    print(f"speed-up: {t_base / t_ours:.0f}x (target >= 100x)")
    for name, v in diffs.items():
        print(f"max difference relative to scale, {name:14s}: {v:.2e}")
    print(f"estimates agree to 1e-12: {'OK' if agree else 'FAIL'}")
    return 0 if agree else 1


if __name__ == "__main__":
    raise SystemExit(main())
