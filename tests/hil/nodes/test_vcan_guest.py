"""The real SocketCAN path: ECU and plant as two processes on kernel vcan0, observed by candump.

Runs where vcan0 is up: inside the QEMU guest (`scripts/vcan-vm -- python3 -m pytest -m vcan`)
or on a Linux machine with CAN. The guest is slow (Python ~12x, one vCPU shared by both nodes,
the logger and candump), so realtime runs use a time scale K (simulated time = K x wall time,
every cycle time stretched by 1/K) and timeouts have 10x headroom.

Realtime: the classical profile's emergency stop and locked-wheel recovery, and the CAN FD profile's emergency
stop, authenticated (SecOC), at the same K (the FD MTU set for it and restored after). Run folders go to a
temporary folder (``$HIL_VCAN_RUNS_DIR`` keeps them, see conftest.py).

Tolerances, stated: lockstep is deterministic, so SocketCAN must equal the virtual bus exactly.
Realtime adds one control period of transport delay and the guest's jitter: its stopping
distance must match the lockstep reference within 2 % (measured on the host: 0.1 %).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import numpy as np
import pytest

from hil.wire.bus import vcan_state
from hil.wire.dbc import load_dbc
from hil.wire.e2e import COUNTER_MODULUS, e2e_layout
from hil.run.runlog import read_summary, read_trace
from hil.wire.signals import rig_messages
from rig_testkit import REPO, authenticated, run_hil

pytestmark = [pytest.mark.vcan,
              pytest.mark.skipif(vcan_state("vcan0") != "up", reason="needs SocketCAN vcan0 up (see scripts/vcan-vm)")]

TIME_SCALE = float(os.environ.get("HIL_VCAN_TIME_SCALE", "0.02"))
PHYSICS_KEYS = ("stopped", "stopping_distance_m", "stop_time_s", "distance_ratio", "regen_energy_j",
                "friction_energy_j", "max_abs_slip_error", "time_unstable_s", "recovery_time_s", "friction_used")
CLASSICAL_DBC = REPO / "dbc" / "brake_hil.dbc"
FD_DBC = REPO / "dbc" / "brake_hil_fd.dbc"


def hil(*args: str, dbc: Path = CLASSICAL_DBC, timeout: float = 1800) -> None:
    # --force: a kept runs folder ($HIL_VCAN_RUNS_DIR) outlives the guest, and candump writes its log into the
    # run folder first
    run_hil(*args, "--dbc", str(dbc), "--no-report", "--quiet", "--force", key=authenticated(dbc), timeout=timeout)


def test_lockstep_on_vcan0_equals_the_virtual_bus_exactly(vcan_runs, lockstep_on_virtual):
    out = vcan_runs / "lockstep-vcan0-emergency"
    hil("run", "emergency", "--bus", "socketcan:vcan0", "--clock", "lockstep", "--out", str(out))
    reference = lockstep_on_virtual(CLASSICAL_DBC, "emergency")
    vcan_trace, virtual_trace = read_trace(out / "trace.csv"), read_trace(reference / "trace.csv")
    for name, column in virtual_trace.items():
        np.testing.assert_array_equal(vcan_trace[name], column, err_msg=name)
    vcan_summary, virtual_summary = read_summary(out / "summary.json"), read_summary(reference / "summary.json")
    for key in PHYSICS_KEYS:
        assert vcan_summary[key] == virtual_summary[key], key
    assert vcan_summary["bus"] == "socketcan:vcan0"


def run_with_candump(scenario: str, dbc: Path, out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    dump = out / "candump.log"
    with open(dump, "w") as handle:
        candump = subprocess.Popen(["candump", "-L", "vcan0"], stdout=handle, stderr=subprocess.PIPE)
        try:
            time.sleep(0.5)
            hil("run", scenario, "--bus", "socketcan:vcan0", "--clock", "realtime", "--time-scale", repr(TIME_SCALE),
                "--startup-timeout", "600", "--out", str(out), dbc=dbc)
        finally:
            candump.send_signal(signal.SIGINT)
            candump.wait(timeout=30)
    return dump


@pytest.mark.parametrize("profile, scenario", [("classical", "emergency"), ("classical", "locked"), ("fd", "emergency")])
def test_realtime_on_vcan0_observed_by_candump(request, vcan_runs, lockstep_on_virtual, profile, scenario):
    dbc = FD_DBC if profile == "fd" else CLASSICAL_DBC
    if profile == "fd":
        request.getfixturevalue("fd_vcan0")         # the FD MTU for the run; the MTU it found is restored after
    db = load_dbc(dbc)
    out = vcan_runs / f"realtime-vcan0-{profile}-{scenario}"
    dump = run_with_candump(scenario, dbc, out)
    frames = list(can.LogReader(str(dump)))
    assert len(frames) > 1000
    assert all(frame.is_fd == (profile == "fd") for frame in frames)

    # every frame candump saw decodes with cantools against the DBC (the CLI, as a user would run it)
    decoded = subprocess.run([sys.executable, "-m", "cantools", "decode", str(dbc)],
                             stdin=open(dump), capture_output=True, text=True, timeout=600)
    assert decoded.returncode == 0, decoded.stderr[-1000:]
    assert decoded.stdout.count("::") == len(frames)
    assert "Unknown frame id" not in decoded.stdout and "decode failed" not in decoded.stdout.lower()

    stamps: dict[str, list[float]] = {}
    counters: dict[str, list[int]] = {}
    for frame in frames:
        message = db.get_message_by_frame_id(frame.arbitration_id)
        stamps.setdefault(message.name, []).append(frame.timestamp)
        layout = e2e_layout(message)
        if layout is not None:
            counters.setdefault(message.name, []).append(int(message.decode(frame.data)[layout.counter_signal]))

    # each periodic message's measured cycle: median within 10 % of GenMsgCycleTime / K; the paper's run
    # sends no accelerometer frame (the car's sensor set, --estimation on, replaces the reference speed by it)
    imu = set(rig_messages(db).imu)
    assert not imu & set(stamps), imu & set(stamps)
    medians = {}
    for message in db.messages:
        if not message.cycle_time or message.name in imu:
            continue
        intervals = np.diff(stamps[message.name])
        expected = message.cycle_time / 1000.0 / TIME_SCALE
        medians[message.name] = float(np.median(intervals))
        assert medians[message.name] == pytest.approx(expected, rel=0.10), message.name

    # alive counters advance by one; a gap (lost or late frames) of at most 2, in at most 1 % of frames
    for name, sequence in counters.items():
        steps = np.diff(sequence) % COUNTER_MODULUS
        assert not np.any(steps == 0), f"{name}: repeated counter"
        gaps = steps[steps != 1]
        assert len(gaps) <= max(2, 0.01 * len(steps)), f"{name}: {len(gaps)} counter gaps"
        assert np.all(gaps <= 3), f"{name}: a gap of {gaps.max() - 1} frames"

    # the rig's own log saw the same traffic as candump
    rig_frames = sum(1 for _ in can.LogReader(str(out / "bus.log")))
    assert rig_frames == pytest.approx(len(frames), rel=0.05)

    summary = read_summary(out / "summary.json")
    reference = read_summary(lockstep_on_virtual(dbc, scenario) / "summary.json")
    assert summary["stopped"] is True
    assert summary["stopping_distance_m"] == pytest.approx(reference["stopping_distance_m"], rel=0.02)
    if scenario == "locked":
        assert summary["recovery_time_s"] < 0.2
    if profile == "fd":
        assert summary["secoc"] == "authenticated (AES-128-CMAC)"
    report = {"profile": profile, "scenario": scenario, "time_scale": TIME_SCALE, "deadline_misses": summary["deadline_misses"],
              "ticks": len(read_trace(out / "trace.csv")["time_s"]), "cycle_median_s": medians,
              "stopping_distance_m": summary["stopping_distance_m"],
              "reference_stopping_distance_m": reference["stopping_distance_m"],
              "tick_latency_p99_us": summary["tick_latency_p99_us"]}
    (out / "vcan-check.json").write_text(json.dumps(report, indent=1) + "\n")
    print(json.dumps(report))
