"""`hil conformance`: the frame table from the DBC, the checks, the five broken variants, JUnit XML, the CLI.

The checks and the variants are tested deterministically in simulated time (`simulate_builtin`: the
ECU core and the rig's sensor schedule, no threads); the CLI's realtime self-test runs once, slowed
to K = 0.25, and an external ECU process is checked over udp_multicast in a network namespace.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from xml.etree import ElementTree

import pytest

from hil.errors import HilError
from hil.run.conformance import format_frame_table, frame_table, junit_xml
from hil.run.conformance_selftest import EXPECTED_FAILURE, VARIANTS, _fastest_tx, simulate_builtin
from hil.wire.codec import load_dbc

ROOT = Path(__file__).resolve().parents[3]
DB = load_dbc()
FD_DB = load_dbc(ROOT / "dbc" / "brake_hil_fd.dbc")
# both profiles pass the same checks: the FD profile's E2E covers the authentic PDU, before the SecOC trailer
PROFILES = pytest.mark.parametrize("db", [DB, FD_DB], ids=["classical", "fd"])


@PROFILES
def test_frame_table_is_the_dbc_nodes_tx_and_rx(db):
    rows = frame_table(db, "EBCM")
    tx = {row.message.name for row in rows if row.direction == "TX"}
    rx = {row.message.name for row in rows if row.direction == "RX"}
    assert tx == {m.name for m in db.messages if "EBCM" in m.senders}
    assert rx and not tx & rx
    for name in rx:
        message = db.get_message_by_name(name)
        assert "EBCM" in {r for s in message.signals for r in s.receivers}
    text = format_frame_table(db, "EBCM")
    for message in db.messages:
        assert (f"| 0x{message.frame_id:03X} | {message.name} |" in text) == (message.name in tx | rx)
    with pytest.raises(HilError, match="no node 'ABS'"):
        frame_table(db, "ABS")


@PROFILES
def test_builtin_ecu_passes_every_check(db):
    checks = simulate_builtin(db)
    assert [c for c in checks if not c.passed] == []
    assert not [c for c in checks if c.skipped]
    names = {c.name for c in checks}
    for message in db.messages:
        if "EBCM" in message.senders and message.cycle_time:
            assert {f"cycle time {message.name}", f"E2E CRC {message.name}", f"alive counter {message.name}",
                    f"signal ranges {message.name}"} <= names
    assert {"sensor timeout: safe state", "sensor timeout: recovery", "bad CRC: safe state",
            "bad CRC: CrcError flag", "bad CRC: recovery", "no unexpected frames"} <= names


@PROFILES
@pytest.mark.parametrize("variant", VARIANTS)
def test_each_broken_variant_is_caught_by_its_check(db, variant):
    checks = simulate_builtin(db, variant)
    failed = [c for c in checks if not c.passed]
    assert failed, variant
    assert any(c.name.startswith(EXPECTED_FAILURE[variant]) for c in failed), [c.name for c in failed]
    for check in failed:
        assert "\n" not in check.detail and check.detail
    # a loop 1.25 x too slow also sends its status frame late, which on the FD profile's 40 ms status cycle
    # takes the reaction past its bound
    related = {"no-safe-state": ("sensor timeout", "bad CRC"), "bad-crc": ("E2E CRC", "alive counter"),
               "wrong-cycle-time": ("cycle time", "sensor timeout", "bad CRC")}
    prefixes = related.get(variant, (EXPECTED_FAILURE[variant],))
    assert all(c.name.startswith(prefixes) for c in failed), [c.name for c in failed]


def test_a_late_reaction_to_a_stopped_input_fails():
    """An ECU that waits 12 input cycles (24 ms) before its safe state misses the 3-cycle bound; one at 3 passes."""
    late = {c.name: c for c in simulate_builtin(DB, timeout_cycles=12)}
    assert not late["sensor timeout: safe state"].passed
    assert "SAFE_STATE + InputStale after 42.0 ms (bound 28 ms" in late["sensor timeout: safe state"].detail
    assert late["no unexpected frames"].passed and late["cycle time EBCM_MotorTorqueReq"].passed


def test_a_late_reaction_fails_on_the_fd_profile_too():
    """FD: 1 ms inputs, a 40 ms status cycle, bound 3 x 1 ms + 40 ms + 1 ms = 44 ms; an ECU that waits 60 input
    cycles misses it, the built-in's 3 do not."""
    late = {c.name: c for c in simulate_builtin(FD_DB, timeout_cycles=60)}
    assert not late["sensor timeout: safe state"].passed
    assert "(bound 44 ms" in late["sensor timeout: safe state"].detail
    assert late["no unexpected frames"].passed and late["cycle time EBCM_BrakeCmd"].passed


