"""The compressed trace (--trace-format gz) and the nodes' decimated traces: round trip, fixed memory,
the fast strided reader, `hil report` on it, and a cut-short .gz read up to its cut."""
from __future__ import annotations

import gzip
import subprocess
import sys
import tracemalloc
import zlib

import numpy as np
import pytest

from hil.analysis.streammetrics import TraceSummary
from hil.nodes.trace import TRACE_COLUMNS, NodeTrace
from hil.run.busrun import _read_cut_text, run_on_bus
from hil.run.config import RunConfig
from hil.run.runlog import read_node_trace, read_trace, trace_file
from hil.run.sim import simulate
from hil.run.tracestream import StreamedTrace, node_rows, stream_merge
from hil.wire.bus import resolve_bus


def _same(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)   # NaN == NaN here, exact doubles


@pytest.fixture(scope="module")
def us06_runs(tmp_path_factory):
    """The emergency stop streamed as trace.csv and as trace.csv.gz (every tick)."""
    root = tmp_path_factory.mktemp("emergency")
    plain = simulate(RunConfig("emergency", trace_decimate=1, trace_format="csv"), out_dir=root / "csv")
    packed = simulate(RunConfig("emergency", trace_decimate=1, trace_format="gz"), out_dir=root / "gz")
    return root, plain, packed


def test_gz_trace_is_the_csv_text_compressed(us06_runs):
    root, plain, packed = us06_runs
    assert packed.trace_file == root / "gz" / "trace.csv.gz" and not (root / "gz" / "trace.csv").exists()
    text = (root / "csv" / "trace.csv").read_bytes()
    assert gzip.decompress((root / "gz" / "trace.csv.gz").read_bytes()) == text   # what zcat prints
    assert (root / "gz" / "trace.csv.gz").stat().st_size < len(text) / 2
    assert packed.summary == {**plain.summary, "loop_wall_s": packed.summary["loop_wall_s"]}
    _same(read_trace(root / "gz" / "trace.csv.gz"), read_trace(root / "csv" / "trace.csv"))
    assert trace_file(root / "gz") == root / "gz" / "trace.csv.gz"


