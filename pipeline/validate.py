"""Validation against a virtual lab's truth: the only module that reads ``truth/``.

A virtual lab writes, beside a day's raw logs (RAW_FORMAT.md)::

    truth/<stem>.parquet   t_s, floor<i>_rel_disp_m, floor<i>_rel_vel_m_s,
                           floor<i>_abs_acc_m_s2, control_force_N, base_acc_m_s2
                           on the DAQ sample instants
    truth/rig.toml         the true masses, frame story stiffnesses, tendons' k_h,
                           damping (C and modal ratios), natural frequencies as tested,
                           actuator bandwidth, delay and gain

Processing never calls this module; the orchestrator's final validation step does
(:func:`validate_day`), and only where ``truth/`` exists. What it measures:

* reconstruction (:func:`validate_kinematics`): per floor, RMS and peak error of every
  estimate (relative displacement, every velocity estimate, absolute acceleration) and
  of the control force and base acceleration, also relative to the true RMS (%), and
  the error of the peak value (%), the quantity Table 1 reports;
* identification (:func:`validate_model`): identified vs true frequencies, damping
  ratios, story stiffnesses, k_h (%), actuator delay (ms), bandwidth and gain (%),
  against the project's targets (:data:`TARGETS`);
* re-simulation (:func:`validate_simulation`), where given: the same errors of the
  re-simulated response against the true one.

Time matching: the truth is on the DAQ instants, so samples are matched on ``t_s``
(equal within 1e-9 s). Where they are not (another time base), the truth is linearly
interpolated onto the estimate's instants, and the result says so (``time_match``).
"""

from __future__ import annotations

import logging
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.data import IdentifiedModel, Kinematics, SimulationResult, TrialResult
from pipeline.io import to_jsonable

log = logging.getLogger(__name__)

__all__ = [
    "TARGETS",
    "TIME_TOLERANCE_S",
    "Truth",
    "TruthRig",
    "error_stats",
    "load_truth",
    "validate_day",
    "validate_kinematics",
    "validate_model",
    "validate_simulation",
]

#: Two time stamps within this are the same DAQ instant.
TIME_TOLERANCE_S = 1e-9

#: Identification targets on the virtual lab (DESIGN.md / the identify brief).
TARGETS: Mapping[str, float] = {
    "frequencies_pct": 0.5,
    "damping_ratios_pct": 25.0,
    "story_stiffness_pct": 1.0,
    "tendon_horizontal_stiffness_pct": 1.0,
    "actuator_delay_ms": 2.0,
}


# ------------------------------------------------------------------------------ truth


def _flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _lookup(flat: Mapping[str, Any], candidates: tuple[str, ...]) -> Any:
    """The first candidate key present, exactly or as a dotted suffix (``a.b.key``)."""
    for c in candidates:
        if c in flat:
            return flat[c]
    for c in candidates:
        hits = [k for k in flat if k.endswith("." + c)]
        if hits:
            return flat[sorted(hits, key=len)[0]]
    return None


_KEYS: Mapping[str, tuple[str, ...]] = {
    "masses_kg": ("structure.masses_kg", "masses_kg"),
    "frame_story_stiffness_N_per_m": (
        "structure.frame_story_stiffness_N_per_m",
        "frame_story_stiffness_N_per_m",
        "story_stiffness_N_per_m",
    ),
    "tested_story_stiffness_N_per_m": (
        "structure.tested_story_stiffness_N_per_m",
        "tested_story_stiffness_N_per_m",
    ),
    "tendon_horizontal_stiffness_N_per_m": (
        "tendons.horizontal_stiffness_N_per_m",
        "tendon_horizontal_stiffness_N_per_m",
        "horizontal_stiffness_N_per_m",
    ),
    "damping_ratios": ("structure.damping_ratios", "damping_ratios"),
    "damping_C": ("structure.damping_C_N_s_per_m", "damping_C_N_s_per_m", "damping_C"),
    "frequencies_hz": ("structure.frequencies_hz", "frequencies_hz"),
    "mode_shapes": ("structure.mode_shapes", "mode_shapes"),
    "control_floor": ("structure.control_floor", "control_floor"),
    "actuator_bandwidth_hz": ("actuator.bandwidth_hz", "actuator_bandwidth_hz"),
    "actuator_delay_s": ("actuator.delay_s", "actuator_delay_s"),
    "actuator_gain": ("actuator.gain", "actuator_gain"),
}

