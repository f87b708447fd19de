"""A synthetic trial with known truth, built directly as a :class:`~pipeline.data.Trial`.

A 3-story shear building (masses 981 kg, story stiffnesses 1880e3, 910e3, 1345e3 N/m as
tested, 0.8 % modal damping) on a table moving with a seeded band-limited random,
earthquake-like displacement. The truth is computed exactly at a fine rate (8 kHz):

- the table displacement is ``e(t) b(t)`` with ``b`` band-limited periodic noise
  (derivatives exact by FFT) and ``e`` a C2 envelope (derivatives analytic), so table
  displacement, velocity and acceleration are mutually exact;
- the structure responds to the table acceleration by ``scipy.signal.lsim``
  (first-order hold between fine samples, matrix exponential);
- every sensor signal (plus sensor noise, white at the fine rate) goes through the
  analog anti-alias Butterworth, simulated at the fine rate by an exact FOH
  discretisation; it is sampled at the DAQ rate, offset, clipped and quantised by a
  16-bit ADC; the truth is sampled at the same instants.

No MCAP is involved; channel metadata follow docs/raw-format.md.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.linalg
import scipy.signal

from pipeline.data import (
    G_M_S2,
    SAMPLE_DTYPE,
    UNIT_TO_SI,
    Channel,
    ChannelInfo,
    Event,
    RigMeta,
    Trial,
    TrialMeta,
)


@dataclass(frozen=True)
class SyntheticSpec:
    """Parameters of a synthetic trial (SI unless the name says otherwise)."""

    seed: int = 0
    fs_hz: float = 1000.0
    fine_factor: int = 8
    quiet_s: float = 1.0
    duration_s: float = 12.0  # after t = 0
    excitation_s: float = 9.0  # strong motion from t = 0, then free vibration
    peak_base_acc_g: float = 0.1
    band_hz: tuple[float, float] = (0.5, 20.0)
    masses_kg: tuple[float, ...] = (981.0, 981.0, 981.0)
    story_stiffness_N_per_m: tuple[float, ...] = (1880e3, 910e3, 1345e3)
    damping_ratio: float = 0.008
    lowpass_hz: float = 100.0
    lowpass_order: int = 4
    adc_bits: int = 16
    disp_noise_m: float = 3e-6
    acc_noise_g: float = 2e-4
    vel_noise_m_s: float = 2e-4
    force_noise_N: float = 2.0
    disp_range_m: float = 0.10
    acc_range_g: float = 1.0
    vel_range_m_s: float = 0.5
    force_range_N: float = 20e3
    n_tendons: int = 2
    tendon_angle_deg: float = 36.0
    tendon_stiffness_N_per_m: float = 438e3
    pretension_N: tuple[float, ...] = (5000.0, 5200.0)
    directions: tuple[float, ...] = (1.0, -1.0)
    analog_lowpass_hz: float = 25.0  # the lab's analog velocity chain
    analog_lowpass_order: int = 2
    analog_diff_corner_hz: float = 80.0
    acc_bias_drift_g: float = 1e-4  # linear accelerometer drift over the record
    nan_gaps: tuple[tuple[str, float, float], ...] = ()  # (channel, t0_s, t1_s)
    #: The dtype the trial holds its samples in: ingest's (pipeline.data.SAMPLE_DTYPE);
    #: "float64" for the samples as computed, before that rounding.
    sample_dtype: str = np.dtype(SAMPLE_DTYPE).name


def modal_damping_matrix(M: np.ndarray, K: np.ndarray, zeta: float) -> np.ndarray:
    """Damping matrix with equal modal damping ``zeta`` in every mode."""
    w2, phi = scipy.linalg.eigh(K, M)
    phi = phi / np.sqrt(np.einsum("ij,ik,kj->j", phi, M, phi))
    w = np.sqrt(w2)
    Mphi = M @ phi
    return np.asarray(Mphi @ np.diag(2.0 * zeta * w) @ Mphi.T)


def shear_building(
    masses_kg: tuple[float, ...], k_N_per_m: tuple[float, ...], zeta: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K of a shear building (story stiffnesses from the base up)."""
    n = len(masses_kg)
    M = np.diag(masses_kg)
    K = np.zeros((n, n))
    for j, k in enumerate(k_N_per_m):
        K[j, j] += k
        if j > 0:
            K[j - 1, j - 1] += k
            K[j - 1, j] -= k
            K[j, j - 1] -= k
    return M, modal_damping_matrix(M, K, zeta), K


