"""The brake ECU's control step: reference (Eq. 13-15) -> sliding mode (Eq. 16-22) -> split (Eq. 23-24).

One pure function, :func:`step`, from measurements and explicit controller state to commands and
the terms worth plotting. Modes:

- ``STANDBY``: no pedal: zero torque (coasting).
- ``TRACTION``: accelerator only: equal motor torque front and rear (the paper's equal split),
  accelerator x peak torque, within the motor envelope and the battery's discharge share.
- ``SMC_BRAKING``: brake pedal applied above the low-speed hand-over: sliding-mode slip control.
- ``LOW_SPEED_HOLD``: brake pedal applied below ``handover_speed_mps`` (hysteresis up to
  ``release_speed_mps``): wheel slip is ill-defined near standstill, so the ECU stops slip
  control (as a production ABS does below its cut-out speed) and asks the pedal-only axle
  torque, still split motor-first by Eq. 23-24 so the last metre recovers energy too; at
  standstill (V <= ``standstill_speed_mps``) the friction brakes alone hold the car.
- ``SAFE_STATE``: entered by the ECU node when inputs are stale or invalid (see
  :func:`safe_state_output`): no regen, friction braking from the last valid pedal alone.
"""
from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass

from controller.params import ControllerParams
from controller.records import fast_init
from controller.reference import reference_terms
from controller.smc import axle_terms, reaching_rate_per_s
from controller.torque_split import axle_split, fill_friction_lag
from plant.motor import drive_torque_limit_nm


class Mode(enum.IntEnum):
    INIT = 0
    STANDBY = 1
    TRACTION = 2
    SMC_BRAKING = 3
    LOW_SPEED_HOLD = 4
    SAFE_STATE = 5


@fast_init
@dataclass(frozen=True)
class Measurements:
    """Everything the ECU reads from the bus (SI units)."""

    wheel_speed_front_radps: float
    wheel_speed_rear_radps: float
    vehicle_speed_mps: float
    vehicle_accel_mps2: float
    motor_speed_front_radps: float
    motor_speed_rear_radps: float
    brake_pedal: float
    accel_pedal: float
    soc: float
    battery_voltage_v: float
    battery_current_a: float
    charge_current_limit_a: float
    discharge_current_limit_a: float


@fast_init
@dataclass(frozen=True)
class ControllerState:
    mode: Mode = Mode.INIT
    friction_lag: tuple = ()   # with params.lag_fill: the predicted friction brakes (plant.actuators.LagState f, r)


@fast_init
@dataclass(frozen=True)
class ControllerOutput:
    mode: Mode
    motor_torque_front_nm: float      # motor shaft torque commands
    motor_torque_rear_nm: float
    friction_torque_front_nm: float   # friction brake axle torque commands (>= 0)
    friction_torque_rear_nm: float
    slip_ref_front: float = 0.0
    slip_ref_rear: float = 0.0
    slip_front: float = 0.0           # slip the controller computed from the measurements
    slip_rear: float = 0.0
    sliding_front: float = 0.0
    sliding_rear: float = 0.0
    u_state_front_nm: float = 0.0
    u_state_rear_nm: float = 0.0
    u_sliding_front_nm: float = 0.0
    u_sliding_rear_nm: float = 0.0
    net_torque_front_nm: float = 0.0
    net_torque_rear_nm: float = 0.0


# the members the control step compares and returns every tick, looked up once (on Python 3.11 an Enum
# class's attribute goes through EnumType's __getattr__ hook: ~0.1 us a lookup, several a tick)
_STANDBY, _TRACTION, _SMC_BRAKING, _LOW_SPEED_HOLD = Mode.STANDBY, Mode.TRACTION, Mode.SMC_BRAKING, Mode.LOW_SPEED_HOLD
_STATES = {mode: ControllerState(mode) for mode in Mode}   # the state after a tick in each mode (frozen, built once)


def pedal_only_output(mode: Mode, brake_pedal: float, params: ControllerParams) -> ControllerOutput:
    """Friction braking proportional to the pedal, motors at zero torque."""
    brakes = params.model.friction_brake
    front = brake_pedal * brakes.pedal_torque_front_nm
    rear = brake_pedal * brakes.pedal_torque_rear_nm
    return ControllerOutput(mode, 0.0, 0.0, front, rear, net_torque_front_nm=-front, net_torque_rear_nm=-rear)


def safe_state_output(last_valid_brake_pedal: float, params: ControllerParams) -> ControllerOutput:
    """The ECU's safe state: no regen, friction braking from the (last valid) pedal alone."""
    return pedal_only_output(Mode.SAFE_STATE, last_valid_brake_pedal, params)


def _next_mode(meas: Measurements, state: ControllerState, params: ControllerParams) -> Mode:
    if meas.brake_pedal > 0.0:
        low = params.low_speed
        speed = meas.vehicle_speed_mps
        if state.mode == _LOW_SPEED_HOLD:
            return _LOW_SPEED_HOLD if speed < low.release_speed_mps else _SMC_BRAKING
        return _LOW_SPEED_HOLD if speed < low.handover_speed_mps else _SMC_BRAKING
    if meas.accel_pedal > 0.0:
        return _TRACTION
    return _STANDBY


