"""Typed configuration, loaded from TOML and validated.

Every stage's frozen config dataclass, with its documented defaults, lives here
(:class:`ReconstructConfig`, ...), so that loading a config file imports no stage
(this module imports nothing of the package). :class:`PipelineConfig` groups them, one
TOML table per stage::

    [reconstruct]
    chain_lowpass_hz = 20.0

Unknown keys and values of the wrong type are errors that name the key
(``ConfigError: configs/x.toml: [reconstruct] chain_lowpass_hz: expected a number,
got 'abc'``; ``... [reconstruct]: unknown key 'chain_lowpas_hz' (did you mean
'chain_lowpass_hz'?)``). Missing keys take the defaults. A value a stage config
rejects in its own checks (``__post_init__``) is an error naming the table.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin

__all__ = [
    "DESIGN_WEIGHT_NAMES",
    "STAGE_CONFIGS",
    "ConfigError",
    "IdentifyConfig",
    "IngestConfig",
    "PipelineConfig",
    "ReconstructConfig",
    "ReportConfig",
    "ResimulateConfig",
    "SweepConfig",
    "config_hash",
    "from_dict",
    "load_config",
    "to_dict",
]

T = TypeVar("T")


class ConfigError(ValueError):
    """An invalid configuration: the message names the file, table and key."""


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin in (tuple, list):
        return "a list"
    if dataclasses.is_dataclass(tp):
        return "a table"
    return str(tp)


def _convert(value: Any, tp: Any, where: str) -> Any:
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(
            f"{where}: expected {' or '.join(_type_name(a) for a in args if a is not type(None))}"
            f", got {value!r}"
        )
    if origin is Literal:
        if value not in get_args(tp):
            raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        args = get_args(tp)
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            items = [_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value)]
        elif origin is tuple and args:
            if len(args) != len(value):
                raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
            items = [
                _convert(v, a, f"{where}[{i}]")
                for i, (v, a) in enumerate(zip(value, args, strict=True))
            ]
        else:
            inner = args[0] if args else Any
            items = [_convert(v, inner, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        return dict(value)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        return from_dict(tp, value, where)
    raise ConfigError(f"{where}: unsupported config type {tp!r}")


def _did_you_mean(name: str, valid: typing.Iterable[str]) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(valid), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def from_dict(cls: type[T], data: dict[str, Any], where: str = "") -> T:
    """Build dataclass ``cls`` from a TOML table, validating keys and types."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        valid = ", ".join(sorted(fields)) or "(none)"
        raise ConfigError(
            f"{where or 'config'}: unknown key {unknown[0]!r}{_did_you_mean(unknown[0], fields)}"
            f" (valid keys: {valid})"
        )
    kwargs = {}
    for name, value in data.items():
        key = f"{where} {name}" if where.endswith("]") else f"{where}.{name}" if where else name
        kwargs[name] = _convert(value, hints[name], key)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where or 'config'}: {exc}") from exc


