"""`hil run`: the ECU and the plant on a bus, a logger beside them, and the run folder.

Across processes (SocketCAN, udp_multicast) the ECU and the plant are separate OS processes
(``python -m hil ecu`` / ``python -m hil plant``) and this process logs the bus. python-can's
``virtual`` bus only connects buses inside one process, so there the two nodes and the logger
run as threads of this process, on separate bus connections of the same channel.

The run folder gets ``bus.log`` (candump -L format, python-can's CanutilsLogWriter),
``trace.csv`` (the plant's rows joined with the ECU's: by tick in lockstep, by wall time in
realtime), ``summary.json`` (the keys of `hil sim` plus timing and frame counters),
``timing.json``, and each node's own ``*_trace.csv``/``*_stats.json``.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from hil.wire.bus import BusSpec, open_bus
from hil.wire.codec import FrameCodec, cycle_time_s
from hil.errors import HilError
from hil.run.metadata import run_summary
from hil.run.runlog import TRACE_COLUMNS, read_trace, write_summary, write_trace
from hil.wire.signals import COMMAND_MESSAGES, SENSOR_MESSAGES, STATUS_MESSAGES


@dataclass(frozen=True)
class RigOptions:
    bus: BusSpec
    clock: str            # "lockstep" or "realtime"
    time_scale: float     # simulated time per wall time (realtime)
    out_dir: Path
    startup_timeout_s: float = 120.0
    run_timeout_s: float = 3600.0


class BusLogger(can.Listener):
    """Log every frame on its own bus connection to a candump-format file; flushed on stop.

    ``threaded``: a python-can Notifier thread writes frames as they come (realtime runs).
    Otherwise the owner calls :meth:`drain` once per tick (lockstep in one process: no
    third thread waking up for every frame).
    """

    def __init__(self, bus: can.BusABC, path: Path, *, threaded: bool = True, watch_id: int | None = None,
                 db=None):
        """``db``: the rig's DBC; the logger is then the HIL_RIG receiver of the EBCM status frames
        and checks them (CRC, counters) as the nodes check theirs."""
        self.bus = bus
        self.codec = FrameCodec(db) if db is not None else None
        self._checked = frozenset(db.get_message_by_name(name).frame_id for name in STATUS_MESSAGES) if db else ()
        self.writer = can.Logger(str(path))
        self.count = 0
        self.watch_id = watch_id
        self.watched: can.Message | None = None     # latest frame with ``watch_id`` (for progress)
        self.first_timestamp: float | None = None
        self.timestamps: dict[int, list[float]] = {}   # per arbitration ID, for the cycle-time figures
        self.notifier = can.Notifier(bus, [self], timeout=0.05) if threaded else None

    def on_message_received(self, msg: can.Message) -> None:
        self.writer.on_message_received(msg)
        self.count += 1
        if self.first_timestamp is None:
            self.first_timestamp = msg.timestamp
        self.timestamps.setdefault(msg.arbitration_id, []).append(msg.timestamp)
        if msg.arbitration_id in self._checked:
            self.codec.decode(msg.arbitration_id, bytes(msg.data), msg.timestamp)
        if msg.arbitration_id == self.watch_id:
            self.watched = msg

    def drain(self) -> None:
        while (message := self.bus.recv(timeout=0.0)) is not None:
            self.on_message_received(message)

    def stop(self) -> None:
        """Listener protocol (the Notifier calls it on its own stop): the file is closed by :meth:`close`."""

    def close(self) -> None:
        if self.notifier is not None:
            self.notifier.stop()
            self.notifier = None
        self.drain()
        self.writer.stop()


# -- in-process (virtual bus) ---------------------------------------------------------------------


def run_in_process(setup, options: RigOptions, progress=None) -> dict:
    """Both nodes as threads of this process on the virtual bus (plus the logger)."""
    from hil.run.clock import RealtimeClock
    from hil.nodes.ecu_node import EcuNode
    from hil.nodes.plant_node import PlantNode

    out = options.out_dir
    out.mkdir(parents=True, exist_ok=True)
    log_bus = open_bus(options.bus)
    ecu_bus = open_bus(options.bus)
    plant_bus = open_bus(options.bus)
    logger = BusLogger(log_bus, out / "bus.log", threaded=options.clock == "realtime", db=setup.db)
    ecu = EcuNode(ecu_bus, setup.db, setup.controller, trace_path=out / "ecu_trace.csv")
    plant = PlantNode(plant_bus, setup.db, setup.vehicle, setup.settings, trace_path=out / "plant_trace.csv")
    stop = threading.Event()
    errors: list[BaseException] = []
    period = setup.settings.control_period_s
    ecu_clock = RealtimeClock(period, options.time_scale) if options.clock == "realtime" else None
    plant_clock = RealtimeClock(period, options.time_scale) if options.clock == "realtime" else None

    def ecu_main():
        try:
            if ecu_clock is None:
                ecu.run_lockstep(stop)
            else:
                ecu.run_realtime(ecu_clock, stop, options.startup_timeout_s)
        except BaseException as exc:  # reported by the main thread
            errors.append(exc)
            stop.set()

    # Both nodes share one interpreter (and its GIL): on one CPU their hand-overs need no
    # cross-CPU wake-ups, which on a virtual machine cost more than the work itself.
    affinity = _pin_to_one_cpu()
    started = time.perf_counter()
    thread = threading.Thread(target=ecu_main, name="EBCM", daemon=True)
    thread.start()
    try:
        def after_tick():
            if plant_clock is None:
                logger.drain()
            if progress is not None:
                state = plant.plant.state
                progress.update(plant.plant.time_s, state.speed_mps, state.distance_m)

        if plant_clock is None:
            plant.run_lockstep(stop, after_tick=after_tick)
        else:
            plant.run_realtime(plant_clock, stop, options.startup_timeout_s, after_tick=after_tick)
        thread.join(timeout=10.0)
    except BaseException:
        stop.set()
        thread.join(timeout=5.0)
        raise
    finally:
        loop_wall_s = time.perf_counter() - started
        stop.set()
        _restore_affinity(affinity)
        plant.close()
        ecu.close()
        _write_json(out / "plant_stats.json", plant.stats_dict(plant_clock))
        _write_json(out / "ecu_stats.json", ecu.stats_dict(ecu_clock))
        logger.close()
        for bus in (ecu_bus, plant_bus, log_bus):
            bus.shutdown()
    if errors:
        raise errors[0]
    return finish_bus_run(setup, options, logger, loop_wall_s)


def _pin_to_one_cpu():
    if not hasattr(os, "sched_getaffinity"):
        return None
    previous = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(previous)})
    return previous


def _restore_affinity(previous) -> None:
    if previous is not None:
        os.sched_setaffinity(0, previous)


# -- separate processes -----------------------------------------------------------------------------


def node_command(kind: str, args, options: RigOptions, law: str) -> list[str]:
    """The command line of one node process, forwarding the run's settings."""
    command = [sys.executable, "-m", "hil", kind, "--bus", str(options.bus), "--clock", options.clock,
               "--time-scale", repr(options.time_scale), "--out", str(options.out_dir),
               "--surface", args.surface, "--controller-config", args.controller_config,
               "--vehicle", args.vehicle, "--startup-timeout", repr(options.startup_timeout_s)]
    if args.dbc:
        command += ["--dbc", args.dbc]
    if kind == "ecu":
        command += ["--controller", law]
    else:
        command += [args.scenario, "--seed", str(args.seed), "--disturbance", repr(args.disturbance)]
        if args.no_noise:
            command.append("--no-noise")
    return command


