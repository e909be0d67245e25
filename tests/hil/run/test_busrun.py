"""`hil run` on python-can's virtual bus: the single-thread lockstep reproduces `hil sim --quantize`
bit for bit (and the reference codec the fast one), realtime stops the car, an interrupted run keeps
its log."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import can
import cantools
import numpy as np
import pytest

from hil.wire.dbc import default_dbc_path
from rig_testkit import fresh_virtual_channel, run_cli


@pytest.mark.parametrize("scenario", ["emergency", "locked"])
def test_lockstep_bus_run_equals_quantized_sim_bit_for_bit(tmp_path, scenario):
    bus_summary, bus_trace = run_cli(["run", scenario, "--bus", fresh_virtual_channel(), "--clock", "lockstep"],
                                     tmp_path / "bus")
    sim_summary, sim_trace = run_cli(["sim", scenario, "--quantize"], tmp_path / "simq")
    plain_summary, _ = run_cli(["sim", scenario], tmp_path / "sim")
    assert bus_summary["stopped"] and sim_summary["stopped"]
    for name, column in sim_trace.items():
        np.testing.assert_array_equal(bus_trace[name], column, err_msg=name)
    assert bus_summary["stopping_distance_m"] == sim_summary["stopping_distance_m"]
    # the wire quantisation (DBC resolutions) costs < 0.5 % of stopping distance against full precision
    assert bus_summary["stopping_distance_m"] == pytest.approx(plain_summary["stopping_distance_m"], rel=0.005)


@pytest.mark.slow
def test_lockstep_us06_reproduces_sim(tmp_path):
    bus_summary, _ = run_cli(["run", "us06", "--bus", fresh_virtual_channel(), "--clock", "lockstep"],
                             tmp_path / "bus")
    sim_summary, _ = run_cli(["sim", "us06"], tmp_path / "sim")
    assert bus_summary["friction_used"] is False
    assert bus_summary["stopping_distance_m"] is None    # a drive cycle reports the distance driven
    assert bus_summary["distance_driven_m"] == pytest.approx(sim_summary["distance_driven_m"], rel=0.005)
    assert bus_summary["max_speed_error_mps"] == pytest.approx(sim_summary["max_speed_error_mps"], abs=0.1)


@pytest.mark.parametrize("dbc", [None, str(default_dbc_path().with_name("brake_hil_fd.dbc"))],
                         ids=["classical", "fd"])
def test_realtime_on_the_virtual_bus_stops_the_car(tmp_path, dbc):
    profile = ["--dbc", dbc] if dbc else []
    summary, trace = run_cli(["run", "emergency", "--bus", fresh_virtual_channel(), "--clock", "realtime",
                              *profile], tmp_path / "rt")
    sim_summary, _ = run_cli(["sim", "emergency", *profile], tmp_path / "sim")
    assert summary["stopped"] is True
    assert trace["speed_mps"][-1] <= 0.1
    # one tick of transport delay and wall-clock jitter: close to, not equal to, the reference
    assert summary["stopping_distance_m"] == pytest.approx(sim_summary["stopping_distance_m"], rel=0.03)
    assert summary["tick_latency_p99_us"] is not None and summary["deadline_misses"] >= 0
    # the host's steal time over the loop, beside the timing figures it moves (hil.run.steal): the loop's own wall
    # time, within its run's (this machine's /proc/stat has the column)
    steal = summary["host_steal"]
    assert 0.0 <= steal["steal_ms"] <= 1e3 * steal["cpu_s"] and 0.0 <= steal["share"] <= 1.0
    assert summary["stop_time_s"] <= steal["wall_s"]   # K = 1: the loop lasts at least the simulated stop


def test_sigterm_mid_run_keeps_every_logged_frame(tmp_path):
    out = tmp_path / "interrupted"
    process = subprocess.Popen([sys.executable, "-m", "hil", "run", "emergency", "--bus", "virtual",
                                "--clock", "realtime", "--time-scale", "0.2", "--out", str(out), "--no-report",
                                "--quiet"], stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    log = out / "bus.log"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (log.exists() and log.stat().st_size > 20000):
        time.sleep(0.1)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 130, stderr
    frames = list(can.LogReader(str(log)))
    assert len(frames) > 200
    db = cantools.database.load_file(default_dbc_path(), strict=True)
    for frame in frames:
        db.decode_message(frame.arbitration_id, frame.data)   # every frame logged so far decodes
    lines = log.read_text().splitlines()
    assert len(lines) == len(frames) and lines[-1].count("#") == 1   # the last line is complete
    assert (out / "plant_trace.csv").read_text().count("\n") > 10


def test_the_reference_codec_runs_the_whole_rig_bit_for_bit_like_the_fast_one(tmp_path):
    fast_summary, fast_trace = run_cli(["run", "emergency", "--bus", fresh_virtual_channel(), "--clock", "lockstep"],
                                       tmp_path / "fast")
    ref_summary, ref_trace = run_cli(["run", "emergency", "--bus", fresh_virtual_channel(), "--clock", "lockstep",
                                      "--codec", "reference"], tmp_path / "reference")
    assert (fast_summary["codec"], ref_summary["codec"]) == ("fast", "reference")
    for name, column in fast_trace.items():
        np.testing.assert_array_equal(ref_trace[name], column, err_msg=name)
    def frames(folder):   # the two runs use different virtual channels: compare time, ID and bytes
        return [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(tmp_path / folder / "bus.log"))]
    assert frames("fast") == frames("reference")
    assert ref_summary["frames"] == fast_summary["frames"]


def test_single_thread_lockstep_logs_every_frame_at_simulated_time(tmp_path):
    summary, trace = run_cli(["run", "emergency", "--bus", fresh_virtual_channel(), "--clock", "lockstep"],
                             tmp_path / "run")
    frames = list(can.LogReader(str(tmp_path / "run" / "bus.log")))
    assert summary["loop"] == "single-thread" and summary["log_time_base"] == "simulated"
    assert len(frames) == summary["logged_frames"] == sum(entry["sent"] for entry in summary["frames"].values())
    ticks = len(trace["time_s"])
    db = cantools.database.load_file(default_dbc_path(), strict=True)
    for name, entry in summary["frames"].items():
        # every frame the sender put on the wire was accepted by its receiver, none lost
        assert entry["received"] == entry["sent"] and entry["dropped"] == entry["rejected"] == 0, name
        cycle_ticks = round(db.get_message_by_name(name).cycle_time / 1000 / summary["control_period_s"])
        assert entry["sent"] == -(-ticks // cycle_ticks) or name.startswith("EBCM_S"), name
    stamps = sorted({frame.timestamp for frame in frames})
    assert stamps[0] == 0.0 and stamps[-1] == pytest.approx(trace["time_s"][-1])
    assert summary["cycle_time_median_ms"]["WSS_WheelSpeeds"] == pytest.approx(2.0)


@pytest.mark.netns
def test_a_streamed_two_process_lockstep_run_keeps_one_trace_with_every_node_column(tmp_path, namespace):
    """`hil run ... --trace-format gz` as two processes: the merged trace.csv.gz is the single-thread
    lockstep's in every trace column and carries the nodes' own columns, so the node traces (working files
    of the run) are gone; the run folder is whole."""
    import json

    from hil.cli import main
    from hil.run.runlog import read_trace

    out, reference = tmp_path / "two", tmp_path / "single-thread"
    options = ["emergency", "--clock", "lockstep", "--trace-format", "gz", "--no-report", "--quiet"]
    result = subprocess.run(["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "run", *options,
                             "--bus", "udp_multicast", "--out", str(out)],
                            capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert result.returncode == 0, result.stderr
    assert main(["run", *options, "--bus", "virtual", "--out", str(reference)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["node_traces_removed"] == ["plant_trace.csv.gz", "ecu_trace.csv.gz"]
    assert not list(out.glob("*_trace.csv*")) and (out / "timing.json").is_file()
    expected, got = read_trace(reference / "trace.csv.gz"), read_trace(out / "trace.csv.gz")
    for name, column in expected.items():
        np.testing.assert_array_equal(got[name], column, err_msg=name)
    ticks = np.arange(len(got["time_s"]), dtype=float)
    np.testing.assert_array_equal(got["plant_tick"], ticks)
    np.testing.assert_array_equal(got["ecu_tick"], ticks)   # every tick joined to the ECU's row of that tick
    assert np.all(np.isfinite(got["ecu_compute_us"])) and np.all(got["ecu_compute_us"] > 0)
    assert np.all(np.diff(got["plant_wall_s"]) >= 0) and np.all(got["plant_commands_valid"][10:] == 1)


@pytest.mark.parametrize("suffix", [".csv", ".csv.gz"])
def test_a_restarted_ecus_trace_is_appended_to_the_first_in_its_format(tmp_path, suffix):
    """After a restart fault the first instance's trace (cut by its SIGKILL: a partial last row, and for .gz a
    stream without its end) gets the restarted instance's rows, without a second header."""
    import gzip

    from hil.run.busrun import _append_trace, _read_cut_text

    first, restarted = tmp_path / f"ecu_trace{suffix}", tmp_path / "ecu-restart-1" / f"ecu_trace{suffix}"
    restarted.parent.mkdir()
    header, rows_first, rows_second = "time_s,a\n", "0.0,1\n0.002,2\n", "0.5,3\n0.502,4\n"
    if suffix.endswith(".gz"):
        whole = gzip.compress((header + rows_first + "0.00").encode())
        first.write_bytes(whole[:-8])               # no CRC and size trailer: the kill cut the stream
        restarted.write_bytes(gzip.compress((header + rows_second).encode()))
    else:
        first.write_text(header + rows_first + "0.00")
        restarted.write_text(header + rows_second)
    _append_trace(first, restarted)
    assert _read_cut_text(first) == header + rows_first + rows_second
    if suffix.endswith(".gz"):
        assert gzip.decompress(first.read_bytes()).decode() == header + rows_first + rows_second   # a whole stream
