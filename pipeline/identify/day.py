"""The day's identification: choose the runs, fit tendons, actuator and structure, and
assemble the :class:`IdentifiedModel` with its processing records.

:func:`identify_day` runs these phases in order: choose the runs
(:func:`_choose_runs`); the tendons and the actuator, from the first actuator run
(:func:`_identified_actuator`) or, without one, the documented default actuator and a
k_h from the locked tendons' load cells or the nominal ``rig`` record
(:func:`_nominal_actuator`), the actuator path's fits started there (``start_items``:
on a worker while this process fits the velocity chain and the structure), waited for
after the structure's first fit and the masses' scale, and the chosen servo order's
bootstrap refits then started (on the workers while this process fits the structure
again) and waited for at the end; the structure (:func:`_structure_runs`,
:func:`~pipeline.identify.structure.identify_structure`); the masses' scale from the
actuator run's control force (:func:`_mass_scale`), the structure fitted again on the
scaled masses where it is used; the frame's story
stiffnesses, the tendons taken out (:func:`_frame_stiffness`); and the model's standard
errors (:func:`_model_stderr`) and ``identify_structure`` record
(:func:`_structure_step`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.config import IdentifyConfig
from pipeline.data import (
    FrequencyResponse,
    IdentifiedModel,
    Kinematics,
    ProcessingStep,
    RigMeta,
    Trial,
)
from pipeline.formats.outputs import NOT_IDENTIFIED
from pipeline.identify.actuator import ActuatorID, channel_lowpass, finish_actuator_path
from pipeline.identify.actuator_records import (
    TendonsAndActuator,
    actuator_fit_or_error,
    tendons_and_actuator,
)
from pipeline.identify.mass_scale import MassScale, identify_mass_scale
from pipeline.identify.model_choice import (
    CandidateFit,
    StartItems,
    frame_stiffness,
    start_in_order,
    started_map,
)
from pipeline.identify.model_draws import joint_covariance, scalar_covariance
from pipeline.identify.quality import fit_flags
from pipeline.identify.spectra import longest_true_run
from pipeline.identify.structure import (
    IdentificationRun,
    StructureID,
    fit_structure,
    identify_structure,
)
from pipeline.identify.tendons import TendonID, identify_tendon_stiffness
from pipeline.identify.velocity_chain import identify_velocity_chain
from pipeline.physics.models import DEFAULT_ACTUATOR
from pipeline.response import response_samples

log = logging.getLogger(__name__)

__all__ = ["KIND_ACTUATOR", "KIND_STRUCTURE", "identify_day"]


KIND_STRUCTURE = "identification"
KIND_ACTUATOR = "actuator_identification"


# ---------------------------------------------------------------------------- helpers


def _span(kin: Kinematics, arrays: Sequence[np.ndarray | None], what: str) -> slice:
    """Samples with t >= 0 where every array is finite (longest such stretch)."""
    response = response_samples(kin.t_s)
    ok = response.copy()
    for a in arrays:
        if a is None:
            continue
        a = np.asarray(a, float)
        ok &= np.all(np.isfinite(a.reshape(a.shape[0], -1)), axis=1)
    sl = longest_true_run(ok)
    n_ok, n_all = sl.stop - sl.start, int(response.sum())
    if n_ok < n_all:
        log.warning(
            "%s %s: using the longest gap-free stretch, %d of %d samples after start",
            what,
            kin.stem,
            n_ok,
            n_all,
        )
    return sl


def _fs(kin: Kinematics) -> float:
    return float(1.0 / np.median(np.diff(kin.t_s)))


def _describe(trials: Sequence[Trial]) -> str:
    return ", ".join(f"{t.stem}.mcap ({t.meta.kind})" for t in trials) or "(no trials)"


# ---------------------------------------------------------------------------- phases


@dataclass(frozen=True)
class _DayRuns:
    """The day's identification runs and actuator-identification runs, by sequence."""

    id_trials: tuple[Trial, ...]
    act_trials: tuple[Trial, ...]

    @property
    def rig(self) -> RigMeta:
        """The rig record used: the first identification run's."""
        return self.id_trials[0].rig

    @property
    def used(self) -> tuple[Trial, ...]:
        """The trials identified from: every identification run, the first actuator run."""
        return (*self.id_trials, *self.act_trials[:1])


