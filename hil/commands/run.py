"""`hil run SCENARIO`: the ECU and the plant on a bus, logged, with a run folder."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil.commands._node import add_bus_arguments, terminate_on_sigterm
from hil.commands._options import add_fault_arguments, OutDir, add_parser, add_run_arguments, finish_run, progress_line
from hil.errors import HilError


def register(subparsers) -> None:
    parser = add_parser(subparsers, "run", help="closed loop on a CAN bus: ECU and plant nodes, logged",
                        description="Start the brake ECU and the plant emulator on a bus (two OS processes on "
                                    "SocketCAN or udp_multicast; on python-can's in-process virtual bus one thread "
                                    "in lockstep, two threads in realtime), log the bus and write a run folder.")
    add_run_arguments(parser)
    add_bus_arguments(parser, default_clock=None)
    parser.add_argument("--bus-log", choices=("log", "gz", "none"), default=None,
                        help="the bus log: bus.log (candump -L), bus.log.gz (the same, gzip-compressed "
                             "by python-can) or none (frames counted, not written); default bus.log, and "
                             "bus.log.gz for the full drive cycles (us06-full, cycle)")
    parser.add_argument("--bus-log-rotate", type=float, default=None, metavar="MB",
                        help="rotate the bus log past MB megabytes of candump text (python-can's "
                             "SizedRotatingLogger: bus_<time>_#NNN.log[.gz] pieces, then bus.log[.gz])")
    parser.add_argument("--keep-node-traces", action="store_true",
                        help="keep the nodes' own traces (plant_trace.csv[.gz], ecu_trace.csv[.gz]) of a streamed "
                             "two-process or threads run: by default each is removed once trace.csv[.gz] holds "
                             "every row and column of it (its node columns: plant_tick, plant_wall_s, ..., "
                             "ecu_compute_us, ecu_fault_flags); a run that was interrupted keeps them")
    add_fault_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.run.busrun import run_on_bus
    from hil.run.config import RunConfig
    from hil.run.result import RunInterrupted
    from hil.wire.bus import check_available, dbc_is_fd, resolve_bus

    terminate_on_sigterm()
    config = RunConfig.from_args(args)
    setup = config.load()
    bus = resolve_bus(args.bus)
    check_available(bus, fd=dbc_is_fd(setup.db))
    clock = config.clock or ("lockstep" if bus.interface == "virtual" else "realtime")
    setup = type(setup)(config.replace(clock=clock), setup.vehicle, setup.controller, setup.settings, setup.db)
    out = OutDir(Path(args.out) if args.out else config.default_out_dir("run", setup.controller.controller_name), force=args.force)
    out.prepare()
    if bus.source == "default" and bus.interface == "virtual":
        print(f"hil: no vcan0 and no --bus: using python-can's virtual bus in this process, {clock}", file=sys.stderr)
    progress = progress_line(args.quiet)
    try:
        result = run_on_bus(setup, bus, clock, out.path, progress)
    except RunInterrupted as exc:
        progress.close()
        out.interrupted("the run was interrupted (SIGINT/SIGTERM); every log was flushed up to then")
        if exc.result is not None:
            exc.result.write(out.path)
        raise KeyboardInterrupt from None
    except HilError as exc:
        progress.close()
        log = out.path / (setup.config.bus_log_name or "bus.log")
        if log.is_file() and log.stat().st_size > 0:   # it ran: keep what it logged, marked as failed
            (out.path / "failed.txt").write_text(f"the run failed: {exc}\n")
        else:
            out.failed()
        raise
    except BaseException:
        progress.close()
        out.failed()
        raise
    progress.close()
    finish_run(result, out.path, report=not args.no_report)
    return 0
