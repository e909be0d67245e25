"""The plant emulator as a bus node: sensor frames out, command frames in, physics in between.

Each tick it applies the latest valid command frames (hold-last; stale after 3 cycle times ->
its own safe state: motors off, pedal-only friction), publishes the sensor frames that fall due
on the DBC schedule, records a trace row and advances the plant one control period. The 5 %
slip-feedback noise is sensor error injected here (seeded), so the slip the ECU computes from
WSS_WheelSpeeds carries it. It imports nothing from controller/: the DBC is the only contract.

Lockstep: after the tick's sensor frames it sends RIG_Sync(k) and waits for EBCM_SyncAck(k);
commands that arrived before the ack belong to tick k. Realtime: ticks on absolute deadlines;
before the run it holds the initial state and keeps publishing until the ECU's commands are
valid (a rig start handshake), so the scenario starts with the controller in the loop.
BMS_Limits goes out by python-can's ``send_periodic`` in realtime (the kernel's broadcast manager
on SocketCAN) as a 16-frame sequence carrying alive counters 0..15, replaced when the limit
changes; every other sensor frame changes each cycle and is sent by the loop.
"""
from __future__ import annotations

import gc
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import can

from hil.wire.bus import consume_only, drain, send_frame
from hil.wire.codec import COUNTER_MODULUS, FrameCodec, ReceiveSupervisor, cycle_time_s
from hil.errors import HilError
from hil.nodes.plant_side import PlantSide, RunSettings, due_messages, plant_trace_columns, sensor_fields, sensor_schedule
from hil.run.runlog import TRACE_COLUMNS, NodeTrace
from hil.wire.signals import (COMMAND_MESSAGES, SENSOR_MESSAGES, SYNC_ACK_MESSAGE, SYNC_MESSAGE, fields_from_signals,
                         signals_from_fields)
from plant.params import VehicleParams

RUN_STATE_RUN = 1
RUN_STATE_STOP = 2
READY_TICK = 0xFFFFFFFF   # EBCM_SyncAck.AckTick of a lockstep ECU waiting for its first tick
PERIODIC_BY_BCM = ("BMS_Limits",)
PLANT_TRACE_FIELDS = ("tick", "wall_s", "commands_valid") + tuple(
    name for name in TRACE_COLUMNS if name in (
        "time_s", "speed_mps", "omega_front_radps", "omega_rear_radps", "slip_front", "slip_rear", "slip_meas_front",
        "slip_meas_rear", "torque_motor_front_nm", "torque_motor_rear_nm", "torque_friction_front_nm",
        "torque_friction_rear_nm", "brake_pedal", "accel_pedal", "speed_ref_mps", "soc", "battery_voltage_v",
        "battery_current_a", "friction_power_w", "distance_m"))


@dataclass
class PlantStats:
    ticks: int = 0
    safe_state_ticks: int = 0
    startup_wait_s: float = 0.0
    finished: bool = False


