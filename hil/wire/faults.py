"""The fault-insertion layer: a fault-insertion unit between a node and its bus.

:class:`FaultLayer` is the pure part: frames ``(arbitration_id, bytes)`` go in with the simulated
time, the faulted frames come out (dropped, delayed, duplicated, reordered, corrupted, stuck,
forged, replayed), and babble/fuzz frames are made for a time interval. Every decision draws from
one seeded generator per fault (``numpy.random.default_rng([seed, index])``), so the same specs
and seed give the same frames, bit for bit, whatever else the run does. Everything it did is
counted per fault (``kind:target``) in :attr:`FaultLayer.counts`.

Two ways to put it between a node and the bus, one behaviour:

* :class:`FaultLink`, the single-thread lockstep (``hil run`` on virtual, the campaign): the tick
  core's frames pass it in both directions (:func:`hil.nodes.tick.run_ticks` ``link=``); babble
  frames of a tick reach both nodes, as on a shared bus.
* :class:`FaultyBus`, a python-can ``BusABC`` wrapping the ECU's bus (virtual, udp_multicast,
  vcan0; lockstep or realtime): what the ECU sends and what it receives pass the layer; babble is
  sent onto the bus. Its time is the ECU's simulated time (``now_s``, set every tick).

Forged frames carry a valid E2E CRC and the next alive counter, as a node with the data ID (no
secret in Profile 2) would send them: only authentication (SecOC) tells them from genuine ones.
"""
from __future__ import annotations

import bisect
import math
from collections import deque

import can
import numpy as np

from hil.wire.codec import FrameCodec
from hil.wire.e2e import COUNTER_MODULUS, e2e_layout
from hil.wire.faultspec import FaultSpec
from hil.wire.fastcodec import profile2_crc

Frame = tuple[int, bytes]
REPLAY_HISTORY_S = 2.0   # how far back a replay fault can reach [s]


