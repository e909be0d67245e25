"""Every user error: one stderr line `hil: error: ...`, exit 2, and nothing left behind.

Each case runs `python3 -m hil ...` as a subprocess in a fresh folder and checks the exit code,
that stderr is exactly one line starting with `hil: error:`, and that no file or folder appeared
anywhere under that folder (no --out, no runs/). The node cases (`hil ecu`, `hil plant`) that
get past the bus check run on udp_multicast inside a network namespace the test creates.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from hil.wire.bus import python_can_config, vcan_state
from hil.wire.dbc import default_dbc_path

TIMEOUT_S = 120
FD_DBC = default_dbc_path().with_name("brake_hil_fd.dbc")


def _env() -> dict[str, str]:
    env = {key: value for key, value in os.environ.items() if not key.startswith("CAN_")}
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def _snapshot(root: Path) -> set[str]:
    return {str(path.relative_to(root)) for path in root.rglob("*")}


def _hil(cwd: Path, *args: str, prefix: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    return subprocess.run([*prefix, sys.executable, "-m", "hil", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=TIMEOUT_S, env=_env())


def _without_message(text: str, frame_id: int) -> str:
    """The DBC ``text`` without message ``frame_id`` (its BO_ block, comments and attributes)."""
    kept, skipping = [], False
    for line in text.splitlines(keepends=True):
        if line.startswith(f"BO_ {frame_id} "):
            skipping = True
            continue
        if skipping:
            if line.strip():
                continue
            skipping = False
        if re.search(rf"\b(BO_|SG_) {frame_id} ", line):
            continue
        kept.append(line)
    return "".join(kept)


def _write_dbc_inputs(folder: Path) -> None:
    """Per profile, a DBC lacking the wheel-speed message and one whose control message has GenMsgCycleTime 0;
    an FD DBC without its accelerometer message."""
    text = default_dbc_path().read_text()
    (folder / "missing_message.dbc").write_text(_without_message(text, 192))
    zero = text.replace('BA_ "GenMsgCycleTime" BO_ 160 2;', 'BA_ "GenMsgCycleTime" BO_ 160 0;')
    assert zero != text
    (folder / "zero_cycle.dbc").write_text(zero)
    fd = FD_DBC.read_text()
    (folder / "fd_missing_message.dbc").write_text(_without_message(fd, 192))   # SNS_ChassisFast
    zero = fd.replace('BA_ "GenMsgCycleTime" BO_ 160 1;', 'BA_ "GenMsgCycleTime" BO_ 160 0;')
    assert zero != fd
    (folder / "fd_zero_cycle.dbc").write_text(zero)
    (folder / "fd_no_accelerometer.dbc").write_text(_without_message(fd, 194))   # IMU_Accel


@pytest.fixture
def workdir(tmp_path) -> Path:
    """A fresh cwd holding what the cases point at: a folder, a file, a non-empty folder, two bad DBCs."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    (cwd / "adir").mkdir()
    (cwd / "afile").write_text("not a folder\n")
    (cwd / "full").mkdir()
    (cwd / "full" / "notes.txt").write_text("an earlier run's folder\n")
    (cwd / "inputs").mkdir()
    _write_dbc_inputs(cwd / "inputs")
    return cwd


def assert_user_error(cwd: Path, result: subprocess.CompletedProcess, before: set[str], *needles: str) -> str:
    lines = result.stderr.splitlines()
    assert result.returncode == 2, f"exit {result.returncode}; stderr:\n{result.stderr}"
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}:\n{result.stderr}"
    assert lines[0].startswith("hil: error: "), lines[0]
    for needle in needles:
        assert needle in lines[0], f"{needle!r} not in: {lines[0]}"
    created = _snapshot(cwd) - before
    assert not created, f"left behind: {sorted(created)}"
    return lines[0]


