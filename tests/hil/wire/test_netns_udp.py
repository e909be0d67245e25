"""Two real OS processes on udp_multicast inside a network namespace this test creates.

The namespace has only `lo` (up, with a route for 224.0.0.0/4) and the rig opens the bus with
hop limit 0, so no frame can leave the host. The test deletes the namespace afterwards.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from hil.cli import main
from hil.run.runlog import read_trace
from hil.wire.dbc import cycle_time_s, default_dbc_path, load_dbc
from hil.wire.signals import rig_messages

pytestmark = pytest.mark.netns




FD_DBC = str(default_dbc_path().with_name("brake_hil_fd.dbc"))


# The FD profile's lockstep across processes: tests/hil/wire/test_netns_udp_fd.py (authenticated, bit for bit).
# Its realtime case runs at time scale 0.5 (a 2 ms wall period, as the classical profile's): at 1 ms two Python
# processes on this loaded 2-core machine miss enough ticks to move the stopping distance past the bound;
# the 1 kHz figures are benchmarks/bench_realtime.py --dbc dbc/brake_hil_fd.dbc and scripts/results_table_fd.py, and
# the true 1 kHz run with the nodes at SCHED_FIFO (--rt-priority) is tests/hil/run/test_rtsched.py.
@pytest.mark.parametrize("clock, dbc", [("realtime", None), ("lockstep", None), ("realtime", FD_DBC)],
                         ids=["realtime", "lockstep", "realtime-fd"])
def test_two_processes_on_udp_multicast_stop_the_car(tmp_path, namespace, clock, dbc):
    out = tmp_path / clock
    command = ["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "run", "emergency",
               "--bus", "udp_multicast", "--clock", clock, "--out", str(out), "--no-report", "--quiet",
               *(["--dbc", dbc, "--time-scale", "0.5"] if dbc else [])]
    db = load_dbc(dbc)
    rig = rig_messages(db)
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["bus"].startswith("udp_multicast:239.")
    assert summary["stopped"] is True
    assert 1.0 <= summary["distance_ratio"] <= 1.02
    # two separate processes wrote their own traces and stats
    for node in ("ecu", "plant"):
        assert (out / f"{node}_trace.csv").stat().st_size > 1000
        assert (out / f"{node}_stats.json").is_file()
    assert summary["frames"][rig.control_period_message]["received"] > 1000
    assert summary["frames"][rig.message_of("WheelSpeedFront")]["rejected"] == 0
    assert summary["logger_undecodable_datagrams"] == 0   # the logger read the socket itself, every datagram a frame
    plant_wait_s = json.loads((out / "plant_stats.json").read_text())["startup_wait_s"]
    time_scale = 0.5 if dbc else 1.0
    for name, entry in summary["frames"].items():
        # what the logger saw on the bus is what the receiver accepted, rejected or knows it lost, give or
        # take the frames in flight when the run stopped (the broadcast manager's BMS_Limits included); and
        # the plant publishes its initial state while it waits for the ECU's commands, so what it sent before
        # the ECU's socket listened reached no receiver (no counter tells the ECU of frames before its first)
        accounted = entry["received"] + entry["rejected"] + entry["dropped"]
        slack = max(2, 0.01 * entry["sent"])
        before_listening = plant_wait_s * time_scale / cycle_time_s(db, name) + 1 if entry["sender"] == "plant" else 0
        assert -slack <= entry["sent"] - accounted <= slack + before_listening, (name, entry, plant_wait_s)
    if clock == "lockstep":   # two processes over a real socket give exactly the single-thread lockstep
        reference = tmp_path / "single-thread"
        assert main(["run", "emergency", "--bus", "virtual", "--clock", "lockstep", "--out", str(reference),
                     "--no-report", "--quiet"]) == 0
        expected, got = read_trace(reference / "trace.csv"), read_trace(out / "trace.csv")
        for name, column in expected.items():
            np.testing.assert_array_equal(got[name], column, err_msg=name)
        assert summary["stopping_distance_m"] == json.loads((reference / "summary.json").read_text())["stopping_distance_m"]


def test_when_one_process_dies_the_run_stops_the_other_and_says_which(tmp_path, namespace):
    out = tmp_path / "killed"
    runner = subprocess.Popen(["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "run", "emergency",
                               "--bus", "udp_multicast", "--clock", "realtime", "--time-scale", "0.1",
                               "--out", str(out), "--no-report", "--quiet"],
                              stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    deadline = time.monotonic() + 120
    ecu_pid = None
    while time.monotonic() < deadline and ecu_pid is None:
        if (out / "ecu_trace.csv").exists() and (out / "plant_trace.csv").exists():
            found = subprocess.run(["pgrep", "-f", "--", f"-m hil ecu .*--out[= ]{out}"], capture_output=True, text=True)
            ecu_pid = int(found.stdout.split()[0]) if found.stdout.strip() else None
        time.sleep(0.2)
    assert ecu_pid is not None, "the ECU process never started"
    time.sleep(1.0)
    os.kill(ecu_pid, signal.SIGKILL)
    _, stderr = runner.communicate(timeout=120)
    assert runner.returncode == 2
    assert stderr.strip().splitlines()[-1].startswith("hil: error: ecu process failed (exit -9)")
    leftover = subprocess.run(["pgrep", "-f", "--", f"-m hil plant .*--out[= ]{out}"], capture_output=True, text=True)
    assert leftover.stdout.strip() == "", "the plant process was not stopped"
    assert (out / "bus.log").stat().st_size > 0      # the log survives the failure, marked as failed
    assert (out / "failed.txt").read_text().startswith("the run failed: ecu process failed (exit -9)")
