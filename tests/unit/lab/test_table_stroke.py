"""The virtual table on long runs: the drive's displacement stays inside the stroke
(issue 13, "Long runs"; docs/long-runs.md)."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sig

from pipeline.data import G_M_S2
from pipeline.lab.day import build_day
from pipeline.lab.rig import StrokeError, TableDynamics
from pipeline.lab.trial import compensate_drive
from pipeline.physics.ground_motion import band_limited_white_noise

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"
FS_TABLE_HZ = 250.0
#: The embedded day's table (docs/virtual-lab.md) and white noise (0.5-30 Hz, 0.03 g rms).
TABLE = TableDynamics(natural_hz=35.8, damping_ratio=0.65, gain=0.976)


def _drive(duration_s: float, seed: int, at_rest: bool) -> np.ndarray:
    g = band_limited_white_noise(
        duration_s, FS_TABLE_HZ, 0.5, 30.0, 0.03 * G_M_S2, seed, at_rest=at_rest
    )
    return np.asarray(compensate_drive(g).acc_m_s2)


def _table(drive: np.ndarray) -> np.ndarray:
    """(d, v, a) of the table, the drive held over each table sample, 3 s after it."""
    return TABLE.respond(np.concatenate([drive, np.zeros(750)]), 1.0 / FS_TABLE_HZ)


def test_a_60_minute_white_noise_table_motion_stays_inside_the_stroke() -> None:
    """The old drive (acceleration tapered) random-walks: 10 minutes already need several
    times the +-0.125 m stroke; the drive tapered in displacement stays within 2 cm over
    60 minutes and ends at rest."""
    old = _table(_drive(600.0, 2, at_rest=False))
    assert np.max(np.abs(old[:, 0])) > 3 * TABLE.stroke_m
    with pytest.raises(StrokeError, match=r"needs a stroke of \+-\d+\.\d mm.*\+-125\.0 mm"):
        TABLE.check_stroke(old[:, 0])
    new = _table(_drive(3600.0, 2, at_rest=True))
    assert np.max(np.abs(new[:, 0])) < 0.02
    TABLE.check_stroke(new[:, 0])
    assert abs(new[-1, 0]) < 1e-9 and abs(new[-1, 1]) < 1e-9  # at rest where it started


def test_the_drive_is_the_old_noise_between_its_tapers() -> None:
    """Between the (displacement) tapers the at-rest noise is the masked noise itself,
    scaled: the same spectrum the structure sees."""
    n_taper = round(2.0 * FS_TABLE_HZ)  # 1 / f_lo
    kw = {"duration_s": 60.0, "rate_hz": FS_TABLE_HZ, "f_lo_hz": 0.5, "f_hi_hz": 30.0,
          "rms_m_s2": 0.3, "seed": 7}  # fmt: skip
    old = band_limited_white_noise(**kw).acc_m_s2  # type: ignore[arg-type]
    new = band_limited_white_noise(**kw, at_rest=True).acc_m_s2  # type: ignore[arg-type]
    inner = slice(n_taper, old.size - n_taper)
    ratio = new[inner] / old[inner]
    np.testing.assert_allclose(ratio, np.median(ratio), rtol=1e-9)
    assert 1.0 < np.median(ratio) < 1.05  # longer tapers: a little more gain for the rms
    np.testing.assert_allclose(np.sqrt(np.mean(new**2)), 0.3, rtol=1e-12)


def test_drive_to_table_acceleration_transfer_in_band_is_the_tables() -> None:
    """H1 from drive to table acceleration (Welch) on a 600 s at-rest run equals the
    table model's transfer (its zero-order hold at 250 Hz included) within 0.5 % in
    magnitude and 0.5 degree in phase from 0.5 to 25 Hz, as the old drive's did."""
    drive = _drive(600.0, 3, at_rest=True)
    acc = _table(drive)[: drive.size, 2]
    f, pxy = sig.csd(drive, acc, fs=FS_TABLE_HZ, nperseg=4096)
    _, pxx = sig.welch(drive, fs=FS_TABLE_HZ, nperseg=4096)
    h1 = pxy / pxx
    w = 2 * np.pi * f
    wn = 2 * np.pi * TABLE.natural_hz
    s = 1j * w
    model = TABLE.gain * wn**2 / (s**2 + 2 * TABLE.damping_ratio * wn * s + wn**2)
    dt = 1.0 / FS_TABLE_HZ  # the hold: the sampled response of a held drive
    z = np.exp(s * dt)
    A, b = TABLE.state_space()
    # scipy's zero-order-hold discretisation, not the rig's own (pipeline.lab.rig)
    Phi, g, *_ = sig.cont2discrete((A, b[:, None], np.eye(4), np.zeros((4, 1))), dt, "zoh")
    g = g[:, 0]
    band = (f >= 0.5) & (f <= 25.0)
    exact = np.zeros(f.size, complex)
    exact[band] = [np.linalg.solve(zk * np.eye(4) - Phi, g)[2] for zk in z[band]]
    np.testing.assert_allclose(np.abs(h1[band]), np.abs(exact[band]), rtol=5e-3)
    dphase = np.degrees(np.angle(h1[band] / exact[band]))
    assert np.max(np.abs(dphase)) < 0.5
    # and the continuous model (no hold) is within the hold's half-sample delay
    assert np.max(np.abs(np.abs(exact[band]) / np.abs(model[band]) - 1)) < 0.05


def test_an_excitation_beyond_the_stroke_is_refused_naming_the_trial(tmp_path: Path) -> None:
    """El Centro x 2 needs about 0.33 m of table stroke: the day is not written and the
    error names the trial, the excitation, the needed and the available stroke."""
    raw = copy.deepcopy(tomllib.loads(CONFIG.read_text()))
    raw["trials"] = [t for t in raw["trials"] if t["name"] == "el-centro-none"]
    raw["excitations"]["el_centro"]["scale"] = 2.0
    raw["excitations"]["el_centro"]["duration_s"] = 6.0
    with pytest.raises(StrokeError) as info:
        build_day(raw, tmp_path / "day")
    msg = str(info.value)
    assert "trial 'el-centro-none'" in msg and "excitation 'el_centro'" in msg
    assert "+-125.0 mm" in msg
    assert info.value.needed_m > 0.2 and info.value.available_m == 0.125
    assert not (tmp_path / "day").exists()


def test_the_white_noise_taper_is_a_schedule_key() -> None:
    """``taper``: ``displacement`` by default, ``acceleration`` on the committed day
    (recorded so), anything else a ConfigError naming the key."""
    import copy
    import tomllib
    from pathlib import Path

    from pipeline.config import ConfigError
    from pipeline.lab.schedule import load_schedule

    root = Path(__file__).resolve().parents[3]
    raw = tomllib.loads((root / "configs" / "lab-2026-12-12.toml").read_text(encoding="utf-8"))
    assert load_schedule(raw).excitations["white_noise"].taper == "acceleration"
    other = copy.deepcopy(raw)
    del other["excitations"]["white_noise"]["taper"]
    assert load_schedule(other).excitations["white_noise"].taper == "displacement"
    other["excitations"]["white_noise"]["taper"] = "velocity"
    with pytest.raises(ConfigError, match=r"excitations.white_noise.taper must be one of"):
        load_schedule(other)
