"""The identified velocity chain as the day page's model section and ``summary.json``
show it: values with their stated errors, the order chosen with every order's reduced
chi-square, and the reason where it was not identified."""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.data import (
    ActuatorModel,
    IdentifiedModel,
    ProcessingStep,
    VelocityChainEstimate,
    find_step,
)
from pipeline.formats.outputs import model_summary, velocity_chain_summary
from pipeline.report.model_section import velocity_chain_rows

CHAIN = VelocityChainEstimate(
    lowpass_hz=24.87, lowpass_order=2, differentiator_hz=102.4, gain=0.9989,
    lowpass_hz_stderr=0.15, differentiator_hz_stderr=4.5, gain_stderr=0.0013,
    covariance=np.diag([0.15**2, 4.5**2, 0.0013**2]), reduced_chi2=0.91,
    band_hz=(0.53, 50.13), floors=(1, 2, 3), source_trials=("01-id", "02-act"),
)  # fmt: skip
ORDERS = {f"order_{n}": {"reduced_chi2": c, "bic": b} for n, c, b in
          ((1, 20.9, 900.0), (2, 0.91, -50.0), (3, 6.9, 400.0), (4, 8.4, 500.0))}  # fmt: skip


def _model(chain: VelocityChainEstimate | None, step: ProcessingStep) -> IdentifiedModel:
    return IdentifiedModel(
        masses_kg=np.ones(3), story_stiffness_N_per_m=np.ones(3),
        tendon_horizontal_stiffness_N_per_m=1.0, damping_C=np.eye(3),
        frequencies_hz=np.ones(3), damping_ratios=np.ones(3), mode_shapes=np.eye(3),
        actuator=ActuatorModel(50.0, 0.002), steps=(step,), velocity_chain=chain,
    )  # fmt: skip


def test_the_chain_rows_and_the_summary_block() -> None:
    step = ProcessingStep("identify_velocity_chain", {"orders": ORDERS})
    rows = dict(velocity_chain_rows(_model(CHAIN, step)))
    (lowpass_label,) = [k for k in rows if k.startswith("Velocity chain low-pass")]
    assert rows[lowpass_label] == "24.87 ± 0.15"
    assert "order 2" in lowpass_label and "order 1: 20.9 (BIC 900)" in lowpass_label
    assert rows["Velocity chain differentiator corner (Hz)"] == "102.4 ± 4.5"
    assert rows["Velocity chain gain (1: the channels' sensitivities right)"] == "0.9989 ± 0.0013"
    assert rows["Velocity chain fitted over"].startswith("0.5-50.1 Hz, floors 1, 2, 3")
    block = model_summary(_model(CHAIN, step))["velocity_chain"]
    assert block == velocity_chain_summary(CHAIN)
    assert block["lowpass_hz"] == 24.87 and block["lowpass_order"] == 2
    assert block["covariance"][1][1] == 4.5**2 and block["floors"] == [1, 2, 3]


def test_a_chain_not_identified_says_why() -> None:
    why = ProcessingStep("identify_velocity_chain", {"status": "not_identified", "reason": "x"})
    assert velocity_chain_rows(_model(None, why)) == [
        ("Velocity chain", "not identified from the data (x)")
    ]
    assert model_summary(_model(None, why))["velocity_chain"] is None


def test_the_model_blocks_choices_are_their_steps_first_record() -> None:
    """``summary.json``'s ``model_selection`` and ``servo_order_selection`` are those of
    the first ``identify_structure`` and ``identify_actuator`` steps (find_step); a
    model without them has None."""
    chosen = {"chosen": "shear", "bic": {"shear": -10.0, "general": -4.5}}
    steps = (
        ProcessingStep("identify_structure", {"model_selection": chosen}),
        ProcessingStep("identify_structure", {"model_selection": {"chosen": "general"}}),
        ProcessingStep("identify_actuator", {"servo_order_selection": {"chosen": 2}}),
    )
    assert find_step(steps, "identify_structure") is steps[0]
    assert find_step(steps, "identify_mass_scale") is None
    model = dataclasses.replace(_model(None, steps[0]), steps=steps)
    block = model_summary(model)
    assert block["model_selection"] == chosen
    assert block["servo_order_selection"] == {"chosen": 2}
    bare = model_summary(_model(None, ProcessingStep("identify_velocity_chain")))
    assert bare["model_selection"] is None and bare["servo_order_selection"] is None
