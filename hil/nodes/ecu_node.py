"""The brake ECU (EBCM) as a bus node: the tick core's ``EcuCore.compute`` between the bus and a clock.

Lockstep: the plant's RIG_Sync(k) frame is tick k (simulated time k x T); the ECU computes on the
frames received since the last sync, sends its commands and answers EBCM_SyncAck(k). Before tick 0
it announces itself (AckTick = the DBC's "Ready" value) until the first RIG_Sync arrives.
Realtime: ticks on absolute deadlines of a :class:`hil.run.clock.RealtimeClock`; tick k is at
simulated time k x T of the ECU's clock. The ECU imports nothing from the plant's dynamics.

The end of a run, and why no single frame can cause it (RIG_Sync carries E2E Profile 2):

* lockstep: the ECU computes only the tick it expects next (the last acknowledged + 1; a
  repeated, replayed or skipped SyncTick is ignored and counted; the tick it acknowledged last is
  answered with its ack again, so the plant's resend of a sync whose ack it missed, or that a
  forged right-CRC sync made fail E2E, costs one resend interval, not the run), and ends on an E2E-valid
  RunState = Stop whose SyncTick is the tick it acknowledged last: the plant's last tick.
* realtime: RunState = Stop alone ends nothing. The plant's end-of-run protocol is "Stop, then
  silence": it stops its periodic senders, sends one E2E-valid Stop and sends nothing more. The
  ECU ends once it has seen a Stop, no input frame was accepted after it, and every input sent at
  the control period (the wheel speeds and the vehicle motion: a genuine plant sends them every
  cycle) has since gone stale, i.e. three cycles of silence; an input frame accepted after a Stop
  cancels it (counted in ``stops_cancelled``). A forged Stop therefore ends nothing while the plant runs, and a plant
  that has fallen silent leaves the ECU in its safe state anyway.

A loop that leaves any other way raises a one-line :class:`HilError` (the node exits 2 with it).

"""
from __future__ import annotations

import time
from pathlib import Path

import can

from controller.brake_controller import ControllerOutput
from controller.params import ControllerParams
from hil.errors import HilError
from hil.nodes.ecu_side import EcuCore
from hil.nodes.node import Node
from hil.nodes.streamstats import StreamStats
from hil.wire.codec import FrameCodec
from hil.wire.dbc import cycle_time_s, get_message
from hil.wire.signals import rig_messages

ECU_TRACE_FIELDS = ("tick", "wall_s", "sim_time_s", "compute_us", "fault_flags") + (
    "slip_ref_front", "slip_ref_rear", "sliding_front", "sliding_rear", "u_smc_x_front_nm", "u_smc_x_rear_nm",
    "u_smc_s_front_nm", "u_smc_s_rear_nm", "torque_net_front_nm", "torque_net_rear_nm", "mode",
    "speed_est_mps", "accel_bias_est_mps2", "speed_probe", "mu_max_est", "slip_opt_est")
LOCKSTEP_IDLE_TIMEOUT_S = 60.0   # a running lockstep plant sends a RIG_Sync every tick
READY_INTERVAL_S = 0.05          # how often a waiting lockstep ECU repeats its Ready announcement


