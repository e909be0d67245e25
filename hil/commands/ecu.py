"""`hil ecu`: the brake ECU (EBCM) as a process on the bus."""
from __future__ import annotations

import argparse

from hil.commands._node import add_bus_arguments, serve_node
from hil.commands._options import (add_actuation_arguments, add_controller_argument, add_ecu_jit_argument,
                                   add_estimation_argument,
                                   add_fault_arguments, add_parser,
                                   add_surface_argument, add_trace_arguments, add_wire_arguments)


def register(subparsers) -> None:
    parser = add_parser(subparsers, "ecu", help="run the brake ECU node on a bus",
                        description="Read sensor frames, run the sliding-mode controller, publish motor and "
                                    "friction-brake torque frames (cycle times from the DBC). Ends on the plant's end of run: in "
                                    "lockstep its E2E-protected RunState=Stop for the last tick, in realtime its Stop "
                                    "followed by silence (a Stop alone ends nothing).")
    add_bus_arguments(parser)
    add_controller_argument(parser)
    add_surface_argument(parser, "the road surface the controller assumes (the paper's known mu; with --estimation on it estimates the road instead)")
    add_estimation_argument(parser)
    add_ecu_jit_argument(parser)
    add_actuation_arguments(parser, plant=False)
    parser.add_argument("--controller-config", default=None, metavar="TOML",
                        help="controller parameters (default: the packaged brake_ecu.toml)")
    parser.add_argument("--no-noise", action="store_true",
                        help="the plant's sensors are noise-free (as its --no-noise): the stuck-signal checks are off")
    add_wire_arguments(parser)
    parser.add_argument("--out", default=None, metavar="DIR", help="folder for this node's trace, stats and config")
    add_trace_arguments(parser)
    add_fault_arguments(parser)
    parser.add_argument("--force", action="store_true", help="overwrite this node's files in --out")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    return serve_node("ecu", args)
