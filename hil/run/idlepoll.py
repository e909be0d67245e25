"""`hil run --idle-poll`: no CPU halts while a realtime run lasts (what the kernel's ``idle=poll`` does).

A node sleeps between its ticks. When nothing else is runnable, the kernel's idle loop halts the CPU (HLT).
On bare metal that costs a wake-up from a C-state; on a virtual machine it hands the physical core back to the
hypervisor, which runs other guests' work there until the node's timer fires, and the node's tick then starts
on a core whose caches and branch predictors hold someone else's state. Measured here (a cloud VM, FD ECU tick
in one process, `benchmarks/bench_ecu_tick.py` style): back to back p50 / p99 73 / 103 µs; sleeping 0.9 ms
before each tick 85–99 / 145–170 µs; the same sleep with a poller on the core 79 / 115–119 µs.

An RT target never halts its cores (dSPACE's and Speedgoat's real-time kernels poll; on Linux ``idle=poll``, or
a ``cpuidle`` driver held in its polling state through ``/dev/cpu_dma_latency``, which this VM's kernel lacks:
``cpuidle`` driver ``none``, so the PM-QoS request of cyclictest changes nothing here). Without access to the
kernel's command line, the rig does it from user space: :class:`IdlePollers` starts one busy loop per CPU of
the runner's affinity, pinned to that CPU, at ``SCHED_IDLE`` (the lowest class: any SCHED_OTHER or SCHED_FIFO
task that becomes runnable preempts it at once, so it takes CPU from nobody), dying with the runner
(``PR_SET_PDEATHSIG``). The cost: every CPU reads 100 % busy for the run's length. It needs no privilege.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys

from hil.run.supervise import die_with_parent

POLL_LOOP = "while True:\n    pass\n"   # the poller's whole program: a tight loop with a tiny working set


def _poller_setup(cpu: int, parent_pid: int):
    on_parent_death = die_with_parent(parent_pid)

    def preexec() -> None:
        os.sched_setaffinity(0, {cpu})
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        on_parent_death()
    return preexec


class IdlePollers:
    """One SCHED_IDLE busy loop per CPU of this process's affinity, from construction to :meth:`stop`."""

    def __init__(self) -> None:
        self.cpus = sorted(os.sched_getaffinity(0))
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
