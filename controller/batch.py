"""The controller's batch form: :func:`controller.brake_controller.step` over numpy arrays of N vehicles.

The same Eq. 13-15 (reference), 16-22 (sliding mode) and 23-24 (split) as the scalar modules, with
the same operands in the same order, so each vehicle's commands equal its scalar ECU's to the bit
(tests/controller/test_batch.py). The modes are masks: STANDBY (no pedal), TRACTION (accelerator),
SMC_BRAKING (slip control), LOW_SPEED_HOLD (the pedal-only hand-over below the hand-over speed,
with hysteresis) and, inside it, standstill (friction only). SAFE_STATE is the ECU node's (stale or
invalid frames) and has no batch form: the batch has no bus on which a frame could go stale.

Each vehicle has its own parameters (:class:`BatchControllerParams`): law, eta, phi, g_max, its
model of the vehicle and the surface it assumes.
"""
from __future__ import annotations

import numpy as np

from controller.brake_controller import Mode
from controller.params import ControllerParams
from plant.batch_equations import drive_torque_limit_nm, regen_torque_limit_nm, saturating_tanh
from plant.tire import optimal_slip, peak_friction

STANDBY, TRACTION, SMC_BRAKING, LOW_SPEED_HOLD = (float(int(m)) for m in (
    Mode.STANDBY, Mode.TRACTION, Mode.SMC_BRAKING, Mode.LOW_SPEED_HOLD))
_INIT = float(int(Mode.INIT))


def _axle(params: ControllerParams, axle: str) -> dict:
    model = params.model
    wheel = model.front_wheel if axle == "front" else model.rear_wheel
    motor = model.front_motor if axle == "front" else model.rear_motor
    brakes = model.friction_brake
    return {
        f"radius_{axle}_m": wheel.loaded_radius_m,
        f"inertia_{axle}_kgm2": model.axle_inertia_kgm2(axle),
        f"damping_{axle}_nmspr": wheel.damping_nmspr,
        f"pressure_term_{axle}": wheel.tire_pressure_pa ** model.rolling_resistance.pressure_exponent,
        f"gear_{axle}": motor.gear_ratio,
        f"peak_torque_{axle}_nm": motor.peak_torque_nm,
        f"peak_power_{axle}_w": motor.peak_power_w,
        f"efficiency_{axle}": motor.efficiency,
        f"fade_{axle}_radps": motor.regen_fade_speed_radps,
        f"friction_max_{axle}_nm": getattr(brakes, f"max_torque_{axle}_nm"),
        f"pedal_torque_{axle}_nm": getattr(brakes, f"pedal_torque_{axle}_nm"),
    }


def _constants(params: ControllerParams) -> dict:
    body, surface, rolling = params.model.body, params.surface, params.model.rolling_resistance
    values = {
        "proposed": 1.0 if params.law == "proposed" else 0.0,
        "eta_mps2": params.smc.eta_mps2,
        "eta_traditional_per_s": params.eta_traditional_per_s,
        "gain_speed_floor_mps": params.gain_speed_floor_mps,
        "boundary_layer": params.smc.boundary_layer,
        "handover_speed_mps": params.low_speed.handover_speed_mps,
        "release_speed_mps": params.low_speed.release_speed_mps,
        "standstill_speed_mps": params.low_speed.standstill_speed_mps,
        "slip_floor_mps": params.model_settings.slip_speed_floor_mps,
        "mass_kg": body.mass_kg, "gravity_mps2": body.gravity_mps2, "wheelbase_m": body.wheelbase_m,
        "cg_to_front_axle_m": body.cg_to_front_axle_m, "cg_to_rear_axle_m": body.cg_to_rear_axle_m,
        "cg_height_m": body.cg_height_m,
        "drag_factor_kgpm": 0.5 * body.air_density_kgpm3 * body.drag_coefficient * body.frontal_area_m2,
        "pacejka_b": surface.stiffness_b, "pacejka_c": surface.shape_c, "pacejka_e": surface.curvature_e,
        "peak_mu": surface.mu_scale * surface.peak_d,
        "mu_max": peak_friction(surface), "slip_opt": optimal_slip(surface),
        "rolling_a": rolling.coefficient_a, "rolling_b_spm": rolling.coefficient_b_spm,
        "rolling_c_s2pm2": rolling.coefficient_c_s2pm2, "rolling_load_exponent": rolling.load_exponent,
    }
    values.update(_axle(params, "front"))
    values.update(_axle(params, "rear"))
    return values


