r"""The virtual lab's transducers, anti-alias filters, ADCs and device clocks.

Every DAQ channel: the physical signal on the physics grid, the analog Butterworth
anti-alias filter simulated exactly on that grid (first-order hold, second-order
sections), sampled at the DAQ instants, plus the transducer's zero error and white
noise, to volts ``v = eng / sensitivity + offset_v``, then the 16-bit two's-complement
ADC over +-``range_v`` (a saturated sample reads ``-range_v`` or ``range_v - 1 LSB``).
So ``engineering = (volts - offset_v) * sensitivity`` recovers the noisy signal to half
a quantization step: :class:`SensorReading` keeps it (``eng``) for the round-trip
checks. The devices sample on the common physics grid with their own phases
(:func:`physics_rate_for`, :func:`antialias_cutoff_hz`). docs/virtual-lab.md
("Sensors", "Devices and clocks", "DAQ rates and channels") has the values and why.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.signal as sig

from pipeline.formats.raw import ADC_BITS_KEY, adc_code_limits_v, adc_lsb_v
from pipeline.physics.discretise import discretise

__all__ = [
    "ADC_BITS",
    "AntiAliasFilter",
    "DeviceTiming",
    "SensorReading",
    "SensorSpec",
    "adc_quantize",
    "adc_saturated",
    "antialias_cutoff_hz",
    "default_sensor_specs",
    "physics_rate_for",
    "quantization_step_v",
    "with_rate_antialias",
    "with_velocity_chain",
]

#: Resolution of every ADC in the virtual lab.
ADC_BITS = 16


def quantization_step_v(range_v: float, bits: int = ADC_BITS) -> float:
    """One ADC code, volts: ``2 range_v / 2**bits``."""
    if not (math.isfinite(range_v) and range_v > 0):
        raise ValueError(f"range_v must be finite and > 0, got {range_v!r}")
    return adc_lsb_v(range_v, bits)


def adc_quantize(volts: np.ndarray, range_v: float, bits: int = ADC_BITS) -> np.ndarray:
    """A two's-complement ADC: round to the nearest code, saturating at the bottom code
    ``-range_v`` and the top code ``range_v - 1 LSB``."""
    step = quantization_step_v(range_v, bits)
    code = np.clip(
        np.round(np.asarray(volts, float) / step), -(2 ** (bits - 1)), 2 ** (bits - 1) - 1
    )
    return code * step


def adc_saturated(volts: np.ndarray, range_v: float, bits: int = ADC_BITS) -> np.ndarray:
    """Where the ADC input lies beyond its codes' rounding intervals (the output is the
    bottom or top code and no longer tells the input)."""
    lo, hi = adc_code_limits_v(range_v, bits)
    half = 0.5 * quantization_step_v(range_v, bits)
    v = np.asarray(volts, float)
    return (v >= hi + half) | (v < lo - half)


@dataclass(frozen=True)
class AntiAliasFilter:
    """An analog Butterworth low-pass ahead of an ADC."""

    cutoff_hz: float = 100.0
    order: int = 4

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cutoff_hz) and self.cutoff_hz > 0):
            raise ValueError(f"anti-alias cutoff_hz must be > 0, got {self.cutoff_hz!r}")
        if not 1 <= self.order <= 10:
            raise ValueError(f"anti-alias order must be 1..10, got {self.order!r}")

    def discrete_sos(self, dt_s: float) -> np.ndarray:
        """Second-order sections of the filter for an input linear between samples
        ``dt_s`` apart (exact first-order-hold discretization)."""
        z, p, k = sig.butter(self.order, 2 * math.pi * self.cutoff_hz, analog=True, output="zpk")
        a, b, c, d = sig.zpk2ss(z, p, k)
        # (with an unused zero-order-hold column: the augmented matrix the virtual lab's
        # days were made with, so the same bits; without it order 8 moves by rounding)
        held = discretise(a, dt_s, zoh=np.zeros(a.shape[0]), foh=b.ravel())
        Phi, G0, G1 = held.transition, held.foh_gain_start, held.foh_gain_end
        # x[k+1] = Phi x[k] + G0 u[k] + G1 u[k+1]; with x' = x - G1 u a standard system
        B = (Phi @ G1 + G0)[:, None]
        D = (c @ G1[:, None] + d).reshape(1, 1)
        zd, pd, kd = sig.ss2zpk(Phi, B, c.reshape(1, -1), D)
        return sig.zpk2sos(zd, pd, kd)

    def apply(self, x: np.ndarray, dt_s: float) -> np.ndarray:
        """Filter a signal given at instants ``dt_s`` apart (settled on ``x[0]`` before
        the first)."""
        sos = self.discrete_sos(dt_s)
        x = np.asarray(x, float)
        return sig.sosfilt(sos, x, zi=sig.sosfilt_zi(sos) * x[0])[0]


@dataclass(frozen=True)
class SensorSpec:
    """One DAQ channel: transducer, calibration, anti-alias filter, ADC.

    ``sensitivity`` is engineering units per volt, ``offset_v`` the calibration
    offset (both written to the channel metadata); ``zero_error_eng`` is the true
    zero's departure from that calibration and ``noise_rms_eng`` the white noise at the
    ADC (both truth only).
    """

    name: str
    quantity: str
    location: str
    frame: str
    unit: str
    sensitivity: float
    offset_v: float
    range_v: float
    noise_rms_eng: float
    zero_error_eng: float = 0.0
    antialias: AntiAliasFilter = field(default_factory=AntiAliasFilter)
    direction: str | None = None
    #: Further channel metadata, ``(key, value)`` strings in order: a velocity channel's
    #: analog chain (docs/raw-format.md, :func:`with_velocity_chain`).
    extra_metadata: tuple[tuple[str, str], ...] = ()

    @property
    def step_eng(self) -> float:
        """One ADC code in engineering units."""
        return quantization_step_v(self.range_v) * self.sensitivity

    def channel_metadata(self, sample_rate_hz: float) -> dict[str, str]:
        """Channel metadata exactly as docs/raw-format.md lists it (all strings)."""
        md = {
            "quantity": self.quantity,
            "location": self.location,
            "frame": self.frame,
            "unit": self.unit,
            "sensitivity": repr(float(self.sensitivity)),
            "offset_v": repr(float(self.offset_v)),
            "range_v": repr(float(self.range_v)),
            "sample_rate_hz": repr(float(sample_rate_hz)),
            "lowpass_hz": repr(float(self.antialias.cutoff_hz)),
            "lowpass_order": str(int(self.antialias.order)),
            ADC_BITS_KEY: str(ADC_BITS),
        }
        if self.direction is not None:
            md["direction"] = self.direction
        md.update(self.extra_metadata)
        return md

    def truth_dict(self) -> dict[str, object]:
        return {
            "quantity": self.quantity,
            "location": self.location,
            "frame": self.frame,
            "unit": self.unit,
            "sensitivity": float(self.sensitivity),
            "offset_v": float(self.offset_v),
            "range_v": float(self.range_v),
            "step_eng": float(self.step_eng),
            "noise_rms_eng": float(self.noise_rms_eng),
            "zero_error_eng": float(self.zero_error_eng),
            "lowpass_hz": float(self.antialias.cutoff_hz),
            "lowpass_order": int(self.antialias.order),
            **({"direction": self.direction} if self.direction is not None else {}),
        }

    def acquire(
        self,
        physical_eng: np.ndarray,
        dt_s: float,
        sample_index: np.ndarray,
        rng: np.random.Generator,
        *,
        sos: np.ndarray | None = None,
    ) -> SensorReading:
        """Run the channel's signal path on a physical signal given on the physics grid.

        ``physical_eng``: the physical quantity in this channel's engineering unit on the
        physics grid (step ``dt_s``); ``sample_index``: the physics-grid indices of the DAQ's
        sample instants; ``sos``: the anti-alias filter's sections for ``dt_s`` (computed if
        not given).
        """
        sections = self.antialias.discrete_sos(dt_s) if sos is None else sos
        x = np.asarray(physical_eng, float)
        # the filter has long settled on the (constant) value the signal starts from
        zi = sig.sosfilt_zi(sections) * x[0]
        filtered = sig.sosfilt(sections, x, zi=zi)[0][sample_index]
        eng = (
            filtered + self.zero_error_eng + self.noise_rms_eng * rng.standard_normal(filtered.size)
        )
        volts_analog = eng / self.sensitivity + self.offset_v
        volts = adc_quantize(volts_analog, self.range_v)
        clipped = adc_saturated(volts_analog, self.range_v)
        return SensorReading(eng=eng, volts=volts, clipped=clipped)


@dataclass(frozen=True)
class SensorReading:
    """What one channel produced: ``eng`` (engineering units at the ADC input, noise
    and zero error included, before quantization), ``volts`` (the ADC output written to
    the file) and where it clipped."""

    eng: np.ndarray
    volts: np.ndarray
    clipped: np.ndarray


#: The physics grid's lowest rate (Hz) and its lowest multiple of the fastest device.
MIN_PHYSICS_RATE_HZ = 4000.0
_PHYSICS_OVER_FASTEST = 2


def physics_rate_for(rates_hz: Sequence[float]) -> float:
    """The physics grid's rate for devices at ``rates_hz`` (whole Hz): the smallest
    common multiple of them all that is at least 4 kHz and twice the fastest, with a whole
    ns step (4 kHz for 1 kHz DAQ, 500 Hz controller, 250 Hz table; 10 kHz for a 5 kHz DAQ
    with a 2 kHz controller)."""
    ints = [round(r) for r in rates_hz]
    if any(i < 1 or abs(i - r) > 1e-9 for i, r in zip(ints, rates_hz, strict=True)):
        raise ValueError(f"device rates must be whole Hz, got {list(rates_hz)}")
    lcm = math.lcm(*ints)
    floor_hz = max(MIN_PHYSICS_RATE_HZ, _PHYSICS_OVER_FASTEST * max(ints))
    m = max(1, math.ceil(floor_hz / lcm))
    for k in range(m, m + 1000):
        if 1_000_000_000 % (k * lcm) == 0:
            return float(k * lcm)
    raise ValueError(f"no physics rate with a whole-ns step for device rates {list(rates_hz)}")


def antialias_cutoff_hz(rate_hz: float) -> float:
    """The anti-alias cutoff of a channel sampled at ``rate_hz``: the lab's 100 Hz filter
    (today's, at 1 kHz), a tenth of the rate above 1 kHz (500 Hz at 5 kHz), and at most
    0.4 of the rate below 250 Hz (80 Hz at 200 Hz, as a delta-sigma DAQ's flat band: the
    reconstruction's compensation of the filter reaches half its cutoff in full, and the
    structure's response, below 60 Hz, must stay inside it)."""
    return max(0.1 * rate_hz, min(100.0, 0.4 * rate_hz))


def with_rate_antialias(spec: SensorSpec, rate_hz: float) -> SensorSpec:
    """``spec`` with the anti-alias filter :func:`antialias_cutoff_hz` of ``rate_hz``
    (the same order)."""
    cutoff = antialias_cutoff_hz(rate_hz)
    if cutoff == spec.antialias.cutoff_hz:
        return spec
    return replace(spec, antialias=AntiAliasFilter(cutoff_hz=cutoff, order=spec.antialias.order))


def with_velocity_chain(
    spec: SensorSpec, lowpass_hz: float, lowpass_order: int, differentiator_hz: float
) -> SensorSpec:
    """A velocity channel's ``spec`` whose metadata records the analog chain it reads
    through (docs/raw-format.md: ``chain_lowpass_hz``, ``chain_lowpass_order``,
    ``differentiator_hz``), as the lab's electronics are built."""
    chain = (
        ("chain_lowpass_hz", repr(float(lowpass_hz))),
        ("chain_lowpass_order", str(int(lowpass_order))),
        ("differentiator_hz", repr(float(differentiator_hz))),
    )
    return replace(spec, extra_metadata=chain)


@dataclass(frozen=True)
class DeviceTiming:
    """Rates of the lab's devices on the common physics grid (all integer divisors).

    ``daq_rate_hz`` is the DAQ's rate; ``channel_rates_hz`` the channels recorded at
    another rate (each a whole divisor of the fastest DAQ rate: one DAQ clock divided
    down).
    """

    physics_rate_hz: float = 4000.0
    daq_rate_hz: float = 1000.0
    controller_rate_hz: float = 500.0
    table_rate_hz: float = 250.0
    controller_delay_samples: int = 1
    channel_rates_hz: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        rates = {"daq_rate_hz": self.daq_rate_hz, "controller_rate_hz": self.controller_rate_hz,
                 "table_rate_hz": self.table_rate_hz}  # fmt: skip
        rates.update({f"channel_rates_hz.{k}": v for k, v in self.channel_rates_hz.items()})
        for name, rate in rates.items():
            r = self.physics_rate_hz / rate
            if abs(r - round(r)) > 1e-9 or round(r) < 1:
                raise ValueError(
                    f"{name}={rate} must divide the physics rate {self.physics_rate_hz} Hz"
                )
        fastest = self.fastest_daq_rate_hz
        for name, rate in self.channel_rates_hz.items():
            r = fastest / rate
            if abs(r - round(r)) > 1e-9:
                raise ValueError(
                    f"channel_rates_hz.{name}={rate} must divide the fastest DAQ rate "
                    f"{fastest} Hz (one DAQ clock divided down)"
                )
        if round(1e9 / self.physics_rate_hz) * self.physics_rate_hz != 1e9:
            raise ValueError(f"physics_rate_hz={self.physics_rate_hz} is not a whole ns step")

    @classmethod
    def for_rates(cls, *, daq_rate_hz: float = 1000.0, controller_rate_hz: float = 500.0,
                  table_rate_hz: float = 250.0, controller_delay_samples: int = 1,
                  channel_rates_hz: Mapping[str, float] | None = None) -> DeviceTiming:  # fmt: skip
        """The timing of devices at these rates on the physics grid :func:`physics_rate_for`
        gives."""
        per = dict(channel_rates_hz or {})
        physics = physics_rate_for([daq_rate_hz, controller_rate_hz, table_rate_hz, *per.values()])
        return cls(physics_rate_hz=physics, daq_rate_hz=daq_rate_hz,
                   controller_rate_hz=controller_rate_hz, table_rate_hz=table_rate_hz,
                   controller_delay_samples=controller_delay_samples,
                   channel_rates_hz=per)  # fmt: skip

    def channel_rate_hz(self, name: str) -> float:
        """The rate of DAQ channel ``name``."""
        return float(self.channel_rates_hz.get(name, self.daq_rate_hz))

    @property
    def fastest_daq_rate_hz(self) -> float:
        """The fastest DAQ channel's rate (the DAQ clock)."""
        return max([self.daq_rate_hz, *self.channel_rates_hz.values()])

    def every(self, rate_hz: float) -> int:
        """Physics steps per sample of a device at ``rate_hz``."""
        return round(self.physics_rate_hz / rate_hz)

    @property
    def step_ns(self) -> int:
        return round(1e9 / self.physics_rate_hz)

    @property
    def dt_s(self) -> float:
        return 1.0 / self.physics_rate_hz

    def truth_dict(self) -> dict[str, object]:
        """``rig.toml``'s ``[timing]`` (``daq_rate_hz``: the fastest DAQ channel's, the truth
        tables' instants)."""
        return {
            "physics_rate_hz": self.physics_rate_hz,
            "daq_rate_hz": self.fastest_daq_rate_hz,
            "controller_rate_hz": self.controller_rate_hz,
            "table_rate_hz": self.table_rate_hz,
            "controller_delay_samples": self.controller_delay_samples,
        }


def default_sensor_specs(
    n_stories: int,
    n_tendons: int,
    rng: np.random.Generator,
    *,
    antialias: AntiAliasFilter | None = None,
) -> Mapping[str, SensorSpec]:
    """The lab's DAQ channels (docs/raw-format.md names) with seeded calibration offsets and
    zero errors. Order: base, floors, actuator, tendons, command."""
    aa = antialias or AntiAliasFilter()

    def off(scale_v: float) -> float:
        return float(np.round(rng.uniform(-scale_v, scale_v), 4))

    def zero(scale_eng: float) -> float:
        return float(rng.normal(0.0, scale_eng))

    specs: dict[str, SensorSpec] = {}

    def add(name: str, quantity: str, location: str, frame: str, unit: str, sens: float,
            rng_v: float, noise: float, zero_sd: float, offset_scale_v: float,
            direction: str | None = None) -> None:  # fmt: skip
        specs[name] = SensorSpec(
            name=name, quantity=quantity, location=location, frame=frame, unit=unit,
            sensitivity=sens, offset_v=off(offset_scale_v), range_v=rng_v,
            noise_rms_eng=noise, zero_error_eng=zero(zero_sd), antialias=aa,
            direction=direction,
        )  # fmt: skip

    # magnetostrictive displacement transducers: +-15 cm over +-10 V
    add("base_disp", "displacement", "base", "absolute", "cm", 1.5, 10.0, 5e-4, 0.01, 0.05)
    # accelerometers: +-2.5 g over +-10 V
    add("base_acc", "acceleration", "base", "absolute", "g", 0.25, 10.0, 8e-4, 0.002, 0.02)
    for i in range(1, n_stories + 1):
        add(f"floor{i}_disp", "displacement", f"floor{i}", "absolute", "cm", 1.5, 10.0, 5e-4,
            0.01, 0.05)  # fmt: skip
        add(f"floor{i}_acc", "acceleration", f"floor{i}", "absolute", "g", 0.25, 10.0, 8e-4,
            0.002, 0.02)  # fmt: skip
        # analog differentiator output: +-50 cm/s over +-10 V
        add(f"floor{i}_vel", "velocity", f"floor{i}", "relative", "cm/s", 5.0, 10.0, 0.02,
            0.02, 0.01)  # fmt: skip
    # actuator LVDT: +-2.5 cm over +-10 V
    add("actuator_disp", "displacement", "actuator", "relative", "cm", 0.25, 10.0, 2e-4, 0.002,
        0.02)  # fmt: skip
    # tendon load cells: 0-20 kN over +-10 V (zero tension reads just above -10 V: an
    # offset_v beyond the range would be bad metadata, docs/raw-format.md)
    for j in range(1, n_tendons + 1):
        specs[f"tendon{j}_force"] = SensorSpec(
            name=f"tendon{j}_force", quantity="force", location=f"tendon{j}", frame="absolute",
            unit="kN", sensitivity=1.0, offset_v=-10.0 + abs(off(0.02)), range_v=10.0,
            noise_rms_eng=4e-3, zero_error_eng=zero(0.01), antialias=aa,
            direction="+1" if j % 2 else "-1",
        )  # fmt: skip
    # the command as the DAQ sees it (an electrical signal: tiny noise, no zero error)
    specs["actuator_cmd"] = SensorSpec(
        name="actuator_cmd", quantity="command", location="actuator", frame="relative",
        unit="cm", sensitivity=0.25, offset_v=0.0, range_v=10.0, noise_rms_eng=5e-5,
        zero_error_eng=0.0, antialias=aa,
    )  # fmt: skip
    return specs
