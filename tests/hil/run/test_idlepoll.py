"""--idle-poll (hil.run.idlepoll): the ECU pinned to a CPU that a SCHED_IDLE busy loop keeps from halting, for the
run's length; the loop gone after it and with a runner that dies; refused outside a realtime run over processes."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from hil.errors import HilError
from hil.run.config import RunConfig
from hil.run.idlepoll import IdlePollers, node_cpu, polled_cpus


def _gone(pid: int, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as handle:
                if handle.read().rsplit(")", 1)[1].split()[0] == "Z":   # exited, not yet reaped
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False


def test_ecu_mode_pins_the_ecu_to_the_last_cpu_and_polls_it_alone_all_mode_polls_every_cpu():
    cpus = sorted(os.sched_getaffinity(0))
    assert polled_cpus("ecu") == ({"ecu": cpus[-1]}, [cpus[-1]])
    assert polled_cpus("all") == ({}, cpus)


def test_one_poller_per_cpu_asked_pinned_at_sched_idle_and_stopped():
    cpus = sorted(os.sched_getaffinity(0))
    pollers = IdlePollers(cpus)
    try:
        assert pollers.cpus == cpus and len(pollers.processes) == len(cpus)
        time.sleep(0.2)   # past the preexec hook
        for cpu, process in zip(pollers.cpus, pollers.processes):
            assert process.poll() is None
            assert os.sched_getscheduler(process.pid) == os.SCHED_IDLE
            assert os.sched_getaffinity(process.pid) == {cpu}
    finally:
        pollers.stop()
    assert all(process.poll() is not None for process in pollers.processes)
    pollers.stop()   # idempotent


def test_the_pollers_die_with_a_runner_killed_without_a_word():
    code = ("import os, sys, time; from hil.run.idlepoll import IdlePollers; p = IdlePollers(os.sched_getaffinity(0)); "
            "print(' '.join(str(q.pid) for q in p.processes), flush=True); time.sleep(60)")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        pids = [int(pid) for pid in parent.stdout.readline().split()]
        assert pids and all(not _gone(pid, 0.2) for pid in pids)
    finally:
        parent.kill()
        parent.wait()
    assert all(_gone(pid) for pid in pids)


def test_a_node_by_hand_polls_the_last_cpu_it_may_run_on_or_the_one_asked_and_refuses_another():
    cpus = sorted(os.sched_getaffinity(0))
    assert node_cpu(-1) == cpus[-1]
    assert node_cpu(cpus[0]) == cpus[0]
    with pytest.raises(HilError, match=rf"--idle-poll {cpus[-1] + 1}: not a CPU this process may run on"):
        node_cpu(cpus[-1] + 1)


def test_config_refuses_idle_poll_for_the_lockstep():
    with pytest.raises(HilError, match="--idle-poll is for --clock realtime"):
        RunConfig("emergency", clock="lockstep", idle_poll="ecu")
    with pytest.raises(HilError, match="--idle-poll must be one of off, ecu, all"):
        RunConfig("emergency", clock="realtime", idle_poll="some")


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_hil_run_idle_poll_on_the_virtual_bus_is_one_line_and_leaves_no_folder(tmp_path, capsys, clock):
    from hil.cli import main

    out = tmp_path / "run"
    assert main(["run", "emergency", "--bus", "virtual", "--clock", clock, "--idle-poll", "--out", str(out),
                 "--no-report", "--quiet"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "--idle-poll" in lines[0]
    assert not out.exists()


@pytest.mark.netns
def test_a_realtime_run_over_processes_with_idle_poll_records_it_and_leaves_no_poller(tmp_path, namespace):
    out = tmp_path / "run"
    command = ["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "run", "emergency", "--bus",
               "udp_multicast", "--clock", "realtime", "--idle-poll", "--out", str(out), "--no-report", "--quiet"]
    runner = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _, err = runner.communicate(timeout=300)
    assert runner.returncode == 0, err
    summary = json.loads((out / "summary.json").read_text())
    cpu = max(os.sched_getaffinity(0))
    assert summary["idle_poll"] == {"mode": "ecu", "polled_cpus": [cpu], "ecu_cpu": cpu, "policy": "SCHED_IDLE"}
    assert json.loads((out / "ecu_stats.json").read_text())["cpus"] == [cpu]          # pinned
    assert json.loads((out / "plant_stats.json").read_text())["cpus"] == sorted(os.sched_getaffinity(0))
    assert summary["stopped"] is True and 1.0 <= summary["distance_ratio"] <= 1.02
    for name in ("ecu_stats.json", "plant_stats.json"):   # the loops' collector: nothing collected inside a tick
        collected = json.loads((out / name).read_text())["gc"]
        assert collected["policy"] == "between ticks" and collected["elsewhere"] == 0
