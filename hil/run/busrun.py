"""`hil run`: the ECU and the plant on a bus, a logger beside them, and the run folder.

Three loops, one tick (:mod:`hil.nodes.tick`):

- **single-thread lockstep** (``--bus virtual --clock lockstep``, the default without vcan0): the
  plant and ECU cores are stepped by direct calls in this thread and their frames pass as
  ``(id, bytes)`` through the real codec; the logger writes every frame to ``bus.log`` stamped
  with simulated time. Bit for bit the same trace and summary as `hil sim --quantize`.
- **threads, realtime** (``--bus virtual --clock realtime``): python-can's virtual bus only links
  buses inside one process, so the two nodes and the logger run as threads of this process, on
  separate connections of one channel, on their own realtime clocks.
- **two processes** (SocketCAN, udp_multicast; lockstep or realtime): ``hil ecu`` and ``hil plant``
  as OS processes that die with this one; this process logs the bus and supervises them.
"""
from __future__ import annotations

import os

import cantools
import threading
import time
from pathlib import Path

from hil.errors import HilError
from hil.nodes.reaction import REACTION_FILE, reaction_points
from hil.nodes.trace import TRACE_COLUMNS, TraceLines, open_trace_file
from hil.run.bussummary import bus_summary, merge_traces
from hil.run.config import RunSetup
from hil.run.logger import BusLogger
from hil.run.result import RunInterrupted, RunResult
from hil.run.runlog import read_json_object, read_node_trace, write_json
from hil.run.steal import StealMeter
# imported before any loop starts: the end-of-run merge then allocates only its one chunk, and the
# summary table `hil run` prints after it costs no import (+1.6 MB of RSS after the loop otherwise)
from hil.analysis.report import format_summary_table  # noqa: F401
from hil.analysis.streammetrics import TraceSummary  # noqa: F401
from hil.run.metadata import trace_summary  # noqa: F401
from hil.run.tracestream import merged_node_columns, open_trace_stream, stream_merge
from hil.wire.bus import BusSpec, dbc_is_fd, open_bus
from hil.wire.signals import rig_messages

RUN_TIMEOUT_S = 3600.0   # a two-process run that has not finished after an hour is stuck
# a streamed bus run's trace: the trace columns, then the nodes' own (imported here, before any loop starts)
MERGED_COLUMNS = TRACE_COLUMNS + merged_node_columns()


def run_on_bus(setup: RunSetup, bus: BusSpec, clock: str, out: Path, progress=None) -> RunResult:
    """Run ``setup`` on ``bus`` with ``clock`` ("lockstep"/"realtime"), writing node files into ``out``.

    Ctrl-C / SIGTERM: every loop stops, every log is flushed, and :class:`RunInterrupted` carries
    the result of what was logged so far (``summary["interrupted"] = True``).
    """
    if setup.config.rt_priority and not (bus.crosses_processes and clock == "realtime"):
        raise HilError(f"--rt-priority {setup.config.rt_priority}: for the node processes of a realtime run "
                       "(--bus udp_multicast or socketcan:vcan0 --clock realtime), not for the lockstep or for "
                       "threads sharing one interpreter (--bus virtual)")
    if setup.config.idle_poll != "off" and not (bus.crosses_processes and clock == "realtime"):
        raise HilError(f"--idle-poll {setup.config.idle_poll}: for a realtime run over processes (--bus udp_multicast "
                       "or socketcan:vcan0 --clock realtime), not for the lockstep or for threads sharing one "
                       "interpreter (--bus virtual)")
    if setup.config.rt_priority:   # refused here, in one line, before the folder and the nodes (who check again)
        from hil.run.rtsched import check_rt_priority

        check_rt_priority(setup.config.rt_priority)
    out.mkdir(parents=True, exist_ok=True)
    if not bus.crosses_processes and clock == "lockstep":
        return run_single_thread(setup, bus, out, progress)
    node_faults = [fault for fault in setup.config.faults if fault.kind == "node"]
    if node_faults and not bus.crosses_processes:
        raise HilError(f"--fault {node_faults[0].text!r}: node faults run in the single-thread lockstep "
                       "(`hil run --bus virtual --clock lockstep`) or in realtime over processes")
    if node_faults:
        from hil.run.nodefaults import check_process_node_faults

        check_process_node_faults(node_faults, clock)
    loop = "processes" if bus.crosses_processes else "threads"
    try:
        if bus.crosses_processes:
            return run_processes(setup, bus, clock, out, progress)
        return run_threads(setup, bus, out, progress)
    except KeyboardInterrupt:
        raise RunInterrupted(_salvage(setup, str(bus), clock, out, loop)) from None


