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

import json
import os
import threading
import time
from pathlib import Path

from hil.errors import HilError
from hil.run.bussummary import bus_summary, merge_traces
from hil.run.config import RunSetup
from hil.run.logger import BusLogger
from hil.run.result import RunInterrupted, RunResult
from hil.run.runlog import read_node_trace, write_json
from hil.wire.bus import BusSpec, dbc_is_fd, open_bus
from hil.wire.signals import rig_messages

RUN_TIMEOUT_S = 3600.0   # a two-process run that has not finished after an hour is stuck


def run_on_bus(setup: RunSetup, bus: BusSpec, clock: str, out: Path, progress=None) -> RunResult:
    """Run ``setup`` on ``bus`` with ``clock`` ("lockstep"/"realtime"), writing node files into ``out``.

    Ctrl-C / SIGTERM: every loop stops, every log is flushed, and :class:`RunInterrupted` carries
    the result of what was logged so far (``summary["interrupted"] = True``).
    """
    out.mkdir(parents=True, exist_ok=True)
    if not bus.crosses_processes and clock == "lockstep":
        return run_single_thread(setup, bus, out, progress)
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
        plant_stats, ecu_stats = _read_json(out / "plant_stats.json"), _read_json(out / "ecu_stats.json")
        logger = BusLogger.replay(out / "bus.log", setup.db, notes)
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

    logger = BusLogger(None, out / "bus.log", setup.db, threaded=False, channel=bus.channel)
    plant, ecu = build_cores(setup, exact=False)
    started = time.perf_counter()
    interrupted = None
    try:
        trace = run_ticks(plant, ecu, on_frames=logger.on_frames,
                          on_tick=progress.update if progress is not None else None)
    except TicksInterrupted as exc:
        trace, interrupted = exc.trace, exc
    finally:
        logger.close()
    run = CoreRun(trace, plant, ecu, False, time.perf_counter() - started)
    plant_stats = {"ticks": len(run.trace["time_s"]), "finished": interrupted is None, **run.plant.stats()}
    ecu_stats = run.ecu.stats()
    write_json(out / "plant_stats.json", plant_stats)
    write_json(out / "ecu_stats.json", ecu_stats)
    if interrupted is not None and not len(trace["time_s"]):
        raise RunInterrupted(None)
    summary, timing = bus_summary(setup, bus=str(bus), clock="lockstep", time_scale=1.0, trace=run.trace,
                                  plant_stats=plant_stats, ecu_stats=ecu_stats, logger=logger,
                                  loop_wall_s=run.loop_wall_s, log_time_base="simulated")
    summary["loop"] = "single-thread"
    result = RunResult(run.trace, summary, timing)
    if interrupted is not None:
        summary["interrupted"] = True
        raise RunInterrupted(result)
    return result


def run_threads(setup: RunSetup, bus: BusSpec, out: Path, progress=None) -> RunResult:
    """Both nodes as realtime threads of this process on the virtual bus (plus the logger)."""
    from hil.nodes.ecu_node import EcuNode
    from hil.nodes.plant_node import PlantNode
    from hil.run.clock import RealtimeClock

    config = setup.config
    fd = dbc_is_fd(setup.db)
    log_bus, ecu_bus, plant_bus = open_bus(bus, fd=fd), open_bus(bus, fd=fd), open_bus(bus, fd=fd)
    logger = BusLogger(log_bus, out / "bus.log", setup.db, threaded=True)
    ecu = EcuNode(ecu_bus, setup.db, setup.controller, codec=config.make_codec(setup.db),
                  trace_path=out / "ecu_trace.csv")
    plant = PlantNode(plant_bus, setup.db, setup.vehicle, setup.settings, codec=config.make_codec(setup.db),
                      trace_path=out / "plant_trace.csv")
    period = setup.settings.control_period_s
    # nodes sharing one interpreter do not spin before their deadlines: the spinner holds the GIL
    ecu_clock = RealtimeClock(period, config.time_scale)
    plant_clock = RealtimeClock(period, config.time_scale)
    stop = threading.Event()
    errors: list[BaseException] = []

    def ecu_main():
        try:
            ecu.run(ecu_clock, stop, config.startup_timeout_s)
        except BaseException as exc:  # reported by the main thread
            errors.append(exc)
            stop.set()

    if progress is not None:
        plant.after_tick = lambda: progress.update(plant.core.time_s, plant.core.side.state.speed_mps,
                                                   plant.core.side.state.distance_m)
    # both nodes share one interpreter (and its GIL): on one CPU their hand-overs need no cross-CPU
    # wake-ups, which on a virtual machine cost more than the work itself
    affinity = _pin_to_one_cpu()
    started = time.perf_counter()
    thread = threading.Thread(target=ecu_main, name="EBCM", daemon=True)
    thread.start()
    try:
        plant.run(plant_clock, stop, config.startup_timeout_s)
        thread.join(timeout=10.0)
    finally:
        loop_wall_s = time.perf_counter() - started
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
    return _merged_result(setup, str(bus), "realtime", out, logger, loop_wall_s, plant_stats, ecu_stats, "threads")


def run_processes(setup: RunSetup, bus: BusSpec, clock: str, out: Path, progress=None) -> RunResult:
    """The ECU and the plant as two OS processes; this process logs the bus and supervises them."""
    from hil.run.supervise import NodeProcesses

    config = setup.config.replace(bus=str(bus), clock=clock)
    log_bus = open_bus(bus, fd=dbc_is_fd(setup.db))
    motion = setup.db.get_message_by_name(rig_messages(setup.db).message_of("VehicleSpeed"))
    logger = BusLogger(log_bus, out / "bus.log", setup.db, watch_id=motion.frame_id)

    def on_poll():
        frame = logger.watched
        if progress is not None and frame is not None and logger.first_timestamp is not None:
            speed = motion.decode(bytes(frame.data))["VehicleSpeed"]
            progress.update((frame.timestamp - logger.first_timestamp) * config.time_scale, speed, None)

    started = time.perf_counter()
    nodes = None
    try:
        nodes = NodeProcesses({kind: config.to_argv(kind, out) for kind in ("ecu", "plant")}, out)
        nodes.wait(RUN_TIMEOUT_S, on_poll)
    finally:
        if nodes is not None:
            nodes.stop()
        loop_wall_s = time.perf_counter() - started
        logger.close()
        log_bus.shutdown()
    plant_stats = _read_json(out / "plant_stats.json")
    ecu_stats = _read_json(out / "ecu_stats.json")
    return _merged_result(setup, str(bus), clock, out, logger, loop_wall_s, plant_stats, ecu_stats, "processes")


def _merged_result(setup, bus: str, clock: str, out: Path, logger, loop_wall_s: float, plant_stats: dict,
                   ecu_stats: dict, loop: str, notes: list[str] | None = None) -> RunResult:
    trace = merge_traces(read_node_trace(out / "plant_trace.csv", notes), read_node_trace(out / "ecu_trace.csv", notes),
                         clock)
    summary, timing = bus_summary(setup, bus=bus, clock=clock, time_scale=setup.config.time_scale, trace=trace,
                                  plant_stats=plant_stats, ecu_stats=ecu_stats, logger=logger,
                                  loop_wall_s=loop_wall_s, log_time_base="wall")
    summary["loop"] = loop
    return RunResult(trace, summary, timing)


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise HilError(f"{path}: missing (the node did not write its stats)")
    return json.loads(path.read_text())


def _pin_to_one_cpu():
    if not hasattr(os, "sched_getaffinity"):
        return None
    previous = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(previous)})
    return previous
