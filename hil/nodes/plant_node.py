"""The plant emulator as a bus node: the tick core's ``PlantCore`` between the bus and a clock.

Each tick follows the order of :mod:`hil.nodes.tick`: sense and send the sensor frames due, take
the command frames received (hold-last; stale after 3 cycle times -> the plant's own safe state:
motors off, pedal-only friction), record the row, advance one control period. The 5 % slip noise
is sensor error injected here (seeded). It imports nothing from controller/: the DBC is the only
contract.

Lockstep: after the tick's sensor frames it sends RIG_Sync(k) and waits for EBCM_SyncAck(k); the
commands that arrived before the ack belong to tick k. Tick 0 goes out only after the ECU has
announced itself (AckTick = "Ready"), so a slow-starting ECU process cannot miss it. Realtime:
ticks on absolute deadlines; before the run the plant holds its initial state and publishes until
the ECU's commands are valid (a rig start handshake). BMS_Limits goes out by python-can's
``send_periodic`` in realtime (the kernel's broadcast manager on SocketCAN) as a 16-frame sequence
carrying alive counters 0..15, replaced when the limit changes.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import can

from hil.errors import HilError
from hil.nodes.node import Node
from hil.nodes.plant_side import PlantCore, RunSettings, sensor_frames
from hil.nodes.trace import TRACE_COLUMNS
from hil.wire.codec import FrameCodec
from hil.wire.dbc import cycle_time_s, get_message
from hil.wire.e2e import COUNTER_MODULUS, SYNC_FRAMES
from hil.wire.protocol import ProtocolConstants
from hil.wire.signals import rig_messages, signals_from_fields
from plant.params import VehicleParams

LOCKSTEP_ACK_TIMEOUT_S = 60.0   # per tick, once the ECU is there
SYNC_RESEND_S = 0.25            # lockstep: RIG_Sync(k) again when its ack has not come within this [s of wall time]
PLANT_TRACE_FIELDS = ("tick", "wall_s", "commands_valid") + tuple(
    name for name in TRACE_COLUMNS if name in (
        "time_s", "speed_mps", "omega_front_radps", "omega_rear_radps", "slip_front", "slip_rear", "slip_meas_front",
        "slip_meas_rear", "torque_motor_front_nm", "torque_motor_rear_nm", "torque_friction_front_nm",
        "torque_friction_rear_nm", "brake_pedal", "accel_pedal", "speed_ref_mps", "soc", "battery_voltage_v",
        "battery_current_a", "friction_power_w", "distance_m", "accel_meas_mps2", "mu_max_road", "slip_opt_road",
        "torque_motor_front_applied_nm", "torque_motor_rear_applied_nm", "torque_friction_front_applied_nm",
        "torque_friction_rear_applied_nm"))


class PlantNode(Node):
    who = "plant"
    trace_fields = PLANT_TRACE_FIELDS

    def __init__(self, bus: can.BusABC, db, vehicle: VehicleParams, settings: RunSettings, *, codec=None,
                 trace_path: Path | None = None, timeout_cycles: float = 3.0, notice=None, trace_every: int = 1):
        self.rig = rig_messages(db)
        super().__init__(bus, db, (*self.rig.command, self.rig.sync_ack), trace_path=trace_path, notice=notice,
                         trace_every=trace_every)
        self.core = PlantCore(vehicle, settings, db, codec if codec is not None else FrameCodec(db), timeout_cycles)
        self.codec = self.core.codec
        # BMS_Limits in the classical profile; an authenticated message is never handed to the broadcast
        # manager, which would repeat the same frames (the receiver rejects them as replays): the loop sends it
        secoc = getattr(self.codec, "secoc", None)
        self.periodic_by_bcm = tuple(name for name in self.rig.periodic_by_bcm
                                     if secoc is None or name not in secoc.messages())
        self.protocol = ProtocolConstants.from_dbc(db)
        self.sync_resends = 0   # lockstep RIG_Syncs sent again for want of their ack
        self.period_s = settings.control_period_s
        self._ack_id = get_message(db, self.rig.sync_ack).frame_id
        self.after_tick: Callable[[], None] | None = None   # e.g. progress, or a logger drain (in-process runs)
        self.ticks = 0
        self.finished = False
        self._bcm_tasks: dict[str, object] = {}
        self._bcm_payload: dict[str, dict[str, float]] = {}   # on the wire, per BCM message
        self._bcm_signals: dict[str, dict[str, float]] = {}   # the physical values behind it
        self._bcm_scale = 1.0

    # -- the end of every tick (step 4 and 5 of hil.nodes.tick) ------------------------------------

    def _end_tick(self) -> bool:
        """Record the tick; True when the scenario has ended, else advance the plant one period."""
        core = self.core
        self.ticks += 1
        if self._trace.enabled:
            row = core.row()
            self._trace.write([core.tick, repr(time.monotonic()), int(core.commands_valid)]
                              + [repr(float(row[name])) for name in PLANT_TRACE_FIELDS[3:]])
        if self.after_tick is not None:
            self.after_tick()
        if core.finished():
            self.finished = True
            return True
        core.advance()
        return False

    def _send_sync(self, tick: int, run_state: int) -> None:
        self.send([self.codec.encode(self.rig.sync, {"SyncTick": tick, "RunState": run_state})])

    def _finish(self) -> None:
        """The end-of-run protocol: the periodic senders stop first, then the Stop, then silence (a
        realtime ECU ends on a Stop followed by silence on its inputs, see hil.nodes.ecu_node). The Stop
        goes out SYNC_FRAMES + 1 times (alive counter advancing): an ECU whose E2E receiver is
        resynchronising after a disturbed RIG_Sync sequence still accepts the last of them."""
        for task in self._bcm_tasks.values():
            try:
                task.stop()
            except can.CanError:
                pass
        self._bcm_tasks.clear()
        try:
            for _ in range(SYNC_FRAMES + 1):
                self._send_sync(self.core.tick, self.protocol.run_state_stop)
        except HilError:
            pass

    # -- lockstep -------------------------------------------------------------------------------------

    def _lockstep(self, stop, startup_timeout_s: float) -> None:
        """Deterministic: tick k waits for EBCM_SyncAck(k); reproducible bit for bit for a seed."""
        started = time.monotonic()
        self.say_once("wait", "waiting for the ECU to announce itself (EBCM_SyncAck Ready) ...")
        self._await_ack(self.protocol.ready_tick, startup_timeout_s, stop)
        self.startup_wait_s = time.monotonic() - started
        self.say_once("running", "ECU found, running")
        core = self.core
        while stop is None or not stop.is_set():
            self.send(core.sense())
            tick = core.tick
            self._send_sync(tick, self.protocol.run_state_run)
            # a RIG_Sync the ECU did not take (lost, or refused as REPEATED after a forged right-CRC sync took
            # its counter) goes out again with the next counter; the ECU answers a tick it computed already
            # with its ack again, so a lost ack costs a resend, not a second computation
            core.receive(self.frames_of(self._await_ack(
                tick, LOCKSTEP_ACK_TIMEOUT_S, stop, resend=lambda: self._send_sync(tick, self.protocol.run_state_run))))
            core.apply()
            if self._end_tick():
                return

    def _await_ack(self, tick: int, timeout_s: float, stop, resend=None) -> list[can.Message]:
        messages = []
        deadline = time.monotonic() + timeout_s
        sent = time.monotonic()
        while True:
            if resend is not None and time.monotonic() - sent > SYNC_RESEND_S:
                resend()
                self.sync_resends += 1
                sent = time.monotonic()
            message = self.bus.recv(timeout=0.2 if resend is None else SYNC_RESEND_S / 5)
            if message is None:
                if stop is not None and stop.is_set():
                    raise HilError("plant: stopped while waiting for the ECU")
                if time.monotonic() > deadline:
                    raise HilError(f"plant: no EBCM_SyncAck for tick {tick} within {timeout_s:g} s "
                                   "(is `hil ecu --clock lockstep` running on the same bus?)")
                continue
            if message.arbitration_id == self._ack_id:
                ack = self.codec.decode(message.arbitration_id, bytes(message.data), 0.0)
                if ack is not None and int(ack.signals["AckTick"]) == tick:
                    return messages
                continue
            messages.append(message)

    # -- realtime -------------------------------------------------------------------------------------

    def _startup(self, clock, stop, timeout_s: float) -> None:
        """Publish the initial state (plant frozen at t = 0) until the ECU's commands are valid."""
        self._bcm_scale = clock.time_scale
        started = time.monotonic()
        core = self.core
        core.sense()
        self._refresh_periodic(core.values)   # the first BCM tasks start threads: ms, not a late tick
        clock.align()
        hold_tick = 0
        self.say_once("wait", "holding the initial state until the ECU's commands arrive ...")
        while stop is None or not stop.is_set():
            clock.wait_next()
            self.send(sensor_frames(hold_tick, core.values, core.schedule, self.codec, self.periodic_by_bcm))
            hold_tick += 1
            core.receive(self.drain_frames())
            if all(core.supervisor.latest_frame(name) is not None for name in core.command_names):
                clock.align()
                self.say_once("running", "ECU commands valid, running")
                return
            if time.monotonic() - started > timeout_s:
                raise HilError(f"plant: no command frames from the ECU within {timeout_s:g} s "
                               "(is `hil ecu` running on the same bus?)")

    def _tick(self, tick: int, clock) -> bool:
        core = self.core
        self.send(core.sense(skip=self.periodic_by_bcm))
        self._refresh_periodic(core.values)
        core.receive(self.drain_frames())
        core.apply()
        return self._end_tick()

    def _bcm_frames(self, name: str, signals: dict[str, float]) -> list[can.Message]:
        frames = []
        for counter in range(COUNTER_MODULUS):
            arbitration_id, data = self.codec.encode(name, signals, clamp=True, counter=counter)
            fd = arbitration_id in self._fd_ids
            frames.append(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False, is_fd=fd,
                                      bitrate_switch=fd))
        return frames

    def _refresh_periodic(self, values: dict[str, float]) -> None:
        for name in self.periodic_by_bcm:
            signals = signals_from_fields(self.rig.sensor[name], values)
            if self._bcm_signals.get(name) == signals:
                continue   # the common case every tick: nothing to encode
            self._bcm_signals[name] = signals
            payload = self.codec.quantize(name, signals, clamp=True)
            if self._bcm_payload.get(name) == payload:
                continue
            self._bcm_payload[name] = payload
            frames = self._bcm_frames(name, signals)
            task = self._bcm_tasks.get(name)
            if task is None:
                period = cycle_time_s(self.db, name) / self._bcm_scale
                self._bcm_tasks[name] = self.bus.send_periodic(frames, period)
            else:
                task.modify_data(frames)

    def _stats(self) -> dict:
        return {"ticks": self.ticks, "finished": self.finished, **self.core.stats(),
                "sent_by_bcm": sorted(self._bcm_payload), "sync_resends": self.sync_resends}
