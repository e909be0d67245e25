"""`hil conformance`: the frame table from the DBC, the checks, the five broken variants, JUnit XML, the CLI.

The checks and the variants are tested deterministically in simulated time (`simulate_builtin`: the
ECU core and the rig's sensor schedule, no threads), unauthenticated and with a SecOC key on the FD
profile; the CLI's realtime self-test runs once per profile, slowed to K = 0.25, and an external ECU
process is checked over udp_multicast in a network namespace (classical, and FD authenticated).
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from xml.etree import ElementTree

import pytest

from hil.errors import HilError
from hil.run.conformance import format_frame_table, frame_table, junit_xml
from hil.run.conformance_selftest import EXPECTED_FAILURE, KEY_VARIANTS, VARIANTS, _fastest_tx, simulate_builtin, \
    variants
from hil.wire.dbc import load_dbc
from hil.wire.secoc import KEY_ENV, parse_key, secoc_profile
from rig_testkit import stop_process

ROOT = Path(__file__).resolve().parents[3]
DB = load_dbc()
FD_DB = load_dbc(ROOT / "dbc" / "brake_hil_fd.dbc")
# both profiles pass the same checks: the FD profile's E2E covers the authentic PDU, before the SecOC trailer
PROFILES = pytest.mark.parametrize("db", [DB, FD_DB], ids=["classical", "fd"])
KEY_HEX = "2b7e151628aed2a6abf7158809cf4f3c"
KEY = parse_key(KEY_HEX, "test key")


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
    # the FD profile's table names each frame's SecOC trailer (what a keyed ECU must send), not its signals
    profile = secoc_profile(db)
    assert ("SecOC (DataID)" in text) == (profile is not None)
    for name in (profile.messages if profile else ()):
        if name in tx | rx:
            layout = profile.messages[name]
            assert f"| 16-bit FV + 32-bit MAC ({layout.data_id}) |" in text and f"{name}_MAC [" not in text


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


def test_unauthenticated_fd_run_has_no_secoc_rows():
    """Without a key the FD profile runs as before: no MAC or freshness rows, no wrong-MAC phase."""
    names = [c.name for c in simulate_builtin(FD_DB)]
    assert not [n for n in names if n.startswith(("SecOC", "wrong MAC"))]


def test_authenticated_builtin_ecu_passes_every_check_with_a_key():
    checks = simulate_builtin(FD_DB, key=KEY)
    assert [c for c in checks if not c.passed] == [] and not [c for c in checks if c.skipped]
    by_name = {c.name: c for c in checks}
    authenticated = [m for m in FD_DB.messages if "EBCM" in m.senders and m.cycle_time
                     and m.name in secoc_profile(FD_DB).messages]
    assert authenticated          # EBCM_BrakeCmd: the 1 ms command frame
    for message in authenticated:
        mac, fresh = by_name[f"SecOC MAC {message.name}"], by_name[f"SecOC freshness {message.name}"]
        assert mac.detail.startswith(f"{message.name}: 0 of 2399 frames")
        assert fresh.detail.startswith(f"{message.name}: 0 repeated or older and 0 more than W = 1000 ahead")
    # the wrong-MAC frames are no frame to the ECU: the same reaction and bound as a stopped input
    assert "SAFE_STATE + InputStale after 41.0 ms (bound 44 ms" in by_name["wrong MAC: safe state"].detail
    assert by_name["wrong MAC: recovery"].passed


@pytest.mark.parametrize("variant", variants(KEY))
def test_each_broken_variant_is_caught_with_a_key(variant):
    """With a key the five are caught by their own check and no SecOC row (a broken ECU still authenticates
    what it sends); bad-mac and frozen-freshness by the MAC and the freshness check alone."""
    checks = simulate_builtin(FD_DB, variant, key=KEY)
    failed = [c.name for c in checks if not c.passed]
    assert any(name.startswith(EXPECTED_FAILURE[variant]) for name in failed), failed
    related = {"no-safe-state": ("sensor timeout", "bad CRC", "wrong MAC"), "bad-crc": ("E2E CRC", "alive counter"),
               "wrong-cycle-time": ("cycle time", "sensor timeout", "bad CRC", "wrong MAC")}
    assert all(name.startswith(related.get(variant, (EXPECTED_FAILURE[variant],))) for name in failed), failed
    if variant in KEY_VARIANTS:
        assert failed == [f"{EXPECTED_FAILURE[variant]} {_fastest_tx(FD_DB, 'EBCM').name}"]


def test_an_ecu_that_accepts_wrong_macs_fails_the_wrong_mac_reaction(monkeypatch):
    """An ECU that does not verify MACs (it takes the forged frames, valid CRC, as genuine) stays in control:
    only the wrong-MAC reaction fails; the bad-CRC and timeout reactions still pass."""
    from hil.wire.secoc import SecOC

    monkeypatch.setattr(SecOC, "verify", lambda self, frame_id, data: True)   # the ECU's receive side only
    checks = simulate_builtin(FD_DB, key=KEY)
    failed = [c for c in checks if not c.passed]
    assert [c.name for c in failed] == ["wrong MAC: safe state"], [c.name for c in failed]
    assert failed[0].detail.startswith("SNS_ChassisFast with a wrong MAC: no SAFE_STATE with InputStale")
    assert {c.name for c in checks if c.skipped} == {"wrong MAC: recovery"}


def test_a_late_reaction_to_a_wrong_mac_fails():
    late = {c.name: c for c in simulate_builtin(FD_DB, timeout_cycles=60, key=KEY)}
    assert not late["wrong MAC: safe state"].passed and "(bound 44 ms" in late["wrong MAC: safe state"].detail
    assert late["SecOC MAC EBCM_BrakeCmd"].passed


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
def test_a_stall_of_the_rig_itself_is_not_blamed_on_the_ecu_and_only_its_own_frames_are_excused(db):
    """The realtime rig records where its own process sent nothing for longer than its fastest input's timeout
    (a loaded host; once in CI): the ECU's safe state from there to one bound after is the right reaction."""
    name = "no safe state with valid inputs"
    stalled = {c.name: c for c in simulate_builtin(db, rig_silences=((0.40, 0.45, True),))}
    assert stalled[name].passed and not stalled[name].skipped
    assert "after the rig's own stalls not judged (1 stall(s), the longest" in stalled[name].detail
    assert [c.name for c in stalled.values() if not c.passed] == []
    # the same silence, not recorded (an ECU that drops its inputs looks like this): the check fails
    unrecorded = {c.name: c for c in simulate_builtin(db, rig_silences=((0.40, 0.45, False),))}
    assert not unrecorded[name].passed and "frames in SAFE_STATE before any fault" in unrecorded[name].detail
    # a recorded stall excuses its own interval, not another one
    both = {c.name: c for c in simulate_builtin(db, rig_silences=((0.30, 0.35, True), (0.50, 0.55, False)))}
    assert not both[name].passed and "1 stall(s)" in both[name].detail


