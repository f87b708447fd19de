"""The day's records checked against each other and against the identified model.

* :func:`duplicate_ids`: files of the day that share a ``trial_id`` (the first
  processed and flagged ``duplicate_trial_id``, the others fail).
* :func:`rig_record_flags`: a trial whose ``rig`` record differs from the day's (the
  record most of the day's trials carry; a tie goes to the earliest) gets a
  ``rig_record`` flag naming the keys and both values; it marks every cell of that
  trial (the record's angle turns the load cells into the control force, its masses and
  tendons feed the re-simulation).
* :func:`model_rig_flags`: the rig record against the model identified from the data:
  the masses against the mass scale fitted from the measured control force
  (:mod:`pipeline.identify.mass_scale`, dynamic over the record's masses), the tendon
  geometry (``n k_c cos^2(theta)``) against the identified ``k_h``; beyond
  :data:`MASS_SCALE_TOL` or :data:`K_H_TOL` a ``rig_record`` flag on the model (topics
  ``/model/masses``, ``/model/tendons``: every simulated cell of the day).
* :func:`reference_choice_flags`: a controlled trial whose record and scale have
  several uncontrolled trials says which one its reductions are against (a note,
  ``reference_choice``, marking no cell).
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from pipeline.data import (
    DayReportInput,
    FlagKind,
    IdentifiedModel,
    QualityFlag,
    RigMeta,
    Trial,
    TrialOutcome,
    TrialResult,
)

__all__ = [
    "K_H_TOL",
    "MASS_SCALE_TOL",
    "DuplicateId",
    "duplicate_ids",
    "model_rig_flags",
    "reference_choice_flags",
    "rig_record_flags",
    "with_flags",
    "with_model_rig_flags",
    "with_reference_notes",
]

#: ``rig_record`` on the masses when the mass scale fitted from the measured control
#: force differs from 1 by more than this. Measured: 1.0304 on the committed (frame)
#: day, whose dynamic masses are 2-3 % above the weighed ones (docs/virtual-lab.md);
#: 1.0004 on the shear day. Masses 10 % off in the record give 0.936.
MASS_SCALE_TOL = 0.05
#: ``rig_record`` on the tendons when the identified ``k_h`` over the record's
#: ``n k_c cos^2(theta)`` differs from 1 by more than this. Measured: 0.974 on the
#: committed day, 0.986 on the shear day (the catalogue's k_c is +-3 %); a recorded
#: angle of 30 degrees instead of 36 gives about 0.91.
K_H_TOL = 0.07

_RIG_FIELDS = (
    "n_stories",
    "floor_masses_kg",
    "n_tendons",
    "tendon_angle_deg",
    "tendon_stiffness_N_per_m",
    "control_floor",
)


@dataclass(frozen=True)
class DuplicateId:
    """A trial whose trial_id another file of the day also uses: its flag, and whether
    it is the first file of its group (in run order: processed and flagged; the others
    fail, since which of them is right cannot be known from the files)."""

    flag: QualityFlag
    first: bool


def duplicate_ids(trials: dict[str, Trial]) -> dict[str, DuplicateId]:
    """stem -> :class:`DuplicateId`, for the trials whose trial_id another file also
    uses."""
    groups: dict[str, list[str]] = {}
    for s in sorted(trials):
        groups.setdefault(trials[s].meta.trial_id, []).append(s)
    out = {}
    for tid, stems in groups.items():
        if len(stems) > 1:
            for i, s in enumerate(stems):
                others = ", ".join(f"{o}.mcap" for o in stems if o != s)
                flag = QualityFlag(
                    FlagKind.DUPLICATE_TRIAL_ID, detail=f"trial_id {tid!r} also in {others}"
                )
                out[s] = DuplicateId(flag, i == 0)
    return out


def _rig_key(rig: RigMeta) -> tuple[object, ...]:
    return tuple(getattr(rig, f) for f in _RIG_FIELDS)


def rig_record_flags(trials: Mapping[str, Trial]) -> dict[str, QualityFlag]:
    """``stem -> rig_record`` flag for every trial whose rig record is not the day's."""
    if len(trials) < 2:
        return {}
    stems = sorted(trials)
    counts = Counter(_rig_key(trials[s].rig) for s in stems)
    top = max(counts.values())
    day_key = next(_rig_key(trials[s].rig) for s in stems if counts[_rig_key(trials[s].rig)] == top)
    holder = next(s for s in stems if _rig_key(trials[s].rig) == day_key)
    out: dict[str, QualityFlag] = {}
    for s in stems:
        key = _rig_key(trials[s].rig)
        if key == day_key:
            continue
        diffs = [
            f"{name} {mine!r} (the day's: {theirs!r})"
            for name, mine, theirs in zip(_RIG_FIELDS, key, day_key, strict=True)
            if mine != theirs
        ]
        out[s] = QualityFlag(
            FlagKind.RIG_RECORD,
            detail=f"the rig record differs from the day's ({counts[day_key]} of "
            f"{len(stems)} trials, e.g. {holder}): {'; '.join(diffs)}",
        )
    return out


