"""The :class:`GroundMotion` record: a uniformly sampled ground acceleration, m/s^2.

Its processing methods (:meth:`GroundMotion.scaled`, :meth:`GroundMotion.resampled`)
return new objects and append a :class:`~pipeline.data.ProcessingStep` to ``steps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
from scipy import interpolate, signal

from pipeline.data import ProcessingStep
from pipeline.physics.ground_motion._checks import positive_finite

__all__ = ["GroundMotion"]

#: Largest denominator accepted for the rational resampling ratio up/down.
_MAX_RATIONAL_DENOMINATOR = 1000
#: Relative tolerance for a rational approximation to count as exact.
_RATIONAL_RTOL = 1e-9
#: The dense grid of the non-rational resampling path is at least this many times the
#: target rate.
_DENSE_OVERSAMPLING = 8
#: Anti-aliasing FIR of the resampling: Kaiser window with this beta (about 86 dB
#: stop-band attenuation, pass-band ripple about 5e-5) and this many taps per side per
#: unit of the larger rate factor (twice scipy's default length, for about the same
#: transition width as scipy's default beta = 5 filter).
_KAISER_BETA = 8.6
_FIR_HALF_LEN_PER_RATE = 20


@dataclass(frozen=True, eq=False)
class GroundMotion:
    """A uniformly sampled ground acceleration record.

    ``name``: a record key or the file stem (free text: never use as a path); ``dt_s``:
    the sample interval (s, positive); ``acc_m_s2``: one value a sample, sample k at
    t = k dt_s, stored as a read-only ``float64`` copy; ``source``: the file path or how
    the record was made; ``scale``: the factor already applied relative to the source;
    ``units_note``: how the source units were converted; ``description``: a longer human
    description (the AT2 header's event line); ``steps``: the processing applied since the
    record was read, in order. Equality is identity (``eq=False``): records hold arrays.
    """

    name: str
    dt_s: float
    acc_m_s2: np.ndarray
    source: str
    scale: float = 1.0
    units_note: str = ""
    description: str = ""
    steps: tuple[ProcessingStep, ...] = field(default=())

    def __post_init__(self) -> None:
        dt = positive_finite("dt_s", self.dt_s)
        acc = np.array(self.acc_m_s2, dtype=np.float64, copy=True)
        if acc.ndim != 1:
            raise ValueError(
                f"acc_m_s2 of ground motion {self.name!r} must be 1-D, got shape {acc.shape}"
            )
        if acc.size < 2:
            raise ValueError(
                f"acc_m_s2 of ground motion {self.name!r} needs at least 2 samples, got {acc.size}"
            )
        if not np.all(np.isfinite(acc)):
            bad = int(np.flatnonzero(~np.isfinite(acc))[0])
            raise ValueError(
                f"acc_m_s2 of ground motion {self.name!r} has a non-finite value at sample {bad}"
            )
        scale = float(self.scale)
        if not math.isfinite(scale):
            raise ValueError(f"scale of ground motion {self.name!r} must be finite")
        acc.flags.writeable = False
        object.__setattr__(self, "dt_s", dt)
        object.__setattr__(self, "acc_m_s2", acc)
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "steps", tuple(self.steps))

    # -- properties

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.acc_m_s2.size)

    @property
    def t_s(self) -> np.ndarray:
        """Sample times, s: ``k * dt_s`` for k = 0 .. n_samples - 1."""
        return np.arange(self.n_samples, dtype=np.float64) * self.dt_s

    @property
    def duration_s(self) -> float:
        """Time of the last sample, s: ``(n_samples - 1) * dt_s``."""
        return float((self.n_samples - 1) * self.dt_s)

    @property
    def rate_hz(self) -> float:
        """Sample rate, Hz."""
        return 1.0 / self.dt_s

    @property
    def pga_m_s2(self) -> float:
        """Peak ground acceleration, m/s^2: ``max |acc_m_s2|``."""
        return float(np.max(np.abs(self.acc_m_s2)))

    # -- processing

    def _derive(
        self,
        step: ProcessingStep,
        *,
        acc_m_s2: np.ndarray | None = None,
        dt_s: float | None = None,
        scale: float | None = None,
    ) -> GroundMotion:
        return GroundMotion(
            name=self.name,
            dt_s=self.dt_s if dt_s is None else dt_s,
            acc_m_s2=self.acc_m_s2 if acc_m_s2 is None else acc_m_s2,
            source=self.source,
            scale=self.scale if scale is None else scale,
            units_note=self.units_note,
            description=self.description,
            steps=(*self.steps, step),
        )

    def scaled(self, factor: float) -> GroundMotion:
        """Return the record multiplied by ``factor`` (finite, non-zero; a negative one also
        reverses the polarity): name unchanged, scale multiplied.
        """
        try:
            f = float(factor)
        except (TypeError, ValueError):
            raise ValueError(f"factor must be a number, got {factor!r}") from None
        if not math.isfinite(f) or f == 0.0:
            raise ValueError(f"factor must be finite and non-zero, got {factor!r}")
        return self._derive(
            ProcessingStep("scale", {"factor": f}),
            acc_m_s2=self.acc_m_s2 * f,
            scale=self.scale * f,
        )

    def resampled(self, rate_hz: float) -> GroundMotion:
        """Return the record band-limited and resampled to ``rate_hz`` (positive).

        The output has ``dt_s = 1 / rate_hz`` and covers the same time span
        ``[0, duration_s]``. Content above the lower of the two Nyquist frequencies is
        removed (anti-aliasing when downsampling; no imaging when upsampling).

        Method: if the rate ratio ``rate_hz * dt_s`` equals a fraction up/down with
        down <= 1000 (to a relative 1e-9, found by
        ``fractions.Fraction(ratio).limit_denominator``), polyphase filtering by
        :func:`scipy.signal.resample_poly` (Kaiser-windowed FIR, beta 8.6, pass-band
        ripple about 5e-5; ``padtype="line"`` so an offset or trend at the ends does
        not ring). Otherwise the record is upsampled by an integer factor with
        ``resample_poly`` to a dense grid (at least 8 times the target rate) through a
        Kaiser FIR whose cutoff is the lower Nyquist frequency, and a cubic spline through
        the dense samples is evaluated on the target grid.
        """
        fs_new = positive_finite("rate_hz", rate_hz)
        fs_old = 1.0 / self.dt_s
        ratio = fs_new * self.dt_s
        n_new = math.floor(self.duration_s * fs_new * (1.0 + 1e-12)) + 1
        if n_new < 2:
            raise ValueError(
                f"rate_hz={rate_hz!r} leaves fewer than 2 samples of ground motion "
                f"{self.name!r} ({self.duration_s} s)"
            )
        frac = Fraction(ratio).limit_denominator(_MAX_RATIONAL_DENOMINATOR)
        if frac == 1 and abs(ratio - 1.0) <= _RATIONAL_RTOL:
            return self
        x = self.acc_m_s2
        if abs(float(frac) - ratio) <= _RATIONAL_RTOL * ratio:
            up, down = frac.numerator, frac.denominator
            max_rate = max(up, down)
            h = signal.firwin(
                2 * _FIR_HALF_LEN_PER_RATE * max_rate + 1,
                1.0 / max_rate,
                window=("kaiser", _KAISER_BETA),
            )
            y = signal.resample_poly(x, up, down, window=h, padtype="line")
            method = "resample_poly"
            params: dict[str, object] = {"up": up, "down": down}
        else:
            L = max(2, math.ceil(_DENSE_OVERSAMPLING * fs_new / fs_old))
            fs_dense = L * fs_old
            f_c = 0.5 * min(fs_old, fs_new)
            half_len = _FIR_HALF_LEN_PER_RATE * math.ceil(fs_dense / (2.0 * f_c))
            h = signal.firwin(2 * half_len + 1, f_c, window=("kaiser", _KAISER_BETA), fs=fs_dense)
            dense = signal.resample_poly(x, L, 1, window=h, padtype="line")
            t_dense = np.arange(dense.size) / fs_dense
            spline = interpolate.CubicSpline(t_dense, dense, bc_type="not-a-knot")
            y = spline(np.arange(n_new) / fs_new)
            method = "dense_resample_poly_cubic_spline"
            params = {"upsample": L, "cutoff_hz": f_c}
        y = np.asarray(y[:n_new], dtype=np.float64)
        if y.size < n_new:  # pragma: no cover - resample_poly returns ceil(n up / down)
            y = np.concatenate([y, np.zeros(n_new - y.size)])
        return self._derive(
            ProcessingStep(
                "resample",
                {"rate_hz": fs_new, "from_rate_hz": fs_old, "method": method, **params},
            ),
            acc_m_s2=y,
            dt_s=1.0 / fs_new,
        )

    def at(self, t_s: np.ndarray | float) -> np.ndarray:
        """The record at times ``t_s`` (s, finite, any shape) by linear interpolation, m/s^2.

        Zero before t = 0 and after the last sample (the ground is at rest). Used to
        feed a simulator on its own time grid. Linear interpolation does not
        band-limit: if the target grid is coarser than the record's, call
        :meth:`resampled` first, or the high-frequency content aliases.
        """
        t = np.asarray(t_s, dtype=np.float64)
        if not np.all(np.isfinite(t)):
            raise ValueError("t_s must be finite")
        return np.interp(t, self.t_s, self.acc_m_s2, left=0.0, right=0.0)