def _salvage(setup, bus: str, clock: str, out: Path, loop: str) -> RunResult | None:
    """The result of an interrupted threads/processes run from the node files flushed so far."""
    notes: list[str] = []
    try:
        plant_stats, ecu_stats = _read_json(out / "plant_stats.json"), _read_ecu_stats(out, setup.config)
        logger = BusLogger.replay(out / (setup.config.bus_log_name or "bus.log"), setup.db, notes)
        if logger is None:
            return None
        result = _merged_result(setup, bus, clock, out, logger, 0.0, plant_stats, ecu_stats, loop, notes)
    except (HilError, OSError, ValueError, IndexError):
        return None
    result.summary["interrupted"] = True
    return result


def run_single_thread(setup: RunSetup, bus: BusSpec, out: Path, progress=None) -> RunResult:
    """Both cores by direct calls in this thread; every frame to bus.log at simulated time."""
    from hil.nodes.tick import TicksInterrupted, run_ticks
    from hil.run.sim import CoreRun, build_cores

    logger = open_logger(setup, None, out, threaded=False, channel=bus.channel)
    link = None
    if setup.config.faults:
        from hil.run.faultrun import FaultPlan, build_faulty_cores

        plant, ecu, link = build_faulty_cores(setup, FaultPlan.of(setup.config.faults, setup.config.faults_seed))
    else:
        plant, ecu = build_cores(setup, exact=False)
    sink = open_trace_stream(setup, out) if setup.config.streamed else None
    started = time.perf_counter()
    interrupted = None
    try:
        trace = run_ticks(plant, ecu, on_frames=logger.on_frames,
                          on_tick=progress.update if progress is not None else None, sink=sink, link=link)
    except TicksInterrupted as exc:
        trace, interrupted = exc.trace, exc
    finally:
        logger.close()
        if sink is not None:
            sink.close()
    run = CoreRun(trace, plant, ecu, False, time.perf_counter() - started)
    ticks = sink.rows if sink is not None else len(run.trace["time_s"])
    plant_stats = {"ticks": ticks, "finished": interrupted is None, **run.plant.stats()}
    ecu_stats = run.ecu.stats()
    write_json(out / "plant_stats.json", plant_stats)
    write_json(out / "ecu_stats.json", ecu_stats)
    if interrupted is not None and not ticks:
        raise RunInterrupted(None)
    summary, timing = bus_summary(setup, bus=str(bus), clock="lockstep", time_scale=1.0, trace=run.trace,
                                  plant_stats=plant_stats, ecu_stats=ecu_stats, logger=logger,
                                  loop_wall_s=run.loop_wall_s, log_time_base="simulated",
                                  stream=None if sink is None else sink.summary)
    summary["loop"] = "single-thread"
    _log_summary(summary, logger)
    if link is not None:
        summary["faults"] = fault_summary(setup.config, link.layer.stats(), ecu_stats, plant_stats, setup)
        summary["faults"]["plant_frozen_ticks"] = getattr(link, "frozen_ticks", 0)
    if sink is not None:
        summary["trace_decimate"] = sink.decimate
        summary["trace_rows"] = sink.rows_written
    result = RunResult(run.trace, summary, timing, trace_file=None if sink is None else sink.path)
    if interrupted is not None:
        summary["interrupted"] = True
        raise RunInterrupted(result)
    return result


