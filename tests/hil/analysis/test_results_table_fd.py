"""scripts/results_table_fd.py: the 1 kHz table's realtime cells and the rounds line, from synthetic figures."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def fd_table():
    sys.path.insert(0, str(ROOT / "scripts"))   # the script imports its sibling results_table
    try:
        spec = importlib.util.spec_from_file_location("results_table_fd", ROOT / "scripts" / "results_table_fd.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    return module


def _run(compute, misses=0.0, jitter=0.0, steal=10.0):
    return {"misses_pct": misses, "jitter_pct": jitter, "compute_p99_us": compute, "compute_cpu_p99_us": compute + 2,
            "steal_ms": steal}


def test_one_run_is_its_figures_and_several_give_the_median_run_and_the_ranges(fd_table):
    assert fd_table._rt_cell([_run(63.2)]) == ("misses 0.000 %, jitter p99 0.0 % of T, ECU compute p99 63 µs wall / "
                                                "65 µs CPU, host steal 10 ms")
    assert fd_table._rt_cell([{**_run(63.2), "steal_ms": None}]).endswith("host steal unknown")
    cell = fd_table._rt_cell([_run(120.4, misses=0.165), _run(63.2), _run(75.0, jitter=3.3, steal=690.0)])
    assert cell.startswith("median of 3: misses 0.000 %, jitter p99 3.3 % of T, ECU compute p99 75 µs wall")
    assert "host steal 690 ms" in cell
    assert "compute p99 63–120 µs (≤ 100 µs in 2 of 3), misses 0.000–0.165 %, jitter p99 0.0–3.3 % of T" in cell
    # an even count: the lower of the two middle runs
    assert "ECU compute p99 75 µs" in fd_table._rt_cell([_run(63.0), _run(75.0), _run(94.0), _run(120.0)])


def test_the_targets_hold_at_their_bounds_and_fail_just_past_them(fd_table):
    eps = 1e-9
    assert fd_table.meets_targets(_run(100.0, misses=0.1 - eps, jitter=15.0))
    assert not fd_table.meets_targets(_run(100.0 + eps))
    assert not fd_table.meets_targets(_run(50.0, misses=0.1))            # misses < 0.1 %, strictly
    assert not fd_table.meets_targets(_run(50.0, jitter=15.0 + eps))


def test_the_rounds_line_counts_rounds_where_every_row_without_secoc_met_the_targets(fd_table):
    results = {
        "FD 1 ms": {"rt_emergency": [_run(75.0), _run(63.0), _run(120.0)],
                    "rt_us06": [_run(83.0), _run(101.0), _run(90.0)],
                    "rt_emergency_secoc": [_run(500.0)] * 3},          # SecOC rows: reported, not counted
        "classical 2 ms": {"rt_emergency": [_run(113.0)]},             # one run: no rounds line
    }
    (line,) = fd_table.rounds_summary(results)
    assert line.startswith("FD 1 ms: every realtime row without SecOC (emergency, us06) met misses < 0.1 %")
    assert "in 1 of 3 rounds" in line
    assert ("(compute p99 per round [µs], with the host's steal: 75 / 83 (steal 10 / 10 ms); 63 / 101 (steal 10 / 10 "
            "ms); 120 / 90 (steal 10 / 10 ms))") in line
    missed = {"FD 1 ms": {"rt_emergency": [_run(75.0, misses=0.2), _run(63.0)], "rt_us06": [_run(83.0), _run(90.0)]}}
    assert "in 1 of 2 rounds" in fd_table.rounds_summary(missed)[0]


def test_repeat_is_refused_without_realtime_and_below_one(fd_table, capsys):
    for argv in (["--repeat", "3"], ["--realtime", "--repeat", "0"]):
        with pytest.raises(SystemExit) as exc:
            fd_table.main(argv)
        assert exc.value.code == 2
        assert "--repeat N" in capsys.readouterr().err
