"""`hil ecu`: the brake ECU (EBCM) as a process on the bus."""
from __future__ import annotations

import argparse
from pathlib import Path

from hil.commands._node import add_node_arguments, check_time_scale, run_node, terminate_on_sigterm


def register(subparsers) -> None:
    parser = subparsers.add_parser("ecu", help="run the brake ECU node on a bus",
                                   description="Read sensor frames, run the sliding-mode controller, publish "
                                               "motor and friction-brake torque frames (cycle times from the DBC).")
    add_node_arguments(parser)
    parser.add_argument("--controller", default=None, choices=("proposed", "traditional"))
    parser.add_argument("--surface", default="dry", help="road surface the controller assumes")
    parser.add_argument("--controller-config", default=None, help="controller TOML")
    parser.add_argument("--vehicle", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--dbc", default=None, help="DBC file")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from controller.params import DEFAULT_CONTROLLER_FILE, load_controller
    from hil.wire.bus import open_bus, resolve_bus
    from hil.run.clock import node_clock
    from hil.wire.codec import load_dbc
    from hil.nodes.ecu_node import EcuNode
    from hil.errors import HilError
    from hil.wire.signals import control_period_from_dbc
    from plant.params import ParameterError

    terminate_on_sigterm()
    scale = check_time_scale(args.time_scale)
    db = load_dbc(args.dbc)
    period = control_period_from_dbc(db)
    try:
        controller = load_controller(period, args.surface, args.controller_config or DEFAULT_CONTROLLER_FILE,
                                     law=args.controller)
    except ParameterError as exc:
        raise HilError(str(exc)) from None
    out = Path(args.out) if args.out else None
    if out:
        out.mkdir(parents=True, exist_ok=True)
    bus = open_bus(resolve_bus(args.bus))
    node = EcuNode(bus, db, controller, trace_path=out / "ecu_trace.csv" if out else None)
    clock = node_clock(period, scale) if args.clock == "realtime" else None
    run_node(node, clock, out, "ecu_stats.json", bus, args.startup_timeout)
    return 0
