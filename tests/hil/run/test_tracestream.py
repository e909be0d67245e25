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


def _sink(path, columns):
    from hil.analysis.streammetrics import TraceSummary
    from hil.run.tracestream import StreamedTrace

    return StreamedTrace(path, TraceSummary(slip_opt=-0.1, ideal_stopping_distance_m=36.0, drive_cycle=False,
                                            locked_start=False), chunk_rows=100, columns=columns)


def test_merged_node_columns_are_every_node_column_not_a_trace_column():
    from hil.nodes.ecu_node import ECU_TRACE_FIELDS
    from hil.nodes.plant_node import PLANT_TRACE_FIELDS
    from hil.nodes.trace import TRACE_COLUMNS
    from hil.run.tracestream import merged_node_columns

    columns = merged_node_columns()
    assert columns[:3] == ("plant_tick", "plant_wall_s", "plant_commands_valid")
    assert "ecu_compute_us" in columns and "ecu_fault_flags" in columns and "ecu_wall_s" in columns
    for kind, fields in (("plant", PLANT_TRACE_FIELDS), ("ecu", ECU_TRACE_FIELDS)):
        assert {name for name in fields if f"{kind}_{name}" not in columns} <= set(TRACE_COLUMNS)
    assert not set(columns) & set(TRACE_COLUMNS)


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_the_merge_with_node_columns_holds_every_column_of_both_node_traces(node_files, tmp_path, clock):
    """The trace columns are the in-memory merge's; plant_<name> is the plant trace's column, ecu_<name> the
    joined ECU row's (NaN where none); the counts say how many ECU rows were joined."""
    from hil.nodes.trace import TRACE_COLUMNS
    from hil.run.bussummary import merge_traces
    from hil.run.runlog import read_node_trace
    from hil.run.tracestream import merged_node_columns, stream_merge

    plant_path, ecu_path = node_files / "plant_trace.csv", node_files / "ecu_trace.csv"
    plant, ecu = read_node_trace(plant_path), read_node_trace(ecu_path)
    sink = _sink(tmp_path / "merged.csv", TRACE_COLUMNS + merged_node_columns())
    counts = stream_merge(plant_path, ecu_path, clock, sink)
    sink.close()
    merged = read_trace(tmp_path / "merged.csv")
    whole = merge_traces(plant, ecu, clock)
    for name in TRACE_COLUMNS:
        np.testing.assert_array_equal(merged[name], whole[name], err_msg=name)
    for name, column in plant.items():
        np.testing.assert_array_equal(merged[name if name in TRACE_COLUMNS else f"plant_{name}"], column, err_msg=name)
    key = "tick" if clock == "lockstep" else "wall_s"
    if clock == "lockstep":
        index = np.clip(np.searchsorted(ecu["tick"], plant["tick"]), 0, len(ecu["tick"]) - 1)
        matched = ecu["tick"][index] == plant["tick"]
    else:
        index = np.searchsorted(ecu["wall_s"], plant["wall_s"], side="right") - 1
        matched = index >= 0
    assert np.count_nonzero(matched) > 100
    for name in ("tick", "wall_s", "sim_time_s", "compute_us", "fault_flags"):
        expected = np.where(matched, ecu[name][np.clip(index, 0, None)], np.nan)
        np.testing.assert_array_equal(merged[f"ecu_{name}"], expected, err_msg=name)
    assert counts["ecu_rows"] == len(ecu[key])
    assert counts["ecu_rows_joined"] == len(np.unique(index[matched]))


def _lockstep_node_files(folder, ticks_plant, ticks_ecu):
    """Node traces of a lockstep run with the given ticks (the other values made up)."""
    from hil.nodes.ecu_node import ECU_TRACE_FIELDS
    from hil.nodes.plant_node import PLANT_TRACE_FIELDS
    from hil.nodes.trace import NodeTrace

    folder.mkdir(parents=True, exist_ok=True)
    for kind, fields, ticks in (("plant", PLANT_TRACE_FIELDS, ticks_plant), ("ecu", ECU_TRACE_FIELDS, ticks_ecu)):
        trace = NodeTrace(folder / f"{kind}_trace.csv", fields)
        for tick in ticks:
            values = {"tick": tick, "wall_s": 100.0 + tick * 0.0021, "time_s": tick * 0.002, "sim_time_s": tick * 0.002,
                      "speed_mps": max(0.0, 20.0 - tick * 0.01), "compute_us": 50.0 + tick % 7}
            trace.write([repr(float(values.get(name, 0.5))) for name in fields])
        trace.close()


