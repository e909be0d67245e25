"""`hil run SCENARIO`: the ECU and the plant on a bus, logged, with a run folder."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil.commands._node import check_time_scale, terminate_on_sigterm
from hil.run.runsetup import add_run_arguments, default_out_dir, finish_run, load_run


def register(subparsers) -> None:
    parser = subparsers.add_parser("run", help="closed loop on a CAN bus: ECU and plant nodes, logged",
                                   description="Start the brake ECU and the plant emulator on a bus (two OS "
                                               "processes on SocketCAN or udp_multicast; threads on python-can's "
                                               "in-process virtual bus), log the bus and write a run folder.")
    add_run_arguments(parser)
    parser.add_argument("--bus", default=None,
                        help="socketcan:vcan0, virtual, udp_multicast[:GROUP] (default: python-can config, "
                             "else vcan0 if up, else virtual in one process, lockstep)")
    parser.add_argument("--clock", choices=("realtime", "lockstep"), default=None,
                        help="realtime (default on a real bus) or lockstep (default on the virtual fallback)")
    parser.add_argument("--time-scale", type=float, default=1.0, metavar="K",
                        help="realtime: simulated time runs at K x wall time; cycle times stretch by 1/K")
    parser.add_argument("--startup-timeout", type=float, default=120.0, metavar="S")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.wire.bus import resolve_bus
    from hil.run.progress import Progress
    from hil.run.runner import RigOptions, run_in_process, run_processes

    terminate_on_sigterm()
    setup = load_run(args)
    bus = resolve_bus(args.bus)
    clock = args.clock
    if clock is None:
        clock = "lockstep" if bus.source == "default" and bus.interface == "virtual" else "realtime"
    if bus.source == "default" and bus.interface == "virtual":
        print("hil: no vcan0 and no --bus: using python-can's virtual bus, both nodes in this process, "
              f"{clock}", file=sys.stderr)
    out_dir = Path(args.out) if args.out else default_out_dir("run", setup.settings)
    options = RigOptions(bus, clock, check_time_scale(args.time_scale), out_dir, args.startup_timeout)
    progress = Progress(sys.stderr, enabled=not args.quiet and sys.stderr.isatty())
    try:
        if bus.crosses_processes:
            summary = run_processes(setup, options, args, progress)
        else:
            summary = run_in_process(setup, options, progress)
    finally:
        progress.close()
    finish_run(out_dir, summary, report=not args.no_report)
    return 0