# (id, extra arguments, the commands it applies to, text the error line must contain)
OPTION_CASES = [
    ("disturbance-nan", ["--disturbance", "nan"], ("sim", "run", "compare"), ["--disturbance", "nan"]),
    ("disturbance-inf", ["--disturbance", "inf"], ("sim", "run", "compare"), ["--disturbance", "inf"]),
    ("disturbance-1e9", ["--disturbance", "1e9"], ("sim", "run", "compare"), ["--disturbance", "1000000000"]),
    # read as a number (not as an unknown option -1e9), then refused as out of range
    ("disturbance--1e9", ["--disturbance", "-1e9"], ("sim", "run", "compare"), ["--disturbance", "-1000000000"]),
    ("out-is-a-file", ["--out", "afile"], ("sim", "run", "compare"), ["--out afile", "not a directory"]),
    ("out-under-a-file", ["--out", "afile/sub"], ("sim", "run", "compare"), ["--out afile/sub", "which is a file"]),
    ("out-in-proc", ["--out", "/proc/x"], ("sim", "run", "compare"), ["--out /proc/x", "cannot create"]),
    ("out-not-empty", ["--out", "full"], ("sim", "run", "compare"), ["--out full", "not empty", "--force"]),
    ("seed-negative", ["--seed", "-1"], ("sim", "run", "compare"), ["--seed", "-1"]),
    ("seed-not-integer", ["--seed", "1.5"], ("sim", "run", "compare"), ["--seed", "1.5"]),
    ("vehicle-dir", ["--vehicle", "adir"], ("sim", "run", "compare"), ["adir", "directory"]),
    ("controller-config-dir", ["--controller-config", "adir"], ("sim", "run", "compare"), ["adir", "directory"]),
    ("dbc-dir", ["--dbc", "adir"], ("sim", "run", "compare"), ["adir", "is a directory"]),
    ("dbc-missing-message", ["--dbc", "inputs/missing_message.dbc"], ("sim", "run", "compare"),
     ["inputs/missing_message.dbc", "WheelSpeedFront"]),
    ("dbc-zero-cycle", ["--dbc", "inputs/zero_cycle.dbc"], ("sim", "run", "compare"),
     ["inputs/zero_cycle.dbc", "EBCM_MotorTorqueReq", "GenMsgCycleTime"]),
    ("startup-timeout-negative", ["--startup-timeout", "-1"], ("run",), ["--startup-timeout"]),
    ("time-scale-zero", ["--time-scale", "0"], ("run",), ["--time-scale"]),
    ("unknown-surface", ["--surface", "mud"], ("sim", "run", "compare"), ["unknown surface 'mud'"]),
    ("trace-decimate-zero", ["--trace-decimate", "0"], ("sim", "run"), ["--trace-decimate", "0"]),
    ("bus-log-rotate-negative", ["--bus-log-rotate", "-1"], ("run",), ["--bus-log-rotate", "-1"]),
    ("bus-log-unknown", ["--bus-log", "xz"], ("run",), ["--bus-log", "xz"]),
    ("repeat-not-a-cycle", ["--repeat", "2"], ("sim", "run"), ["--repeat applies to the full drive cycles"]),
    ("mismatch-unknown-key", ["--mismatch", "mass=+20%,foo=+1%"], ("sim", "run", "compare"),
     ["--mismatch foo: unknown key", "jw"]),
    ("mismatch-no-percent", ["--mismatch", "mass=20"], ("sim",), ["--mismatch 'mass=20'", "KEY=+N%"]),
    ("mismatch-too-large", ["--mismatch", "jw=+80%"], ("sim",), ["--mismatch jw: +80% is outside"]),
    ("actuators-unknown", ["--actuators", "slow"], ("sim",), ["--actuators", "slow"]),
    ("ecu-jit-unknown", ["--ecu-jit", "fast"], ("sim",), ["--ecu-jit", "fast"]),
    ("ecu-jit-estimation", ["--ecu-jit", "on", "--estimation", "on"], ("sim", "run"), ["--ecu-jit on", "--estimation on"]),
    ("ecu-jit-plug-in", ["--ecu-jit", "on", "--controller", "abs"], ("sim",), ["--ecu-jit on", "--controller abs"]),
    ("rt-priority-out-of-range", ["--rt-priority", "100"], ("run",), ["--rt-priority", "1..99", "100"]),
    ("rt-priority-lockstep", ["--rt-priority", "50", "--clock", "lockstep"], ("run",), ["--rt-priority", "lockstep"]),
    ("rt-priority-threads", ["--rt-priority", "50", "--clock", "realtime"], ("run",),
     ["--rt-priority 50", "--bus virtual"]),
    ("idle-poll-lockstep", ["--idle-poll", "--clock", "lockstep"], ("run",), ["--idle-poll", "lockstep"]),
    ("idle-poll-threads", ["--idle-poll", "--clock", "realtime"], ("run",), ["--idle-poll ecu", "--bus virtual"]),
    ("idle-poll-unknown", ["--idle-poll", "some"], ("run",), ["--idle-poll", "some"]),
    ("robustness-bad-case", ["--robustness", "rw=+3%;bogus=+1%"], ("compare",), ["--mismatch bogus: unknown key"]),
]
CASES = [pytest.param(command, extra, needles, id=f"{command}-{name}")
         for name, extra, commands, needles in OPTION_CASES for command in commands]


@pytest.mark.parametrize("command, extra, needles", CASES)
def test_option_error_is_one_line_and_leaves_nothing(workdir, command, extra, needles):
    # `hil run` gets an explicit --bus: without one it first prints a notice about the fallback bus
    # (see test_run_fallback_notice_does_not_precede_an_out_error)
    bus = ["--bus", "virtual"] if command == "run" else []
    before = _snapshot(workdir)
    result = _hil(workdir, command, "emergency", *extra, *bus, "--no-report" if command != "compare" else "--quiet")
    line = assert_user_error(workdir, result, before, *needles)
    if "dbc" in extra[0]:
        assert "not found" not in line


