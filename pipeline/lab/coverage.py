"""The coverage of the identification's stated standard errors, measured on generated days.

For each :class:`CoverageDay` (a schedule, a seed, optionally a rig kind) the virtual
lab writes a day of the identification runs alone (``white-noise-id`` and
``actuator-id``, :func:`pipeline.lab.schedule.only_trials`); the pipeline's ingest,
reconstruction and identification process it (``read_trial``, ``reconstruct``,
``identify_day``: the processed files, never the truth); then the model is compared
with the truth (:func:`pipeline.validate.validate_model`, and the locked brace with the
true series stiffness). Each identified parameter gets ``z = (identified - true) /
sigma`` with ``sigma`` its stated standard error (``IdentifiedModel.stderr``, the
actuator's on :class:`~pipeline.data.ActuatorModel`; a parameter published without one
has sigma 0). A parameter the identification flags as unresolved (``damping_unresolved``:
its sigma is NaN) is counted apart, with the flag's reason.

:func:`coverage_table` gives, per parameter group (:data:`GROUPS`), the share within
:data:`COVERAGE_Z` sigma. ``scripts/stderr_coverage.py`` prints it; ``tests/e2e/test_coverage.py``
asserts it (docs/virtual-lab.md, "Coverage of the stated errors").
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.data import FlagKind, IdentifiedModel

__all__ = [
    "COVERAGE_Z",
    "DEFAULT_DAYS",
    "GROUPS",
    "ID_TRIALS",
    "CoverageDay",
    "DayCoverage",
    "GroupCoverage",
    "ParameterCheck",
    "coverage_table",
    "format_table",
    "model_checks",
    "run_coverage",
    "run_day",
]

#: A parameter is covered when ``|identified - true| <= COVERAGE_Z x sigma``.
COVERAGE_Z = 2.0
#: The identification runs a coverage day holds (``[[trials]] name``).
ID_TRIALS = ("white-noise-id", "actuator-id")
#: The parameter groups, in the table's order.
GROUPS = (
    "frequencies",
    "damping ratios",
    "story stiffnesses",
    "masses",
    "k_h / locked brace",
    "actuator",
)


@dataclass(frozen=True)
class CoverageDay:
    """One generated day: a schedule (a TOML path), the seed of its noise and rig, and
    ``rig_kind`` (``"shear"``/``"frame"``; ``None``: the schedule's)."""

    schedule: str
    seed: int
    rig_kind: str | None = None

    @property
    def label(self) -> str:
        kind = f" {self.rig_kind}" if self.rig_kind else ""
        return f"{Path(self.schedule).stem}{kind} seed {self.seed}"


#: The days of the coverage test: 3 and 5 stories, both rig kinds, different seeds.
DEFAULT_DAYS: tuple[CoverageDay, ...] = (
    CoverageDay("configs/lab-2026-12-12-shear.toml", 101),
    CoverageDay("configs/lab-2026-12-12-shear.toml", 102),
    CoverageDay("configs/lab-2026-12-12.toml", 103, "frame"),
    CoverageDay("configs/lab-2026-12-12.toml", 104, "frame"),
    CoverageDay("configs/lab-frame-3story.toml", 105),
    CoverageDay("configs/lab-5story.toml", 201),
    CoverageDay("configs/lab-5story.toml", 202),
    CoverageDay("configs/lab-5story.toml", 203, "frame"),
    CoverageDay("configs/lab-5story.toml", 204, "frame"),
    CoverageDay("configs/lab-5story.toml", 205, "frame"),
)


@dataclass(frozen=True)
class ParameterCheck:
    """One identified parameter against the truth: ``z = error / sigma`` (NaN with an
    unresolved flag, whose reason ``unresolved`` holds; infinite for a nonzero error
    published without a standard error)."""

    group: str
    name: str
    identified: float
    true: float
    sigma: float
    unresolved: str | None = None

    @property
    def error(self) -> float:
        return self.identified - self.true

    @property
    def z(self) -> float:
        if self.unresolved is not None:
            return math.nan
        if self.sigma > 0:
            return self.error / self.sigma
        return 0.0 if self.error == 0 else math.copysign(math.inf, self.error)

    @property
    def covered(self) -> bool:
        return self.unresolved is None and abs(self.z) <= COVERAGE_Z


@dataclass(frozen=True)
class DayCoverage:
    """A day's checks, and its :func:`pipeline.validate.validate_model` result."""

    day: CoverageDay
    checks: tuple[ParameterCheck, ...]
    validation: Mapping[str, Any]


@dataclass(frozen=True)
class GroupCoverage:
    """One group over the days: parameters judged, within 2 sigma, unresolved (with
    their reasons) and the share covered."""

    group: str
    n: int
    covered: int
    unresolved: tuple[str, ...]
    worst: ParameterCheck | None

    @property
    def share(self) -> float:
        return self.covered / self.n if self.n else math.nan


# ------------------------------------------------------------------- one day


def _sigma(stderr: Mapping[str, Any], key: str, n: int) -> np.ndarray:
    """The stated errors of ``key`` (0 where none is stated: published without one)."""
    se = stderr.get(key)
    if se is None:
        return np.zeros(n)
    return np.broadcast_to(np.asarray(se, float), (n,)).copy()


def _unresolved_modes(model: IdentifiedModel) -> dict[int, str]:
    """Mode number -> the ``damping_unresolved`` flag's reason."""
    out = {}
    for f in model.flags:
        if f.kind is FlagKind.DAMPING_UNRESOLVED:
            out[int(dict(f.values)["mode"])] = f.detail
    return out


def _vector_checks(
    group: str, name: str, identified: Any, true: Any, sigma: np.ndarray,
    unresolved: Mapping[int, str] | None = None,
) -> list[ParameterCheck]:  # fmt: skip
    ident = np.atleast_1d(np.asarray(identified, float))
    tru = np.atleast_1d(np.asarray(true, float))
    unresolved = unresolved or {}
    return [
        ParameterCheck(
            group,
            f"{name} {i + 1}" if ident.size > 1 else name,
            float(ident[i]),
            float(tru[i]),
            float(sigma[i]),
            unresolved.get(i + 1),
        )
        for i in range(ident.size)
    ]


def model_checks(model: IdentifiedModel, truth_raw: Mapping[str, Any],
                 validation: Mapping[str, Any]) -> tuple[ParameterCheck, ...]:  # fmt: skip
    """Every identified parameter of ``model`` against the truth (``validation`` from
    :func:`pipeline.validate.validate_model`; ``truth_raw`` the parsed ``rig.toml``, for
    the locked brace's true series stiffness)."""
    se = model.stderr
    n = int(np.asarray(model.masses_kg).size)
    v = validation
    f_true, f_sigma = v["frequencies_hz"]["true"], _sigma(se, "frequencies_hz", n)
    checks = _vector_checks("frequencies", "f", model.frequencies_hz, f_true, f_sigma)
    if "damping_ratios" in v:
        checks += _vector_checks("damping ratios", "zeta", model.damping_ratios,
                                 v["damping_ratios"]["true"], _sigma(se, "damping_ratios", n),
                                 _unresolved_modes(model))  # fmt: skip
    checks += _vector_checks("story stiffnesses", "k", model.story_stiffness_N_per_m,
                             v["story_stiffness_N_per_m"]["true"],
                             _sigma(se, "story_stiffness_N_per_m", n))  # fmt: skip
    checks += _vector_checks("masses", "m", model.masses_kg, v["masses_kg"]["true"],
                             _sigma(se, "masses_kg", n))  # fmt: skip
    key = "tendon_horizontal_stiffness_N_per_m"
    checks += _vector_checks("k_h / locked brace", "k_h", model.tendon_horizontal_stiffness_N_per_m,
                             v[key]["true"], _sigma(se, key, 1))  # fmt: skip
    servo = truth_raw.get("servo", {})
    brace = model.locked_brace_stiffness_N_per_m
    true_brace = servo.get("series_stiffness_N_per_m", v[key]["true"])
    if brace is not None or "series_stiffness_N_per_m" in servo:
        # the stiffness the locked structure feels: the brace where identified apart,
        # else k_h is it
        if brace is None:
            ident, sig = model.tendon_horizontal_stiffness_N_per_m, _sigma(se, key, 1)
        else:
            ident, sig = brace, _sigma(se, "locked_brace_stiffness_N_per_m", 1)
        checks += _vector_checks("k_h / locked brace", "locked brace", ident, true_brace, sig)
    act = model.actuator
    for name, ident_v, sig_v, vkey in (
        ("delay", act.delay_s, act.delay_s_stderr, "actuator_delay_s"),
        ("bandwidth", act.bandwidth_hz, act.bandwidth_hz_stderr, "actuator_bandwidth_hz"),
        ("gain", act.gain, act.gain_stderr, "actuator_gain"),
    ):
        if vkey in v:
            checks += _vector_checks("actuator", f"actuator {name}", ident_v, v[vkey]["true"],
                                     np.array([sig_v or 0.0]))  # fmt: skip
    return tuple(checks)


def run_day(day: CoverageDay, work_dir: str | os.PathLike[str] | None = None) -> DayCoverage:
    """Generate ``day`` (its identification runs), identify it and check the model."""
    from pipeline.formats.truth import load_truth
    from pipeline.identify import IdentifyConfig, identify_day
    from pipeline.ingest import read_trial
    from pipeline.lab.day import build_day
    from pipeline.lab.schedule import load_schedule, only_trials
    from pipeline.reconstruct import reconstruct
    from pipeline.validate import validate_model

    schedule = only_trials(load_schedule(day.schedule), ID_TRIALS)
    if day.rig_kind is not None:
        schedule = dataclasses.replace(schedule, rig_kind=day.rig_kind)
    with tempfile.TemporaryDirectory(prefix="coverage-", dir=work_dir) as tmp:
        out = Path(tmp) / "day"
        build = build_day(schedule, out, seed=day.seed, rig_seed=day.seed)
        trials = [read_trial(p) for p in build.files]
        kinematics = {t.stem: reconstruct(t) for t in trials}
        model, _ = identify_day(trials, kinematics, IdentifyConfig())
        truth = load_truth(out)
    assert truth is not None
    validation = validate_model(model, truth.rig)
    return DayCoverage(day, model_checks(model, truth.rig.raw, validation), validation)


def run_coverage(days: Sequence[CoverageDay] = DEFAULT_DAYS, *, jobs: int = 1,
                 work_dir: str | os.PathLike[str] | None = None) -> list[DayCoverage]:  # fmt: skip
    """:func:`run_day` for every day, ``jobs`` days at a time (processes), in order."""
    if jobs <= 1:
        return [run_day(d, work_dir) for d in days]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(run_day, days, [work_dir] * len(days)))