@dataclass(frozen=True)
class _FrameStiffness:
    """Story stiffnesses as tested (fitted) and of the frame alone, with their errors."""

    tested: np.ndarray
    tested_stderr: np.ndarray
    frame: np.ndarray
    frame_stderr: np.ndarray
    frame_K: np.ndarray | None = None


def _choose_runs(trials: Sequence[Trial], kinematics: Mapping[str, Kinematics]) -> _DayRuns:
    """The runs to identify from; raises without an identification run or without the
    kinematics of a run used, warns of runs with another rig record."""
    id_trials = sorted(
        (t for t in trials if t.meta.kind == KIND_STRUCTURE), key=lambda t: t.meta.sequence
    )
    if not id_trials:
        raise ValueError(
            "identify_day: no identification run (kind 'identification') among "
            f"the day's trials: {_describe(trials)}"
        )
    act_trials = sorted(
        (t for t in trials if t.meta.kind == KIND_ACTUATOR), key=lambda t: t.meta.sequence
    )
    for t in (*id_trials, *act_trials[:1]):
        if t.stem not in kinematics:
            raise ValueError(
                f"identify_day: no reconstructed kinematics for {t.stem}.mcap "
                f"({t.meta.kind}); have: {', '.join(sorted(kinematics)) or 'none'}"
            )
    rig = id_trials[0].rig
    for t in (*id_trials, *act_trials):
        if t.rig.floor_masses_kg != rig.floor_masses_kg or t.rig.control_floor != rig.control_floor:
            log.warning(
                "identify_day: %s has another rig record than %s; using %s's",
                t.stem,
                id_trials[0].stem,
                id_trials[0].stem,
            )
    return _DayRuns(id_trials=tuple(id_trials), act_trials=tuple(act_trials))


#: The locked brace of the tendons with ``(k_h, its standard error)``:
#: ``(brace or None, its standard error, step)`` (:func:`_locked_brace`).
BraceOf = Callable[[float, float | None], tuple[float | None, float | None, ProcessingStep]]


@dataclass(frozen=True)
class _StartedActuator:
    """The tendons' k_h and its standard error (known at once), and ``start_refits``:
    waits for the actuator path's fits (which may still be running in a worker), starts
    the chosen servo order's bootstrap refits (``start_items``: on the workers) and
    returns the function that waits for them and gives the tendons and the actuator
    (:class:`TendonsAndActuator`)."""

    k_h: float
    k_h_stderr: float | None
    start_refits: Callable[[], Callable[[], TendonsAndActuator]]


def _ready(ta: TendonsAndActuator) -> _StartedActuator:
    """``ta``, already known, as a :class:`_StartedActuator`."""
    return _StartedActuator(ta.k_h, ta.k_h_stderr, lambda: lambda: ta)


