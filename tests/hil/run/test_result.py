"""RunResult, the way the README scripts the rig: simulate(...) -> .report() / .plot()."""
from __future__ import annotations

import json

import pytest

from hil.run.config import RunConfig
from hil.run.result import RunResult
from hil.run.runlog import read_trace
from hil.run.sim import simulate


@pytest.fixture(scope="module")
def result() -> RunResult:
    return simulate(RunConfig("emergency", surface="wet", disturbance_nm=-300.0))


def test_report_writes_the_run_folder_the_cli_writes(result, tmp_path):
    report = result.report(tmp_path / "wet")
    assert report == tmp_path / "wet" / "report.md" and report.is_file()
    summary = json.loads((tmp_path / "wet" / "summary.json").read_text())
    assert summary["surface"] == "wet" and summary["disturbance_nm"] == -300.0
    assert summary["stopping_distance_m"] == result.summary["stopping_distance_m"]
    assert (read_trace(tmp_path / "wet" / "trace.csv")["sliding_front"] == result.trace["sliding_front"]).all()
    assert "sliding.png" in report.read_text()


def test_plot_draws_the_figures_only(result, tmp_path):
    paths = result.plot(tmp_path / "figures")
    assert {path.name for path in paths} >= {"speed.png", "slip.png", "sliding.png", "torques.png"}
    assert not (tmp_path / "figures" / "summary.json").exists()


def test_report_needs_a_folder_the_first_time(result):
    fresh = RunResult(result.trace, result.summary)
    with pytest.raises(ValueError, match="needs an out_dir"):
        fresh.report()
