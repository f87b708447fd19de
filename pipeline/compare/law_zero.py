"""The law-zero reference of Table 1: the controller on, its law's output held at zero.

Under the brace-cancelling command formulation (``x_cmd = x_c + u / k_h``, a
``controller`` record without ``command_formulation``) a controller whose law outputs
zero commands the piston to follow the control floor: the tendons' passive brace is
cancelled and the structure is the bare frame, not the braced one of the uncontrolled
trials. A controlled trial's reduction against the uncontrolled trial then contains
what the brace's removal alone does (issue 22). Per excitation block with such a
trial, :func:`law_zero_references` simulates the identified loop with that trial's
controller timing and formulation and a zero law, driven by the block's uncontrolled
trial's measured table acceleration; Table 1 gains its rows
(:func:`law_zero_table_rows`, law :data:`LAW_ZERO`, simulated values only), and every
controlled trial's reductions are also given against it (:func:`law_zero_comparison`;
the experiment's against the measured uncontrolled peak times the simulated ratio of
the law-zero peak to the uncontrolled one, so that experiment is compared with
experiment). A reduction cell whose sign differs between the two baselines is marked
(:func:`law_zero_sign_marks`, kind :data:`SIGN_FLIP`).

Under the paper's formulation (``x_cmd = u / k_h``) a zero law output leaves the
piston still and the brace in place: the law-zero reference is the uncontrolled
structure itself, and no row is added (docs/outputs.md, "The law-zero reference").
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.compare.marks import CellMark
from pipeline.compare.peaks import (
    SOURCES,
    TABLE1_COLUMNS,
    TABLE1_EXTRA_COLUMNS,
    day_control_floor,
    earthquake_trials,
    find_reference,
    last_day_cached,
    peak_records,
    reduction_pct,
)
from pipeline.data import G_M_S2, DayReportInput, SimulationResult, TrialResult, find_step
from pipeline.physics.control import BRACE_CANCELLING, NoControl
from pipeline.physics.design import TendonDesignCase
from pipeline.physics.ground_motion import GroundMotion
from pipeline.physics.models import frame_model, identified_actuator
from pipeline.physics.recorded_controller import command_formulation
from pipeline.physics.simulate import DigitalController, VelocityChain
from pipeline.response import response_rows

__all__ = [
    "LAW_ZERO",
    "LAW_ZERO_COLUMNS",
    "SIGN_FLIP",
    "LawZeroReference",
    "identified_loop_case",
    "law_zero_comparison",
    "law_zero_references",
    "law_zero_sign_marks",
    "law_zero_simulation",
    "law_zero_table_rows",
    "loop_job_inputs",
    "measured_ground",
    "resimulated_chain",
    "with_law_zero_rows",
    "with_sign_marks",
]

#: The law name of Table 1's law-zero rows.
LAW_ZERO = "law_zero"
#: The mark kind of a reduction whose sign flips between the two baselines.
SIGN_FLIP = "law_zero_sign_flip"
#: The reductions of :func:`law_zero_comparison`: (column against the uncontrolled
#: trial, column against the law-zero reference, the peak they reduce).
_REDUCTIONS = (
    ("disp_reduction_pct", "disp_reduction_vs_law_zero_pct", "peak_rel_disp_cm"),
    ("acc_reduction_pct", "acc_reduction_vs_law_zero_pct", "peak_abs_acc_g"),
)
#: The columns of :func:`law_zero_comparison`.
LAW_ZERO_COLUMNS: tuple[str, ...] = (
    *TABLE1_COLUMNS[:7],  # trial_id, excitation, excitation_scale, law, order, floor, source
    "stem",
    "reference_stem",
    "law_zero_stem",
    "disp_reduction_pct",
    "disp_reduction_vs_law_zero_pct",
    "acc_reduction_pct",
    "acc_reduction_vs_law_zero_pct",
    "sign_flips",
)


@dataclass(frozen=True)
class LawZeroReference:
    """One block's law-zero reference: the uncontrolled trial whose table motion drives
    it (``reference``), the controlled trial whose controller record (timing,
    formulation) it runs (``controller_trial``), and the simulation (``simulation``,
    on the simulation grid from the first instant ``t >= 0`` of the record)."""

    reference: TrialResult
    controller_trial: TrialResult
    simulation: SimulationResult

    @property
    def stem(self) -> str:
        """The rows' stem: the uncontrolled trial's, ``-law-zero`` appended."""
        return f"{self.reference.outcome.stem}-law-zero"

    @property
    def trial_id(self) -> str:
        """The rows' trial id: the uncontrolled trial's, ``/law-zero`` appended."""
        assert self.reference.meta is not None
        return f"{self.reference.meta.trial_id}/law-zero"


def measured_ground(result: TrialResult) -> GroundMotion:
    """A trial's measured table acceleration from ``t >= 0`` (gaps 0), as a record."""
    kin = result.kinematics
    if kin is None:
        raise ValueError(f"{result.outcome.stem}: no kinematics, no measured table motion")
    keep = response_rows(kin.t_s)
    t = np.asarray(kin.t_s, dtype=float)[keep]
    acc = np.nan_to_num(np.asarray(kin.base_acc_m_s2, dtype=float)[keep])
    return GroundMotion(name=result.outcome.stem, dt_s=float(np.median(np.diff(t))),
                        acc_m_s2=acc, source="measured table acceleration")  # fmt: skip