def _identified_actuator(
    act_trials: Sequence[Trial],
    kinematics: Mapping[str, Kinematics],
    rig: RigMeta,
    c: int,
    cfg: IdentifyConfig,
    brace_of: BraceOf,
    start_items: StartItems = start_in_order,
) -> tuple[_StartedActuator, tuple[float | None, float | None, ProcessingStep]]:
    """k_h, then the locked brace (``brace_of``), then the actuator path with the series
    compliance ``1 - brace / k_h`` it implies (0 without a brace), from the first
    actuator-identification run: the path's fits started through ``start_items`` (in a
    worker), the bootstrap's refits started by the result's ``start_refits`` (on the
    workers); returns it and the brace's ``brace_of`` result."""
    at = act_trials[0]
    if len(act_trials) > 1:
        log.info("identify_day: %d actuator runs; using %s", len(act_trials), at.stem)
    kin = kinematics[at.stem]
    fs = _fs(kin)
    cmd = at.daq.get("actuator_cmd")
    raw_xa = at.daq.get("actuator_disp")
    if cmd is None or raw_xa is None:
        raise ValueError(
            f"identify_day: {at.stem}.mcap ({KIND_ACTUATOR}) lacks DAQ channel "
            f"{'actuator_cmd' if cmd is None else 'actuator_disp'}"
        )
    # computed in float64 (the trial holds its samples in SAMPLE_DTYPE)
    cmd, raw_xa = np.asarray(cmd, np.float64), np.asarray(raw_xa, np.float64)
    xa_kin = kin.actuator_disp_m if kin.actuator_disp_m is not None else raw_xa
    sl = _span(
        kin,
        [cmd, raw_xa, xa_kin, kin.control_force_N, kin.rel_disp_m[:, c - 1]],
        "actuator run",
    )
    floor = kin.rel_disp_m[sl, c - 1]
    tendons = identify_tendon_stiffness(kin.control_force_N[sl], xa_kin[sl], floor, fs, config=cfg)
    kh, kh_se = tendons.k_h_N_per_m, tendons.k_h_stderr_N_per_m
    brace = brace_of(kh, kh_se)
    path_args = {
        "cmd_m": cmd[sl],
        "actuator_disp_m": raw_xa[sl],
        "fs_hz": fs,
        "floor_disp_m": floor,
        "series_compliance_ratio": 0.0 if brace[0] is None else 1.0 - brace[0] / kh,
        "cmd_lowpass": channel_lowpass(at, "actuator_cmd"),
        "disp_lowpass": channel_lowpass(at, "actuator_disp"),
        "config": cfg,
        "label": at.stem,
    }
    wait_fits = start_items(actuator_fit_or_error, [path_args])

    def start_refits() -> Callable[[], TendonsAndActuator]:
        fitted = wait_fits()[0]
        wait_refits = (lambda: []) if isinstance(fitted, Exception) else (
            start_items(fitted.refit, fitted.replicates))  # fmt: skip

        def wait() -> TendonsAndActuator:
            refits = wait_refits()
            if isinstance(fitted, Exception):
                raise fitted
            path = finish_actuator_path(fitted, refits)
            return tendons_and_actuator(at, rig, ActuatorID(path=path, tendons=tendons))

        return wait

    return _StartedActuator(kh, kh_se, start_refits), brace


def _locked_tendon_kh(
    t0: Trial, kin: Kinematics, c: int, cfg: IdentifyConfig, *, brace: bool = False
) -> TendonID | None:
    """k_h from the load cells of a locked identification run, if it has them and the
    fit succeeds (else ``None``, with a warning if the fit failed): the force on the
    tendons' stretch ``x_a - x_c``, or with ``brace`` on the control floor's
    displacement alone (the stiffness the structure feels, the piston's own motion
    included)."""
    F = kin.control_force_N
    if not (np.any(np.isfinite(F)) and np.nanstd(F) > 0):
        return None
    sl = _span(kin, [F, kin.rel_disp_m[:, c - 1]], "locked-tendon k_h")
    xa = None if brace or kin.actuator_disp_m is None else kin.actuator_disp_m[sl]
    if xa is not None and not np.all(np.isfinite(xa)):
        xa = None
    try:
        return identify_tendon_stiffness(F[sl], xa, kin.rel_disp_m[sl, c - 1], _fs(kin), config=cfg)
    except ValueError as exc:
        log.warning("identify_day: k_h from %s's load cells failed: %s", t0.stem, exc)
        return None


#: The locked brace (:func:`_locked_brace`) is taken apart from k_h when the two differ
#: by more than this many standard errors and by more than :data:`BRACE_MIN_REL_DIFF`.
#: Measured: the shear rig's locked piston does not move (2 um RMS, the transducer's
#: noise), and the two agree within 0.001 % (z = 0.0-0.1); the frame rig's oil column
#: lets the piston move 0.14 mm RMS, and the brace is 11 % below k_h (z = -370).
BRACE_MIN_Z = 5.0
BRACE_MIN_REL_DIFF = 0.01