def run_threads(setup: RunSetup, bus: BusSpec, out: Path, progress=None) -> RunResult:
    """Both nodes as realtime threads of this process on the virtual bus (plus the logger)."""
    from hil.nodes.ecu_node import EcuNode
    from hil.nodes.plant_node import PlantNode
    from hil.run.clock import RealtimeClock
    from hil.run.faultrun import wrap_in_faults

    config = setup.config
    fd = dbc_is_fd(setup.db)
    log_bus, ecu_bus, plant_bus = open_bus(bus, fd=fd), open_bus(bus, fd=fd), open_bus(bus, fd=fd)
    ecu_bus = wrap_in_faults(ecu_bus, bus, config, setup.db)
    logger = open_logger(setup, log_bus, out, threaded=True)
    ecu = EcuNode(ecu_bus, setup.db, setup.controller, codec=config.make_codec(setup.db),
                  trace_path=out / config.node_trace_name("ecu"), trace_every=config.node_trace_every,
                  reaction_path=out / REACTION_FILE, compiled=config.ecu_jit)
    plant = PlantNode(plant_bus, setup.db, setup.vehicle, setup.settings, codec=config.make_codec(setup.db),
                      trace_path=out / config.node_trace_name("plant"), trace_every=config.node_trace_every)
    period = setup.settings.control_period_s
    # nodes sharing one interpreter do not spin before their deadlines: the spinner holds the GIL
    ecu_clock = RealtimeClock(period, config.time_scale)
    plant_clock = RealtimeClock(period, config.time_scale)
    stop = threading.Event()
    errors: list[BaseException] = []

    def ecu_main():
        try:
            ecu.run(ecu_clock, stop, config.startup_timeout_s)
            if not stop.is_set() and not plant.finished:
                raise HilError(f"EBCM left its loop early at tick {ecu.last_tick} while the plant was running "
                               f"({ecu.end_reason or 'no reason'})")
        except BaseException as exc:  # reported by the main thread
            errors.append(exc)
            stop.set()

    if progress is not None:
        plant.after_tick = lambda: progress.update(plant.core.time_s, plant.core.side.state.speed_mps,
                                                   plant.core.side.state.distance_m)
    # both nodes share one interpreter (and its GIL): on one CPU their hand-overs need no cross-CPU
    # wake-ups, which on a virtual machine cost more than the work itself
    affinity = _pin_to_one_cpu()
    started, steal = time.perf_counter(), StealMeter()
    thread = threading.Thread(target=ecu_main, name="EBCM", daemon=True)
    thread.start()
    try:
        plant.run(plant_clock, stop, config.startup_timeout_s)
        thread.join(timeout=10.0)
    finally:
        loop_wall_s, host_steal = time.perf_counter() - started, steal.stop()
        stop.set()
        thread.join(timeout=5.0)
        if affinity is not None:
            os.sched_setaffinity(0, affinity)
        plant.close()
        ecu.close()
        plant_stats, ecu_stats = plant.stats_dict(plant_clock), ecu.stats_dict(ecu_clock)
        write_json(out / "plant_stats.json", plant_stats)
        write_json(out / "ecu_stats.json", ecu_stats)
        logger.close()
        for connection in (ecu_bus, plant_bus, log_bus):
            connection.shutdown()
    if errors:
        raise errors[0]
    return _merged_result(setup, str(bus), "realtime", out, logger, loop_wall_s, plant_stats, ecu_stats, "threads",
                          finished=True, host_steal=host_steal)


def run_processes(setup: RunSetup, bus: BusSpec, clock: str, out: Path, progress=None) -> RunResult:
    """The ECU and the plant as two OS processes; this process logs the bus and supervises them."""
    from hil.run.supervise import NodeProcesses

    config = setup.config.replace(bus=str(bus), clock=clock)
    log_bus = open_bus(bus, fd=dbc_is_fd(setup.db))
    motion = setup.db.get_message_by_name(rig_messages(setup.db).message_of("VehicleSpeed"))
    logger = open_logger(setup, log_bus, out, watch_id=motion.frame_id)

    def on_poll():
        frame = logger.watched
        if progress is not None and frame is not None and logger.first_timestamp is not None:
            try:
                speed = motion.decode(bytes(frame.data))["VehicleSpeed"]
            except (cantools.database.DecodeError, ValueError, KeyError):   # a fuzzed frame on that ID
                return
            progress.update((frame.timestamp - logger.first_timestamp) * config.time_scale, speed, None)

    started, steal = time.perf_counter(), StealMeter()
    nodes = injector = pollers = None
    try:
        pin = {}
        if config.idle_poll != "off":   # CPUs that never halt (hil.run.idlepoll): the ECU's, or every one
            from hil.run.idlepoll import IdlePollers, polled_cpus

            pin, cpus = polled_cpus(config.idle_poll)
            pollers = IdlePollers(cpus)
        nodes = NodeProcesses({kind: config.to_argv(kind, out) for kind in ("ecu", "plant")}, out, pin)
        if any(fault.kind == "node" for fault in config.faults):
            from hil.run.nodefaults import POLL_S, ProcessNodeFaults

            injector = ProcessNodeFaults(config.faults, nodes, lambda n: (
                config.to_argv("ecu", out / f"ecu-restart-{n}"), out / f"ecu-restart-{n}"), config.time_scale)

            def on_poll_faults():
                injector.poll(logger.first_timestamp)
                on_poll()

            nodes.wait(RUN_TIMEOUT_S, on_poll_faults, lambda: POLL_S if injector.pending else 0.05)
        else:
            nodes.wait(RUN_TIMEOUT_S, on_poll)
    finally:
        if injector is not None:
            injector.release()
        if nodes is not None:
            nodes.stop()
        if pollers is not None:
            pollers.stop()
        loop_wall_s, host_steal = time.perf_counter() - started, steal.stop()
        logger.close()
        log_bus.shutdown()
    plant_stats = _read_json(out / "plant_stats.json")
    if injector is not None and (injector.killed_at_s is not None or injector.restarts):
        ecu_stats = _node_faulted_ecu(out, injector, config.node_trace_name("ecu"))
    else:
        ecu_stats = _read_ecu_stats(out, config)
    if injector is not None:   # what the runner did to each process (a freeze alone included)
        plant_stats["node_faults"] = injector.summary("plant")
        ecu_stats.setdefault("node_faults", injector.summary("ecu"))
    if "end_reason" in ecu_stats and not ecu_stats["end_reason"]:
        raise HilError(f"ecu process left its loop early (after tick {ecu_stats.get('last_tick')}) without the "
                       "plant's end of run")
    return _merged_result(setup, str(bus), clock, out, logger, loop_wall_s, plant_stats, ecu_stats, "processes",
                          finished=True, host_steal=host_steal)


