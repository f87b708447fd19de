"""The truth format: a virtual-lab day's ``truth/`` folder (docs/virtual-lab.md, "The truth").

Written by the virtual lab (:mod:`pipeline.lab.day`), read by validation
(:mod:`pipeline.validate`) and by nothing else: processing never reads truth. Beside the
day's raw logs (docs/raw-format.md)::

    <day>/truth/<stem>.parquet  one table per trial (same stem as the trial's .mcap),
                                on the trial's DAQ sample instants
    <day>/truth/rig.toml        the true rig, table, sensors, timing, and per trial its
                                law and timing facts

A trial table (:func:`trial_columns`, in this order, for ``n`` floors):
``t_s`` (trial time of the DAQ instants, float64), ``floor<i>_rel_disp_m`` (i = 1..n),
``floor<i>_rel_vel_m_s``, ``floor<i>_abs_acc_m_s2``, ``control_force_N`` (horizontal,
on the control floor), ``base_acc_m_s2``, ``actuator_disp_m``; every column but
``t_s`` stored as float32, zstd (:func:`write_trial_truth`).

``rig.toml`` (:func:`rig_record`, SI units): the top-level keys :data:`RIG_TOP_KEYS`;
the tables of :data:`RIG_TABLE_KEYS` (``structure``, ``tendons``, ``actuator``,
``table``, ``velocity_chain``, ``timing``, ``controller_adc``); for the frame rig
(``rig_kind = "frame"``, :data:`RIG_OPTIONAL_TOP_KEYS`) also the tables of
:data:`RIG_OPTIONAL_TABLE_KEYS` (``frame``, ``modes``, ``servo``,
``accelerometer_noise``), which older days' truth does not have; ``sensors.<channel>``
with :data:`SENSOR_KEYS` (and ``direction`` for the tendon load cells); and
``trials.<stem>``: ``law`` and ``timing`` (:data:`TRIAL_TIMING_KEYS`,
:func:`trial_record`). Validation reads the entries of :data:`TruthRig` from their
``table.key`` names (:data:`TRUTH_RIG_KEYS`).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import tomli_w

__all__ = [
    "ABS_ACC",
    "ACTUATOR_DISP",
    "BASE_ACC",
    "CONTROL_FORCE",
    "FLOOR_QUANTITIES",
    "FORMAT_LABEL",
    "REL_DISP",
    "REL_VEL",
    "RIG_FILE",
    "RIG_OPTIONAL_TABLE_KEYS",
    "RIG_OPTIONAL_TOP_KEYS",
    "RIG_TABLE_KEYS",
    "RIG_TOP_KEYS",
    "SENSOR_KEYS",
    "SERVO_ORDER2_KEYS",
    "TIME",
    "TRIAL_SUFFIX",
    "TRIAL_TIMING_KEYS",
    "TRUTH_DIR",
    "TRUTH_RIG_KEYS",
    "Truth",
    "TruthRig",
    "check_rig_record",
    "floor_column",
    "load_truth",
    "read_rig_truth",
    "read_trial_truth",
    "rig_record",
    "servo_order2_equivalents",
    "trial_columns",
    "trial_file_name",
    "trial_record",
    "trial_truth_table",
    "write_rig_truth",
    "write_trial_truth",
]

# ---------------------------------------------------------------------------- files

#: The folder, inside a day folder, that holds the truth.
TRUTH_DIR = "truth"
#: The rig record inside :data:`TRUTH_DIR`.
RIG_FILE = "rig.toml"
#: A trial table is ``<stem><TRIAL_SUFFIX>``.
TRIAL_SUFFIX = ".parquet"
#: ``rig.toml``'s ``format`` entry.
FORMAT_LABEL = "virtual lab truth, SI units (pipeline.lab)"


def trial_file_name(stem: str) -> str:
    """The trial table's file name for a trial stem (``NN-<name>``)."""
    return f"{stem}{TRIAL_SUFFIX}"


