"""Reports of long runs: per-cycle rows with totals, figures decimated for plotting, cycle markers."""
from __future__ import annotations

import json

import matplotlib
import numpy as np
import pytest

from hil.analysis.figures import _mark_cycles, plot_rows, speed_figure
from hil.analysis.report import per_cycle_rows
from hil.cli import main


def test_plot_rows_keeps_every_kth_and_the_last():
    trace = {"time_s": np.arange(50_001.0), "speed_mps": np.arange(50_001.0) * 2}
    plotted, step = plot_rows(trace, max_rows=20_000)
    assert step == 3 and plotted["time_s"][-1] == 50_000.0 and len(plotted["time_s"]) <= 20_001
    assert np.array_equal(plotted["speed_mps"], plotted["time_s"] * 2)
    same, one = plot_rows({"time_s": np.arange(10.0)}, max_rows=20_000)
    assert one == 1 and len(same["time_s"]) == 10


def test_repeated_cycle_report_has_per_cycle_rows_and_markers(tmp_path):
    cycle = tmp_path / "cycle.csv"
    cycle.write_text("time_s,speed_kmh\n0,0\n3,40\n5,40\n8,0\n10,0\n")
    out = tmp_path / "run"
    assert main(["sim", "cycle", "--cycle", str(cycle), "--repeat", "3", "--trace-decimate", "5", "--out", str(out),
                 "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [row["cycle"] for row in summary["per_cycle"]] == [1, 2, 3]
    assert summary["trace_decimate"] == 5
    rows = per_cycle_rows(summary)
    assert [row[0] for row in rows] == ["1", "2", "3", "total"]
    assert float(rows[-1][2]) == pytest.approx(sum(float(row[2]) for row in rows[:-1]), abs=0.15)
    report = (out / "report.md").read_text()
    assert "## Per drive cycle" in report and "| total |" in report
    assert (out / "speed.png").is_file() and (out / "energy.png").is_file()
    # the markers: one line per cycle start after the first
    trace = {name: np.zeros(3) for name in ("time_s", "speed_mps", "omega_front_radps", "omega_rear_radps",
                                            "speed_ref_mps", "mode")}
    fig = _mark_cycles(speed_figure(trace, {**summary, "stop_time_s": None}, "t"), summary)
    lines = [line for line in fig.axes[0].get_lines() if line.get_gid() == "cycle_start"]
    assert [line.get_xdata()[0] for line in lines] == pytest.approx([10.0, 20.0])
    matplotlib.pyplot.close(fig)
