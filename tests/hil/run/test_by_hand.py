"""Nodes by hand: `hil ecu --out D` and `hil plant SCENARIO --out D` as separate processes (the
three-terminal workflow), then `hil report D` assembles the run folder `hil run` would have written.
Also: an interrupted `hil run` is reported from what it logged, and the report says so at the top.

The by-hand pairs run on udp_multicast inside a network namespace the test creates (only `lo`, with
a route for 224.0.0.0/4; the rig's hop limit 0 keeps frames on the host) and deletes afterwards.
"""
from __future__ import annotations

import json
import os
import pty
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import pytest

from hil.run.runlog import read_trace
from hil.wire.dbc import default_dbc_path, load_dbc
from hil.wire.signals import rig_messages

UDP_GROUP = "239.74.163.2"


def _env() -> dict[str, str]:
    env = {key: value for key, value in os.environ.items() if not key.startswith("CAN_")}
    env.update(PYTHONUNBUFFERED="1", PYTHONDONTWRITEBYTECODE="1")
    return env




def hil(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hil", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env=_env())


class PtyReader:
    """A pseudo-terminal for a child's stderr (so the child sees a tty), read in a thread."""

    def __init__(self):
        self.master, self.slave = pty.openpty()
        self.chunks: list[bytes] = []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        while True:
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            if not data:
                return
            self.chunks.append(data)

    def close_slave(self):
        os.close(self.slave)

    def wait_for(self, text: str, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in b"".join(self.chunks).decode(errors="replace"):
                return True
            time.sleep(0.05)
        return False

    def text(self) -> str:
        self.thread.join(timeout=5)
        os.close(self.master)
        return b"".join(self.chunks).decode(errors="replace")


class ByHand:
    """The three terminals: `hil ecu`, `hil plant` and (optionally) a bus logger, in one namespace."""

    def __init__(self, namespace: str, out: Path, cwd: Path, *, clock: str, time_scale: float = 1.0,
                 bus_log: bool, scenario: str = "emergency", plant_first: bool = False, dbc: str | None = None,
                 ecu_options: tuple[str, ...] = ()):
        self.netns = ["ip", "netns", "exec", namespace]
        self.out, self.cwd = out, cwd
        self.logger = None
        if bus_log:
            out.mkdir(parents=True, exist_ok=True)
            self.logger = subprocess.Popen([*self.netns, sys.executable, "-m", "can.logger", "-i", "udp_multicast",
                                            "-c", UDP_GROUP, "-f", str(out / "bus.log")],
                                           cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                           env=_env())
            first = self.logger.stdout.readline()
            assert "Connected to" in first, first
        common = ["--bus", "udp_multicast", "--clock", clock, "--time-scale", repr(time_scale), "--out", str(out)]
        if dbc is not None:
            common += ["--dbc", dbc]
        self.ecu = None
        self.ecu_options = ecu_options
        if not plant_first:
            self._start_ecu(common)
        self.tty = PtyReader()
        self.plant = subprocess.Popen([*self.netns, sys.executable, "-m", "hil", "plant", scenario, *common],
                                      cwd=cwd, stdout=subprocess.DEVNULL, stderr=self.tty.slave, env=_env())
        self.tty.close_slave()
        if plant_first:
            assert self.tty.wait_for("hil plant: waiting for the ECU", 120), "the plant never got ready"
            self._start_ecu(common)

    def _start_ecu(self, common: list[str]) -> None:
        self.ecu = subprocess.Popen([*self.netns, sys.executable, "-m", "hil", "ecu", *common, *self.ecu_options],
                                    cwd=self.cwd,
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=_env())

    def wait(self, timeout_s: float = 300) -> tuple[int, int]:
        plant_code = self.plant.wait(timeout=timeout_s)
        _, self.ecu_stderr = self.ecu.communicate(timeout=60)
        self.plant_stderr = self.tty.text()
        if self.logger is not None:
            time.sleep(0.3)   # the last frames reach the logger
            self.logger.send_signal(signal.SIGINT)
            self.logger.communicate(timeout=30)
        return plant_code, self.ecu.returncode

    def kill_all(self):
        for process in (self.plant, self.ecu, self.logger):  # only left running if the test failed
            if process is not None and process.poll() is None:
                process.kill()
                process.wait()


FD_DBC = str(default_dbc_path().with_name("brake_hil_fd.dbc"))
PROFILES = [pytest.param(None, id="classical"), pytest.param(FD_DBC, id="fd")]


def _sim_summary(folder: Path, dbc: str | None) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    result = hil("sim", "emergency", "--out", str(folder / "run"), "--no-report", "--quiet",
                 *(["--dbc", dbc] if dbc else []), cwd=folder)
    assert result.returncode == 0, result.stderr
    return json.loads((folder / "run" / "summary.json").read_text())


@pytest.fixture(scope="module")
def sim_reference(tmp_path_factory) -> dict:
    return _sim_summary(tmp_path_factory.mktemp("sim"), None)


def _report(out: Path, cwd: Path) -> tuple[subprocess.CompletedProcess, dict, str]:
    result = hil("report", str(out), cwd=cwd)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == str(out / "report.md")
    return result, json.loads((out / "summary.json").read_text()), (out / "report.md").read_text()


def _pollers() -> list[int]:
    """The pids of every idle poller running on this machine (hil.run.idlepoll's program)."""
    from hil.run.idlepoll import POLL_LOOP

    found = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and (entry / "cmdline").read_bytes().split(b"\0")[-2:-1] == [POLL_LOOP.encode()]:
                found.append(int(entry.name))
        except OSError:
            continue
    return found


@pytest.mark.netns
def test_by_hand_the_ecu_polls_its_own_cpu_with_idle_poll_and_leaves_no_poller(tmp_path, namespace):
    """`hil ecu --idle-poll` by hand: the ECU pinned to the last CPU it may run on, one SCHED_IDLE poller there while
    its loop runs (the plant free on every CPU), recorded in its stats, and gone when it ends."""
    cwd, out = tmp_path / "cwd", tmp_path / "D"
    cwd.mkdir()
    before = _pollers()
    pair = ByHand(namespace, out, cwd, clock="realtime", bus_log=False, ecu_options=("--idle-poll",))
    try:
        assert pair.wait() == (0, 0), (pair.ecu_stderr, pair.plant_stderr)
    finally:
        pair.kill_all()
    cpu = max(os.sched_getaffinity(0))
    ecu = json.loads((out / "ecu_stats.json").read_text())
    assert ecu["idle_poll"] == {"cpu": cpu, "policy": "SCHED_IDLE"} and ecu["cpus"] == [cpu]
    plant = json.loads((out / "plant_stats.json").read_text())
    assert "idle_poll" not in plant and plant["cpus"] == sorted(os.sched_getaffinity(0))
    assert ecu["deadline_misses"] >= 0 and ecu["ticks"] > 1000
    assert _pollers() == before


@pytest.mark.netns
def test_by_hand_idle_poll_is_refused_in_lockstep_and_for_a_cpu_it_may_not_use_in_one_line(tmp_path, namespace):
    from hil.run.idlepoll import LOCKSTEP_REFUSAL

    cpus = sorted(os.sched_getaffinity(0))
    for kind, options, message in (
            ("ecu", ["--clock", "lockstep", "--idle-poll"], LOCKSTEP_REFUSAL),
            ("plant", ["emergency", "--clock", "lockstep", "--idle-poll", "0"], LOCKSTEP_REFUSAL),
            ("ecu", ["--idle-poll", str(max(cpus) + 1)],
             f"--idle-poll {max(cpus) + 1}: not a CPU this process may run on ({', '.join(map(str, cpus))})")):
        out = tmp_path / f"{kind}-{len(options)}"
        result = subprocess.run(["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", kind, *options,
                                 "--bus", "udp_multicast", "--out", str(out)], capture_output=True, text=True,
                                timeout=120, env=_env())
        assert result.returncode == 2, result.stderr
        assert result.stderr.strip().splitlines() == [f"hil: error: {message}"]
        assert not out.exists()


@pytest.mark.netns
def test_by_hand_realtime_with_a_bus_log_reports_like_hil_run(tmp_path, namespace, sim_reference):
    cwd, out = tmp_path / "cwd", tmp_path / "D"
    cwd.mkdir()
    pair = ByHand(namespace, out, cwd, clock="realtime", bus_log=True)
    try:
        assert pair.wait() == (0, 0), (pair.ecu_stderr, pair.plant_stderr)
    finally:
        pair.kill_all()
    # the plant said it waits once, then drew a progress line on its terminal
    assert pair.plant_stderr.count("holding the initial state") == 1
    assert "\rt = " in pair.plant_stderr and "distance =" in pair.plant_stderr
    assert pair.ecu_stderr.count("waiting for valid sensor frames") == 1
    assert not list(cwd.iterdir()), "the nodes wrote outside --out"

    result, summary, report = _report(out, cwd)
    assert "assembled" in result.stderr and "with a bus log" in result.stderr
    assert summary["stopped"] is True and summary["plant_finished"] is True
    assert summary["stopping_distance_m"] == pytest.approx(sim_reference["stopping_distance_m"], rel=0.02)
    assert summary["bus"] == f"udp_multicast:{UDP_GROUP}" and summary["clock"] == "realtime"
    assert summary["bus_log"] == "bus.log" and summary["logged_frames"] == len(list(can.LogReader(str(out / "bus.log"))))
    assert not summary.get("interrupted")
    wheel = summary["frames"]["WSS_WheelSpeeds"]
    # "sent" is what the bus logger saw; on udp_multicast it is a third receiver, and a loaded host can drop a datagram
    # at its socket (once in CI: 1378 logged, 1381 received by the ECU). What the plant's codec sent bounds both.
    plant_sent = json.loads((out / "plant_stats.json").read_text())["codec"]["sent"]["WSS_WheelSpeeds"]
    assert wheel["sent"] > 1000 and wheel["rejected"] == 0
    assert wheel["received"] <= plant_sent and wheel["sent"] <= plant_sent
    # the report of a `hil run` folder: the same sections and figures (timing from the bus log included)
    for heading in ("# Run report: emergency", "## Run conditions", "## Metrics", "## frame counters", "## Figures"):
        assert heading in report
    for figure in ("speed", "slip", "sliding", "smc_terms", "torques", "energy", "timing"):
        assert (out / f"{figure}.png").is_file(), figure
    assert not report.startswith("> **Interrupted")
    # a second `hil report` rebuilds the same folder without re-assembling it
    again = hil("report", str(out), cwd=cwd)
    assert again.returncode == 0 and "assembled" not in again.stderr
    assert (out / "report.md").read_text() == report


@pytest.mark.netns
@pytest.mark.parametrize("dbc", PROFILES)
def test_by_hand_lockstep_without_a_bus_log_says_where_the_counts_come_from(tmp_path, namespace, sim_reference, dbc):
    cwd, out = tmp_path / "cwd", tmp_path / "D"
    cwd.mkdir()
    pair = ByHand(namespace, out, cwd, clock="lockstep", bus_log=False, dbc=dbc)
    try:
        assert pair.wait() == (0, 0), (pair.ecu_stderr, pair.plant_stderr)
    finally:
        pair.kill_all()
    result, summary, report = _report(out, cwd)
    assert "without a bus log" in result.stderr and "no bus.log" in result.stderr
    reference = sim_reference if dbc is None else _sim_summary(tmp_path / "sim", dbc)
    assert summary["stopping_distance_m"] == pytest.approx(reference["stopping_distance_m"], rel=0.02)
    assert summary["bus_log"] is None and summary["clock"] == "lockstep"
    motor = summary["frames"][rig_messages(load_dbc(dbc)).control_period_message]
    # lockstep: every command frame of a tick arrives before that tick's acknowledgement (the last one may not)
    assert motor["sent"] - 1 <= motor["received"] <= motor["sent"] and motor["received"] > 1000
    assert report.splitlines()[0].startswith("> Assembled by `hil report`") and "no bus.log" in report
    assert (out / "trace.csv").is_file() and (out / "timing.json").is_file()


@pytest.mark.netns
def test_by_hand_pair_interrupted_is_reported_as_interrupted(tmp_path, namespace):
    cwd, out = tmp_path / "cwd", tmp_path / "D"
    cwd.mkdir()
    pair = ByHand(namespace, out, cwd, clock="realtime", time_scale=0.2, bus_log=True)
    try:
        trace = out / "plant_trace.csv"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (trace.is_file() and trace.stat().st_size > 30000):
            time.sleep(0.1)
        assert trace.is_file(), "the plant never started"
        pair.plant.send_signal(signal.SIGINT)
        plant_code, ecu_code = pair.wait()
    finally:
        pair.kill_all()
    assert plant_code == 130 and ecu_code == 0      # the plant was interrupted; the ECU followed its Stop
    assert "interrupted at t =" in pair.plant_stderr
    result, summary, report = _report(out, cwd)
    ticks = len(read_trace(out / "trace.csv")["time_s"])
    assert summary["interrupted"] is True and summary["plant_finished"] is False and ticks > 50
    first = report.splitlines()[0]
    assert first.startswith("> **Interrupted run**: the plant node was interrupted")
    assert f"{ticks} ticks logged" in first
    assert "Interrupted run" in result.stderr


# -- an interrupted `hil run` -------------------------------------------------------------------------

def _interrupt_run(tmp_path: Path, args: list[str], ready) -> tuple[Path, str]:
    cwd, out = tmp_path / "cwd", tmp_path / "run"
    cwd.mkdir()
    process = subprocess.Popen([sys.executable, "-m", "hil", "run", *args, "--out", str(out), "--no-report",
                                "--quiet"], cwd=cwd, stderr=subprocess.PIPE, text=True, env=_env())
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and process.poll() is None and not ready(out):
            time.sleep(0.05)
        assert process.poll() is None, "the run ended before it could be interrupted"
        process.send_signal(signal.SIGTERM)
        _, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130, stderr
    assert not list(cwd.iterdir())
    return out, stderr


def _check_interrupted_report(out: Path) -> None:
    assert (out / "interrupted.txt").is_file()
    result = hil("report", str(out), cwd=out.parent)
    assert result.returncode == 0, result.stderr
    ticks = len(read_trace(out / "trace.csv")["time_s"])
    assert ticks > 10
    first = (out / "report.md").read_text().splitlines()[0]
    assert first.startswith("> **Interrupted run**: the run was interrupted (SIGINT/SIGTERM)")
    assert f"the {ticks} ticks logged" in first
    assert "Interrupted run" in result.stderr
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True


def test_interrupted_realtime_run_on_the_virtual_bus_is_reported(tmp_path):
    out, _ = _interrupt_run(tmp_path, ["emergency", "--bus", "virtual", "--clock", "realtime", "--time-scale", "0.2"],
                            lambda out: (out / "plant_trace.csv").is_file()
                            and (out / "plant_trace.csv").stat().st_size > 30000)
    _check_interrupted_report(out)


def test_interrupted_single_thread_lockstep_run_is_reported(tmp_path):
    # us06 takes several seconds in lockstep: time to interrupt it once its log is being written
    out, _ = _interrupt_run(tmp_path, ["us06", "--bus", "virtual"],
                            lambda out: (out / "bus.log").is_file() and (out / "bus.log").stat().st_size > 100000)
    _check_interrupted_report(out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["loop"] == "single-thread" and summary["duration_s"] < 35.0