def _node_faulted_ecu(out: Path, injector, trace_name: str) -> dict:
    """The ECU's stats after a kill or restart of its process: the last instance's (a killed one writes none),
    with the node-fault events; the restarted instances' traces (``trace_name``: ecu_trace.csv or .csv.gz) are
    appended to the first one's."""
    last = out / f"ecu-restart-{injector.restarts}" if injector.restarts else out
    stats = _read_json(last / "ecu_stats.json") if injector.killed_at_s is None else {}
    for n in range(1, injector.restarts + 1):
        _append_trace(out / trace_name, out / f"ecu-restart-{n}" / trace_name)
    # the reaction of every instance on the run's time base (a restarted one's clock starts at its start): the
    # killed ones' points from their files (flushed point by point), the last one's from its stats
    started = [0.0] + [event["at_s"] for event in injector.events if event["action"] == "started"]
    folders = [out] + [out / f"ecu-restart-{n}" for n in range(1, injector.restarts + 1)]
    points = []
    for folder, shift_s in zip(folders, started):
        record = stats["reaction"] if folder == last and stats.get("reaction") else {"file": REACTION_FILE}
        points += [[round(p[0] + shift_s, 6), *p[1:]] for p in reaction_points(record, folder)]
    if points:
        record = stats.get("reaction") or {"count": len(points), "truncated": False}
        end_s = record["end_s"] + started[-1] if "end_s" in record else injector.killed_at_s
        stats["reaction"] = {**{key: value for key, value in record.items() if key != "file"}, "points": points,
                             "count": len(points), "end_s": end_s}
    if injector.killed_at_s is not None:
        stats["end_reason"] = f"killed by a node fault at t = {injector.killed_at_s:.3f} s"
        stats["ecu_exit_s"] = injector.killed_at_s
    stats["restarts"] = injector.restarts
    stats["node_faults"] = injector.summary()
    return stats


def _append_trace(into: Path, path: Path) -> None:
    """Append the rows of a restarted node's trace to the first one's (whose last row, or gzip stream, a SIGKILL
    may have cut); a .gz trace stays one gzip file."""
    if not path.is_file():
        return
    text = _read_cut_text(into) if into.is_file() else ""
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]   # the row the kill cut short
    rows = _read_cut_text(path).split("\n", 1)
    with open_trace_file(into, "w") as handle:
        handle.write((text or rows[0] + "\n") + (rows[1] if len(rows) > 1 else ""))


def _read_cut_text(path: Path) -> str:
    """A trace's text; of a .gz one, what its stream holds up to where a kill may have cut it."""
    return "".join(TraceLines(path))


