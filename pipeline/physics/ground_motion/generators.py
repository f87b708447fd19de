"""Seeded synthetic ground motions: band-limited white noise and Kanai-Tajimi noise.

:func:`band_limited_white_noise` is the system-identification excitation;
:func:`kanai_tajimi_noise` a stochastic earthquake (Kanai-Tajimi filtered noise under
a :class:`JenningsEnvelope`). Each draws from ``numpy.random.default_rng(seed)`` only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from pipeline.data import ProcessingStep
from pipeline.physics.discretise import van_loan
from pipeline.physics.ground_motion._checks import (
    checked_seed,
    nonnegative_finite,
    positive_finite,
)
from pipeline.physics.ground_motion.motion import GroundMotion

__all__ = [
    "DEFAULT_ENVELOPE",
    "JenningsEnvelope",
    "band_limited_white_noise",
    "kanai_tajimi_noise",
]


def _n_samples(duration_s: float, rate_hz: float) -> int:
    n = round(duration_s * rate_hz) + 1
    if n < 16:
        raise ValueError(
            f"duration_s={duration_s!r} at rate_hz={rate_hz!r} gives {n} samples; need >= 16"
        )
    return n


def _cosine_taper(n: int, n_taper: int) -> np.ndarray:
    """Ones with raised-cosine ramps of ``n_taper`` samples at both ends (0 at the ends)."""
    w = np.ones(n)
    if n_taper > 0:
        ramp = 0.5 * (1.0 - np.cos(np.pi * np.arange(n_taper) / n_taper))
        w[:n_taper] = ramp
        w[n - n_taper :] = ramp[::-1]
    return w


def band_limited_white_noise(
    duration_s: float,
    rate_hz: float,
    f_lo_hz: float,
    f_hi_hz: float,
    rms_m_s2: float,
    seed: int,
    *,
    taper_s: float = 0.5,
    at_rest: bool = False,
) -> GroundMotion:
    """Seeded band-limited white-noise acceleration (for system identification).

    Gaussian white noise from ``numpy.random.default_rng(seed)`` is band-limited by
    FFT masking (every rFFT bin outside ``[f_lo_hz, f_hi_hz]`` and the DC bin set to
    zero: an ideal, zero-phase band-pass, ``0 <= f_lo_hz < f_hi_hz < rate_hz / 2``),
    multiplied by raised-cosine tapers of ``taper_s`` at both ends (so the record starts
    and ends at exactly zero; ``2 taper_s`` shorter than the record, whose last sample is
    at ``duration_s`` rounded to the grid), and scaled so that the RMS over the whole
    record equals ``rms_m_s2`` exactly.

    ``at_rest``: taper the *displacement* instead (a table drive): the band-limited
    displacement ``d`` (the masked spectrum over ``-(2 pi f)^2``) is multiplied by the
    raised-cosine taper ``w`` of ``max(taper_s, 1 / f_lo_hz)`` and the record is ``(w d)''``
    (``w a + 2 w' v + w'' d``, exact), so its double integral starts and ends at rest and
    stays within the band-limited displacement: a long record cannot drift. Equal to the
    masked noise between the tapers (before scaling).
    """
    duration = positive_finite("duration_s", duration_s)
    fs = positive_finite("rate_hz", rate_hz)
    f_lo = nonnegative_finite("f_lo_hz", f_lo_hz)
    f_hi = positive_finite("f_hi_hz", f_hi_hz)
    rms = positive_finite("rms_m_s2", rms_m_s2)
    seed_i = checked_seed(seed)
    taper = nonnegative_finite("taper_s", taper_s)
    nyquist = 0.5 * fs
    if not f_lo < f_hi:
        raise ValueError(f"f_lo_hz ({f_lo}) must be below f_hi_hz ({f_hi})")
    if not f_hi < nyquist:
        raise ValueError(f"f_hi_hz ({f_hi}) must be below the Nyquist frequency {nyquist} Hz")
    n = _n_samples(duration, fs)
    n_taper = round(taper * fs)
    if 2 * n_taper >= n:
        raise ValueError(f"taper_s ({taper}) is too long for duration_s ({duration})")

    rng = np.random.default_rng(seed_i)
    w = rng.standard_normal(n)
    spec = np.fft.rfft(w)
    f = np.fft.rfftfreq(n, d=1.0 / fs)
    keep = (f >= f_lo) & (f <= f_hi) & (f > 0.0)
    if not np.any(keep):
        raise ValueError(
            f"band {f_lo}-{f_hi} Hz holds no frequency bin of a {duration} s record "
            f"(resolution {fs / n:.4g} Hz)"
        )
    spec[~keep] = 0.0
    if at_rest:
        n_taper = max(n_taper, round(fs / max(f_lo, f[keep][0])))
        if 2 * n_taper >= n:
            raise ValueError(
                f"duration_s ({duration}) is too short for a displacement taper of "
                f"{n_taper / fs} s (1 / f_lo_hz) at each end"
            )
        x = _at_rest_noise(spec, f, n, n_taper, fs)
    else:
        x = np.fft.irfft(spec, n=n) * _cosine_taper(n, n_taper)
    x *= rms / np.sqrt(np.mean(x * x))
    return GroundMotion(
        name="band_limited_white_noise",
        dt_s=1.0 / fs,
        acc_m_s2=x,
        source=(
            f"synthetic: band-limited white noise {f_lo:g}-{f_hi:g} Hz, "
            f"rms {rms:g} m/s^2, seed {seed_i}"
        ),
        units_note="generated in m/s^2",
        steps=(
            ProcessingStep(
                "band_limited_white_noise",
                {
                    "duration_s": duration,
                    "rate_hz": fs,
                    "f_lo_hz": f_lo,
                    "f_hi_hz": f_hi,
                    "rms_m_s2": rms,
                    "seed": seed_i,
                    "taper_s": n_taper / fs,
                    "method": "fft_mask",
                    **({"taper": "displacement"} if at_rest else {}),
                },
            ),
        ),
    )


def _at_rest_noise(spec: np.ndarray, f: np.ndarray, n: int, n_taper: int, fs: float
                   ) -> np.ndarray:  # fmt: skip
    """``(w d)''`` for the masked spectrum ``spec`` (acceleration), ``w`` the raised-cosine
    taper of ``n_taper`` samples, ``d`` and ``v`` its band-limited displacement and
    velocity; ``w'`` and ``w''`` analytic."""
    w_rad = 2.0 * np.pi * f
    w_rad[0] = 1.0  # the DC bin is zero in spec
    a = np.fft.irfft(spec, n=n)
    v = np.fft.irfft(spec / (1j * w_rad), n=n)
    d = np.fft.irfft(spec / -(w_rad * w_rad), n=n)
    w = _cosine_taper(n, n_taper)
    dw = np.zeros(n)
    ddw = np.zeros(n)
    phase = np.pi * np.arange(n_taper) / n_taper
    rate = np.pi / n_taper * fs  # d(phase)/dt, rad/s
    dw[:n_taper] = 0.5 * rate * np.sin(phase)
    ddw[:n_taper] = 0.5 * rate * rate * np.cos(phase)
    dw[n - n_taper :] = -dw[:n_taper][::-1]
    ddw[n - n_taper :] = ddw[:n_taper][::-1]
    return w * a + 2.0 * dw * v + ddw * d


@dataclass(frozen=True)
class JenningsEnvelope:
    """Jennings-type amplitude envelope (Jennings, Housner & Tsai 1968).

    ``e(t) = (t / t_rise_s)^2`` for ``t < t_rise_s``; ``1`` up to ``t_decay_start_s``;
    ``exp(-decay_per_s (t - t_decay_start_s))`` after. The defaults (2 s rise, strong
    motion to 10 s, decay 0.3 /s, so about 0.2 % at 30 s) suit a 30 s table test; they
    are a choice, not a code value.
    """

    t_rise_s: float = 2.0
    t_decay_start_s: float = 10.0
    decay_per_s: float = 0.3

    def __post_init__(self) -> None:
        positive_finite("t_rise_s", self.t_rise_s)
        positive_finite("decay_per_s", self.decay_per_s)
        if not math.isfinite(self.t_decay_start_s) or self.t_decay_start_s < self.t_rise_s:
            raise ValueError(
                f"t_decay_start_s ({self.t_decay_start_s!r}) must be finite and "
                f">= t_rise_s ({self.t_rise_s!r})"
            )

    def __call__(self, t_s: np.ndarray) -> np.ndarray:
        """Envelope values at times ``t_s`` (s)."""
        t = np.asarray(t_s, dtype=np.float64)
        e = np.ones_like(t)
        rise = t < self.t_rise_s
        e[rise] = (np.clip(t[rise], 0.0, None) / self.t_rise_s) ** 2
        decay = t > self.t_decay_start_s
        e[decay] = np.exp(-self.decay_per_s * (t[decay] - self.t_decay_start_s))
        return e


def _kanai_tajimi_stationary(
    omega_g_rad_s: float,
    zeta_g: float,
    dt_s: float,
    n: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Samples of the Kanai-Tajimi process driven by continuous white noise.

    Exact discretization of ``z' = A z + B w``, ``y = C z`` for continuous white noise
    ``w`` of unit spectral density: ``z[k+1] = Ad z[k] + e[k]``, ``e ~ N(0, Qd)``, with
    ``Ad = expm(A dt)`` and ``Qd = int_0^dt expm(A s) B B^T expm(A^T s) ds`` by Van
    Loan's method (:func:`pipeline.physics.discretise.van_loan`). The samples then have
    exactly the autocorrelation of the continuous process (their spectrum is the
    continuous one folded about the Nyquist frequency). Arbitrary scale: the caller
    scales to a target peak.
    """
    wg, zg = omega_g_rad_s, zeta_g
    # Controllable canonical form of H(s); state [x, x'], output wg^2 x + 2 zg wg x'.
    A = np.array([[0.0, 1.0], [-(wg**2), -2.0 * zg * wg]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[wg**2, 2.0 * zg * wg]])
    Ad, Qd = van_loan(A, B @ B.T, dt_s)
    Lq = np.linalg.cholesky(Qd)
    e = rng.standard_normal((n, 2))
    y = np.zeros(n)
    for i in range(2):
        num, den = signal.ss2tf(Ad, Lq, C, np.zeros((1, 2)), input=i)
        y += signal.lfilter(num.ravel(), den, e[:, i])
    return y


#: The default envelope of :func:`kanai_tajimi_noise`.
DEFAULT_ENVELOPE = JenningsEnvelope()


@dataclass(frozen=True)
class _KanaiTajimiSpec:
    """The checked arguments of :func:`kanai_tajimi_noise` and the grid they give."""

    duration_s: float
    rate_hz: float
    pga_m_s2: float
    seed: int
    omega_g_rad_s: float
    zeta_g: float
    envelope: JenningsEnvelope | None
    highpass_hz: float | None
    n: int
    n_taper: int
    dt_s: float
    n_burn: int


def _kanai_tajimi_spec(
    duration_s: float,
    rate_hz: float,
    pga_m_s2: float,
    seed: int,
    omega_g_rad_s: float,
    zeta_g: float,
    envelope: JenningsEnvelope | None,
    highpass_hz: float | None,
    taper_s: float,
) -> _KanaiTajimiSpec:
    """Check the arguments (the first bad one in this order is reported) and size the grid."""
    duration = positive_finite("duration_s", duration_s)
    fs = positive_finite("rate_hz", rate_hz)
    taper = nonnegative_finite("taper_s", taper_s)
    pga = positive_finite("pga_m_s2", pga_m_s2)
    seed_i = checked_seed(seed)
    wg = positive_finite("omega_g_rad_s", omega_g_rad_s)
    zg = positive_finite("zeta_g", zeta_g)
    nyquist = 0.5 * fs
    if not wg / (2.0 * np.pi) < nyquist:
        raise ValueError(
            f"omega_g_rad_s ({wg}) is at or above the Nyquist frequency "
            f"({2.0 * np.pi * nyquist:.6g} rad/s at rate_hz={fs})"
        )
    hp: float | None = None
    if highpass_hz is not None:
        hp = positive_finite("highpass_hz", highpass_hz)
        if not hp < nyquist:
            raise ValueError(f"highpass_hz ({hp}) must be below the Nyquist frequency {nyquist}")
    if envelope is not None and not isinstance(envelope, JenningsEnvelope):
        raise ValueError(f"envelope must be a JenningsEnvelope or None, got {envelope!r}")
    n = _n_samples(duration, fs)
    n_taper = round(taper * fs)
    if 2 * n_taper >= n:
        raise ValueError(f"taper_s ({taper}) is too long for duration_s ({duration})")
    dt = 1.0 / fs
    n_burn = math.ceil(10.0 / (zg * wg) / dt)
    return _KanaiTajimiSpec(
        duration_s=duration,
        rate_hz=fs,
        pga_m_s2=pga,
        seed=seed_i,
        omega_g_rad_s=wg,
        zeta_g=zg,
        envelope=envelope,
        highpass_hz=hp,
        n=n,
        n_taper=n_taper,
        dt_s=dt,
        n_burn=n_burn,
    )


def _kanai_tajimi_shaped(spec: _KanaiTajimiSpec) -> np.ndarray:
    """Draw the stationary process, then envelope, high-pass, taper and scale it to the PGA."""
    n, dt = spec.n, spec.dt_s
    x = _kanai_tajimi_stationary(
        spec.omega_g_rad_s, spec.zeta_g, dt, n + spec.n_burn, np.random.default_rng(spec.seed)
    )[spec.n_burn :]
    t = np.arange(n) * dt
    if spec.envelope is not None:
        x = x * spec.envelope(t)
    if spec.highpass_hz is not None:
        sos = signal.butter(4, spec.highpass_hz, btype="highpass", fs=spec.rate_hz, output="sos")
        x = signal.sosfiltfilt(sos, x)
    x = x * _cosine_taper(n, spec.n_taper)
    x = x * (spec.pga_m_s2 / np.max(np.abs(x)))
    return x


def _kanai_tajimi_step(spec: _KanaiTajimiSpec) -> ProcessingStep:
    """The processing record of one Kanai-Tajimi record."""
    envelope = spec.envelope
    env_params: dict[str, object] = (
        {}
        if envelope is None
        else {
            "t_rise_s": envelope.t_rise_s,
            "t_decay_start_s": envelope.t_decay_start_s,
            "decay_per_s": envelope.decay_per_s,
        }
    )
    return ProcessingStep(
        "kanai_tajimi_noise",
        {
            "duration_s": spec.duration_s,
            "rate_hz": spec.rate_hz,
            "omega_g_rad_s": spec.omega_g_rad_s,
            "zeta_g": spec.zeta_g,
            "pga_m_s2": spec.pga_m_s2,
            "seed": spec.seed,
            "envelope": "jennings" if envelope is not None else "none",
            **env_params,
            "highpass_hz": spec.highpass_hz,
            "taper_s": spec.n_taper / spec.rate_hz,
            "burn_in_samples": spec.n_burn,
        },
    )


def kanai_tajimi_noise(
    duration_s: float,
    rate_hz: float,
    *,
    pga_m_s2: float,
    seed: int,
    omega_g_rad_s: float = 15.6,
    zeta_g: float = 0.6,
    envelope: JenningsEnvelope | None = DEFAULT_ENVELOPE,
    highpass_hz: float | None = 0.1,
    taper_s: float = 0.5,
) -> GroundMotion:
    """Seeded stochastic earthquake: Kanai-Tajimi filtered noise with an envelope.

    Continuous Gaussian white noise drives the Kanai-Tajimi filter

    .. math:: H(s) = \\frac{2 \\zeta_g \\omega_g s + \\omega_g^2}
                         {s^2 + 2 \\zeta_g \\omega_g s + \\omega_g^2}

    (``omega_g_rad_s`` 15.6 rad/s and ``zeta_g`` 0.6: firm soil, the classic values;
    ``omega_g / (2 pi)`` must be below the Nyquist frequency of ``rate_hz``), discretized
    exactly for a white-noise input: on the controllable canonical state space, transition
    ``expm(A dt)`` and discrete noise covariance by Van Loan's method, so the samples have
    the autocorrelation of the continuous process (a zero-order hold of discrete noise
    through the ZOH-discretized filter would instead raise the spectrum by about 5 % at an
    eighth of the sample rate). The recursion runs in ``scipy.signal.lfilter``, seeded by
    ``numpy.random.default_rng(seed)``. A burn-in of ``10 / (zeta_g omega_g)`` is run and
    discarded so the process is stationary from t = 0. The process is then multiplied by
    ``envelope`` (:data:`DEFAULT_ENVELOPE`: 2 s rise, plateau to 10 s, decay 0.3 /s;
    ``None``: stationary), high-pass filtered lightly (4th-order zero-phase Butterworth at
    ``highpass_hz``, ``None`` for none: a baseline correction, since the Kanai-Tajimi
    spectrum is non-zero at 0 Hz and the ground displacement would drift), given
    raised-cosine tapers of ``taper_s`` at both ends (0 for none; the zero-phase high-pass
    leaves small non-zero end values) and scaled so that the peak absolute acceleration
    equals ``pga_m_s2`` exactly.

    The one-sided spectrum of the stationary process has its peak at
    ``omega_g sqrt(sqrt(1 + 8 zeta_g^2) - 1) / (2 zeta_g)`` (0.82 omega_g for
    zeta_g = 0.6).
    """
    spec = _kanai_tajimi_spec(
        duration_s,
        rate_hz,
        pga_m_s2,
        seed,
        omega_g_rad_s,
        zeta_g,
        envelope,
        highpass_hz,
        taper_s,
    )
    x = _kanai_tajimi_shaped(spec)
    return GroundMotion(
        name="kanai_tajimi_noise",
        dt_s=spec.dt_s,
        acc_m_s2=x,
        source=(
            f"synthetic: Kanai-Tajimi noise, omega_g {spec.omega_g_rad_s:g} rad/s, "
            f"zeta_g {spec.zeta_g:g}, PGA {spec.pga_m_s2:g} m/s^2, seed {spec.seed}"
        ),
        units_note="generated in m/s^2",
        steps=(_kanai_tajimi_step(spec),),
    )