class FaultLayer:
    """Seeded frame faults of ``faults`` (frame kinds only; others are ignored here)."""

    def __init__(self, db, faults: tuple[FaultSpec, ...], seed: int):
        self.db = db
        self.faults = tuple(fault for fault in faults if fault.is_frame_fault)
        self._index = {fault: i for i, fault in enumerate(faults)}
        self.rngs = [np.random.default_rng([int(seed), self._index[fault]]) for fault in self.faults]
        self.codec = FrameCodec(db)           # the forger's: encodes forged frames with a valid CRC
        self._by_id = {message.frame_id: message for message in db.messages}
        self._layout = {message.frame_id: e2e_layout(message) for message in db.messages}
        self._ids = {fault: (None if fault.target == "*" else db.get_message_by_name(fault.target).frame_id)
                     for fault in self.faults}
        self.counts: dict[str, int] = {fault.label: 0 for fault in self.faults}
        self._delayed: dict[str, list[tuple[float, int, Frame]]] = {}   # per direction: (release, sequence, frame)
        self._sequence = 0
        self._reorder: dict[tuple[int, int], Frame] = {}
        self._stuck: dict[tuple[int, int], bytes] = {}
        self._history: dict[int, deque] = {}
        self._babble_from: float | None = None
        self._babble_carry = [0.0] * len(self.faults)
        self._rig_ids = sorted(self._by_id)

    # -- frames through the layer ------------------------------------------------------------------

    def transfer(self, now_s: float, frames, direction: str = "in") -> list[Frame]:
        """The frames that arrive now in ``direction``: ``frames`` after the faults, and the delayed
        frames of that direction now due."""
        out: list[Frame] = []
        for frame in frames:
            frame = (frame[0], bytes(frame[1]))
            produced = [frame]
            for number, fault in enumerate(self.faults):
                if fault.kind == "babble" or not fault.active(now_s):
                    continue
                wanted = self._ids[fault]
                produced = [result for item in produced
                            for result in (self._apply(number, fault, now_s, item, direction)
                                           if wanted is None or item[0] == wanted else (item,))]
            out.extend(produced)
            self._remember(now_s, frame)
        out.extend(self.release(now_s, direction))
        return out

    def release(self, now_s: float, direction: str = "in") -> list[Frame]:
        """Delayed frames of ``direction`` whose time has come, in the order they were due."""
        delayed = self._delayed.get(direction)
        due = []
        while delayed and delayed[0][0] <= now_s + 1e-12:
            due.append(delayed.pop(0)[2])
        return due

    def _remember(self, now_s: float, frame: Frame) -> None:
        if not any(fault.kind == "replay" for fault in self.faults):
            return
        history = self._history.setdefault(frame[0], deque())
        history.append((now_s, frame))
        while history and history[0][0] < now_s - REPLAY_HISTORY_S:
            history.popleft()

    def _count(self, fault: FaultSpec, n: int = 1) -> None:
        self.counts[fault.label] += n

    def _apply(self, number: int, fault: FaultSpec, now_s: float, frame: Frame,
               direction: str) -> tuple[Frame, ...]:
        rng = self.rngs[number]
        kind = fault.kind
        if kind == "stuck":
            return self._stuck_frame(number, fault, rng, frame)
        if rng.random() >= fault.probability:
            return (frame,)
        if kind == "drop":
            self._count(fault)
            return ()
        if kind == "duplicate":
            self._count(fault)
            return frame, frame
        if kind == "corrupt":
            data = bytearray(frame[1])
            if not data:
                return (frame,)
            for bit in rng.choice(len(data) * 8, size=min(int(fault.value), len(data) * 8), replace=False):
                data[int(bit) // 8] ^= 1 << (int(bit) % 8)
            self._count(fault)
            return ((frame[0], bytes(data)),)
        if kind == "delay":
            self._count(fault)
            release = now_s + fault.delay_s
            bisect.insort(self._delayed.setdefault(direction, []), (release, self._sequence, frame))
            self._sequence += 1
            return ()
        if kind == "reorder":
            key = (number, frame[0])
            held = self._reorder.pop(key, None)
            if held is None:
                self._reorder[key] = frame
                return ()
            self._count(fault)
            return frame, held
        if kind == "forge":
            forged = self._forged(fault, frame)
            if forged is None:
                return (frame,)
            self._count(fault)
            return frame, forged
        if kind == "replay":
            history = self._history.get(frame[0], ())
            old = [item for t, item in history if t <= now_s - fault.delay_s]
            if not old:
                return (frame,)
            self._count(fault)
            return frame, old[-1]
        return (frame,)

    def _stuck_frame(self, number: int, fault: FaultSpec, rng, frame: Frame) -> tuple[Frame, ...]:
        key = (number, frame[0])
        held = self._stuck.get(key)
        if held is None:
            self._stuck[key] = frame[1]
            return (frame,)
        if rng.random() >= fault.probability:
            return (frame,)
        self._count(fault)
        layout = self._layout.get(frame[0])
        if fault.mode == "hold" or layout is None or len(held) < 2:
            return ((frame[0], held),)
        data = bytearray(held)   # the held payload with this frame's alive counter and a valid CRC
        data[1] = (data[1] & 0xF0) | (frame[1][1] & 0x0F)
        data[0] = profile2_crc(bytes(data), layout.data_id)
        return ((frame[0], bytes(data)),)

    def _forged(self, fault: FaultSpec, frame: Frame) -> Frame | None:
        message = self._by_id.get(frame[0])
        layout = self._layout.get(frame[0])
        if message is None or len(frame[1]) != message.length:
            return None
        try:
            decoded = message.decode(frame[1], decode_choices=False, scaling=True)
        except Exception:   # a frame another fault already corrupted: nothing to forge from
            return None
        payload = self.codec.payload_signals(message.name)
        signals = {name: float(decoded[name]) * fault.value for name in payload}
        signals.update(dict(fault.signals))
        counter = None
        if layout is not None:
            counter = (int(decoded[layout.counter_signal]) + 1) % COUNTER_MODULUS
        return self.codec.encode(message.name, signals, clamp=True, counter=counter)

    # -- babble and fuzz ---------------------------------------------------------------------------

    def babble(self, now_s: float) -> list[Frame]:
        """Babble/fuzz frames for the interval since the last call (none on the first)."""
        start, self._babble_from = self._babble_from, now_s
        if start is None or now_s <= start:
            return []
        frames: list[Frame] = []
        for number, fault in enumerate(self.faults):
            if fault.kind != "babble":
                continue
            overlap = min(now_s, fault.window[1]) - max(start, fault.window[0])
            if overlap <= 0:
                continue
            self._babble_carry[number] += fault.rate_hz * overlap
            count = int(math.floor(self._babble_carry[number] + 1e-9))
            self._babble_carry[number] -= count
            rng = self.rngs[number]
            wanted = self._ids[fault]
            for _ in range(count):
                if wanted is not None:
                    frame_id, length = wanted, self._by_id[wanted].length
                else:   # fuzz: half the rig's own IDs, half any 11-bit ID; any DLC
                    frame_id = (self._rig_ids[int(rng.integers(len(self._rig_ids)))] if rng.random() < 0.5
                                else int(rng.integers(0x800)))
                    length = int(rng.integers(9))
                frames.append((frame_id, rng.integers(0, 256, length, dtype=np.uint8).tobytes()))
            self._count(fault, count)
        return frames

    def stats(self) -> dict:
        return {"counts": dict(sorted(self.counts.items())),
                "held_at_end": sum(len(frames) for frames in self._delayed.values())}


class FaultLink:
    """The fault layer between the plant and the ECU cores of the single-thread lockstep.

    ``to_ecu`` / ``to_plant`` are the two directions of a tick (:func:`hil.nodes.tick.run_ticks`);
    the babble frames of a tick go to both nodes (and, once, to the bus log: :attr:`on_bus`).
    """

    def __init__(self, layer: FaultLayer):
        self.layer = layer
        self._babble: list[Frame] = []

    def to_ecu(self, now_s: float, frames) -> list[Frame]:
        self._babble = self.layer.babble(now_s)
        return self.layer.transfer(now_s, frames, "ecu") + self._babble

    def to_plant(self, now_s: float, frames) -> list[Frame]:
        return self.layer.transfer(now_s, frames, "plant") + self._babble

    def on_bus(self, to_ecu: list[Frame], to_plant: list[Frame]) -> tuple[list[Frame], list[Frame]]:
        """The frames of a tick as the bus carried them (each babble frame once)."""
        return to_ecu, to_plant[:len(to_plant) - len(self._babble)]


class FaultyBus(can.BusABC):
    """A python-can bus that puts a :class:`FaultLayer` between its owner and ``inner``.

    Frames sent pass the layer before they reach ``inner``; frames received pass it before the
    owner gets them; babble frames are sent onto ``inner`` (and, where ``inner`` does not loop a
    sender's frames back, handed to the owner too). ``now_s`` is the simulated time the owner sets.
    """

    def __init__(self, inner: can.BusABC, layer: FaultLayer, *, loops_back: bool = False):
        self.inner = inner
        self.layer = layer
        self.loops_back = loops_back
        self.now_s = 0.0
        self._pending: deque = deque()
        self.channel_info = f"faults over {getattr(inner, 'channel_info', 'a bus')}"
        super().__init__(channel=getattr(inner, "channel", None))

    def _tick(self) -> None:
        for frame in self.layer.babble(self.now_s):
            self._send_raw(frame)
            if not self.loops_back:
                self._pending.append(frame)
        for frame in self.layer.release(self.now_s, "out"):
            self._send_raw(frame)
        self._pending.extend(self.layer.release(self.now_s, "in"))

    def _send_raw(self, frame: Frame) -> None:
        self.inner.send(can.Message(arbitration_id=frame[0], data=frame[1], is_extended_id=False))

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._tick()
        for frame in self.layer.transfer(self.now_s, [(msg.arbitration_id, bytes(msg.data))], "out"):
            self._send_raw(frame)

    def _recv_internal(self, timeout: float | None):
        self._tick()
        if self._pending:
            frame = self._pending.popleft()
            return can.Message(arbitration_id=frame[0], data=frame[1], is_extended_id=False,
                               timestamp=0.0), False
        wait = timeout
        while True:   # a dropped frame must not end a drain while more wait in the inner bus
            message = self.inner.recv(wait)
            if message is None:
                return None, False
            if message.is_error_frame or message.is_remote_frame:
                return message, False
            frames = self.layer.transfer(self.now_s, [(message.arbitration_id, bytes(message.data))], "in")
            if frames:
                break
            wait = 0.0
        first, rest = frames[0], frames[1:]
        self._pending.extend(rest)
        return can.Message(arbitration_id=first[0], data=first[1], is_extended_id=False,
                           timestamp=message.timestamp), False

    def set_filters(self, filters=None) -> None:
        self._filters = None              # the inner bus filters; the wrapper passes what it gets
        self.inner.set_filters(filters)

    def send_periodic(self, *args, **kwargs):
        return self.inner.send_periodic(*args, **kwargs)

    def shutdown(self) -> None:
        super().shutdown()
        self.inner.shutdown()
