"""What the node subcommands (`hil ecu`, `hil plant`) share: bus and clock options, and serving a node.

A by-hand pair (`hil ecu --bus X --out D` in one terminal, `hil plant SCENARIO --bus X --out D` in
another) writes each node's trace, stats and config into D; `hil report D` assembles the run folder.
"""
from __future__ import annotations

import argparse
import signal
from dataclasses import asdict
from pathlib import Path

from hil.errors import HilError

VIRTUAL_ALONE = ("a node alone on python-can's in-process 'virtual' bus cannot reach its peer in another process; "
                 "use --bus socketcan:vcan0 or --bus udp_multicast (in a network namespace), or `hil run` for both "
                 "nodes in one process")


def add_bus_arguments(parser: argparse.ArgumentParser, *, default_clock: str | None = "realtime") -> None:
    parser.add_argument("--bus", default=None, metavar="SPEC",
                        help="python-can bus: socketcan:vcan0, udp_multicast[:GROUP], virtual[:CHANNEL] (default: "
                             "python-can's config, else vcan0 if up, else virtual)")
    clock_default = ("realtime on a real bus, lockstep on virtual" if default_clock is None else default_clock)
    parser.add_argument("--clock", choices=("realtime", "lockstep"), default=default_clock,
                        help=f"realtime: fixed-rate loops on the wall clock; lockstep: one tick per RIG_Sync "
                             f"frame, as fast as the nodes go (default: {clock_default})")
    parser.add_argument("--time-scale", type=float, default=1.0, metavar="K",
                        help="realtime: simulated time runs at K x wall time, every cycle stretches by 1/K "
                             "(default 1 = true real time; K < 1 for slow hardware)")
    parser.add_argument("--startup-timeout", type=float, default=120.0, metavar="S",
                        help="seconds a node waits for its peer at start-up before it gives up (default 120)")


def terminate_on_sigterm() -> None:
    """SIGTERM behaves like Ctrl-C: the loop stops, logs are flushed and closed."""
    def handler(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, handler)


def node_out_dir(args, kind: str) -> Path | None:
    """The node's --out folder; it may hold the other node's files, not yet this node's (unless --force)."""
    if not args.out:
        return None
    out = Path(args.out)
    for parent in [out, *out.parents]:
        if parent.exists() and not parent.is_dir():
            raise HilError(f"--out {out}: {'exists and is not a directory' if parent == out else f'is under {parent}, which is a file'}")
    mine = [out / f"{kind}_{suffix}" for suffix in ("trace.csv", "stats.json", "config.json")]
    if any(path.exists() for path in mine) and not args.force:
        raise HilError(f"--out {out}: already holds a {kind} run (choose a new folder, or --force)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise HilError(f"--out {out}: cannot create it ({exc.strerror or exc})") from None
    return out


def serve_node(kind: str, args: argparse.Namespace) -> int:
    """Run one node (``kind`` "ecu" or "plant") on its bus until its run ends or it is interrupted.

    Its trace, stats and config go into --out (flushed and closed on every way out).
    """
    from hil.nodes.node import stderr_notice
    from hil.run.clock import node_clock
    from hil.run.config import RunConfig
    from hil.run.runlog import write_json
    from hil.wire.bus import check_available, open_bus, resolve_bus

    terminate_on_sigterm()
    config = RunConfig.from_args(args)
    bus_spec = resolve_bus(args.bus)
    if not bus_spec.crosses_processes:
        raise HilError(VIRTUAL_ALONE)
    check_available(bus_spec)
    db = config.load_dbc()
    if kind == "ecu":
        from hil.nodes.ecu_node import EcuNode

        controller = config.load_controller(db)
        period = controller.control_period_s
        out = node_out_dir(args, kind)
        bus = open_bus(bus_spec)
        node = EcuNode(bus, db, controller, codec=config.make_codec(db),
                       trace_path=out / "ecu_trace.csv" if out else None, notice=stderr_notice("ecu"))
    else:
        from hil.nodes.plant_node import PlantNode

        setup = config.load_plant(db)
        period = setup.settings.control_period_s
        out = node_out_dir(args, kind)
        bus = open_bus(bus_spec)
        node = PlantNode(bus, db, setup.vehicle, setup.settings, codec=config.make_codec(db),
                         trace_path=out / "plant_trace.csv" if out else None, notice=stderr_notice("plant"))
    clock_kind = config.clock or "realtime"
    clock = node_clock(period, config.time_scale) if clock_kind == "realtime" else None
    if out:
        write_json(out / f"{kind}_config.json", {**asdict(config), "bus": str(bus_spec), "clock": clock_kind})
    try:
        node.run(clock, startup_timeout_s=config.startup_timeout_s)
    except KeyboardInterrupt:
        pass
    finally:
        node.close()
        if out:
            write_json(out / f"{kind}_stats.json", node.stats_dict(clock))
        bus.shutdown()
    return 0 if kind == "ecu" or node.finished else 1