def run_processes(setup, options: RigOptions, args, progress=None) -> dict:
    """The ECU and the plant as two OS processes; this process logs the bus and supervises them."""
    out = options.out_dir
    out.mkdir(parents=True, exist_ok=True)
    log_bus = open_bus(options.bus)
    motion = setup.db.get_message_by_name("REF_VehicleMotion")
    logger = BusLogger(log_bus, out / "bus.log", watch_id=motion.frame_id, db=setup.db)

    def on_poll():
        frame = logger.watched
        if progress is not None and frame is not None and logger.first_timestamp is not None:
            speed = motion.decode(bytes(frame.data))["VehicleSpeed"]
            progress.update((frame.timestamp - logger.first_timestamp) * options.time_scale, speed, None)

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    processes: dict[str, subprocess.Popen] = {}
    logs = {}
    started = time.perf_counter()
    try:
        for kind in ("ecu", "plant"):
            logs[kind] = open(out / f"{kind}.stderr", "w")
            processes[kind] = subprocess.Popen(node_command(kind, args, options, setup.controller.law),
                                               stdout=subprocess.DEVNULL,
                                               stderr=logs[kind], env=env)
        _supervise(processes, out, options.run_timeout_s, on_poll)
    finally:
        for process in processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for process in processes.values():
            try:
                process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                process.kill()
        for handle in logs.values():
            handle.close()
        loop_wall_s = time.perf_counter() - started
        logger.close()
        log_bus.shutdown()
    return finish_bus_run(setup, options, logger, loop_wall_s)