def _locked_brace(
    t0: Trial, kin: Kinematics, c: int, cfg: IdentifyConfig, k_h: float, k_h_se: float | None
) -> tuple[float | None, float | None, ProcessingStep]:
    """The tendons' stiffness as the structure feels it in the locked identification
    run ``t0`` (the load cells' force on the control floor's displacement), and whether
    it differs from k_h: the tendons in series with the actuator's oil column and
    mounts. Returns ``(brace, its standard error, step)``; the brace is ``None`` where it
    does not differ (:data:`BRACE_MIN_Z`, :data:`BRACE_MIN_REL_DIFF`): k_h is then the
    stiffness the structure feels."""
    fit = _locked_tendon_kh(t0, kin, c, cfg, brace=True)
    if fit is None:
        step = ProcessingStep(
            "identify_locked_brace",
            {"status": NOT_IDENTIFIED, "reason": f"no load-cell fit on {t0.stem}"},
        )
        return None, None, step
    b, b_se = fit.k_h_N_per_m, fit.k_h_stderr_N_per_m
    se = math.hypot(b_se, k_h_se or 0.0)
    z = (b - k_h) / se if se > 0 else math.copysign(math.inf, b - k_h)
    rel = b / k_h - 1.0
    used = abs(z) > BRACE_MIN_Z and abs(rel) > BRACE_MIN_REL_DIFF
    step = ProcessingStep(
        "identify_locked_brace",
        {
            "source": f"load cells against the control floor's displacement, {t0.stem}",
            "locked_brace_N_per_m": b,
            "stderr_N_per_m": b_se,
            "k_h_N_per_m": k_h,
            "z": z,
            "rel_diff_pct": 100.0 * rel,
            "criterion": f"|z| > {BRACE_MIN_Z:g} and |brace / k_h - 1| > "
            f"{100 * BRACE_MIN_REL_DIFF:g} %",
            "series_compliance": used,
        },
    )
    if used:
        log.info(
            "identify_day: the locked brace %.6g N/m is %.1f %% from k_h %.6g N/m (z = %.1f):"
            " the tendons act in series with a compliance; the locked structure uses it",
            b,
            100.0 * rel,
            k_h,
            z,
        )
    return (b, b_se, step) if used else (None, None, step)


def _nominal_actuator(
    trials: Sequence[Trial],
    t0: Trial,
    kinematics: Mapping[str, Kinematics],
    rig: RigMeta,
    c: int,
    cfg: IdentifyConfig,
    kh_from_load_cells: bool = True,
) -> TendonsAndActuator:
    """Without an actuator run (or with the control floor's displacement unmeasured):
    the documented default actuator, and k_h from the load cells of the first
    identification run ``t0`` (tendons locked) or, when ``kh_from_load_cells`` is false
    or they cannot tell, the rig record."""
    log.warning(
        "identify_day: no actuator identification run (kind %r) among %s: the "
        "actuator is the documented default and k_h is not identified from it",
        KIND_ACTUATOR,
        _describe(trials),
    )
    actuator = DEFAULT_ACTUATOR
    kh = rig.tendon_horizontal_stiffness_N_per_m
    kh_se: float | None = None
    kh_source = "nominal rig record"
    if cfg.kh_from_locked_tendons and kh_from_load_cells:
        td = _locked_tendon_kh(t0, kinematics[t0.stem], c, cfg)
        if td is not None:
            kh, kh_se = td.k_h_N_per_m, td.k_h_stderr_N_per_m
            kh_source = f"load cells of the locked identification run {t0.stem}"
    tendons_step = ProcessingStep(
        "identify_tendons",
        {
            "status": NOT_IDENTIFIED
            if kh_source == "nominal rig record"
            else "from locked tendons (no actuator run)",
            "source": kh_source,
            "k_h_N_per_m": kh,
        },
    )
    actuator_step = ProcessingStep(
        "identify_actuator",
        {
            "status": NOT_IDENTIFIED,
            "reason": "no actuator_identification run",
            "bandwidth_hz": actuator.bandwidth_hz,
            "delay_s": actuator.delay_s,
            "gain": actuator.gain,
        },
    )
    return TendonsAndActuator(
        k_h=kh,
        k_h_stderr=kh_se,
        actuator=actuator,
        steps=(tendons_step, actuator_step),
        stderr={},
        frfs={},
    )