def resimulated_chain(sim: SimulationResult) -> VelocityChain | None:
    """The analog velocity chain re-simulation read the law's velocities through (its
    ``sensor_model_feedback`` step); None where it read the exact states."""
    step = find_step(sim.steps, "sensor_model_feedback")
    if step is None:
        return None
    p = step.params
    return VelocityChain(float(p["chain_lowpass_hz"]), int(p["chain_lowpass_order"]),
                         float(p["differentiator_hz"]))  # fmt: skip


def loop_job_inputs(
    day: DayReportInput, controller_trial: TrialResult
) -> tuple[DayReportInput, TrialResult]:
    """What :func:`identified_loop_case` reads of ``day`` and ``controller_trial``, for a
    job sent to a worker: the day with its model and settings but no trials, and the
    trial's records (outcome, metadata, controller, rig) without its signals."""
    r = controller_trial
    return (
        DayReportInput(day.day, (), day.model, settings=dict(day.settings)),
        TrialResult(outcome=r.outcome, meta=r.meta, controller=r.controller, rig=r.rig),
    )


def identified_loop_case(
    day: DayReportInput, ground: GroundMotion, controller_trial: TrialResult,
    velocity_chain: VelocityChain | None = None,
) -> TendonDesignCase:  # fmt: skip
    """The identified tendon loop as a design case (:class:`TendonDesignCase`), run as
    re-simulation runs ``controller_trial``: its controller timing (rate, delay; as many
    plant steps a sample as re-simulation takes for ``ground``'s rate), its command
    formulation, the ``k_h`` of its rig record as the command stiffness, the law
    reading its velocities through ``velocity_chain`` (None: the exact states), driven
    by ``ground``. Its ``run`` reports the force the law applies (the piston's under
    the paper's formulation, as Table 1 shows it)."""
    model, c = day.model, controller_trial.controller
    if model is None or c is None:
        raise ValueError("the identified loop needs the model and a controller record")
    substeps = max(1, math.ceil((1.0 / ground.dt_s) / c.sample_rate_hz - 1e-9))
    k_h = float(model.tendon_horizontal_stiffness_N_per_m)
    rig = controller_trial.rig
    return TendonDesignCase(
        model=frame_model(model),
        ground=ground,
        controller=DigitalController(c.sample_rate_hz, c.delay_samples, substeps),
        actuator=identified_actuator(model),
        tendon_horizontal_stiffness_N_per_m=k_h,
        command_stiffness_N_per_m=k_h if rig is None else rig.tendon_horizontal_stiffness_N_per_m,
        velocity_chain=velocity_chain,
        command_formulation=command_formulation(c),
    )


def law_zero_simulation(
    day: DayReportInput, reference: TrialResult, controller_trial: TrialResult
) -> SimulationResult:
    """The identified tendon loop (:func:`identified_loop_case`) with
    ``controller_trial``'s controller timing and command formulation, its law's output
    zero, driven by ``reference``'s measured table acceleration. Its
    ``control_force_N`` is the tendon force (the actuator's lag behind the floor it
    follows)."""
    if day.model is None or controller_trial.controller is None or reference.kinematics is None:
        raise ValueError("a law-zero reference needs the model, a controller record and "
                         "the uncontrolled trial's kinematics")  # fmt: skip
    # the law's output is zero: the stiffness it would be divided by does not matter
    return identified_loop_case(day, measured_ground(reference), controller_trial).run(NoControl())