def _smoothstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic smoothstep on [0, 1] and its first two derivatives (C2 at both ends)."""
    x = np.clip(x, 0.0, 1.0)
    s = x**3 * (10 - 15 * x + 6 * x**2)
    ds = 30 * x**2 * (1 - x) ** 2
    d2s = 60 * x * (1 - x) * (1 - 2 * x)
    return s, ds, d2s


def _envelope(t: np.ndarray, t_exc: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rise, fall = 1.5, 2.5
    s1, ds1, d2s1 = _smoothstep(t / rise)
    s2, ds2, d2s2 = _smoothstep((t_exc - t) / fall)
    e = s1 * s2
    de = ds1 / rise * s2 - s1 * ds2 / fall
    d2e = d2s1 / rise**2 * s2 - 2 * ds1 / rise * ds2 / fall + s1 * d2s2 / fall**2
    return e, de, d2e


def base_motion(
    t: np.ndarray, spec: SyntheticSpec, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exactly consistent table displacement, velocity, acceleration on a uniform grid."""
    n = t.size
    dt = t[1] - t[0]
    f = np.fft.rfftfreq(n, dt)
    lo, hi = spec.band_hz
    # acceleration spectrum: flat in the band with cosine edges
    shape = np.clip((f - 0.5 * lo) / (0.5 * lo), 0, 1) * np.clip(
        (1.25 * hi - f) / (0.25 * hi), 0, 1
    )
    shape = np.sin(0.5 * np.pi * shape) ** 2
    A = shape * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    w = 2 * np.pi * f
    D = np.zeros_like(A)
    D[1:] = -A[1:] / w[1:] ** 2
    b = np.fft.irfft(D, n)
    db = np.fft.irfft(1j * w * D, n)
    d2b = np.fft.irfft(-(w**2) * D, n)
    e, de, d2e = _envelope(t, spec.excitation_s)
    d = e * b
    v = de * b + e * db
    a = d2e * b + 2 * de * db + e * d2b
    scale = spec.peak_base_acc_g * G_M_S2 / np.max(np.abs(a))
    return d * scale, v * scale, a * scale


def _foh_sos(b: np.ndarray, a: np.ndarray, dt: float) -> np.ndarray:
    """Exact first-order-hold discretisation of an analog transfer function, as SOS."""
    A, B, C, D = scipy.signal.tf2ss(b, a)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), dt, method="foh")
    z, p, k = scipy.signal.ss2zpk(Ad, Bd, Cd, Dd)
    return np.asarray(scipy.signal.zpk2sos(z, p, k))


def _enbw_hz(fc: float, order: int) -> float:
    """Noise-equivalent bandwidth of an analog Butterworth low-pass."""
    x = np.pi / (2 * order)
    return float(fc * x / np.sin(x))


@dataclass(frozen=True)
class _Sensor:
    name: str
    quantity: str
    location: str
    frame: str
    unit: str
    range_si: float
    offset_si: float
    noise_si: float


