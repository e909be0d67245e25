"""The example ECU in C (examples/c_ecu: cantools' generate_c_source --use-round + SocketCAN) on kernel vcan0:
`hil conformance` and an emergency stop with `hil plant --external-ecu` against it (runs in the QEMU guest)."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil.wire.bus import vcan_state

ROOT = Path(__file__).resolve().parents[3]
SCALE = os.environ.get("HIL_VCAN_TIME_SCALE_C", "0.04")   # the guest runs the Python side ~100x slower

pytestmark = [pytest.mark.vcan,
              pytest.mark.skipif(vcan_state("vcan0") != "up", reason="no SocketCAN vcan0 up on this machine"),
              pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")]


@pytest.fixture
def c_ecu(tmp_path):
    build = tmp_path / "build"
    made = subprocess.run(["make", "-C", str(ROOT / "examples" / "c_ecu"), f"BUILD={build}", f"PYTHON={sys.executable}"],
                          capture_output=True, text=True, timeout=600)
    assert made.returncode == 0, made.stdout + made.stderr
    ecu = subprocess.Popen([str(build / "ecu"), "--if", "vcan0", "--time-scale", SCALE],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(0.5)
    assert ecu.poll() is None, ecu.stderr.read()
    yield ecu
    ecu.send_signal(signal.SIGTERM)
    ecu.wait(timeout=30)


def test_c_ecu_passes_conformance_and_stops_the_car(c_ecu, tmp_path):
    result = subprocess.run([sys.executable, "-m", "hil", "conformance", "--bus", "socketcan:vcan0", "--time-scale",
                             SCALE, "--junit", str(tmp_path / "c.xml")], capture_output=True, text=True, timeout=1800)
    print(result.stdout)
    assert result.returncode == 0, result.stdout + result.stderr
    out = tmp_path / "stop"
    plant = subprocess.run([sys.executable, "-m", "hil", "plant", "emergency", "--bus", "socketcan:vcan0",
                            "--external-ecu", "--time-scale", SCALE, "--out", str(out)],
                           capture_output=True, text=True, timeout=3000)
    assert plant.returncode == 0, plant.stderr
    from hil.run.assemble import assemble

    summary = assemble(out).result.summary
    print({key: summary.get(key) for key in ("stopping_distance_m", "distance_ratio", "friction_used")})
    assert summary["controller"] == "external ECU" and summary["stopped"]
    assert 50.0 < summary["stopping_distance_m"] < 70.0   # 6000 N*m at full pedal: ~6.2 m/s^2, like minimal_ecu.py
