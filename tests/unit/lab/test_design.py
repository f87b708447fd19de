"""The lab's designs: a small-signal gain margin on the nominal loop, and on the true rigs
of the embedded day and of the second test day; 0 keeps Eq. 17's (limit-cycling) design."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pipeline.lab.day import design_laws
from pipeline.lab.design import CATALOGUE_ACTUATOR
from pipeline.lab.rig import perturbed_rig
from pipeline.lab.schedule import load_schedule
from pipeline.lab.sensors import DeviceTiming
from pipeline.physics.control import LinearFeedback, ModifiedBangBang
from pipeline.physics.loop import LoopSpec, law_margins
from pipeline.physics.simulate import DigitalController, VelocityChain
from pipeline.physics.structure import NOMINAL_RIG

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / "configs" / "lab-2026-12-12.toml"
#: the embedded day's rig seed (its day seed) and the second test day's (tests/conftest.py)
RIG_SEEDS = (20261212, 777)
#: The embedded schedule's command formulation (the paper's since issue 22).
FORMULATION = tomllib.loads(CONFIG.read_text())["controller"]["command_formulation"]


def _schedule(duration_s: float, **controller: Any):
    """The embedded schedule with shortened records (a quicker design) and
    ``controller`` keys overridden."""
    raw = copy.deepcopy(tomllib.loads(CONFIG.read_text()))
    for ex in raw["excitations"].values():
        ex["duration_s"] = min(ex["duration_s"], duration_s)
    raw["controller"].update(controller)
    return load_schedule(raw)


def _nominal_loop() -> LoopSpec:
    kh = NOMINAL_RIG.tendons.horizontal_stiffness_N_per_m
    return LoopSpec(model=NOMINAL_RIG.frame_model(), tendon_horizontal_stiffness_N_per_m=kh,
                    command_stiffness_N_per_m=kh, actuator=CATALOGUE_ACTUATOR,
                    controller=DigitalController(500.0, 1, 4),
                    velocity_chain=VelocityChain(),
                    command_formulation=FORMULATION)  # fmt: skip


def _true_loop(rig_seed: int) -> LoopSpec:
    rig = perturbed_rig(rig_seed)
    return LoopSpec(model=rig.frame_model(),
                    tendon_horizontal_stiffness_N_per_m=rig.tendon_horizontal_stiffness_N_per_m,
                    command_stiffness_N_per_m=rig.nominal_tendon_horizontal_stiffness_N_per_m,
                    actuator=rig.actuator, controller=DigitalController(500.0, 1, 8),
                    velocity_chain=rig.velocity_chain,
                    command_formulation=FORMULATION)  # fmt: skip


@pytest.fixture(scope="module")
def laws() -> dict[tuple[str, str], tuple[Any, float]]:
    return design_laws(_schedule(8.0), DeviceTiming())


def test_the_lab_designs_the_modified_laws_for_its_margin(laws: dict) -> None:
    """Every modified law has at least the schedule's 1.75 on the nominal loop (exactly
    1.75 where Eq. 17's alpha would give less), and at least 1.5 on the true rigs of
    the two test days; LQR keeps a margin far above."""
    nominal = _nominal_loop()
    assert {label for _, label in laws} == {
        "lqr", "modified_bang_bang1", "modified_bang_bang2", "modified_bang_bang3"
    }  # fmt: skip
    binding = 0
    for (_, label), (law, _) in laws.items():
        gm = law_margins(nominal, law).gain_margin
        if isinstance(law, ModifiedBangBang):
            assert gm >= 1.75 * (1 - 1e-6), label
            binding += math.isclose(gm, 1.75, rel_tol=1e-4)
        else:
            # 4.3 on the braced plant of the paper's formulation, 5-7 on the bare frame
            assert isinstance(law, LinearFeedback) and gm > 4.0
        for seed in RIG_SEEDS:
            assert law_margins(_true_loop(seed), law).gain_margin >= 1.5, (label, seed)
    assert binding >= 2  # the margin, not Eq. 17, sets alpha for the higher orders


def test_min_gain_margin_zero_with_the_acceleration_weight_is_eq17s_design(laws: dict) -> None:
    """The design before issue 12: Eq. 17's alpha (smaller than the margin's), and the
    third-order law's nominal loop unstable (gain margin below 1: it limit-cycles)."""
    old = design_laws(_schedule(8.0, min_gain_margin=0.0, design_weight="acceleration"),
                      DeviceTiming())  # fmt: skip
    law3, _ = old[("el_centro", "modified_bang_bang3")]
    assert law_margins(_nominal_loop(), law3).gain_margin < 1.0
    new3, _ = laws[("el_centro", "modified_bang_bang3")]
    assert isinstance(law3, ModifiedBangBang) and isinstance(new3, ModifiedBangBang)
    assert new3.alpha > law3.alpha
    assert not np.allclose(new3.b / np.linalg.norm(new3.b), law3.b / np.linalg.norm(law3.b))