class PlantNode:
    def __init__(self, bus: can.BusABC, db, vehicle: VehicleParams, settings: RunSettings, *,
                 trace_path: Path | None = None, timeout_cycles: float = 3.0):
        self.bus = bus
        self.db = db
        self.codec = FrameCodec(db)
        self.supervisor = ReceiveSupervisor(self.codec, timeout_cycles)
        self.plant = PlantSide(vehicle, settings)
        self.period_s = settings.control_period_s
        self.schedule = sensor_schedule(db, self.period_s)
        self.commands = tuple(COMMAND_MESSAGES)
        self.stats = PlantStats()
        self._ack_id = db.get_message_by_name(SYNC_ACK_MESSAGE).frame_id
        self._wanted = consume_only(bus, db, (*COMMAND_MESSAGES, SYNC_ACK_MESSAGE))
        self._bcm_tasks: dict[str, object] = {}
        self._bcm_payload: dict[str, dict[str, float]] = {}   # on the wire, per BCM message
        self._bcm_signals: dict[str, dict[str, float]] = {}   # the physical values behind it
        self._bcm_scale = 1.0
        self._trace = NodeTrace(trace_path, PLANT_TRACE_FIELDS)

    # -- pieces of a tick -------------------------------------------------------------------------

    def _send(self, arbitration_id: int, data: bytes) -> None:
        send_frame(self.bus, arbitration_id, data, "plant")

    def _publish_sensors(self, values: dict[str, float], skip: tuple[str, ...] = ()) -> None:
        for name in due_messages(self.plant.tick, self.schedule):
            if name in skip:
                continue
            self._send(*self.codec.encode(name, signals_from_fields(SENSOR_MESSAGES[name], values), clamp=True))

    def _apply_commands(self, messages: list[can.Message]) -> bool:
        now_s = self.plant.time_s
        for message in messages:
            if message.arbitration_id in self._wanted and not (message.is_error_frame or message.is_remote_frame):
                self.supervisor.receive(message.arbitration_id, bytes(message.data), now_s)
        if self.supervisor.stale_names(self.commands, now_s):
            self.plant.apply_safe_state()
            self.stats.safe_state_ticks += 1
            return False
        values: dict[str, float] = {}
        for name, mapping in COMMAND_MESSAGES.items():
            values.update(fields_from_signals(mapping, self.supervisor.latest(name)))
        self.plant.apply_commands(values["motor_torque_front_nm"], values["motor_torque_rear_nm"],
                                  values["friction_torque_front_nm"], values["friction_torque_rear_nm"])
        return True

    def _record(self, outputs, readings, pedals, commands_valid: bool) -> None:
        self.stats.ticks += 1
        if not self._trace.enabled:
            return
        plant = self.plant
        row = plant_trace_columns(plant.time_s, plant.state, outputs, readings, pedals, plant.inputs)
        self._trace.write([plant.tick, repr(time.monotonic()), int(commands_valid)]
                             + [repr(float(row[name])) for name in PLANT_TRACE_FIELDS[3:]])

    def _end_tick(self, outputs, readings, pedals, commands_valid: bool, after_tick) -> bool:
        """Record the tick; True when the scenario has ended, else advance the plant one period."""
        self._record(outputs, readings, pedals, commands_valid)
        if after_tick is not None:
            after_tick()
        if self.plant.finished():
            self.stats.finished = True
            return True
        self.plant.advance()
        return False

    def _send_sync(self, tick: int, run_state: int) -> None:
        self._send(*self.codec.encode(SYNC_MESSAGE, {"SyncTick": tick, "RunState": run_state}))

    # -- lockstep ---------------------------------------------------------------------------------

    def run_lockstep(self, stop: threading.Event | None = None, ack_timeout_s: float = 60.0,
                     after_tick: Callable[[], None] | None = None) -> None:
        """Deterministic: tick k waits for EBCM_SyncAck(k); reproducible bit for bit for a seed.

        Start-up handshake: tick 0 goes out only after the ECU has announced itself (AckTick =
        READY_TICK), so a slow-starting ECU process cannot miss it.
        """
        try:
            started = time.monotonic()
            self._await_ack(READY_TICK, ack_timeout_s, stop)
            self.stats.startup_wait_s = time.monotonic() - started
            while stop is None or not stop.is_set():
                readings, pedals, outputs = self.plant.sense()
                self._publish_sensors(sensor_fields(readings, pedals))
                tick = self.plant.tick
                self._send_sync(tick, RUN_STATE_RUN)
                messages = self._await_ack(tick, ack_timeout_s, stop)
                valid = self._apply_commands(messages)
                if self._end_tick(outputs, readings, pedals, valid, after_tick):
                    return
        finally:
            self._send_stop()

    def _await_ack(self, tick: int, timeout_s: float, stop) -> list[can.Message]:
        messages = []
        deadline = time.monotonic() + timeout_s
        while True:
            message = self.bus.recv(timeout=0.2)
            if message is None:
                if stop is not None and stop.is_set():
                    raise HilError("plant: stopped while waiting for the ECU")
                if time.monotonic() > deadline:
                    raise HilError(f"plant: no EBCM_SyncAck for tick {tick} within {timeout_s:g} s (is the ECU running?)")
                continue
            if message.arbitration_id == self._ack_id:
                ack = self.codec.decode(message.arbitration_id, bytes(message.data), 0.0)
                if ack is not None and int(ack.signals["AckTick"]) == tick:
                    return messages
                continue
            messages.append(message)

    def _send_stop(self) -> None:
        try:
            self._send_sync(self.plant.tick, RUN_STATE_STOP)
        except HilError:
            pass

    # -- realtime ---------------------------------------------------------------------------------

    def run_realtime(self, clock, stop: threading.Event | None = None, startup_timeout_s: float = 120.0,
                     after_tick: Callable[[], None] | None = None) -> None:
        try:
            self._bcm_scale = clock.time_scale
            self._hold_until_commands(clock, stop, startup_timeout_s)
            gc.freeze()   # start-up objects leave the collector's view: shorter, rarer pauses in the loop
            while stop is None or not stop.is_set():
                clock.wait_next()
                valid = self._apply_commands(drain(self.bus))
                readings, pedals, outputs = self.plant.sense()
                values = sensor_fields(readings, pedals)
                self._publish_sensors(values, skip=PERIODIC_BY_BCM)
                self._refresh_periodic(values)
                if self._end_tick(outputs, readings, pedals, valid, after_tick):
                    return
        finally:
            self._send_stop()
            self._stop_periodic()

    def _hold_until_commands(self, clock, stop, timeout_s: float) -> None:
        """Publish the initial state (plant frozen at t = 0) until the ECU's commands are valid."""
        started = time.monotonic()
        readings, pedals, _ = self.plant.sense()
        values = sensor_fields(readings, pedals)
        self._refresh_periodic(values)
        hold_tick = 0
        while stop is None or not stop.is_set():
            clock.wait_next()
            for name, ticks in self.schedule.items():
                if hold_tick % ticks == 0 and name not in PERIODIC_BY_BCM:
                    self._send(*self.codec.encode(name, signals_from_fields(SENSOR_MESSAGES[name], values), clamp=True))
            hold_tick += 1
            for message in drain(self.bus):
                if message.arbitration_id in self._wanted:
                    self.supervisor.receive(message.arbitration_id, bytes(message.data), 0.0)
            if all(self.supervisor.latest_frame(name) is not None for name in self.commands):
                self.stats.startup_wait_s = time.monotonic() - started
                clock.align()
                return
            if time.monotonic() - started > timeout_s:
                raise HilError(f"plant: no command frames from the ECU within {timeout_s:g} s")

    def _bcm_frames(self, name: str, values: dict[str, float]) -> list[can.Message]:
        signals = signals_from_fields(SENSOR_MESSAGES[name], values)
        frames = []
        for counter in range(COUNTER_MODULUS):
            arbitration_id, data = self.codec.encode(name, signals, clamp=True, counter=counter)
            frames.append(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False))
        return frames

    def _refresh_periodic(self, values: dict[str, float]) -> None:
        for name in PERIODIC_BY_BCM:
            signals = signals_from_fields(SENSOR_MESSAGES[name], values)
            if self._bcm_signals.get(name) == signals:
                continue   # the common case every tick: nothing to encode
            self._bcm_signals[name] = signals
            payload = self.codec.quantize(name, signals, clamp=True)
            if self._bcm_payload.get(name) == payload:
                continue
            self._bcm_payload[name] = payload
            frames = self._bcm_frames(name, values)
            task = self._bcm_tasks.get(name)
            if task is None:
                period = cycle_time_s(self.db, name) / self._bcm_scale
                self._bcm_tasks[name] = self.bus.send_periodic(frames, period)
            else:
                task.modify_data(frames)

    def _stop_periodic(self) -> None:
        for task in self._bcm_tasks.values():
            try:
                task.stop()
            except can.CanError:
                pass
        self._bcm_tasks.clear()

    def stats_dict(self, clock=None) -> dict:
        stats = {"ticks": self.stats.ticks, "safe_state_ticks": self.stats.safe_state_ticks,
                 "startup_wait_s": self.stats.startup_wait_s, "finished": self.stats.finished,
                 "codec": self.codec.stats(), "receive": self.supervisor.stats(),
                 "sent_by_bcm": sorted(self._bcm_payload)}
        if clock is not None:
            stats.update(clock.timing_stats())
        return stats

    def close(self) -> None:
        self._trace.close()
