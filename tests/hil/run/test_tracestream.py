"""Streamed traces: written as the run goes, the same file and summary as in memory, decimated on request."""
from __future__ import annotations

import numpy as np
import pytest

from hil.run.busrun import run_on_bus
from hil.run.config import RunConfig
from hil.run.runlog import read_trace
from hil.run.sim import simulate
from hil.wire.bus import resolve_bus
from tests.hil.analysis.test_streammetrics import REORDERED


def _same_summary(streamed: dict, whole: dict) -> None:
    for key, value in whole.items():
        if key in ("loop_wall_s", "versions"):
            continue
        if key in REORDERED and value is not None:
            assert streamed[key] == pytest.approx(value, rel=1e-12), key
        else:
            assert streamed[key] == value, key


def test_streamed_sim_equals_the_in_memory_run(tmp_path):
    whole = simulate(RunConfig("emergency"))
    whole.write(tmp_path / "whole")
    streamed = simulate(RunConfig("emergency", trace_decimate=1), out_dir=tmp_path / "streamed")
    assert streamed.trace is None and streamed.trace_file == tmp_path / "streamed" / "trace.csv"
    assert (tmp_path / "streamed" / "trace.csv").read_bytes() == (tmp_path / "whole" / "trace.csv").read_bytes()
    _same_summary(streamed.summary, whole.summary)
    assert streamed.summary["trace_rows"] == len(whole.trace["time_s"])


def test_decimated_trace_keeps_every_kth_row_and_the_last(tmp_path):
    k = 7   # not a divisor of the 4096-row chunks: the phase carries across chunks
    whole = simulate(RunConfig("us06"))
    streamed = simulate(RunConfig("us06", trace_decimate=k), out_dir=tmp_path)
    written = read_trace(tmp_path / "trace.csv")
    n = len(whole.trace["time_s"])
    kept = sorted(set(range(0, n, k)) | {n - 1})
    for name in ("time_s", "speed_mps", "slip_front", "soc", "mode"):
        assert np.array_equal(written[name], whole.trace[name][kept], equal_nan=True), name
    # the summary still counts every tick, not the decimated rows
    _same_summary(streamed.summary, whole.summary)
    assert streamed.summary["trace_rows"] == len(kept)


def test_streamed_single_thread_lockstep_equals_the_in_memory_run(tmp_path):
    bus = resolve_bus("virtual:stream-test")
    results = {}
    for name, config in (("whole", RunConfig("emergency")), ("streamed", RunConfig("emergency", trace_decimate=1))):
        setup = config.replace(clock="lockstep").load()
        result = run_on_bus(setup, bus, "lockstep", tmp_path / name)
        result.write(tmp_path / name)
        results[name] = result
    assert results["streamed"].trace is None
    for file in ("trace.csv", "bus.log"):
        assert (tmp_path / "streamed" / file).read_bytes() == (tmp_path / "whole" / file).read_bytes(), file
    _same_summary(results["streamed"].summary, results["whole"].summary)


@pytest.fixture(scope="module")
def node_files(tmp_path_factory):
    """The node traces of a realtime threads run (virtual bus), in memory and as files."""
    out = tmp_path_factory.mktemp("threads")
    setup = RunConfig("emergency").replace(clock="realtime").load()
    run_on_bus(setup, resolve_bus("virtual:stream-threads"), "realtime", out)
    return out


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_streamed_merge_equals_the_in_memory_merge(node_files, tmp_path, clock):
    from hil.analysis.streammetrics import TraceSummary
    from hil.run.bussummary import merge_traces
    from hil.run.runlog import read_node_trace, write_trace
    from hil.run.tracestream import StreamedTrace, stream_merge

    plant, ecu = node_files / "plant_trace.csv", node_files / "ecu_trace.csv"
    merged = merge_traces(read_node_trace(plant), read_node_trace(ecu), clock)
    write_trace(tmp_path / "whole.csv", merged)
    sink = StreamedTrace(tmp_path / "streamed.csv", TraceSummary(slip_opt=-0.1, ideal_stopping_distance_m=36.0,
                                                                  drive_cycle=False, locked_start=False),
                         chunk_rows=100)
    stream_merge(plant, ecu, clock, sink)
    sink.close()
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()
    assert sink.rows == len(merged["time_s"]) > 1000
    # the ECU's columns really were joined (not all zero)
    assert np.count_nonzero(merged["slip_ref_front"]) > 100


def test_streamed_merge_leaves_out_a_cut_short_last_row(node_files, tmp_path):
    from hil.analysis.streammetrics import TraceSummary
    from hil.run.tracestream import StreamedTrace, stream_merge

    plant = tmp_path / "plant_trace.csv"
    text = (node_files / "plant_trace.csv").read_text()
    plant.write_text(text[:-25])     # a node killed mid-write
    notes: list[str] = []
    sink = StreamedTrace(tmp_path / "t.csv", TraceSummary(slip_opt=-0.1, ideal_stopping_distance_m=36.0,
                                                           drive_cycle=False, locked_start=False))
    stream_merge(plant, node_files / "ecu_trace.csv", "realtime", sink, notes)
    sink.close()
    assert sink.rows == len(text.splitlines()) - 2 and notes == ["plant_trace.csv: its last row was cut short (left out)"]