def _supervise(processes: dict[str, subprocess.Popen], out: Path, timeout_s: float, on_poll=None) -> None:
    """Wait for the plant to finish and the ECU to follow; if either dies, stop the other and say why."""
    deadline = time.monotonic() + timeout_s
    while True:
        for kind, process in processes.items():
            code = process.poll()
            if code not in (None, 0):
                other = "plant" if kind == "ecu" else "ecu"
                if processes[other].poll() is None:
                    processes[other].send_signal(signal.SIGTERM)
                raise HilError(f"{kind} process failed (exit {code}): {_last_line(out / f'{kind}.stderr')}")
        if all(process.poll() == 0 for process in processes.values()):
            return
        if processes["plant"].poll() == 0 and processes["ecu"].poll() is None:
            try:
                processes["ecu"].wait(timeout=15.0)
                continue
            except subprocess.TimeoutExpired:
                raise HilError("ecu process did not stop after the plant finished") from None
        if time.monotonic() > deadline:
            raise HilError(f"run did not finish within {timeout_s:g} s")
        if on_poll is not None:
            on_poll()
        time.sleep(0.05)


def _last_line(path: Path) -> str:
    try:
        lines = [line.strip() for line in path.read_text().splitlines() if line.strip()]
    except OSError:
        return "no output"
    return lines[-1] if lines else "no output"


# -- run folder -----------------------------------------------------------------------------------


def _write_json(path: Path, data: dict) -> None:
    with open(path, "w") as handle:
        json.dump(data, handle, indent=1)
        handle.write("\n")


