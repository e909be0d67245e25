"""Realtime scheduling of a node process (``--rt-priority N``): SCHED_FIFO at priority N, memory locked.

What a HIL target's realtime OS gives its model task (dSPACE's and VeriStand's RT targets; on Linux a
PREEMPT_RT kernel with the task at a fixed priority): a node at SCHED_FIFO runs as soon as it is runnable
and keeps its CPU until it sleeps, ahead of every SCHED_OTHER process (the logger, a fuzzer, the desktop).
It sleeps to shortly before each deadline and spins the rest (:func:`hil.run.clock.node_clock`, at most a
quarter of a period), so it never holds a CPU for long; the kernel's RT throttling
(``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) keeps the machine usable even if it did.
``mlockall(MCL_CURRENT | MCL_FUTURE)`` keeps the node's pages in RAM, so a tick never waits for a page
fault; where the memory-lock limit refuses it (an unprivileged user's RLIMIT_MEMLOCK), the node runs
unlocked and its stats say so.

Only the two nodes of a realtime run in their own processes take it (`hil run --bus udp_multicast|
socketcan:vcan0 --clock realtime`, `hil ecu`, `hil plant`): the runner and its bus logger stay at
SCHED_OTHER, and threads sharing one interpreter's lock (``--bus virtual``) would only invert priorities.
It needs root, CAP_SYS_NICE or an ``rtprio`` limit (``ulimit -r``); without, it is a one-line error.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os

from hil.errors import HilError

MCL_CURRENT, MCL_FUTURE = 1, 2   # <sys/mman.h>


def priority_range() -> tuple[int, int]:
    """The SCHED_FIFO priorities this system accepts (Linux: 1..99)."""
    return os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)


def check_rt_priority(priority: int) -> None:
    """Refuse at once, before a node builds anything or writes a file, where the system will not give
    SCHED_FIFO ``priority`` (a one-line :class:`HilError`): set it, then back to SCHED_OTHER. The node builds
    itself (imports, codecs, a compiled step) at SCHED_OTHER, so a CPU-bound start-up at a realtime priority
    does not hold off the other node's ticks; :func:`apply_rt_priority` raises it as the loop begins."""
    apply_rt_priority(priority, lock_memory=False)
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def apply_rt_priority(priority: int, *, lock_memory: bool = True) -> dict:
    """Put the calling thread (a node's loop; Linux scheduling is per thread) and the threads it starts from
    then on (the broadcast manager's periodic senders) at SCHED_FIFO ``priority``, and lock the process's memory; returns the node stats' record ``{"policy", "priority", "memory_locked"}``. A refusal by
    the system is a one-line :class:`HilError` naming what it needs."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        raise HilError(f"--rt-priority {priority}: SCHED_FIFO is not permitted here (needs root, CAP_SYS_NICE "
                       "or an rtprio limit: ulimit -r)") from None
    except OSError as exc:
        raise HilError(f"--rt-priority {priority}: cannot set SCHED_FIFO ({exc.strerror or exc})") from None
    return {"policy": "SCHED_FIFO", "priority": priority, "memory_locked": lock_memory and _lock_memory()}


def _lock_memory() -> bool:
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    libc = ctypes.CDLL(name, use_errno=True)
    return libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0