def _structure_runs(
    id_trials: Sequence[Trial], kinematics: Mapping[str, Kinematics]
) -> list[IdentificationRun]:
    """The identification runs' reconstructed signals, each on its longest gap-free
    stretch after the start."""
    runs = []
    for t in id_trials:
        kin = kinematics[t.stem]
        # a floor without a displacement transducer: the accelerations alone (the FRF
        # model is fitted to every output it is given, each floor's or none)
        disp = None if kin.floors_without_displacement else kin.rel_disp_m
        sl = _span(kin, [kin.base_acc_m_s2, kin.abs_acc_m_s2, disp], "identification run")
        runs.append(
            IdentificationRun(
                label=t.stem,
                fs_hz=_fs(kin),
                base_acc_m_s2=kin.base_acc_m_s2[sl],
                abs_acc_m_s2=kin.abs_acc_m_s2[sl],
                rel_disp_m=None if disp is None else disp[sl],
            )
        )
    return runs


def _frame_stiffness(
    sid: StructureID, kh: float, kh_se: float | None, c: int, mass_rel_se: float = 0.0
) -> _FrameStiffness:
    """The frame's story stiffnesses: the fitted ones less the tendons' k_h on story 1
    when the tendons act on floor 1 (else the fit already excludes them); raises if
    one is not positive. ``mass_rel_se`` is the masses' relative standard error from
    their scale (the fitted stiffnesses scale with it), added to the fit's."""
    k_fit = np.asarray(sid.story_stiffness_N_per_m, float)
    se_k = np.hypot(np.asarray(sid.stderr["story_stiffness_N_per_m"], float), k_fit * mass_rel_se)
    general = sid.structure_model == "general" and sid.stiffness_K_N_per_m is not None
    frame_K, k_frame = frame_stiffness(
        sid.masses_kg, kh, c,
        tested_K=sid.stiffness_K_N_per_m if general else None, tested_story_N_per_m=k_fit,
    )  # fmt: skip
    if frame_K is not None and np.any(np.linalg.eigvalsh(frame_K) <= 0):
        raise ValueError(
            f"identify_day: the frame's stiffness {frame_K.tolist()} N/m is not "
            f"positive definite (k_h {kh:.6g} N/m)"
        )
    se_frame = se_k.copy()
    if frame_K is not None or c == 1:
        # the brace comes off the control floor's story (of the general K, or of story 1)
        se_frame[c - 1] = math.hypot(se_k[c - 1], kh_se or 0.0)
    if np.any(k_frame <= 0):
        raise ValueError(
            f"identify_day: frame story stiffness {k_frame.tolist()} N/m is not "
            f"positive (tested {k_fit.tolist()}, k_h {kh:.6g} N/m)"
        )
    return _FrameStiffness(tested=k_fit, tested_stderr=se_k, frame=k_frame,
                           frame_stderr=se_frame, frame_K=frame_K)  # fmt: skip


