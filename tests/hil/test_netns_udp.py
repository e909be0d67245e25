"""Two real OS processes on udp_multicast inside a network namespace this test creates.

The namespace has only `lo` (up, with a route for 224.0.0.0/4) and the rig opens the bus with
hop limit 0, so no frame can leave the host. The test deletes the namespace afterwards.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import uuid

import pytest

pytestmark = pytest.mark.netns


def _ip(*words: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *words], capture_output=True, text=True)


@pytest.fixture
def namespace():
    name = f"brakehil-{uuid.uuid4().hex[:8]}"
    try:
        created = _ip("netns", "add", name)
    except FileNotFoundError:
        pytest.skip("iproute2 'ip' is not installed")
    if created.returncode != 0:
        pytest.skip(f"cannot create a network namespace here ({created.stderr.strip() or 'not root?'})")
    try:
        for words in (("link", "set", "lo", "up"), ("route", "add", "224.0.0.0/4", "dev", "lo")):
            result = _ip("netns", "exec", name, "ip", *words)
            assert result.returncode == 0, result.stderr
        yield name
    finally:
        _ip("netns", "delete", name)
        assert name not in _ip("netns", "list").stdout


@pytest.mark.parametrize("clock", ["realtime", "lockstep"])
def test_two_processes_on_udp_multicast_stop_the_car(tmp_path, namespace, clock):
    out = tmp_path / clock
    command = ["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "run", "emergency",
               "--bus", "udp_multicast", "--clock", clock, "--out", str(out), "--no-report", "--quiet"]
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
    assert summary["frames"]["EBCM_MotorTorqueReq"]["received"] > 1000
    assert summary["frames"]["WSS_WheelSpeeds"]["rejected"] == 0
