"""Metadata: the ``trial``, ``rig``, ``controller`` and ``trial_end`` records and each
channel's metadata, parsed and validated.

``trial`` is required (``format_version`` must be "1"), so is ``rig``; ``controller``
is required unless ``control_law`` is "none"; a missing ``trial_end`` gives status
``cut_off``. JSON-valued keys are parsed, unknown keys kept in ``extra``, ``u_max_kN``
and ``tendon_stiffness_kN_per_m`` converted to N. Problems that make the file unusable
raise :class:`~pipeline.ingest.errors.IngestError`; repeated records and an unknown end
status become ``bad_metadata`` flags.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.data import (
    UNIT_TO_SI,
    ChannelInfo,
    ControllerMeta,
    FlagKind,
    QualityFlag,
    RigMeta,
    TrialMeta,
)
from pipeline.formats.raw import (
    ADC_BITS_KEY,
    ADC_BITS_LIMITS,
    CONTROL_LAWS,
    DAQ_PREFIX,
    END_STATUSES,
    FORMAT_VERSION,
    META_CONTROLLER,
    META_RIG,
    META_TRIAL,
    META_TRIAL_END,
    SWITCHING_TOPIC,
    TRIAL_KINDS,
)
from pipeline.ingest.errors import IngestError


def _get(path: Path, rec: str, md: Mapping[str, str], key: str) -> str:
    try:
        return md[key]
    except KeyError:
        raise IngestError(path, f"metadata {rec!r} has no key {key!r}") from None


def _num(path: Path, rec: str, md: Mapping[str, str], key: str, kind: type = float) -> Any:
    s = _get(path, rec, md, key)
    try:
        if kind is int:
            f = float(s)
            if not f.is_integer():
                raise ValueError
            return int(f)
        v = float(s)
    except ValueError:
        raise IngestError(
            path,
            f"metadata {rec!r} key {key!r}: {s!r} is not "
            + ("an integer" if kind is int else "a number"),
        ) from None
    if not np.isfinite(v):
        raise IngestError(path, f"metadata {rec!r} key {key!r}: {s!r} is not finite")
    return v


def _json(path: Path, rec: str, md: Mapping[str, str], key: str) -> np.ndarray:
    s = _get(path, rec, md, key)
    try:
        v = json.loads(s)
        arr = np.asarray(v, dtype=np.float64)
    except (ValueError, TypeError) as exc:
        raise IngestError(
            path, f"metadata {rec!r} key {key!r}: invalid JSON number list ({exc})"
        ) from None
    if not np.all(np.isfinite(arr)):
        raise IngestError(path, f"metadata {rec!r} key {key!r}: non-finite entries")
    return arr


_TRIAL_KEYS = (
    "format_version",
    "trial_id",
    "sequence",
    "name",
    "started_at",
    "kind",
    "excitation",
    "excitation_scale",
    "control_law",
    "excitation_source",
    "operator",
    "notes",
    "repeat_of",
    "repeat_index",
)


def _repeat(path: Path, md: Mapping[str, str]) -> tuple[str, int | None]:
    """The optional ``repeat_of`` / ``repeat_index`` pair (both or neither)."""
    if "repeat_of" not in md and "repeat_index" not in md:
        return "", None
    if "repeat_of" not in md or "repeat_index" not in md:
        missing = "repeat_of" if "repeat_of" not in md else "repeat_index"
        raise IngestError(path, f"metadata 'trial': a repeat needs both keys, no {missing!r}")
    group = md["repeat_of"]
    if not group.strip():
        raise IngestError(path, "metadata 'trial' key 'repeat_of' is empty")
    index = _num(path, META_TRIAL, md, "repeat_index", int)
    if index < 1:
        raise IngestError(path, f"metadata 'trial' key 'repeat_index': {index} < 1")
    return group, index


def parse_trial(path: Path, md: Mapping[str, str]) -> TrialMeta:
    """The ``trial`` metadata record, validated (:class:`IngestError` naming the key)."""
    version = _get(path, META_TRIAL, md, "format_version")
    if version != FORMAT_VERSION:
        raise IngestError(
            path,
            f"format_version {version!r} is not supported "
            f"(this ingest reads format_version {FORMAT_VERSION!r})",
        )
    kind = _get(path, META_TRIAL, md, "kind")
    if kind not in TRIAL_KINDS:
        raise IngestError(
            path, f"metadata 'trial' key 'kind': {kind!r} is not one of {TRIAL_KINDS}"
        )
    law = _get(path, META_TRIAL, md, "control_law")
    if law not in CONTROL_LAWS:
        raise IngestError(
            path, f"metadata 'trial' key 'control_law': {law!r} is not one of {CONTROL_LAWS}"
        )
    trial_id = _get(path, META_TRIAL, md, "trial_id")
    if not trial_id.strip():
        raise IngestError(path, "metadata 'trial' key 'trial_id' is empty")
    repeat_of, repeat_index = _repeat(path, md)
    return TrialMeta(
        format_version=version,
        trial_id=trial_id,
        sequence=_num(path, META_TRIAL, md, "sequence", int),
        name=_get(path, META_TRIAL, md, "name"),
        started_at=_get(path, META_TRIAL, md, "started_at"),
        kind=kind,
        excitation=_get(path, META_TRIAL, md, "excitation"),
        excitation_scale=_num(path, META_TRIAL, md, "excitation_scale"),
        control_law=law,
        excitation_source=md.get("excitation_source", ""),
        operator=md.get("operator", ""),
        notes=md.get("notes", ""),
        extra={k: v for k, v in md.items() if k not in _TRIAL_KEYS},
        repeat_of=repeat_of,
        repeat_index=repeat_index,
    )


_RIG_KEYS = (
    "n_stories",
    "floor_masses_kg",
    "n_tendons",
    "tendon_angle_deg",
    "tendon_stiffness_kN_per_m",
    "control_floor",
)


def parse_rig(path: Path, md: Mapping[str, str]) -> RigMeta:
    """The ``rig`` metadata record in SI, validated (:class:`IngestError` naming the key)."""
    n = _num(path, META_RIG, md, "n_stories", int)
    if n < 1:
        raise IngestError(path, f"metadata 'rig' key 'n_stories': {n} < 1")
    masses = _json(path, META_RIG, md, "floor_masses_kg").ravel()
    if masses.size != n or (masses <= 0).any():
        raise IngestError(
            path,
            f"metadata 'rig' key 'floor_masses_kg': need {n} positive masses, "
            f"got {masses.tolist()}",
        )
    cf = _num(path, META_RIG, md, "control_floor", int)
    if not 1 <= cf <= n:
        raise IngestError(path, f"metadata 'rig' key 'control_floor': {cf} not in 1..{n}")
    return RigMeta(
        n_stories=n,
        floor_masses_kg=tuple(float(m) for m in masses),
        n_tendons=_num(path, META_RIG, md, "n_tendons", int),
        tendon_angle_deg=_num(path, META_RIG, md, "tendon_angle_deg"),
        tendon_stiffness_N_per_m=_num(path, META_RIG, md, "tendon_stiffness_kN_per_m") * 1e3,
        control_floor=cf,
        extra={k: v for k, v in md.items() if k not in _RIG_KEYS},
    )


_CTRL_KEYS = (
    "law",
    "sample_rate_hz",
    "delay_samples",
    "u_max_kN",
    "gain_K",
    "switching_row",
    "order",
    "alpha",
    "Q",
    "R",
)


def parse_controller(
    path: Path, md: Mapping[str, str], trial: TrialMeta, n_stories: int
) -> ControllerMeta:
    """The ``controller`` metadata record in SI, validated against the trial's law and
    the rig's stories (:class:`IngestError` naming the key)."""
    law = _get(path, META_CONTROLLER, md, "law")
    if law != trial.control_law:
        raise IngestError(
            path,
            f"metadata 'controller' key 'law': {law!r} but 'trial' says "
            f"control_law {trial.control_law!r}",
        )

    def opt_vec(key: str) -> np.ndarray | None:
        if key not in md:
            return None
        v = _json(path, META_CONTROLLER, md, key)
        if v.size != 2 * n_stories:
            raise IngestError(
                path,
                f"metadata 'controller' key {key!r}: {v.size} entries, "
                f"expected 2 n_stories = {2 * n_stories}",
            )
        return v.ravel()

    gain_K = opt_vec("gain_K")
    switching_row = opt_vec("switching_row")
    if law == "lqr" and gain_K is None:
        raise IngestError(path, "metadata 'controller' has no key 'gain_K' (required for lqr)")
    if law in ("bang_bang", "modified_bang_bang") and switching_row is None:
        raise IngestError(
            path, f"metadata 'controller' has no key 'switching_row' (required for {law})"
        )
    order = _num(path, META_CONTROLLER, md, "order", int) if "order" in md else None
    alpha = _num(path, META_CONTROLLER, md, "alpha") if "alpha" in md else None
    if law == "modified_bang_bang" and (order is None or alpha is None):
        raise IngestError(
            path, "metadata 'controller' needs keys 'order' and 'alpha' for modified_bang_bang"
        )
    return ControllerMeta(
        law=law,
        sample_rate_hz=_num(path, META_CONTROLLER, md, "sample_rate_hz"),
        delay_samples=_num(path, META_CONTROLLER, md, "delay_samples", int),
        u_max_N=_num(path, META_CONTROLLER, md, "u_max_kN") * 1e3,
        gain_K=gain_K,
        switching_row=switching_row,
        order=order,
        alpha=alpha,
        Q=_json(path, META_CONTROLLER, md, "Q") if "Q" in md else None,
        R=_json(path, META_CONTROLLER, md, "R") if "R" in md else None,
        extra={k: v for k, v in md.items() if k not in _CTRL_KEYS},
    )


