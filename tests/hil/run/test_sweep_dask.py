"""`hil sweep --scheduler`: the same sweep on an existing dask cluster (a scheduler and two workers started as
separate processes on 127.0.0.1) gives the results.csv of the local run."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from sweep_testkit import SMALL_SPEC, env, hil_sweep

START_TIMEOUT_S = 120


def _start(args: list[str], log) -> subprocess.Popen:
    # a session of its own: the worker's nanny and its worker process go with the group
    return subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=log, stderr=subprocess.STDOUT,
                            env=env(), start_new_session=True)


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def _scheduler_address(scheduler_file, scheduler: subprocess.Popen, log_path) -> str:
    """The scheduler's address, once its file holds complete JSON: dask creates the file before it writes it,
    so an existing but empty (or half-written) file means "not yet", not an error."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        assert time.monotonic() < deadline, log_path.read_text()
        assert scheduler.poll() is None, log_path.read_text()
        try:
            return json.loads(scheduler_file.read_text())["address"]
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            time.sleep(0.2)


def test_a_sweep_on_a_dask_scheduler_equals_the_local_run(tmp_path):
    distributed = pytest.importorskip("distributed")
    (tmp_path / "spec.toml").write_text(SMALL_SPEC)
    scheduler_file = tmp_path / "scheduler.json"
    processes = []
    with open(tmp_path / "cluster.log", "w") as log:
        try:
            processes.append(_start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                     "--scheduler-file", str(scheduler_file)], log))
            address = _scheduler_address(scheduler_file, processes[0], tmp_path / "cluster.log")
            assert address.startswith("tcp://127.0.0.1:")
            for _ in range(2):
                processes.append(_start(["worker", "--scheduler-file", str(scheduler_file), "--nthreads", "1",
                                         "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard"], log))
            with distributed.Client(address, timeout="60s") as client:
                client.wait_for_workers(2, timeout=START_TIMEOUT_S)
                assert len(client.scheduler_info()["workers"]) == 2
            remote = hil_sweep(tmp_path, "spec.toml", "--out", "remote", "--quiet", "--scheduler", address,
                               "--chunk-size", "3")
            assert remote.returncode == 0, remote.stderr
        finally:
            for process in reversed(processes):
                _stop(process)
    local = hil_sweep(tmp_path, "spec.toml", "--out", "local", "--quiet", "--workers", "2", "--chunk-size", "3")
    assert local.returncode == 0, local.stderr
    assert (tmp_path / "remote" / "results.csv").read_text() == (tmp_path / "local" / "results.csv").read_text()
    record = json.loads((tmp_path / "remote" / "sweep.json").read_text())
    assert record["scheduler"] == address and record["cases"] == 8


def test_an_unreachable_scheduler_is_one_line(tmp_path):
    pytest.importorskip("distributed")
    (tmp_path / "spec.toml").write_text(SMALL_SPEC)
    result = hil_sweep(tmp_path, "spec.toml", "--out", "out", "--quiet", "--scheduler", "tcp://127.0.0.1:9")
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("hil: error: --scheduler tcp://127.0.0.1:9: cannot connect")
    assert not (tmp_path / "out").exists()