@PROFILES
def test_a_stall_of_the_rig_as_its_input_returns_delays_the_recovery_it_is_measured_from(db):
    """The stopped input returns at 0.8 s and the rig then sends nothing for 50 ms, more than one reaction bound:
    the ECU rightly stays in its safe state. Recorded, its recovery is measured from the stall's end; unrecorded,
    the same frames are a late recovery; a stall that ends before the phase does changes nothing."""
    name = "sensor timeout: recovery"
    clean = {c.name: c for c in simulate_builtin(db)}[name]
    stalled = {c.name: c for c in simulate_builtin(db, rig_silences=((0.80, 0.85, True),))}
    assert stalled[name].passed, stalled[name].detail
    assert "the rig itself stalled until 50 ms after the phase, measured from there" in stalled[name].detail
    assert [c.name for c in stalled.values() if not c.passed] == []
    unrecorded = {c.name: c for c in simulate_builtin(db, rig_silences=((0.80, 0.85, False),))}[name]
    assert not unrecorded.passed and "stalled" not in unrecorded.detail
    late_ms = float(unrecorded.detail.split("left SAFE_STATE ")[1].split(" ms")[0])
    assert late_ms > 50.0   # the silence, then the ECU's own recovery
    inside = {c.name: c for c in simulate_builtin(db, rig_silences=((0.70, 0.75, True),))}[name]
    assert inside.passed and inside.detail == clean.detail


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


def _hil(*args, cwd, timeout=300, netns=None, env=None):
    command = [sys.executable, "-m", "hil", *args]
    if netns:
        command = ["ip", "netns", "exec", netns, *command]
    environ = {k: v for k, v in os.environ.items() if k != KEY_ENV}
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env={**environ, **(env or {})})


