"""The brake ECU (EBCM) as a bus node: receive supervision, the control step, command frames.

Each tick: feed the frames received since the last tick to the :class:`ReceiveSupervisor`,
check every input message (valid CRC, fresh within 3 cycle times from the DBC), run the
controller on the latest inputs, encode and send the command frames, and every status cycle
the inspection frames. Inputs stale or never received -> SAFE_STATE (no regen, friction
braking from the last valid pedal alone), reported in EBCM_Status.Mode/FaultFlags, left only
when every input is valid again. The ECU imports nothing from the plant's dynamics.

Clocks: in *lockstep* the plant's RIG_Sync(k) frame is tick k (simulated time k*T) and the
ECU answers EBCM_SyncAck(k) after its commands; in *realtime* ticks run on absolute deadlines
of a :class:`hil.run.clock.RealtimeClock` and the supervisor's time is the clock's simulated time.
"""
from __future__ import annotations

import gc
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import can

from controller.brake_controller import ControllerOutput, safe_state_output
from controller.params import ControllerParams
from hil.wire.bus import consume_only, drain, send_frame
from hil.wire.codec import FrameCodec, ReceiveSupervisor, cycle_time_s
from hil.nodes.ecu_side import EcuSide, controller_trace_columns
from hil.errors import HilError
from hil.run.runlog import NodeTrace
from hil.wire.signals import (COMMAND_MESSAGES, SENSOR_MESSAGES, STATUS_MESSAGES, SYNC_ACK_MESSAGE, SYNC_MESSAGE,
                         fields_from_signals, signals_from_fields)

FAULT_INPUT_STALE = 0x1
FAULT_CRC_ERROR = 0x2
FAULT_COUNTER_JUMP = 0x4
FAULT_OUT_OF_RANGE = 0x8
RUN_STATE_STOP = 2
READY_TICK = 0xFFFFFFFF   # EBCM_SyncAck.AckTick announcing a lockstep ECU that waits for its first tick

ECU_TRACE_FIELDS = ("tick", "wall_s", "sim_time_s", "compute_us", "fault_flags") + (
    "slip_ref_front", "slip_ref_rear", "sliding_front", "sliding_rear", "u_smc_x_front_nm", "u_smc_x_rear_nm",
    "u_smc_s_front_nm", "u_smc_s_rear_nm", "torque_net_front_nm", "torque_net_rear_nm", "mode")


@dataclass
class EcuStats:
    ticks: int = 0
    safe_state_ticks: int = 0
    safe_state_entries: int = 0
    compute_us: list[float] = field(default_factory=list)       # wall time of decode + control + encode
    compute_cpu_us: list[float] = field(default_factory=list)   # the same in this thread's CPU time


