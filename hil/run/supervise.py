"""Node processes of a bus run: start them (they die with their parent), watch them, stop them.

Across processes (SocketCAN, udp_multicast) the ECU and the plant run as ``python -m hil ecu`` /
``python -m hil plant``, started from :meth:`hil.run.config.RunConfig.to_argv`. Each child asks
the kernel for SIGTERM when its parent dies (``PR_SET_PDEATHSIG``), so a runner killed with
SIGKILL leaves no orphan writing into the run folder; SIGTERM makes a node flush and close its logs.
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

from hil.errors import HilError

PR_SET_PDEATHSIG = 1   # linux/prctl.h


def _die_with_parent(parent_pid: int) -> Callable[[], None]:
    def preexec() -> None:
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        except (OSError, AttributeError):
            return
        if os.getppid() != parent_pid:   # the parent died before prctl took effect
            os.kill(os.getpid(), signal.SIGTERM)
    return preexec


class NodeProcesses:
    """The two node processes of a run, their stderr files in the run folder, and their supervision."""

    def __init__(self, commands: dict[str, list[str]], out: Path):
        self.out = out
        self.processes: dict[str, subprocess.Popen] = {}
        self._logs = {}
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        preexec = _die_with_parent(os.getpid()) if sys.platform.startswith("linux") else None
        try:
            for kind, argv in commands.items():
                self._logs[kind] = open(out / f"{kind}.stderr", "w")
                self.processes[kind] = subprocess.Popen([sys.executable, "-m", "hil", *argv],
                                                        stdout=subprocess.DEVNULL, stderr=self._logs[kind],
                                                        env=env, preexec_fn=preexec)
        except BaseException:
            self.stop()
            raise

    def wait(self, timeout_s: float, on_poll: Callable[[], None] | None = None) -> None:
        """Wait for the plant to finish and the ECU to follow; if either dies, stop the other and say why."""
        processes = self.processes
        deadline = time.monotonic() + timeout_s
        while True:
            for kind, process in processes.items():
                code = process.poll()
                if code not in (None, 0):
                    other = "plant" if kind == "ecu" else "ecu"
                    if processes[other].poll() is None:
                        processes[other].send_signal(signal.SIGTERM)
                    raise HilError(f"{kind} process failed (exit {code}): {_last_line(self.out / f'{kind}.stderr')}")
            if all(process.poll() == 0 for process in processes.values()):
                return
            if processes["plant"].poll() == 0 and processes["ecu"].poll() is None:
                try:
                    processes["ecu"].wait(timeout=15.0)
                    continue
                except subprocess.TimeoutExpired:
                    raise HilError("ecu process did not stop after the plant finished") from None
            if time.monotonic() > deadline:
                raise HilError(f"run did not finish within {timeout_s:g} s")
            if on_poll is not None:
                on_poll()
            time.sleep(0.05)

    def stop(self) -> None:
        """SIGTERM what still runs (the nodes flush their logs), SIGKILL after 10 s; close the stderr files."""
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for process in self.processes.values():
            try:
                process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        for handle in self._logs.values():
            handle.close()


def _last_line(path: Path) -> str:
    try:
        lines = [line.strip() for line in path.read_text().splitlines() if line.strip()]
    except OSError:
        return "no output"
    return lines[-1] if lines else "no output"