def open_logger(setup, bus, out: Path, **kwargs) -> BusLogger:
    """The run's bus logger: bus.log, bus.log.gz or no file (--bus-log), rotated by size (--bus-log-rotate)."""
    config = setup.config
    name = config.bus_log_name
    rotate = int(config.bus_log_rotate_mb * 1e6) if config.bus_log_rotate_mb else 0
    return BusLogger(bus, out / name if name else None, setup.db, rotate_bytes=rotate, **kwargs)


def _log_summary(summary: dict, logger: BusLogger) -> None:
    summary["bus_log"] = logger.path.name if logger.path is not None else None
    summary["bus_log_pieces"] = logger.pieces()


def _merged_result(setup, bus: str, clock: str, out: Path, logger, loop_wall_s: float, plant_stats: dict,
                   ecu_stats: dict, loop: str, notes: list[str] | None = None, *, finished: bool = False,
                   host_steal: dict | None = None) -> RunResult:
    """The run's result from the node traces and stats. ``finished``: the run ended as it should (not a
    salvage); then, in a streamed run, the run folder is written and the node traces whose every row and
    column the merged trace holds are removed (unless --keep-node-traces): see :func:`_remove_node_traces`.
    ``host_steal``: the hypervisor's steal time over the loop (:class:`hil.run.steal.StealMeter`), None: unknown."""
    sink = None
    config = setup.config
    if not config.faults:   # the ECU's reaction record (its points: ecu_reaction.csv) is for the fault summary only
        ecu_stats.pop("reaction", None)
    plant_trace, ecu_trace = out / config.node_trace_name("plant"), out / config.node_trace_name("ecu")
    if config.streamed:   # row by row into trace.csv and the streaming summary: fixed memory
        # the nodes kept every K-th tick already (--trace-decimate): the merge writes each row it makes;
        # the nodes' own columns (ticks, wall times, compute time, fault flags) come after the trace columns
        sink = open_trace_stream(setup, out, decimate=1, columns=MERGED_COLUMNS)
        merge_notes = [] if notes is None else notes
        try:
            merged = stream_merge(plant_trace, ecu_trace, clock, sink, merge_notes)
        finally:
            sink.close()
        trace = None
    else:
        trace = merge_traces(read_node_trace(plant_trace, notes), read_node_trace(ecu_trace, notes), clock)
    summary, timing = bus_summary(setup, bus=bus, clock=clock, time_scale=setup.config.time_scale, trace=trace,
                                  plant_stats=plant_stats, ecu_stats=ecu_stats, logger=logger,
                                  loop_wall_s=loop_wall_s, log_time_base="wall",
                                  stream=None if sink is None else sink.summary)
    summary["loop"] = loop
    if "scheduling" in ecu_stats or "scheduling" in plant_stats:   # the node processes' (hil.run.rtsched)
        summary["scheduling"] = {kind: stats.get("scheduling") for kind, stats in (("ecu", ecu_stats),
                                                                                     ("plant", plant_stats))}
        summary["scheduling"]["runner"] = {"policy": "SCHED_FIFO" if os.sched_getscheduler(0) == os.SCHED_FIFO
                                           else "SCHED_OTHER"}   # this process and its logger thread
    if "interpreter" in ecu_stats or "interpreter" in plant_stats:   # the node processes' (hil.run.interpreter)
        summary["interpreter"] = {kind: stats.get("interpreter") for kind, stats in (("ecu", ecu_stats),
                                                                                      ("plant", plant_stats))}
    if setup.config.idle_poll != "off":   # hil.run.idlepoll: the CPUs a SCHED_IDLE loop kept from halting
        from hil.run.idlepoll import polled_cpus

        pin, cpus = polled_cpus(setup.config.idle_poll)
        summary["idle_poll"] = {"mode": setup.config.idle_poll, "polled_cpus": cpus, "ecu_cpu": pin.get("ecu"),
                                "policy": "SCHED_IDLE"}
    if host_steal is not None:   # the host's share of the run's CPU time (hil.run.steal)
        summary["host_steal"] = host_steal
    summary["ecu_end"] = ecu_stats.get("end_reason")
    if setup.config.faults:
        summary["faults"] = fault_summary(setup.config, ecu_stats.get("faults") or {}, ecu_stats, plant_stats,
                                          setup, out)
    _log_summary(summary, logger)
    if sink is not None:
        summary["trace_decimate"] = config.node_trace_every
        summary["trace_rows"] = sink.rows_written
        # two processes: the summary's trace metrics come from the rows the nodes kept
        summary["trace_metrics_every"] = config.node_trace_every
        result = RunResult(None, summary, timing, trace_file=sink.path)
        if finished:
            _remove_node_traces(result, out, plant_trace, ecu_trace, merged, merge_notes, config.keep_node_traces)
        return result
    return RunResult(trace, summary, timing)


