"""`hil plant SCENARIO`: the plant emulator as a process on the bus."""
from __future__ import annotations

import argparse
from pathlib import Path

from hil.commands._node import add_node_arguments, check_time_scale, run_node, terminate_on_sigterm
from hil.run.runsetup import add_scenario_arguments


def register(subparsers) -> None:
    parser = subparsers.add_parser("plant", help="run the plant-emulator node on a bus",
                                   description="Integrate the vehicle model, publish sensor frames at their DBC "
                                               "cycle times and apply the ECU's command frames.")
    add_scenario_arguments(parser, with_controller=False)
    add_node_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.wire.bus import open_bus, resolve_bus
    from hil.run.clock import node_clock
    from hil.nodes.plant_node import PlantNode
    from hil.run.runsetup import load_plant_run

    terminate_on_sigterm()
    scale = check_time_scale(args.time_scale)
    setup = load_plant_run(args, law="-")
    out = Path(args.out) if args.out else None
    if out:
        out.mkdir(parents=True, exist_ok=True)
    bus = open_bus(resolve_bus(args.bus))
    node = PlantNode(bus, setup.db, setup.vehicle, setup.settings,
                     trace_path=out / "plant_trace.csv" if out else None)
    clock = node_clock(setup.settings.control_period_s, scale) if args.clock == "realtime" else None
    run_node(node, clock, out, "plant_stats.json", bus, args.startup_timeout)
    return 0 if node.stats.finished else 1
