"""Helpers for the rig tests: run `hil sim` / `hil run` in-process and read their run folders."""
from __future__ import annotations

import itertools
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from hil.cli import main
from hil.run.runlog import read_summary, read_trace

_channel = itertools.count()
REPO = Path(__file__).resolve().parents[2]
SECOC_KEY_HEX = "000102030405060708090a0b0c0d0e0f"     # the tests' SecOC key, never a real one


def run_cli(args: list[str], out: Path) -> tuple[dict, dict]:
    """Run a `hil` subcommand writing to ``out``; return (summary, trace)."""
    code = main(args + ["--out", str(out), "--no-report", "--quiet"])
    assert code == 0, f"hil {' '.join(args)} exited {code}"
    return read_summary(out / "summary.json"), read_trace(out / "trace.csv")


def fresh_virtual_channel() -> str:
    return f"virtual:rig-test-{next(_channel)}"


def assert_bus_run_equals_quantized_sim(args: list[str], tmp_path: Path) -> tuple[dict, dict]:
    """`hil run ARGS` in lockstep on a fresh virtual channel equals `hil sim ARGS --quantize` in every trace
    column, bit for bit; returns (bus summary, sim summary)."""
    bus_summary, bus_trace = run_cli(["run", *args, "--bus", fresh_virtual_channel(), "--clock", "lockstep"],
                                     tmp_path / "bus")
    sim_summary, sim_trace = run_cli(["sim", *args, "--quantize"], tmp_path / "simq")
    for name, column in sim_trace.items():
        np.testing.assert_array_equal(bus_trace[name], column, err_msg=name)
    return bus_summary, sim_summary


def assert_two_processes_equal_single_thread(args: list[str], namespace: str, tmp_path: Path) -> dict:
    """`hil run ARGS --clock lockstep` as two processes on udp_multicast inside the network namespace equals the
    single-thread lockstep on virtual in every trace column, bit for bit; returns the two-process summary."""
    out = tmp_path / "two"
    options = [*args, "--clock", "lockstep", "--no-report", "--quiet"]
    command = ["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "run", *options,
               "--bus", "udp_multicast", "--out", str(out)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert result.returncode == 0, result.stderr
    reference = tmp_path / "single-thread"
    assert main(["run", *options, "--bus", "virtual", "--out", str(reference)]) == 0
    expected, got = read_trace(reference / "trace.csv"), read_trace(out / "trace.csv")
    for name, column in expected.items():
        np.testing.assert_array_equal(got[name], column, err_msg=name)
    return read_summary(out / "summary.json")


def authenticated(dbc: Path) -> bool:
    """Whether ``dbc`` declares SecOC-authenticated messages (then a run of it takes the tests' key)."""
    from hil.wire.dbc import load_dbc
    from hil.wire.secoc import secoc_profile

    return secoc_profile(load_dbc(dbc)) is not None


def run_hil(*args: str, key: bool = False, timeout: float = 3000) -> subprocess.CompletedProcess:
    """``python -m hil ARGS`` as a subprocess from the repo root (``key``: with the tests' SecOC key in
    ``$HIL_SECOC_KEY``); asserts exit 0, with the tail of its stderr as the message."""
    env = {**os.environ, "HIL_SECOC_KEY": SECOC_KEY_HEX} if key else None
    result = subprocess.run([sys.executable, "-m", "hil", *args], cwd=REPO, capture_output=True, text=True,
                            timeout=timeout, env=env)
    assert result.returncode == 0, result.stderr[-2000:]
    return result


def stop_process(process: subprocess.Popen, timeout_s: float = 30.0) -> None:
    """SIGTERM a node process the test started, and SIGKILL it if it has not exited within ``timeout_s``."""
    import signal

    process.send_signal(signal.SIGTERM)
    try:
        process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
