"""Node faults outside the single-thread lockstep: in realtime over two processes (udp_multicast in a network
namespace this module creates) the runner kills, freezes (SIGSTOP/SIGCONT) and restarts the ECU process, and
freezes the plant process, at a time of the run, and the summary says what it did and how the other node reacted.

Wall-time tolerant: the faults land within the runner's poll of their time, and the assertions hold on a
loaded 2-core machine (a node's safe state is counted in its own ticks, not in wall time)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import can
import cantools
import numpy as np
import pytest

from controller.brake_controller import Mode
from hil.cli import main
from hil.run.runlog import read_node_trace
from hil.wire.dbc import default_dbc_path

pytestmark = pytest.mark.netns
PERIOD = 0.002


def _run(namespace, out, *faults):
    command = ["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "run", "emergency", "--bus",
               "udp_multicast", "--clock", "realtime", "--out", str(out), "--no-report", "--quiet"]
    for fault in faults:
        command += ["--fault", fault]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert result.returncode == 0, result.stderr
    return json.loads((out / "summary.json").read_text()), json.loads((out / "plant_stats.json").read_text())


def _longest_stall_s(out) -> float:
    """The longest stall of a run's nodes beyond their normal cadence [s], for a run with one freeze of the ECU
    and then one restart: the longest silence of WSS_WheelSpeeds on the bus log past its 3-cycle timeout (the
    plant), and the longest wall-time gap between an ECU instance's trace rows past their spacing (the ECU; in
    the first instance the freeze's own gap, its largest, is not a stall). Realtime at K = 1: wall time is run
    time."""
    wss = cantools.database.load_file(str(default_dbc_path())).get_message_by_name("WSS_WheelSpeeds")
    stamps = np.array([m.timestamp for m in can.LogReader(str(out / "bus.log")) if m.arbitration_id == wss.frame_id])
    plant = float(np.diff(stamps).max()) - 3 * wss.cycle_time / 1000 if len(stamps) > 1 else 0.0
    trace = read_node_trace(out / "ecu_trace.csv")   # both instances, appended: the tick count starts again
    split = int(np.argmax(np.diff(trace["tick"]) < 0)) + 1
    first, restarted = (np.diff(trace["wall_s"][:split]), np.diff(trace["wall_s"][split:]))
    first = np.sort(first)[:-1]
    ecu = max((float(gaps.max() - np.median(gaps)) for gaps in (first, restarted) if len(gaps)), default=0.0)
    return max(plant, ecu, 0.0)


def _running_s(wall_s: np.ndarray, start_s: float, end_s: float) -> float:
    """A node's running time within the wall-time window [start_s, end_s] [s]: the window's length less the parts
    of it that fall in a gap between two of its trace rows longer than 2 periods (a stall of the node)."""
    rows = np.sort(wall_s)
    before, after = rows[:-1], rows[1:]
    stalls = after - before > 2 * PERIOD
    overlap = np.minimum(after[stalls], end_s) - np.maximum(before[stalls], start_s)
    return max(end_s - start_s - float(np.clip(overlap, 0.0, None).sum()), 0.0)


def test_ecu_process_killed_the_plant_holds_its_safe_state(tmp_path, module_namespace):
    summary, plant = _run(module_namespace, tmp_path / "kill", "node:ecu:kill@1.0")
    faults = summary["faults"]
    assert faults["ecu_exit_s"] == pytest.approx(1.0, abs=0.2)
    assert [event["action"] for event in faults["ecu_process"]["events"]] == ["kill"]
    assert summary["ecu_end"].startswith("killed by a node fault at t = ")
    # from the kill to the end of the run the plant applies its own safe state (within 3 cycles of the kill)
    remaining = plant["ticks"] - round((faults["ecu_exit_s"] + 3 * PERIOD) / PERIOD)
    assert plant["safe_state_ticks"] >= 0.95 * remaining
    assert summary["stopped"] is True and summary["distance_ratio"] <= 1.10


def test_ecu_process_frozen_then_restarted(tmp_path, module_namespace):
    summary, plant = _run(module_namespace, tmp_path / "freeze", "node:ecu:freeze=100ms@0.6",
                          "node:ecu:restart@1.6")
    events = summary["faults"]["ecu_process"]["events"]
    assert [event["action"] for event in events] == ["freeze", "thaw", "restart", "started"]
    assert events[1]["at_s"] - events[0]["at_s"] == pytest.approx(0.1, abs=0.05)
    assert summary["faults"]["ecu_restarts"] == 1 and summary["ecu_end"]      # the new ECU ended by the protocol
    assert plant["safe_state_ticks"] >= 0.1 / PERIOD * 0.8                    # the plant covered the freeze
    # the plant's command receivers saw both gaps (the freeze, the restart: the commands went stale) and took
    # the commands again after each, the restarted ECU's new counters included (how its receivers see a new
    # counter depends on where the old one stood: a jump, a repeat, a wrong sequence, or, 1 in 16, nothing)
    for name, entry in summary["faults"]["plant_received"].items():
        assert entry["stale_events"] >= 2, name
        assert entry["received"] >= 0.9 * summary["frames"][name]["sent"], name
    # no genuine sensor frame was refused: what queued behind the freeze, or at the new process's start, is
    # the plant's samples a cycle apart each, not a jump (a rate check that took it for one kept the ECU in
    # its safe state for 0.25-0.57 s after the thaw or the restart)
    assert summary["faults"]["ecu_implausible"] == {}
    reaction = summary["faults"]["ecu_reaction"]
    assert reaction["mode"][0][0] < events[0]["at_s"]   # the first, killed instance's reaction is kept too
    safe_state = reaction["safe_state"]
    # no long safe state after the thaw or the restart (the last interval: the plant's end of run). A stall of
    # the machine is not the ECU's doing: a late plant tick adds intervals of a few ms, and a stall of the plant
    # (its sensor frames silent on the bus) or of the ECU (no tick in its trace) adds up to its own length. So the
    # longest interval is asserted against 50 ms plus the longest stall this run measured, which is ~0 on an
    # idle machine (a CI host running the QEMU guest beside the suite once stalled a node for ~80 ms)
    allowed = 0.05 + _longest_stall_s(tmp_path / "freeze")
    assert max((t1 - t0 for t0, t1 in safe_state[:-1]), default=0.0) <= allowed, (safe_state, allowed)
    assert summary["stopped"] is True and summary["distance_ratio"] <= 1.10


def test_plant_process_frozen_its_physics_stops_the_ecu_holds_its_safe_state_and_both_resume(tmp_path,
                                                                                                module_namespace):
    freeze_s = 0.1
    out = tmp_path / "plant-freeze"
    summary, plant = _run(module_namespace, out, "node:plant:freeze=100ms@1.0")
    events = summary["faults"]["plant_process"]["events"]
    assert [(event["action"], event["node"]) for event in events] == [("freeze", "plant"), ("thaw", "plant")]
    assert summary["faults"]["ecu_process"]["events"] == []
    # the plant's physics stood still: one period of its simulated time across the gap in its wall time, the
    # car's speed continuous; after SIGCONT it skipped the ticks it missed instead of bunching them
    trace = read_node_trace(out / "plant_trace.csv")
    gap = int(np.argmax(np.diff(trace["wall_s"])))
    assert trace["wall_s"][gap + 1] - trace["wall_s"][gap] >= 0.8 * freeze_s
    assert trace["time_s"][gap + 1] - trace["time_s"][gap] == pytest.approx(PERIOD)
    assert abs(trace["speed_mps"][gap + 1] - trace["speed_mps"][gap]) < 0.1
    assert plant["skipped_ticks"] >= 0.8 * freeze_s / PERIOD
    # the ECU: in its safe state from 5 of its ticks after the plant's last frames (the 3-cycle timeout, the
    # strict '>', the tick that may have started before the frames came) until they returned, then in control
    ecu = read_node_trace(out / "ecu_trace.csv")
    stopped_wall, resumed_wall = trace["wall_s"][gap], trace["wall_s"][gap + 1]
    after = ecu["wall_s"] > stopped_wall
    first_tick = ecu["tick"][after][0]
    settled = after & (ecu["tick"] >= first_tick + 3 + 2)
    frozen = settled & (ecu["wall_s"] < resumed_wall - 5 * PERIOD)
    assert (ecu["mode"][frozen] == int(Mode.SAFE_STATE)).all()
    # and the window held ticks: half of those the ECU had the time for, 10 at least when it had 20. A stall of
    # the ECU itself (a loaded 2-core host once stalled it for most of the 100 ms) leaves no rows to judge, so the
    # count is held to the ECU's own running time in the window, measured from its trace
    window = (ecu["wall_s"][settled][0], resumed_wall - 5 * PERIOD)
    ticks_with_time = _running_s(ecu["wall_s"], *window) / PERIOD
    assert frozen.sum() >= min(10, 0.5 * ticks_with_time), (frozen.sum(), ticks_with_time)
    assert (ecu["mode"][ecu["wall_s"] > resumed_wall] != int(Mode.SAFE_STATE)).any()
    # its inputs came back with the next alive counters: nothing refused, nothing to requalify
    assert summary["faults"]["ecu_implausible"] == {} and summary["faults"].get("ecu_requalified", {}) == {}
    # the freeze is the ECU's longest safe-state interval (under load a late plant tick adds 2 ms ones; the last
    # interval is the plant's end of run): the freeze's length, and the slow inputs' return after it
    safe_state = summary["faults"]["ecu_reaction"]["safe_state"]
    held = max(t1 - t0 for t0, t1 in safe_state[:-1])
    frozen_s = events[1]["at_s"] - events[0]["at_s"]                 # SIGSTOP to SIGCONT, as the runner sent them
    assert 0.8 * frozen_s <= held <= frozen_s + 0.06
    assert summary["stopped"] is True and summary["distance_ratio"] <= 1.10


def test_node_faults_are_refused_where_they_cannot_run(tmp_path, capsys):
    code = main(["run", "emergency", "--bus", "virtual", "--clock", "realtime", "--out", str(tmp_path / "t"),
                 "--quiet", "--fault", "node:ecu:kill@1.0"])
    assert code == 2
    assert "node faults run in the single-thread lockstep" in capsys.readouterr().err
