"""plant.scenarios: the paper's three test scenarios and the unknown-name error."""
from __future__ import annotations

import pytest

from plant.driver import PiSpeedTracker, StepBrake
from plant.equations import slip_ratio
from plant.scenarios import ScenarioError, get_scenario, scenario_names
from plant_testkit import shipped_vehicle

SIXTY_MPH = 60.0 * 0.44704


def test_unknown_scenario_names_it_and_lists_the_known():
    with pytest.raises(ScenarioError) as info:
        get_scenario("moose_test")
    message = str(info.value)
    assert "'moose_test'" in message and "\n" not in message
    for name in ("emergency", "us06", "us06-full", "cycle", "locked"):
        assert name in message
    assert set(scenario_names()) == {"emergency", "us06", "us06-full", "cycle", "locked"}


def test_emergency_starts_free_rolling_at_60_mph_with_full_pedal():
    scenario = get_scenario("emergency")
    state = scenario.initial_state(shipped_vehicle())
    assert state.speed_mps == pytest.approx(26.8224, abs=1e-12)
    assert state.omega_front_radps * 0.37 == pytest.approx(SIXTY_MPH, rel=1e-12)
    assert state.omega_rear_radps * 0.37 == pytest.approx(SIXTY_MPH, rel=1e-12)
    assert state.distance_m == 0.0 and state.soc == 0.5
    assert isinstance(scenario.driver, StepBrake) and scenario.driver.level == 1.0 and scenario.driver.start_s == 0.0
    assert scenario.stop_at_standstill


def test_locked_starts_at_omega_zero_lambda_minus_one_at_60_mph():
    state = get_scenario("locked").initial_state(shipped_vehicle())
    assert state.speed_mps == pytest.approx(SIXTY_MPH, abs=1e-12)
    assert state.omega_front_radps == 0.0 and state.omega_rear_radps == 0.0
    assert slip_ratio(state.omega_front_radps, state.speed_mps, 0.37, 0.1) == -1.0
    assert get_scenario("locked").driver.command(0.0, SIXTY_MPH, 0.0, 0.002)[0].brake_pedal == 1.0


def test_us06_window_and_soc():
    scenario = get_scenario("us06")
    assert (scenario.window_start_s, scenario.window_end_s) == (565.0, 600.0)
    assert scenario.max_duration_s == pytest.approx(35.0, abs=1e-12)
    assert scenario.initial_soc == 0.5
    assert scenario.initial_speed_mps == 0.0        # the US06 trace is at rest at 565 s
    assert not scenario.stop_at_standstill          # the leg ends at rest and is run to its end
    assert isinstance(scenario.driver, PiSpeedTracker) and scenario.driver.offset_s == 565.0
    assert scenario.cycle_csv is not None and scenario.cycle_csv.name == "us06.csv"


def test_scenarios_are_frozen():
    import dataclasses

    with pytest.raises(dataclasses.FrozenInstanceError):
        get_scenario("emergency").initial_soc = 0.9