@last_day_cached
def law_zero_references(day: DayReportInput) -> dict[tuple[str, float], LawZeroReference]:
    """Per excitation block ``(excitation, scale)`` that has an uncontrolled trial with
    kinematics and a controlled trial under the brace-cancelling formulation, its
    law-zero reference (the block's first such trial's controller record); empty
    without an identified model. The last day's are kept (the report asks several
    times: :func:`~pipeline.compare.peaks.last_day_cached`)."""
    return _references(day)


def _references(day: DayReportInput) -> dict[tuple[str, float], LawZeroReference]:
    out: dict[tuple[str, float], LawZeroReference] = {}
    if day.model is None:
        return out
    for r in earthquake_trials(day):
        ref = find_reference(day, r)
        if r.meta is None or r.controller is None or ref is None or ref.kinematics is None:
            continue
        key = (r.meta.excitation, float(r.meta.excitation_scale))
        if key in out or command_formulation(r.controller) != BRACE_CANCELLING:
            continue
        out[key] = LawZeroReference(ref, r, law_zero_simulation(day, ref, r))
    return out


def _sim_peaks(sim: SimulationResult, floor: int, control_floor: int) -> dict[str, float]:
    """The law-zero simulation's peaks (t >= 0) on one floor, Table 1's units."""
    i = floor - 1
    force = float(np.max(np.abs(sim.control_force_N))) / 1e3 if floor == control_floor else math.nan
    return {
        "peak_rel_disp_cm": float(np.max(np.abs(sim.rel_disp_m[:, i]))) * 100.0,
        "peak_abs_acc_g": float(np.max(np.abs(sim.abs_acc_m_s2[:, i]))) / G_M_S2,
        "peak_control_force_kN": force,
    }


def law_zero_table_rows(
    day: DayReportInput, references: dict[tuple[str, float], LawZeroReference] | None = None
) -> pd.DataFrame:
    """Table 1's law-zero rows (columns of :data:`TABLE1_COLUMNS` and the extra ones):
    per reference one row per floor and source, law :data:`LAW_ZERO`, the simulated
    peaks on the ``sim`` rows (the ``exp`` rows empty: nothing was measured) and their
    reductions against the block's simulated uncontrolled trial (what the brace's
    removal alone gives)."""
    refs = law_zero_references(day) if references is None else references
    control_floor = day_control_floor(day)
    rows = []
    for (excitation, scale), z in refs.items():
        unc = {(x["floor"], x["source"]): x for x in peak_records(day, z.reference, control_floor)}
        n = z.simulation.rel_disp_m.shape[1]
        for source in SOURCES:
            for floor in range(1, n + 1):
                nan = dict.fromkeys(("peak_rel_disp_cm", "peak_abs_acc_g"), math.nan)
                p = _sim_peaks(z.simulation, floor, control_floor) if source == "sim" else {
                    **nan, "peak_control_force_kN": math.nan}  # fmt: skip
                u = unc.get((floor, source), {})
                rows.append({
                    "trial_id": z.trial_id, "excitation": excitation, "excitation_scale": scale,
                    "law": LAW_ZERO, "order": pd.NA, "floor": floor, "source": source, **p,
                    "disp_reduction_pct": reduction_pct(
                        p["peak_rel_disp_cm"], u.get("peak_rel_disp_cm", math.nan)),
                    "acc_reduction_pct": reduction_pct(
                        p["peak_abs_acc_g"], u.get("peak_abs_acc_g", math.nan)),
                    "stem": z.stem, "name": "law-zero reference", "flags": "",
                })  # fmt: skip
    df = pd.DataFrame(rows, columns=[*TABLE1_COLUMNS, *TABLE1_EXTRA_COLUMNS])
    df["order"] = df["order"].astype("Int64")
    return df


