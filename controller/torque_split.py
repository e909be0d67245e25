"""Torque split between motor and friction brake on one axle (Eq. 23-24, corrected).

tau_n = tau_m*g - tau_b is the net axle torque (Eq. 20). The motor takes all of it that its
envelope allows and the friction brake supplies the rest:

    tau_m = max(tau_n/g, tau_min(g*omega, zeta))     (Eq. 23: tau_min at the *motor* speed g*omega;
                                                      the print evaluates it at omega/g), and
                                                      min(., tau_max) when tau_n > 0 (motoring)
    tau_b = max(0, g*tau_m - tau_n)                  (Eq. 24: the print has tau_n - g*tau_m, < 0)

clamped to the friction brake's capacity. The battery's charge/discharge power (BMS current limit
times V_b) is shared equally by the two motors.
"""
from __future__ import annotations

from dataclasses import dataclass

from controller.records import fast_init
from plant.motor import drive_torque_limit_nm, regen_torque_limit_nm
from plant.params import MotorParams


@fast_init
@dataclass(frozen=True)
class AxleTorques:
    motor_torque_nm: float      # motor shaft torque tau_m [N*m]
    friction_torque_nm: float   # friction brake axle torque tau_b >= 0 [N*m]


def split_axle_torque(net_torque_nm: float, motor_speed_radps: float, motor: MotorParams,
                      charge_power_share_w: float, discharge_power_share_w: float,
                      friction_capacity_nm: float) -> AxleTorques:
    """Eq. 23-24 for one axle."""
    return AxleTorques(*axle_split(net_torque_nm, motor_speed_radps, motor, charge_power_share_w,
                                   discharge_power_share_w, friction_capacity_nm))


def axle_split(net_torque_nm: float, motor_speed_radps: float, motor: MotorParams, charge_power_share_w: float,
               discharge_power_share_w: float, friction_capacity_nm: float) -> tuple[float, float]:
    """:func:`split_axle_torque` as a plain ``(motor_torque_nm, friction_torque_nm)`` (the control step's form)."""
    # max(a, b) and min(a, b) written out as ``b if b > a else a`` and ``b if b < a else a``: the operand the
    # builtins return (the first of equals; a NaN where they keep it), without their call (~0.12 us each on
    # Python 3.11, six a control tick here)
    gear = motor.gear_ratio
    regen_limit = regen_torque_limit_nm(motor_speed_radps, motor, charge_power_share_w)     # tau_min(g*omega, zeta)
    wanted = net_torque_nm / gear
    motor_torque = regen_limit if regen_limit > wanted else wanted                          # Eq. 23: max(., tau_min)
    if net_torque_nm > 0.0:
        drive_limit = drive_torque_limit_nm(motor_speed_radps, motor, discharge_power_share_w)
        motor_torque = drive_limit if drive_limit < motor_torque else motor_torque          # min(., tau_max)
    friction = gear * motor_torque - net_torque_nm
    friction = friction if friction > 0.0 else 0.0                                          # Eq. 24: max(0, .)
    return motor_torque, friction_capacity_nm if friction_capacity_nm < friction else friction   # min(., capacity)


def fill_friction_lag(output, meas, lag_states: tuple, params, *, fill: bool):
    """The motors fill the friction brakes' lag (``--lag-fill on``): (output, the predicted brakes' new states).

    The controller runs its own model of the friction brakes (:mod:`plant.actuators`, the dead
    time, lag and rate limit of its model's [actuators]) on the friction commands it sends, and,
    with ``fill``, asks each motor for the difference between the net axle torque it wants and the
    friction torque it predicts the brake applies over the coming period:
    tau_m = (tau_n + tau_b,predicted) / g, within the motor envelope and the battery's share
    (regen down to tau_min(g*omega, zeta), motoring up to tau_max). With ideal brakes the
    prediction is the command and this is Eq. 23 again. The friction command itself is unchanged
    (Eq. 24). The motor's own few-ms lag is not compensated.
    """
    import dataclasses

    from plant.actuators import LagState, advance, friction_lag

    model = params.model
    period = params.control_period_s
    front_state, rear_state = lag_states or (LagState(), LagState())
    front_state, predicted_f = advance(front_state, output.friction_torque_front_nm, period,
                                       friction_lag(model, "front"))
    rear_state, predicted_r = advance(rear_state, output.friction_torque_rear_nm, period, friction_lag(model, "rear"))
    if not fill:
        return output, (front_state, rear_state)
    charge_share = 0.5 * meas.charge_current_limit_a * meas.battery_voltage_v
    discharge_share = 0.5 * meas.discharge_current_limit_a * meas.battery_voltage_v
    motors = []
    for net, predicted, speed, motor in ((output.net_torque_front_nm, predicted_f, meas.motor_speed_front_radps,
                                          model.front_motor),
                                         (output.net_torque_rear_nm, predicted_r, meas.motor_speed_rear_radps,
                                          model.rear_motor)):
        wanted = (net + predicted) / motor.gear_ratio
        motors.append(min(max(wanted, regen_torque_limit_nm(speed, motor, charge_share)),
                          drive_torque_limit_nm(speed, motor, discharge_share)))
    return (dataclasses.replace(output, motor_torque_front_nm=motors[0], motor_torque_rear_nm=motors[1]),
            (front_state, rear_state))
