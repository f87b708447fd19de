"""The velocity chain identified on a frame-rig day whose chain is not the lab's.

The virtual lab builds the committed day's identification and actuator runs (shortened)
on the frame rig, its analog velocity chain replaced here by a 25 Hz second-order
low-pass with a 100 Hz differentiator (a small override of the rig the lab draws; the
lab writes that chain to the channel records and to truth). The pipeline's ingest,
reconstruction and chain identification then recover it from the data, within its
stated errors of truth/rig.toml and within 3 % of 25 Hz; a record stating the lab's
default 50 Hz chain on the same data is ``velocity_chain_mismatch``, the true record is
not.
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"
TRIALS = ("white-noise-id", "actuator-id")
DURATIONS_S = {"white_noise": 30.0, "actuator_test": 12.0}

pytestmark = pytest.mark.slow


def _schedule() -> dict[str, Any]:
    raw = copy.deepcopy(tomllib.loads(CONFIG.read_text(encoding="utf-8")))
    raw["trials"] = [t for t in raw["trials"] if t["name"] in TRIALS]
    raw["excitations"] = {k: v for k, v in raw["excitations"].items() if k in DURATIONS_S}
    for key, duration in DURATIONS_S.items():
        raw["excitations"][key]["duration_s"] = duration
    return raw


@pytest.fixture(scope="module")
def day(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import pipeline.lab.day as lab_day
    from pipeline.lab.frame_rig import FrameRig, VelocityChainFilters

    drawn = lab_day.true_rig

    def rig_with_a_25_hz_chain(*args: Any, **kwargs: Any) -> Any:
        rig = drawn(*args, **kwargs)
        assert isinstance(rig, FrameRig)
        return dataclasses.replace(rig, velocity_chain=VelocityChainFilters(25.0, 2, 100.0))

    out = tmp_path_factory.mktemp("chain25") / "raw" / "2026-12-21"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(lab_day, "true_rig", rig_with_a_25_hz_chain)
        lab_day.build_day(_schedule(), out)
    return out


def test_a_25_hz_chain_is_identified_from_the_data(day: Path) -> None:
    from pipeline.config import IdentifyConfig
    from pipeline.data import ChannelInfo
    from pipeline.identify.velocity_chain import identify_velocity_chain
    from pipeline.ingest import read_trial
    from pipeline.loop_health import chain_mismatch_flag
    from pipeline.reconstruct import reconstruct

    true = tomllib.loads((day / "truth" / "rig.toml").read_text())["velocity_chain"]
    assert (true["lowpass_hz"], true["lowpass_order"]) == (25.0, 2)
    trials = [read_trial(day / f"{i:02d}-{name}.mcap") for i, name in enumerate(TRIALS, 1)]
    kinematics = {t.stem: reconstruct(t) for t in trials}
    est, _step, _frfs = identify_velocity_chain(trials, kinematics, IdentifyConfig())
    assert est is not None and est.lowpass_order == 2
    assert est.lowpass_hz == pytest.approx(25.0, rel=0.03)
    assert abs(est.lowpass_hz - true["lowpass_hz"]) <= 3 * est.lowpass_hz_stderr
    assert (
        abs(est.differentiator_hz - true["differentiator_hz"]) <= 3 * est.differentiator_hz_stderr
    )
    assert abs(est.gain - 1.0) <= max(3 * est.gain_stderr, 0.01)
    # the trial's own record (the lab wrote the true chain) agrees; the lab's default does not
    act = trials[1]
    assert chain_mismatch_flag(act, est, 13.0) is None
    ch = act.channels["/daq/floor1_vel"]
    lab_default = {"chain_lowpass_hz": "50.0", "chain_lowpass_order": "2",
                   "differentiator_hz": "100.0"}  # fmt: skip
    info: ChannelInfo = dataclasses.replace(ch.info, extra={**ch.info.extra, **lab_default})
    wrong = dataclasses.replace(
        act, channels={**act.channels, ch.topic: dataclasses.replace(ch, info=info)}
    )
    flag = chain_mismatch_flag(wrong, est, 13.0)
    assert flag is not None and flag.kind == "velocity_chain_mismatch"
    assert dict(flag.values)["phase_difference_deg"] > 20.0