def make_trial_and_truth(spec: SyntheticSpec = SyntheticSpec()) -> tuple[Trial, pd.DataFrame]:
    """Build the synthetic trial and its truth.

    Returns
    -------
    trial, truth
        ``truth`` has the columns of ``truth/<stem>.parquet`` (docs/raw-format.md) on the DAQ
        sample instants, plus ``base_disp_m`` and ``base_vel_m_s``.
    """
    rng = np.random.default_rng(spec.seed)
    fs = spec.fs_hz
    ff = spec.fine_factor
    fs_f = fs * ff
    n = round((spec.quiet_s + spec.duration_s) * fs) + 1
    k0 = round(spec.quiet_s * fs)
    t = (np.arange(n) - k0) / fs
    tf = (np.arange((n - 1) * ff + 1) - k0 * ff) / fs_f
    dt_f = 1.0 / fs_f

    # -- truth at the fine rate
    db, vb, ab = base_motion(tf, spec, rng)
    M, C, K = shear_building(spec.masses_kg, spec.story_stiffness_N_per_m, spec.damping_ratio)
    ns = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((ns, ns)), np.eye(ns)], [-Minv @ K, -Minv @ C]])
    E = np.concatenate([np.zeros(ns), -np.ones(ns)])[:, None]
    Cout = np.block([[np.eye(2 * ns)], [-Minv @ K, -Minv @ C]])
    sys = scipy.signal.StateSpace(A, E, Cout, np.zeros((3 * ns, 1)))
    _, y, _ = scipy.signal.lsim(sys, ab, tf - tf[0], interp=True)
    x_rel, v_rel, acc_abs = y[:, :ns], y[:, ns : 2 * ns], y[:, 2 * ns :]
    c = np.cos(np.deg2rad(spec.tendon_angle_deg))
    k_h = spec.n_tendons * spec.tendon_stiffness_N_per_m * c * c
    force_true = -k_h * x_rel[:, 0]  # actuator locked: the tendons are passive braces

    # -- physical sensor signals at the fine rate
    g = G_M_S2
    sensors: list[tuple[_Sensor, np.ndarray]] = []
    t_span = tf - tf[0]
    sensors.append(
        (
            _Sensor(
                "base_disp",
                "displacement",
                "base",
                "absolute",
                "cm",
                spec.disp_range_m,
                0.0123,
                spec.disp_noise_m,
            ),
            db,
        )
    )
    sensors.append(
        (
            _Sensor(
                "base_acc",
                "acceleration",
                "base",
                "absolute",
                "g",
                spec.acc_range_g * g,
                0.003 * g,
                spec.acc_noise_g * g,
            ),
            ab + spec.acc_bias_drift_g * g * t_span / t_span[-1],
        )
    )
    for i in range(ns):
        sensors.append(
            (
                _Sensor(
                    f"floor{i + 1}_disp",
                    "displacement",
                    f"floor{i + 1}",
                    "absolute",
                    "cm",
                    spec.disp_range_m,
                    -0.02 + 0.011 * i,
                    spec.disp_noise_m,
                ),
                db + x_rel[:, i],
            )
        )
        sensors.append(
            (
                _Sensor(
                    f"floor{i + 1}_acc",
                    "acceleration",
                    f"floor{i + 1}",
                    "absolute",
                    "g",
                    spec.acc_range_g * g,
                    (-0.004 + 0.003 * i) * g,
                    spec.acc_noise_g * g,
                ),
                acc_abs[:, i] - (i + 1) * 0.5 * spec.acc_bias_drift_g * g * t_span / t_span[-1],
            )
        )
    # the lab's analog velocity chain on the relative displacement
    wl = 2 * np.pi * spec.analog_lowpass_hz
    bl, al = scipy.signal.butter(spec.analog_lowpass_order, wl, analog=True)
    wd = 2 * np.pi * spec.analog_diff_corner_hz
    b_chain = np.polymul(bl, [1.0, 0.0])
    a_chain = np.polymul(al, [1.0 / wd, 1.0])
    sos_chain = _foh_sos(b_chain, a_chain, dt_f)
    for i in range(ns):
        v_an = scipy.signal.sosfilt(sos_chain, x_rel[:, i])
        sensors.append(
            (
                _Sensor(
                    f"floor{i + 1}_vel",
                    "velocity",
                    f"floor{i + 1}",
                    "relative",
                    "cm/s",
                    spec.vel_range_m_s,
                    0.001,
                    spec.vel_noise_m_s,
                ),
                v_an,
            )
        )
    sensors.append(
        (
            _Sensor(
                "actuator_disp",
                "displacement",
                "actuator",
                "absolute",
                "cm",
                spec.disp_range_m,
                0.004,
                spec.disp_noise_m,
            ),
            np.zeros_like(tf),
        )
    )
    for j in range(spec.n_tendons):
        tension = spec.pretension_N[j] + spec.directions[j] * spec.tendon_stiffness_N_per_m * c * (
            0.0 - x_rel[:, 0]
        )
        sensors.append(
            (
                _Sensor(
                    f"tendon{j + 1}_force",
                    "force",
                    f"tendon{j + 1}",
                    "absolute",
                    "kN",
                    spec.force_range_N,
                    0.0,
                    spec.force_noise_N,
                ),
                tension,
            )
        )
    sensors.append(
        (
            _Sensor(
                "actuator_cmd", "command", "actuator", "absolute", "cm", spec.disp_range_m, 0.0, 0.0
            ),
            np.zeros_like(tf),
        )
    )

    # -- anti-alias filter, sampling, ADC
    b_aa, a_aa = scipy.signal.butter(spec.lowpass_order, 2 * np.pi * spec.lowpass_hz, analog=True)
    sos_aa = _foh_sos(b_aa, a_aa, dt_f)
    noise_gain = np.sqrt((fs_f / 2) / _enbw_hz(spec.lowpass_hz, spec.lowpass_order))
    daq: dict[str, np.ndarray] = {}
    channels: dict[str, Channel] = {}
    n_levels = 2**spec.adc_bits
    for s, x in sensors:
        x_noisy = x + s.offset_si + noise_gain * s.noise_si * rng.standard_normal(x.size)
        zi = scipy.signal.sosfilt_zi(sos_aa) * x_noisy[0]  # at rest since long before
        y_aa = scipy.signal.sosfilt(sos_aa, x_noisy, zi=zi)[0][::ff]
        unit_si = UNIT_TO_SI[s.unit]
        range_v = 10.0
        sensitivity = s.range_si / unit_si / range_v  # engineering units per volt
        volts = y_aa / unit_si / sensitivity
        lsb_v = 2 * range_v / n_levels
        clipped = np.abs(volts) >= range_v
        volts = np.clip(np.round(volts / lsb_v) * lsb_v, -range_v, range_v - lsb_v)
        values = volts * sensitivity * unit_si
        valid = ~clipped
        for name, t0, t1 in spec.nan_gaps:
            if name == s.name:
                gap = (t >= t0) & (t < t1)
                valid &= ~gap
        values = np.where(valid, values, np.nan)
        info = ChannelInfo(
            topic=f"/daq/{s.name}",
            unit=s.unit,
            sample_rate_hz=fs,
            quantity=s.quantity,
            location=s.location,
            frame=s.frame,
            sensitivity=sensitivity,
            offset_v=0.0,
            range_v=range_v,
            lowpass_hz=spec.lowpass_hz,
            lowpass_order=spec.lowpass_order,
            direction=spec.directions[int(s.location[6:]) - 1] if s.quantity == "force" else None,
        )
        values = np.asarray(values, dtype=spec.sample_dtype)  # held as ingest holds samples
        daq[s.name] = values
        channels[info.topic] = Channel(info=info, t_s=t.copy(), values_si=values, valid=valid)

    stem = f"{spec.seed:02d}-synthetic"
    trial = Trial(
        path=Path(f"synthetic/{stem}.mcap"),
        stem=stem,
        file_sha256="0" * 64,
        meta=TrialMeta(
            format_version="1",
            trial_id=f"synthetic/{spec.seed:02d}",
            sequence=1,
            name="synthetic",
            started_at="2026-12-12T00:00:00Z",
            kind="earthquake",
            excitation="band-limited random (synthetic)",
            excitation_scale=1.0,
            control_law="none",
        ),
        rig=RigMeta(
            n_stories=ns,
            floor_masses_kg=tuple(spec.masses_kg),
            n_tendons=spec.n_tendons,
            tendon_angle_deg=spec.tendon_angle_deg,
            tendon_stiffness_N_per_m=spec.tendon_stiffness_N_per_m,
            control_floor=1,
        ),
        controller=None,
        status="completed",
        end_reason="",
        start_time_ns=1_797_000_000_000_000_000,
        t_s=t,
        daq=daq,
        channels=channels,
        controller_force_cmd_N=None,
        controller_switching=None,
        table_drive_m_s2=None,
        events=(Event(0.0, "start", ""), Event(spec.duration_s - 0.5, "stop", "")),
        flags=(),
    )
    truth: dict[str, np.ndarray] = {"t_s": t}
    for i in range(ns):
        truth[f"floor{i + 1}_rel_disp_m"] = x_rel[::ff, i]
        truth[f"floor{i + 1}_rel_vel_m_s"] = v_rel[::ff, i]
        truth[f"floor{i + 1}_abs_acc_m_s2"] = acc_abs[::ff, i]
    truth["control_force_N"] = force_true[::ff]
    truth["base_acc_m_s2"] = ab[::ff]
    truth["base_disp_m"] = db[::ff]
    truth["base_vel_m_s"] = vb[::ff]
    return trial, pd.DataFrame(truth)


def with_daq(
    trial: Trial, changes: dict[str, np.ndarray | None], infos: dict[str, ChannelInfo] | None = None
) -> Trial:
    """A copy of ``trial`` with DAQ channels replaced (array), added, or removed (None)."""
    daq = dict(trial.daq)
    channels = dict(trial.channels)
    for name, values in changes.items():
        topic = f"/daq/{name}"
        if values is None:
            daq.pop(name, None)
            channels.pop(topic, None)
            continue
        values = np.asarray(values, dtype=SAMPLE_DTYPE)  # held as ingest holds samples
        info = (infos or {}).get(name) or channels[topic].info
        daq[name] = values
        channels[topic] = Channel(
            info=info, t_s=trial.t_s, values_si=values, valid=np.isfinite(values)
        )
    return replace(trial, daq=daq, channels=channels)
