"""The ECU's control step compiled with numba: :func:`controller.brake_controller.step` for one vehicle.

The same Eq. 13-15 (reference), 16-22 (sliding mode) and 23-24 (split) as the scalar modules, the
same operands in the same order and Python's ``min``/``max`` semantics, so a vehicle's commands
equal its scalar ECU's (tests/hil/run/test_batch.py). The constants are a :data:`ControllerConstants`
named tuple of :func:`controller.batch._constants` (law, eta, phi, g_max, the ECU's model of the
vehicle and the surface it assumes). Modes are the float codes of :mod:`controller.batch`. Like the
numpy batch form, SAFE_STATE (stale or invalid frames) has no compiled form: no bus, no stale frame.
Imports the shared algebra (:mod:`plant.jit_equations`), never the plant's simulation half.
Needs numba (the ``fast`` extra).
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from controller.batch import LOW_SPEED_HOLD, SMC_BRAKING, STANDBY, TRACTION, _constants
from controller.params import ControllerParams
from plant.jit_equations import (drive_torque_limit_nm, friction, njit, pymax2, pymin2, regen_torque_limit_nm,
                                 saturating_tanh, slip_ratio)

ControllerConstants = namedtuple("ControllerConstants", (
    "proposed", "eta_mps2", "eta_traditional_per_s", "gain_speed_floor_mps", "boundary_layer", "handover_speed_mps",
    "release_speed_mps", "standstill_speed_mps", "slip_floor_mps", "mass_kg", "gravity_mps2", "wheelbase_m",
    "cg_to_front_axle_m", "cg_to_rear_axle_m", "cg_height_m", "drag_factor_kgpm", "pacejka_b", "pacejka_c",
    "pacejka_e", "peak_mu", "mu_max", "slip_opt", "rolling_a", "rolling_b_spm", "rolling_c_s2pm2",
    "rolling_load_exponent", "radius_front_m", "inertia_front_kgm2", "damping_front_nmspr", "pressure_term_front",
    "gear_front", "peak_torque_front_nm", "peak_power_front_w", "efficiency_front", "fade_front_radps",
    "friction_max_front_nm", "pedal_torque_front_nm", "radius_rear_m", "inertia_rear_kgm2", "damping_rear_nmspr",
    "pressure_term_rear", "gear_rear", "peak_torque_rear_nm", "peak_power_rear_w", "efficiency_rear",
    "fade_rear_radps", "friction_max_rear_nm", "pedal_torque_rear_nm"))


def controller_constants(params: ControllerParams) -> ControllerConstants:
    """One ECU's constants (controller.batch._constants, by the scalar expressions)."""
    values = _constants(params)
    if set(values) != set(ControllerConstants._fields):   # one list of names, checked
        raise ValueError(f"controller constants differ: {sorted(set(values) ^ set(ControllerConstants._fields))}")
    return ControllerConstants(**{name: float(value) for name, value in values.items()})


@njit
def _slip_for_friction(mu, c):
    """plant.tire.slip_for_friction on the ECU's surface: the stable-branch inverse of Eq. 6 (bisection)."""
    magnitude = abs(mu)
    if magnitude >= c.mu_max:
        return math.copysign(c.slip_opt, mu)
    low, high = 0.0, c.slip_opt
    for _ in range(60):
        mid = 0.5 * (low + high)
        if friction(mid, c.peak_mu, c.pacejka_b, c.pacejka_c, c.pacejka_e) < magnitude:
            low = mid
        else:
            high = mid
    return math.copysign(0.5 * (low + high), mu)


@njit
def slip_reference(brake_pedal, speed_mps, c):
    """lambda_ref: controller.reference.slip_reference (Eq. 13-15, margin 0.9)."""
    drag = c.drag_factor_kgpm * speed_mps * abs(speed_mps)
    decel_ref = -brake_pedal * (c.gravity_mps2 * c.mu_max + drag / c.mass_kg)                 # Eq. 13 (sign fixed)
    mu_ref = (c.mass_kg * decel_ref + drag) / (c.mass_kg * c.gravity_mps2)                    # Eq. 14
    slip = pymin2(_slip_for_friction(mu_ref, c), 0.0)
    return pymax2(-0.9 * c.slip_opt, slip)                                                    # Eq. 15


@njit
def _saturation(value):
    return -1.0 if value <= -1.0 else (1.0 if value >= 1.0 else value)