def step(meas: Measurements, state: ControllerState, params: ControllerParams, *,
         release_rear: bool = False) -> tuple[ControllerOutput, ControllerState]:
    """One control tick. ``release_rear``: in slip control, hold the rear axle's net torque at zero
    (the speed estimator's free-rolling wheel, :mod:`controller.estimation`). With ``params.lag_fill``
    the motors fill the friction brakes' predicted lag (:func:`controller.torque_split.fill_friction_lag`)."""
    if not params.lag_fill:
        return _step(meas, state, params, release_rear)
    output, new_state = _step(meas, state, params, release_rear)
    split = (output.mode in (_SMC_BRAKING, _LOW_SPEED_HOLD)
             and meas.vehicle_speed_mps > params.low_speed.standstill_speed_mps)   # a net torque was split
    output, predicted = fill_friction_lag(output, meas, state.friction_lag, params, fill=split)
    return output, dataclasses.replace(new_state, friction_lag=predicted)


def _step(meas: Measurements, state: ControllerState, params: ControllerParams,
          release_rear: bool) -> tuple[ControllerOutput, ControllerState]:
    mode = _next_mode(meas, state, params)
    new_state = _STATES[mode]
    model = params.model
    if mode == _STANDBY:
        return ControllerOutput(mode, 0.0, 0.0, 0.0, 0.0), new_state
    if mode == _LOW_SPEED_HOLD:
        if meas.vehicle_speed_mps <= params.low_speed.standstill_speed_mps:
            return pedal_only_output(mode, meas.brake_pedal, params), new_state
        brakes = model.friction_brake
        return _split_output(mode, meas, params, -meas.brake_pedal * brakes.pedal_torque_front_nm,
                             -meas.brake_pedal * brakes.pedal_torque_rear_nm), new_state
    if mode == _TRACTION:
        share = 0.5 * meas.discharge_current_limit_a * meas.battery_voltage_v
        front = min(meas.accel_pedal * model.front_motor.peak_torque_nm,
                    drive_torque_limit_nm(meas.motor_speed_front_radps, model.front_motor, share))
        rear = min(meas.accel_pedal * model.rear_motor.peak_torque_nm,
                   drive_torque_limit_nm(meas.motor_speed_rear_radps, model.rear_motor, share))
        torque = min(front, rear)  # equal split: the same torque on both motors
        return ControllerOutput(mode, torque, torque, 0.0, 0.0,
                                net_torque_front_nm=torque * model.front_motor.gear_ratio,
                                net_torque_rear_nm=torque * model.rear_motor.gear_ratio), new_state

    speed, surface, smc = meas.vehicle_speed_mps, params.surface, params.smc
    slip_ref = reference_terms(meas.brake_pedal, speed, model.body, surface)[2]                      # Eq. 13-15
    rate = reaching_rate_per_s(params.law, speed, smc.eta_mps2, params.eta_traditional_per_s,
                               params.gain_speed_floor_mps)
    front, rear = axle_terms(speed_mps=speed, omega_front_radps=meas.wheel_speed_front_radps,
                             omega_rear_radps=meas.wheel_speed_rear_radps, slip_ref=slip_ref,
                             reaching_rate=rate, boundary_layer=smc.boundary_layer, model=model,
                             surface=surface, slip_speed_floor_mps=params.model_settings.slip_speed_floor_mps,
                             inertias_kgm2=params.axle_inertias_kgm2)
    net_front, net_rear = front.net_torque_nm, 0.0 if release_rear else rear.net_torque_nm
    motor_f, motor_r, friction_f, friction_r = _split_commands(meas, params, net_front, net_rear)   # Eq. 23-24
    # ControllerOutput's fields in their order (positional, not unpacked: the step builds one every tick)
    output = ControllerOutput(mode, motor_f, motor_r, friction_f, friction_r, slip_ref, slip_ref,
                              front.slip, rear.slip, front.sliding, rear.sliding, front.u_state_nm, rear.u_state_nm,
                              front.u_sliding_nm, rear.u_sliding_nm, net_front, net_rear)
    return output, new_state


def _split_output(mode: Mode, meas: Measurements, params: ControllerParams, net_front_nm: float,
                  net_rear_nm: float, **terms: float) -> ControllerOutput:
    """Commands from net axle torques via the torque split (Eq. 23-24), battery power shared equally."""
    return ControllerOutput(mode, *_split_commands(meas, params, net_front_nm, net_rear_nm),
                            net_torque_front_nm=net_front_nm, net_torque_rear_nm=net_rear_nm, **terms)


def _split_commands(meas: Measurements, params: ControllerParams, net_front_nm: float,
                    net_rear_nm: float) -> tuple[float, float, float, float]:
    """(motor front, motor rear, friction front, friction rear) [N*m] of the torque split (Eq. 23-24)."""
    model = params.model
    charge_share = 0.5 * meas.charge_current_limit_a * meas.battery_voltage_v
    discharge_share = 0.5 * meas.discharge_current_limit_a * meas.battery_voltage_v
    brakes = model.friction_brake
    motor_f, friction_f = axle_split(net_front_nm, meas.motor_speed_front_radps, model.front_motor,
                                     charge_share, discharge_share, brakes.max_torque_front_nm)       # Eq. 23-24
    motor_r, friction_r = axle_split(net_rear_nm, meas.motor_speed_rear_radps, model.rear_motor,
                                     charge_share, discharge_share, brakes.max_torque_rear_nm)
    return motor_f, motor_r, friction_f, friction_r