# ------------------------------------------------------------------- trial tables

#: The time column: trial time (s) of the DAQ sample instants.
TIME = "t_s"
#: Per-floor quantities, ``floor<i>_<quantity>``, in column order.
REL_DISP = "rel_disp_m"
REL_VEL = "rel_vel_m_s"
ABS_ACC = "abs_acc_m_s2"
FLOOR_QUANTITIES = (REL_DISP, REL_VEL, ABS_ACC)
CONTROL_FORCE = "control_force_N"
BASE_ACC = "base_acc_m_s2"
ACTUATOR_DISP = "actuator_disp_m"


def floor_column(floor: int, quantity: str) -> str:
    """``floor<floor>_<quantity>`` (floors counted from 1)."""
    return f"floor{floor}_{quantity}"


def trial_columns(n_stories: int) -> tuple[str, ...]:
    """A trial table's columns, in order."""
    per_floor = [floor_column(i + 1, q) for q in FLOOR_QUANTITIES for i in range(n_stories)]
    return (TIME, *per_floor, CONTROL_FORCE, BASE_ACC, ACTUATOR_DISP)


def trial_truth_table(
    t_s: np.ndarray,
    rel_disp_m: np.ndarray,
    rel_vel_m_s: np.ndarray,
    abs_acc_m_s2: np.ndarray,
    control_force_N: np.ndarray,
    base_acc_m_s2: np.ndarray,
    actuator_disp_m: np.ndarray,
) -> pd.DataFrame:
    """A trial table from its signals on the DAQ instants (per-floor arrays ``(N, n)``)."""
    n = rel_disp_m.shape[1]
    cols: dict[str, np.ndarray] = {TIME: t_s}
    for q, values in zip(FLOOR_QUANTITIES, (rel_disp_m, rel_vel_m_s, abs_acc_m_s2), strict=True):
        for i in range(n):
            cols[floor_column(i + 1, q)] = values[:, i]
    cols[CONTROL_FORCE] = control_force_N
    cols[BASE_ACC] = base_acc_m_s2
    cols[ACTUATOR_DISP] = actuator_disp_m
    return pd.DataFrame(cols)


def write_trial_truth(path: str | Path, table: pd.DataFrame) -> None:
    """Write a trial table: ``t_s`` in float64, the physical signals in float32 (relative
    precision 6e-8, far below any error the validation measures), zstd-compressed."""
    df = table.copy()
    for col in df.columns:
        if col != TIME:
            df[col] = df[col].astype(np.float32)
    df.to_parquet(
        path,
        index=False,
        engine="pyarrow",
        compression="zstd",
        compression_level=19,
        use_dictionary=False,
        use_byte_stream_split=True,
    )


def read_trial_truth(path: str | Path) -> pd.DataFrame:
    """Read a trial table.

    Raises
    ------
    ValueError
        The file cannot be read or has no ``t_s`` column (the message names the file).
    """
    p = Path(path)
    try:
        df = pd.read_parquet(p)
    except Exception as exc:  # pyarrow raises several types
        raise ValueError(f"{p}: cannot read the truth table: {exc}") from exc
    if TIME not in df.columns:
        raise ValueError(f"{p}: truth table has no {TIME} column (columns: {list(df.columns)})")
    return df


# ----------------------------------------------------------------------- rig.toml

#: ``rig.toml``'s top-level entries (not tables), in order.
RIG_TOP_KEYS = ("format", "day", "seed", "rig_seed", "tendon_pretension_N")

