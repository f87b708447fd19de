"""Issue 22: the reported gain margins hold on the independent frame rig, by direct
simulation of the rig (not the pipeline's loop model), with a velocity chain the
pipeline has to identify from the data.

The virtual lab builds a small frame-rig day from the committed day's schedule
(configs/lab-2026-12-12.toml: the paper's command formulation, laws designed on the
identified model for a gain margin of 1.75) whose analog velocity chain is not the
lab's usual one: a 25 Hz second-order low-pass (:data:`RIG_VELOCITY_CHAIN`), 24 deg more
lag at 13 Hz than the lab's 50 Hz design, and not recorded in the ``floor<i>_vel``
channel metadata (the situation of the issue's other generator). Trials: the
white-noise and actuator identification runs, and under the Corralitos record the
uncontrolled, LQR and modified bang-bang (order 2) trials, with shortened excitations.
The pipeline processes the day with its default chain sources (nothing in the config):

* it identifies the 25 Hz chain from the data (within its stated errors of
  truth/rig.toml and 3 % of 25 Hz), assumes nothing (no ``velocity_chain_assumed``), and
  a record stating the lab's 50 Hz design on the same data is ``velocity_chain_mismatch``
  while the true record is not;
* on the truth side (:mod:`pipeline.lab.limit_cycle`: the lab's own trial simulator,
  quiet runs, the force's growth rate averaged over three noise seeds), for the LQR and
  the modified-law trial, at c = 0.95 x the reported gain margin the quiet-window force
  does not grow, at 1.05 x it does (a limit cycle): the margin is right within 5 %;
* the force's spectral peak at 1.05 x is within 2 % of the reported critical frequency.

With the 50 Hz chain assumed instead (before the chain was identified) the pipeline
reported about twice the true margins at the wrong frequency (LQR 7.30 at 16.5 Hz
against an onset of 3.48 at 12.5 Hz, MBB2 3.32 at 17.0 Hz against 1.70 at 12.8 Hz;
docs/virtual-lab.md, "Limit cycles on the frame rig"): the check fails then, as it
should.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.builders.schedules import build_and_process, cut_schedule

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"
TRIALS = ("white-noise-id", "actuator-id", "corralitos-none", "corralitos-lqr", "corralitos-mbb2")
#: The trials checked (stems of the cut schedule: its trials are numbered in its order).
CHECKED = ("04-corralitos-lqr", "05-corralitos-mbb2")
#: Shortened excitations (s), as tests/e2e/test_limit_cycle.py's.
DURATIONS_S = {"white_noise": 30.0, "actuator_test": 12.0, "corralitos": 4.0}
#: The design's peak force under the shortened record (kN): with the 25 Hz chain's lag
#: the gain margin of 1.75 caps the modified law's force there near 0.64 kN (the
#: schedule's 1.0 kN is out of its reach).
TARGET_PEAK_FORCE_KN = 0.5
#: The rig's true analog velocity chain (``[rig]`` keys of the lab's schedule), not
#: recorded in the velocity channels' metadata.
RIG_VELOCITY_CHAIN = {
    "velocity_chain_lowpass_hz": 25.0,
    "velocity_chain_lowpass_order": 2,
    "velocity_differentiator_hz": 100.0,
    "record_velocity_chain": False,
}
GAIN_MARGIN_TOLERANCE = 0.05
FREQUENCY_TOLERANCE = 0.02

pytestmark = pytest.mark.slow


def schedule() -> dict[str, Any]:
    """The committed day's schedule cut to :data:`TRIALS`, its excitations shortened,
    on the frame rig with :data:`RIG_VELOCITY_CHAIN`."""
    raw = cut_schedule(CONFIG, TRIALS, DURATIONS_S)
    raw["excitations"]["corralitos"]["target_peak_force_kN"] = TARGET_PEAK_FORCE_KN
    assert raw["rig"]["kind"] == "frame"
    raw["rig"].update(RIG_VELOCITY_CHAIN)
    return raw


def processing_config(path: Path, chain: dict[str, float]) -> Path:
    """A pipeline config whose ``[resimulate]`` table holds ``chain`` (maybe empty),
    without what loop health does not need (the model draws' re-simulations, the
    pages' plots and Rerun recordings)."""
    lines = ["[resimulate]", "n_model_draws = 0"] + [f"{k} = {v!r}" for k, v in chain.items()]
    lines += ["[report]", "plots = false", "rerun = false"]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def day(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    base = tmp_path_factory.mktemp("frame_limit_cycle")
    cfg = processing_config(base / "pipeline.toml", {})
    return build_and_process(schedule(), base, "2026-12-22", config=cfg)


def test_the_rigs_chain_is_the_25_hz_one_and_not_recorded(day: dict[str, Any]) -> None:
    from pipeline.formats.truth import read_rig_truth
    from pipeline.ingest import read_trial

    vc = read_rig_truth(day["raw"] / "truth" / "rig.toml")["velocity_chain"]
    assert (vc["lowpass_hz"], vc["lowpass_order"], vc["differentiator_hz"]) == (25.0, 2, 100.0)
    vel = read_trial(day["raw"] / f"{CHECKED[0]}.mcap").channels["/daq/floor1_vel"]
    assert not {"chain_lowpass_hz", "chain_lowpass_order", "differentiator_hz"} & set(
        vel.info.extra
    )


def test_the_chain_is_identified_from_the_data_and_nothing_assumed(day: dict[str, Any]) -> None:
    """The 25 Hz chain from the data, within its errors of truth; no chain assumed; a
    record of the lab's 50 Hz design on the same data disagrees, the true record not."""
    import dataclasses

    from pipeline.data import ChannelInfo, VelocityChainEstimate
    from pipeline.formats.truth import read_rig_truth
    from pipeline.ingest import read_trial
    from pipeline.loop_health import chain_mismatch_flag

    true = read_rig_truth(day["raw"] / "truth" / "rig.toml")["velocity_chain"]
    block = day["summary"]["model"]["velocity_chain"]
    est = VelocityChainEstimate(**{
        **block, "covariance": np.asarray(block["covariance"], dtype=float),
        **{k: tuple(block[k]) for k in ("band_hz", "floors", "source_trials")},
    })  # fmt: skip
    assert est.lowpass_order == 2
    assert est.lowpass_hz == pytest.approx(25.0, rel=0.03)
    assert abs(est.lowpass_hz - true["lowpass_hz"]) <= 3 * est.lowpass_hz_stderr
    assert (
        abs(est.differentiator_hz - true["differentiator_hz"]) <= 3 * est.differentiator_hz_stderr
    )
    assert abs(est.gain - 1.0) <= max(3 * est.gain_stderr, 0.01)
    kinds = {f.split(" ")[0] for t in day["summary"]["trials"] for f in t["flags"]}
    assert "velocity_chain_assumed" not in kinds and "velocity_chain_mismatch" not in kinds
    trial = read_trial(day["raw"] / f"{CHECKED[0]}.mcap")
    ch = trial.channels["/daq/floor1_vel"]

    def with_record(lowpass_hz: float) -> Any:
        keys = {"chain_lowpass_hz": repr(lowpass_hz), "chain_lowpass_order": "2",
                "differentiator_hz": "100.0"}  # fmt: skip
        info: ChannelInfo = dataclasses.replace(ch.info, extra={**ch.info.extra, **keys})
        channels = {**trial.channels, ch.topic: dataclasses.replace(ch, info=info)}
        return dataclasses.replace(trial, channels=channels)

    assert chain_mismatch_flag(with_record(25.0), est, 13.0) is None
    flag = chain_mismatch_flag(with_record(50.0), est, 13.0)
    assert flag is not None and flag.kind == "velocity_chain_mismatch"
    assert dict(flag.values)["phase_difference_deg"] > 20.0


@pytest.mark.parametrize("stem", CHECKED)
def test_reported_margin_brackets_the_simulated_limit_cycle(day: dict[str, Any], stem: str) -> None:
    """Quiet at 0.95 x the reported margin, limit-cycling at 1.05 x, at the reported
    critical frequency within 2 %."""
    from pipeline.ingest import read_trial
    from pipeline.lab.limit_cycle import GROWING_PER_S, limit_cycle_lab, quiet_growth
    from pipeline.lab.schedule import load_schedule
    from pipeline.physics.recorded_controller import command_formulation, trial_law

    health = next(t for t in day["summary"]["trials"] if t["stem"] == stem)["loop_health"]
    gm, critical_hz = float(health["gain_margin"]), float(health["critical_hz"])
    lab = limit_cycle_lab(load_schedule(schedule()))
    trial = read_trial(day["raw"] / f"{stem}.mcap")
    law, formulation = trial_law(trial), command_formulation(trial.controller)
    below, _ = quiet_growth(lab, law, (1.0 - GAIN_MARGIN_TOLERANCE) * gm, formulation)
    above, peak_hz = quiet_growth(lab, law, (1.0 + GAIN_MARGIN_TOLERANCE) * gm, formulation)
    assert below <= GROWING_PER_S, (stem, gm, below)
    assert above > GROWING_PER_S, (stem, gm, above)
    assert peak_hz == pytest.approx(critical_hz, rel=FREQUENCY_TOLERANCE), (stem, peak_hz)