class BatchControllerParams:
    """Per-vehicle controller constants: each attribute a float (shared by all) or an array (N,)."""

    def __init__(self, params: list[ControllerParams]):
        rows = [_constants(p) for p in params]
        for name in rows[0]:
            values = [row[name] for row in rows]
            setattr(self, name, float(values[0]) if all(v == values[0] for v in values)
                    else np.array(values, dtype=float))
        self.names = tuple(rows[0])
        self.size = len(params)

    def take(self, index) -> "BatchControllerParams":
        taken = object.__new__(BatchControllerParams)
        for name in self.names:
            value = getattr(self, name)
            setattr(taken, name, value[index] if isinstance(value, np.ndarray) else value)
        taken.names = self.names
        taken.size = len(np.arange(self.size)[index])
        return taken


def _get(value, mask):
    return value[mask] if isinstance(value, np.ndarray) else value


def _friction(slip, p):
    bx = p.pacejka_b * slip
    x = bx - p.pacejka_e * (bx - np.arctan(bx))
    return p.peak_mu * np.sin(p.pacejka_c * np.arctan(x))                                    # Eq. 6


def slip_for_friction(mu, p: BatchControllerParams) -> np.ndarray:
    """:func:`plant.tire.slip_for_friction` elementwise: the stable-branch inverse of Eq. 6 (bisection)."""
    magnitude = np.abs(mu)
    out = np.copysign(np.broadcast_to(p.slip_opt, mu.shape), mu)
    inside = magnitude < p.mu_max
    if inside.any():
        sub = p.take(inside)
        target = magnitude[inside]
        low = np.zeros(target.shape)
        high = np.broadcast_to(sub.slip_opt, target.shape).copy()
        for _ in range(60):
            mid = 0.5 * (low + high)
            below = _friction(mid, sub) < target
            low = np.where(below, mid, low)
            high = np.where(below, high, mid)
        out[inside] = np.copysign(0.5 * (low + high), mu[inside])
    return out


def slip_reference(brake_pedal, speed_mps, p: BatchControllerParams, margin: float = 0.9):
    """lambda_ref, :func:`controller.reference.slip_reference` elementwise (Eq. 13-15)."""
    drag = p.drag_factor_kgpm * speed_mps * np.abs(speed_mps)
    decel_ref = -brake_pedal * (p.gravity_mps2 * p.mu_max + drag / p.mass_kg)                 # Eq. 13 (sign fixed)
    mu_ref = (p.mass_kg * decel_ref + drag) / (p.mass_kg * p.gravity_mps2)                    # Eq. 14
    slip = np.minimum(slip_for_friction(mu_ref, p), 0.0)
    return np.maximum(-margin * p.slip_opt, slip)                                             # Eq. 15


def _saturation(value):
    return np.where(value <= -1.0, -1.0, np.where(value >= 1.0, 1.0, value))


