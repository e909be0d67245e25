"""hil.analysis.report (run and comparison reports, terminal tables), `hil report`, hil.run.progress."""
from __future__ import annotations

import io
import json
import re

import numpy as np
import pytest

from hil.cli import main
from hil.errors import HilError
from hil.run.progress import Progress
from hil.analysis.report import (build_comparison_report, build_report, format_comparison_table,
                        format_summary_table)
from hil.run.runlog import write_summary, write_trace
from synthetic_trace import braking_trace, run_summary


def _run_folder(path, summary=None, timing=None):
    path.mkdir(parents=True, exist_ok=True)
    write_trace(path / "trace.csv", braking_trace())
    write_summary(path / "summary.json", summary or run_summary(stopping_distance_m=25.4321))
    if timing is not None:
        (path / "timing.json").write_text(json.dumps(timing))
    return path


def _linked_pngs(text):
    return set(re.findall(r"!\[\]\(([^)]+\.png)\)", text))


def test_report_has_table_values_and_links_every_png(tmp_path):
    run = _run_folder(tmp_path / "run")
    report = build_report(run)
    text = report.read_text()
    assert report == run / "report.md"
    assert "25.432 m" in text                    # stopping distance
    assert "125.00 kJ" in text                   # regen energy 125000 J in kJ
    assert "| friction used | yes |" in text
    assert "seed: 7" in text and "proposed" in text
    pngs = {p.name for p in run.glob("*.png")}
    assert pngs == {"speed.png", "slip.png", "smc_terms.png", "torques.png", "energy.png"}
    assert _linked_pngs(text) == pngs


def test_report_with_timing_us06_and_frame_counters(tmp_path):
    cycle = tmp_path / "us06.csv"
    cycle.write_text("time_s,speed_mph\n" + "".join(f"{t},{30 + 20 * np.sin(t / 50):.3f}\n" for t in range(601)))
    summary = run_summary(us06_cycle_csv=str(cycle), window_start_s=565.0, window_end_s=600.0,
                          tick_latency_p50_us=151.2, tick_latency_p99_us=480.9,
                          cycle_jitter_p99_us=77.0, deadline_misses=3,
                          frames={"sent": 1200, "received": 1198, "stale": 2})
    timing = {"tick_latency_us": list(150.0 + np.arange(100.0)),
              "cycle_times_ms": {"VCU_BrakeCmd": [5.0, 5.1, 4.9, 5.0]},
              "expected_cycle_ms": {"VCU_BrakeCmd": 5.0}}
    run = _run_folder(tmp_path / "run", summary=summary, timing=timing)
    text = build_report(run).read_text()
    assert {"us06_cycle.png", "timing.png"} <= _linked_pngs(text)
    assert "480.9 µs" in text and "| deadline misses | 3 |" in text
    assert "| frames stale | 2 |" in text


def test_missing_trace_names_the_file(tmp_path):
    run = _run_folder(tmp_path / "run")
    (run / "trace.csv").unlink()
    with pytest.raises(HilError, match="trace.csv"):
        build_report(run)


@pytest.mark.parametrize("content", ["{not json", "[1, 2]", json.dumps({"scenario": "x"})])
def test_malformed_summary_names_the_file(tmp_path, content):
    run = _run_folder(tmp_path / "run")
    (run / "summary.json").write_text(content)
    with pytest.raises(HilError, match="summary.json") as info:
        build_report(run)
    assert "\n" not in str(info.value)


def test_cli_missing_folder_exits_2_with_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hil: error:") and "nope" in err
    assert err.count("\n") == 1


def test_cli_prints_report_path(tmp_path, capsys):
    run = _run_folder(tmp_path / "run")
    assert main(["report", str(run)]) == 0
    assert capsys.readouterr().out.strip() == str(run / "report.md")


def test_summary_table_aligned_and_none_as_dash():
    table = format_summary_table(run_summary(recovery_time_s=None, stopping_distance_m=31.25))
    lines = table.splitlines()
    assert any(line.startswith("stopping distance") and line.endswith("31.250 m") for line in lines)
    assert any(line.startswith("recovery time") and line.endswith("—") for line in lines)
    assert len({len(line) for line in lines if line.endswith(" m") or line.endswith(" s")}) == 1


def test_comparison_report_and_table(tmp_path):
    runs = {"proposed": (braking_trace(), run_summary(stopping_distance_m=25.0)),
            "traditional": (braking_trace(decel_mps2=6.0, duration_s=3.5),
                            run_summary(controller="traditional", stopping_distance_m=33.3))}
    text = build_comparison_report(tmp_path / "cmp", runs).read_text()
    assert "| quantity | proposed | traditional |" in text
    assert "| stopping distance | 25.000 m | 33.300 m |" in text
    assert _linked_pngs(text) == {p.name for p in (tmp_path / "cmp").glob("*.png")} != set()
    table = format_comparison_table({name: summary for name, (_, summary) in runs.items()})
    header, _, *body = table.splitlines()
    assert "proposed" in header and "traditional" in header
    assert any(line.startswith("stopping distance") and line.endswith("33.300 m") for line in body)


def test_progress_throttles_on_simulated_time_and_ends_line():
    stream = io.StringIO()
    progress = Progress(stream, enabled=True)
    for k in range(101):  # 1 s of simulated time at 10 ms
        progress.update(k * 0.01, 20.0 - 0.1 * k, 0.2 * k)
    progress.close()
    out = stream.getvalue()
    assert out.count("\r") == 6  # t = 0, 0.2, ..., 1.0
    assert out.endswith("\n") and out.count("\n") == 1


def test_progress_disabled_prints_nothing():
    stream = io.StringIO()
    progress = Progress(stream, enabled=False)
    progress.update(0.0, 20.0, 0.0)
    progress.close()
    assert stream.getvalue() == ""
