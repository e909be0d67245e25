"""--rt-priority (hil.run.rtsched): the node processes of a realtime run at SCHED_FIFO with their memory locked,
the runner at SCHED_OTHER; a system that refuses it is a one-line error."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from hil.errors import HilError
from hil.run import rtsched
from hil.run.config import RunConfig
from hil.run.interpreter import describe as describe_interpreter


def _in_child(code: str) -> str:
    """Run ``code`` in a fresh interpreter (the test process keeps its own scheduling) and return its stdout."""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_the_priority_range_is_linux_fifo():
    assert rtsched.priority_range() == (1, 99)


@pytest.mark.skipif(os.geteuid() != 0, reason="SCHED_FIFO needs root here")
def test_apply_puts_the_process_at_fifo_and_locks_its_memory():
    out = _in_child("import json, os; from hil.run.rtsched import apply_rt_priority; r = apply_rt_priority(37); "
                    "print(json.dumps([r, os.sched_getscheduler(0) == os.SCHED_FIFO, os.sched_getparam(0).sched_priority]))")
    record, fifo, priority = json.loads(out)
    assert record == {"policy": "SCHED_FIFO", "priority": 37, "memory_locked": True}
    assert fifo and priority == 37


def test_a_refusal_is_one_line_naming_what_it_needs(monkeypatch):
    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(rtsched.os, "sched_setscheduler", refuse)
    with pytest.raises(HilError) as caught:
        rtsched.apply_rt_priority(80)
    message = str(caught.value)
    assert "\n" not in message and message.startswith("--rt-priority 80: SCHED_FIFO is not permitted")
    assert "CAP_SYS_NICE" in message


def test_hil_run_refused_the_priority_is_one_line_and_leaves_no_folder(tmp_path, monkeypatch, capsys):
    from hil.cli import main

    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")

    def no_nodes(*_):   # never on udp_multicast outside a network namespace, even were the check gone
        raise AssertionError("the nodes were started")

    monkeypatch.setattr(rtsched.os, "sched_setscheduler", refuse)
    monkeypatch.setattr("hil.run.busrun.run_processes", no_nodes)
    out = tmp_path / "run"
    assert main(["run", "emergency", "--bus", "udp_multicast", "--clock", "realtime", "--rt-priority", "5",
                 "--out", str(out), "--no-report", "--quiet"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "--rt-priority 5: SCHED_FIFO is not permitted" in lines[0]
    assert not out.exists()


@pytest.mark.parametrize("priority", [-1, 100, True, 2.5])
def test_config_refuses_a_priority_outside_1_to_99(priority):
    with pytest.raises(HilError, match="--rt-priority must be an integer in 1..99"):
        RunConfig("emergency", clock="realtime", rt_priority=priority)


def test_both_nodes_get_the_priority_in_their_arguments():
    config = RunConfig("emergency", clock="realtime", bus="udp_multicast", rt_priority=42)
    assert "--rt-priority=42" in config.to_argv("ecu") and "--rt-priority=42" in config.to_argv("plant")
    assert not any(a.startswith("--rt-priority") for a in RunConfig("emergency").to_argv("ecu"))


@pytest.mark.netns
def test_the_fd_profile_at_1_khz_in_realtime_with_both_nodes_at_fifo_and_the_runner_not(tmp_path, namespace):
    # true 1 kHz (K = 1): without --rt-priority the udp_multicast FD test runs at K = 0.5, as two Python processes
    # at SCHED_OTHER on a loaded 2-core machine miss enough ticks to move the stop (tests/hil/wire/test_netns_udp.py)
    out = tmp_path / "run"
    command = ["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "run", "emergency", "--bus",
               "udp_multicast", "--clock", "realtime", "--dbc", "fd", "--rt-priority", "20", "--out", str(out),
               "--no-report", "--quiet"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    for kind in ("ecu", "plant"):
        assert summary["scheduling"][kind] == {"policy": "SCHED_FIFO", "priority": 20, "memory_locked": True}
    assert summary["control_period_s"] == 0.001 and summary["time_scale"] == 1.0
    assert summary["stopped"] is True and 1.0 <= summary["distance_ratio"] <= 1.02   # test_netns_udp.py's bound
    assert summary["scheduling"]["runner"] == {"policy": "SCHED_OTHER"}   # the runner and its logger thread
    # each node names the interpreter it ran on (hil.run.interpreter): the runner's own
    for kind in ("ecu", "plant"):
        assert summary["interpreter"][kind] == describe_interpreter()
    assert summary["host_steal"]["wall_s"] > 0.0 and summary["host_steal"]["steal_ms"] >= 0.0   # hil.run.steal
