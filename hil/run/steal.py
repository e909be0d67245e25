"""The hypervisor's steal time over a realtime run: how much of the machine's CPU time the host took back.

On a virtual machine the host may run other guests on the physical cores behind this VM's vCPUs. The guest kernel
counts the time its vCPUs were runnable but not running as *steal* (``/proc/stat``, the eighth value of the ``cpu``
line, in ``USER_HZ`` ticks). A realtime figure of the rig (deadline misses, cycle jitter, the ECU's compute) measured
while the host stole time measures the host as much as the rig: on this project's 2-vCPU VM the same code and
interpreter gave an FD ECU compute p99 of 63 us in a quiet hour and 120-205 us in one with 0.2-1.3 s of steal in
a 3.7 s loop (README, *The host's steal time*). So every realtime run records it beside its figures
(``summary.json`` ``host_steal``; the report's header row, :func:`hil.analysis.conditions.steal_label`), and a
reader can tell a slow rig from a busy host.

Only the whole machine's steal is read (not the nodes' CPUs alone), in steps of one ``USER_HZ`` tick (10 ms here);
off a VM, or where ``/proc/stat`` has no steal column, it is 0 or absent. Other contention the guest cannot see
(a sibling hyperthread, the shared cache, memory bandwidth, the core's clock) is not in it: a few minutes after
those runs one with 20 ms of steal in 3.7 s still had an ECU compute p50 of 100 us, twice a quiet hour's. So a
high steal says the host was busy; a low one does not say it was quiet.
"""
from __future__ import annotations

import os
import time

PROC_STAT = "/proc/stat"


def read_cpu_times(path: str = PROC_STAT) -> tuple[float, float] | None:
    """``(steal, total)`` CPU time of the whole machine so far [s] from ``path``'s ``cpu`` line; None when it cannot be
    read or has no steal column (the kernel's order: user nice system idle iowait irq softirq steal ...)."""
    try:
        with open(path) as handle:
            fields = handle.readline().split()
    except OSError:
        return None
    if len(fields) < 9 or fields[0] != "cpu":
        return None
    try:
        ticks = [int(value) for value in fields[1:9]]
    except ValueError:
        return None
    hz = os.sysconf("SC_CLK_TCK")
    return ticks[7] / hz, sum(ticks) / hz


class StealMeter:
    """The steal time from construction to :meth:`stop`, as a record for ``summary.json``."""

    def __init__(self, path: str = PROC_STAT):
        self.path = path
        self._start = read_cpu_times(path)
        self._started_s = time.monotonic()

    def stop(self) -> dict | None:
        """``{"steal_ms", "wall_s", "cpu_s", "share"}``: the steal [ms], the interval [s], the machine's CPU time in it
        [s] and the steal's share of that CPU time; None if ``/proc/stat`` gave no steal at either end."""
        end = read_cpu_times(self.path)
        wall_s = time.monotonic() - self._started_s
        if self._start is None or end is None:
            return None
        steal_s, cpu_s = end[0] - self._start[0], end[1] - self._start[1]
        return {"steal_ms": round(steal_s * 1e3, 3), "wall_s": round(wall_s, 3), "cpu_s": round(cpu_s, 3),
                "share": round(steal_s / cpu_s, 5) if cpu_s > 0 else 0.0}