@njit
def _axle_terms(c, speed_mps, speed, abs_v, tanh, slip, mu, load, omega, accel, radius, inertia, damping, pressure,
                slip_ref, rate):
    """(u_SMC,x, S, u_SMC,S) of one axle (Eq. 8, 16, 21-22: controller.smc.axle_terms)."""
    rolling = 0.0
    if load > 0.0:
        rolling = (load ** c.rolling_load_exponent * pressure
                   * (c.rolling_a + c.rolling_b_spm * abs_v + c.rolling_c_s2pm2 * abs_v * abs_v) * tanh * radius)  # Eq. 8
    u_state = radius * mu * load + damping * omega + rolling + inertia * omega * accel / speed                  # Eq. 21
    sliding = slip_ref - slip                                                                               # Eq. 16
    u_sliding = inertia * speed / radius * rate * _saturation(sliding / c.boundary_layer)                    # Eq. 22
    return u_state, sliding, u_sliding


@njit
def _split(c, front, net_nm, motor_speed_radps, charge_share_w, discharge_share_w):
    """(tau_m, tau_b): controller.torque_split.split_axle_torque (Eq. 23-24)."""
    if front:
        gear, peak, power, eff, fade, capacity = (c.gear_front, c.peak_torque_front_nm, c.peak_power_front_w,
                                                  c.efficiency_front, c.fade_front_radps, c.friction_max_front_nm)
    else:
        gear, peak, power, eff, fade, capacity = (c.gear_rear, c.peak_torque_rear_nm, c.peak_power_rear_w,
                                                  c.efficiency_rear, c.fade_rear_radps, c.friction_max_rear_nm)
    regen_limit = regen_torque_limit_nm(motor_speed_radps, peak, power, eff, fade, charge_share_w)
    motor = pymax2(net_nm / gear, regen_limit)                                                 # Eq. 23
    if net_nm > 0.0:
        motor = pymin2(motor, drive_torque_limit_nm(motor_speed_radps, peak, power, eff, discharge_share_w))
    friction_nm = pymax2(0.0, gear * motor - net_nm)                                           # Eq. 24
    return motor, pymin2(friction_nm, capacity)


@njit
def _next_mode(mode, speed, brake_pedal, accel_pedal, c):
    if brake_pedal > 0.0:
        if mode == LOW_SPEED_HOLD:
            return LOW_SPEED_HOLD if speed < c.release_speed_mps else SMC_BRAKING
        return LOW_SPEED_HOLD if speed < c.handover_speed_mps else SMC_BRAKING
    if accel_pedal > 0.0:
        return TRACTION
    return STANDBY


@njit
def step(c, mode, wheel_f, wheel_r, speed_mps, brake_pedal, accel_pedal, motor_speed_f, motor_speed_r, voltage_v,
         charge_limit_a, discharge_limit_a):
    """One control tick: (mode, tau_m,f, tau_m,r, tau_b,f, tau_b,r, lambda_ref, tau_n,f, tau_n,r)."""
    out = step_terms(c, mode, wheel_f, wheel_r, speed_mps, brake_pedal, accel_pedal, motor_speed_f, motor_speed_r,
                     voltage_v, charge_limit_a, discharge_limit_a)
    return out[0], out[1], out[2], out[3], out[4], out[5], out[14], out[15]