def axle_terms(p: BatchControllerParams, speed_mps, omega_f, omega_r, slip_ref, rate):
    """Eq. 16, 20-22 for both axles: {axle: (slip, S, u_SMC,x, u_SMC,S)} (:func:`controller.smc.axle_terms`)."""
    floor = p.slip_floor_mps
    slips = {}
    for axle, omega in (("front", omega_f), ("rear", omega_r)):
        wheel = omega * getattr(p, f"radius_{axle}_m")
        slips[axle] = (wheel - speed_mps) / np.maximum(np.maximum(np.abs(wheel), np.abs(speed_mps)), floor)  # Eq. 7
    mu_f, mu_r = _friction(slips["front"], p), _friction(slips["rear"], p)
    drag = p.drag_factor_kgpm * speed_mps * np.abs(speed_mps)
    accel = ((p.gravity_mps2 * (p.cg_to_rear_axle_m * mu_f + p.cg_to_front_axle_m * mu_r)
              - p.wheelbase_m * drag / p.mass_kg)
             / (p.wheelbase_m + p.cg_height_m * (mu_f - mu_r)))                               # f_1, Eq. 12
    scale = p.mass_kg / p.wheelbase_m
    transfer = accel * p.cg_height_m
    loads = {"front": scale * (p.gravity_mps2 * p.cg_to_rear_axle_m - transfer),                # Eq. 3
             "rear": scale * (p.gravity_mps2 * p.cg_to_front_axle_m + transfer)}                # Eq. 4
    speed = np.maximum(speed_mps, floor)
    abs_v = np.abs(speed_mps)
    tanh = saturating_tanh(4.0 * speed_mps)
    terms = {}
    for axle, omega, mu in (("front", omega_f, mu_f), ("rear", omega_r, mu_r)):
        load = loads[axle]
        radius = getattr(p, f"radius_{axle}_m")
        inertia = getattr(p, f"inertia_{axle}_kgm2")
        rolling = np.where(load <= 0.0, 0.0,
                           load ** p.rolling_load_exponent * getattr(p, f"pressure_term_{axle}")
                           * (p.rolling_a + p.rolling_b_spm * abs_v + p.rolling_c_s2pm2 * abs_v * abs_v)
                           * tanh * radius)                                                 # Eq. 8
        u_state = (radius * mu * load + getattr(p, f"damping_{axle}_nmspr") * omega + rolling
                   + inertia * omega * accel / speed)                                           # Eq. 21
        sliding = slip_ref - slips[axle]                                                        # Eq. 16
        u_sliding = inertia * speed / radius * rate * _saturation(sliding / p.boundary_layer)   # Eq. 22
        terms[axle] = (slips[axle], sliding, u_state, u_sliding)
    return terms


def split_axle_torque(p, axle: str, net_nm, motor_speed_radps, charge_share_w, discharge_share_w):
    """(tau_m, tau_b): :func:`controller.torque_split.split_axle_torque` elementwise (Eq. 23-24)."""
    gear = getattr(p, f"gear_{axle}")
    peak, power = getattr(p, f"peak_torque_{axle}_nm"), getattr(p, f"peak_power_{axle}_w")
    efficiency = getattr(p, f"efficiency_{axle}")
    regen_limit = regen_torque_limit_nm(motor_speed_radps, peak, power, efficiency, getattr(p, f"fade_{axle}_radps"),
                                        charge_share_w)
    motor = np.maximum(net_nm / gear, regen_limit)                                              # Eq. 23
    drive = drive_torque_limit_nm(motor_speed_radps, peak, power, efficiency, discharge_share_w)
    motor = np.where(net_nm > 0.0, np.minimum(motor, drive), motor)
    friction = np.maximum(0.0, gear * motor - net_nm)                                           # Eq. 24
    return motor, np.minimum(friction, getattr(p, f"friction_max_{axle}_nm"))


OUTPUT_FIELDS = ("mode", "motor_torque_front_nm", "motor_torque_rear_nm", "friction_torque_front_nm",
                 "friction_torque_rear_nm", "slip_ref_front", "slip_ref_rear", "slip_front", "slip_rear",
                 "sliding_front", "sliding_rear", "u_state_front_nm", "u_state_rear_nm", "u_sliding_front_nm",
                 "u_sliding_rear_nm", "net_torque_front_nm", "net_torque_rear_nm")


def next_mode(meas: dict, mode, p: BatchControllerParams):
    """:func:`controller.brake_controller._next_mode` elementwise (the hand-over hysteresis)."""
    speed = meas["vehicle_speed_mps"]
    hold = np.where(mode == LOW_SPEED_HOLD, speed < p.release_speed_mps, speed < p.handover_speed_mps)
    braking = np.where(hold, LOW_SPEED_HOLD, SMC_BRAKING)
    return np.where(meas["brake_pedal"] > 0.0, braking,
                    np.where(meas["accel_pedal"] > 0.0, TRACTION, STANDBY))