def law_zero_comparison(
    day: DayReportInput, references: dict[tuple[str, float], LawZeroReference] | None = None
) -> pd.DataFrame:
    """Every controlled trial's reductions (per floor and source) against the
    uncontrolled trial and against its block's law-zero reference, and which of them
    change sign between the two (``sign_flips``: ``disp``, ``acc``, both, or empty):
    columns :data:`LAW_ZERO_COLUMNS`, rows in Table 1's order; empty for a day without
    law-zero references (the paper's formulation). The simulated reduction is against
    the law-zero simulation; the experiment's against the measured uncontrolled peak
    times the simulated law-zero / uncontrolled ratio of the same floor."""
    refs = law_zero_references(day) if references is None else references
    control_floor = day_control_floor(day)
    rows = []
    for r in earthquake_trials(day):
        if r.meta is None or r.controller is None or r.meta.control_law == "none":
            continue
        z = refs.get((r.meta.excitation, float(r.meta.excitation_scale)))
        if z is None or command_formulation(r.controller) != BRACE_CANCELLING:
            continue
        unc = {(x["floor"], x["source"]): x for x in peak_records(day, z.reference, control_floor)}
        for rec in peak_records(day, r, control_floor):
            floor, source = int(rec["floor"]), str(rec["source"])
            zero = _sim_peaks(z.simulation, floor, control_floor)
            row: dict[str, object] = {
                "trial_id": r.meta.trial_id, "stem": r.outcome.stem,
                "excitation": r.meta.excitation, "excitation_scale": float(r.meta.excitation_scale),
                "law": r.meta.control_law, "order": r.controller.order, "floor": floor,
                "source": source, "reference_stem": z.reference.outcome.stem,
                "law_zero_stem": z.stem,
            }  # fmt: skip
            flips = []
            for vs_unc, vs_zero, peak in _REDUCTIONS:
                u = float(unc.get((floor, source), {}).get(peak, math.nan))
                ref_zero = zero[peak]
                if source == "exp":  # the measured uncontrolled peak, scaled as simulated
                    u_sim = float(unc.get((floor, "sim"), {}).get(peak, math.nan))
                    ref_zero = u * zero[peak] / u_sim if u_sim > 0 else math.nan
                row[vs_unc] = reduction_pct(float(rec[peak]), u)
                row[vs_zero] = reduction_pct(float(rec[peak]), ref_zero)
                a, b = float(row[vs_unc]), float(row[vs_zero])  # type: ignore[arg-type]
                if math.isfinite(a) and math.isfinite(b) and a * b < 0:
                    flips.append(vs_unc.split("_")[0])
            row["sign_flips"] = " ".join(flips)
            rows.append(row)
    df = pd.DataFrame(rows, columns=list(LAW_ZERO_COLUMNS))
    df["order"] = df["order"].astype("Int64")
    return df


def law_zero_sign_marks(
    comparison: pd.DataFrame,
) -> dict[tuple[str, int, str], tuple[CellMark, ...]]:
    """Marks (kind :data:`SIGN_FLIP`) on the Table 1 reduction cells whose sign differs
    against the law-zero reference (:func:`law_zero_comparison`), keyed like
    :func:`pipeline.compare.table1_marks`."""
    out: dict[tuple[str, int, str], tuple[CellMark, ...]] = {}
    for rec in comparison.to_dict("records"):
        marks = []
        for vs_unc, _, _ in _REDUCTIONS:
            if vs_unc.split("_")[0] in str(rec["sign_flips"]).split():
                text = ("the sign flips against the law-zero reference (controller on, "
                        "law output zero; the day page's table gives the value)")  # fmt: skip
                marks.append(CellMark(vs_unc, SIGN_FLIP, text, str(rec["stem"])))
        if marks:
            out[(str(rec["stem"]), int(rec["floor"]), str(rec["source"]))] = tuple(marks)
    return out


def with_law_zero_rows(t1: pd.DataFrame, zero_rows: pd.DataFrame) -> pd.DataFrame:
    """Table 1 with the law-zero rows (:func:`law_zero_table_rows`) inserted after the
    uncontrolled trial each was driven by (its stem without ``-law-zero``)."""
    if zero_rows.empty:
        return t1
    parts = []
    for stem, rows in t1.groupby("stem", sort=False):
        parts.append(rows)
        parts.append(zero_rows[zero_rows["stem"] == f"{stem}-law-zero"])
    out = pd.concat([p for p in parts if not p.empty], ignore_index=True)
    out["order"] = out["order"].astype("Int64")
    out["floor"] = out["floor"].astype("int64")
    return out[list(t1.columns)]


def with_sign_marks(
    marks: Mapping[tuple[str, int, str], Sequence[CellMark]], day: DayReportInput
) -> dict[tuple[str, int, str], tuple[CellMark, ...]]:
    """Table 1's marks (:func:`pipeline.compare.table1_marks`) with the sign-flip marks
    of :func:`law_zero_sign_marks` added to their cells."""
    out = {k: tuple(v) for k, v in marks.items()}
    for key, extra in law_zero_sign_marks(law_zero_comparison(day)).items():
        out[key] = (*out.get(key, ()), *extra)
    return out