# ------------------------------------------------------------------- the table


def coverage_table(results: Iterable[DayCoverage]) -> list[GroupCoverage]:
    """Per group of :data:`GROUPS`: the share of parameters within 2 sigma of truth,
    unresolved ones counted apart, and the worst-covered parameter."""
    checks = [c for r in results for c in r.checks]
    table = []
    for g in GROUPS:
        mine = [c for c in checks if c.group == g]
        judged = [c for c in mine if c.unresolved is None]
        worst = max(judged, key=lambda c: abs(c.z), default=None)
        table.append(GroupCoverage(
            group=g, n=len(judged), covered=sum(c.covered for c in judged),
            unresolved=tuple(c.unresolved for c in mine if c.unresolved is not None),
            worst=worst,
        ))  # fmt: skip
    return table


def format_table(table: Sequence[GroupCoverage]) -> str:
    """The table as text: group, within 2 sigma / judged, share, unresolved, worst |z|."""
    lines = [f"{'group':20s} {'within 2 sigma':>15s} {'share':>7s} {'unresolved':>10s}  worst z"]
    for g in table:
        worst = f"{g.worst.z:+.2f} ({g.worst.name})" if g.worst is not None else "-"
        lines.append(f"{g.group:20s} {f'{g.covered}/{g.n}':>15s} {100 * g.share:6.1f}% "
                     f"{len(g.unresolved):>10d}  {worst}")  # fmt: skip
    return "\n".join(lines)