def test_numpy_reader_reads_the_csv_module_s_values(us06_runs):
    """read_trace parses with numpy's C reader: the same doubles as float() of every cell."""
    import csv

    root, _, _ = us06_runs
    with open(root / "csv" / "trace.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    reference = np.array([[float(cell) for cell in row] for row in rows[1:]])
    trace = read_trace(root / "csv" / "trace.csv")
    np.testing.assert_array_equal(np.column_stack([trace[name] for name in rows[0]]), reference)


@pytest.mark.parametrize("every", [1, 2, 7, 333, 10**6])
def test_strided_read_keeps_every_kth_row_and_the_last(us06_runs, every, monkeypatch):
    monkeypatch.setattr("hil.run.runlog.READ_LINES_BYTES", 20_000)   # many blocks: the phase carries across
    root, _, _ = us06_runs
    whole = read_trace(root / "csv" / "trace.csv")
    n = len(whole["time_s"])
    rows = np.unique(np.append(np.arange(0, n, every), n - 1))
    strided = read_trace(root / "gz" / "trace.csv.gz", every=every)
    _same(strided, {name: values[rows] for name, values in whole.items()})


def _peak_streaming(path, rows: int, chunk_rows: int) -> float:
    summary = TraceSummary(slip_opt=-0.17, ideal_stopping_distance_m=0.0, drive_cycle=True, locked_start=False)
    sink = StreamedTrace(path, summary, decimate=1, chunk_rows=chunk_rows)
    row = [0.5 + index for index in range(len(TRACE_COLUMNS))]
    tracemalloc.start()
    try:
        for tick in range(rows):
            row[0] = tick * 0.002
            sink.add_values(list(row))
        sink.close()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_streamed_gz_trace_keeps_fixed_memory(tmp_path):
    """Four times the rows through the gz writer: the same peak (one chunk), not four times it."""
    short = _peak_streaming(tmp_path / "short.csv.gz", 2_000, chunk_rows=500)
    long = _peak_streaming(tmp_path / "trace.csv.gz", 8_000, chunk_rows=500)
    assert long < 1.2 * short + 200e3, f"{short / 1e6:.2f} MB for 2000 rows, {long / 1e6:.2f} MB for 8000"
    assert long < 8_000 * len(TRACE_COLUMNS) * 8 / 2   # well under the rows as doubles
    assert len(read_trace(tmp_path / "trace.csv.gz", every=1000)["time_s"]) == 9   # 0, 1000, ..., 7000, last


def test_node_trace_keeps_the_ticks_that_are_multiples_of_k_and_the_last(tmp_path):
    path = tmp_path / "plant_trace.csv.gz"
    trace = NodeTrace(path, ("tick", "wall_s", "x"), every=4)
    for tick in range(11):
        trace.write([tick, repr(0.1 * tick), tick * 10])
    trace.close()
    trace.close()   # idempotent: the last row is written once
    rows = read_node_trace(path)
    assert rows["tick"].tolist() == [0, 4, 8, 10]
    assert rows["x"].tolist() == [0, 40, 80, 100]


def test_a_cut_short_gz_node_trace_is_read_up_to_its_cut(tmp_path):
    """A node killed mid-write leaves a .gz without its end: the rows up to there are kept, with a note."""
    path = tmp_path / "plant_trace.csv.gz"
    trace = NodeTrace(path, ("tick", "wall_s", "x"))
    for tick in range(20_000):
        trace.write([tick, repr(0.002 * tick), tick])
    trace.close()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    notes: list[str] = []
    header, rows = node_rows(path, notes)
    kept = list(rows)
    assert header == ["tick", "wall_s", "x"] and 1000 < len(kept) < 20_000
    assert [row[0] for row in kept] == list(range(len(kept)))
    assert notes == ["plant_trace.csv.gz: its last row was cut short (left out)"]
    notes.clear()
    assert len(read_node_trace(path, notes)["tick"]) == len(kept)
    assert notes == ["plant_trace.csv.gz: its last row was cut short (left out)"]
    # every row the cut stream still holds is kept: as many as zlib inflates whole lines from the cut bytes,
    # and the restart's appending reader (_read_cut_text) reads the same lines
    text = zlib.decompressobj(wbits=31).decompress(path.read_bytes()).decode()
    assert len(kept) == text.count("\n") - 1
    assert len(_read_cut_text(path).splitlines()) - 1 in (len(kept), len(kept) + 1)


def test_node_trace_options_reach_the_nodes_of_a_streamed_run():
    argv = RunConfig("us06-full", trace_decimate=5).to_argv("plant")
    assert "--trace-decimate=5" in argv and "--trace-format=gz" in argv
    assert "--trace-format=gz" in RunConfig("us06-full").to_argv("ecu")
    assert not any(word.startswith("--trace") for word in RunConfig("us06").to_argv("ecu"))   # short: as before
    assert RunConfig("us06-full").node_trace_name("ecu") == "ecu_trace.csv.gz"
    assert RunConfig("us06", trace_decimate=3).node_trace_name("plant") == "plant_trace.csv"
    assert RunConfig("us06", trace_decimate=3).node_trace_every == 3 and RunConfig("us06").node_trace_every == 1


def test_realtime_threads_run_decimates_and_compresses_the_node_traces(tmp_path):
    """Both node traces keep the ticks that are multiples of K (and their last), gzip-compressed; the
    merged trace is every row the merge makes from them (--keep-node-traces keeps them to look at)."""
    k = 5
    setup = RunConfig("emergency", trace_decimate=k, trace_format="gz", keep_node_traces=True).replace(
        clock="realtime").load()
    result = run_on_bus(setup, resolve_bus("virtual:trace-format-threads"), "realtime", tmp_path)
    assert not (tmp_path / "plant_trace.csv").exists() and not (tmp_path / "ecu_trace.csv").exists()
    plant, ecu = read_node_trace(tmp_path / "plant_trace.csv.gz"), read_node_trace(tmp_path / "ecu_trace.csv.gz")
    for ticks in (plant["tick"], ecu["tick"]):
        assert len(ticks) > 10 and np.all(ticks[:-1] % k == 0)
    merged = read_trace(result.trace_file)
    assert result.trace_file == tmp_path / "trace.csv.gz"
    assert len(merged["time_s"]) == len(plant["tick"]) == result.summary["trace_rows"]
    assert result.summary["trace_decimate"] == k == result.summary["trace_metrics_every"]
    assert result.summary["node_traces_removed"] == []
    np.testing.assert_array_equal(merged["plant_tick"], plant["tick"])   # the node columns are in the merged trace
    np.testing.assert_array_equal(merged["plant_wall_s"], plant["wall_s"])


def test_hil_report_reads_a_gz_trace_and_plots_a_long_one_strided(tmp_path, monkeypatch):
    out = tmp_path / "run"
    subprocess.run([sys.executable, "-m", "hil", "sim", "emergency", "--trace-format", "gz", "--out", str(out),
                    "--no-report", "--quiet"], check=True, stdout=subprocess.DEVNULL)
    assert (out / "trace.csv.gz").is_file() and not (out / "trace.csv").exists()
    from hil.analysis import report

    calls = []
    real = report.read_trace
    monkeypatch.setattr(report, "read_trace", lambda path, every=1: calls.append(every) or real(path, every))
    rows = len(read_trace(out / "trace.csv.gz")["time_s"])
    monkeypatch.setattr(report, "MAX_PLOT_ROWS", rows // 3)   # "long" here
    path = report.build_report(out)
    assert calls == [-(-rows // (rows // 3))] and calls[0] >= 3 and (out / "speed.png").is_file()
    assert "Per drive cycle" in path.read_text() or "## Metrics" in path.read_text()