def _read_node_trace(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file() or path.stat().st_size == 0:
        raise HilError(f"{path}: missing or empty (the node did not write its trace)")
    return read_trace(path)


def merge_traces(plant: dict[str, np.ndarray], ecu: dict[str, np.ndarray], clock: str) -> dict[str, np.ndarray]:
    """trace.csv columns: plant rows with the ECU's terms of the same tick (lockstep) or latest by wall time."""
    rows = len(plant["tick"])
    if clock == "lockstep":
        index = np.searchsorted(ecu["tick"], plant["tick"])
        index = np.clip(index, 0, max(len(ecu["tick"]) - 1, 0))
        matched = (len(ecu["tick"]) > 0) & (ecu["tick"][index] == plant["tick"]) if len(ecu["tick"]) else np.zeros(rows, bool)
    else:
        index = np.searchsorted(ecu["wall_s"], plant["wall_s"], side="right") - 1
        matched = index >= 0
        index = np.clip(index, 0, max(len(ecu["wall_s"]) - 1, 0))
    trace = {}
    for name in TRACE_COLUMNS:
        if name in plant:
            trace[name] = plant[name]
        elif len(ecu.get(name, ())):
            trace[name] = np.where(matched, ecu[name][index], 0.0)
        else:
            trace[name] = np.zeros(rows)
    return trace


def _percentile(values, q: float) -> float | None:
    return float(np.percentile(values, q)) if len(values) else None


def message_cycle_times_ms(timestamps: dict[int, list[float]], db) -> dict[str, list[float]]:
    """Per periodic message, the intervals between consecutive logged frames [ms]."""
    cycle_ms = {}
    for message in db.messages:
        stamps = timestamps.get(message.frame_id, [])
        if message.cycle_time and len(stamps) > 1:
            cycle_ms[message.name] = [round(value, 4) for value in (np.diff(stamps) * 1e3).tolist()]
    return cycle_ms


def finish_bus_run(setup, options: RigOptions, logger: BusLogger, loop_wall_s: float) -> dict:
    out = options.out_dir
    plant = _read_node_trace(out / "plant_trace.csv")
    ecu = _read_node_trace(out / "ecu_trace.csv")
    trace = merge_traces(plant, ecu, options.clock)
    write_trace(out / "trace.csv", trace)
    plant_stats = json.loads((out / "plant_stats.json").read_text())
    ecu_stats = json.loads((out / "ecu_stats.json").read_text())
    summary = run_summary(setup.vehicle, setup.settings, setup.controller, trace)
    compute = ecu_stats.get("compute_us", [])
    lateness = ecu_stats.get("lateness_us", [])
    cycle_ms = message_cycle_times_ms(logger.timestamps, setup.db)
    # the wall-clock cycle each message should show: GenMsgCycleTime / K in realtime; in lockstep the
    # run goes as fast as the handshake allows, so the cycle shrinks by the run's own speed-up
    duration_s = float(trace["time_s"][-1]) if len(trace["time_s"]) else 0.0
    wall_per_sim = (1.0 / options.time_scale if options.clock == "realtime"
                    else (loop_wall_s / duration_s if duration_s > 0 else 1.0))
    expected_ms = {name: cycle_time_s(setup.db, name) * 1e3 * wall_per_sim for name in cycle_ms}
    summary.update({
        "bus": str(options.bus),
        "clock": options.clock,
        "time_scale": options.time_scale,
        "plant_finished": plant_stats.get("finished", False),
        "tick_latency_p50_us": _percentile(compute, 50),
        "tick_latency_p99_us": _percentile(compute, 99),
        "cycle_jitter_p99_us": _percentile(np.abs(lateness), 99) if lateness else None,
        "deadline_misses": int(ecu_stats.get("deadline_misses", 0)) + int(plant_stats.get("deadline_misses", 0)),
        "deadline_misses_ecu": ecu_stats.get("deadline_misses"),
        "deadline_misses_plant": plant_stats.get("deadline_misses"),
        "ecu_safe_state_ticks": ecu_stats.get("safe_state_ticks"),
        "plant_safe_state_ticks": plant_stats.get("safe_state_ticks"),
        "startup_wait_s": plant_stats.get("startup_wait_s"),
        "logged_frames": logger.count,
        "loop_wall_s": loop_wall_s,
        "frames": frame_counters(plant_stats, ecu_stats, logger.codec.stats()),
        "cycle_time_median_ms": {name: float(np.median(values)) for name, values in cycle_ms.items()},
    })
    write_summary(out / "summary.json", summary)
    _write_json(out / "timing.json", {"tick_latency_us": compute, "cycle_times_ms": cycle_ms,
                                      "expected_cycle_ms": expected_ms, "clock": options.clock,
                                      "wall_per_simulated_s": wall_per_sim})
    return summary


def frame_counters(plant_stats: dict, ecu_stats: dict, logger_codec_stats: dict) -> dict:
    """Per message: sent by its node, received/dropped/rejected at its receiver (the status frames'
    receiver is the rig's logger, HIL_RIG)."""
    counters = {}
    for name in list(SENSOR_MESSAGES) + list(COMMAND_MESSAGES) + list(STATUS_MESSAGES):
        sender = plant_stats if name in SENSOR_MESSAGES else ecu_stats
        if name in STATUS_MESSAGES:
            rx = logger_codec_stats.get("rx", {}).get(name, {})
        else:
            receiver = ecu_stats if name in SENSOR_MESSAGES else plant_stats
            rx = receiver.get("codec", {}).get("rx", {}).get(name, {})
        counters[name] = {
            "sent": sender.get("codec", {}).get("sent", {}).get(name, 0),
            "received": rx.get("received", 0),
            "dropped": rx.get("counter_jumps", 0),
            "rejected": rx.get("rejected_crc", 0) + rx.get("repeated", 0) + rx.get("malformed", 0),
        }
    return counters
