"""The CAN FD profile across two OS processes on udp_multicast (``fd=True``) in a network namespace this test
creates: authenticated (the key from the environment reaches both node processes), lockstep equal to the
single-thread lockstep bit for bit, FD frames in the bus log, and a frame replayed with python-can's player
machinery arrives as the same FD frame."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import can
import numpy as np
import pytest

from hil.cli import main
from hil.run.runlog import read_trace
from hil.wire.dbc import default_dbc_path

pytestmark = pytest.mark.netns

FD_DBC = Path(default_dbc_path()).with_name("brake_hil_fd.dbc")
KEY_HEX = "3c4fcf098815f7aba6d2ae2816157e2b"


def test_fd_lockstep_across_processes_on_udp_multicast_equals_one_thread(tmp_path, namespace):
    out = tmp_path / "processes"
    env = {**os.environ, "HIL_SECOC_KEY": KEY_HEX}
    command = ["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "run", "emergency", "--dbc", str(FD_DBC),
               "--bus", "udp_multicast", "--clock", "lockstep", "--out", str(out), "--no-report", "--quiet"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=900, env=env)
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["secoc"] == "authenticated (AES-128-CMAC)"
    ecu = json.loads((out / "ecu_stats.json").read_text())
    secoc = ecu["codec"]["secoc"]["messages"]["SNS_ChassisFast"]
    assert secoc["accepted"] > 2000 and secoc["mac_failed"] == secoc["replayed"] == secoc["out_of_window"] == 0
    for name, entry in summary["frames"].items():
        assert entry["rejected"] == 0 and entry["received"] > 0, (name, entry)

    os.environ["HIL_SECOC_KEY"] = KEY_HEX
    try:
        reference = tmp_path / "single-thread"
        assert main(["run", "emergency", "--dbc", str(FD_DBC), "--bus", "virtual", "--clock", "lockstep",
                     "--out", str(reference), "--no-report", "--quiet"]) == 0
    finally:
        del os.environ["HIL_SECOC_KEY"]
    expected, got = read_trace(reference / "trace.csv"), read_trace(out / "trace.csv")
    for name, column in expected.items():
        np.testing.assert_array_equal(got[name], column, err_msg=name)
    frames = list(can.LogReader(str(out / "bus.log")))
    assert len(frames) > 5000 and all(frame.is_fd and frame.bitrate_switch for frame in frames)


def test_fd_frames_replay_with_can_player_onto_udp_multicast(tmp_path, namespace):
    """can.player sends a recorded FD log onto udp_multicast (fd=True); a listener gets the same FD frames."""
    log = tmp_path / "fd.log"
    log.write_text("(0.000000) vcan0 0A0##1BD000CFE6400900116000100390510E9 R\n"
                   "(0.001000) vcan0 7F0##1AA00112233445566778899AABBCCDDEE R\n")
    listener = tmp_path / "listen.py"
    listener.write_text(
        "import can, sys\n"
        "bus = can.Bus(interface='udp_multicast', channel='239.74.163.2', fd=True, hop_limit=0)\n"
        "print('ready', flush=True)\n"
        "got = []\n"
        "while len(got) < 2:\n"
        "    m = bus.recv(timeout=30)\n"
        "    if m is None: sys.exit(3)\n"
        "    got.append(f'{m.arbitration_id:03X} {int(m.is_fd)} {int(m.bitrate_switch)} {bytes(m.data).hex()}')\n"
        "print('\\n'.join(got))\n")
    prefix = ["ip", "netns", "exec", namespace]
    receiver = subprocess.Popen([*prefix, sys.executable, str(listener)], stdout=subprocess.PIPE, text=True)
    try:
        assert receiver.stdout.readline().strip() == "ready"
        player = subprocess.run([*prefix, sys.executable, "-m", "can.player", "-i", "udp_multicast", "-c",
                                 "239.74.163.2", "--fd", "--bus-kwargs", "hop_limit=0", "--ignore-timestamps",
                                 str(log)], capture_output=True, text=True, timeout=120)
        assert player.returncode == 0, player.stderr
        out, _ = receiver.communicate(timeout=60)
    finally:
        receiver.kill()
    assert out.split("\n")[:2] == ["0A0 1 1 bd000cfe6400900116000100390510e9",
                                   "7F0 1 1 aa00112233445566778899aabbccddee"]
