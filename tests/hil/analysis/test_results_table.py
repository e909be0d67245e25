"""scripts/results_table.py: the README's results tables, formatted from synthetic summaries (no runs)."""
from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

from synthetic_trace import locked_summary, run_summary, us06_summary

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def table():
    spec = importlib.util.spec_from_file_location("results_table", ROOT / "scripts" / "results_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _emergency_dry(**overrides):
    summary = run_summary(surface="dry", seed=1, stopping_distance_m=36.6300653, ideal_stopping_distance_m=36.4324354,
                          distance_ratio=1.0054245, max_abs_slip_error=0.0128731, time_unstable_s=0.0,
                          net_torque_ratio_rear_front=0.48393)
    summary.update(overrides)
    return summary


def _bands(*values):
    limits = ((20.0, None), (10.0, 20.0), (5.0, 10.0), (1.0, 5.0))
    return [{"low_mps": low, "high_mps": high, "max_abs_s": value} for (low, high), value in zip(limits, values)]


def test_one_surface_row_is_formatted_as_in_the_readme(table):
    text = table.results_table([("emergency, dry", _emergency_dry())])
    header, rule, row = text.splitlines()
    assert header == "| run | stopping distance | ideal | ratio | max slip error | time unstable | other |"
    assert rule == "|---|---|---|---|---|---|---|"
    assert row == "| emergency, dry | 36.630 m | 36.432 m | 1.0054 | 0.013 | 0 s | rear/front net torque 0.48 |"


def test_other_surfaces_leave_other_empty_and_unstable_time_shows_ms(table):
    row = table.results_table([("emergency, wet", _emergency_dry(surface="wet", time_unstable_s=0.0125))])
    assert row.splitlines()[2].endswith("| 0.013 | 0.013 s | |")


def test_the_columns_are_the_readmes(table):
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## Results"):]
    header = next(line for line in section.splitlines() if line.startswith("| run |"))
    assert tuple(cell.strip() for cell in header.strip("|").split("|")) == table.RESULTS_HEADER


def test_us06_row_says_distance_driven_not_stopping_distance(table):
    cells = table.results_row("us06 leg, dry, SOC 50 %", us06_summary(max_abs_slip_error=0.0047))
    assert cells[1:4] == ["—", "—", "—"]
    assert cells[4] == "0.005"
    assert cells[6] == "distance driven 357.0 m; friction never used; speed error ≤ 0.56 m/s (1.25 mph)"
    used = table.other_cell(us06_summary(friction_used=True, friction_energy_moving_j=42.0))
    assert "friction used (42 J while moving)" in used


def test_locked_row_names_the_recovery_of_both_axles(table):
    cells = table.results_row("locked, dry (λ = −1 at 60 mph)", locked_summary(surface="dry"))
    assert cells[6] == "both axles stable after **0.120 s** (front 0.120 / rear 0.118 s)"


def test_disturbance_table(table):
    laws = {"proposed": run_summary(stopping_distance_m=36.586, max_abs_slip_error=0.1006, time_unstable_s=0.556,
                                    max_abs_s_by_speed=_bands(0.0387, 0.0391, 0.0468, 0.1103)),
            "traditional": run_summary(controller="traditional", stopping_distance_m=36.593,
                                       max_abs_slip_error=0.6351, time_unstable_s=1.382,
                                       max_abs_s_by_speed=_bands(0.0398, 0.0516, 0.0731, None))}
    assert table.disturbance_table(laws).splitlines() == [
        "| | proposed | traditional |",
        "|---|---|---|",
        "| stopping distance | 36.586 m | 36.593 m |",
        "| max slip error | 0.101 | 0.635 |",
        "| max \\|S\\|, V > 20 / 10–20 / 5–10 / 1–5 m/s | 0.039 / 0.039 / 0.047 / 0.110 | 0.040 / 0.052 / 0.073 / — |",
        "| time unstable | 0.556 s | 1.382 s |",
    ]


def test_the_runs_go_through_the_cli_with_the_documented_options(table, tmp_path):
    argv = table.sim_argv("emergency", "ice", tmp_path)
    assert argv[:4] == ["sim", "emergency", "--surface", "ice"]
    assert {"--no-report", "--quiet"} <= set(argv) and argv[argv.index("--out") + 1] == str(tmp_path)
    argv = table.compare_argv(tmp_path)
    assert argv[:3] == ["compare", "emergency", "--disturbance=-300"]
    assert [row[1:] for row in table.REFERENCE_RUNS] == [
        ("emergency", "dry"), ("emergency", "wet"), ("emergency", "snow"), ("emergency", "ice"),
        ("locked", "dry"), ("us06", "dry")]


def test_a_run_that_is_not_the_claimed_one_is_refused(table):
    table.check_reference(run_summary(seed=1), law="proposed", disturbance_nm=0.0)
    with pytest.raises(table.RunFailed, match="seed"):
        table.check_reference(run_summary(seed=7), law="proposed", disturbance_nm=0.0)
    with pytest.raises(table.RunFailed):
        table.check_reference(run_summary(seed=1, noise=False), law="proposed", disturbance_nm=0.0)


def test_main_prints_both_tables_and_nothing_else(table, monkeypatch, capsys):
    rows = [("emergency, dry", _emergency_dry()), ("us06 leg, dry, SOC 50 %", us06_summary())]
    laws = {"proposed": run_summary(max_abs_s_by_speed=_bands(0.1, 0.1, 0.1, 0.1)),
            "traditional": run_summary(controller="traditional", max_abs_s_by_speed=_bands(0.2, 0.2, 0.2, 0.2))}
    monkeypatch.setattr(table, "collect", lambda work, verbose=False: (rows, laws))
    assert table.main([]) == 0
    out = capsys.readouterr().out
    tables = out.strip().split("\n\n")
    assert len(tables) == 2
    assert all(re.fullmatch(r"\|.*\|", line) for block in tables for line in block.splitlines())
    assert tables[0].count("\n") == 3 and tables[1].startswith("| | proposed | traditional |")
