"""End to end: reconstruction and identification against the virtual lab's truth.

Two days, each processed once per session by the ``conftest`` fixtures: the committed
day (``raw/2026-12-12``, the frame rig: outside the pipeline's model class) and a second
day the virtual lab generates on the idealised shear rig with another noise seed and
another draw of the true rig. For both, from the processed outputs
(``trials/<stem>/kinematics.parquet`` and ``summary.json``) and the truth
(``truth/<stem>.parquet``, ``truth/rig.toml``, read here only):

* the Kalman-smoothed relative velocity has an RMS error of at most 2 % of the true
  RMS velocity on every floor of every earthquake trial, at least 3 times smaller than
  the causal differentiator chain's (what a real-time controller sees) and smaller than
  the zero-phase chain's; it also beats the recorded analog velocity channels (the
  controller's own signal) by the same factor of 3;
* the peak relative displacement (``floor<i>_rel_disp_m``, the Kalman-smoothed
  estimate Table 1 uses) is within 1 % of the true peak on every floor of every
  earthquake trial, within 0.25 % at worst over the day, and closer to it than the raw
  difference of the two transducers (``floor<i>_rel_disp_difference_m``);
* the identified natural frequencies are within 0.5 %, damping ratios within 25 %,
  the tendons' k_h within 1 %; on the idealised rig the frame story stiffnesses within
  1 % (the weighed masses kept, no series compliance) and the actuator delay within
  0.5 ms; on the frame rig (issue 21) the stiffnesses within 2 %, the masses from the
  control force within 1 %, the locked brace (tendons in series with the oil column)
  within 1 % and the delay within 0.5 ms of truth;
* the ``validation`` block of ``summary.json`` exists and its numbers agree with the
  ones computed here independently (NumPy on the parquet columns).

Errors are computed from the start event on (``t_s >= 0``), as the validation does:
the pre-start data are quiet and would only dilute the RMS values. The targets are
written here, not read from the pipeline, so that loosening them there fails here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from pipeline.validate import TARGETS, TruthRig, load_truth

pytestmark = pytest.mark.slow

#: The issue's targets ("Reconstruction and identification").
KALMAN_VEL_RMS_PCT = 2.0
CAUSAL_OVER_KALMAN_MIN = 3.0
PEAK_DISP_PCT = 1.0
#: What the smoothed displacement achieves (about 0.05 % on both days): a guard.
PEAK_DISP_SMOOTHED_PCT = 0.25
FREQ_PCT = 0.5
DAMPING_PCT = 25.0
#: The issue's figure ("stiffnesses within 2 %", issue 21), the pipeline's target; the
#: idealised rig keeps its own, tighter one (nothing worse than before issue 21).
STIFFNESS_PCT = 2.0
IDEALISED_RIG_STIFFNESS_PCT = 1.0
KH_PCT = 1.0
#: The actuator delay within 0.5 ms (issue 21; on the frame rig its true value is the
#: servo's command delay); outside the model class the masses from the control force
#: within 1 %.
DELAY_MS = 0.5
MASS_PCT = 1.0

#: Agreement of the validation block with the independent numbers here.
AGREE_RTOL = 1e-6

#: Two instants within this are the same DAQ sample.
TIME_TOL_S = 1e-9

VELOCITY_COLUMNS = {
    "kalman_smoothed": "floor{i}_rel_vel_m_s",  # the best estimate (docs/outputs.md column)
    "chain_causal": "floor{i}_rel_vel_chain_causal_m_s",
    "chain_zero_phase": "floor{i}_rel_vel_chain_zero_phase_m_s",
    "analog": "floor{i}_rel_vel_analog_m_s",  # the lab's analog differentiators, recorded
}


# ----------------------------------------------------------------------- the cases


@dataclass(frozen=True)
class FloorErrors:
    """Independent errors of one floor of one trial (SI; RMS over t >= 0)."""

    true_vel_rms_m_s: float
    vel_rms_err_m_s: dict[str, float]  # by method (VELOCITY_COLUMNS keys)
    true_peak_disp_m: float
    est_peak_disp_m: float  # floor<i>_rel_disp_m, the smoothed estimate
    difference_peak_disp_m: float  # floor<i>_rel_disp_difference_m

    @property
    def peak_disp_err_pct(self) -> float:
        return 100.0 * (self.est_peak_disp_m - self.true_peak_disp_m) / self.true_peak_disp_m

    @property
    def difference_peak_disp_err_pct(self) -> float:
        return 100.0 * (self.difference_peak_disp_m - self.true_peak_disp_m) / self.true_peak_disp_m

    def vel_rms_err_pct(self, method: str) -> float:
        return 100.0 * self.vel_rms_err_m_s[method] / self.true_vel_rms_m_s


@dataclass(frozen=True)
class DayCase:
    """One processed day, its truth and the errors computed here."""

    name: str
    raw_dir: Path
    out_dir: Path
    summary: dict[str, Any]
    truth_rig: TruthRig
    earthquakes: dict[str, dict[str, FloorErrors]]  # stem -> floor<i> -> errors

    @property
    def frame_rig(self) -> bool:
        """The day's true rig is the frame rig (outside the pipeline's model class)."""
        return self.truth_rig.raw.get("rig_kind") == "frame"

    @property
    def validation(self) -> dict[str, Any]:
        v: dict[str, Any] = self.summary["validation"]
        return v


def _truth_rows(t_est: np.ndarray, t_true: np.ndarray, what: str) -> np.ndarray:
    """Index of the truth row at each estimate instant (the same DAQ instants)."""
    j = np.clip(np.searchsorted(t_true, t_est), 1, t_true.size - 1)
    j = np.where(np.abs(t_true[j - 1] - t_est) <= np.abs(t_true[j] - t_est), j - 1, j)
    dt = float(np.max(np.abs(t_true[j] - t_est)))
    assert dt <= TIME_TOL_S, f"{what}: kinematics and truth instants differ by up to {dt:.3g} s"
    return j


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _trial_errors(raw_dir: Path, out_dir: Path, stem: str) -> dict[str, FloorErrors]:
    kin = pd.read_parquet(out_dir / "trials" / stem / "kinematics.parquet")
    truth = pd.read_parquet(raw_dir / "truth" / f"{stem}.parquet")
    t = kin["t_s"].to_numpy(float)
    keep = t >= -TIME_TOL_S
    rows = _truth_rows(t[keep], truth["t_s"].to_numpy(float), stem)
    n_floors = sum(1 for c in kin.columns if c.endswith("_rel_disp_m"))
    assert n_floors == 3, f"{stem}: expected 3 floors in kinematics.parquet, got {n_floors}"
    out: dict[str, FloorErrors] = {}
    for i in range(1, n_floors + 1):
        v_true = truth[f"floor{i}_rel_vel_m_s"].to_numpy(float)[rows]
        d_true = truth[f"floor{i}_rel_disp_m"].to_numpy(float)[rows]
        d_est = kin[f"floor{i}_rel_disp_m"].to_numpy(float)[keep]
        d_diff = kin[f"floor{i}_rel_disp_difference_m"].to_numpy(float)[keep]
        assert np.array_equal(
            kin[f"floor{i}_rel_disp_m"], kin[f"floor{i}_rel_disp_kalman_smoothed_m"]
        ), f"{stem} floor{i}: rel_disp_m is not the smoothed estimate"
        errs = {}
        for method, col in VELOCITY_COLUMNS.items():
            v_est = kin[col.format(i=i)].to_numpy(float)[keep]
            assert np.all(np.isfinite(v_est)), f"{stem} floor{i}: {method} velocity has NaN"
            errs[method] = _rms(v_est - v_true)
        assert np.all(np.isfinite(d_est)), f"{stem} floor{i}: displacement has NaN"
        out[f"floor{i}"] = FloorErrors(
            true_vel_rms_m_s=_rms(v_true),
            vel_rms_err_m_s=errs,
            true_peak_disp_m=float(np.max(np.abs(d_true))),
            est_peak_disp_m=float(np.max(np.abs(d_est))),
            difference_peak_disp_m=float(np.max(np.abs(d_diff))),
        )
    return out


def _make_case(name: str, raw_dir: Path, result: Any) -> DayCase:
    out_dir = Path(result.out_dir)
    summary = json.loads((out_dir / "summary.json").read_text(encoding="utf-8"))
    truth = load_truth(raw_dir)
    assert truth is not None, f"{raw_dir}: no truth/ folder"
    quakes = [t for t in summary["trials"] if t["kind"] == "earthquake"]
    assert len(quakes) >= 2, f"{name}: only {len(quakes)} earthquake trials"
    bad = [f"{t['file']}: {t.get('error', '')}" for t in quakes if t["status"] != "processed"]
    assert not bad, f"{name}: earthquake trials not processed: {bad}"
    return DayCase(
        name=name,
        raw_dir=raw_dir,
        out_dir=out_dir,
        summary=summary,
        truth_rig=truth.rig,
        earthquakes={t["stem"]: _trial_errors(raw_dir, out_dir, t["stem"]) for t in quakes},
    )


@pytest.fixture(scope="module", params=["committed", "second"])
def day(request: pytest.FixtureRequest) -> DayCase:
    """Each processed day with its independently computed errors (once per module)."""
    if request.param == "committed":
        raw_dir = request.getfixturevalue("committed_day")
        result = request.getfixturevalue("processed_day")
    else:
        raw_dir = request.getfixturevalue("second_day")
        result = request.getfixturevalue("processed_second_day")
    return _make_case(request.param, Path(raw_dir), result)


def _floors(case: DayCase) -> list[tuple[str, str, FloorErrors]]:
    return [(s, fl, e) for s, floors in case.earthquakes.items() for fl, e in floors.items()]


# ------------------------------------------------------------------- reconstruction


def test_kalman_velocity_rms_error_at_most_2_pct_of_true_rms(day: DayCase) -> None:
    worst = {f"{s} {fl}": e.vel_rms_err_pct("kalman_smoothed") for s, fl, e in _floors(day)}
    bad = {k: round(v, 3) for k, v in worst.items() if not v <= KALMAN_VEL_RMS_PCT}
    assert not bad, f"{day.name}: Kalman RMS velocity error above {KALMAN_VEL_RMS_PCT} %: {bad}"


def test_kalman_velocity_beats_both_differentiator_chains(day: DayCase) -> None:
    for stem, fl, e in _floors(day):
        k = e.vel_rms_err_m_s["kalman_smoothed"]
        causal = e.vel_rms_err_m_s["chain_causal"]
        zero = e.vel_rms_err_m_s["chain_zero_phase"]
        assert causal >= CAUSAL_OVER_KALMAN_MIN * k, (
            f"{day.name} {stem} {fl}: causal chain RMS error {causal:.3g} m/s is only "
            f"{causal / k:.2f} x the Kalman one {k:.3g} m/s"
        )
        assert zero > k, (
            f"{day.name} {stem} {fl}: zero-phase chain RMS error {zero:.3g} m/s is not "
            f"above the Kalman one {k:.3g} m/s"
        )


def test_kalman_velocity_beats_the_recorded_analog_velocity(day: DayCase) -> None:
    # the controller's own velocity signal (analog chain + DAQ anti-alias filter)
    for stem, fl, e in _floors(day):
        k = e.vel_rms_err_m_s["kalman_smoothed"]
        analog = e.vel_rms_err_m_s["analog"]
        assert analog >= CAUSAL_OVER_KALMAN_MIN * k, (
            f"{day.name} {stem} {fl}: analog velocity RMS error {analog:.3g} m/s is only "
            f"{analog / k:.2f} x the Kalman one {k:.3g} m/s"
        )


def test_peak_relative_displacement_within_1_pct(day: DayCase) -> None:
    errs = {f"{s} {fl}": e.peak_disp_err_pct for s, fl, e in _floors(day)}
    bad = {k: round(v, 3) for k, v in errs.items() if not abs(v) <= PEAK_DISP_PCT}
    assert not bad, f"{day.name}: peak relative displacement off by more than 1 %: {bad}"


def test_smoothed_peak_displacement_beats_the_transducer_difference(day: DayCase) -> None:
    kalman = {f"{s} {fl}": e.peak_disp_err_pct for s, fl, e in _floors(day)}
    diff = {f"{s} {fl}": e.difference_peak_disp_err_pct for s, fl, e in _floors(day)}
    worst_k, worst_d = max(map(abs, kalman.values())), max(map(abs, diff.values()))
    assert worst_k <= PEAK_DISP_SMOOTHED_PCT, (
        f"{day.name}: smoothed peak displacement off by up to {worst_k:.3f} % "
        f"(guard {PEAK_DISP_SMOOTHED_PCT} %): {kalman}"
    )
    assert worst_k < worst_d, f"{day.name}: smoothed {worst_k:.3f} % vs difference {worst_d:.3f} %"
    for fl in ("floor1", "floor2", "floor3"):  # per floor too
        k = max(abs(e.peak_disp_err_pct) for _, f, e in _floors(day) if f == fl)
        d = max(abs(e.difference_peak_disp_err_pct) for _, f, e in _floors(day) if f == fl)
        assert k < d, f"{day.name} {fl}: smoothed {k:.3f} % vs difference {d:.3f} %"


# ------------------------------------------------------------------- identification


def _pct(identified: Any, true: Any) -> np.ndarray:
    a, b = np.asarray(identified, dtype=float), np.asarray(true, dtype=float)
    return np.asarray(100.0 * (a - b) / b)


def _identification_errors(case: DayCase) -> dict[str, np.ndarray]:
    m, tr = case.summary["model"], case.truth_rig
    assert m, f"{case.name}: summary.json has no model block"
    assert tr.damping_ratios is not None and tr.actuator_delay_s is not None
    return {
        "frequencies_hz": _pct(m["frequencies_hz"], tr.frequencies_hz),
        "damping_ratios": _pct(m["damping_ratios"], tr.damping_ratios),
        "story_stiffness_N_per_m": _pct(
            m["story_stiffness_N_per_m"], tr.frame_story_stiffness_N_per_m
        ),
        "tendon_horizontal_stiffness_N_per_m": _pct(
            m["tendon_horizontal_stiffness_N_per_m"], tr.tendon_horizontal_stiffness_N_per_m
        ),
        "actuator_delay_ms": np.asarray(
            1e3 * (float(m["actuator"]["delay_s"]) - tr.actuator_delay_s)
        ),
    }


@pytest.mark.parametrize(
    ("key", "limit"),
    [
        ("frequencies_hz", FREQ_PCT),
        ("damping_ratios", DAMPING_PCT),
        ("story_stiffness_N_per_m", IDEALISED_RIG_STIFFNESS_PCT),
        ("tendon_horizontal_stiffness_N_per_m", KH_PCT),
        ("actuator_delay_ms", DELAY_MS),
    ],
)
def test_identified_model_within_target(day: DayCase, key: str, limit: float) -> None:
    m = day.summary["model"]
    if day.frame_rig:
        # outside the model class: the tendons in series with the oil column are the
        # brace the structure feels, the dynamic masses are above the weighed ones
        true_brace = _true_locked_brace(day.truth_rig)
        assert m["locked_brace_stiffness_N_per_m"] == pytest.approx(true_brace, rel=0.01)
        if key == "story_stiffness_N_per_m":
            limit = STIFFNESS_PCT
            assert m["mass_scale_used"], m["mass_scale"]
            mass_err = _pct(m["masses_kg"], day.truth_rig.masses_kg)
            assert np.all(np.abs(mass_err) <= MASS_PCT), mass_err
    else:
        # the idealised rig's locked piston does not move: no series compliance is found,
        # so k_h is the stiffness the structure feels
        assert m["locked_brace_stiffness_N_per_m"] is None
        if key == "story_stiffness_N_per_m":
            _assert_weighed_masses_kept(day)
    err = _identification_errors(day)[key]
    assert err.size >= 1 and np.all(np.isfinite(err)), f"{day.name}: {key} error {err}"
    assert np.all(np.abs(err) <= limit), (
        f"{day.name}: identified {key} off by {np.round(err, 4).tolist()} "
        f"({'ms' if key.endswith('_ms') else '%'}), target {limit}"
    )


def _true_locked_brace(rig: TruthRig) -> float:
    """The frame rig's tendons in series with the oil column (``[servo]`` table)."""
    kh = rig.tendon_horizontal_stiffness_N_per_m
    k_oil = float(rig.raw["servo"]["oil_stiffness_N_per_m"])
    return kh * k_oil / (kh + k_oil)


