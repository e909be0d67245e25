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
from hil.analysis.report import (PAPER_TITLE, build_comparison_report, build_grouped_comparison_report,
                                 build_report, condition_rows, format_comparison_table, format_summary_table)
from hil.run.runlog import write_summary, write_trace
from synthetic_trace import braking_trace, locked_summary, run_summary, us06_summary

FULL_TITLE = ("Sliding Mode Wheel Slip Control for Regenerative Braking of an All Wheel Drive "
              "Electric Vehicle")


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
    assert pngs == {"speed.png", "slip.png", "sliding.png", "smc_terms.png", "torques.png", "energy.png"}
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


def _figure_captions(text):
    """{image: the first non-empty line after it} for every image link in a report."""
    lines = text.splitlines()
    captions = {}
    for index, line in enumerate(lines):
        found = re.fullmatch(r"!\[\]\(([^)]+\.png)\)", line)
        if found:
            following = next((later for later in lines[index + 1:] if later.strip()), "")
            captions[found.group(1)] = following
    return captions


def _assert_every_figure_captioned(text):
    captions = _figure_captions(text)
    assert captions and set(captions) == _linked_pngs(text)
    for image, caption in captions.items():
        assert caption.startswith("*Figure (") and len(caption) > 80, (image, caption)


def _table_value(text, label):
    found = re.search(rf"^\| {re.escape(label)} \| (.*) \|$", text, re.M)
    return found.group(1) if found else None


def test_report_header_for_a_sim_run_says_no_bus_and_dashes_what_is_missing(tmp_path):
    text = build_report(_run_folder(tmp_path / "run")).read_text()
    assert _table_value(text, "scenario") == "emergency" and _table_value(text, "law") == "proposed"
    assert _table_value(text, "surface") == "dry_asphalt" and _table_value(text, "seed") == "7"
    assert _table_value(text, "bus") == "none (hil sim)"
    for label in ("clock", "time scale", "DBC", "codec", "versions"):
        assert _table_value(text, label) == "—", label
    assert _table_value(text, "noise") == "on, relative σ 5 % of the slip"
    assert _table_value(text, "disturbance") == "none"


def test_report_header_for_a_bus_run_names_bus_clock_dbc_codec_versions(tmp_path):
    summary = run_summary(bus="socketcan:vcan0", clock="realtime", time_scale=0.5, dbc="dbc/brake_hil.dbc",
                          codec="fast", versions={"python-can": "4.4.2", "cantools": "39.4.5"},
                          disturbance_nm=-300.0, noise=False)
    text = build_report(_run_folder(tmp_path / "run", summary=summary)).read_text()
    assert _table_value(text, "bus") == "socketcan:vcan0"
    assert _table_value(text, "clock") == "realtime" and _table_value(text, "time scale") == "0.5"
    assert _table_value(text, "DBC") == "dbc/brake_hil.dbc" and _table_value(text, "codec") == "fast"
    assert _table_value(text, "versions") == "python-can 4.4.2, cantools 39.4.5"
    assert _table_value(text, "disturbance") == "-300 N·m per axle" and _table_value(text, "noise") == "off"


def test_report_header_names_the_nodes_interpreter_once_when_they_share_it_else_each(tmp_path):
    static = {"implementation": "CPython", "version": "3.11.2", "libpython": "static", "executable": "/v/bin/python"}
    shared = {"implementation": "CPython", "version": "3.11.7", "libpython": "shared", "executable": "/p/bin/python"}
    rows = dict(condition_rows({"interpreter": {"ecu": static, "plant": static}}))
    assert rows["interpreter"] == "CPython 3.11.2 (libpython static)"
    rows = dict(condition_rows({"interpreter": {"ecu": static, "plant": shared}}))
    assert rows["interpreter"] == "ecu CPython 3.11.2 (libpython static); plant CPython 3.11.7 (libpython shared)"
    assert dict(condition_rows({"interpreter": {"ecu": None, "plant": static}}))["interpreter"] == \
        "CPython 3.11.2 (libpython static)"
    assert "interpreter" not in dict(condition_rows({}))      # in process (hil sim): no node processes
    summary = run_summary(bus="udp_multicast", clock="realtime", interpreter={"ecu": static, "plant": static})
    text = build_report(_run_folder(tmp_path / "run", summary=summary)).read_text()
    assert _table_value(text, "interpreter") == "CPython 3.11.2 (libpython static)"


def test_report_header_shows_the_host_steal_of_a_wall_clock_run_and_nothing_without_one(tmp_path):
    record = {"steal_ms": 690.0, "wall_s": 8.21, "cpu_s": 16.4, "share": 0.04207}
    assert dict(condition_rows({"host_steal": record}))["host steal"] == \
        "690 ms over 8.2 s (4.2 % of the machine's CPU time)"
    assert "host steal" not in dict(condition_rows({}))             # hil sim, an old run folder
    assert dict(condition_rows({"host_steal": {"steal_ms": "x"}}))["host steal"] == "—"
    summary = run_summary(bus="udp_multicast", clock="realtime", host_steal=record)
    text = build_report(_run_folder(tmp_path / "run", summary=summary)).read_text()
    assert _table_value(text, "host steal") == "690 ms over 8.2 s (4.2 % of the machine's CPU time)"


def test_condition_rows_cover_every_header_item():
    labels = [label for label, _ in condition_rows({})]
    assert labels[:12] == ["scenario", "law", "surface", "seed", "bus", "clock", "time scale", "noise",
                           "disturbance", "DBC", "codec", "versions"]
    assert dict(condition_rows({}))["bus"] == "none (hil sim)"
    assert all(value == "—" for label, value in condition_rows({}) if label != "bus")


