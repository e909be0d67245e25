"""`hil run --idle-poll`: the ECU's CPU never halts while a realtime run lasts (the kernel's ``idle=poll``, on one core).

A node sleeps between its ticks. When nothing else is runnable, the kernel's idle loop halts the CPU (HLT).
On bare metal that costs a wake-up from a C-state; on a virtual machine it hands the physical core back to the
hypervisor, which runs other work there until the node's timer fires, and the node's tick then starts on a core
whose caches and branch predictors hold someone else's state. Measured here (a cloud VM, the FD ECU tick in one
process, ``benchmarks/bench_ecu_tick.py --sleep-us 900 [--idle-poll]``): a sleep before each tick makes the tick
slower than back to back, and a poller on the core takes most of that back (README, *No CPU halts*).

A realtime target keeps the core of its model from idling (on Linux: ``idle=poll`` with the task on an isolated
core, or a ``cpuidle`` driver held in its polling state through
``/dev/cpu_dma_latency``, which this VM's kernel lacks: ``cpuidle`` driver ``none``, so cyclictest's PM-QoS
request changes nothing here). Without the kernel's command line the rig does it from user space, for the
device under test (``--idle-poll`` or ``--idle-poll ecu``): the runner pins the ECU process to one CPU (the
last of its own affinity) and :class:`IdlePollers` runs a busy loop on that CPU at ``SCHED_IDLE`` (the lowest
class: any SCHED_OTHER or SCHED_FIFO task that becomes runnable preempts it at once, so it takes CPU from
nobody), dying with the runner (``PR_SET_PDEATHSIG``); the plant, the runner and its logger stay free to use
every CPU. A node run by hand polls its own CPU (``hil ecu --idle-poll [CPU]``, ``hil plant --idle-poll [CPU]``:
it pins itself to that CPU, default the last of its affinity, and one poller runs there while its loop does).
``--idle-poll all`` polls every CPU instead, no node pinned: it gave the lowest compute figures of a
quiet half hour, not of later ones, and the nodes missed more deadlines; the VM then reads 100 % busy, and the host
may take CPU time back from it (90 ms of steal on one US06 leg, not seen in later runs: README, *No CPU halts*).
It needs no privilege.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys

from hil.errors import HilError
from hil.run.supervise import die_with_parent, pinned

POLL_LOOP = "while True:\n    pass\n"   # the poller's whole program: a tight loop with a tiny working set
LOCKSTEP_REFUSAL = ("--idle-poll is for --clock realtime: a lockstep node waits for its peer's frame, not for "
                    "a deadline")


def _poller_setup(cpu: int, parent_pid: int):
    pin_and_tie = pinned(cpu, die_with_parent(parent_pid))

    def preexec() -> None:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        pin_and_tie()
    return preexec


def polled_cpus(mode: str) -> tuple[dict[str, int], list[int]]:
    """``(pin, cpus)`` of ``--idle-poll mode``: the nodes to pin (``{"ecu": cpu}``) and the CPUs to poll. ``ecu``:
    the ECU on the last CPU of this process's affinity, and only that one polled; ``all``: every CPU of it polled,
    no node pinned."""
    cpus = sorted(os.sched_getaffinity(0))
    if mode == "all":
        return {}, cpus
    return {"ecu": cpus[-1]}, cpus[-1:]


def node_cpu(requested: int) -> int:
    """The CPU a node run by hand (``hil ecu --idle-poll [CPU]``, ``hil plant …``) pins itself to and polls: ``requested``,
    or the last CPU of this process's affinity for -1 (the bare option); one it may not run on is a one-line error."""
    cpus = sorted(os.sched_getaffinity(0))
    if requested == -1:
        return cpus[-1]
    if requested not in cpus:
        raise HilError(f"--idle-poll {requested}: not a CPU this process may run on ({', '.join(map(str, cpus))})")
    return requested


class IdlePollers:
    """One SCHED_IDLE busy loop on each of ``cpus``, from construction to :meth:`stop`."""

    def __init__(self, cpus) -> None:
        self.cpus = sorted(cpus)
        self.processes: list[subprocess.Popen] = []
        try:
            for cpu in self.cpus:
                self.processes.append(subprocess.Popen(
                    [sys.executable, "-S", "-c", POLL_LOOP], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL, preexec_fn=_poller_setup(cpu, os.getpid())))
        except BaseException:
            self.stop()
            raise

    def stop(self) -> None:
        """End every poller (idempotent)."""
        for process in self.processes:
            if process.poll() is None:
                process.send_signal(signal.SIGKILL)
        for process in self.processes:
            process.wait()