_DAQ_KEYS = (
    "quantity",
    "location",
    "frame",
    "unit",
    "sensitivity",
    "offset_v",
    "range_v",
    "sample_rate_hz",
    "lowpass_hz",
    "lowpass_order",
    "direction",
)

#: A DAQ channel's ``|sensitivity|`` (engineering units per volt) must lie in this range:
#: outside it the number is a typo or a unit mistake, not a transducer.
SENSITIVITY_LIMITS = (1e-6, 1e6)


def _bad_key(path: Path, topic: str, md: Mapping[str, str], key: str, why: str) -> IngestError:
    return IngestError(path, f"{topic}: channel metadata key {key!r} = {md[key]!r} {why}", topic)


def _channel_number(
    path: Path, topic: str, md: Mapping[str, str], key: str, required: bool
) -> float | None:
    """The finite number under ``key`` (None if absent and not required)."""
    if key not in md:
        if required:
            raise IngestError(path, f"{topic}: channel metadata has no key {key!r}", topic)
        return None
    try:
        v = float(md[key])
    except ValueError:
        raise _bad_key(path, topic, md, key, "is not a number") from None
    if not np.isfinite(v):
        raise _bad_key(path, topic, md, key, "is not finite")
    return v


def _calibration(
    path: Path, topic: str, md: Mapping[str, str]
) -> tuple[float, float, float, int | None]:
    """``(sensitivity, offset_v, range_v, adc_bits or None)`` of a DAQ channel,
    validated: range_v > 0, sensitivity non-zero (negative: an inverted transducer) and
    within :data:`SENSITIVITY_LIMITS`, ``|offset_v| <= range_v``, ``adc_bits`` an
    integer in :data:`~pipeline.formats.raw.ADC_BITS_LIMITS`."""

    def num(key: str) -> float:
        v = _channel_number(path, topic, md, key, True)
        assert v is not None
        return v

    rng = num("range_v")
    if rng <= 0:
        raise _bad_key(path, topic, md, "range_v", "must be > 0 (full scale is +-range_v)")
    sens = num("sensitivity")
    lo, hi = SENSITIVITY_LIMITS
    if sens == 0:
        raise _bad_key(
            path, topic, md, "sensitivity", "is zero: every sample would read 0 (a negative "
            "sensitivity, an inverted transducer, is accepted)",
        )  # fmt: skip
    if not lo <= abs(sens) <= hi:
        raise _bad_key(
            path, topic, md, "sensitivity", f"is absurd: |sensitivity| must lie within "
            f"{lo:g}..{hi:g} {md.get('unit', '')} per volt",
        )  # fmt: skip
    off = num("offset_v")
    if abs(off) > rng:
        raise _bad_key(path, topic, md, "offset_v", f"lies beyond the range +-{rng:g} V")
    bits = None
    if ADC_BITS_KEY in md:
        b = _channel_number(path, topic, md, ADC_BITS_KEY, True)
        blo, bhi = ADC_BITS_LIMITS
        if b is None or not b.is_integer() or not blo <= b <= bhi:
            raise _bad_key(path, topic, md, ADC_BITS_KEY, f"is not an integer in {blo}..{bhi}")
        bits = int(b)
    return sens, off, rng, bits