class EcuNode(Node):
    """One EBCM on one bus connection. Not thread-safe; one thread drives it."""

    who = "EBCM"
    trace_fields = ECU_TRACE_FIELDS

    def __init__(self, bus: can.BusABC, db, controller: ControllerParams, *, codec=None,
                 trace_path: Path | None = None, timeout_cycles: float = 3.0, notice=None, trace_every: int = 1,
                 reaction_path: Path | None = None, compiled: bool = False):
        self.rig = rig_messages(db)
        super().__init__(bus, db, (*self.rig.sensors(controller.estimation), self.rig.sync), trace_path=trace_path,
                         notice=notice, trace_every=trace_every)
        self.core = EcuCore(db, controller, codec if codec is not None else FrameCodec(db), timeout_cycles,
                            reaction_path, compiled=compiled)   # compiled (--ecu-jit on): here, before any loop
        if self.core.compile_s is not None:
            self.say_once("compiled", f"compiled control step (and FD fast-frame plausibility) ready in "
                                      f"{self.core.compile_s:.2f} s (numba: compiled, or loaded from its cache)")
        self.codec = self.core.codec
        self.protocol = self.core.protocol
        self.period_s = controller.control_period_s
        self._sync_id = get_message(db, self.rig.sync).frame_id
        self._faulty = hasattr(bus, "now_s")     # a hil.wire.faults.FaultyBus
        self.end_reason: str | None = None       # how the loop ended (None: it has not)
        self.last_tick = -1                      # the tick computed and acknowledged last
        self.ignored_syncs = 0                   # RIG_Sync frames not for the expected tick
        self.stops_cancelled = 0                 # realtime Stops an input frame after them cancelled
        self._stop_at_s: float | None = None     # realtime: simulated time of a Stop not yet cancelled
        self._every_cycle = tuple(name for name in self.rig.sensor
                                  if abs(cycle_time_s(db, name) - self.period_s) < 1e-9)   # silent at the end
        self.compute_us = StreamStats()       # wall time of decode + control + encode [us], fixed size
        self.compute_cpu_us = StreamStats()   # the same in this thread's CPU time [us]
        self.drain_us = StreamStats()         # realtime: wall time of the tick's bus read and acceptance filter [us]

    def control_tick(self, tick: int, now_s: float, messages: list[can.Message]) -> ControllerOutput:
        """Compute tick ``tick`` at simulated time ``now_s`` [s] from ``messages`` and send the frames."""
        return self.control_frames(tick, now_s, self.frames_of(messages))

    def control_frames(self, tick: int, now_s: float, received: list[tuple[int, bytes]]) -> ControllerOutput:
        """:meth:`control_tick` from the consumed frames ``(id, bytes)`` (:meth:`Node.drain_frames`)."""
        if self._faulty:
            self.bus.now_s = now_s   # the fault layer's windows are in simulated time
        started_cpu = time.thread_time()   # a system call: outside the wall figure, which brackets compute alone
        started = time.perf_counter()
        frames = self.core.compute(tick, now_s, received)
        compute_us = (time.perf_counter() - started) * 1e6
        self.compute_cpu_us.add((time.thread_time() - started_cpu) * 1e6)
        self.compute_us.add(compute_us)
        self.send(frames)
        if self._trace.enabled:
            row = self.core.row()
            self._trace.write([tick, repr(time.monotonic()), repr(now_s), f"{compute_us:.1f}", self.core.fault_flags]
                              + [repr(row[name]) for name in ECU_TRACE_FIELDS[5:]])
        return self.core.output

    def _ack(self, tick: int) -> None:
        self.send([self.codec.encode(self.rig.sync_ack, {"AckTick": tick})])

    def _sync(self, message: can.Message):
        """(tick, stop?) of a RIG_Sync frame, or None if it does not decode."""
        return self._sync_frame(message.arbitration_id, bytes(message.data))

    def _sync_frame(self, arbitration_id: int, data: bytes):
        sync = self.codec.decode(arbitration_id, data, 0.0)
        if sync is None:
            return None
        return int(sync.signals["SyncTick"]), int(sync.signals["RunState"]) == self.protocol.run_state_stop

    # -- lockstep -------------------------------------------------------------------------------------

    def _lockstep(self, stop, startup_timeout_s: float) -> None:
        """Serve RIG_Sync ticks until RunState=Stop, ``stop`` is set, or the plant goes silent."""
        pending: list[can.Message] = []
        last_frame = time.monotonic()
        announced = -READY_INTERVAL_S
        started = False
        while stop is None or not stop.is_set():
            now = time.monotonic()
            if not started and now - announced >= READY_INTERVAL_S:
                # announce readiness until the plant's first RIG_Sync arrives, at a bounded rate: on
                # udp_multicast the ECU reads its own frames back, and an announcement per frame read
                # would flood the bus with itself
                self._ack(self.protocol.ready_tick)
                announced = now
                self.say_once("wait", "waiting for the plant (its first RIG_Sync) ...")
            message = self.bus.recv(timeout=0.2 if started else READY_INTERVAL_S)
            limit = LOCKSTEP_IDLE_TIMEOUT_S if started else startup_timeout_s
            if message is None or message.arbitration_id not in self._wanted:
                if time.monotonic() - last_frame > limit:   # own looped-back frames are not the plant
                    raise HilError(f"EBCM: no frame from the plant for {limit:g} s (lockstep; is `hil plant` "
                                   "running on the same bus?)")
                continue
            last_frame = time.monotonic()
            if message.arbitration_id != self._sync_id:
                pending.append(message)
                continue
            sync = self._sync(message)
            if sync is None:
                continue
            if not started:
                self.say_once("running", "plant found, running")
            started = True
            tick, stopping = sync
            if stopping:
                if self.last_tick >= 0 and tick == self.last_tick:
                    self.end_reason = f"plant's Stop after tick {tick} (lockstep)"
                    return
                self.ignored_syncs += 1
                continue
            if tick != self.last_tick + 1:
                self.ignored_syncs += 1   # a repeated, replayed or out-of-order tick
                if tick == self.last_tick >= 0:
                    self._ack(tick)       # the plant's resend of a tick whose ack it missed: answered, not recomputed
                continue
            self.control_tick(tick, tick * self.period_s, pending)
            pending = []
            self.last_tick = tick
            self._ack(tick)

    # -- realtime -------------------------------------------------------------------------------------

    def _startup(self, clock, stop, timeout_s: float) -> None:
        """Wait until every input message is valid, then start the loop from the present instant.

        Before the loop starts, the frames queued behind the one that made the inputs valid are consumed too: a
        plant that started first (an ECU that compiled its step, --ecu-jit on) has filled the socket meanwhile,
        and the first tick would drain that backlog (~220 frames, 5 ms of compute, a deadline miss)."""
        deadline = time.monotonic() + timeout_s
        core = self.core
        self.say_once("wait", "waiting for valid sensor frames from the plant ...")
        while stop is None or not stop.is_set():
            message = self.bus.recv(timeout=0.05)
            now_s = clock.sim_time_s()
            if message is not None and message.arbitration_id != self._sync_id:
                for arbitration_id, data in self.frames_of([message]):
                    core.supervisor.receive(arbitration_id, data, now_s)
            if core.supervisor.all_valid(core.inputs, now_s):
                now_s = clock.sim_time_s()
                for arbitration_id, data in self.drain_frames():   # the backlog, at the instant it is read
                    if arbitration_id != self._sync_id:
                        core.supervisor.receive(arbitration_id, data, now_s)
                clock.align()
                self.say_once("running", "inputs valid, running")
                return
            if time.monotonic() > deadline:
                missing = ", ".join(core.supervisor.stale_names(core.inputs, now_s))
                raise HilError(f"EBCM: inputs not valid after {timeout_s:g} s: {missing} (is `hil plant` running "
                               "on the same bus?)")

    def _tick(self, tick: int, clock) -> bool:
        now_s = tick * clock.period_s
        started = time.perf_counter()
        received = self.drain_frames()
        self.drain_us.add((time.perf_counter() - started) * 1e6)
        sync_id = self._sync_id
        inputs = []
        for frame in received:
            if frame[0] != sync_id:
                inputs.append(frame)
                continue
            sync = self._sync_frame(*frame)
            if sync is not None and sync[1] and self._stop_at_s is None:
                self._stop_at_s = now_s
        self.control_frames(tick, now_s, inputs)
        self.last_tick = tick
        return self._stop_and_silence(now_s)

    def _stop_and_silence(self, now_s: float) -> bool:
        """Realtime end of run: a Stop seen, no input accepted since, and every input stale now."""
        if self._stop_at_s is None:
            return False
        supervisor, inputs = self.core.supervisor, self.core.inputs
        for name in inputs:
            frame = supervisor.latest_frame(name)
            if frame is not None and frame.time_s > self._stop_at_s:
                self.stops_cancelled += 1   # the plant still talks: that Stop was not its end of run
                self._stop_at_s = None
                return False
        if len(supervisor.stale_names(self._every_cycle, now_s)) == len(self._every_cycle):
            self.end_reason = (f"plant's Stop at t = {self._stop_at_s:.3f} s, then its every-cycle inputs silent "
                               f"(realtime, tick {self.last_tick})")
            return True
        return False

    def close(self) -> None:
        """Flush and close the node's trace and its reaction timeline (idempotent; on every way out)."""
        super().close()
        self.core.reaction.close()

    def _stats(self) -> dict:
        faults = self.bus.layer.stats() if self._faulty else None
        return {**self.core.stats(), "faults": faults, "end_reason": self.end_reason, "last_tick": self.last_tick,
                "ignored_syncs": self.ignored_syncs, "stops_cancelled": self.stops_cancelled,
                "compute_us": self.compute_us.to_dict(), "compute_cpu_us": self.compute_cpu_us.to_dict(),
                "drain_us": self.drain_us.to_dict(), "compiled_step_ready_s": self.core.compile_s}
