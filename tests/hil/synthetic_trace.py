"""Synthetic run traces with known answers, shared by the metrics/figures/report tests."""
from __future__ import annotations

import numpy as np

from hil.run.runlog import TRACE_COLUMNS

WHEEL_RADIUS_M = 0.35
SLIP_OPT = -0.12
BOUNDARY_LAYER = 0.1
HANDOVER_TIME_S = 2.375   # braking_trace(): V = 20 - 8 t reaches 1 m/s


def us06_summary(**overrides) -> dict:
    """A drive-cycle summary (the US06 leg): distance driven, no stopping distance, a few J of friction at rest."""
    summary = run_summary(scenario="us06", stopping_distance_m=None, ideal_stopping_distance_m=None,
                          distance_ratio=None, stop_time_s=None, drive_cycle=True, distance_driven_m=357.0,
                          friction_energy_j=11.9, friction_energy_moving_j=0.0, friction_used=False,
                          max_speed_error_mps=0.559, window_start_s=565.0, window_end_s=600.0)
    summary.update(overrides)
    return summary


def locked_summary(**overrides) -> dict:
    """A locked-start summary: both axles recover (front 0.120 s, rear 0.118 s)."""
    summary = run_summary(scenario="locked", locked_start=True, recovery_time_s=0.120,
                          recovery_time_front_s=0.120, recovery_time_rear_s=0.118)
    summary.update(overrides)
    return summary


def flat_trace(duration_s: float, dt_s: float = 0.005, *, speed_mps: float = 20.0) -> dict[str, np.ndarray]:
    """Every TRACE_COLUMNS column: constant speed, zero slip/torque/current, no speed reference."""
    n = int(round(duration_s / dt_s)) + 1
    time_s = np.arange(n) * dt_s
    trace = {name: np.zeros(n) for name in TRACE_COLUMNS}
    trace["time_s"] = time_s
    trace["speed_mps"] = np.full(n, speed_mps)
    trace["omega_front_radps"] = trace["speed_mps"] / WHEEL_RADIUS_M
    trace["omega_rear_radps"] = trace["speed_mps"] / WHEEL_RADIUS_M
    trace["distance_m"] = speed_mps * time_s
    trace["speed_ref_mps"] = np.full(n, np.nan)
    trace["soc"] = np.full(n, 0.5)
    trace["battery_voltage_v"] = np.full(n, 400.0)
    trace["mode"] = np.ones(n)
    return trace


def braking_trace(v0_mps: float = 20.0, decel_mps2: float = 8.0, dt_s: float = 0.005,
                  duration_s: float = 3.0, seed: int = 1) -> dict[str, np.ndarray]:
    """Constant deceleration to a stop (at v0/decel), slip tracking the reference, regen + friction."""
    trace = flat_trace(duration_s, dt_s, speed_mps=v0_mps)
    t = trace["time_s"]
    rng = np.random.default_rng(seed)
    t_stop = v0_mps / decel_mps2
    moving = t < t_stop
    speed = np.maximum(0.0, v0_mps - decel_mps2 * t)
    distance = np.where(moving, v0_mps * t - 0.5 * decel_mps2 * t**2, 0.5 * v0_mps * t_stop)
    slip_ref = np.where(moving, SLIP_OPT, 0.0)
    slip_front = np.where(moving, SLIP_OPT * (1 - np.exp(-t / 0.05)), 0.0)
    slip_rear = np.where(moving, 0.9 * SLIP_OPT * (1 - np.exp(-t / 0.08)), 0.0)
    trace.update({
        "speed_mps": speed,
        "distance_m": distance,
        "omega_front_radps": speed * (1 + slip_front) / WHEEL_RADIUS_M,
        "omega_rear_radps": speed * (1 + slip_rear) / WHEEL_RADIUS_M,
        "slip_front": slip_front,
        "slip_rear": slip_rear,
        "slip_meas_front": slip_front + 0.05 * SLIP_OPT * rng.standard_normal(t.size),
        "slip_meas_rear": slip_rear + 0.05 * SLIP_OPT * rng.standard_normal(t.size),
        "slip_ref_front": slip_ref,
        "slip_ref_rear": slip_ref,
        "sliding_front": slip_ref - slip_front,
        "sliding_rear": slip_ref - slip_rear,
        "u_smc_x_front_nm": np.where(moving, -1800.0, 0.0),
        "u_smc_x_rear_nm": np.where(moving, -1100.0, 0.0),
        "u_smc_s_front_nm": np.where(moving, -300.0 * np.exp(-t / 0.1), 0.0),
        "u_smc_s_rear_nm": np.where(moving, -200.0 * np.exp(-t / 0.1), 0.0),
        "torque_net_front_nm": np.where(moving, -2100.0, 0.0),
        "torque_net_rear_nm": np.where(moving, -1300.0, 0.0),
        "torque_motor_front_nm": np.where(moving, -150.0, 0.0),
        "torque_motor_rear_nm": np.where(moving, -130.0, 0.0),
        "torque_friction_front_nm": np.where(moving, 600.0, 0.0),
        "torque_friction_rear_nm": np.where(moving, 0.0, 0.0),
        "brake_pedal": np.where(moving, 1.0, 0.0),
        "battery_current_a": np.where(moving, -125.0, 0.0),
        "soc": 0.5 + np.cumsum(np.where(moving, 1e-6, 0.0)),
        "friction_power_w": np.where(moving, 600.0 * speed / WHEEL_RADIUS_M, 0.0),
        # SMC braking (3) down to 1 m/s, then the pedal-only hold (4): the hand-over at (v0 - 1) / decel
        "mode": np.where(speed > 1.0, 3.0, 4.0),
    })
    return trace


def run_summary(**overrides) -> dict:
    """The metadata keys a runner writes into summary.json (plus the metrics of a 25 m stop)."""
    summary = {
        "scenario": "emergency", "controller": "proposed", "surface": "dry_asphalt", "seed": 7,
        "noise": True, "noise_relative_sigma": 0.05, "disturbance_nm": 0.0,
        "wheel_radius_m": WHEEL_RADIUS_M, "motor_peak_torque_nm": 400.0, "gear_ratio": 9.0,
        "slip_opt": SLIP_OPT, "boundary_layer": BOUNDARY_LAYER,
        "stopped": True, "stop_time_s": 2.5, "stopping_distance_m": 25.0,
        "ideal_stopping_distance_m": 24.0, "distance_ratio": 25.0 / 24.0, "drive_cycle": False,
        "distance_driven_m": 25.0, "regen_energy_j": 125000.0,
        "friction_energy_j": 43210.0, "friction_energy_moving_j": 43200.0, "max_abs_slip_error": 0.0123,
        "time_unstable_s": 0.0, "locked_start": False, "recovery_time_s": None, "recovery_time_front_s": None,
        "recovery_time_rear_s": None, "friction_used": True, "max_speed_error_mps": None,
        "peak_decel_mps2": 8.0, "net_torque_ratio_rear_front": 0.619, "handover_time_s": 2.375, "duration_s": 3.0,
    }
    summary.update(overrides)
    return summary