def _model_stderr(
    ta: TendonsAndActuator,
    sid: StructureID,
    k: _FrameStiffness,
    c: int,
    scale: MassScale | None,
) -> dict[str, Any]:
    """The model's ``stderr``: actuator, k_h, the mass scale and the masses (where
    fitted: the ratios' and the applied scale's errors), stiffnesses (tested when the
    tendons act on floor 1, frame), frequencies, damping ratios, then the Jacobian
    ones."""
    stderr: dict[str, Any] = dict(ta.stderr)
    rel = 0.0 if scale is None else scale.applied_rel_stderr
    if scale is not None:
        stderr["mass_scale"] = scale.stderr
    if "masses_kg" in sid.stderr or rel > 0:
        ratio_se = np.asarray(sid.stderr.get("masses_kg", np.zeros(sid.masses_kg.size)), float)
        stderr["masses_kg"] = np.hypot(ratio_se, np.asarray(sid.masses_kg, float) * rel)
    if ta.k_h_stderr is not None:
        stderr["tendon_horizontal_stiffness_N_per_m"] = ta.k_h_stderr
    if c == 1:
        stderr["tested_story_stiffness_N_per_m"] = k.tested_stderr
    stderr["story_stiffness_N_per_m"] = k.frame_stderr
    stderr["frequencies_hz"] = sid.stderr["frequencies_hz"]
    stderr["damping_ratios"] = sid.stderr["damping_ratios"]
    k_key = "tested_story_stiffness_N_per_m" if c == 1 else "story_stiffness_N_per_m"
    stderr[f"{k_key}_statistical"] = sid.stderr_statistical["story_stiffness_N_per_m"]
    for key in ("frequencies_hz", "damping_ratios"):
        stderr[f"{key}_statistical"] = sid.stderr_statistical[key]
    if "stiffness_K_N_per_m" in sid.stderr:
        # upper triangle, row by row; the tendons' k_h error on the control floor's entry
        K_upper = np.asarray(sid.stiffness_K_N_per_m, float)[np.triu_indices(sid.masses_kg.size)]
        stderr["stiffness_K_N_per_m_upper"] = np.hypot(
            np.asarray(sid.stderr["stiffness_K_N_per_m"], float), np.abs(K_upper) * rel
        )
    for key, val in sid.stderr_jacobian.items():
        stderr[f"{key}_jacobian"] = val
    return stderr


def _structure_step(
    id_trials: Sequence[Trial], sid: StructureID, k: _FrameStiffness
) -> ProcessingStep:
    """The ``identify_structure`` record."""
    return ProcessingStep(
        "identify_structure",
        {
            "sources": [t.stem for t in id_trials],
            "initial": dict(sid.initial),
            **sid.fit,
            "tested_story_stiffness_N_per_m": k.tested.tolist(),
            "stderr": "statistical (see stderr_statistical) x birge_ratio; NaN for the "
            "damping of a mode the record does not resolve",
            "damping_resolution": dict(sid.damping_resolution),
        },
    )


def _mass_scale(
    runs: _DayRuns,
    kinematics: Mapping[str, Kinematics],
    structure: CandidateFit,
    locked_k: float,
    c: int,
    cfg: IdentifyConfig,
) -> tuple[MassScale | None, ProcessingStep]:
    """The masses' scale from the first actuator run's control force
    (:mod:`pipeline.identify.mass_scale`) on the fitted ``structure`` (its masses,
    ``K`` and ``C``), and its ``identify_mass_scale`` record; ``None`` without an
    actuator run, a measured force or the floors' accelerations (the weighed masses
    stay)."""
    if not runs.act_trials:
        reason = "no actuator_identification run"
        return None, ProcessingStep(
            "identify_mass_scale", {"status": NOT_IDENTIFIED, "reason": reason}
        )
    at = runs.act_trials[0]
    kin = kinematics[at.stem]
    F = kin.control_force_N
    if not (np.any(np.isfinite(F)) and np.nanstd(F) > 0):
        reason = f"no measured control force in {at.stem}"
        return None, ProcessingStep(
            "identify_mass_scale", {"status": NOT_IDENTIFIED, "reason": reason}
        )
    sl = _span(kin, [F, kin.abs_acc_m_s2], "mass scale")
    try:
        scale = identify_mass_scale(
            F[sl],
            kin.abs_acc_m_s2[sl],
            _fs(kin),
            masses_kg=structure.masses_kg,
            tested_K_N_per_m=np.array(structure.K, float),
            damping_C=structure.C,
            locked_brace_N_per_m=locked_k,
            control_floor=c,
            config=cfg,
            label=at.stem,
        )
    except (ValueError, np.linalg.LinAlgError) as exc:
        log.warning("identify_day: no mass scale from %s: %s", at.stem, exc)
        reason = f"{at.stem}: {exc}"
        return None, ProcessingStep(
            "identify_mass_scale", {"status": NOT_IDENTIFIED, "reason": reason}
        )
    if scale.used:
        log.info(
            "identify_day: the masses are %.5f +- %.2g x the weighed ones (z = %.1f, from "
            "the control force of %s): masses, stiffness and damping scaled",
            scale.scale,
            scale.stderr,
            scale.z,
            at.stem,
        )
    else:
        log.info("identify_day: the weighed masses kept: %s", scale.reason)
    return scale, ProcessingStep("identify_mass_scale", scale.record())