@pytest.mark.parametrize("case", ["every-row-joined", "an-ecu-row-not-joined", "keep", "cut-short", "salvage"])
def test_a_finished_streamed_run_removes_the_node_traces_the_merged_trace_holds(tmp_path, case):
    from hil.run.busrun import _merged_result
    from hil.run.logger import BusLogger

    ticks = list(range(300))
    # "an-ecu-row-not-joined": the ECU logged a tick (150) the plant did not
    _lockstep_node_files(tmp_path, [t for t in ticks if t != 150 or case != "an-ecu-row-not-joined"], ticks)
    if case == "cut-short":
        text = (tmp_path / "plant_trace.csv").read_text()
        (tmp_path / "plant_trace.csv").write_text(text[:-20])
    setup = RunConfig("emergency", trace_format="csv", keep_node_traces=case == "keep").load()
    logger = BusLogger(None, None, setup.db, threaded=False)
    result = _merged_result(setup, "udp_multicast", "lockstep", tmp_path, logger, 1.0, {"finished": True}, {},
                            "processes", [] if case == "salvage" else None, finished=case != "salvage")
    removed = {"every-row-joined": ["plant_trace.csv", "ecu_trace.csv"], "an-ecu-row-not-joined": ["plant_trace.csv"],
               "keep": [], "cut-short": [], "salvage": None}[case]
    assert result.summary.get("node_traces_removed") == removed
    for name in ("plant_trace.csv", "ecu_trace.csv"):
        assert (tmp_path / name).exists() == (name not in (removed or []))
    merged = read_trace(tmp_path / "trace.csv")
    assert len(merged["time_s"]) == (299 if case in ("an-ecu-row-not-joined", "cut-short") else 300)
    if removed:   # the folder was written before its working files went
        assert (tmp_path / "summary.json").is_file()
        np.testing.assert_array_equal(merged["plant_tick"], [t for t in ticks if len(merged["time_s"]) == 300 or t != 150])
        np.testing.assert_array_equal(merged["ecu_compute_us"], [50.0 + t % 7 for t in merged["plant_tick"]])


def test_the_merge_holds_one_chunk_of_doubles_whatever_the_number_of_rows(tmp_path):
    """The merge's traced memory peaks at a few chunks' worth of doubles, the same for 2 and 16 chunks of rows
    (a chunk held as lists of Python floats, 8x the doubles, fragmented the heap of a long run's wrap-up)."""
    import tracemalloc

    from hil.nodes.trace import TRACE_COLUMNS
    from hil.run.tracestream import merged_node_columns, stream_merge

    columns, chunk = TRACE_COLUMNS + merged_node_columns(), 512
    peaks = []
    for rows in (2 * chunk, 16 * chunk):
        folder = tmp_path / str(rows)
        _lockstep_node_files(folder, range(rows), range(rows))
        sink = _sink(folder / "trace.csv", columns)
        sink.chunk_rows = chunk
        tracemalloc.start()
        try:
            before = tracemalloc.get_traced_memory()[0]
            assert stream_merge(folder / "plant_trace.csv", folder / "ecu_trace.csv", "lockstep", sink)["rows"] == rows
            sink.close()
            peaks.append(tracemalloc.get_traced_memory()[1] - before)
        finally:
            tracemalloc.stop()
        assert len(read_trace(folder / "trace.csv")["time_s"]) == rows
    block_bytes = chunk * len(columns) * 8
    assert peaks[1] <= 1.1 * peaks[0]
    assert peaks[1] < 5 * block_bytes, (peaks, block_bytes)


def test_one_block_serves_every_chunk_and_no_chunk_boundary_changes_the_summary(tmp_path):
    """The sink refills one block of doubles (a fresh block per chunk fragmented the heap of a long
    merge: +4.6 MB of RSS after 30 000 rows); what the summary keeps of a chunk's end is a copy, so 100-row
    chunks give the summary and the file of a single chunk."""
    from hil.nodes.trace import TRACE_COLUMNS

    trace = simulate(RunConfig("emergency")).trace
    rows = [dict(zip(trace, values)) for values in zip(*trace.values())]
    results, texts = [], []
    for chunk_rows in (100, len(rows) + 1):
        sink = _sink(tmp_path / f"{chunk_rows}.csv", TRACE_COLUMNS)
        sink.chunk_rows = chunk_rows
        sink.decimate = 3
        blocks = set()
        for row in rows:
            sink.add(row)
            blocks.add(id(sink._block))
        sink.close()
        assert len(blocks) == 1
        results.append(sink.summary.result())
        texts.append((tmp_path / f"{chunk_rows}.csv").read_text())
    assert len(rows) > 10 * 100
    assert texts[0] == texts[1]
    _same_summary(results[0], results[1])