@njit
def step_terms(c, mode, wheel_f, wheel_r, speed_mps, brake_pedal, accel_pedal, motor_speed_f, motor_speed_r,
               voltage_v, charge_limit_a, discharge_limit_a):
    """One control tick with every term of controller.brake_controller.ControllerOutput, in its field order:
    (mode, tau_m,f, tau_m,r, tau_b,f, tau_b,r, lambda_ref, lambda_f, lambda_r, S_f, S_r, u_SMC,x f, r, u_SMC,S f, r,
    tau_n,f, tau_n,r); lambda_ref stands for both axles' (the scalar step's slip_ref_front = slip_ref_rear)."""
    mode = _next_mode(mode, speed_mps, brake_pedal, accel_pedal, c)
    if mode == STANDBY:
        return mode, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if mode == TRACTION:
        share = 0.5 * discharge_limit_a * voltage_v
        front = pymin2(accel_pedal * c.peak_torque_front_nm,
                       drive_torque_limit_nm(motor_speed_f, c.peak_torque_front_nm, c.peak_power_front_w,
                                             c.efficiency_front, share))
        rear = pymin2(accel_pedal * c.peak_torque_rear_nm,
                      drive_torque_limit_nm(motor_speed_r, c.peak_torque_rear_nm, c.peak_power_rear_w,
                                            c.efficiency_rear, share))
        torque = pymin2(front, rear)
        return (mode, torque, torque, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                torque * c.gear_front, torque * c.gear_rear)
    slip_ref = slip_f = slip_r = sliding_f = sliding_r = 0.0
    u_state_f = u_state_r = u_sliding_f = u_sliding_r = 0.0
    if mode == LOW_SPEED_HOLD:
        if speed_mps <= c.standstill_speed_mps:
            front = brake_pedal * c.pedal_torque_front_nm
            rear = brake_pedal * c.pedal_torque_rear_nm
            return mode, 0.0, 0.0, front, rear, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -front, -rear
        net_f = -brake_pedal * c.pedal_torque_front_nm
        net_r = -brake_pedal * c.pedal_torque_rear_nm
    else:
        slip_ref = slip_reference(brake_pedal, speed_mps, c)                                   # Eq. 13-15
        rate = (c.eta_mps2 / pymax2(speed_mps, c.gain_speed_floor_mps) if c.proposed == 1.0
                else c.eta_traditional_per_s)                                                  # Eq. 17 / 18
        floor = c.slip_floor_mps
        slip_f = slip_ratio(wheel_f, speed_mps, c.radius_front_m, floor)                       # Eq. 7
        slip_r = slip_ratio(wheel_r, speed_mps, c.radius_rear_m, floor)
        mu_f = friction(slip_f, c.peak_mu, c.pacejka_b, c.pacejka_c, c.pacejka_e)             # Eq. 6
        mu_r = friction(slip_r, c.peak_mu, c.pacejka_b, c.pacejka_c, c.pacejka_e)
        drag = c.drag_factor_kgpm * speed_mps * abs(speed_mps)
        accel = ((c.gravity_mps2 * (c.cg_to_rear_axle_m * mu_f + c.cg_to_front_axle_m * mu_r)
                  - c.wheelbase_m * drag / c.mass_kg)
                 / (c.wheelbase_m + c.cg_height_m * (mu_f - mu_r)))                            # f_1, Eq. 12
        scale = c.mass_kg / c.wheelbase_m
        transfer = accel * c.cg_height_m
        load_f = scale * (c.gravity_mps2 * c.cg_to_rear_axle_m - transfer)                    # Eq. 3
        load_r = scale * (c.gravity_mps2 * c.cg_to_front_axle_m + transfer)                   # Eq. 4
        speed = pymax2(speed_mps, floor)
        abs_v = abs(speed_mps)
        tanh = saturating_tanh(4.0 * speed_mps)
        u_state_f, sliding_f, u_sliding_f = _axle_terms(
            c, speed_mps, speed, abs_v, tanh, slip_f, mu_f, load_f, wheel_f, accel, c.radius_front_m,
            c.inertia_front_kgm2, c.damping_front_nmspr, c.pressure_term_front, slip_ref, rate)
        u_state_r, sliding_r, u_sliding_r = _axle_terms(
            c, speed_mps, speed, abs_v, tanh, slip_r, mu_r, load_r, wheel_r, accel, c.radius_rear_m,
            c.inertia_rear_kgm2, c.damping_rear_nmspr, c.pressure_term_rear, slip_ref, rate)
        net_f = u_state_f + u_sliding_f                                                        # Eq. 20
        net_r = u_state_r + u_sliding_r
    charge_share = 0.5 * charge_limit_a * voltage_v
    discharge_share = 0.5 * discharge_limit_a * voltage_v
    motor_f, friction_f = _split(c, True, net_f, motor_speed_f, charge_share, discharge_share)      # Eq. 23-24
    motor_r, friction_r = _split(c, False, net_r, motor_speed_r, charge_share, discharge_share)
    return (mode, motor_f, motor_r, friction_f, friction_r, slip_ref, slip_f, slip_r, sliding_f, sliding_r,
            u_state_f, u_state_r, u_sliding_f, u_sliding_r, net_f, net_r)


def constants_array(params: ControllerParams) -> np.ndarray:
    """One ECU's constants as float64 in ControllerConstants' field order (the argument of :func:`ecu_step`)."""
    return np.array(controller_constants(params), dtype=np.float64)


@njit
def _from_array(a):
    """The ControllerConstants of :func:`constants_array`'s array (each field at its index)."""
    return ControllerConstants(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12],
                               a[13], a[14], a[15], a[16], a[17], a[18], a[19], a[20], a[21], a[22], a[23], a[24],
                               a[25], a[26], a[27], a[28], a[29], a[30], a[31], a[32], a[33], a[34], a[35], a[36],
                               a[37], a[38], a[39], a[40], a[41], a[42], a[43], a[44], a[45], a[46], a[47])


@njit
def ecu_step(a, mode, wheel_f, wheel_r, speed_mps, brake_pedal, accel_pedal, motor_speed_f, motor_speed_r,
             voltage_v, charge_limit_a, discharge_limit_a):
    """:func:`step_terms` with the constants as :func:`constants_array`'s float64 array: the ECU's per-tick call
    (an array argument costs a fraction of a microsecond to pass; the 48-field named tuple ~10x that)."""
    return step_terms(_from_array(a), mode, wheel_f, wheel_r, speed_mps, brake_pedal, accel_pedal, motor_speed_f,
                      motor_speed_r, voltage_v, charge_limit_a, discharge_limit_a)