class EcuNode:
    """One EBCM on one bus connection. Not thread-safe; one thread drives it."""

    def __init__(self, bus: can.BusABC, db, controller: ControllerParams, *, trace_path: Path | None = None,
                 timeout_cycles: float = 3.0):
        self.bus = bus
        self.db = db
        self.codec = FrameCodec(db)
        self.supervisor = ReceiveSupervisor(self.codec, timeout_cycles)
        self.ecu = EcuSide(controller)
        self.params = controller
        self.period_s = controller.control_period_s
        self._status_names = tuple(STATUS_MESSAGES)
        self.status_ticks = max(1, round(cycle_time_s(db, "EBCM_Status") / self.period_s))
        if any(round(cycle_time_s(db, name) / self.period_s) != self.status_ticks for name in self._status_names) \
                or self.status_ticks < len(self._status_names):
            raise HilError("DBC: the EBCM status frames must share one cycle time of at least "
                           f"{len(self._status_names)} control periods")
        self.inputs = tuple(SENSOR_MESSAGES)
        self.stats = EcuStats()
        self.in_safe_state = False
        self._sticky_faults = 0
        self._seen_crc = 0
        self._seen_jumps = 0
        self._seen_out_of_range = 0
        self._trace = NodeTrace(trace_path, ECU_TRACE_FIELDS)
        self._sync_id = db.get_message_by_name(SYNC_MESSAGE).frame_id
        self._wanted = consume_only(bus, db, (*SENSOR_MESSAGES, SYNC_MESSAGE))

    # -- one tick ---------------------------------------------------------------------------------

    def _ingest(self, messages: list[can.Message], now_s: float) -> None:
        for message in messages:
            if message.arbitration_id not in self._wanted or message.is_error_frame or message.is_remote_frame:
                continue   # not an input of the ECU (udp_multicast also loops a node's own frames back)
            self.supervisor.receive(message.arbitration_id, bytes(message.data), now_s)

    def _fault_flags(self, stale: bool) -> int:
        counters = self.codec.rx.values()
        crc = sum(entry.rejected_crc for entry in counters)
        jumps = sum(entry.counter_jumps for entry in counters)
        out_of_range = sum(entry.out_of_range for entry in counters)
        if crc > self._seen_crc:
            self._sticky_faults |= FAULT_CRC_ERROR
        if jumps > self._seen_jumps:
            self._sticky_faults |= FAULT_COUNTER_JUMP
        if out_of_range > self._seen_out_of_range:
            self._sticky_faults |= FAULT_OUT_OF_RANGE
        self._seen_crc, self._seen_jumps, self._seen_out_of_range = crc, jumps, out_of_range
        return self._sticky_faults | (FAULT_INPUT_STALE if stale else 0)

    def control_tick(self, tick: int, now_s: float, messages: list[can.Message]) -> ControllerOutput:
        """Ingest ``messages``, run the controller (or the safe state) and send the frames of tick ``tick``."""
        started = time.perf_counter()
        started_cpu = time.thread_time()
        self._ingest(messages, now_s)
        stale = bool(self.supervisor.stale_names(self.inputs, now_s))
        if stale:
            pedals = self.supervisor.latest("DRV_Pedals")
            output = safe_state_output(pedals["BrakePedal"] if pedals else 0.0, self.params)
            if not self.in_safe_state:
                self.stats.safe_state_entries += 1
            self.in_safe_state = True
            self.stats.safe_state_ticks += 1
        else:
            self.in_safe_state = False
            for name, mapping in SENSOR_MESSAGES.items():
                self.ecu.update_inputs(fields_from_signals(mapping, self.supervisor.latest(name)))
            output = self.ecu.tick()
        frames = [self.codec.encode(name, signals_from_fields(mapping, output), clamp=True)
                  for name, mapping in COMMAND_MESSAGES.items()]
        faults = self._fault_flags(stale)
        status = self._status_frame(tick, output, faults)
        if status is not None:
            frames.append(status)
        compute_us = (time.perf_counter() - started) * 1e6
        self.stats.compute_cpu_us.append((time.thread_time() - started_cpu) * 1e6)
        for arbitration_id, data in frames:
            self._send(arbitration_id, data)
        self.stats.ticks += 1
        self.stats.compute_us.append(compute_us)
        if self._trace.enabled:
            row = controller_trace_columns(output)
            self._trace.write([tick, repr(time.monotonic()), repr(now_s), f"{compute_us:.1f}", faults]
                                 + [repr(row[name]) for name in ECU_TRACE_FIELDS[5:]])
        return output

    def _status_frame(self, tick: int, output: ControllerOutput, faults: int):
        """The inspection frames go out one per tick in rotation (each at its DBC cycle), to even the load."""
        phase = tick % self.status_ticks
        if phase >= len(self._status_names):
            return None
        name = self._status_names[phase]
        signals = signals_from_fields(STATUS_MESSAGES[name], output)
        if name == "EBCM_Status":
            signals["Mode"] = float(int(output.mode))
            signals["FaultFlags"] = float(faults)
            self._sticky_faults = 0   # reported: event flags restart for the next status cycle
        return self.codec.encode(name, signals, clamp=True)

    def _send(self, arbitration_id: int, data: bytes) -> None:
        send_frame(self.bus, arbitration_id, data, "EBCM")

    # -- loops ------------------------------------------------------------------------------------

    def run_lockstep(self, stop: threading.Event | None = None, idle_timeout_s: float = 60.0) -> None:
        """Serve RIG_Sync ticks until RunState=Stop, ``stop`` is set, or no frame for ``idle_timeout_s``."""
        pending: list[can.Message] = []
        last_frame = time.monotonic()
        started = False
        while stop is None or not stop.is_set():
            if not started:   # announce readiness until the plant's first RIG_Sync arrives
                self._send(*self.codec.encode(SYNC_ACK_MESSAGE, {"AckTick": READY_TICK}))
            message = self.bus.recv(timeout=0.2)
            if message is None:
                if time.monotonic() - last_frame > idle_timeout_s:
                    raise HilError(f"EBCM: no frame from the plant for {idle_timeout_s:g} s (lockstep)")
                continue
            last_frame = time.monotonic()
            if message.arbitration_id != self._sync_id:
                pending.append(message)
                continue
            sync = self.codec.decode(message.arbitration_id, bytes(message.data), 0.0)
            if sync is None:
                continue
            started = True
            if int(sync.signals["RunState"]) == RUN_STATE_STOP:
                return
            tick = int(sync.signals["SyncTick"])
            self.control_tick(tick, tick * self.period_s, pending)
            pending = []
            self._send(*self.codec.encode(SYNC_ACK_MESSAGE, {"AckTick": tick}))

    def run_realtime(self, clock, stop: threading.Event | None = None, startup_timeout_s: float = 120.0) -> None:
        """Fixed-rate loop on ``clock`` deadlines; waits for valid inputs first; ends on RunState=Stop."""
        self._wait_for_inputs(clock, stop, startup_timeout_s)
        gc.freeze()   # start-up objects leave the collector's view: shorter, rarer pauses in the loop
        while stop is None or not stop.is_set():
            tick = clock.wait_next()
            messages, stopping = self._drain()
            if stopping:
                return
            self.control_tick(tick, clock.sim_time_s(), messages)

    def _drain(self) -> tuple[list[can.Message], bool]:
        """The inputs waiting on the bus, and whether the plant has sent RunState=Stop among them."""
        messages = []
        for message in drain(self.bus):
            if message.arbitration_id != self._sync_id:
                messages.append(message)
                continue
            sync = self.codec.decode(message.arbitration_id, bytes(message.data), 0.0)
            if sync is not None and int(sync.signals["RunState"]) == RUN_STATE_STOP:
                return messages, True
        return messages, False

    def _wait_for_inputs(self, clock, stop, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while stop is None or not stop.is_set():
            message = self.bus.recv(timeout=0.05)
            now_s = clock.sim_time_s()
            if message is not None and message.arbitration_id != self._sync_id:
                self._ingest([message], now_s)
            if self.supervisor.all_valid(self.inputs, now_s):
                clock.align()
                return
            if time.monotonic() > deadline:
                missing = ", ".join(self.supervisor.stale_names(self.inputs, now_s))
                raise HilError(f"EBCM: inputs not valid after {timeout_s:g} s: {missing}")

    def stats_dict(self, clock=None) -> dict:
        stats = {"ticks": self.stats.ticks, "safe_state_ticks": self.stats.safe_state_ticks,
                 "safe_state_entries": self.stats.safe_state_entries,
                 "compute_us": [round(value, 1) for value in self.stats.compute_us],
                 "compute_cpu_us": [round(value, 1) for value in self.stats.compute_cpu_us],
                 "codec": self.codec.stats(), "receive": self.supervisor.stats()}
        if clock is not None:
            stats.update(clock.timing_stats())
        return stats

    def close(self) -> None:
        self._trace.close()
