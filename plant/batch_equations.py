"""Elementwise (numpy, N vehicles) forms of the pure algebra the plant and the ECU share: Eq. 8's
saturating tanh (:func:`plant.equations.saturating_tanh`) and the motor envelope (:mod:`plant.motor`).

No integrator here, so the ECU's batch form (:mod:`controller.batch`) imports this and never the
plant's simulation half. Same operands in the same order as the scalar functions.
"""
from __future__ import annotations

import math

import numpy as np

_tanh = np.frompyfunc(math.tanh, 1, 1)


def saturating_tanh(value: np.ndarray) -> np.ndarray:
    """:func:`plant.equations.saturating_tanh` elementwise: +-1 beyond |x| > 19.1, else math.tanh."""
    out = np.where(value > 19.1, 1.0, -1.0)
    inside = np.abs(value) <= 19.1
    if inside.any():
        out[inside] = _tanh(value[inside]).astype(float)
    return out


# --- motor (plant.motor) ------------------------------------------------------------------------


def regen_torque_limit_nm(motor_speed_radps, peak_torque_nm, peak_power_w, efficiency, fade_radps,
                          charge_power_share_w):
    """:func:`plant.motor.regen_torque_limit_nm` elementwise (<= 0) [N*m]."""
    speed = motor_speed_radps
    limit = np.minimum(np.minimum(peak_torque_nm, peak_power_w / speed),
                       np.maximum(charge_power_share_w, 0.0) / (efficiency * speed))
    limit = np.where(speed < fade_radps, limit * (speed / fade_radps), limit)
    return np.where(speed <= 0.0, 0.0, -limit)


def drive_torque_limit_nm(motor_speed_radps, peak_torque_nm, peak_power_w, efficiency, discharge_power_share_w):
    """:func:`plant.motor.drive_torque_limit_nm` elementwise (>= 0) [N*m]."""
    speed = np.abs(motor_speed_radps)
    limited = np.minimum(np.minimum(peak_torque_nm, peak_power_w / speed),
                         np.maximum(discharge_power_share_w, 0.0) * efficiency / speed)
    return np.where(speed > 0.0, limited, peak_torque_nm)


def delivered_torque_nm(request_nm, motor_speed_radps, peak_torque_nm, peak_power_w, fade_radps):
    """:func:`plant.motor.delivered_torque_nm` elementwise: the envelope, and regen only against forward
    rotation, faded below the fade speed [N*m]."""
    speed = np.abs(motor_speed_radps)
    limit = np.where(speed == 0.0, peak_torque_nm, np.minimum(peak_torque_nm, peak_power_w / speed))
    torque = np.maximum(-limit, np.minimum(limit, request_nm))
    # regen_torque_limit_nm(omega_m, motor, inf): min(peak, P/omega_m, inf) faded, none at or below zero
    regen = np.minimum(peak_torque_nm, peak_power_w / motor_speed_radps)
    regen = np.where(motor_speed_radps < fade_radps, regen * (motor_speed_radps / fade_radps), regen)
    regen_limit = np.where(motor_speed_radps <= 0.0, 0.0, -regen)
    return np.where(torque < 0.0, np.maximum(torque, regen_limit), torque)