# the FD profile (--dbc dbc/brake_hil_fd.dbc): a representative subset of the cases above, and its own DBC faults
FD_OPTION_CASES = [
    ("time-scale-zero", ["--time-scale", "0"], ("run",), ["--time-scale"]),
    ("dbc-missing-message", ["--dbc", "inputs/fd_missing_message.dbc"], ("sim", "run"),
     ["inputs/fd_missing_message.dbc", "WheelSpeedFront"]),
    ("dbc-zero-cycle", ["--dbc", "inputs/fd_zero_cycle.dbc"], ("run",),
     ["inputs/fd_zero_cycle.dbc", "EBCM_BrakeCmd", "GenMsgCycleTime"]),
    ("estimation-without-accelerometer", ["--dbc", "inputs/fd_no_accelerometer.dbc", "--estimation", "on"],
     ("sim",), ["inputs/fd_no_accelerometer.dbc", "LongAccel"]),
]
FD_CASES = [pytest.param(command, extra, needles, id=f"fd-{command}-{name}")
            for name, extra, commands, needles in FD_OPTION_CASES for command in commands]


@pytest.mark.parametrize("command, extra, needles", FD_CASES)
def test_fd_profile_option_error_is_one_line_and_leaves_nothing(workdir, command, extra, needles):
    dbc = [] if "--dbc" in extra else ["--dbc", str(FD_DBC)]
    bus = ["--bus", "virtual"] if command == "run" else []
    before = _snapshot(workdir)
    result = _hil(workdir, command, "emergency", *dbc, *extra, *bus, "--no-report" if command != "compare" else "--quiet")
    assert_user_error(workdir, result, before, *needles)


@pytest.mark.parametrize("command", ["sim", "run", "compare"])
def test_unknown_scenario(workdir, command):
    before = _snapshot(workdir)
    result = _hil(workdir, command, "nosuch", *(["--bus", "virtual"] if command == "run" else []))
    assert_user_error(workdir, result, before, "unknown scenario 'nosuch'", "emergency")


@pytest.mark.parametrize("command", ["sim", "run", "compare"])
def test_missing_scenario_is_one_line(workdir, command):
    before = _snapshot(workdir)
    assert_user_error(workdir, _hil(workdir, command), before, "scenario")


@pytest.mark.parametrize("command", ["sim", "run", "compare"])
def test_negative_disturbance_works_as_written(workdir, command):
    result = _hil(workdir, command, "emergency", "--disturbance", "-300", "--out", "ok", "--quiet",
                  *(["--no-report"] if command != "compare" else []),
                  *(["--bus", "virtual"] if command == "run" else []))
    assert result.returncode == 0, result.stderr
    summary_path = workdir / "ok" / ("proposed/summary.json" if command == "compare" else "summary.json")
    assert json.loads(summary_path.read_text())["disturbance_nm"] == -300.0
    assert {path.split(os.sep)[0] for path in _snapshot(workdir)} == {"adir", "afile", "full", "inputs", "ok"}


def test_failed_run_removes_the_parents_it_created(workdir):
    before = _snapshot(workdir)
    result = _hil(workdir, "sim", "emergency", "--out", "new/deeper/run", "--dbc", "inputs/missing_message.dbc")
    assert_user_error(workdir, result, before, "WheelSpeedFront")


@pytest.mark.skipif(vcan_state("vcan0") != "missing", reason="vcan0 exists here")
def test_run_on_a_missing_vcan0(workdir):
    before = _snapshot(workdir)
    result = _hil(workdir, "run", "emergency", "--bus", "socketcan:vcan0")
    assert_user_error(workdir, result, before, "vcan0 does not exist", "ip link add dev vcan0 type vcan")


def _needs_virtual_fallback(cwd: Path) -> None:
    if vcan_state("vcan0") != "missing":
        pytest.skip("vcan0 exists here: the default bus is not the virtual fallback")
    here = Path.cwd()
    try:
        os.chdir(cwd)
        if python_can_config() is not None:
            pytest.skip("a python-can config names a bus here")
    finally:
        os.chdir(here)


@pytest.mark.parametrize("argv", [["ecu"], ["plant", "emergency"]], ids=["ecu", "plant"])
def test_a_node_alone_on_the_virtual_fallback_is_refused(workdir, argv):
    _needs_virtual_fallback(workdir)
    before = _snapshot(workdir)
    result = _hil(workdir, *argv, "--out", "node")
    assert_user_error(workdir, result, before, "'virtual' bus", "--bus socketcan:vcan0", "--bus udp_multicast",
                      "`hil run`")