def _assert_weighed_masses_kept(day: DayCase) -> None:
    """The idealised rig's weighed masses are its dynamic ones: the scale measured from
    the control force is 1 within 2 of its standard errors (measured: 1.00043 +- 0.0004
    and 0.99988 +- 0.00035 on the two days), so the weighed masses stay."""
    m = day.summary["model"]
    assert m["mass_scale"] is not None and not m["mass_scale_used"]
    assert abs(m["mass_scale"] - 1.0) <= 2.0 * m["stderr"]["mass_scale"], m["mass_scale"]
    assert m["masses_kg"] == m["weighed_masses_kg"]


# ----------------------------------------------------------------- validation block


def test_pipeline_targets_are_the_issue_targets() -> None:
    assert dict(TARGETS) == {
        "frequencies_pct": FREQ_PCT,
        "damping_ratios_pct": DAMPING_PCT,
        "story_stiffness_pct": STIFFNESS_PCT,
        "tendon_horizontal_stiffness_pct": KH_PCT,
        "actuator_delay_ms": DELAY_MS,
    }


def test_validation_block_covers_every_earthquake_trial(day: DayCase) -> None:
    v = day.validation
    assert v and "error" not in v, f"{day.name}: validation block missing or failed: {v}"
    assert set(day.earthquakes) <= set(v["reconstruction"]), (
        f"{day.name}: earthquake trials without reconstruction validation: "
        f"{sorted(set(day.earthquakes) - set(v['reconstruction']))}"
    )
    assert "identification" in v, f"{day.name}: no identification validation ({v['notes']})"
    for stem in day.earthquakes:
        rec = v["reconstruction"][stem]
        assert rec["time_match"] == "exact", f"{day.name} {stem}: {rec.get('note')}"


