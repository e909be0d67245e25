"""Run metadata: the summary keys that describe a run (the report reads them for titles and scaling)."""
from __future__ import annotations

from controller.params import ControllerParams
from hil.nodes.plant_side import RunSettings
from plant.params import VehicleParams
from plant.tire import optimal_slip, peak_friction
from plant.equations import ideal_stopping_distance_m


def run_metadata(vehicle: VehicleParams, settings: RunSettings, controller: ControllerParams) -> dict:
    """The summary keys that describe a run (the report reads them for titles and normalisation)."""
    surface = vehicle.surface(settings.surface_name)
    scenario = settings.scenario
    return {
        "scenario": scenario.name,
        "controller": settings.law,
        "surface": settings.surface_name,
        "seed": settings.seed,
        "noise": settings.noise.enabled,
        "noise_relative_sigma": settings.noise.relative_sigma,
        "disturbance_nm": settings.disturbance_nm,
        "control_period_s": settings.control_period_s,
        "initial_speed_mps": scenario.initial_speed_mps,
        "slip_opt": -optimal_slip(surface),
        "mu_peak": peak_friction(surface),
        "wheel_radius_m": vehicle.front_wheel.loaded_radius_m,
        "motor_peak_torque_nm": vehicle.front_motor.peak_torque_nm,
        "gear_ratio": vehicle.front_motor.gear_ratio,
        "eta_mps2": controller.smc.eta_mps2,
        "eta_traditional_per_s": controller.eta_traditional_per_s,
        "boundary_layer": controller.smc.boundary_layer,
        "gain_speed_floor_mps": controller.gain_speed_floor_mps,
        "window_start_s": scenario.window_start_s,
        "window_end_s": scenario.window_end_s,
        "us06_cycle_csv": str(scenario.cycle_csv) if scenario.cycle_csv else None,
    }


def run_summary(vehicle: VehicleParams, settings: RunSettings, controller: ControllerParams, trace) -> dict:
    """The metadata plus the summary figures of a trace (the same keys for `hil sim` and `hil run`)."""
    from hil.analysis.metrics import summarize

    summary = run_metadata(vehicle, settings, controller)
    surface = vehicle.surface(settings.surface_name)
    ideal = ideal_stopping_distance_m(settings.scenario.initial_speed_mps, vehicle.body, surface)
    summary.update(summarize(trace, slip_opt=summary["slip_opt"], ideal_stopping_distance_m=ideal))
    return summary
