"""Shared helpers for the controller tests: parameters, measurements, an independent model, runs.

The ``indep_*`` functions re-derive the paper's equations (Eq. 3-8, 12, corrected as in
plant/equations.py) from the parameter values alone, so the controller is checked against an
implementation it does not share code with.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from controller.brake_controller import Measurements, Mode
from controller.params import ControllerParams, load_controller
from hil.wire.dbc import load_dbc
from hil.run.config import RunConfig
from hil.run.result import RunResult
from hil.run.sim import simulate
from hil.wire.signals import control_period_from_dbc
from plant.params import SurfaceParams

SURFACES = ("dry", "wet", "snow", "ice")


@lru_cache(maxsize=1)
def control_period_s() -> float:
    """The ECU period from the DBC (2 ms)."""
    return control_period_from_dbc(load_dbc())


@lru_cache(maxsize=16)
def ecu_params(surface: str = "dry", law: str = "proposed") -> ControllerParams:
    return load_controller(control_period_s(), surface, law=law)


# --- independent model ----------------------------------------------------------------------------


def indep_mu(slip: float, s: SurfaceParams) -> float:
    """Eq. 6, written out again."""
    bx = s.stiffness_b * slip
    return s.mu_scale * s.peak_d * math.sin(s.shape_c * math.atan(bx - s.curvature_e * (bx - math.atan(bx))))


@lru_cache(maxsize=16)
def indep_optimum(s: SurfaceParams) -> tuple[float, float]:
    """(lambda_opt > 0, mu_max): the peak of Eq. 6, where C*atan(x) = pi/2 (Brent's root of x(lambda) - x*),
    cross-checked by a direct numerical maximisation of the curve."""
    target = math.tan(math.pi / (2.0 * s.shape_c))
    b, e = s.stiffness_b, s.curvature_e
    lam = brentq(lambda x: b * x - e * (b * x - math.atan(b * x)) - target, 1e-9, 1.0, xtol=1e-15, rtol=1e-15)
    res = minimize_scalar(lambda x: -indep_mu(x, s), bounds=(1e-6, 1.0), method="bounded", options={"xatol": 1e-10})
    assert abs(res.x - lam) < 1e-6 and abs(-res.fun - indep_mu(lam, s)) < 1e-12
    return float(lam), indep_mu(lam, s)


def indep_drag_n(speed_mps: float, body) -> float:
    return 0.5 * body.air_density_kgpm3 * body.drag_coefficient * body.frontal_area_m2 * speed_mps ** 2


def indep_f1(speed_mps: float, mu_f: float, mu_r: float, body) -> float:
    """V' from M V' = mu_f F_zf + mu_r F_zr - drag with Eq. 3 / corrected Eq. 4, solved for V'."""
    m, g, h, l0 = body.mass_kg, body.gravity_mps2, body.cg_height_m, body.wheelbase_m
    lf = body.cg_to_front_axle_m
    lr = l0 - lf
    # M V' = (M/l0) [mu_f (g lr - V' h) + mu_r (g lf + V' h)] - D
    # => V' (1 + h (mu_f - mu_r)/l0) = g (mu_f lr + mu_r lf)/l0 - D/M
    return (g * (mu_f * lr + mu_r * lf) / l0 - indep_drag_n(speed_mps, body) / m) / (1.0 + h * (mu_f - mu_r) / l0)


def indep_loads(accel_mps2: float, body) -> tuple[float, float]:
    m, g, h, l0 = body.mass_kg, body.gravity_mps2, body.cg_height_m, body.wheelbase_m
    lf = body.cg_to_front_axle_m
    return m / l0 * (g * (l0 - lf) - accel_mps2 * h), m / l0 * (g * lf + accel_mps2 * h)


def indep_rolling_nm(load_n: float, speed_mps: float, wheel, rr) -> float:
    """Eq. 8."""
    return (load_n ** rr.load_exponent * wheel.tire_pressure_pa ** rr.pressure_exponent
            * (rr.coefficient_a + rr.coefficient_b_spm * abs(speed_mps) + rr.coefficient_c_s2pm2 * speed_mps ** 2)
            * math.tanh(4.0 * speed_mps) * wheel.loaded_radius_m)


def indep_regen_limit_nm(motor_speed_radps: float, motor, charge_share_w: float) -> float:
    """tau_min <= 0: peak torque, peak power and the battery's charge share, at the given motor speed;
    none at or below zero speed, fading linearly to zero below the fade speed."""
    w = motor_speed_radps
    if w <= 0.0:
        return 0.0
    limit = min(motor.peak_torque_nm, motor.peak_power_w / w, max(charge_share_w, 0.0) / (motor.efficiency * w))
    return -limit * min(1.0, w / motor.regen_fade_speed_radps)


def indep_drive_limit_nm(motor_speed_radps: float, motor, discharge_share_w: float) -> float:
    w = abs(motor_speed_radps)
    if w == 0.0:
        return motor.peak_torque_nm
    return min(motor.peak_torque_nm, motor.peak_power_w / w, max(discharge_share_w, 0.0) * motor.efficiency / w)


# --- measurements -----------------------------------------------------------------------------------


def braking_measurements(params: ControllerParams, *, speed_mps: float = 20.0, slip_front: float = -0.05,
                         slip_rear: float = -0.05, brake_pedal: float = 1.0, accel_pedal: float = 0.0,
                         soc: float = 0.5, battery_voltage_v: float = 350.0, charge_limit_a: float = 550.0,
                         discharge_limit_a: float = 1500.0) -> Measurements:
    """A consistent sensor snapshot: wheel speeds from the slips (braking branch of Eq. 7), motor = g*omega."""
    model = params.model
    omega_f = speed_mps * (1.0 + slip_front) / model.front_wheel.loaded_radius_m
    omega_r = speed_mps * (1.0 + slip_rear) / model.rear_wheel.loaded_radius_m
    return Measurements(
        wheel_speed_front_radps=omega_f, wheel_speed_rear_radps=omega_r, vehicle_speed_mps=speed_mps,
        vehicle_accel_mps2=0.0, motor_speed_front_radps=omega_f * model.front_motor.gear_ratio,
        motor_speed_rear_radps=omega_r * model.rear_motor.gear_ratio, brake_pedal=brake_pedal,
        accel_pedal=accel_pedal, soc=soc, battery_voltage_v=battery_voltage_v, battery_current_a=0.0,
        charge_current_limit_a=charge_limit_a, discharge_current_limit_a=discharge_limit_a)


# --- closed-loop runs (hil sim, no bus) -------------------------------------------------------------


def closed_loop(scenario: str, surface: str = "dry", law: str = "proposed", *, seed: int = 1,
                disturbance_nm: float = 0.0, noise: bool = True):
    """One `hil sim` run built exactly as the CLI builds it; returns (RunResult, RunSetup)."""
    config = RunConfig(scenario, law=law, surface=surface, seed=seed, disturbance_nm=disturbance_nm, noise=noise)
    setup = config.load()
    return simulate(config, setup=setup), setup


def sliding_rate_residual(result: RunResult, params: ControllerParams, axle: str):
    """Per tick k (both k and k+1 in SMC braking): V_k, S_k, measured (S_{k+1}-S_k)/T and the law's -k*sat(S_k/phi).

    k = eta/max(V, V_floor) for the proposed law, eta_trad for the traditional one, written out here.
    """
    trace = result.trace
    period = params.control_period_s
    speed = trace["speed_mps"]
    sliding = trace[f"sliding_{axle}"]
    mode = trace["mode"]
    phi = params.smc.boundary_layer
    eta = params.smc.eta_mps2
    if params.law == "proposed":
        floor = eta * period / (params.smc.max_gain_per_tick * phi)
        rate = eta / np.maximum(speed, floor)
    else:
        rate = np.full_like(speed, eta / params.smc.traditional_gain_match_speed_mps)
    measured = np.diff(sliding) / period
    commanded = -rate[:-1] * np.clip(sliding[:-1] / phi, -1.0, 1.0)
    smc = float(int(Mode.SMC_BRAKING))
    ok = (mode[:-1] == smc) & (mode[1:] == smc)
    return speed[:-1][ok], sliding[:-1][ok], measured[ok], commanded[ok], np.nonzero(ok)[0]
