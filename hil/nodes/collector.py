"""The cyclic garbage collector in a realtime node's loop: its start-up frozen, its collections between ticks.

CPython frees most objects by reference counting; its cyclic collector runs on top of that whenever the
allocations since the last collection pass a threshold (700 by default), wherever the interpreter is at that
instant: inside a tick's decode, control step or encode as likely as anywhere. A collection of the youngest
generation takes tens of µs, of an older one hundreds (measured in the ECU's loop: ``gc`` in its stats), so at
1 kHz an automatic collection is a compute time's p99 and a deadline miss, not a rare event.

:class:`LoopCollector` is what a realtime Python task does about it (Instagram's ``gc.freeze``, the game
loops' "collect in the frame's idle time"):

- at the loop's start it freezes every object built so far (``gc.freeze``: imports, codecs, a compiled step's
  numba and LLVM objects), so no collection ever traverses them again;
- ``between_ticks=True`` (the node loops): it turns the automatic collector off and collects at the end of each
  tick, after the tick's frames are sent and before the node sleeps, by CPython's own rule (a generation whose
  count passed its threshold, the oldest first; ``gc.get_threshold``), so the same collections happen, at an
  instant the tick's deadline does not see;
- it observes every collection (``gc.callbacks``): the count and duration per generation, and how many came
  from anywhere else than the tick's end (the automatic collector; 0 with ``between_ticks``), for the node's
  stats.

Collections never change a result: the loop's values are the same with either policy.
"""
from __future__ import annotations

import gc
import threading
import time

from hil.nodes.streamstats import StreamStats


class LoopCollector:
    """The collector policy of one node loop (``start`` before the loop, ``after_tick`` at each tick's end,
    ``stop`` on every way out; ``stats`` for the node's stats file).

    The collector is the interpreter's, and nodes that are threads of one interpreter (``--bus virtual``) share it:
    it stays off while any of their loops runs (it is turned back on when the last one stops, where it was on
    before the first), and a collection that one loop starts at its tick's end is no collection "elsewhere" for
    the others."""

    _lock = threading.Lock()
    _loops = 0              # the loops of this interpreter between start and stop, between ticks
    _enabled_before = True  # the collector's state when the first of them started
    _collecting = False     # a loop's after_tick is collecting now

    def __init__(self, between_ticks: bool = True):
        self.between_ticks = between_ticks
        self.pause_us = [StreamStats() for _ in range(3)]   # per generation: each collection's duration [us]
        self.elsewhere = 0          # collections no loop started at its tick's end (the automatic collector's)
        self._started_s = 0.0
        self._running = False

    def start(self) -> None:
        gc.freeze()   # start-up objects leave the collector's view: shorter, rarer pauses in the loop
        if self._running:
            return
        gc.callbacks.append(self._observe)
        self._running = True
        if self.between_ticks:
            with LoopCollector._lock:
                if LoopCollector._loops == 0:
                    LoopCollector._enabled_before = gc.isenabled()
                LoopCollector._loops += 1
                gc.disable()

    def after_tick(self) -> None:
        """Collect now what the automatic collector would have at this count (CPython's rule, the oldest
        generation past its threshold first); nothing where no count passed its threshold."""
        if not self.between_ticks:
            return
        counts, thresholds = gc.get_count(), gc.get_threshold()
        for generation in (2, 1, 0):
            if thresholds[generation] and counts[generation] > thresholds[generation]:
                LoopCollector._collecting = True
                try:
                    gc.collect(generation)
                finally:
                    LoopCollector._collecting = False
                return

    def stop(self) -> None:
        if not self._running:
            return
        gc.callbacks.remove(self._observe)
        self._running = False
        if self.between_ticks:
            with LoopCollector._lock:
                LoopCollector._loops -= 1
                if LoopCollector._loops == 0 and LoopCollector._enabled_before:
                    gc.enable()

    def _observe(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._started_s = time.perf_counter()
            return
        self.pause_us[info["generation"]].add((time.perf_counter() - self._started_s) * 1e6)
        if not LoopCollector._collecting:
            self.elsewhere += 1

    def stats(self) -> dict:
        """``{"policy", "collections": [gen0, gen1, gen2], "elsewhere", "max_pause_us", "pause_us": {gen: summary}}``."""
        return {"policy": "between ticks" if self.between_ticks else "automatic",
                "collections": [stats.count for stats in self.pause_us], "elsewhere": self.elsewhere,
                "max_pause_us": max((stats.max for stats in self.pause_us if stats.count), default=0.0),
                "pause_us": {str(generation): stats.to_dict() for generation, stats in enumerate(self.pause_us)
                             if stats.count}}
