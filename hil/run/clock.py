"""Clocks for the rig's fixed-rate loops.

- :class:`RealtimeClock`: absolute deadlines on the monotonic wall clock. Tick k is due at
  t0 + k * period / time_scale: simulated time runs at ``time_scale`` x wall time (K = 1 is true
  real time; K < 1 is slow motion, for slow hardware such as an emulated guest). A tick that
  starts after its deadline plus half a period is a deadline miss; the loop never tries to catch
  up by bunching ticks (it skips to the next deadline), as a production task scheduler would.
- Lockstep runs need no clock: the plant's RIG_Sync frame is the tick.

``spin_s`` (the nodes use 300 us) sleeps to shortly before each deadline and spins the rest.

Wall time is read through an injectable ``now`` function so tests can drive the clock.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from hil.nodes.streamstats import StreamStats


MAX_SKIP_EVENTS = 20   # the skip events a node's stats keep (tick, ticks skipped, lateness)


@dataclass
class TickTiming:
    """Tick start lateness |wake-up - deadline| [us of wall time] as a fixed-size summary, and the misses."""

    lateness_abs_us: StreamStats = field(default_factory=StreamStats)
    misses: int = 0
    skipped: int = 0
    skip_events: list = field(default_factory=list)   # [tick, ticks skipped, lateness ms], the first MAX_SKIP_EVENTS


class RealtimeClock:
    def __init__(self, period_s: float, time_scale: float = 1.0, *, spin_s: float = 0.0,
                 now: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep):
        if not period_s > 0:
            raise ValueError("period must be positive")
        if not time_scale > 0:
            raise ValueError("time scale must be positive")
        self.period_s = period_s            # simulated period [s]
        self.time_scale = time_scale
        self.wall_period_s = period_s / time_scale
        # sleep until spin_s before the deadline, then busy-wait: a CPU woken from idle early is
        # warm and on time (the wake-up latency of an idle virtual CPU is hundreds of microseconds)
        self.spin_s = min(max(spin_s, 0.0), 0.25 * self.wall_period_s)
        self._now = now
        self._sleep = sleep
        self.start_wall_s = now()
        self.tick = -1
        self.timing = TickTiming()

    def sim_time_s(self) -> float:
        """Simulated time elapsed since the clock started [s]."""
        return (self._now() - self.start_wall_s) * self.time_scale

    def deadline_s(self, tick: int) -> float:
        return self.start_wall_s + tick * self.wall_period_s

    def timing_stats(self) -> dict:
        """Deadline misses, skipped ticks and the summary of |lateness| [us] for a node's stats file."""
        return {"deadline_misses": self.timing.misses, "skipped_ticks": self.timing.skipped,
                "skip_events": self.timing.skip_events,
                "ticks_timed": self.timing.lateness_abs_us.count,
                "lateness_abs_us": self.timing.lateness_abs_us.to_dict()}

    def align(self) -> None:
        """Continue from the present instant (after a start-up wait) without counting misses."""
        elapsed = self._now() - self.start_wall_s
        self.tick = max(self.tick, int(elapsed // self.wall_period_s))

    def wait_next(self) -> int:
        """Sleep until the next tick's deadline and return its index."""
        self.tick += 1
        deadline = self.deadline_s(self.tick)
        now = self._now()
        if now < deadline - self.spin_s:
            self._sleep(deadline - self.spin_s - now)
            now = self._now()
        while now < deadline and self.spin_s > 0.0:
            now = self._now()
        if now < deadline:
            self._sleep(deadline - now)
            now = self._now()
        lateness = now - deadline
        if lateness > 0.5 * self.wall_period_s:
            self.timing.misses += 1
            behind = int(lateness // self.wall_period_s)
            if behind >= 1:  # skip the deadlines already passed instead of bunching ticks
                if len(self.timing.skip_events) < MAX_SKIP_EVENTS:   # where a stall was, for its diagnosis
                    self.timing.skip_events.append([self.tick, behind, round(lateness * 1e3, 3)])
                self.tick += behind
                self.timing.skipped += behind
                lateness = now - self.deadline_s(self.tick)
        self.timing.lateness_abs_us.add(abs(lateness) * 1e6)
        return self.tick


def node_clock(period_s: float, time_scale: float = 1.0, *, spin_s: float = 300e-6) -> RealtimeClock:
    """The clock of a node that has its process to itself: sleep, then spin the last 300 us.

    Nodes sharing one interpreter (threads on the virtual bus) use ``spin_s=0``: a spinning
    thread would hold the GIL the other one needs.
    """
    return RealtimeClock(period_s, time_scale, spin_s=spin_s)