def _remove_node_traces(result: RunResult, out: Path, plant_trace: Path, ecu_trace: Path, merged: dict,
                        notes: list[str], keep: bool) -> None:
    """The node traces are working files of a streamed run: once the merge has put every row and column of
    one into trace.csv[.gz] (every plant row always; every ECU row when each was joined to a plant row, as in
    lockstep; nothing when a row was cut short), the run folder is written and that node trace removed.
    ``summary["node_traces_removed"]`` names them. ``keep`` (--keep-node-traces): none is removed."""
    removable = []
    if not keep and not notes and merged["rows"]:
        removable.append(plant_trace)
        if merged["ecu_rows"] == merged["ecu_rows_joined"]:
            removable.append(ecu_trace)
    result.summary["node_traces_removed"] = [path.name for path in removable]
    if removable:
        result.write(out)   # the run folder is whole before its working files go
        for path in removable:
            path.unlink(missing_ok=True)


def fault_summary(config, layer_stats: dict, ecu_stats: dict, plant_stats: dict, setup=None,
                  out: Path | None = None) -> dict:
    """What the fault layer did, beside what the receivers counted (summary["faults"]); with ``setup``, the
    ECU's reaction as intervals (safe state, fault flags, mode: :func:`hil.nodes.reaction.reaction_intervals`;
    an ECU node's points are in ``out``/ecu_reaction.csv)."""
    def receivers(stats: dict) -> dict:
        return {name: {key: value for key, value in entry.items()
                       if key in ("received", "rejected_crc", "repeated", "malformed", "wrong_sequence", "resync",
                                  "counter_jumps", "lost_frames", "implausible", "stale_events") and value}
                for name, entry in stats.get("receive", {}).get("messages", {}).items()}
    return {
        "specs": [fault.text for fault in config.faults],
        "seed": config.faults_seed,
        "inserted": layer_stats.get("counts", {}),
        "held_at_end": layer_stats.get("held_at_end", 0),
        "ecu_received": receivers(ecu_stats),
        "ecu_unknown_ids": ecu_stats.get("receive", {}).get("unknown_ids", 0),
        "ecu_implausible": ecu_stats.get("implausible", {}),
        "ecu_requalified": ecu_stats.get("requalified", {}),
        "plant_received": receivers(plant_stats),
        "ecu_exit_s": ecu_stats.get("ecu_exit_s"),
        "ecu_restarts": ecu_stats.get("restarts", 0),
        "ecu_frozen_ticks": ecu_stats.get("frozen_ticks", 0),
        "ecu_process": ecu_stats.get("node_faults"),
        "plant_process": plant_stats.get("node_faults"),
        "ecu_reaction": _reaction(ecu_stats, setup, out),
    }


def _reaction(ecu_stats: dict, setup, out: Path | None) -> dict | None:
    from hil.nodes.reaction import FLAG_NAMES, reaction_intervals, reaction_points
    from hil.wire.protocol import ProtocolConstants

    if setup is None or not ecu_stats.get("reaction"):
        return None
    protocol = ProtocolConstants.from_dbc(setup.db)
    bits = dict(zip(FLAG_NAMES, (protocol.fault_input_stale, protocol.fault_crc_error, protocol.fault_counter_jump,
                                 protocol.fault_input_out_of_range)))
    record = ecu_stats["reaction"]
    if "file" in record:   # the ECU node's ecu_reaction.csv, in the run folder
        record = {**record, "points": reaction_points(record, out) if out is not None else []}
    return reaction_intervals(record, bits, setup.settings.control_period_s)


def _read_json(path: Path, skip: tuple[str, ...] = ()) -> dict:
    if not path.is_file():
        raise HilError(f"{path}: missing (the node did not write its stats)")
    return read_json_object(path, skip)


def _read_ecu_stats(out: Path, config) -> dict:
    """ecu_stats.json; without faults its reaction record (read by the fault summary alone; the points
    themselves are in ecu_reaction.csv) is stepped over, not parsed."""
    return _read_json(out / "ecu_stats.json", () if config.faults else ("reaction",))


def _pin_to_one_cpu():
    if not hasattr(os, "sched_getaffinity"):
        return None
    previous = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(previous)})
    return previous