#: ``rig.toml``'s plain tables and their keys, in order.
RIG_TABLE_KEYS: Mapping[str, tuple[str, ...]] = {
    "structure": (
        "n_stories",
        "masses_kg",
        "frame_story_stiffness_N_per_m",
        "tested_story_stiffness_N_per_m",
        "control_floor",
        "damping_ratios",
        "damping_C_N_s_per_m",
        "frequencies_hz",
        "frame_frequencies_hz",
        "frame_damping_ratios",
        "mode_shapes",
    ),
    "tendons": (
        "n_tendons",
        "angle_deg",
        "stiffness_N_per_m",
        "horizontal_stiffness_N_per_m",
        "nominal_horizontal_stiffness_N_per_m",
    ),
    "actuator": ("bandwidth_hz", "delay_s", "gain"),
    "table": ("natural_hz", "damping_ratio", "gain", "rate_hz"),
    "velocity_chain": ("lowpass_hz", "lowpass_order", "differentiator_hz"),
    "timing": (
        "physics_rate_hz",
        "daq_rate_hz",
        "controller_rate_hz",
        "table_rate_hz",
        "controller_delay_samples",
    ),
    "controller_adc": (
        "inputs",
        "displacement_noise_rms_m",
        "displacement_step_m",
        "velocity_noise_rms_m_s",
        "velocity_step_m_s",
    ),
}

#: ``rig.toml``'s optional top-level entry: ``rig_kind`` (``"frame"``; absent for the
#: idealised shear rig and in the truth of days written before the frame rig).
RIG_OPTIONAL_TOP_KEYS = ("rig_kind",)

#: The frame rig's own tables (``rig_kind = "frame"``; :mod:`pipeline.lab.frame_truth`):
#: optional, but when present, with exactly these keys.
RIG_OPTIONAL_TABLE_KEYS: Mapping[str, tuple[str, ...]] = {
    "frame": (
        "weighed_masses_kg",
        "dynamic_masses_kg",
        "stiffness_K_N_per_m",
        "locked_stiffness_K_N_per_m",
        "drawing_story_stiffness_N_per_m",
        "nonadjacent_coupling",
        "column_EI_N_m2",
        "beam_EI_N_m2",
        "story_height_m",
        "bay_width_m",
        "beam_column_ratio",
        "rayleigh_damping_ratios",
        "rayleigh_mass_1_per_s",
        "rayleigh_stiffness_s",
        "dashpot_N_s_per_m",
        "integration_substeps",
    ),
    "modes": tuple(
        f"{which}_{q}"
        for which in ("frame", "tested")
        for q in ("frequencies_hz", "damping_ratios", "shapes_re", "shapes_im")
    ),
    "servo": (
        "valve_natural_hz",
        "valve_damping_ratio",
        "loop_gain_1_per_s",
        "feedback_gain",
        "oil_stiffness_N_per_m",
        "oil_stiffness_over_tendons",
        "series_stiffness_N_per_m",
        "piston_mass_kg",
        "piston_damping_N_s_per_m",
        "command_delay_s",
        "friction_N",
        "friction_velocity_m_s",
        "bandwidth_hz",
    ),
    "accelerometer_noise": ("channels", "pink_level_g_per_sqrt_hz", "pink_f_min_hz"),
}

#: ``sensors.<channel>``'s keys (the tendon load cells add ``direction``, "+1" or "-1").
SENSOR_KEYS = (
    "quantity",
    "location",
    "frame",
    "unit",
    "sensitivity",
    "offset_v",
    "range_v",
    "step_eng",
    "noise_rms_eng",
    "zero_error_eng",
    "lowpass_hz",
    "lowpass_order",
)
_SENSOR_OPTIONAL_KEYS = ("direction",)

#: ``trials.<stem>.timing``'s keys: the device phases and grid origin of the trial.
TRIAL_TIMING_KEYS = (
    "grid_t0_ns",
    "physics_step_ns",
    "daq_phase_steps",
    "table_phase_steps",
    "controller_phase_steps",
    "start_grid_index",
    "actuator_delay_steps",
    "start_ns",
    "end_ns",
    "excitation_seed",
)
#: ``trials.<stem>.repeat``'s keys (a repeated run only, docs/virtual-lab.md "Repeats"):
#: its group's first run's name, its number in the group, and how its table drive was
#: varied (amplitude factor, start delay in s).
TRIAL_REPEAT_KEYS = ("repeat_of", "repeat_index", "drive_amplitude_factor", "drive_delay_s")