def test_report_cites_the_paper_and_captions_every_figure(tmp_path):
    assert PAPER_TITLE == FULL_TITLE
    timing = {"tick_latency_us": [150.0, 160.0], "cycle_times_ms": {"VCU_BrakeCmd": [5.0, 5.1]},
              "expected_cycle_ms": {"VCU_BrakeCmd": 5.0}}
    text = build_report(_run_folder(tmp_path / "run", timing=timing)).read_text()
    assert FULL_TITLE in text
    assert "timing.png" in _linked_pngs(text)
    _assert_every_figure_captioned(text)


def test_stop_report_defines_every_metric_under_its_table(tmp_path):
    summary = run_summary(cycle_jitter_p99_us=77.0, tick_latency_p50_us=150.0, tick_latency_p99_us=400.0,
                          deadline_misses=0)
    text = build_report(_run_folder(tmp_path / "run", summary=summary)).read_text()
    table_end = text.index("Definitions:")
    assert text.index("| max slip error |") < table_end < text.index("## Figures")
    definitions = dict(re.findall(r"^- \*\*(.+?)\*\*: (.+)$", text, re.M))
    for label in ("stopping distance", "ideal stopping distance", "distance ratio", "max slip error",
                  "time unstable", "recovery time", "friction used", "friction energy", "cycle jitter p99",
                  "tick latency", "deadline misses"):
        assert label in definitions, label
    assert "|λ_ref − λ|" in definitions["max slip error"] and "normalised by |λ_opt|" in definitions["max slip error"]
    assert "|λ| > |λ_opt|" in definitions["time unstable"] and "1 m/s" in definitions["time unstable"]
    assert "locked start" in definitions["recovery time"]
    assert "1 J" in definitions["friction used"] and "0.1 m/s" in definitions["friction used"]
    assert "deadline" in definitions["cycle jitter p99"]


def test_recovery_is_a_dash_for_emergency_and_a_time_for_a_locked_start(tmp_path):
    emergency = build_report(_run_folder(tmp_path / "emergency")).read_text()
    assert _table_value(emergency, "recovery time") == "—"
    # an old summary of an emergency stop that recorded 0.0 still shows "—": recovery needs a locked start
    old = run_summary(recovery_time_s=0.0)
    del old["locked_start"]
    assert _table_value(build_report(_run_folder(tmp_path / "old", summary=old)).read_text(), "recovery time") == "—"
    locked = build_report(_run_folder(tmp_path / "locked", summary=locked_summary())).read_text()
    assert _table_value(locked, "recovery time") == "0.120 s"
    assert _table_value(locked, "recovery time front / rear") == "0.120 / 0.118 s"


def test_us06_wording_distance_driven_no_stopping_distance_or_ideal(tmp_path):
    summary = us06_summary()
    for text in (format_summary_table(summary),
                 build_report(_run_folder(tmp_path / "us06", summary=summary)).read_text()):
        assert "stopping distance" not in text and "ideal" not in text and "distance ratio" not in text
        assert "distance driven" in text and "357.0 m" in text
    text = (tmp_path / "us06" / "report.md").read_text()
    assert _table_value(text, "friction energy") == "0.01 kJ"
    assert _table_value(text, "friction energy while moving") == "0.00 kJ"
    assert _table_value(text, "friction used") == "no"
    assert "0.1 m/s" in text[text.index("**friction used**"):]


def test_old_summary_without_the_new_metrics_gets_them_from_the_trace(tmp_path):
    summary = run_summary()
    for key in ("drive_cycle", "distance_driven_m", "friction_energy_moving_j", "locked_start"):
        del summary[key]
    text = build_report(_run_folder(tmp_path / "old", summary=summary)).read_text()
    assert _table_value(text, "friction energy while moving") is not None
    assert _table_value(text, "stopping distance") == "25.000 m"     # recorded value kept


def test_comparison_report_says_the_disturbance_hit_both_laws_and_captions_figures(tmp_path):
    runs = {"proposed": (braking_trace(), run_summary(disturbance_nm=-300.0)),
            "traditional": (braking_trace(decel_mps2=6.0, duration_s=3.5),
                            run_summary(controller="traditional", disturbance_nm=-300.0))}
    text = build_comparison_report(tmp_path / "cmp", runs).read_text()
    assert "-300 N·m on each axle" in text and "applied to both laws (proposed and traditional)" in text
    assert _table_value(text, "law") == "proposed / traditional"
    assert _table_value(text, "bus") == "none (hil sim)"
    assert FULL_TITLE in text
    assert "- **time unstable**:" in text and "- **max slip error**:" in text
    _assert_every_figure_captioned(text)
    nominal = {name: (trace, {**summary, "disturbance_nm": 0.0}) for name, (trace, summary) in runs.items()}
    assert "No disturbance was applied to either law" in build_comparison_report(tmp_path / "nom", nominal).read_text()


def test_grouped_comparison_report_captions_every_figure(tmp_path):
    runs = {"proposed": (braking_trace(), run_summary()),
            "traditional": (braking_trace(decel_mps2=6.0, duration_s=3.5), run_summary(controller="traditional"))}
    text = build_grouped_comparison_report(tmp_path / "all", {"dry": runs, "wet": runs}).read_text()
    assert {"dry/compare_slip.png", "wet/compare_torques.png"} <= _linked_pngs(text)
    _assert_every_figure_captioned(text)
    assert FULL_TITLE in text