def test_run_fallback_notice_does_not_precede_an_out_error(workdir):
    _needs_virtual_fallback(workdir)
    before = _snapshot(workdir)
    assert_user_error(workdir, _hil(workdir, "run", "emergency", "--out", "afile"), before, "--out afile")


# -- the node subcommands, past the bus check: udp_multicast in a network namespace ---------------------



NODE_CASES = [
    ("ecu", ["--out", "afile"], ["--out afile", "not a directory"]),
    ("ecu", ["--out", "afile/sub"], ["which is a file"]),
    ("ecu", ["--out", "/proc/x"], ["--out /proc/x"]),
    ("ecu", ["--startup-timeout", "-1"], ["--startup-timeout"]),
    ("ecu", ["--time-scale", "0"], ["--time-scale"]),
    ("ecu", ["--controller-config", "adir"], ["adir", "directory"]),
    ("ecu", ["--dbc", "adir"], ["adir", "is a directory"]),
    ("ecu", ["--dbc", "inputs/missing_message.dbc"], ["inputs/missing_message.dbc", "WheelSpeedFront"]),
    ("ecu", ["--dbc", "inputs/zero_cycle.dbc"], ["inputs/zero_cycle.dbc", "GenMsgCycleTime"]),
    ("ecu", ["--surface", "mud"], ["unknown surface 'mud'"]),
    ("plant", ["--disturbance", "nan"], ["--disturbance"]),
    ("plant", ["--disturbance", "-1e9"], ["--disturbance", "-1000000000"]),
    ("plant", ["--seed", "-1"], ["--seed"]),
    ("plant", ["--vehicle", "adir"], ["adir", "directory"]),
    ("plant", ["--out", "afile"], ["--out afile"]),
    ("plant", ["--out", "/proc/x"], ["--out /proc/x"]),
    ("plant", ["--dbc", "inputs/missing_message.dbc"], ["inputs/missing_message.dbc"]),
    ("plant", ["--surface", "mud"], ["unknown surface 'mud'"]),
    ("plant-nosuch", [], ["unknown scenario 'nosuch'"]),
    # the FD profile
    ("ecu", ["--dbc", str(FD_DBC), "--time-scale", "0"], ["--time-scale"]),
    ("ecu", ["--dbc", "inputs/fd_zero_cycle.dbc"], ["inputs/fd_zero_cycle.dbc", "GenMsgCycleTime"]),
    ("plant", ["--dbc", "inputs/fd_missing_message.dbc"], ["inputs/fd_missing_message.dbc", "WheelSpeedFront"]),
]


@pytest.mark.netns
@pytest.mark.parametrize("kind, extra, needles", NODE_CASES,
                         ids=[f"{kind}-{'-'.join(extra).replace(str(FD_DBC), 'fd') or 'scenario'}" for kind, extra, _ in NODE_CASES])
def test_node_error_is_one_line_and_leaves_nothing(workdir, module_namespace, kind, extra, needles):
    argv = {"ecu": ["ecu"], "plant": ["plant", "emergency"], "plant-nosuch": ["plant", "nosuch"]}[kind]
    before = _snapshot(workdir)
    result = _hil(workdir, *argv, "--bus", "udp_multicast", "--startup-timeout", "3", *extra,
                  prefix=("ip", "netns", "exec", module_namespace))
    assert_user_error(workdir, result, before, *needles)


@pytest.mark.netns
def test_node_refuses_a_folder_holding_its_own_earlier_run(workdir, module_namespace):
    (workdir / "full" / "plant_trace.csv").write_text("tick\n")
    before = _snapshot(workdir)
    result = _hil(workdir, "plant", "emergency", "--bus", "udp_multicast", "--out", "full",
                  prefix=("ip", "netns", "exec", module_namespace))
    assert_user_error(workdir, result, before, "--out full", "already holds a plant run", "--force")


CYCLE_CASES = [
    ("unknown-unit", "time_s,speed_knots\n0,0\n1,2\n", ["unknown speed unit 'knots'"]),
    ("non-monotonic", "time_s,speed_mph\n0,0\n2,1\n1,2\n", ["line 4", "does not rise"]),
    ("negative-speed", "time_s,speed_mph\n0,0\n1,-3\n", ["line 3", "negative speed -3 mph"]),
]


@pytest.mark.parametrize("command", ["sim", "run"])
@pytest.mark.parametrize("name, text, needles", CYCLE_CASES, ids=[case[0] for case in CYCLE_CASES])
def test_bad_cycle_file_is_one_line(workdir, command, name, text, needles):
    (workdir / "inputs" / "cycle.csv").write_text(text)
    before = _snapshot(workdir)
    bus = ["--bus", "virtual"] if command == "run" else []
    result = _hil(workdir, command, "cycle", "--cycle", "inputs/cycle.csv", *bus, "--no-report")
    assert_user_error(workdir, result, before, "inputs/cycle.csv", *needles)