def model_rig_flags(model: IdentifiedModel, rig: RigMeta) -> tuple[QualityFlag, ...]:
    """The rig record's masses and tendon geometry against the identified model."""
    flags: list[QualityFlag] = []
    scale = model.mass_scale
    if scale is not None and np.isfinite(scale) and abs(scale - 1.0) > MASS_SCALE_TOL:
        se = model.stderr.get("mass_scale") if model.stderr else None
        flags.append(
            QualityFlag(
                FlagKind.RIG_RECORD,
                "/model/masses",
                detail=f"the measured control force gives masses {scale:.4f} x the rig "
                f"record's {list(rig.floor_masses_kg)} kg"
                + (f" (+- {se:.4f})" if se is not None else "")
                + f", beyond 1 +- {MASS_SCALE_TOL:g}: the record's masses are not the rig's",
                values=(("mass_scale", float(scale)),),
            )
        )
    nominal = rig.tendon_horizontal_stiffness_N_per_m
    kh = float(model.tendon_horizontal_stiffness_N_per_m)
    if nominal > 0 and np.isfinite(kh) and abs(kh / nominal - 1.0) > K_H_TOL:
        flags.append(
            QualityFlag(
                FlagKind.RIG_RECORD,
                "/model/tendons",
                detail=f"identified k_h {kh:.6g} N/m is {kh / nominal:.4f} x the rig record's "
                f"n k_c cos^2(theta) = {nominal:.6g} N/m ({rig.n_tendons} tendons, "
                f"{rig.tendon_stiffness_N_per_m:.6g} N/m, {rig.tendon_angle_deg:g} deg), "
                f"beyond 1 +- {K_H_TOL:g}: the record's tendon geometry is not the rig's",
                values=(("k_h_ratio", kh / nominal),),
            )
        )
    return tuple(flags)


def reference_choice_flags(day: DayReportInput) -> dict[str, QualityFlag]:
    """``stem -> reference_choice`` note for each controlled trial whose record and
    scale have uncontrolled earthquake trials outside its baseline (the mean of the
    first uncontrolled repeat group: one trial, or its repeats): says what the baseline
    is and names the others. Repeats of one uncontrolled test alone are no choice."""
    from pipeline.compare.peaks import reference_group, same_block  # the report's rule

    out: dict[str, QualityFlag] = {}
    for r in day.trials:
        refs = reference_group(day, r)
        if not refs or r.meta is None or refs[0].meta is None:
            continue
        ref = refs[0]
        assert ref.meta is not None
        others = [
            q.outcome.stem
            for q in day.trials
            if q is not r
            and not any(q is x for x in refs)
            and q.meta is not None
            and q.meta.kind == "earthquake"
            and q.meta.control_law == "none"
            and same_block(q, r)
        ]
        if len(refs) > 1:
            runs = ", ".join(f"{q.outcome.stem}" for q in refs)
            what = f"the mean of the uncontrolled repeats {runs}"
        else:
            what = f"{ref.outcome.stem} ({ref.meta.trial_id}), the first uncontrolled trial"
        if others:
            out[r.outcome.stem] = QualityFlag(
                FlagKind.REFERENCE_CHOICE,
                detail=f"reductions against {what} of {ref.meta.excitation!r} x "
                f"{ref.meta.excitation_scale:g}; also uncontrolled: {', '.join(others)}",
            )
    return out


def with_flags(
    outcomes: Mapping[str, TrialOutcome], *flags: Mapping[str, QualityFlag]
) -> dict[str, TrialOutcome]:
    """The outcomes with each mapping's flags (``stem -> flag``) added to their trials'."""
    out = dict(outcomes)
    for group in flags:
        for s, f in group.items():
            if s in out:
                out[s] = dataclasses.replace(out[s], flags=out[s].flags.merged((f,)))
    return out


def with_model_rig_flags(
    model: IdentifiedModel | None, trials: Mapping[str, Trial]
) -> IdentifiedModel | None:
    """The model with :func:`model_rig_flags` against the rig record of its first
    source trial (of the day's trials) added to its flags; None stays None."""
    if model is None:
        return None
    rig = next((trials[s].rig for s in model.source_trials if s in trials), None)
    flags = model_rig_flags(model, rig) if rig is not None else ()
    return dataclasses.replace(model, flags=(*model.flags, *flags)) if flags else model


def with_reference_notes(
    results_of: Callable[[Mapping[str, TrialOutcome]], list[TrialResult]],
    outcomes: Mapping[str, TrialOutcome],
    day: str,
    model: IdentifiedModel | None,
) -> tuple[list[TrialResult], dict[str, TrialOutcome]]:
    """The day's results and outcomes with :func:`reference_choice_flags` added
    (``results_of`` makes the results of outcomes)."""
    results = results_of(outcomes)
    notes = reference_choice_flags(DayReportInput(day, tuple(results), model))
    if not notes:
        return results, dict(outcomes)
    outcomes = with_flags(outcomes, notes)
    return results_of(outcomes), outcomes
