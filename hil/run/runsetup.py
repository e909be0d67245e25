"""Shared CLI plumbing for the commands that run a scenario (`sim`, `run`, `plant`, `ecu`, `compare`)."""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

from controller.params import DEFAULT_CONTROLLER_FILE, LAWS, ControllerParams, load_controller
from hil.nodes.plant_side import RunSettings
from hil.wire.codec import load_dbc
from hil.errors import HilError
from plant.params import DEFAULT_VEHICLE_FILE, ParameterError, VehicleParams, load_vehicle
from plant.scenarios import ScenarioError, get_scenario, scenario_names
from plant.sensors import SlipNoise

SURFACES = ("dry", "wet", "snow", "ice")


@dataclass(frozen=True)
class RunSetup:
    vehicle: VehicleParams
    controller: ControllerParams
    settings: RunSettings
    db: object


def add_scenario_arguments(parser: argparse.ArgumentParser, *, with_controller: bool = True) -> None:
    parser.add_argument("scenario", help=f"scenario: {', '.join(scenario_names())}")
    if with_controller:
        parser.add_argument("--controller", default=None, choices=LAWS,
                            help="sliding-mode law (default: the controller file's, 'proposed')")
    parser.add_argument("--surface", default="dry", help=f"road surface: {', '.join(SURFACES)} (default dry)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the slip-feedback noise (default 1)")
    parser.add_argument("--disturbance", type=float, default=0.0, metavar="NM",
                        help="unknown constant torque on each axle in the plant, positive = driving [N m]")
    parser.add_argument("--no-noise", action="store_true", help="switch off the 5 %% slip-feedback noise")
    parser.add_argument("--vehicle", default=str(DEFAULT_VEHICLE_FILE), help="plant vehicle TOML")
    parser.add_argument("--controller-config", default=str(DEFAULT_CONTROLLER_FILE), help="controller TOML")
    parser.add_argument("--dbc", default=None, help="DBC file (default dbc/brake_hil.dbc)")


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--out", default=None, metavar="DIR", help="run folder (default runs/<kind>-<scenario>-...)")
    parser.add_argument("--no-report", action="store_true", help="skip the figures and report.md")
    parser.add_argument("--quiet", action="store_true", help="no progress line")


@dataclass(frozen=True)
class PlantSetup:
    vehicle: VehicleParams
    settings: RunSettings
    db: object


def load_plant_run(args: argparse.Namespace, law: str) -> PlantSetup:
    """DBC, scenario, vehicle and run settings from the CLI arguments; one-line errors for bad input."""
    from hil.wire.signals import control_period_from_dbc

    db = load_dbc(args.dbc)
    period = control_period_from_dbc(db)
    try:
        scenario = get_scenario(args.scenario)
        vehicle = load_vehicle(args.vehicle)
        vehicle.surface(args.surface)
    except (ScenarioError, ParameterError) as exc:
        raise HilError(str(exc)) from None
    settings = RunSettings(scenario, args.surface, law, args.seed, args.disturbance,
                           SlipNoise(enabled=not args.no_noise), period)
    return PlantSetup(vehicle, settings, db)


def load_run(args: argparse.Namespace, law: str | None = None) -> RunSetup:
    """Plant setup plus the controller parameters (the law from ``law``, ``--controller`` or the file)."""
    from hil.wire.signals import control_period_from_dbc

    db = load_dbc(args.dbc)
    try:
        controller = load_controller(control_period_from_dbc(db), args.surface, args.controller_config,
                                     law=law or getattr(args, "controller", None))
    except ParameterError as exc:
        raise HilError(str(exc)) from None
    plant = load_plant_run(args, controller.law)
    return RunSetup(plant.vehicle, controller, plant.settings, plant.db)


def default_out_dir(kind: str, settings: RunSettings) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{kind}-{settings.scenario.name}-{settings.law}-{settings.surface_name}-{stamp}"


def finish_run(out_dir: Path, summary: dict, *, report: bool) -> None:
    """Print the summary table and build the report (unless asked not to)."""
    from hil.analysis.report import build_report, format_summary_table

    print(format_summary_table(summary))
    if report:
        path = build_report(out_dir)
        print(f"report: {path}")
    print(f"run folder: {out_dir}")
