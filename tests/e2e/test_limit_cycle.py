"""Loop health checked against truth on a day that keeps today's design (it limit-cycles).

The virtual lab builds a small day from the embedded day's schedule on the idealised
shear rig (configs/lab-2026-12-12-shear.toml: inside the loop model's class, so that the
true margin is the same loop code on the true parameters; the frame rig's margins are
issue 22's): the white-noise identification run, the actuator run and,
under the Corralitos record, the uncontrolled, LQR and modified bang-bang 1/2/3 trials
(shortened excitations). Its laws are designed as today's lab designs them (no gain-margin
requirement), so the modified laws of order 2 and 3 oscillate at the loop's critical
frequency before the earthquake starts, order 1 (gain margin about 1.09) rings lightly
below the limit, and LQR (about 5.7) is quiet. The pipeline processes the day; the test
then reads the truth itself (``pipeline.formats.truth``, validation's side):

* ``limit_cycle`` is on exactly the trials whose TRUE applied force in the quiet
  pre-start window has an RMS above 5 % of u_max;
* the identified loop's gain margin is within 10 % of the true rig's, computed with the
  same :func:`pipeline.physics.loop.law_margins` on the true parameters of
  ``truth/rig.toml`` (built here, independently of ``pipeline.validate``);
* the predicted critical frequency is within 5 % of the oscillation observed in the
  true quiet-window force (its spectral peak, computed here);
* the validation block of ``summary.json`` reports the same numbers.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pipeline.config import ConfigError
from pipeline.formats.truth import read_rig_truth, read_trial_truth
from pipeline.physics.control import law_from_metadata
from pipeline.physics.loop import LoopSpec, law_margins
from pipeline.physics.simulate import ActuatorDynamics, DigitalController, VelocityChain
from pipeline.physics.structure import shear_building
from tests.builders.results import page_plots
from tests.builders.schedules import build_and_process, cut_schedule

ROOT = Path(__file__).resolve().parents[2]
#: The committed day's schedule on the idealised shear rig (the model class these checks need).
CONFIG = ROOT / "configs" / "lab-2026-12-12-shear.toml"
TRIALS = (
    "white-noise-id",
    "actuator-id",
    "corralitos-none",
    "corralitos-lqr",
    "corralitos-mbb1",
    "corralitos-mbb2",
    "corralitos-mbb3",
)
#: Shortened excitations (s): enough to identify the rig to the targets, and for the
#: modified laws' alpha and u_max designs to keep the embedded day's character.
DURATIONS_S = {"white_noise": 30.0, "actuator_test": 12.0, "corralitos": 4.0}
QUIET_GUARD_S = 0.02  # reconstruction's default guard before the start event

pytestmark = pytest.mark.slow


def _schedule() -> dict[str, Any]:
    """Today's schedule cut to the trials above, with today's design: the acceleration
    weight and ``controller.min_gain_margin = 0`` (where the lab knows that key)."""
    from pipeline.lab.schedule import load_schedule

    raw = cut_schedule(CONFIG, TRIALS, DURATIONS_S)
    raw["controller"]["design_weight"] = "acceleration"
    raw["controller"].pop("design_energy_weight", None)
    raw["controller"]["design_model"] = "nominal"  # today's design: on the nominal rig
    with_key = copy.deepcopy(raw)
    with_key["controller"]["min_gain_margin"] = 0.0
    try:
        load_schedule(with_key)
    except ConfigError as exc:
        if "min_gain_margin" not in str(exc):
            raise
        return raw  # a lab without the key designs today's way anyway
    return with_key


@pytest.fixture(scope="module")
def day(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return build_and_process(_schedule(), tmp_path_factory.mktemp("limit_cycle"), "2026-12-20")


def _controlled(summary: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {t["stem"]: t for t in summary["trials"] if t["law"] != "none"}


def _true_quiet(raw: Path, stem: str) -> tuple[np.ndarray, float]:
    """The true applied force before the start event and its DAQ rate."""
    df = read_trial_truth(raw / "truth" / f"{stem}.parquet")
    t = df["t_s"].to_numpy(float)
    return df["control_force_N"].to_numpy(float)[t <= -QUIET_GUARD_S], 1.0 / np.median(np.diff(t))


def _spectral_peak_hz(x: np.ndarray, fs: float) -> float:
    """The peak of |FFT| of ``x`` (mean removed, Hann, zero-padded to 2**20 points)."""
    n_fft = 1 << 20
    mag = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size), n_fft))
    f = np.fft.rfftfreq(n_fft, 1.0 / fs)
    band = f > 1.0
    return float(f[band][np.argmax(mag[band])])


def _true_spec(raw: Path) -> LoopSpec:
    """The true rig's loop, from truth/rig.toml."""
    rig = read_rig_truth(raw / "truth" / "rig.toml")
    st, act, timing, vc = rig["structure"], rig["actuator"], rig["timing"], rig["velocity_chain"]
    frame = shear_building(
        st["masses_kg"],
        st["frame_story_stiffness_N_per_m"],
        C=np.array(st["damping_C_N_s_per_m"], float),
        control_floor=int(st["control_floor"]),
    )
    rate = float(timing["controller_rate_hz"])
    return LoopSpec(
        model=frame,
        tendon_horizontal_stiffness_N_per_m=float(rig["tendons"]["horizontal_stiffness_N_per_m"]),
        command_stiffness_N_per_m=float(rig["tendons"]["nominal_horizontal_stiffness_N_per_m"]),
        actuator=ActuatorDynamics(act["bandwidth_hz"], act["delay_s"], act["gain"]),
        controller=DigitalController(
            rate,
            int(timing["controller_delay_samples"]),
            round(float(timing["physics_rate_hz"]) / rate),
        ),
        velocity_chain=VelocityChain(
            vc["lowpass_hz"], int(vc["lowpass_order"]), vc["differentiator_hz"]
        ),
    )


