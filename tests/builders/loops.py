"""The nominal 3-story tendon loop the loop-model tests and the margins' benchmark use."""

from __future__ import annotations

import numpy as np

from pipeline.physics.control import design_lyapunov
from pipeline.physics.design import acceleration_Q
from pipeline.physics.loop import LoopSpec
from pipeline.physics.simulate import ActuatorDynamics, DigitalController, VelocityChain
from pipeline.physics.structure import NOMINAL_RIG


def switching_row() -> np.ndarray:
    """The Lyapunov switching row ``b = B^T S`` of the nominal frame, acceleration
    weight."""
    frame = NOMINAL_RIG.frame_model()
    ss = frame.state_space()
    return design_lyapunov(ss.A, acceleration_Q(frame)) @ ss.B


def nominal_tendon_loop(chain: VelocityChain | None, substeps: int = 8) -> LoopSpec:
    """The nominal frame, ``k_h`` 1.5 % below the command's, servo order 1 at 58 Hz with
    a 2.25 ms delay and gain 1.03, a 500 Hz controller with one sample of delay, the
    velocities read through ``chain`` (None: exact states)."""
    kh = NOMINAL_RIG.tendons.horizontal_stiffness_N_per_m
    return LoopSpec(
        model=NOMINAL_RIG.frame_model(),
        tendon_horizontal_stiffness_N_per_m=0.985 * kh,
        command_stiffness_N_per_m=kh,
        actuator=ActuatorDynamics(bandwidth_hz=58.0, delay_s=0.00225, gain=1.03),
        controller=DigitalController(rate_hz=500.0, delay_samples=1, substeps=substeps),
        velocity_chain=chain,
    )