def trial_record(
    law: str,
    timing: Mapping[str, Any],
    *,
    start_ns: int,
    end_ns: int,
    excitation_seed: int,
    repeat: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """``trials.<stem>``: the law's label and the trial's timing facts (integers stay
    integers, everything else becomes a float), its start and stop instants (lab clock,
    ns) and the excitation's seed; for a repeated run its ``repeat`` table
    (:data:`TRIAL_REPEAT_KEYS`)."""
    tt: dict[str, int | float] = {
        k: int(v) if isinstance(v, int | np.integer) else float(v) for k, v in timing.items()
    }
    tt["start_ns"] = start_ns
    tt["end_ns"] = end_ns
    tt["excitation_seed"] = excitation_seed
    out: dict[str, Any] = {"law": law, "timing": tt}
    if repeat is not None:
        out["repeat"] = dict(repeat)
    return out


def rig_record(
    *,
    day: str,
    seed: int,
    rig: Mapping[str, Any],
    rig_seed: int,
    tendon_pretension_N: Sequence[float],
    timing: Mapping[str, Any],
    sensors: Mapping[str, Mapping[str, Any]],
    controller_adc: Mapping[str, Any],
    trials: Mapping[str, Mapping[str, Any]],
) -> dict[str, Any]:
    """The ``rig.toml`` record.

    ``rig`` holds the ``structure``, ``tendons``, ``actuator``, ``table`` and
    ``velocity_chain`` tables (:meth:`pipeline.lab.rig.TrueRig.truth_dict`; the frame
    rig's, :func:`pipeline.lab.frame_truth.frame_truth_dict`, adds ``rig_kind`` and the
    tables of :data:`RIG_OPTIONAL_TABLE_KEYS`; a ``rig_seed`` in it is replaced by
    ``rig_seed``); ``trials`` maps stems to
    :func:`trial_record`.
    """
    return {
        "format": FORMAT_LABEL,
        "day": day,
        "seed": seed,
        **rig,
        "rig_seed": int(rig_seed),
        "tendon_pretension_N": list(tendon_pretension_N),
        "timing": timing,
        "sensors": sensors,
        "controller_adc": controller_adc,
        "trials": trials,
    }


def _check_keys(table: Mapping[str, Any], keys: Sequence[str], optional: Sequence[str],
                where: str) -> None:  # fmt: skip
    missing = [k for k in keys if k not in table]
    extra = [k for k in table if k not in keys and k not in optional]
    if missing or extra:
        raise ValueError(
            f"truth {where}: missing keys {missing}, unknown keys {extra} "
            "(see pipeline.formats.truth)"
        )


def check_rig_record(record: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` unless ``record`` has exactly the contract's tables and keys."""
    tables = (*RIG_TABLE_KEYS, "sensors", "trials")
    optional = (*RIG_OPTIONAL_TOP_KEYS, *RIG_OPTIONAL_TABLE_KEYS)
    _check_keys(record, (*RIG_TOP_KEYS, *tables), optional, RIG_FILE)
    for name, keys in RIG_TABLE_KEYS.items():
        _check_keys(record[name], keys, (), f"{RIG_FILE} [{name}]")
    for name, keys in RIG_OPTIONAL_TABLE_KEYS.items():
        if name in record:
            _check_keys(record[name], keys, (), f"{RIG_FILE} [{name}]")
    for channel, spec in record["sensors"].items():
        _check_keys(spec, SENSOR_KEYS, _SENSOR_OPTIONAL_KEYS, f"{RIG_FILE} [sensors.{channel}]")
    for stem, tr in record["trials"].items():
        _check_keys(tr, ("law", "timing"), ("repeat",), f"{RIG_FILE} [trials.{stem}]")
        _check_keys(tr["timing"], TRIAL_TIMING_KEYS, (), f"{RIG_FILE} [trials.{stem}.timing]")
        if "repeat" in tr:
            _check_keys(tr["repeat"], TRIAL_REPEAT_KEYS, (), f"{RIG_FILE} [trials.{stem}.repeat]")


def write_rig_truth(path: str | Path, record: Mapping[str, Any]) -> None:
    """Write ``rig.toml`` (checked against the contract first, :func:`check_rig_record`)."""
    check_rig_record(record)
    Path(path).write_text(tomli_w.dumps(record), encoding="utf-8")


def read_rig_truth(path: str | Path) -> dict[str, Any]:
    """Parse ``rig.toml``.

    Raises
    ------
    ValueError
        The file is missing or not valid TOML (the message names it).
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: not found (the truth folder has no rig record)")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{p}: not valid TOML: {exc}") from exc


# --------------------------------------------------------------- validation's view

#: Where each :class:`TruthRig` entry is in ``rig.toml`` (``table.key``).
TRUTH_RIG_KEYS: Mapping[str, str] = {
    "masses_kg": "structure.masses_kg",
    "frame_story_stiffness_N_per_m": "structure.frame_story_stiffness_N_per_m",
    "tested_story_stiffness_N_per_m": "structure.tested_story_stiffness_N_per_m",
    "tendon_horizontal_stiffness_N_per_m": "tendons.horizontal_stiffness_N_per_m",
    "damping_ratios": "structure.damping_ratios",
    "damping_C": "structure.damping_C_N_s_per_m",
    "frequencies_hz": "structure.frequencies_hz",
    "mode_shapes": "structure.mode_shapes",
    "control_floor": "structure.control_floor",
    "actuator_bandwidth_hz": "actuator.bandwidth_hz",
    "actuator_delay_s": "actuator.delay_s",
    "actuator_gain": "actuator.gain",
}

_REQUIRED = (
    "masses_kg",
    "frame_story_stiffness_N_per_m",
    "tendon_horizontal_stiffness_N_per_m",
    "frequencies_hz",
)


def _entry(data: Mapping[str, Any], dotted: str) -> Any:
    """The entry at ``table.key`` (``None`` where absent)."""
    table, key = dotted.split(".")
    section = data.get(table)
    return section.get(key) if isinstance(section, Mapping) else None


def _vector(v: Any, name: str, source: str) -> np.ndarray | None:
    if v is None:
        return None
    try:
        return np.asarray(v, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {name} is not numeric: {v!r}") from exc


def _number(v: Any, name: str, source: str) -> float | None:
    if v is None:
        return None
    try:
        return float(v)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {name} is not a number: {v!r}") from exc


@dataclass(frozen=True)
class TruthRig:
    """The true rig of ``truth/rig.toml`` as validation reads it (SI). Optional entries
    are ``None`` when the file does not hold them; ``raw`` is the parsed file."""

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
    servo: Mapping[str, float] = field(default_factory=dict)
    raw: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = RIG_FILE) -> TruthRig:
        """Read the entries of :data:`TRUTH_RIG_KEYS` from a parsed ``rig.toml``."""
        got = {name: _entry(data, dotted) for name, dotted in TRUTH_RIG_KEYS.items()}
        missing = [n for n in _REQUIRED if got[n] is None]
        if missing:
            raise ValueError(f"{source}: missing {', '.join(TRUTH_RIG_KEYS[n] for n in missing)}")
        masses = _vector(got["masses_kg"], "masses_kg", source)
        k = _vector(got["frame_story_stiffness_N_per_m"], "frame_story_stiffness_N_per_m", source)
        f = _vector(got["frequencies_hz"], "frequencies_hz", source)
        kh = _number(got["tendon_horizontal_stiffness_N_per_m"],
                     "tendon_horizontal_stiffness_N_per_m", source)  # fmt: skip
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
            damping_ratios=_vector(got["damping_ratios"], "damping_ratios", source),
            damping_C=_vector(got["damping_C"], "damping_C", source),
            tested_story_stiffness_N_per_m=_vector(
                got["tested_story_stiffness_N_per_m"], "tested_story_stiffness_N_per_m", source
            ),
            mode_shapes=_vector(got["mode_shapes"], "mode_shapes", source),
            control_floor=int(cf) if cf is not None else 1,
            actuator_bandwidth_hz=_number(
                got["actuator_bandwidth_hz"], "actuator_bandwidth_hz", source
            ),
            actuator_delay_s=_number(got["actuator_delay_s"], "actuator_delay_s", source),
            actuator_gain=_number(got["actuator_gain"], "actuator_gain", source),
            servo=servo_order2_equivalents(data.get("servo"), kh),
            raw=dict(data),
        )


#: The keys of :func:`servo_order2_equivalents`, the pipeline's order-2 actuator
#: (``pipeline.physics.actuator.ActuatorDynamics``) fields.
SERVO_ORDER2_KEYS = ("gain", "bandwidth_hz", "delay_s", "valve_natural_hz",
                     "valve_damping_ratio", "oil_column_hz", "oil_column_damping_ratio",
                     "series_compliance_ratio")  # fmt: skip


def servo_order2_equivalents(
    servo: Any, tendon_horizontal_stiffness_N_per_m: float
) -> dict[str, float]:
    """The true servo of a frame rig's ``[servo]`` table in the pipeline's order-2
    parametrisation (docs/virtual-lab.md, "What true means for the actuator"): gain
    ``1 / feedback_gain``; ``bandwidth_hz`` the displacement loop's crossover
    ``loop_gain_1_per_s feedback_gain / (2 pi)``; the valve's natural frequency and
    damping; the oil column's ``sqrt((k_oil + k_h) / m_p) / (2 pi)`` and damping
    ``c_p / (2 sqrt((k_oil + k_h) m_p))``; ``series_compliance_ratio`` ``k_h / (k_h +
    k_oil)``; the command's delay. Empty without the table (the shear rig's truth)."""
    if not isinstance(servo, Mapping) or "oil_stiffness_N_per_m" not in servo:
        return {}
    kh = float(tendon_horizontal_stiffness_N_per_m)
    k_total = float(servo["oil_stiffness_N_per_m"]) + kh
    m_p, g_fb = float(servo["piston_mass_kg"]), float(servo["feedback_gain"])
    return {
        "gain": 1.0 / g_fb,
        "bandwidth_hz": float(servo["loop_gain_1_per_s"]) * g_fb / (2.0 * math.pi),
        "delay_s": float(servo["command_delay_s"]),
        "valve_natural_hz": float(servo["valve_natural_hz"]),
        "valve_damping_ratio": float(servo["valve_damping_ratio"]),
        "oil_column_hz": math.sqrt(k_total / m_p) / (2.0 * math.pi),
        "oil_column_damping_ratio": float(servo["piston_damping_N_s_per_m"])
        / (2.0 * math.sqrt(k_total * m_p)),
        "series_compliance_ratio": kh / k_total,
    }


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
        ``truth/`` exists but ``rig.toml`` is missing or malformed, or a trial table
        cannot be read or has no ``t_s`` column (the message names the file).
    """
    tdir = Path(day_dir) / TRUTH_DIR
    if not tdir.is_dir():
        return None
    rig_path = tdir / RIG_FILE
    rig = TruthRig.from_mapping(read_rig_truth(rig_path), str(rig_path))
    trials = {p.stem: read_trial_truth(p) for p in sorted(tdir.glob(f"*{TRIAL_SUFFIX}"))}
    return Truth(day_dir=Path(day_dir), rig=rig, trials=trials)