_REQUIRED = (
    "masses_kg",
    "frame_story_stiffness_N_per_m",
    "tendon_horizontal_stiffness_N_per_m",
    "frequencies_hz",
)


@dataclass(frozen=True)
class TruthRig:
    """The true rig of ``truth/rig.toml`` (SI). Optional entries are ``None`` when the
    file does not hold them; ``raw`` is the parsed file."""

    masses_kg: np.ndarray
    frame_story_stiffness_N_per_m: np.ndarray
    tendon_horizontal_stiffness_N_per_m: float
    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray | None = None
    damping_C: np.ndarray | None = None
    tested_story_stiffness_N_per_m: np.ndarray | None = None
    mode_shapes: np.ndarray | None = None
    control_floor: int = 1
    actuator_bandwidth_hz: float | None = None
    actuator_delay_s: float | None = None
    actuator_gain: float | None = None
    raw: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = "rig.toml") -> TruthRig:
        """Parse the truth rig record (key names as the virtual lab writes them, flat
        or in ``[structure]``/``[tendons]``/``[actuator]`` tables)."""
        flat = _flatten(data)
        got = {name: _lookup(flat, cands) for name, cands in _KEYS.items()}
        missing = [n for n in _REQUIRED if got[n] is None]
        if missing:
            raise ValueError(
                f"{source}: missing {', '.join(missing)} (looked for keys "
                + "; ".join(" or ".join(_KEYS[n]) for n in missing)
                + ")"
            )

        def vec(name: str) -> np.ndarray | None:
            v = got[name]
            if v is None:
                return None
            try:
                return np.asarray(v, dtype=float)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{source}: {name} is not numeric: {v!r}") from exc

        def num(name: str) -> float | None:
            v = got[name]
            if v is None:
                return None
            try:
                return float(v)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{source}: {name} is not a number: {v!r}") from exc

        masses = vec("masses_kg")
        k = vec("frame_story_stiffness_N_per_m")
        f = vec("frequencies_hz")
        kh = num("tendon_horizontal_stiffness_N_per_m")
        assert masses is not None and k is not None and f is not None and kh is not None
        if not masses.shape == k.shape == f.shape:
            raise ValueError(
                f"{source}: masses_kg {masses.shape}, frame_story_stiffness_N_per_m "
                f"{k.shape} and frequencies_hz {f.shape} differ in length"
            )
        cf = got["control_floor"]
        return cls(
            masses_kg=masses,
            frame_story_stiffness_N_per_m=k,
            tendon_horizontal_stiffness_N_per_m=kh,
            frequencies_hz=f,
            damping_ratios=vec("damping_ratios"),
            damping_C=vec("damping_C"),
            tested_story_stiffness_N_per_m=vec("tested_story_stiffness_N_per_m"),
            mode_shapes=vec("mode_shapes"),
            control_floor=int(cf) if cf is not None else 1,
            actuator_bandwidth_hz=num("actuator_bandwidth_hz"),
            actuator_delay_s=num("actuator_delay_s"),
            actuator_gain=num("actuator_gain"),
            raw=dict(data),
        )


@dataclass(frozen=True)
class Truth:
    """A day's truth: the true rig and the true signals by trial stem."""

    day_dir: Path
    rig: TruthRig
    trials: Mapping[str, pd.DataFrame]


