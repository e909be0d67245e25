"""An interrupted `hil sweep` keeps its finished chunks and resumes; a killed one takes its workers with it."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from sweep_testkit import SMALL_SPEC, env, hil_sweep

psutil = pytest.importorskip("psutil")
WAIT_S = 180


def _start(tmp_path, out: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hil", "sweep", "spec.toml", "--out", out, "--quiet",
                             "--workers", "2", "--chunk-size", "1"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env(), start_new_session=True)


def _wait(condition, process, what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not condition():
        assert process.poll() is None, f"ended before {what}: {process.communicate()}"
        assert time.monotonic() < deadline, f"no {what} within {WAIT_S} s"
        time.sleep(0.1)


def test_ctrl_c_keeps_finished_chunks_and_the_rerun_completes_them(tmp_path):
    (tmp_path / "spec.toml").write_text(SMALL_SPEC)
    process = _start(tmp_path, "out")
    try:
        chunks = tmp_path / "out" / "chunks"
        _wait(lambda: chunks.is_dir() and any(chunks.glob("cases-*.json")), process, "finished chunk")
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=WAIT_S)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 2, stderr
    assert stderr.splitlines()[-1].startswith("hil: error: interrupted: ") and "resume" in stderr
    kept = sorted(path.name for path in chunks.glob("cases-*.json"))
    assert 1 <= len(kept) < 8 and not (tmp_path / "out" / "results.csv").exists()
    result = hil_sweep(tmp_path, "spec.toml", "--out", "out", "--quiet", "--workers", "2", "--chunk-size", "1")
    assert result.returncode == 0, result.stderr
    reference = hil_sweep(tmp_path, "spec.toml", "--out", "reference", "--quiet", "--workers", "1",
                          "--chunk-size", "8")
    assert reference.returncode == 0, reference.stderr
    assert (tmp_path / "out" / "results.csv").read_text() == (tmp_path / "reference" / "results.csv").read_text()


def test_a_killed_sweep_takes_its_worker_processes_with_it(tmp_path):
    (tmp_path / "spec.toml").write_text(SMALL_SPEC)
    process = _start(tmp_path, "killed")
    parent = psutil.Process(process.pid)
    try:
        _wait(lambda: len(parent.children(recursive=True)) >= 2, process, "worker processes")
        children = parent.children(recursive=True)
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
        gone, alive = psutil.wait_procs(children, timeout=60)
        assert alive == [], [p.pid for p in alive]
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        process.communicate()
