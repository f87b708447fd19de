"""Actuators the tests share: a servo of order 2 like the frame rig's (a second-order
valve in the displacement loop, the oil column in series with the tendons)."""

from __future__ import annotations

from pipeline.physics.actuator import ActuatorDynamics

#: A servo of order 2 with the frame rig's typical values (docs/virtual-lab.md).
SERVO_ORDER2 = ActuatorDynamics(
    bandwidth_hz=44.0,
    delay_s=0.0015,
    gain=1.036,
    servo_order=2,
    valve_natural_hz=176.0,
    valve_damping_ratio=0.73,
    oil_column_hz=185.0,
    oil_column_damping_ratio=0.28,
    series_compliance_ratio=0.11,
)
