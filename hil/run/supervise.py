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


def die_with_parent(parent_pid: int) -> Callable[[], None]:
    """The child's preexec hook: SIGTERM when ``parent_pid`` dies."""
    def preexec() -> None:
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        except (OSError, AttributeError):
            return
        if os.getppid() != parent_pid:   # the parent died before prctl took effect
            os.kill(os.getpid(), signal.SIGTERM)
    return preexec


def pinned(cpu: int | None, then: Callable[[], None]) -> Callable[[], None]:
    """A preexec hook that pins the child to ``cpu`` (None: leaves its affinity) and then runs ``then``."""
    if cpu is None:
        return then

    def preexec() -> None:
        os.sched_setaffinity(0, {cpu})
        then()
    return preexec


class NodeProcesses:
    """The two node processes of a run, their stderr files in the run folder, and their supervision."""

    def __init__(self, commands: dict[str, list[str]], out: Path, pin: dict[str, int] | None = None):
        """``pin``: the CPU each named node runs on (set before its program starts; a restart keeps it)."""
        self.out = out
        self.pin = dict(pin or {})
        self.processes: dict[str, subprocess.Popen] = {}
        self._logs = {}
        self._expected_exit: set[str] = set()   # nodes a node fault killed: their exit is no failure
        self._retired: list = []                # (process, log) of nodes replaced by a restart
        try:
            for kind, argv in commands.items():
                self._start(kind, argv, out)
        except BaseException:
            self.stop()
            raise

    def _start(self, kind: str, argv: list[str], folder: Path) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        preexec = (pinned(self.pin.get(kind), die_with_parent(os.getpid())) if sys.platform.startswith("linux")
                   else None)
        self._logs[kind] = open(folder / f"{kind}.stderr", "w")
        self.processes[kind] = subprocess.Popen([sys.executable, "-m", "hil", *argv], stdout=subprocess.DEVNULL,
                                                stderr=self._logs[kind], env=env, preexec_fn=preexec)

    def expect_exit(self, kind: str) -> None:
        """The next exit of ``kind`` is a node fault's doing (a kill), not a failure."""
        self._expected_exit.add(kind)

    def respawn(self, kind: str, argv: list[str], folder: Path) -> None:
        """Start ``kind`` afresh (a restart), its stderr in ``folder``; the old process was killed."""
        self._retired.append((self.processes[kind], self._logs[kind]))
        self._expected_exit.discard(kind)
        self._start(kind, argv, folder)

    def _done(self, kind: str) -> bool:
        code = self.processes[kind].poll()
        return code == 0 or (code is not None and kind in self._expected_exit)

    def wait(self, timeout_s: float, on_poll: Callable[[], None] | None = None, poll_s=lambda: 0.05) -> None:
        """Wait for the plant to finish and the ECU to follow; if either dies, stop the other and say why."""
        processes = self.processes
        deadline = time.monotonic() + timeout_s
        while True:
            for kind, process in processes.items():
                code = process.poll()
                if code not in (None, 0) and kind not in self._expected_exit:
                    other = "plant" if kind == "ecu" else "ecu"
                    if processes[other].poll() is None:
                        processes[other].send_signal(signal.SIGTERM)
                    raise HilError(f"{kind} process failed (exit {code}): {_last_line(self.out / f'{kind}.stderr')}")
            if all(self._done(kind) for kind in processes):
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
            time.sleep(poll_s())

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
        for handle in [*self._logs.values(), *(log for _, log in self._retired)]:
            handle.close()


def _last_line(path: Path) -> str:
    try:
        lines = [line.strip() for line in path.read_text().splitlines() if line.strip()]
    except OSError:
        return "no output"
    return lines[-1] if lines else "no output"
