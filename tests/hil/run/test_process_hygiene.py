"""Process and folder hygiene: a killed runner leaves no node process; a rerun leaves no stale file.

- SIGKILL of `hil run` on a two-process bus (udp_multicast in a network namespace the test creates
  and deletes): both node processes get SIGTERM from the kernel (PR_SET_PDEATHSIG), flush their
  logs and are gone within 2 s; `hil report` then reports what they logged, as interrupted.
- A rerun into a used --out is refused without --force; with --force the folder holds exactly
  what the new run writes (plus the user's own files), nothing from the earlier run.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

GONE_WITHIN_S = 2.0


def _env() -> dict[str, str]:
    env = {key: value for key, value in os.environ.items() if not key.startswith("CAN_")}
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def hil(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hil", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env=_env())




def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(word) for word in text.split()]


def _cmdline(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")
    except OSError:
        return []


def _running(pid: int) -> bool:
    """Alive and not a zombie (an exited child whose new parent has not reaped it yet)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"


@pytest.mark.netns
def test_sigkill_of_the_runner_leaves_no_node_process(tmp_path, namespace):
    cwd, out = tmp_path / "cwd", tmp_path / "run"
    cwd.mkdir()
    runner = subprocess.Popen(["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "run", "emergency",
                               "--bus", "udp_multicast", "--clock", "realtime", "--time-scale", "0.1",
                               "--out", str(out), "--no-report", "--quiet"],
                              cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_env())
    nodes: dict[str, int] = {}
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and runner.poll() is None:
            for child in _children(runner.pid):   # `ip netns exec` execs the runner itself
                words = _cmdline(child)
                for kind in ("ecu", "plant"):
                    if words[2:4] == ["hil", kind]:
                        nodes[kind] = child
            traces = [out / f"{kind}_trace.csv" for kind in ("ecu", "plant")]
            if len(nodes) == 2 and all(path.is_file() and path.stat().st_size > 20000 for path in traces):
                break
            time.sleep(0.1)
        assert runner.poll() is None and len(nodes) == 2, f"the nodes never ran ({nodes})"
        os.kill(runner.pid, signal.SIGKILL)
        runner.wait(timeout=10)
        killed_at = time.monotonic()
        while time.monotonic() - killed_at < GONE_WITHIN_S and any(_running(pid) for pid in nodes.values()):
            time.sleep(0.02)
        alive = {kind: pid for kind, pid in nodes.items() if _running(pid)}
    finally:
        if runner.poll() is None:
            runner.kill()
            runner.wait()
        for pid in nodes.values():   # only if the test failed: never leave them behind
            if _running(pid):
                os.kill(pid, signal.SIGKILL)
    assert not alive, f"still running {GONE_WITHIN_S:g} s after the runner was killed: {alive}"

    # they stopped on SIGTERM and flushed: stats written, traces end with a complete row, folder marked
    for kind in ("ecu", "plant"):
        assert json.loads((out / f"{kind}_stats.json").read_text())["startup_wait_s"] >= 0
        assert (out / f"{kind}_trace.csv").read_text().endswith("\n")
    marker = (out / "interrupted.txt").read_text()
    assert "the plant node was interrupted" in marker and "the ecu node was interrupted" in marker
    assert not list(cwd.iterdir())
    # and what they logged is a run folder `hil report` can read (the runner's bus.log, cut by the kill)
    result = hil("report", str(out), cwd=cwd)
    assert result.returncode == 0, result.stderr
    assert (out / "report.md").read_text().startswith("> **Interrupted run**: the ")


def _files(folder: Path) -> set[str]:
    return {str(path.relative_to(folder)) for path in folder.rglob("*")}


@pytest.fixture(scope="module")
def fresh_emergency(tmp_path_factory) -> set[str]:
    """What `hil sim emergency` writes into a new folder."""
    folder = tmp_path_factory.mktemp("fresh")
    result = hil("sim", "emergency", "--out", str(folder / "run"), "--quiet", cwd=folder)
    assert result.returncode == 0, result.stderr
    return _files(folder / "run")


@pytest.mark.parametrize("earlier", [
    pytest.param(["sim", "us06"], id="sim-us06"),
    pytest.param(["run", "us06", "--bus", "virtual"], id="run-us06"),
    pytest.param(["compare", "emergency"], id="compare"),
])
def test_rerun_into_a_used_folder(tmp_path, fresh_emergency, earlier):
    cwd, out = tmp_path / "cwd", tmp_path / "cwd" / "D"
    cwd.mkdir()
    first = hil(*earlier, "--out", str(out), "--quiet", cwd=cwd)
    assert first.returncode == 0, first.stderr
    (out / "my_notes.txt").write_text("mine, not the rig's\n")
    used = _files(out)
    if earlier[1] == "us06":
        assert "us06_cycle.png" in used
    # without --force: refused with one line, nothing touched
    refused = hil("sim", "emergency", "--out", str(out), "--quiet", cwd=cwd)
    assert refused.returncode == 2
    assert refused.stderr.splitlines() == [f"hil: error: --out {out}: not empty (choose a new folder, or --force "
                                           "to replace the run there)"]
    assert _files(out) == used
    # with --force: exactly a fresh emergency run's files, plus the user's own
    forced = hil("sim", "emergency", "--out", str(out), "--force", "--quiet", cwd=cwd)
    assert forced.returncode == 0, forced.stderr
    assert _files(out) == fresh_emergency | {"my_notes.txt"}
    assert json.loads((out / "summary.json").read_text())["scenario"] == "emergency"
    assert _files(cwd) == {"D"} | {f"D/{name}" for name in _files(out)}
