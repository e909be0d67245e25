"""The CAN FD profile on kernel vcan0 (FD MTU 72): lockstep equals the virtual bus exactly, and candump saw
FD frames (``ID##``) that all decode with cantools and replay with can.player.

Runs where vcan0 is up: inside the QEMU guest (`scripts/vcan-vm -- python3 -m pytest -m vcan`) or on a Linux
machine with CAN, as root (the module sets the FD MTU with `hil vcan up --fd` and restores the MTU it found).
"""
from __future__ import annotations

import signal
import subprocess
import sys
import time

import can
import numpy as np
import pytest

from hil.run.runlog import read_summary, read_trace
from hil.wire.bus import vcan_state
from hil.wire.dbc import load_dbc
from rig_testkit import REPO, run_hil

pytestmark = [pytest.mark.vcan,
              pytest.mark.skipif(vcan_state("vcan0") != "up", reason="needs SocketCAN vcan0 up (see scripts/vcan-vm)")]

FD_DBC = REPO / "dbc" / "brake_hil_fd.dbc"
DB = load_dbc(FD_DBC)


def test_fd_lockstep_on_vcan0_equals_virtual_and_candump_frames_decode_and_replay(fd_vcan0, vcan_runs,
                                                                                    lockstep_on_virtual):
    common = ["emergency", "--dbc", str(FD_DBC), "--clock", "lockstep", "--no-report", "--quiet", "--force"]
    reference = lockstep_on_virtual(FD_DBC, "emergency")
    out = vcan_runs / "fd-lockstep-vcan0"
    out.mkdir(parents=True, exist_ok=True)
    dump = vcan_runs / "fd-candump.log"
    with open(dump, "w") as handle:
        candump = subprocess.Popen(["candump", "-L", "vcan0"], stdout=handle, stderr=subprocess.PIPE)
        try:
            time.sleep(0.5)
            run_hil("run", *common, "--bus", "socketcan:vcan0", "--out", str(out), key=True)
        finally:
            candump.send_signal(signal.SIGINT)
            candump.wait(timeout=30)

    expected, got = read_trace(reference / "trace.csv"), read_trace(out / "trace.csv")
    for name, column in expected.items():
        np.testing.assert_array_equal(got[name], column, err_msg=name)
    assert read_summary(out / "summary.json")["secoc"] == "authenticated (AES-128-CMAC)"

    lines = dump.read_text().splitlines()
    assert len(lines) > 5000
    assert all("##" in line for line in lines), next(line for line in lines if "##" not in line)
    frames = list(can.LogReader(str(dump)))
    assert len(frames) == len(lines) and all(frame.is_fd and frame.bitrate_switch for frame in frames)
    # every frame has its DBC length and decodes with cantools against the FD DBC ...
    for frame in frames:
        message = DB.get_message_by_frame_id(frame.arbitration_id)
        assert len(frame.data) == message.length, message.name
        message.decode(bytes(frame.data))
    # ... and the cantools CLI reads candump's FD lines as a user would run it (a slice: the guest is slow)
    head = vcan_runs / "fd-candump-head.log"
    head.write_text("\n".join(lines[:500]) + "\n")
    decoded = subprocess.run([sys.executable, "-m", "cantools", "decode", str(FD_DBC)], stdin=open(head),
                             capture_output=True, text=True, timeout=1200)
    assert decoded.returncode == 0, decoded.stderr[-1000:]
    assert decoded.stdout.count("::") == 500
    assert "Unknown frame id" not in decoded.stdout and "decode failed" not in decoded.stdout.lower()

    # can.player puts the recorded FD frames back on vcan0; a second candump sees them all, still FD
    replayed = vcan_runs / "fd-replayed.log"
    with open(replayed, "w") as handle:
        candump = subprocess.Popen(["candump", "-L", "vcan0"], stdout=handle, stderr=subprocess.PIPE)
        try:
            time.sleep(0.5)
            player = subprocess.run([sys.executable, "-m", "can.player", "-i", "socketcan", "-c", "vcan0", "--fd",
                                     "--ignore-timestamps", str(head)], capture_output=True, text=True, timeout=600)
            assert player.returncode == 0, player.stderr[-1000:]
            time.sleep(0.5)
        finally:
            candump.send_signal(signal.SIGINT)
            candump.wait(timeout=30)
    again = list(can.LogReader(str(replayed)))
    assert [(f.arbitration_id, bytes(f.data)) for f in again] == [(f.arbitration_id, bytes(f.data)) for f in frames[:500]]
    assert all(frame.is_fd for frame in again)
