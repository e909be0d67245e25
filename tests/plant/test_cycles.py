"""Full drive cycles: the cycle-file format, its one-line errors, and cycles repeated back to back."""
from __future__ import annotations

import math

import pytest

from plant.driver import MPH_TO_MPS, CycleFileError, SpeedTrace
from plant.scenarios import US06_CSV, ScenarioError, get_scenario


def _write(tmp_path, text, name="cycle.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_us06_file_reads_the_same_through_the_general_reader():
    general, mph = SpeedTrace.from_csv(US06_CSV), SpeedTrace.from_csv_mph(US06_CSV)
    assert general == mph
    assert general.duration_s == 600.0 and len(general.time_s) == 601


@pytest.mark.parametrize("unit, scale", [("mph", MPH_TO_MPS), ("kmh", 1 / 3.6), ("mps", 1.0)])
def test_declared_unit_converts_to_mps(tmp_path, unit, scale):
    trace = SpeedTrace.from_csv(_write(tmp_path, f"time_s,speed_{unit}\n0,0\n2,10\n"))
    assert trace.speed_mps == (0.0, 10 * scale)
    assert trace.speed_at(1.0) == pytest.approx(5 * scale)


@pytest.mark.parametrize("text, words", [
    ("time_s,speed_knots\n0,1\n1,2\n", "unknown speed unit 'knots'"),
    ("time_s,speed_kmh\n0,1\n1,-2\n", "line 3: negative speed -2 kmh"),
    ("time_s,speed_kmh\n0,1\n2,2\n1,3\n", "line 4: time 1 s does not rise"),
    ("time_s,speed_kmh\n0,1\n0,3\n", "line 3: time 0 s does not rise"),
    ("time,speed_kmh\n0,1\n1,3\n", "header must be time_s,speed_<unit>"),
    ("time_s,speed_kmh\n0,1\n1,x\n", "line 3: could not convert"),
    ("time_s,speed_kmh\n0,1\n", "at least two samples"),
    ("time_s,speed_kmh\n0,1\n1,nan\n", "line 3: time and speed must be finite"),
    ("", "empty drive cycle"),
])
def test_bad_cycle_files_are_one_line_errors(tmp_path, text, words):
    path = _write(tmp_path, text)
    with pytest.raises(CycleFileError) as error:
        SpeedTrace.from_csv(path)
    message = str(error.value)
    assert words in message and str(path) in message and "\n" not in message


def test_repeated_cycle_is_the_cycle_shifted_by_its_duration():
    one = SpeedTrace.from_csv(US06_CSV)
    three = one.repeated(3)
    assert three.duration_s == 3 * one.duration_s
    assert len(three.time_s) == 3 * (len(one.time_s) - 1) + 1
    for t in (0.0, 37.5, 334.0, 599.5):
        for copy in range(3):
            assert three.speed_at(t + copy * 600.0) == pytest.approx(one.speed_at(t), abs=1e-12)
    assert all(b > a for a, b in zip(three.time_s, three.time_s[1:]))


def test_full_cycle_scenarios():
    full = get_scenario("us06-full", repeat=6)
    assert full.max_duration_s == 3600.0 and full.cycle_period_s == 600.0 and full.repeat == 6
    assert full.initial_speed_mps == 0.0 and full.initial_soc == 0.5 and not full.stop_at_standstill
    assert get_scenario("us06-full").max_duration_s == 600.0


@pytest.mark.parametrize("kwargs, words", [
    ({"name": "emergency", "repeat": 2}, "--repeat applies to the full drive cycles"),
    ({"name": "us06-full", "repeat": 0}, "--repeat must be an integer"),
    ({"name": "us06", "cycle_file": "x.csv"}, "use it with the scenario 'cycle'"),
    ({"name": "cycle"}, "needs --cycle FILE.csv"),
    ({"name": "cycle", "cycle_file": "/nonexistent/c.csv"}, "cannot read the drive cycle"),
])
def test_scenario_errors(kwargs, words):
    with pytest.raises(ScenarioError, match=words.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        get_scenario(**kwargs)


def test_user_cycle_in_kmh_starts_at_its_first_sample(tmp_path):
    path = _write(tmp_path, "time_s,speed_kmh\n10,36\n20,72\n")
    scenario = get_scenario("cycle", cycle_file=path, repeat=2)
    assert scenario.initial_speed_mps == pytest.approx(10.0)
    # an open cycle (ends faster than it starts): the next copy starts one sample interval later
    assert scenario.cycle_period_s == 20.0 and scenario.max_duration_s == 30.0 and scenario.cycle_start_s == 10.0
    for t, expected in ((5.0, 15.0), (10.0, 20.0), (20.0, 10.0), (25.0, 15.0)):
        command, _ = scenario.driver.command(t, 10.0, 0.0, 0.002)
        assert math.isclose(command.speed_ref_mps, expected)
