"""`hil run --idle-poll`: the ECU's CPU never halts while a realtime run lasts (the kernel's ``idle=poll``, on one core).

A node sleeps between its ticks. When nothing else is runnable, the kernel's idle loop halts the CPU (HLT).
On bare metal that costs a wake-up from a C-state; on a virtual machine it hands the physical core back to the
hypervisor, which runs other work there until the node's timer fires, and the node's tick then starts on a core
whose caches and branch predictors hold someone else's state. Measured here (a cloud VM, the FD ECU tick in one
process, ``benchmarks/bench_ecu_tick.py --sleep-us 900 [--idle-poll]``): a sleep before each tick makes the tick
slower than back to back, and a poller on the core takes most of that back (README, *No CPU halts*).

An RT target never halts the core of its model (dSPACE's and Speedgoat's real-time kernels poll; on Linux
``idle=poll`` with the task on an isolated core, or a ``cpuidle`` driver held in its polling state through
``/dev/cpu_dma_latency``, which this VM's kernel lacks: ``cpuidle`` driver ``none``, so cyclictest's PM-QoS
request changes nothing here). Without the kernel's command line the rig does it from user space, for the
device under test: the runner pins the ECU process to one CPU (:func:`ecu_cpu`, the last of its own affinity)
and :class:`IdlePollers` runs a busy loop on that CPU at ``SCHED_IDLE`` (the lowest class: any SCHED_OTHER or
SCHED_FIFO task that becomes runnable preempts it at once, so it takes CPU from nobody), dying with the runner
(``PR_SET_PDEATHSIG``). Only that CPU: with every CPU polled the VM reads 100 % busy and the host took CPU time
back from it (steal 90 ms in a 40 s US06 leg, against 0 ms), and the nodes missed more deadlines than with none
polled. The plant, the runner and its logger stay free to use every CPU. It needs no privilege.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys

from hil.run.supervise import die_with_parent

POLL_LOOP = "while True:\n    pass\n"   # the poller's whole program: a tight loop with a tiny working set


def _poller_setup(cpu: int, parent_pid: int):
    on_parent_death = die_with_parent(parent_pid, cpu)

    def preexec() -> None:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        on_parent_death()
    return preexec


def ecu_cpu() -> int:
    """The CPU a polled run pins its ECU to: the last of this process's affinity."""
    return max(os.sched_getaffinity(0))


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