@PROFILES
def test_junit_xml_has_a_testcase_per_check_and_the_failures(db):
    checks = simulate_builtin(db, "frozen-counter")
    root = ElementTree.fromstring(junit_xml({"frozen": checks}))
    (suite,) = root.findall("testsuite")
    cases = suite.findall("testcase")
    assert len(cases) == len(checks) == int(suite.get("tests"))
    failures = [case for case in cases if case.find("failure") is not None]
    assert len(failures) == int(suite.get("failures")) == sum(not c.passed for c in checks) >= 1
    assert failures[0].find("failure").get("message").startswith(f"{_fastest_tx(db, 'EBCM').name}: ")


def _hil(*args, cwd, timeout=300, netns=None):
    command = [sys.executable, "-m", "hil", *args]
    if netns:
        command = ["ip", "netns", "exec", netns, *command]
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("args, words", [
    ([], "--bus"), (["--bus", "virtual"], "virtual bus does not leave this process"),
    (["--self-test", "--node", "ABS"], "no node 'ABS'"), (["--self-test", "--time-scale", "0"], "--time-scale"),
    (["--self-test", "--junit", "/nonexistent/x.xml"], "--junit"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, args, words):
    result = _hil("conformance", *args, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and words in result.stderr and "Traceback" not in result.stderr


def test_frames_option_prints_the_table(tmp_path):
    result = _hil("conformance", "--frames", cwd=tmp_path)
    assert result.returncode == 0 and result.stdout.strip() == format_frame_table(DB, "EBCM")


@pytest.mark.slow
@pytest.mark.parametrize("dbc", ["brake_hil.dbc", "brake_hil_fd.dbc"])
def test_self_test_cli_realtime_catches_the_five(tmp_path, dbc):
    junit = tmp_path / "conformance.xml"
    result = _hil("conformance", "--self-test", "--dbc", str(ROOT / "dbc" / dbc), "--time-scale", "0.25",
                  "--junit", str(junit), cwd=tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    lines = result.stdout.splitlines()
    assert "built-in ECU: PASS" in result.stdout and lines[-1] == "self-test: PASS"
    for variant in VARIANTS:
        (line,) = [line for line in lines if line.startswith(variant + " ")]
        assert " caught: " in line
    suites = ElementTree.parse(junit).getroot().findall("testsuite")
    assert [s.get("failures") for s in suites] == ["0", "0"] and suites[1].get("tests") == "5"


@pytest.mark.netns
def test_external_ecu_process_over_udp_multicast(tmp_path, namespace):
    """Any ECU on the bus: `hil ecu` as its own process, checked by `hil conformance --bus udp_multicast`.

    Two processes whose reaction times are checked in wall time: at K = 0.1 the bounds (28 ms simulated) are
    280 ms of wall time. At K = 0.25 (112 ms) a recovery took 138 ms once while a QEMU guest held one of the
    two cores (CI runs it beside the suite); unloaded it takes ~60 ms."""
    ecu = subprocess.Popen(["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "ecu", "--bus",
                            "udp_multicast", "--time-scale", "0.1"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.0)
        junit = tmp_path / "ecu.xml"
        result = _hil("conformance", "--bus", "udp_multicast", "--time-scale", "0.1", "--junit", str(junit),
                      cwd=tmp_path, netns=namespace)
        assert result.returncode == 0, result.stdout + result.stderr
        assert result.stdout.splitlines()[-1].endswith("checks passed")
        assert ElementTree.parse(junit).getroot().find("testsuite").get("failures") == "0"
    finally:
        ecu.send_signal(signal.SIGTERM)
        try:
            ecu.wait(timeout=30)
        except subprocess.TimeoutExpired:
            ecu.kill()
            ecu.wait()
