"""Plumbing shared by the node subcommands (`hil ecu`, `hil plant`): bus/clock options, signals."""
from __future__ import annotations

import argparse
import signal

from hil.errors import HilError


def add_node_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bus", default=None,
                        help="python-can bus: socketcan:vcan0, udp_multicast[:GROUP] (default: python-can config, "
                             "else vcan0)")
    parser.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime",
                        help="realtime: fixed-rate loop on the wall clock; lockstep: one tick per RIG_Sync frame")
    parser.add_argument("--time-scale", type=float, default=1.0, metavar="K",
                        help="realtime only: simulated time runs at K x wall time (default 1)")
    parser.add_argument("--startup-timeout", type=float, default=120.0, metavar="S",
                        help="seconds to wait for the other node at start-up")
    parser.add_argument("--out", default=None, metavar="DIR", help="folder for this node's trace and stats")


def check_time_scale(value: float) -> float:
    if not value > 0:
        raise HilError(f"--time-scale must be positive, got {value:g}")
    return value


def terminate_on_sigterm() -> None:
    """SIGTERM behaves like Ctrl-C: the loop stops, logs are flushed and closed."""
    def handler(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, handler)


def run_node(node, clock, out, stats_name: str, bus, startup_timeout_s: float) -> None:
    """Drive a node (lockstep without a clock, realtime with one) until it ends or is interrupted;
    then close its trace, write its stats and shut the bus down, whatever happened."""
    import json

    try:
        if clock is None:
            node.run_lockstep()
        else:
            node.run_realtime(clock, startup_timeout_s=startup_timeout_s)
    except KeyboardInterrupt:
        pass
    finally:
        node.close()
        if out:
            (out / stats_name).write_text(json.dumps(node.stats_dict(clock), indent=1) + "\n")
        bus.shutdown()