def to_dict(obj: Any) -> Any:
    """A JSON/TOML-ready dict of a config dataclass (None values dropped)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: to_dict(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if getattr(obj, f.name) is not None
        }
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj


def config_hash(obj: Any) -> str:
    """Stable hash of a config dataclass (or any JSON-ready value)."""
    blob = json.dumps(to_dict(obj), sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class IngestConfig:
    """Ingest options.

    ``pre_start_required_s``: quiet data wanted before the start event (less is
    flagged ``short_pre_start``: offsets and noise levels then rest on less data).
    """

    pre_start_required_s: float = 0.5


#: The state weightings Q known by name (built by :func:`pipeline.physics.design.weight_Q`).
DESIGN_WEIGHT_NAMES: tuple[str, ...] = ("acceleration", "acceleration_energy", "energy")


@dataclasses.dataclass(frozen=True)
class ReconstructConfig:
    """Settings of the reconstruct stage (defaults are the project's choices).

    Parameters
    ----------
    quiet_window_s
        Length of the quiet window used for offsets and noise, ending ``quiet_guard_s``
        before the start event. ``None`` (default): all pre-start data.
    quiet_guard_s
        Samples this close to the start event are not used as quiet data (default
        0.02 s; the anti-alias compensation is slightly non-causal).
    min_quiet_samples
        Fewer quiet samples than this is an error (default 50).
    compensate_anti_alias
        Divide out the analog anti-alias Butterworth of each channel (default True).
    aa_pass_fraction, aa_stop_fraction
        The full inverse ``1/H(jw)`` is applied up to ``aa_pass_fraction * lowpass_hz``
        (default 0.5); between that and ``aa_stop_fraction * lowpass_hz`` (default 0.8)
        the correction's log-magnitude and phase taper smoothly (raised cosine) to no
        correction; above, the data are left as recorded (no noise is amplified).
    aa_pad_s
        Padding each side of the record before the FFT (default 0.5 s); the padding
        joins the last sample to the first smoothly, so no edge step rings.
    drift
        ``"auto"`` (default): remove a linear trend from the relative displacement only
        when the record ends in a quiet segment (see :func:`remove_linear_drift`);
        ``"none"``: never.
    drift_tail_s
        Length of the final segment examined for quietness (default 1.0 s).
    drift_quiet_factor
        The final segment counts as quiet when its standard deviation is at most this
        multiple of the pre-start one (default 3.0).
    chain_lowpass_hz, chain_lowpass_order
        Low-pass of the differentiator chain (default 50 Hz, 2nd-order Butterworth:
        the lab's analog chain, so the causal chain is what its controller sees).
        Zero-phase: applied forward and backward (magnitude squared, -6 dB at cutoff).
    chain_diff_corner_hz
        Corner of the causal band-limited differentiator ``s / (1 + s / w_d)``
        (default 100 Hz).
    kalman_bias_rw_m2_s5
        Intensity of the white noise driving the accelerometer-bias random walk,
        (m/s^2)^2/s (default 1e-7: about 2.4e-3 m/s^2 of wander per minute).
    kalman_bias_initial_std_m_s2, kalman_vel_initial_std_m_s
        Initial standard deviations of the bias and velocity states (defaults 0.01 m/s^2
        and 0.01 m/s; the record starts at rest).
    kalman_input_hold
        ``"foh"`` (default): the acceleration is taken as piecewise linear between
        samples (exact discretisation, no half-sample lag); ``"zoh"``: piecewise constant.
    adc_bits
        ADC resolution used for the quantisation floor ``LSB^2 / 12`` of the noise
        variances of channels that do not state their own ``adc_bits`` (default 16);
        the LSB comes from ``range_v`` and ``sensitivity``.
    check_lowpass_hz
        Common band of the acceleration consistency check (zero-phase 4th-order
        Butterworth, default 20 Hz).
    check_tolerance
        A sensitivity check's gain (an accelerometer against the second derivative of
        its place's displacement, a load cell against the others; the transfer
        magnitude in the coherent bins of 0.5 Hz to ``check_lowpass_hz``,
        :func:`pipeline.reconstruct.signal_checks.band_gain`) further than this from 1
        is a ``sensor_consistency`` flag (default 0.01: clean days stay within 0.0017,
        a 3 % sensitivity error gives 0.03; docs/outputs.md).
    check_min_snr
        The check is judged only where the band-limited accelerometer RMS after the start
        event is at least this multiple of its quiet-data RMS (default 10): a channel
        at its noise level (the base of a run with the table still) carries no motion
        to compare, and its ratio is a ratio of two noises (recorded, not warned about).
    mains_notch
        Remove the flagged 50/60 Hz mains lines (``mains_line`` flags) from their
        channels by zero-phase notches before anything else reads them, the lines
        removed recorded in the ``mains_lines`` step (default False: flagged only).
    """

    quiet_window_s: float | None = None
    quiet_guard_s: float = 0.02
    min_quiet_samples: int = 50
    compensate_anti_alias: bool = True
    aa_pass_fraction: float = 0.5
    aa_stop_fraction: float = 0.8
    aa_pad_s: float = 0.5
    drift: str = "auto"
    drift_tail_s: float = 1.0
    drift_quiet_factor: float = 3.0
    chain_lowpass_hz: float = 50.0
    chain_lowpass_order: int = 2
    chain_diff_corner_hz: float = 100.0
    kalman_bias_rw_m2_s5: float = 1e-7
    kalman_bias_initial_std_m_s2: float = 0.01
    kalman_vel_initial_std_m_s: float = 0.01
    kalman_input_hold: str = "foh"
    adc_bits: int = 16
    check_lowpass_hz: float = 20.0
    check_tolerance: float = 0.01
    check_min_snr: float = 10.0
    mains_notch: bool = False

    def __post_init__(self) -> None:
        if self.quiet_window_s is not None and not self.quiet_window_s > 0:
            raise ValueError(
                f"ReconstructConfig.quiet_window_s must be > 0 or None, got {self.quiet_window_s}"
            )
        positive = {
            "aa_pad_s": self.aa_pad_s,
            "drift_tail_s": self.drift_tail_s,
            "drift_quiet_factor": self.drift_quiet_factor,
            "chain_lowpass_hz": self.chain_lowpass_hz,
            "chain_diff_corner_hz": self.chain_diff_corner_hz,
            "kalman_bias_initial_std_m_s2": self.kalman_bias_initial_std_m_s2,
            "kalman_vel_initial_std_m_s": self.kalman_vel_initial_std_m_s,
            "check_lowpass_hz": self.check_lowpass_hz,
            "check_tolerance": self.check_tolerance,
            "check_min_snr": self.check_min_snr,
        }
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ReconstructConfig.{name} must be finite and > 0, got {value}")
        if not (math.isfinite(self.quiet_guard_s) and self.quiet_guard_s >= 0):
            raise ValueError(
                f"ReconstructConfig.quiet_guard_s must be >= 0, got {self.quiet_guard_s}"
            )
        if not (math.isfinite(self.kalman_bias_rw_m2_s5) and self.kalman_bias_rw_m2_s5 >= 0):
            raise ValueError(
                "ReconstructConfig.kalman_bias_rw_m2_s5 must be >= 0, "
                f"got {self.kalman_bias_rw_m2_s5}"
            )
        if not 0 < self.aa_pass_fraction < self.aa_stop_fraction:
            raise ValueError(
                "ReconstructConfig.aa_pass_fraction and aa_stop_fraction must satisfy "
                f"0 < pass < stop, got {self.aa_pass_fraction}, {self.aa_stop_fraction}"
            )
        if self.min_quiet_samples < 2:
            raise ValueError(
                f"ReconstructConfig.min_quiet_samples must be >= 2, got {self.min_quiet_samples}"
            )
        if self.chain_lowpass_order < 1:
            raise ValueError(
                "ReconstructConfig.chain_lowpass_order must be >= 1, "
                f"got {self.chain_lowpass_order}"
            )
        if self.adc_bits < 1:
            raise ValueError(f"ReconstructConfig.adc_bits must be >= 1, got {self.adc_bits}")
        if self.drift not in ("auto", "none"):
            raise ValueError(
                f"ReconstructConfig.drift must be 'auto' or 'none', got {self.drift!r}"
            )
        if self.kalman_input_hold not in ("foh", "zoh"):
            raise ValueError(
                "ReconstructConfig.kalman_input_hold must be 'foh' or 'zoh', "
                f"got {self.kalman_input_hold!r}"
            )


@dataclasses.dataclass(frozen=True)
class IdentifyConfig:
    """Settings of the identify stage (defaults are the project's choices).

    Parameters
    ----------
    welch_segment_s
        Welch segment length for the structural FRFs (default 20 s: 0.05 Hz bins).
    welch_overlap
        Fraction of overlap of consecutive Welch segments (default 0.5).
    band_hz
        Frequency band of the structural FRFs (default 0.5-20 Hz); the fit uses the
        bins in it that are inside a mode window.
    mode_window_frac
        Half-width of the fit window around each picked mode, as a fraction of its
        frequency (default 0.25); ``None`` fits the whole band.
    coherence_min
        Bins with a lower coherence are left out of the fits (default 0.5).
    leakage_correction
        Smear the model FRF by the Welch window's spectral kernel before comparing
        (default True; see the module docstring).
    n_bootstrap
        Bootstrap replicates over the Welch segments (default 20; 0 for Jacobian
        standard errors only).
    seed
        Seed of the bootstrap's random generator (default 20261212).
    actuator_segment_s
        Welch segment length of the actuator FRF and of the velocity chain's (default 4 s).
    actuator_band_hz
        Band of the actuator-path fit and of the velocity chain's (default 0.5-80 Hz,
        the chain's up to 0.45 of the DAQ rate; bins below ``coherence_min`` are
        dropped, so an unexcited band costs nothing).
    tendon_lowpass_hz
        Zero-phase low-pass (4th-order Butterworth, forward-backward) applied to force
        and ``x_a - x_1`` before the k_h regression (default 40 Hz; noise out, the
        static relation untouched).
    kh_from_locked_tendons
        Without an actuator run, take k_h from the locked identification run's load
        cells (default True) rather than the nominal ``rig`` record.
    general_model
        Fit the general structural model (full symmetric stiffness, modal damping plus
        a dashpot at the control floor) beside the shear building and keep the one the
        Bayesian information criterion prefers (default True; False: the shear
        building only, as before issue 21).
    """

    welch_segment_s: float = 20.0
    welch_overlap: float = 0.5
    band_hz: tuple[float, float] = (0.5, 20.0)
    mode_window_frac: float | None = 0.25
    coherence_min: float = 0.5
    leakage_correction: bool = True
    n_bootstrap: int = 20
    seed: int = 20261212
    actuator_segment_s: float = 4.0
    actuator_band_hz: tuple[float, float] = (0.5, 80.0)
    tendon_lowpass_hz: float = 40.0
    kh_from_locked_tendons: bool = True
    general_model: bool = True

    def __post_init__(self) -> None:
        for name in ("welch_segment_s", "actuator_segment_s", "tendon_lowpass_hz"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"IdentifyConfig.{name} must be finite and > 0, got {v!r}")
        if not 0.0 <= self.welch_overlap < 1.0:
            raise ValueError(
                f"IdentifyConfig.welch_overlap must be in [0, 1), got {self.welch_overlap!r}"
            )
        for name in ("band_hz", "actuator_band_hz"):
            lo, hi = getattr(self, name)
            if not (0.0 <= lo < hi and math.isfinite(hi)):
                raise ValueError(
                    f"IdentifyConfig.{name} must be (low, high), 0 <= low < high, "
                    f"got {getattr(self, name)!r}"
                )
        if self.mode_window_frac is not None and not 0.0 < self.mode_window_frac < 1.0:
            raise ValueError(
                "IdentifyConfig.mode_window_frac must be in (0, 1) or None, "
                f"got {self.mode_window_frac!r}"
            )
        if not 0.0 <= self.coherence_min < 1.0:
            raise ValueError(
                f"IdentifyConfig.coherence_min must be in [0, 1), got {self.coherence_min!r}"
            )
        if self.n_bootstrap < 0:
            raise ValueError(f"IdentifyConfig.n_bootstrap must be >= 0, got {self.n_bootstrap}")


@dataclasses.dataclass(frozen=True)
class ResimulateConfig:
    """Re-simulation options.

    ``feedback``: ``"sensor_model"`` (default; the law reads a model of the lab's
    analog velocity chain) or ``"ideal"`` (exact states).
    ``velocity_chain_lowpass_hz`` / ``velocity_chain_lowpass_order`` /
    ``velocity_differentiator_hz``: the analog chain's low-pass and differentiator
    corner; ``None`` takes them from the ``floor1_vel`` channel metadata
    (``chain_lowpass_hz``, ``chain_lowpass_order``, ``differentiator_hz``) and, where
    absent there, the lab's circuit design: 50 Hz / 2nd order / 100 Hz.
    ``min_substeps``: at least this many plant steps per controller sample.
    ``n_model_draws``: every earthquake trial is re-simulated again with this many
    models drawn from the identified parameters' covariance (seed
    ``model_draw_seed``), for the intervals of Table 1's simulated values (0: none).
    """

    feedback: Literal["ideal", "sensor_model"] = "sensor_model"
    velocity_chain_lowpass_hz: float | None = None
    velocity_chain_lowpass_order: int | None = None
    velocity_differentiator_hz: float | None = None
    min_substeps: int = 1
    n_model_draws: int = 12
    model_draw_seed: int = 20261224

    def __post_init__(self) -> None:
        if self.min_substeps < 1:
            raise ValueError(f"min_substeps must be >= 1, got {self.min_substeps}")
        if self.n_model_draws < 0 or self.n_model_draws == 1:
            raise ValueError(
                f"n_model_draws must be 0 (no intervals) or at least 2, got {self.n_model_draws}"
            )


@dataclasses.dataclass(frozen=True)
class ReportConfig:
    """Report options.

    ``rerun_exaggeration``: factor on the measured displacement in the Rerun 3D view
    (floors move by ``exaggeration x`` their displacement, stated in the viewer).
    ``rerun``: write the ``.rrd`` recordings. ``plots``: embed plots in the pages.
    ``story_height_m``: drawn story height in the 3D view. ``margin_cost``: say what
    the gain-margin design costs in reduction (:mod:`pipeline.compare.margin_cost`:
    the day page's section and ``summary.json`` ``margin_design_cost``; about 1 s of
    CPU a modified-law repeat group designed with a margin, some 10 % of the committed
    day's cold run; ``false``: not computed, the list empty).
    """

    rerun_exaggeration: float = 20.0
    rerun: bool = True
    plots: bool = True
    story_height_m: float = 0.76
    margin_cost: bool = True

    def __post_init__(self) -> None:
        if not self.rerun_exaggeration > 0:
            raise ValueError(f"rerun_exaggeration must be > 0, got {self.rerun_exaggeration}")
        if not self.story_height_m > 0:
            raise ValueError(f"story_height_m must be > 0, got {self.story_height_m}")


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """The design grid.

    ``laws``: law kinds (``lqr``, ``bang_bang``, ``modified_bang_bang``);
    ``orders``: modified bang-bang orders; ``peak_forces_kN``: design peak forces;
    ``design_margins``: the small-signal gain margins the modified laws are designed
    for (their alpha raised above Eq. 17's bound where needed; 0: Eq. 17's alpha), one
    grid axis; ``min_gain_margin``: the margin a design must have on the sweep's loop
    (rows below it are marked ``below_min_margin``);
    ``controller_rate_hz`` / ``delay_samples``: the digital controller simulated;
    ``design_plant``: ``tendon`` or ``frame`` (see the module docstring);
    ``design_weight``: the weight Q of every law, a key of :data:`DESIGN_WEIGHT_NAMES`
    (default ``acceleration_energy``, the lab's), with ``design_energy_weight`` its gamma;
    ``quiet_s`` / ``quiet_noise_disp_m`` / ``quiet_noise_vel_m_s`` / ``quiet_seed``: the
    limit-cycle test, a quiet record of that length (the last half judged) with that
    white noise (RMS) on the controller's displacement and velocity inputs;
    ``limit_cycle_fraction``: its force RMS over u_max above which a design limit-cycles.
    """

    laws: tuple[str, ...] = ("lqr", "modified_bang_bang")
    orders: tuple[int, ...] = (1, 2, 3)
    peak_forces_kN: tuple[float, ...] = (0.5, 0.75, 1.0, 1.25, 1.5)
    design_margins: tuple[float, ...] = (0.0, 1.5, 2.0)
    min_gain_margin: float = 1.5
    controller_rate_hz: float = 500.0
    delay_samples: int = 1
    design_plant: str = "tendon"
    design_weight: str = "acceleration_energy"
    design_energy_weight: float = 0.4
    quiet_s: float = 8.0
    quiet_noise_disp_m: float = 7.1e-6
    quiet_noise_vel_m_s: float = 2.0e-4
    quiet_seed: int = 12
    limit_cycle_fraction: float = 0.05

    def __post_init__(self) -> None:
        if self.design_plant not in ("tendon", "frame"):
            raise ValueError(f"design_plant must be 'tendon' or 'frame', got {self.design_plant!r}")
        if self.design_weight not in DESIGN_WEIGHT_NAMES:
            raise ValueError(
                f"design_weight must be one of {', '.join(sorted(DESIGN_WEIGHT_NAMES))}, "
                f"got {self.design_weight!r}"
            )
        for law in self.laws:
            if law not in ("lqr", "bang_bang", "modified_bang_bang"):
                raise ValueError(f"laws: unknown law {law!r}")
        for o in self.orders:
            if not 1 <= o <= 5:  # pipeline.physics.control.MAX_SERIES_ORDER
                raise ValueError(f"orders: {o} is not in 1..5")
        if any(not f > 0 for f in self.peak_forces_kN):
            raise ValueError("peak_forces_kN must all be > 0")
        if not self.design_margins or any(not m >= 0 for m in self.design_margins):
            raise ValueError("design_margins must be one or more numbers >= 0")
        for name in ("min_gain_margin", "design_energy_weight", "quiet_noise_disp_m",
                     "quiet_noise_vel_m_s"):  # fmt: skip
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.quiet_s >= 1.0:
            raise ValueError(f"quiet_s must be >= 1 s, got {self.quiet_s!r}")
        if not 0 < self.limit_cycle_fraction < 1:
            raise ValueError(
                f"limit_cycle_fraction must be in (0, 1), got {self.limit_cycle_fraction}"
            )

    def grid(self) -> list[tuple[str, int | None, float]]:
        """``(law, order, peak force kN)`` points, without the margin axis."""
        pts: list[tuple[str, int | None, float]] = []
        for law in self.laws:
            orders: tuple[int | None, ...] = self.orders if law == "modified_bang_bang" else (None,)
            for o in orders:
                for f in self.peak_forces_kN:
                    pts.append((law, o, f))
        return pts

    def design_grid(self) -> list[tuple[str, int | None, float, float]]:
        """``(law, order, peak force kN, design margin)``: :meth:`grid` with the modified
        laws at every one of ``design_margins`` (the other laws at 0: no requirement)."""
        return [
            (law, o, f, m)
            for law, o, f in self.grid()
            for m in (self.design_margins if law == "modified_bang_bang" else (0.0,))
        ]


#: One TOML table per stage: its name and its config class.
STAGE_CONFIGS: dict[str, type] = {
    "ingest": IngestConfig,
    "reconstruct": ReconstructConfig,
    "identify": IdentifyConfig,
    "resimulate": ResimulateConfig,
    "report": ReportConfig,
    "sweep": SweepConfig,
}


def _stage_configs() -> dict[str, type]:
    return STAGE_CONFIGS


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """All stage configs. Build with :func:`load_config` or ``PipelineConfig.default()``."""

    stages: dict[str, Any]

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["stages"][name]
        except KeyError:
            raise AttributeError(name) from None

    @classmethod
    def default(cls) -> PipelineConfig:
        return cls({name: c() for name, c in _stage_configs().items()})

    def as_dict(self) -> dict[str, Any]:
        return {name: to_dict(c) for name, c in self.stages.items()}

    def hash(self, *sections: str) -> str:
        names = sections or tuple(sorted(self.stages))
        return config_hash({n: to_dict(self.stages[n]) for n in names})


def load_config(path: str | Path | None) -> PipelineConfig:
    """Load and validate a pipeline TOML config; ``None`` gives the defaults."""
    if path is None:
        return PipelineConfig.default()
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"config file {p} cannot be read: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    classes = _stage_configs()
    unknown = sorted(set(data) - set(classes))
    if unknown:
        raise ConfigError(
            f"{p}: unknown table [{unknown[0]}]{_did_you_mean(unknown[0], classes)}"
            f" (valid tables: {', '.join(sorted(classes))})"
        )
    stages: dict[str, Any] = {}
    for name, cls in classes.items():
        table = data.get(name, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{p}: [{name}] must be a table")
        try:
            stages[name] = from_dict(cls, table, f"[{name}]")
        except ConfigError as exc:
            raise ConfigError(f"{p}: {exc}") from None
    return PipelineConfig(stages)
