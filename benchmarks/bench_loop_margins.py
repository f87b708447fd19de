"""Benchmark: the loop margins over the whole frequency grid at once, against the old
one-frequency-at-a-time evaluation.

Case: the nominal 3-story rig's tendon loop (frame, ``k_h`` 1.5 % below the command's,
servo order 1 at 58 Hz with a 2.25 ms delay, a 500 Hz controller with one sample of
delay, the lab's analog velocity chain), the Lyapunov switching row of the acceleration
weight scaled to five gains (margins 0.8 to 15).

Baseline (the old loop, measured in the same run): the 6000-point sweep by one dense LU
solve per frequency (:meth:`~pipeline.physics.loop.DiscreteLoop.response_at_points`,
which is what the old ``response`` did per point) and one ``scipy.optimize.brentq`` per
crossing, each step a one-frequency call. New: :func:`pipeline.physics.loop.loop_margins`
(the compiled sweep, all crossings refined together by ``brentq_all``). Both
start from the same discretised loop; the margins must be equal bit for bit.

A process keeps each discrete loop and each loop's sweep solutions (the LU a
frequency, the law's row aside) for later calls, so the new margins are timed twice:
cold (those memos emptied before every gain: a loop seen for the first time) and
shared (the five gains on one loop, as a day's laws or a design's trial gains are).

Prints medians of repeats and the ratios.

Run: ``.venv/bin/python benchmarks/bench_loop_margins.py``
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import scipy.optimize as opt

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.physics import loop  # noqa: E402
from pipeline.physics.loop import LoopSpec, discrete_loop, frequency_grid, loop_margins  # noqa: E402
from pipeline.physics.simulate import VelocityChain  # noqa: E402
from tests.builders.loops import nominal_tendon_loop, switching_row  # noqa: E402

REPEATS = 5
SCALES = (2e4, 5e4, 1e5, 2e5, 4e5)


def _old_margins(spec: LoopSpec, g: np.ndarray) -> tuple[float, float, float, float]:
    """The old ``loop_margins``: every frequency its own solve, brentq per crossing."""
    dl = discrete_loop(spec)
    f = frequency_grid(spec.controller.rate_hz)
    L = dl.response_at_points(f, g)

    def L_at(x: float) -> complex:
        return complex(dl.response_at_points(np.array([x]), g)[0])

    def refine(fun: Callable[[float], float], vals: np.ndarray) -> list[float]:
        idx = np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]
        return [float(opt.brentq(fun, f[i], f[i + 1], xtol=1e-10)) for i in idx]

    crossings = [x for x in refine(lambda x: L_at(x).imag, L.imag) if L_at(x).real <= 0]
    gm, f_crit = math.inf, math.nan
    if crossings:
        gms = np.array([1.0 / abs(L_at(x)) for x in crossings])
        i = int(np.argmin(np.abs(np.log(gms))))
        gm, f_crit = float(gms[i]), crossings[i]
    gains = refine(lambda x: abs(L_at(x)) - 1.0, np.abs(L) - 1.0)
    pm, f_c = math.inf, math.nan
    if gains:
        pms = np.array([np.remainder(np.angle(L_at(x), deg=True), 360.0) - 180.0 for x in gains])
        i = int(np.argmin(np.abs(pms)))
        pm, f_c = float(pms[i]), gains[i]
    return gm, pm, f_c, f_crit


def _median_time(fn: Callable[[], Any]) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    """Time both over the five gains; check the margins are identical; print the ratio."""
    spec = nominal_tendon_loop(VelocityChain())
    row = switching_row()
    gains = [s * row for s in SCALES]
    loop_margins(spec, gains[0])  # compile the sweep's kernel

    def new(cold: bool) -> list[tuple[float, float, float, float]]:
        out = []
        for g in gains:
            if cold:  # a loop seen for the first time: its discretisation and its LUs
                loop._DISCRETE_LOOPS.clear()
                loop._SWEEP_SOLUTIONS.clear()
            m = loop_margins(spec, g)
            out.append((m.gain_margin, m.phase_margin_deg, m.crossover_hz, m.critical_hz))
        return out

    t_old, old = _median_time(lambda: [_old_margins(spec, g) for g in gains])
    t_cold, res_cold = _median_time(lambda: new(True))
    t_new, res = _median_time(lambda: new(False))

    def equal(x: tuple[float, ...], y: tuple[float, ...]) -> bool:
        return all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in zip(x, y, strict=True))

    same = all(equal(o, n) and equal(o, c) for o, n, c in zip(old, res, res_cold, strict=True))
    print(f"margins identical: {same}; gain margins {[round(r[0], 3) for r in res]}")
    print(f"old (one frequency a solve): {t_old / len(gains) * 1e3:8.1f} ms a loop")
    print(f"new, cold (all frequencies at once): {t_cold / len(gains) * 1e3:6.1f} ms a loop")
    print(f"new, five gains on one loop: {t_new / len(gains) * 1e3:6.1f} ms a gain")
    print(f"ratio old/new: cold {t_old / t_cold:.1f}x, shared {t_old / t_new:.1f}x")
    if not same:
        raise SystemExit("the margins differ")


if __name__ == "__main__":
    main()
