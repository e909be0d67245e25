"""Any ECU on the bus: examples/external_ecu/minimal_ecu.py (python-can + cantools, no rig code) as its own
process on udp_multicast in a network namespace, under `hil conformance` and `hil plant --external-ecu`."""
from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rig_testkit import stop_process

ROOT = Path(__file__).resolve().parents[3]
ECU = ROOT / "examples" / "external_ecu" / "minimal_ecu.py"
DBC = ROOT / "dbc" / "brake_hil.dbc"
SCALE = "0.1"   # two Python processes and the rig on a shared, loaded 2-core machine: a tenth of real time

pytestmark = pytest.mark.netns


def _in(namespace, *command):
    return ["ip", "netns", "exec", namespace, *command]


@pytest.fixture
def external_ecu(namespace, tmp_path):
    ecu = subprocess.Popen(_in(namespace, sys.executable, str(ECU), "--bus", "udp_multicast:239.74.163.2",
                               "--dbc", str(DBC), "--time-scale", SCALE),
                           cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)
    assert ecu.poll() is None, ecu.stderr.read()
    yield namespace
    stop_process(ecu)


def test_conformance_of_an_ecu_in_another_codebase(external_ecu, tmp_path):
    result = subprocess.run(_in(external_ecu, sys.executable, "-m", "hil", "conformance", "--bus", "udp_multicast",
                                "--time-scale", SCALE), cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    rows = {line[6:].split("  ")[0].strip(): line[:4] for line in result.stdout.splitlines()
            if line[:4] in ("PASS", "FAIL", "SKIP")}
    # it sends no inspection frames: those rows are skipped, not failed; everything else passes
    assert rows["cycle time EBCM_SlidingVariable"] == "SKIP" and rows["cycle time EBCM_Status"] == "PASS"
    assert rows["sensor timeout: safe state"] == "PASS" and rows["bad CRC: recovery"] == "PASS"


def test_plant_against_an_external_ecu_reports_without_its_inspection_frames(external_ecu, tmp_path):
    out = tmp_path / "ext"
    plant = subprocess.run(_in(external_ecu, sys.executable, "-m", "hil", "plant", "emergency", "--bus",
                               "udp_multicast", "--time-scale", SCALE, "--external-ecu", "--out", str(out)),
                           cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert plant.returncode == 0, plant.stderr
    assert f"(`hil report {out}`)" in plant.stderr
    report = subprocess.run([sys.executable, "-m", "hil", "report", str(out)], cwd=tmp_path, capture_output=True,
                            text=True, timeout=300)
    assert report.returncode == 0, report.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "external ECU" and summary["external_ecu"] is True
    assert summary["stopped"] and 36.4 < summary["stopping_distance_m"] < 80.0
    header = (out / "trace.csv").read_text().splitlines()
    columns = header[0].split(",")
    row = dict(zip(columns, header[len(header) // 2].split(",")))
    assert row["sliding_front"] in ("", "nan") and row["mode"] in ("", "nan")        # absent, not 0
    assert float(row["speed_mps"]) > 0 and math.isfinite(float(row["torque_friction_front_nm"]))
    text = (out / "report.md").read_text()
    assert "external" in text and "absent, not zero" in text