def _true_gain_margin(raw: Path, stem: str, spec: LoopSpec) -> float:
    """The trial's law (from its raw controller metadata) on the true loop."""
    from pipeline.ingest import read_trial

    c = read_trial(raw / f"{stem}.mcap").controller
    assert c is not None
    law = law_from_metadata(
        c.law, u_max_N=c.u_max_N, gain_K=c.gain_K, switching_row=c.switching_row,
        order=c.order, alpha=c.alpha,
    )  # fmt: skip
    return law_margins(spec, law).gain_margin


def test_every_controlled_trial_has_loop_health(day: dict[str, Any]) -> None:
    summary = day["summary"]
    controlled = _controlled(summary)
    assert sorted(controlled) == [
        "04-corralitos-lqr", "05-corralitos-mbb1", "06-corralitos-mbb2", "07-corralitos-mbb3",
    ]  # fmt: skip
    for t in summary["trials"]:
        assert ("loop_health" in t) == (t["law"] != "none"), t["stem"]
    for t in controlled.values():
        lh = t["loop_health"]
        assert set(lh["quiet_windows"]) == {"pre_start", "post_excitation"}
        assert lh["quiet_windows"]["pre_start"]["t_end_s"] < 0
        assert lh["margin_error"] == ""


def test_limit_cycle_flag_on_exactly_the_trials_truth_says(day: dict[str, Any]) -> None:
    report = []
    truly = set()
    for stem, t in _controlled(day["summary"]).items():
        lh = t["loop_health"]
        true_rms = float(np.sqrt(np.mean(_true_quiet(day["raw"], stem)[0] ** 2)))
        if true_rms > 0.05 * lh["u_max_N"]:
            truly.add(stem)
        flagged = {f.split(" ")[0] for f in t["flags"]}
        assert ("limit_cycle" in flagged) == (stem in truly), (stem, true_rms, t["flags"])
        pre = lh["quiet_windows"]["pre_start"]
        assert pre["force_rms_N"] == pytest.approx(true_rms, rel=0.02, abs=4.0)
        report.append((stem, true_rms / lh["u_max_N"], pre["force_rms_fraction_of_u_max"]))
    # the day keeps today's character: the 2nd and 3rd orders limit-cycle, LQR does not
    assert {"06-corralitos-mbb2", "07-corralitos-mbb3"} <= truly
    assert "04-corralitos-lqr" not in truly
    print("true vs measured quiet-force RMS / u_max:", report)


def test_identified_gain_margin_within_10_pct_of_the_true_rigs(day: dict[str, Any]) -> None:
    spec = _true_spec(day["raw"])
    for stem, t in _controlled(day["summary"]).items():
        lh = t["loop_health"]
        true_gm = _true_gain_margin(day["raw"], stem, spec)
        assert lh["gain_margin"] == pytest.approx(true_gm, rel=0.10), stem
        flagged = any(f.startswith("low_margin") for f in t["flags"])
        weak = any(
            m["gain_margin"] < 1.5 or abs(m["phase_margin_deg"]) < 30 or m["sensitivity_peak"] > 2
            for m in lh["margins"].values()
        )  # the robustness thresholds at either break point (docs/outputs.md)
        assert flagged == weak, stem
        val = day["summary"]["validation"]["loop_health"][stem]
        assert val["true_gain_margin"] == pytest.approx(true_gm, rel=1e-9)
        print(f"{stem}: gain margin identified {lh['gain_margin']:.4f}, true {true_gm:.4f}")


def test_critical_frequency_within_5_pct_of_the_observed_oscillation(day: dict[str, Any]) -> None:
    limit_cycling = [
        (s, t) for s, t in _controlled(day["summary"]).items()
        if any(f.startswith("limit_cycle") for f in t["flags"])
    ]  # fmt: skip
    assert limit_cycling
    for stem, t in limit_cycling:
        force, fs = _true_quiet(day["raw"], stem)
        observed = _spectral_peak_hz(force, fs)
        lh = t["loop_health"]
        assert lh["critical_hz"] == pytest.approx(observed, rel=0.05), stem
        assert lh["quiet_windows"]["pre_start"]["dominant_hz"] == pytest.approx(observed, rel=0.01)
        print(f"{stem}: critical {lh['critical_hz']:.3f} Hz, observed {observed:.3f} Hz")


def test_validation_block_agrees(day: dict[str, Any]) -> None:
    block = day["summary"]["validation"]["loop_health"]
    assert sorted(block) == sorted(_controlled(day["summary"]))
    for stem, v in block.items():
        assert v["limit_cycle_agrees"] is True, stem
        assert abs(v["gain_margin_err_pct"]) < 10.0, stem


def test_pages_show_the_loop_health(day: dict[str, Any]) -> None:
    out = day["out"]
    index = (out / "index.html").read_text(encoding="utf-8")
    assert 'id="loop-health-summary"' in index
    for stem, t in _controlled(day["summary"]).items():
        assert f'data-stem="{stem}"' in index
        page = (out / "trials" / f"{stem}.html").read_text(encoding="utf-8")
        assert 'id="section-loop-health"' in page
        loop = page_plots(page)["plot-loop"]["data"]  # the Bode and Nyquist plots
        marker = next(tr for tr in loop if tr["name"].startswith("−1 / gain margin"))
        assert marker["x"] == [pytest.approx(-1.0 / t["loop_health"]["gain_margin"])]