def step(meas: dict, mode: np.ndarray, p: BatchControllerParams) -> dict:
    """One control tick of N ECUs: ``meas`` maps the fields of :class:`controller.brake_controller.Measurements`
    to arrays; ``mode`` is each controller's state (its mode, float). Returns the fields of
    :class:`ControllerOutput` as arrays (OUTPUT_FIELDS), "mode" the new state."""
    n = mode.shape[0]
    mode = next_mode(meas, mode, p)
    out = {name: np.zeros(n) for name in OUTPUT_FIELDS}
    out["mode"] = mode
    speed = meas["vehicle_speed_mps"]
    pedal = meas["brake_pedal"]
    net = {"front": np.zeros(n), "rear": np.zeros(n)}
    split = np.zeros(n, dtype=bool)
    # LOW_SPEED_HOLD: at standstill pedal-only friction; above it the pedal's axle torque, split motor-first
    hold = mode == LOW_SPEED_HOLD
    standstill = hold & (speed <= p.standstill_speed_mps)
    moving_hold = hold & ~standstill
    for axle in ("front", "rear"):
        friction = pedal * getattr(p, f"pedal_torque_{axle}_nm")
        out[f"friction_torque_{axle}_nm"] = np.where(standstill, friction, 0.0)
        out[f"net_torque_{axle}_nm"] = np.where(standstill, -friction, 0.0)
        net[axle] = np.where(moving_hold, -pedal * getattr(p, f"pedal_torque_{axle}_nm"), net[axle])
    split |= moving_hold
    smc = mode == SMC_BRAKING
    if smc.any():
        sub = p.take(smc)
        v = speed[smc]
        reference = slip_reference(pedal[smc], v, sub)                                          # Eq. 13-15
        rate = np.where(sub.proposed == 1.0, sub.eta_mps2 / np.maximum(v, sub.gain_speed_floor_mps),
                        sub.eta_traditional_per_s)                                              # Eq. 17 / 18
        terms = axle_terms(sub, v, meas["wheel_speed_front_radps"][smc], meas["wheel_speed_rear_radps"][smc],
                           reference, np.broadcast_to(rate, v.shape))
        for axle in ("front", "rear"):
            slip, sliding, u_state, u_sliding = terms[axle]
            out[f"slip_ref_{axle}"][smc] = reference
            out[f"slip_{axle}"][smc] = slip
            out[f"sliding_{axle}"][smc] = sliding
            out[f"u_state_{axle}_nm"][smc] = u_state
            out[f"u_sliding_{axle}_nm"][smc] = u_sliding
            net[axle][smc] = u_state + u_sliding                                                # Eq. 20
        split |= smc
    if split.any():
        sub = p.take(split)
        voltage = meas["battery_voltage_v"][split]
        charge_share = 0.5 * meas["charge_current_limit_a"][split] * voltage
        discharge_share = 0.5 * meas["discharge_current_limit_a"][split] * voltage
        for axle in ("front", "rear"):
            motor, friction = split_axle_torque(sub, axle, net[axle][split], meas[f"motor_speed_{axle}_radps"][split],
                                                charge_share, discharge_share)
            out[f"motor_torque_{axle}_nm"][split] = motor
            out[f"friction_torque_{axle}_nm"][split] = friction
            out[f"net_torque_{axle}_nm"][split] = net[axle][split]
    traction = mode == TRACTION
    if traction.any():
        sub = p.take(traction)
        share = 0.5 * meas["discharge_current_limit_a"][traction] * meas["battery_voltage_v"][traction]
        accel = meas["accel_pedal"][traction]
        limits = [np.minimum(accel * getattr(sub, f"peak_torque_{axle}_nm"),
                             drive_torque_limit_nm(meas[f"motor_speed_{axle}_radps"][traction],
                                                   getattr(sub, f"peak_torque_{axle}_nm"),
                                                   getattr(sub, f"peak_power_{axle}_w"),
                                                   getattr(sub, f"efficiency_{axle}"), share))
                  for axle in ("front", "rear")]
        torque = np.minimum(limits[0], limits[1])
        for axle in ("front", "rear"):
            out[f"motor_torque_{axle}_nm"][traction] = torque
            out[f"net_torque_{axle}_nm"][traction] = torque * getattr(sub, f"gear_{axle}")
    return out


