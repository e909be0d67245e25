"""What the node subcommands (`hil ecu`, `hil plant`) share: bus and clock options, and serving a node.

A by-hand pair (`hil ecu --bus X --out D` in one terminal, `hil plant SCENARIO --bus X --out D` in
another) writes each node's trace, stats and config into D; `hil report D` assembles the run folder.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
from dataclasses import asdict
from pathlib import Path

from hil.commands._options import refuse_file_in_path
from hil.errors import HilError
from hil.run.interpreter import describe as describe_interpreter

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
    parser.add_argument("--rt-priority", type=int, default=None, metavar="N",
                        help="realtime: the node process%s at SCHED_FIFO priority N (1..99) with its memory "
                             "locked, as on a HIL target's RT OS; needs root or CAP_SYS_NICE (default: off)"
                             % ("es (ECU, plant; not the logger; --bus udp_multicast or socketcan)"
                                if default_clock is None else ""))
    if default_clock is None:   # hil run: the runner owns the machine's CPUs for the run
        parser.add_argument("--idle-poll", nargs="?", const="ecu", choices=("off", "ecu", "all"), default=None,
                            help="realtime over processes: CPUs that never halt while the run lasts (a SCHED_IDLE busy "
                                 "loop, as the kernel's idle=poll; on a VM a sleeping node's core then stays its own): "
                                 "ecu (the default of the bare option) pins the ECU to one CPU and polls that one; all "
                                 "polls every CPU (the VM then reads 100 %% busy); default: off")
    else:   # a node by hand: its own CPU
        parser.add_argument("--idle-poll", nargs="?", const=-1, type=int, default=None, metavar="CPU",
                            dest="node_idle_poll",
                            help="realtime: this node pinned to CPU (default of the bare option: the last CPU it may "
                                 "run on), and a SCHED_IDLE busy loop there while its loop runs, so that CPU never "
                                 "halts (as the kernel's idle=poll); default: off")


class Interrupts:
    """SIGTERM and SIGINT behave like Ctrl-C: the loop stops, logs are flushed and closed.

    Once the flush has begun (:meth:`defer`), a further signal is only recorded (``received``), so it
    cannot cut a log file short half-way through writing it (a node that ends on the plant's Stop and
    gets its parent's death signal a moment later, say).
    """

    def __init__(self) -> None:
        self.received = False
        self._deferred = False
        signal.signal(signal.SIGTERM, self._handler)
        signal.signal(signal.SIGINT, self._handler)

    def _handler(self, signum, frame) -> None:
        self.received = True
        if not self._deferred:
            raise KeyboardInterrupt

    def defer(self) -> None:
        self._deferred = True


def terminate_on_sigterm() -> Interrupts:
    """Install :class:`Interrupts` for this process."""
    return Interrupts()


NODE_FILES = ("trace.csv", "trace.csv.gz", "stats.json", "config.json", "reaction.csv")   # <kind>_<file> in --out
# what `hil report` assembles from a by-hand pair: a new run of a node into the folder makes them stale
ASSEMBLED_FILES = ("trace.csv", "trace.csv.gz", "summary.json", "timing.json", "report.md", "interrupted.txt", "failed.txt", "*.png")


class NodeOutDir:
    """A node's --out folder: it may hold the other node's files (and the user's bus.log), not yet this
    node's (unless --force). Checked before the bus opens; removed again if this node created it and
    fails before its run starts."""

    def __init__(self, args, kind: str):
        self.kind = kind
        self.path = Path(args.out) if args.out else None
        self.force = bool(getattr(args, "force", False))
        self.created_root: Path | None = None

    def prepare(self) -> Path | None:
        out = self.path
        if out is None:
            return None
        refuse_file_in_path(out)
        mine = [out / f"{self.kind}_{suffix}" for suffix in NODE_FILES]
        if any(path.exists() for path in mine) and not self.force:
            raise HilError(f"--out {out}: already holds a {self.kind} run (choose a new folder, or --force)")
        if out.is_dir() and self.force:
            try:
                for path in mine + [item for pattern in ASSEMBLED_FILES for item in out.glob(pattern)]:
                    if path.is_file():
                        path.unlink()
            except OSError as exc:
                raise HilError(f"--out {out}: cannot clear the earlier {self.kind} run ({exc.strerror or exc})") \
                    from None
        if not out.exists():
            self.created_root = next(parent for parent in reversed([out, *out.parents]) if not parent.exists())
        try:
            out.mkdir(parents=True, exist_ok=True)
            probe = out / f".hil-{self.kind}-write-test"
            probe.write_text("")
            probe.unlink()
        except OSError as exc:
            self.failed()
            raise HilError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None
        return out

    def failed(self) -> None:
        """Before the run started: remove the folders this node created (only if nothing else is in them)."""
        root = self.created_root
        if root is None or self.path is None:
            return
        for folder in [self.path, *self.path.parents]:
            for path in [folder / f"{self.kind}_{suffix}" for suffix in NODE_FILES] if folder == self.path else []:
                path.unlink(missing_ok=True)
            try:
                folder.rmdir()
            except OSError:
                break   # not empty (the peer's files) or gone: keep it
            if folder == root:
                break
        self.created_root = None


def node_out_dir(args, kind: str) -> Path | None:
    """The node's --out folder, checked and created (see :class:`NodeOutDir`)."""
    return NodeOutDir(args, kind).prepare()


def _config_record(config, bus_spec, clock_kind: str) -> dict:
    """``<kind>_config.json``: the RunConfig fields (files as absolute paths, so `hil report` finds them
    from any folder), the bus and the clock."""
    record = asdict(config)
    for key in ("vehicle_file", "controller_file", "dbc_file", "key_file"):   # key_file: the path, never the key
        if record.get(key):
            record[key] = str(Path(record[key]).resolve())
    record.update(bus=str(bus_spec), clock=clock_kind)
    return record


def serve_node(kind: str, args: argparse.Namespace) -> int:
    """Run one node (``kind`` "ecu" or "plant") on its bus until its run ends or it is interrupted.

    Its trace, stats and config go into --out (flushed and closed on every way out); an interrupted
    node also marks the folder with ``interrupted.txt``. At a terminal the plant shows a progress
    line (simulated t, V, distance) once the ECU is there.
    """
    from hil.nodes.node import stderr_notice
    from hil.run.clock import node_clock
    from hil.run.config import RunConfig
    from hil.run.progress import Progress
    from hil.run.runlog import write_json
    from hil.wire.bus import check_available, dbc_is_fd, open_bus, resolve_bus

    interrupts = terminate_on_sigterm()
    config = RunConfig.from_args(args)
    bus_spec = resolve_bus(args.bus)
    if not bus_spec.crosses_processes:
        raise HilError(VIRTUAL_ALONE)
    db = config.load_dbc()
    check_available(bus_spec, fd=dbc_is_fd(db))
    if kind == "ecu":
        controller = config.load_controller(db)
        period = controller.control_period_s
    else:
        setup = config.load_plant(db)
        period = setup.settings.control_period_s
    notice = stderr_notice(kind)
    clock_kind = config.clock or "realtime"
    scheduling = {"policy": "SCHED_OTHER"}
    if config.rt_priority:   # checked before the run folder (a refusal leaves nothing behind), raised at the loop
        from hil.run.rtsched import apply_rt_priority, check_rt_priority

        check_rt_priority(config.rt_priority)
    poll_cpu = None
    if getattr(args, "node_idle_poll", None) is not None:   # hil.run.idlepoll: checked before the run folder too
        from hil.run.idlepoll import LOCKSTEP_REFUSAL, IdlePollers, node_cpu

        if clock_kind != "realtime":
            raise HilError(LOCKSTEP_REFUSAL)
        poll_cpu = node_cpu(args.node_idle_poll)
    out_dir = NodeOutDir(args, kind)
    out = out_dir.prepare()
    progress = None
    try:
        bus = open_bus(bus_spec, fd=dbc_is_fd(db))
        try:
            if kind == "ecu":
                from hil.nodes.ecu_node import EcuNode
                from hil.nodes.reaction import REACTION_FILE
                from hil.run.faultrun import wrap_in_faults

                bus = wrap_in_faults(bus, bus_spec, config, db)
                node = EcuNode(bus, db, controller, codec=config.make_codec(db),
                               trace_path=out / config.node_trace_name("ecu") if out else None, notice=notice,
                               trace_every=config.node_trace_every,
                               reaction_path=out / REACTION_FILE if out else None, compiled=config.ecu_jit)
            else:
                from hil.nodes.plant_node import PlantNode

                node = PlantNode(bus, db, setup.vehicle, setup.settings, codec=config.make_codec(db),
                                 trace_path=out / config.node_trace_name("plant") if out else None, notice=notice,
                                 trace_every=config.node_trace_every)
        except BaseException:
            bus.shutdown()
            raise
    except BaseException:
        out_dir.failed()
        raise
    clock = None
    if kind == "plant":
        progress = Progress(sys.stderr, enabled=sys.stderr.isatty())
        side = node.core.side   # its state is a new object every step
        node.after_tick = lambda: progress.update(side.time_s, side.state.speed_mps, side.state.distance_m)
    interrupted = False
    pollers = None
    try:
        if out:
            record = _config_record(config, bus_spec, clock_kind)
            if getattr(args, "external_ecu", False):
                record["external_ecu"] = True   # hil report: the plant's files are the whole run
            write_json(out / f"{kind}_config.json", record)
        if config.rt_priority:   # mlockall faults every page in: tens of ms, before the clock starts
            scheduling = apply_rt_priority(config.rt_priority)
        if poll_cpu is not None:   # this node on its CPU, and that CPU kept from halting while the loop runs
            os.sched_setaffinity(0, {poll_cpu})
            pollers = IdlePollers([poll_cpu])
        # the clock starts here, as the loop does: a tick is not late by the start-up's files (or the lock)
        clock = node_clock(period, config.time_scale) if clock_kind == "realtime" else None
        node.run(clock, startup_timeout_s=config.startup_timeout_s)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        interrupts.defer()   # from here on a signal cannot cut the flush short
        interrupted = interrupted or interrupts.received
        if pollers is not None:
            pollers.stop()
        if progress is not None:
            progress.close()
        node.close()
        if out:
            stats = {**node.stats_dict(clock), "scheduling": scheduling, "cpus": sorted(os.sched_getaffinity(0)),
                     "interpreter": describe_interpreter()}
            if poll_cpu is not None:   # the node polled its own CPU (by hand; under `hil run` the runner does)
                stats["idle_poll"] = {"cpu": poll_cpu, "policy": "SCHED_IDLE"}
            write_json(out / f"{kind}_stats.json", stats)
            if interrupted:
                _mark_interrupted(out, kind, node)
        bus.shutdown()
    interrupted = interrupted or interrupts.received
    if out and kind == "plant":
        ended = "interrupted" if interrupted else ("finished" if node.finished else "stopped")
        notice(f"{ended} at t = {node.core.time_s:.2f} s after {node.ticks} ticks; node files in {out} "
               + ("(`hil report " + str(out) + "`)" if getattr(args, "external_ecu", False)
                  else f"(`hil report {out}` once the ECU has stopped)"))
    if interrupted:
        raise KeyboardInterrupt   # every log is flushed; the CLI exits 130 like any interrupted command
    return 0 if kind == "ecu" or node.finished else 1


def _mark_interrupted(out: Path, kind: str, node) -> None:
    """``interrupted.txt``: which node was stopped by SIGINT/SIGTERM, after how many ticks (appended)."""
    ticks = getattr(node, "ticks", getattr(getattr(node, "core", None), "ticks", None))
    detail = f" after {ticks} ticks" if ticks is not None else ""
    with open(out / "interrupted.txt", "a") as handle:
        handle.write(f"the {kind} node was interrupted (SIGINT/SIGTERM){detail}; its logs were flushed up to then\n")
