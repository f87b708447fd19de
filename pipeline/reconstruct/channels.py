"""DAQ channels of one trial as reconstruction uses them.

The quiet window (samples before the ``start`` event, minus a guard) and its statistics,
channel lookup with checks, offset removal (quiet-data median) and anti-alias
compensation (:class:`TrialChannels`, which returns each channel as a
:class:`PreparedChannel` that says what was done to it), and the motion sensors of a
trial prepared together (:func:`motion_sensors`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pipeline.config import ReconstructConfig
from pipeline.data import UNIT_TO_SI, Trial
from pipeline.reconstruct.signals import compensate_anti_alias

# ------------------------------------------------------------------- quiet window


def quiet_mask(t: np.ndarray, config: ReconstructConfig) -> np.ndarray:
    """The quiet samples: ``t <= -quiet_guard_s``, at most ``quiet_window_s`` of them."""
    end = -config.quiet_guard_s
    mask = t <= end
    if config.quiet_window_s is not None:
        mask &= t >= end - config.quiet_window_s
    return mask


def quiet_samples(x: np.ndarray, quiet: np.ndarray) -> np.ndarray:
    """The valid (finite) quiet samples of ``x``, in float64 (held samples are single)."""
    q = np.asarray(x[quiet], dtype=np.float64)
    return q[np.isfinite(q)]


def quiet_variance(x: np.ndarray, quiet: np.ndarray) -> float:
    """Variance of the valid quiet samples of ``x``; 0 with fewer than two."""
    q = quiet_samples(x, quiet)
    return float(np.var(q)) if q.size > 1 else 0.0


def quantisation_step(trial: Trial, name: str, bits: int) -> float:
    """Quantisation step of a DAQ channel in SI, 0 if the metadata cannot say.

    The channel's own ``adc_bits`` (docs/raw-format.md; validated by ingest) wins over
    ``bits`` (the config's default resolution for channels that do not state theirs).
    """
    info = trial.info(name)
    if info.range_v is None or info.sensitivity is None or info.unit not in UNIT_TO_SI:
        return 0.0
    stated = info.extra.get("adc_bits")
    if stated is not None:
        bits = int(stated)
    return float(2.0 * info.range_v * abs(info.sensitivity) * UNIT_TO_SI[info.unit] / 2**bits)


# ----------------------------------------------------------------------- channels


@dataclass(frozen=True, eq=False)
class PreparedChannel:
    """One DAQ channel in SI with its quiet median removed.

    ``compensation`` holds the analog filter that was divided out (``lowpass_hz``,
    ``lowpass_order``), ``None`` when the channel was not compensated;
    ``no_metadata`` says that compensation was asked for but the channel metadata do
    not describe its anti-alias filter.
    """

    name: str
    x: np.ndarray
    offset: float
    compensation: dict[str, float] | None = None
    no_metadata: bool = False


@dataclass(frozen=True, eq=False)
class TrialChannels:
    """Read access to a trial's DAQ channels, with the quiet window and settings."""

    trial: Trial
    config: ReconstructConfig
    quiet: np.ndarray
    fs: float

    def has(self, name: str) -> bool:
        return name in self.trial.daq

    def recorded(self, name: str, purpose: str) -> np.ndarray:
        """Channel ``name`` as recorded (SI) and as the trial holds it (its samples'
        dtype, :data:`~pipeline.data.SAMPLE_DTYPE`; not copied, read only); ``purpose``
        names the need in the error."""
        if name not in self.trial.daq:
            raise ValueError(
                f"trial {self.trial.stem!r}: DAQ channel {name!r} is missing (needed for {purpose})"
            )
        x = np.asarray(self.trial.daq[name])
        if x.shape != self.trial.t_s.shape:
            raise ValueError(
                f"trial {self.trial.stem!r}: DAQ channel {name!r} has {x.size} samples, "
                f"the time base {self.trial.t_s.size}"
            )
        return x

    def raw(self, name: str, purpose: str) -> np.ndarray:
        """Channel ``name`` as recorded (SI), in float64 (the recorded array itself when
        it is float64 already: not to be written); ``purpose`` names the need in the
        error."""
        return np.asarray(self.recorded(name, purpose), dtype=np.float64)

    def quiet_median(self, name: str, x: np.ndarray) -> float:
        """Median of the valid quiet samples of ``x`` (channel ``name``)."""
        q = quiet_samples(x, self.quiet)
        if q.size < self.config.min_quiet_samples:
            raise ValueError(
                f"trial {self.trial.stem!r}: channel {name!r} has {q.size} valid quiet samples "
                f"before the start event (ReconstructConfig.min_quiet_samples = "
                f"{self.config.min_quiet_samples}); offsets cannot be removed"
            )
        return float(np.median(q))

    def get(self, name: str, purpose: str, compensate: bool = True) -> PreparedChannel:
        """Channel in SI, quiet median removed, anti-alias compensated if configured."""
        x = self.raw(name, purpose)
        off = self.quiet_median(name, x)
        # a float64 copy of the held samples is this function's own: the offset taken in place
        x = x - off if x is self.trial.daq[name] else np.subtract(x, off, out=x)
        if not compensate:
            return PreparedChannel(name, x, off)
        return anti_alias_compensated(self.trial, name, x, self.fs, self.config, off)


def anti_alias_compensated(
    trial: Trial,
    name: str,
    x: np.ndarray,
    fs_hz: float,
    config: ReconstructConfig,
    offset: float = 0.0,
) -> PreparedChannel:
    """``x``, samples of DAQ channel ``name`` at ``fs_hz``, with the analog anti-alias
    filter of its channel metadata divided out (:func:`compensate_anti_alias`) as ``config``
    says (``compensate_anti_alias``, ``aa_pass_fraction``, ``aa_stop_fraction``,
    ``aa_pad_s``); ``x`` itself when the config turns it off or the metadata do not
    describe the filter (``offset``: the quiet median already removed from ``x``, kept
    on the result). The one place a channel is compensated: reconstruction's channels
    and re-simulation's recorded actuator command."""
    if not config.compensate_anti_alias:
        return PreparedChannel(name, x, offset)
    info = trial.info(name)
    if info.lowpass_hz is None or info.lowpass_order is None:
        return PreparedChannel(name, x, offset, no_metadata=True)
    compensation: dict[str, float] = {
        "lowpass_hz": float(info.lowpass_hz),
        "lowpass_order": int(info.lowpass_order),
    }
    x = compensate_anti_alias(
        x,
        fs_hz,
        compensation["lowpass_hz"],
        int(info.lowpass_order),
        config.aa_pass_fraction,
        config.aa_stop_fraction,
        config.aa_pad_s,
    )
    return PreparedChannel(name, x, offset, compensation)


# ------------------------------------------------------------------ motion sensors


@dataclass(frozen=True, eq=False)
class MotionSensors:
    """The displacement transducers and accelerometers of a trial, prepared.

    Offsets removed and compensated (:meth:`TrialChannels.get`), in the order they
    were read; ``floor_disp[i]`` is ``None`` for a floor without a displacement
    transducer (no ``floor<i+1>_disp`` channel). The uncompensated relative
    displacement is :func:`raw_relative_displacement`.
    """

    base_disp: PreparedChannel
    base_acc: PreparedChannel
    floor_disp: tuple[PreparedChannel | None, ...]
    floor_acc: tuple[PreparedChannel, ...]

    def without_displacement_samples(self) -> MotionSensors:
        """These sensors with the displacement transducers' samples dropped (their
        metadata kept), for a driver that has made the relative displacement from them
        and need not hold them (:mod:`pipeline.memory`)."""
        empty = np.zeros(0)
        return dataclasses.replace(
            self,
            base_disp=dataclasses.replace(self.base_disp, x=empty),
            floor_disp=tuple(
                None if d is None else dataclasses.replace(d, x=empty) for d in self.floor_disp
            ),
        )

    def in_read_order(self) -> tuple[PreparedChannel, ...]:
        disp = tuple(d for d in self.floor_disp if d is not None)
        return (self.base_disp, self.base_acc, *disp, *self.floor_acc)

    @property
    def floors_without_displacement(self) -> tuple[int, ...]:
        """1-based floors that have no displacement transducer."""
        return tuple(i + 1 for i, d in enumerate(self.floor_disp) if d is None)


def motion_sensors(channels: TrialChannels, n_stories: int) -> MotionSensors:
    """Read and prepare the base and floor displacements and accelerations; a floor's
    displacement transducer may be missing (``None``), its accelerometer may not."""
    floors = range(1, n_stories + 1)
    base_disp = channels.get("base_disp", "relative displacement")
    base_acc = channels.get("base_acc", "relative acceleration")
    floor_disp = tuple(
        channels.get(f"floor{i}_disp", "relative displacement")
        if channels.has(f"floor{i}_disp")
        else None
        for i in floors
    )
    floor_acc = tuple(channels.get(f"floor{i}_acc", "absolute acceleration") for i in floors)
    return MotionSensors(base_disp, base_acc, floor_disp, floor_acc)


def raw_relative_displacement(channels: TrialChannels, sensors: MotionSensors) -> np.ndarray:
    """The *uncompensated* relative displacement ``floor<i>_disp - base_disp`` with its
    quiet median removed, ``(n, n_stories)``, NaN on a floor without a transducer: what
    the lab's real-time chain sees."""
    floors = range(1, len(sensors.floor_disp) + 1)
    floor_disp = sensors.floor_disp
    n_stories = len(floor_disp)
    base_raw = channels.raw("base_disp", "relative displacement")
    rel_raw = np.full((base_raw.size, n_stories), np.nan)
    for i in floors:  # the columns computed in float64 from the held samples, in place
        if floor_disp[i - 1] is not None:
            floor_raw = channels.recorded(f"floor{i}_disp", "relative displacement")
            np.subtract(floor_raw, base_raw, out=rel_raw[:, i - 1])
    measured = [i for i in range(n_stories) if floor_disp[i] is not None]
    if measured:
        rel_raw[:, measured] -= np.nanmedian(rel_raw[channels.quiet][:, measured], axis=0)
    return rel_raw