def test_validation_reconstruction_numbers_agree(day: DayCase) -> None:
    rec = day.validation["reconstruction"]
    for stem, fl, e in _floors(day):
        got = rec[stem]["floors"][fl]
        vel = got["rel_vel"]
        np.testing.assert_allclose(
            vel["best"]["rms_err"], e.vel_rms_err_m_s["kalman_smoothed"], rtol=AGREE_RTOL
        )
        for method, err in e.vel_rms_err_m_s.items():
            np.testing.assert_allclose(
                vel[method]["rms_err"], err, rtol=AGREE_RTOL, err_msg=f"{stem} {fl} {method}"
            )
        np.testing.assert_allclose(
            vel["best"]["true_rms"], e.true_vel_rms_m_s, rtol=AGREE_RTOL, err_msg=f"{stem} {fl}"
        )
        disp = got["rel_disp"]
        np.testing.assert_allclose(disp["true_peak"], e.true_peak_disp_m, rtol=AGREE_RTOL)
        np.testing.assert_allclose(disp["est_peak"], e.est_peak_disp_m, rtol=AGREE_RTOL)
        np.testing.assert_allclose(
            disp["peak_value_err_pct"], e.peak_disp_err_pct, rtol=AGREE_RTOL, atol=1e-9
        )
        by = got["rel_disp_by_method"]
        np.testing.assert_allclose(
            by["difference"]["peak_value_err_pct"], e.difference_peak_disp_err_pct,
            rtol=AGREE_RTOL, atol=1e-9,
        )  # fmt: skip
        np.testing.assert_allclose(
            by["kalman_smoothed"]["est_peak"], e.est_peak_disp_m, rtol=AGREE_RTOL
        )
    for stem, floors in day.earthquakes.items():
        worst = max(f.vel_rms_err_pct("kalman_smoothed") for f in floors.values())
        np.testing.assert_allclose(rec[stem]["vel_rms_err_pct"], worst, rtol=AGREE_RTOL)


