"""Run metadata: the summary keys that describe a run (the report reads them for titles and scaling)."""
from __future__ import annotations

import platform
from importlib import metadata as package_metadata

import numpy as np

from plant.tire import optimal_slip, peak_friction
from plant.equations import ideal_stopping_distance_m
from plant.road import ideal_stopping_distance_m as road_ideal_stopping_distance_m
from plant.road import parse_road


def versions() -> dict[str, str]:
    """The versions a run was made with (for the report header)."""
    found = {"python": platform.python_version()}
    for package in ("brake-hil", "python-can", "cantools", "numpy"):
        try:
            found[package] = package_metadata.version(package)
        except package_metadata.PackageNotFoundError:
            found[package] = "not installed"
    return found


def run_metadata(setup) -> dict:
    """The summary keys that describe a run (``setup``: a :class:`hil.run.config.RunSetup`)."""
    vehicle, settings, controller, config = setup.vehicle, setup.settings, setup.controller, setup.config
    road = parse_road(settings.surface_name, tuple(vehicle.surfaces))
    surface = vehicle.surface(road.first)   # a road of pieces: slip_opt and mu_peak of the first piece
    scenario = settings.scenario
    return {
        "scenario": scenario.name,
        "controller": controller.controller_name,
        "surface": settings.surface_name,
        "seed": settings.seed,
        "noise": settings.noise.enabled,
        "noise_relative_sigma": settings.noise.relative_sigma,
        "disturbance_nm": settings.disturbance_nm,
        "estimation": bool(getattr(settings, "estimation", False)),
        "control_period_s": settings.control_period_s,
        "dbc": str(getattr(setup.db, "path", None) or config.dbc_file or "brake_hil.dbc (packaged)"),
        "codec": config.codec,
        "secoc": config.secoc_state(setup.db),
        "versions": versions(),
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
        "us06_cycle_csv": str(scenario.cycle_csv) if scenario.cycle_csv and scenario.window_start_s is not None else None,
        "cycle_file": str(scenario.cycle_csv) if scenario.cycle_csv else None,
        "cycle_period_s": scenario.cycle_period_s,
        "repeat": scenario.repeat,
        "initial_soc": scenario.initial_soc,
    }


def run_summary(setup, trace) -> dict:
    """The metadata plus the summary figures of a trace (the same keys for `hil sim` and `hil run`)."""
    from hil.analysis.metrics import summarize

    summary = run_metadata(setup)
    scenario = setup.settings.scenario
    road = parse_road(setup.settings.surface_name, tuple(setup.vehicle.surfaces))
    slip_opt = summary["slip_opt"]
    if road.uniform:
        surface = setup.vehicle.surface(road.first)
        ideal = ideal_stopping_distance_m(scenario.initial_speed_mps, setup.vehicle.body, surface)
    else:   # each piece at its own tyre-curve peak; the stable region of the piece under the car
        ideal = road_ideal_stopping_distance_m(scenario.initial_speed_mps, setup.vehicle.body, road,
                                               setup.vehicle.surfaces)
        slip_opt = np.array([-optimal_slip(setup.vehicle.surface(road.surface_at(x))) for x in trace["distance_m"]])
    summary.update(summarize(trace, slip_opt=slip_opt, ideal_stopping_distance_m=ideal,
                             drive_cycle=scenario.cycle_csv is not None, locked_start=scenario.initial_slip <= -1.0,
                             estimation=bool(getattr(setup.settings, "estimation", False))))
    config = setup.config
    if _actuation_options(config):
        from hil.analysis.actuation import actuation_summary

        summary.update(actuators=config.actuators, lag_fill=config.lag_fill, mismatch=config.mismatch)
        summary.update(actuation_summary(trace, setup.vehicle.front_motor.gear_ratio))
    if not road.uniform:
        from hil.analysis.metrics import jump_recovery_s

        jumps = road.jumps_m(float(trace["distance_m"][-1]))
        summary["road_jumps_m"] = jumps
        summary["jump_recovery_s"] = jump_recovery_s(trace, slip_opt, jumps)
    return summary


def _actuation_options(config) -> bool:
    """The run has lagged actuators, lag fill or a model mismatch (the summary adds the actuation keys)."""
    return (getattr(config, "actuators", "ideal") != "ideal" or getattr(config, "lag_fill", False)
            or getattr(config, "mismatch", "none") != "none")


def trace_summary(setup):
    """A :class:`hil.analysis.streammetrics.TraceSummary` for ``setup``'s run: the streaming form of
    :func:`run_summary`'s metrics, split into the scenario's drive cycles."""
    from hil.analysis.streammetrics import TraceSummary

    scenario = setup.settings.scenario
    road = parse_road(setup.settings.surface_name, tuple(setup.vehicle.surfaces))
    surface = setup.vehicle.surface(road.first)
    if road.uniform:
        ideal = ideal_stopping_distance_m(scenario.initial_speed_mps, setup.vehicle.body, surface)
    else:   # as run_summary: each piece at its own peak; the stable region of the piece under the car
        ideal = road_ideal_stopping_distance_m(scenario.initial_speed_mps, setup.vehicle.body, road,
                                               setup.vehicle.surfaces)
    return TraceSummary(slip_opt=-optimal_slip(surface), ideal_stopping_distance_m=ideal,
                        drive_cycle=scenario.cycle_csv is not None, locked_start=scenario.initial_slip <= -1.0,
                        cycle_period_s=scenario.cycle_period_s, cycle_count=scenario.repeat, road=road,
                        estimation=bool(getattr(setup.settings, "estimation", False)),
                        actuation_gear_ratio=(setup.vehicle.front_motor.gear_ratio
                                              if _actuation_options(setup.config) else None))


def streamed_run_summary(setup, stream) -> dict:
    """:func:`run_summary` from a finished :class:`~hil.analysis.streammetrics.TraceSummary` (no trace
    in memory), with the per-cycle rows of a drive-cycle run."""
    summary = run_metadata(setup)
    result = stream.result()
    jumps = {key: result.pop(key) for key in ("road_jumps_m", "jump_recovery_s") if key in result}
    summary.update(result)
    config = setup.config
    if _actuation_options(config):   # the keys of run_summary, in its order
        summary.update(actuators=config.actuators, lag_fill=config.lag_fill, mismatch=config.mismatch)
        summary.update(stream.actuation())
    summary.update(jumps)
    if stream.cycle_period_s:
        summary["per_cycle"] = stream.per_cycle()
    return summary