@pytest.mark.parametrize("args, words", [
    ([], "--bus"), (["--bus", "virtual"], "virtual bus does not leave this process"),
    (["--self-test", "--node", "ABS"], "no node 'ABS'"), (["--self-test", "--time-scale", "0"], "--time-scale"),
    (["--self-test", "--junit", "/nonexistent/x.xml"], "--junit"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, args, words):
    result = _hil("conformance", *args, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and words in result.stderr and "Traceback" not in result.stderr


@pytest.mark.parametrize("key_text, dbc, env, words", [
    (KEY_HEX, "brake_hil.dbc", None, "--key rig.key: DBC file "),
    (None, "brake_hil.dbc", {KEY_ENV: KEY_HEX}, f"${KEY_ENV}: DBC file "),
    (KEY_HEX[:-2], "brake_hil_fd.dbc", None, "--key rig.key: not a 128-bit key (expected 32 hex digits"),
    (None, "brake_hil_fd.dbc", {KEY_ENV: "xyz"}, f"${KEY_ENV}: not a 128-bit key"),
])
def test_bad_key_is_one_line_exit_2(tmp_path, key_text, dbc, env, words):
    args = ["--self-test", "--dbc", str(ROOT / "dbc" / dbc), "--junit", "out.xml"]
    if key_text is not None:
        (tmp_path / "rig.key").write_text(key_text + "\n")
        args += ["--key", "rig.key"]
    result = _hil("conformance", *args, cwd=tmp_path, env=env)
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.count("\n") == 1 and words in result.stderr and "Traceback" not in result.stderr
    if dbc == "brake_hil.dbc":
        assert result.stderr.endswith("brake_hil.dbc declares no authenticated (SecOC) message\n")
    assert KEY_HEX[:8] not in result.stderr + result.stdout       # the key is never echoed
    assert not (tmp_path / "out.xml").exists()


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
    secoc = " (SecOC: unauthenticated (no key: MACs and freshness not checked))" if "fd" in dbc else ""
    assert "built-in ECU: PASS" in result.stdout and lines[-1] == "self-test: PASS" + secoc
    for variant in VARIANTS:
        (line,) = [line for line in lines if line.startswith(variant + " ")]
        assert " caught: " in line
    suites = ElementTree.parse(junit).getroot().findall("testsuite")
    assert [s.get("failures") for s in suites] == ["0", "0"] and suites[1].get("tests") == "5"


@contextmanager
def _ecu_process(namespace: str, cwd: Path, *options: str):
    """`hil ecu --bus udp_multicast OPTIONS` as its own process in ``namespace``, given 1 s to start; SIGTERM
    (then SIGKILL after 30 s) when the block ends."""
    ecu = subprocess.Popen(["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "ecu", "--bus",
                            "udp_multicast", *options], cwd=cwd, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.0)
        yield ecu
    finally:
        stop_process(ecu)


@pytest.mark.netns
def test_external_ecu_process_over_udp_multicast(tmp_path, namespace):
    """Any ECU on the bus: `hil ecu` as its own process, checked by `hil conformance --bus udp_multicast`.

    Two processes whose reaction times are checked in wall time: at K = 0.1 the bounds (28 ms simulated) are
    280 ms of wall time. At K = 0.25 (112 ms) a recovery took 138 ms once while a QEMU guest held one of the
    two cores (CI runs it beside the suite); unloaded it takes ~60 ms."""
    with _ecu_process(namespace, tmp_path, "--time-scale", "0.1"):
        junit = tmp_path / "ecu.xml"
        result = _hil("conformance", "--bus", "udp_multicast", "--time-scale", "0.1", "--junit", str(junit),
                      cwd=tmp_path, netns=namespace)
        assert result.returncode == 0, result.stdout + result.stderr
        assert result.stdout.splitlines()[-1].endswith("checks passed")
        assert ElementTree.parse(junit).getroot().find("testsuite").get("failures") == "0"


@pytest.mark.netns
def test_authenticated_external_ecu_process_over_udp_multicast(tmp_path, namespace):
    """`hil ecu --key` on the FD profile as its own process, checked by `hil conformance --key` (the same key
    file): every MAC and freshness value of its 1 ms command frame, and its safe state on wrong-MAC frames.
    K = 0.1 (bounds 44 ms simulated, 440 ms wall): 24 s of drive."""
    (tmp_path / "rig.key").write_text(KEY_HEX + "\n")
    fd = str(ROOT / "dbc" / "brake_hil_fd.dbc")
    with _ecu_process(namespace, tmp_path, "--dbc", fd, "--key", "rig.key", "--time-scale", "0.1"):
        result = _hil("conformance", "--bus", "udp_multicast", "--dbc", fd, "--key", "rig.key", "--time-scale", "0.1",
                      cwd=tmp_path, netns=namespace)
        assert result.returncode == 0, result.stdout + result.stderr
        assert result.stdout.splitlines()[-1].endswith("checks passed; SecOC: authenticated (AES-128-CMAC)")
        for name in ("SecOC MAC EBCM_BrakeCmd", "SecOC freshness EBCM_BrakeCmd", "wrong MAC: safe state",
                     "wrong MAC: recovery"):
            assert f"PASS  {name}" in result.stdout
        assert KEY_HEX[:8] not in result.stdout + result.stderr
