"""Traction-motor torque envelope: tau_min (regenerative) and tau_max (motoring) at a motor speed.

The envelope is the tightest of
- the peak shaft torque (both quadrants),
- the peak shaft power above base speed: |tau| <= P_peak / |omega_m|,
- the battery's share of power: regenerating, the electrical power into the pack is
  eta * |tau * omega_m| <= P_charge_share; motoring, |tau * omega_m| / eta <= P_discharge_share.

Regeneration needs forward rotation: below ``regen_fade_speed_radps`` the regen torque fades
linearly to zero, and a motor at or below zero speed offers none (a negative torque there would
drive the wheel backwards, motoring from the battery). The fade sits below the rig's standstill
speed, so braking to a stop stays regenerative and the friction brakes hold the car at rest.
The rule binds both sides: the controller plans with :func:`regen_torque_limit_nm` at the motor
speed it last received, and the plant's motor controllers deliver :func:`delivered_torque_nm`
at the instantaneous motor speed, so a stale speed on the bus cannot turn a regen request into
a torque that spins the wheel backwards.

The battery power share is the BMS current limit times V_b, split equally between the two
motors (a documented simplification; see controller.torque_split). Efficiency is the constant
``MotorParams.efficiency`` (no map). Pure functions; torques are motor-shaft torques [N*m].
"""
from __future__ import annotations

import math

from plant.params import MotorParams


def regen_torque_limit_nm(motor_speed_radps: float, motor: MotorParams, charge_power_share_w: float) -> float:
    """tau_min(omega_m, zeta) <= 0: the most negative (regenerative) shaft torque available [N*m]."""
    speed = motor_speed_radps
    if speed <= 0.0:
        return 0.0
    limit = min(motor.peak_torque_nm, motor.peak_power_w / speed,
                max(charge_power_share_w, 0.0) / (motor.efficiency * speed))
    if speed < motor.regen_fade_speed_radps:
        limit *= speed / motor.regen_fade_speed_radps
    return -limit


def drive_torque_limit_nm(motor_speed_radps: float, motor: MotorParams, discharge_power_share_w: float) -> float:
    """tau_max(omega_m, zeta) >= 0: the largest motoring shaft torque available [N*m]."""
    speed = abs(motor_speed_radps)
    limit = motor.peak_torque_nm
    if speed > 0.0:
        limit = min(limit, motor.peak_power_w / speed, max(discharge_power_share_w, 0.0) * motor.efficiency / speed)
    return limit


def clamp_to_machine_envelope(torque_nm: float, motor_speed_radps: float, motor: MotorParams) -> float:
    """What the motor controller actually delivers: the request clamped to peak torque and power."""
    speed = abs(motor_speed_radps)
    limit = motor.peak_torque_nm if speed == 0.0 else min(motor.peak_torque_nm, motor.peak_power_w / speed)
    return max(-limit, min(limit, torque_nm))


def delivered_torque_nm(request_nm: float, motor_speed_radps: float, motor: MotorParams) -> float:
    """What the motor controller delivers at ``motor_speed_radps``: the request within the machine
    envelope, and regen (a negative torque) only against forward rotation, faded out below
    ``regen_fade_speed_radps`` and none at or below zero speed (the battery's share is the ECU's
    to respect, see controller.torque_split) [N*m]."""
    torque = clamp_to_machine_envelope(request_nm, motor_speed_radps, motor)
    if torque < 0.0:
        return max(torque, regen_torque_limit_nm(motor_speed_radps, motor, math.inf))
    return torque