def load_truth(day_dir: str | Path) -> Truth | None:
    """Read ``<day_dir>/truth/``: ``rig.toml`` and every ``<stem>.parquet``.

    Returns
    -------
    Truth or None
        ``None`` when the day has no ``truth/`` folder (a real lab).

    Raises
    ------
    ValueError
        ``truth/`` exists but ``rig.toml`` is missing or malformed, or a parquet file
        cannot be read or has no ``t_s`` column (the message names the file).
    """
    tdir = Path(day_dir) / "truth"
    if not tdir.is_dir():
        return None
    rig_path = tdir / "rig.toml"
    if not rig_path.is_file():
        raise ValueError(f"{rig_path}: not found (the truth folder has no rig record)")
    try:
        data = tomllib.loads(rig_path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{rig_path}: not valid TOML: {exc}") from exc
    rig = TruthRig.from_mapping(data, str(rig_path))
    trials: dict[str, pd.DataFrame] = {}
    for p in sorted(tdir.glob("*.parquet")):
        try:
            df = pd.read_parquet(p)
        except Exception as exc:  # pyarrow raises several types
            raise ValueError(f"{p}: cannot read the truth table: {exc}") from exc
        if "t_s" not in df.columns:
            raise ValueError(f"{p}: truth table has no t_s column (columns: {list(df.columns)})")
        trials[p.stem] = df
    return Truth(day_dir=Path(day_dir), rig=rig, trials=trials)


# ---------------------------------------------------------------------- signal errors


def error_stats(estimate: np.ndarray, true: np.ndarray) -> dict[str, Any]:
    """Errors of an estimated signal against the true one (samples where both finite).

    Keys: ``rms_err``, ``peak_err`` (max |error|), ``bias`` (mean error), ``true_rms``,
    ``true_peak`` and ``est_peak`` (max |x|), ``rms_err_pct`` (100 rms_err / true_rms),
    ``peak_value_err_pct`` (100 (est_peak - true_peak) / true_peak), ``n_samples`` and
    ``n_missing`` (samples where the estimate is not finite). Units are the signal's.
    """
    e = np.asarray(estimate, dtype=float)
    t = np.asarray(true, dtype=float)
    if e.shape != t.shape:
        raise ValueError(f"error_stats: estimate {e.shape} and truth {t.shape} differ in shape")
    ok = np.isfinite(e) & np.isfinite(t)
    n_missing = int(np.sum(np.isfinite(t) & ~np.isfinite(e)))
    if not ok.any():
        return {"n_samples": 0, "n_missing": n_missing}
    d = e[ok] - t[ok]
    true_rms = float(np.sqrt(np.mean(t[ok] ** 2)))
    true_peak = float(np.max(np.abs(t[ok])))
    est_peak = float(np.max(np.abs(e[ok])))
    rms_err = float(np.sqrt(np.mean(d**2)))
    return {
        "rms_err": rms_err,
        "peak_err": float(np.max(np.abs(d))),
        "bias": float(np.mean(d)),
        "true_rms": true_rms,
        "true_peak": true_peak,
        "est_peak": est_peak,
        "rms_err_pct": 100.0 * rms_err / true_rms if true_rms > 0 else math.nan,
        "peak_value_err_pct": 100.0 * (est_peak - true_peak) / true_peak
        if true_peak > 0
        else math.nan,
        "n_samples": int(ok.sum()),
        "n_missing": n_missing,
    }


def _match_time(
    t_est: np.ndarray, truth_df: pd.DataFrame, t_min_s: float | None
) -> tuple[np.ndarray, Any, dict[str, Any]]:
    """Estimate sample indices to compare and a function giving the truth there."""
    t_true = np.asarray(truth_df["t_s"], dtype=float)
    t_est = np.asarray(t_est, dtype=float)
    keep = np.ones(t_est.size, dtype=bool)
    if t_min_s is not None:
        keep &= t_est >= t_min_s - TIME_TOLERANCE_S
    if t_true.size == 0:
        raise ValueError("truth table has no samples")
    keep &= (t_est >= t_true[0] - TIME_TOLERANCE_S) & (t_est <= t_true[-1] + TIME_TOLERANCE_S)
    idx_est = np.flatnonzero(keep)
    if idx_est.size == 0:
        raise ValueError(
            f"no common time span: estimate {t_est[0]:.6g}-{t_est[-1]:.6g} s, "
            f"truth {t_true[0]:.6g}-{t_true[-1]:.6g} s"
        )
    te = t_est[idx_est]
    j = np.clip(np.searchsorted(t_true, te), 1, t_true.size - 1)
    j = np.where(np.abs(t_true[j - 1] - te) <= np.abs(t_true[j] - te), j - 1, j)
    j = np.where(t_true.size == 1, 0, j)
    dt = np.abs(t_true[j] - te)
    max_dt = float(dt.max())
    if max_dt <= TIME_TOLERANCE_S:
        info = {"time_match": "exact", "max_dt_s": max_dt}

        def at(col: str) -> np.ndarray:
            return np.asarray(truth_df[col], dtype=float)[j]
    else:
        info = {
            "time_match": "interpolated",
            "max_dt_s": max_dt,
            "note": "truth instants differ from the estimate's by up to "
            f"{max_dt:.3g} s: truth linearly interpolated onto the estimate's instants",
        }
        log.info("validation: %s", info["note"])

        def at(col: str) -> np.ndarray:
            return np.interp(te, t_true, np.asarray(truth_df[col], dtype=float))

    info["n_samples"] = int(idx_est.size)
    info["t_span_s"] = [float(te[0]), float(te[-1])]
    return idx_est, at, info


def _require(truth_df: pd.DataFrame, col: str, what: str) -> None:
    if col not in truth_df.columns:
        raise ValueError(f"truth table for {what} has no column {col!r}")


def _summary(
    per_floor: Mapping[str, Mapping[str, Any]], force: Mapping[str, Any] | None, methods: list[str]
) -> dict[str, Any]:
    def worst(q: str, key: str = "rms_err_pct", sub: str | None = None) -> float:
        vals = []
        for fl in per_floor.values():
            d = fl.get(q)
            if d is None:
                continue
            if sub is not None:
                d = d.get(sub)
                if d is None:
                    continue
            v = d.get(key)
            if v is not None and math.isfinite(v):
                vals.append(abs(v))
        return max(vals) if vals else math.nan

    out: dict[str, Any] = {
        "disp_rms_err_pct": worst("rel_disp"),
        "vel_rms_err_pct": worst("rel_vel", sub="best"),
        "acc_rms_err_pct": worst("abs_acc"),
        "peak_disp_err_pct": worst("rel_disp", "peak_value_err_pct"),
        "peak_acc_err_pct": worst("abs_acc", "peak_value_err_pct"),
    }
    if force is not None:
        out["force_rms_err_pct"] = force.get("rms_err_pct", math.nan)
        out["peak_force_err_pct"] = force.get("peak_value_err_pct", math.nan)
    if methods:
        out["vel_rms_err_pct_by_method"] = {m: worst("rel_vel", sub=m) for m in methods}
    return out


def validate_kinematics(
    kin: Kinematics, truth_df: pd.DataFrame, *, t_min_s: float | None = 0.0
) -> dict[str, Any]:
    """Reconstruction errors of one trial against its truth table.

    Parameters
    ----------
    kin
        The reconstructed kinematics.
    truth_df
        ``truth/<stem>.parquet`` (see the module docstring).
    t_min_s
        Compare from this trial time on (default 0: the start event; the quiet
        pre-start data would only dilute the RMS); ``None`` for every sample.

    Returns
    -------
    dict
        ``floors``: per ``floor<i>``: ``rel_disp``, ``abs_acc`` (each
        :func:`error_stats`) and ``rel_vel``: one entry per velocity estimate plus
        ``best`` (``kin.rel_vel_m_s``); ``control_force``, ``base_acc``; the time
        matching (``time_match``, ``max_dt_s``, ``n_samples``, ``t_span_s``, maybe
        ``note``); and the headline numbers, worst over floors, at the top level
        (``disp_rms_err_pct``, ``vel_rms_err_pct``, ``acc_rms_err_pct``,
        ``force_rms_err_pct``, ``peak_disp_err_pct``, ...). JSON-ready.
    """
    idx, at, info = _match_time(kin.t_s, truth_df, t_min_s)
    n = kin.n_stories
    floors: dict[str, dict[str, Any]] = {}
    methods = list(kin.velocity_estimates_m_s)
    for i in range(n):
        fl = f"floor{i + 1}"
        for col in (f"{fl}_rel_disp_m", f"{fl}_rel_vel_m_s", f"{fl}_abs_acc_m_s2"):
            _require(truth_df, col, kin.stem)
        vel = {"best": error_stats(kin.rel_vel_m_s[idx, i], at(f"{fl}_rel_vel_m_s"))}
        for m, v in kin.velocity_estimates_m_s.items():
            vel[m] = error_stats(np.asarray(v)[idx, i], at(f"{fl}_rel_vel_m_s"))
        floors[fl] = {
            "rel_disp": error_stats(kin.rel_disp_m[idx, i], at(f"{fl}_rel_disp_m")),
            "rel_vel": vel,
            "abs_acc": error_stats(kin.abs_acc_m_s2[idx, i], at(f"{fl}_abs_acc_m_s2")),
        }
    out: dict[str, Any] = {**info, "floors": floors}
    force = None
    if "control_force_N" in truth_df.columns:
        force = error_stats(np.asarray(kin.control_force_N)[idx], at("control_force_N"))
        out["control_force"] = force
    if "base_acc_m_s2" in truth_df.columns:
        out["base_acc"] = error_stats(np.asarray(kin.base_acc_m_s2)[idx], at("base_acc_m_s2"))
    out.update(_summary(floors, force, methods))
    return to_jsonable(out)


def validate_simulation(
    sim: SimulationResult, truth_df: pd.DataFrame, *, t_min_s: float | None = 0.0
) -> dict[str, Any]:
    """Errors of a re-simulation against the true response (as
    :func:`validate_kinematics`, one velocity: ``rel_vel.best``)."""
    idx, at, info = _match_time(sim.t_s, truth_df, t_min_s)
    n = sim.rel_disp_m.shape[1]
    floors: dict[str, dict[str, Any]] = {}
    for i in range(n):
        fl = f"floor{i + 1}"
        for col in (f"{fl}_rel_disp_m", f"{fl}_rel_vel_m_s", f"{fl}_abs_acc_m_s2"):
            _require(truth_df, col, sim.stem or "the simulation")
        floors[fl] = {
            "rel_disp": error_stats(sim.rel_disp_m[idx, i], at(f"{fl}_rel_disp_m")),
            "rel_vel": {"best": error_stats(sim.rel_vel_m_s[idx, i], at(f"{fl}_rel_vel_m_s"))},
            "abs_acc": error_stats(sim.abs_acc_m_s2[idx, i], at(f"{fl}_abs_acc_m_s2")),
        }
    out: dict[str, Any] = {**info, "floors": floors, "feedback": sim.feedback}
    force = None
    if "control_force_N" in truth_df.columns:
        force = error_stats(np.asarray(sim.control_force_N)[idx], at("control_force_N"))
        out["control_force"] = force
    out.update(_summary(floors, force, []))
    return to_jsonable(out)


# ------------------------------------------------------------------- identification


def _pct(identified: Any, true: Any) -> np.ndarray:
    a = np.asarray(identified, dtype=float)
    b = np.asarray(true, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return 100.0 * (a - b) / b


def _compare(identified: Any, true: Any, target_pct: float | None = None) -> dict[str, Any]:
    err = _pct(identified, true)
    out: dict[str, Any] = {
        "true": np.asarray(true, dtype=float),
        "identified": np.asarray(identified, dtype=float),
        "error_pct": err,
        "max_abs_error_pct": float(np.nanmax(np.abs(err))) if err.size else math.nan,
    }
    if target_pct is not None:
        out["target_pct"] = target_pct
        out["within_target"] = bool(np.all(np.abs(err) <= target_pct))
    return out


def validate_model(model: IdentifiedModel, truth_rig: TruthRig) -> dict[str, Any]:
    """Identified model against the true rig.

    Returns
    -------
    dict
        ``frequencies_hz``, ``damping_ratios``, ``story_stiffness_N_per_m`` (frame),
        ``tested_story_stiffness_N_per_m`` (frame + k_h at floor 1),
        ``tendon_horizontal_stiffness_N_per_m``, ``masses_kg``: each ``{true,
        identified, error_pct, max_abs_error_pct[, target_pct, within_target]}``;
        ``actuator_delay_s`` (``error_ms``, ``target_ms``), ``actuator_bandwidth_hz``,
        ``actuator_gain`` (%), ``damping_C`` (relative Frobenius error, %),
        ``not_identified`` (model parts taken from nominal values), ``all_within_target``.
        JSON-ready.

    Raises
    ------
    ValueError
        The model and the truth have different numbers of floors.
    """
    n_true = truth_rig.masses_kg.size
    n = np.asarray(model.masses_kg).size
    if n != n_true:
        raise ValueError(f"validate_model: model has {n} floors, truth/rig.toml has {n_true}")
    not_identified = [
        s.name for s in model.steps if str(s.params.get("status", "")) == "nominal, not identified"
    ]
    out: dict[str, Any] = {
        "frequencies_hz": _compare(
            model.frequencies_hz, truth_rig.frequencies_hz, TARGETS["frequencies_pct"]
        ),
        "story_stiffness_N_per_m": _compare(
            model.story_stiffness_N_per_m,
            truth_rig.frame_story_stiffness_N_per_m,
            TARGETS["story_stiffness_pct"],
        ),
        "tendon_horizontal_stiffness_N_per_m": _compare(
            model.tendon_horizontal_stiffness_N_per_m,
            truth_rig.tendon_horizontal_stiffness_N_per_m,
            TARGETS["tendon_horizontal_stiffness_pct"],
        ),
        "masses_kg": _compare(model.masses_kg, truth_rig.masses_kg),
    }
    if truth_rig.damping_ratios is not None:
        out["damping_ratios"] = _compare(
            model.damping_ratios, truth_rig.damping_ratios, TARGETS["damping_ratios_pct"]
        )
    c = int(model.control_floor) - 1
    k_t = np.asarray(model.story_stiffness_N_per_m, dtype=float).copy()
    if c == 0:
        k_t[0] += model.tendon_horizontal_stiffness_N_per_m
        true_t = truth_rig.tested_story_stiffness_N_per_m
        if true_t is None:
            true_t = truth_rig.frame_story_stiffness_N_per_m.copy()
            true_t[0] += truth_rig.tendon_horizontal_stiffness_N_per_m
        out["tested_story_stiffness_N_per_m"] = _compare(
            k_t, true_t, TARGETS["story_stiffness_pct"]
        )
    if truth_rig.damping_C is not None and truth_rig.damping_C.shape == (n, n):
        dC = np.asarray(model.damping_C, float) - truth_rig.damping_C
        out["damping_C"] = {
            "rel_frobenius_err_pct": 100.0
            * float(np.linalg.norm(dC) / np.linalg.norm(truth_rig.damping_C))
        }
    act = model.actuator
    if truth_rig.actuator_delay_s is not None:
        err_ms = 1e3 * (act.delay_s - truth_rig.actuator_delay_s)
        out["actuator_delay_s"] = {
            "true": truth_rig.actuator_delay_s,
            "identified": act.delay_s,
            "error_ms": err_ms,
            "target_ms": TARGETS["actuator_delay_ms"],
            "within_target": bool(abs(err_ms) <= TARGETS["actuator_delay_ms"]),
        }
    if truth_rig.actuator_bandwidth_hz is not None:
        out["actuator_bandwidth_hz"] = _compare(act.bandwidth_hz, truth_rig.actuator_bandwidth_hz)
    if truth_rig.actuator_gain is not None:
        out["actuator_gain"] = _compare(act.gain, truth_rig.actuator_gain)
    out["not_identified"] = not_identified
    out["all_within_target"] = all(
        v.get("within_target", True) for v in out.values() if isinstance(v, dict)
    )
    return to_jsonable(out)


# ------------------------------------------------------------------------------ day


def validate_day(
    day_dir: str | Path,
    kinematics: Mapping[str, Kinematics] | Sequence[TrialResult],
    model: IdentifiedModel | None,
    *,
    simulations: Mapping[str, SimulationResult] | None = None,
    truth: Truth | None = None,
    t_min_s: float | None = 0.0,
) -> dict[str, Any]:
    """The ``validation`` block of ``summary.json`` (OUTPUTS.md), JSON-ready.

    Parameters
    ----------
    day_dir
        The raw day folder (``truth/`` inside it).
    kinematics
        Reconstructed kinematics by trial stem, or the day's
        :class:`~pipeline.data.TrialResult` list (their ``kinematics`` and
        ``simulation`` are used; trials without kinematics are skipped).
    model
        The identified model (``None`` if identification failed).
    simulations
        Optional re-simulations by trial stem (added to those of the trial results).
    truth
        Already loaded truth (default: :func:`load_truth` of ``day_dir``).
    t_min_s
        See :func:`validate_kinematics`.

    Returns
    -------
    dict
        ``{}`` when the day has no truth; else ``truth_dir``, ``reconstruction``
        (per stem, :func:`validate_kinematics`), ``identification``
        (:func:`validate_model`, or absent), ``simulation`` (per stem, where given),
        ``targets`` and ``notes`` (trials without truth, failures of a comparison).
    """
    tr = truth if truth is not None else load_truth(day_dir)
    if tr is None:
        return {}
    kins: dict[str, Kinematics] = {}
    sims_in: dict[str, SimulationResult] = {}
    if isinstance(kinematics, Mapping):
        kins = dict(kinematics)
    else:
        for r in kinematics:
            if r.kinematics is not None:
                kins[r.outcome.stem] = r.kinematics
            if r.simulation is not None:
                sims_in[r.outcome.stem] = r.simulation
    sims_in.update(simulations or {})
    notes: list[str] = []
    recon: dict[str, Any] = {}
    for stem in sorted(kins):
        df = tr.trials.get(stem)
        if df is None:
            notes.append(f"{stem}: no truth/{stem}.parquet")
            continue
        try:
            recon[stem] = validate_kinematics(kins[stem], df, t_min_s=t_min_s)
        except ValueError as exc:
            notes.append(f"{stem}: reconstruction not validated: {exc}")
    out: dict[str, Any] = {"truth_dir": "truth", "reconstruction": recon}
    if model is not None:
        try:
            out["identification"] = validate_model(model, tr.rig)
        except ValueError as exc:
            notes.append(f"identification not validated: {exc}")
    else:
        notes.append("no identified model to validate")
    if sims_in:
        sims: dict[str, Any] = {}
        for stem in sorted(sims_in):
            df = tr.trials.get(stem)
            if df is None:
                continue
            try:
                sims[stem] = validate_simulation(sims_in[stem], df, t_min_s=t_min_s)
            except ValueError as exc:
                notes.append(f"{stem}: simulation not validated: {exc}")
        out["simulation"] = sims
    out["targets"] = dict(TARGETS)
    out["notes"] = notes
    return to_jsonable(out)
