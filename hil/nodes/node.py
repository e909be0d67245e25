"""The template of a rig node on a bus (python-can's ``BusABC`` is the model).

:class:`Node` owns what every node does the same way: the bus connection and the IDs it consumes,
start-up, the stop event, the garbage collector of a realtime loop (:mod:`hil.nodes.collector`: start-up
frozen, collections at the ticks' ends), the node's own trace, its stats,
close and flush. The ECU and the plant fill in the hooks:

- ``_lockstep(stop, startup_timeout_s)``: the whole lockstep exchange (the plant is the master);
- ``_startup(clock, stop, timeout_s)``: before a realtime loop, until the peer is there;
- ``_tick(tick, clock) -> bool``: one realtime tick; True when the run has ended;
- ``_finish()``: on every way out (the plant sends RunState=Stop and stops its periodic tasks);
- ``_stats() -> dict``: the node's own figures for its stats file.

The tick itself is not here: it is the tick core's (:mod:`hil.nodes.tick`); a node only moves
its frames between the core and the bus.
"""
from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import Callable

import can

from hil.nodes.collector import LoopCollector
from hil.nodes.trace import NodeTrace
from hil.wire.bus import FrameReader, accepted_frames, consume_only, fd_frame_ids, send_frame

Frame = tuple[int, bytes]


class Node:
    who = "node"
    trace_fields: tuple[str, ...] = ()

    def __init__(self, bus: can.BusABC, db, consumes: tuple[str, ...], *, trace_path: Path | None = None,
                 notice: Callable[[str], None] | None = None, trace_every: int = 1):
        self.bus = bus
        self.db = db
        self._wanted = consume_only(bus, db, consumes)
        self._reader = FrameReader(bus, self._wanted)   # the realtime drain: consumed frames only
        self._fd_ids = fd_frame_ids(db)
        self._trace = NodeTrace(trace_path, self.trace_fields, every=trace_every)
        self._notice = notice
        self._noticed: set[str] = set()
        self.startup_wait_s = 0.0
        self.collector = LoopCollector()

    # -- the template ------------------------------------------------------------------------------

    def run(self, clock=None, stop: threading.Event | None = None, startup_timeout_s: float = 120.0) -> None:
        """Lockstep without a clock, realtime on ``clock``'s deadlines, until the run ends or ``stop``."""
        try:
            if clock is None:
                self._lockstep(stop, startup_timeout_s)
                return
            started = time.monotonic()
            self._startup(clock, stop, startup_timeout_s)
            self.startup_wait_s = time.monotonic() - started
            collector = self.collector
            collector.start()
            try:
                while stop is None or not stop.is_set():
                    if self._tick(clock.wait_next(), clock):
                        return
                    collector.after_tick()   # the tick's frames are sent: its deadline does not see this
            finally:
                collector.stop()
        finally:
            self._finish()

    def stats_dict(self, clock=None) -> dict:
        stats = {"startup_wait_s": self.startup_wait_s, **self._stats(),
                 "undecodable_datagrams": self._reader.undecodable}   # udp_multicast datagrams that held no frame
        if clock is not None:
            stats.update(clock.timing_stats())
            stats["gc"] = self.collector.stats()
        return stats

    def close(self) -> None:
        """Flush and close the node's trace (idempotent; on every way out)."""
        self._trace.close()

    # -- pieces the hooks use ----------------------------------------------------------------------

    def say_once(self, key: str, text: str) -> None:
        """Tell the user something once (e.g. that the node waits for its peer)."""
        if self._notice is not None and key not in self._noticed:
            self._noticed.add(key)
            self._notice(text)

    def send(self, frames) -> None:
        fd_ids = self._fd_ids
        for arbitration_id, data in frames:
            send_frame(self.bus, arbitration_id, data, self.who, arbitration_id in fd_ids)

    def frames_of(self, messages) -> list[Frame]:
        """``(id, bytes)`` of the received messages this node consumes (udp_multicast also loops a
        node's own frames back; standard-ID data frames only, as SocketCAN's kernel filters pass them)."""
        return accepted_frames(messages, self._wanted)

    def drain_frames(self) -> list[Frame]:
        """The consumed frames waiting on the bus, without blocking (:class:`hil.wire.bus.FrameReader`: on
        udp_multicast, a frame of another ID is dropped at the socket before any object is built)."""
        return self._reader.drain()

    def write_trace_row(self, row: list) -> None:
        if self._trace.enabled:
            self._trace.write(row)

    # -- hooks -------------------------------------------------------------------------------------

    def _lockstep(self, stop, startup_timeout_s: float) -> None:
        raise NotImplementedError

    def _startup(self, clock, stop, timeout_s: float) -> None:
        raise NotImplementedError

    def _tick(self, tick: int, clock) -> bool:
        raise NotImplementedError

    def _finish(self) -> None:
        """Nothing to undo by default."""

    def _stats(self) -> dict:
        return {}


def stderr_notice(who: str) -> Callable[[str], None]:
    """A node's notices for a person at a terminal: one line on stderr, prefixed with the node."""
    def notice(text: str) -> None:
        print(f"hil {who}: {text}", file=sys.stderr, flush=True)
    return notice