def _merged_frfs(
    *parts: Mapping[str, tuple[FrequencyResponse, ...]],
) -> dict[str, tuple[FrequencyResponse, ...]]:
    """The fits' FRFs by trial stem, each trial's in the order of ``parts``."""
    out: dict[str, tuple[FrequencyResponse, ...]] = {}
    for part in parts:
        for stem, frfs in part.items():
            out[stem] = (*out.get(stem, ()), *frfs)
    return out


# ---------------------------------------------------------------------------- the day


def _control_floor_unmeasured(
    runs: _DayRuns, kinematics: Mapping[str, Kinematics], c: int
) -> list[str]:
    """The runs used whose control floor ``c`` has no displacement transducer (logged:
    the tendons and the actuator are then not identified)."""
    unmeasured = [
        t.stem
        for t in (*runs.act_trials, *runs.id_trials)
        if c in kinematics[t.stem].floors_without_displacement
    ]
    if unmeasured:
        log.warning(
            "identify_day: the control floor %d has no displacement transducer in %s: "
            "the tendons and the actuator are not identified (documented default actuator, "
            "nominal k_h)",
            c,
            ", ".join(unmeasured),
        )
    return unmeasured


def identify_day(
    trials: Sequence[Trial],
    kinematics: Mapping[str, Kinematics],
    config: IdentifyConfig | None = None,
    start_items: StartItems = start_in_order,
) -> tuple[IdentifiedModel, dict[str, tuple[FrequencyResponse, ...]]]:
    """Identify the day's rig from its identification and actuator-identification runs.

    Parameters
    ----------
    trials
        The day's ingested trials (any kinds; the ones of ``kind`` "identification"
        and "actuator_identification" are used; masses and control floor from the
        ``rig`` record).
    kinematics
        Reconstructed kinematics by trial stem (needed for the runs used).
    config
        Settings (:class:`IdentifyConfig`).
    start_items
        How the independent work runs: the actuator path's fits, started before the
        structure's fits, then its bootstrap's refits, started after the first one,
        and the structure's jackknife or bootstrap refits (default: here, in order).

    Returns
    -------
    model, frfs
        The :class:`IdentifiedModel` (frame story stiffnesses, tendons' k_h, damping C,
        tested frequencies, damping ratios and mode shapes, actuator, standard errors,
        source trials, steps) and the measured-vs-model FRFs by trial stem.

    Raises
    ------
    ValueError
        No identification run (the message lists the day's files and kinds), or the
        kinematics of a run used is missing.
    """
    cfg = config or IdentifyConfig()
    runs = _choose_runs(trials, kinematics)
    rig = runs.rig
    masses = np.asarray(rig.floor_masses_kg, dtype=float)
    c = int(rig.control_floor)
    unmeasured_c = _control_floor_unmeasured(runs, kinematics, c)
    t0 = runs.id_trials[0]

    def brace_of(
        kh: float, kh_se: float | None
    ) -> tuple[float | None, float | None, ProcessingStep]:
        return _locked_brace(t0, kinematics[t0.stem], c, cfg, kh, kh_se)

    braced: tuple[float | None, float | None, ProcessingStep]

    if unmeasured_c:
        started = _ready(_nominal_actuator(trials, t0, kinematics, rig, c, cfg,
                                           kh_from_load_cells=False))  # fmt: skip
        braced = (None, None, ProcessingStep("identify_locked_brace", {"status": NOT_IDENTIFIED}))
    elif runs.act_trials:
        started, braced = _identified_actuator(runs.act_trials, kinematics, rig, c, cfg,
                                               brace_of, start_items)  # fmt: skip
    else:
        started = _ready(_nominal_actuator(trials, t0, kinematics, rig, c, cfg))
        braced = brace_of(started.k_h, started.k_h_stderr)
    brace, brace_se, brace_step = braced
    # while the actuator path is fitted (a worker): the velocity chain and the structure
    chain, chain_step, chain_frfs = identify_velocity_chain(runs.used, kinematics, cfg)
    # what the structure felt from the tendons in the (locked) identification runs
    kh, kh_se = started.k_h, started.k_h_stderr
    locked_k, locked_se = (kh, kh_se) if brace is None else (brace, brace_se)
    structure_runs = _structure_runs(runs.id_trials, kinematics)
    added = 0.0 if c == 1 else locked_k
    # the fit first, its errors' refits (start_items) only for the structure kept
    fitted = fit_structure(structure_runs, masses, config=cfg, added_stiffness_N_per_m=added,
                           control_floor=c, jacobian_errors=False)  # fmt: skip
    scale, scale_step = (
        (None, ProcessingStep("identify_mass_scale", {"status": NOT_IDENTIFIED}))
        if unmeasured_c
        else _mass_scale(runs, kinematics, fitted.chosen, locked_k, c, cfg)
    )
    # the actuator's fits done (a worker), its bootstrap's refits on the workers while
    # this process fits the structure again on the scaled masses
    wait_actuator = started.start_refits()
    # with the masses scaled, the fit again on them: K and C scale with them (exactly
    # where the added stiffness is 0; the locked brace elsewhere is in N/m, not scaled)
    factor = scale.scale if scale is not None and scale.used else None
    sid = identify_structure(
        structure_runs, fitted.chosen.masses_kg * (1.0 if factor is None else factor), config=cfg,
        added_stiffness_N_per_m=added, control_floor=c, map_items=started_map(start_items),
        fitted=fitted if factor is None else None,
    )  # fmt: skip
    rel = 0.0 if scale is None else scale.applied_rel_stderr
    k = _frame_stiffness(sid, locked_k, locked_se, c, rel)
    ta = wait_actuator()
    frfs = _merged_frfs(ta.frfs, sid.frf, {s: (f,) for s, f in chain_frfs.items()})
    fit_steps = (_structure_step(runs.id_trials, sid, k), *ta.steps)
    model = IdentifiedModel(
        masses_kg=np.asarray(sid.masses_kg, float),
        story_stiffness_N_per_m=k.frame,
        tendon_horizontal_stiffness_N_per_m=float(ta.k_h),
        damping_C=sid.damping_C,
        frequencies_hz=sid.frequencies_hz,
        damping_ratios=sid.damping_ratios,
        mode_shapes=sid.mode_shapes,
        actuator=ta.actuator,
        control_floor=c,
        stderr={
            **_model_stderr(ta, sid, k, c, scale),
            **({} if brace_se is None else {"locked_brace_stiffness_N_per_m": brace_se}),
        },
        source_trials=tuple(t.stem for t in runs.used),
        steps=(*fit_steps, brace_step, scale_step, chain_step),
        structure_model=sid.structure_model,
        stiffness_K_N_per_m=k.frame_K,
        locked_brace_stiffness_N_per_m=brace,
        weighed_masses_kg=masses,
        mass_scale=None if scale is None else scale.scale,
        mass_scale_used=bool(scale is not None and scale.used),
        **_uncertainty(sid, ta, brace, brace_se),
        velocity_chain=chain,
    )
    return dataclasses.replace(model, flags=fit_flags(model)), frfs


def _uncertainty(
    sid: StructureID, ta: TendonsAndActuator, brace: float | None, brace_se: float | None
) -> dict[str, Any]:
    """The model's ``covariance`` (one block a fit: the structure, k_h, the locked brace,
    the actuator) and the fits' ``residual_spectrum``."""
    return {
        "covariance": joint_covariance(
            [
                sid.covariance,
                scalar_covariance("tendon_horizontal_stiffness_N_per_m", ta.k_h, ta.k_h_stderr),
                None
                if brace is None
                else scalar_covariance("locked_brace_stiffness_N_per_m", brace, brace_se),
                ta.covariance,
            ]
        ),
        "residual_spectrum": {
            "structure": dict(sid.residual_spectrum),
            **({"actuator": dict(ta.residual_spectrum)} if ta.residual_spectrum else {}),
        },
    }