def _daq_filter_and_direction(
    path: Path, topic: str, md: Mapping[str, str]
) -> tuple[float | None, int | None, float | None]:
    """``(lowpass_hz, lowpass_order, direction)``, optional, validated."""
    lp = _channel_number(path, topic, md, "lowpass_hz", False)
    if lp is not None and lp <= 0:
        raise _bad_key(path, topic, md, "lowpass_hz", "must be > 0")
    order = _channel_number(path, topic, md, "lowpass_order", False)
    if order is not None and not (order.is_integer() and 1 <= order <= 20):
        raise _bad_key(path, topic, md, "lowpass_order", "is not an integer in 1..20")
    direction = _channel_number(path, topic, md, "direction", False)
    if direction is not None and direction not in (1.0, -1.0):
        raise _bad_key(path, topic, md, "direction", "is not +1 or -1")
    return lp, None if order is None else int(order), direction


def channel_info(path: Path, topic: str, md: Mapping[str, str], daq: bool) -> ChannelInfo:
    """Parse a channel's metadata; raises IngestError naming the file, the topic and
    the key. A DAQ channel's ``adc_bits``, if given, is kept in ``extra`` (validated,
    as a plain integer string)."""
    unit = md.get("unit")
    if unit is None:
        raise IngestError(path, f"{topic}: channel metadata has no key 'unit'", topic)
    rate = _channel_number(path, topic, md, "sample_rate_hz", True)
    assert rate is not None
    if rate <= 0:
        raise _bad_key(path, topic, md, "sample_rate_hz", "must be > 0")
    if daq:
        sens, off, rng, bits = _calibration(path, topic, md)
        lowpass_hz, lowpass_order, direction = _daq_filter_and_direction(path, topic, md)
        extra = {k: v for k, v in md.items() if k not in _DAQ_KEYS}
        if bits is not None:
            extra[ADC_BITS_KEY] = str(bits)
        return ChannelInfo(
            topic=topic,
            unit=unit,
            sample_rate_hz=rate,
            quantity=md.get("quantity"),
            location=md.get("location"),
            frame=md.get("frame"),
            sensitivity=sens,
            offset_v=off,
            range_v=rng,
            lowpass_hz=lowpass_hz,
            lowpass_order=lowpass_order,
            direction=direction,
            extra=extra,
        )
    return ChannelInfo(
        topic=topic,
        unit=unit,
        sample_rate_hz=rate,
        extra={k: v for k, v in md.items() if k not in ("unit", "sample_rate_hz")},
    )