def test_validation_peak_displacement_block_agrees(day: DayCase) -> None:
    block = day.validation["peak_displacement"]
    errs = {(s, fl): e.peak_disp_err_pct for s, fl, e in _floors(day)}
    (stem, fl), worst = max(errs.items(), key=lambda kv: abs(kv[1]))
    assert block["trials"] == "earthquake" and block["n_trials"] == len(day.earthquakes)
    np.testing.assert_allclose(block["worst_pct"], worst, rtol=AGREE_RTOL, atol=1e-9)
    assert (block["worst_trial"], block["worst_floor"]) == (stem, fl)
    for floor in ("floor1", "floor2", "floor3"):
        w = max((v for (s, f), v in errs.items() if f == floor), key=abs)
        np.testing.assert_allclose(block["per_floor"][floor], w, rtol=AGREE_RTOL, atol=1e-9)
    worst_diff = max(abs(e.difference_peak_disp_err_pct) for _, _, e in _floors(day))
    np.testing.assert_allclose(block["by_method"]["difference"], worst_diff, rtol=AGREE_RTOL)
    assert block["target_pct"] == PEAK_DISP_PCT and block["within_target"] is True
    # visible in the report: the day page's validation section shows the numbers
    html = (day.out_dir / "index.html").read_text(encoding="utf-8")
    assert "peak disp. error (%)" in html


def test_validation_identification_numbers_agree(day: DayCase) -> None:
    ident = day.validation["identification"]
    mine = _identification_errors(day)
    for key in (
        "frequencies_hz",
        "damping_ratios",
        "story_stiffness_N_per_m",
        "tendon_horizontal_stiffness_N_per_m",
    ):
        np.testing.assert_allclose(
            ident[key]["error_pct"], mine[key], rtol=AGREE_RTOL, atol=1e-9, err_msg=key
        )
        assert ident[key]["within_target"] is True, f"{day.name}: {key} {ident[key]}"
    np.testing.assert_allclose(
        ident["actuator_delay_s"]["error_ms"], mine["actuator_delay_ms"], rtol=0, atol=1e-9
    )
    assert ident["actuator_delay_s"]["within_target"] is True
