"""Controllers that break the contract of controller/protocol.py, each in its own way (for the ECU's containment)."""
from __future__ import annotations

import dataclasses
import math

from controller.protocol import SlidingModeLaw


class Raises(SlidingModeLaw):
    """Raises from the moment the car is below 20 m/s."""

    def step(self, meas, state):
        if meas.vehicle_speed_mps < 20.0:
            raise ZeroDivisionError("speed below 20")
        return super().step(meas, state)


class ReturnsNan(SlidingModeLaw):
    def step(self, meas, state):
        output, state = super().step(meas, state)
        return dataclasses.replace(output, motor_torque_rear_nm=math.nan), state


class ReturnsTooMuch(SlidingModeLaw):
    """Asks 10x the DBC range of the front friction torque while braking."""

    def step(self, meas, state):
        output, state = super().step(meas, state)
        return dataclasses.replace(output, friction_torque_front_nm=163837.5), state


class ReturnsNone(SlidingModeLaw):
    def step(self, meas, state):
        return None
