"""`hil plant SCENARIO`: the plant emulator as a process on the bus."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from hil.commands._node import add_node_arguments, check_time_scale, terminate_on_sigterm
from hil.runsetup import add_scenario_arguments


def register(subparsers) -> None:
    parser = subparsers.add_parser("plant", help="run the plant-emulator node on a bus",
                                   description="Integrate the vehicle model, publish sensor frames at their DBC "
                                               "cycle times and apply the ECU's command frames.")
    add_scenario_arguments(parser, with_controller=False)
    add_node_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.bus import open_bus, resolve_bus
    from hil.clock import RealtimeClock
    from hil.codec import load_dbc
    from hil.errors import HilError
    from hil.plant_node import PlantNode
    from hil.plant_side import RunSettings
    from hil.sim import control_period_from_dbc
    from plant.params import ParameterError, load_vehicle
    from plant.scenarios import ScenarioError, get_scenario
    from plant.sensors import SlipNoise

    terminate_on_sigterm()
    scale = check_time_scale(args.time_scale)
    db = load_dbc(args.dbc)
    period = control_period_from_dbc(db)
    try:
        scenario = get_scenario(args.scenario)
        vehicle = load_vehicle(args.vehicle)
        vehicle.surface(args.surface)
    except (ScenarioError, ParameterError) as exc:
        raise HilError(str(exc)) from None
    settings = RunSettings(scenario, args.surface, "-", args.seed, args.disturbance,
                           SlipNoise(enabled=not args.no_noise), period)
    out = Path(args.out) if args.out else None
    if out:
        out.mkdir(parents=True, exist_ok=True)
    bus = open_bus(resolve_bus(args.bus))
    node = PlantNode(bus, db, vehicle, settings, trace_path=out / "plant_trace.csv" if out else None)
    clock = RealtimeClock(period, scale) if args.clock == "realtime" else None
    try:
        if clock is None:
            node.run_lockstep()
        else:
            node.run_realtime(clock, startup_timeout_s=args.startup_timeout)
    except KeyboardInterrupt:
        pass
    finally:
        node.close()
        if out:
            (out / "plant_stats.json").write_text(json.dumps(node.stats_dict(clock), indent=1) + "\n")
        bus.shutdown()
    return 0 if node.stats.finished else 1