def adc_bits(info: ChannelInfo) -> int | None:
    """The channel's ``adc_bits`` (validated by :func:`channel_info`), or None."""
    v = info.extra.get(ADC_BITS_KEY)
    return None if v is None else int(v)


def checked_channel_info(path: Path, topic: str, md: Mapping[str, str]) -> ChannelInfo:
    """:func:`channel_info` of ``topic`` (a DAQ channel if under ``/daq/``), whose unit
    must be one of :data:`~pipeline.data.UNIT_TO_SI` (the switching signal aside)."""
    info = channel_info(path, topic, md, topic.startswith(DAQ_PREFIX))
    if info.unit not in UNIT_TO_SI and topic != SWITCHING_TOPIC:
        raise IngestError(
            path, f"{topic}: unit {info.unit!r} is not one of {sorted(UNIT_TO_SI)}", topic
        )
    return info


@dataclass(frozen=True)
class TrialRecords:
    """The trial-level metadata of a file."""

    meta: TrialMeta
    rig: RigMeta
    controller: ControllerMeta | None
    status: str  # completed | aborted | cut_off
    end_reason: str
    has_end: bool  # a trial_end record was read
    flags: tuple[QualityFlag, ...]  # bad_metadata: repeated records, unknown end status


def _end_status(end: Mapping[str, str] | None) -> tuple[str, str, list[QualityFlag]]:
    """``(status, reason, flags)`` from the ``trial_end`` record (None: cut off)."""
    if end is None:
        return "cut_off", "", []
    status, end_reason = end.get("status", ""), end.get("reason", "")
    if status in END_STATUSES:
        return status, end_reason, []
    flag = QualityFlag(
        FlagKind.BAD_METADATA,
        detail=f"trial_end status {status!r} is not one of {END_STATUSES}; taken as aborted",
    )
    return "aborted", f"status {status!r}: {end_reason}", [flag]


def parse_trial_records(
    path: Path,
    metadata: Mapping[str, Mapping[str, str]],
    duplicates: Sequence[str],
    end_problem: str | None,
) -> TrialRecords:
    """Parse the ``trial``, ``rig``, ``controller`` and ``trial_end`` records.

    ``duplicates`` names records that were repeated (the first is used);
    ``end_problem`` (how the file ends, if not properly) is named when ``trial`` is
    missing.
    """
    if META_TRIAL not in metadata:
        extra = f" ({end_problem})" if end_problem else ""
        raise IngestError(path, f"no 'trial' metadata record{extra}")
    meta = parse_trial(path, metadata[META_TRIAL])
    if META_RIG not in metadata:
        raise IngestError(path, "no 'rig' metadata record")
    rig = parse_rig(path, metadata[META_RIG])
    controller: ControllerMeta | None = None
    if META_CONTROLLER in metadata:
        controller = parse_controller(path, metadata[META_CONTROLLER], meta, rig.n_stories)
    elif meta.control_law != "none":
        raise IngestError(
            path, f"no 'controller' metadata record (required: control_law is {meta.control_law!r})"
        )
    flags = [
        QualityFlag(
            FlagKind.BAD_METADATA, detail=f"metadata record {name!r} repeated; the first is used"
        )
        for name in duplicates
    ]
    end = metadata.get(META_TRIAL_END)
    status, end_reason, end_flags = _end_status(end)
    return TrialRecords(
        meta, rig, controller, status, end_reason, end is not None, (*flags, *end_flags)
    )
