"""plant.driver: the step brake pedal, the US06 trace, and the PI tracker in the full closed loop.

Closed loop, US06 leg (565-600 s), dry, proposed controller, 5 % slip noise, seed 1: max |V - v_ref|
measured 0.559 m/s (at t = 3.0 s, the launch from rest, V ahead of the trace), limit 0.894 m/s (2 mph).
"""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from plant.driver import MPH_TO_MPS, PiSpeedTracker, SpeedTrace, StepBrake
from plant.scenarios import US06_CSV, get_scenario

TWO_MPH = 2.0 * 0.44704


def _us06_rows():
    with open(US06_CSV, newline="") as handle:
        rows = list(csv.DictReader(handle))
    return np.array([float(r["time_s"]) for r in rows]), np.array([float(r["speed_mph"]) for r in rows]) * 0.44704


CYCLE_T, CYCLE_V = _us06_rows()


def test_mph_conversion_is_exact():
    assert MPH_TO_MPS == 1609.344 / 3600.0


def test_step_brake_gives_full_pedal_from_the_start():
    driver = StepBrake()
    state = driver.initial_state()
    for time_s in (0.0, 0.002, 1.0, 30.0):
        command, state = driver.command(time_s, 20.0, state, 0.002)
        assert command.brake_pedal == 1.0 and command.accel_pedal == 0.0 and math.isnan(command.speed_ref_mps)


def test_delayed_partial_step():
    driver = StepBrake(level=0.4, start_s=1.0)
    assert driver.command(0.998, 20.0, 0.0, 0.002)[0].brake_pedal == 0.0
    assert driver.command(1.0, 20.0, 0.0, 0.002)[0].brake_pedal == 0.4


def test_us06_trace_matches_the_csv_and_interpolates():
    trace = SpeedTrace.from_csv_mph(US06_CSV)
    assert len(trace.time_s) == 601 and trace.time_s[-1] == 600.0
    for t in (0.0, 570.0, 579.0, 600.0):
        assert trace.speed_at(t) == pytest.approx(float(np.interp(t, CYCLE_T, CYCLE_V)), abs=1e-12)
    assert trace.speed_at(579.0) == pytest.approx(51.6 * 0.44704, rel=1e-12)   # the leg's peak
    assert trace.speed_at(569.5) == pytest.approx(0.5 * (6.4 + 12.7) * 0.44704, rel=1e-12)
    assert trace.speed_at(-5.0) == 0.0 and trace.speed_at(700.0) == 0.0
    # central difference over +-0.5 s: (V(570.5) - V(569.5)) / 1 s = ((12.7+19.2)/2 - (6.4+12.7)/2) mph/s
    assert trace.acceleration_at(570.0) == pytest.approx((19.2 - 6.4) / 2 * 0.44704, rel=1e-12)


@given(time_s=st.floats(0.0, 35.0), speed=st.floats(0.0, 30.0), integral=st.floats(-20.0, 20.0))
def test_tracker_never_presses_both_pedals_and_stays_in_range(time_s, speed, integral):
    driver = get_scenario("us06").driver
    assert isinstance(driver, PiSpeedTracker)
    command, _ = driver.command(time_s, speed, integral, 0.002)
    assert 0.0 <= command.brake_pedal <= 1.0 and 0.0 <= command.accel_pedal <= 1.0
    assert command.brake_pedal == 0.0 or command.accel_pedal == 0.0
    assert command.speed_ref_mps == pytest.approx(float(np.interp(565.0 + time_s, CYCLE_T, CYCLE_V)), abs=1e-12)


def test_tracker_direction_and_anti_windup():
    driver = get_scenario("us06").driver
    slow, _ = driver.command(14.0, 15.0, 0.0, 0.002)    # cycle 579 s: target 23 m/s, far above
    fast, _ = driver.command(14.0, 30.0, 0.0, 0.002)
    assert slow.accel_pedal > 0 and slow.brake_pedal == 0
    assert fast.brake_pedal > 0 and fast.accel_pedal == 0
    # saturated pedal with the error pushing further: the integral is frozen
    saturated, integral = driver.command(14.0, 0.0, 5.0, 0.002)
    assert saturated.accel_pedal == 1.0 and integral == 5.0
    _, integral = driver.command(14.0, 22.0, 5.0, 0.002)
    assert integral == pytest.approx(5.0 + (driver.trace.speed_at(579.0) - 22.0) * 0.002, rel=1e-12)
    standstill, integral = driver.command(0.0, 0.0, 3.0, 0.002)   # target zero, car at rest
    assert standstill.brake_pedal == driver.standstill_brake and integral == 0.0


# --- the full closed loop -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def us06_run():
    """`hil sim us06` (defaults: dry, proposed law, 5 % noise, seed 1), built through the CLI's own plumbing."""
    import argparse

    from hil.commands._options import add_run_arguments
    from hil.run.config import RunConfig
    from hil.run.sim import simulate

    parser = argparse.ArgumentParser()
    add_run_arguments(parser)
    config = RunConfig.from_args(parser.parse_args(["us06"]))
    setup = config.load()
    assert setup.settings.surface_name == "dry" and setup.settings.noise.enabled and setup.settings.seed == 1
    return simulate(config, setup=setup)


@pytest.mark.slow
def test_us06_tracked_within_two_mph_everywhere(us06_run):
    trace = us06_run.trace
    time_s = trace["time_s"]
    assert time_s[-1] == pytest.approx(35.0, abs=1e-9)
    reference = np.interp(565.0 + time_s, CYCLE_T, CYCLE_V)   # the trace, independently of the driver
    assert np.allclose(trace["speed_ref_mps"], reference, atol=1e-9)
    error = trace["speed_mps"] - reference
    assert np.max(np.abs(error)) <= TWO_MPH, f"max |V - v_ref| = {np.max(np.abs(error)):.3f} m/s at t = " \
                                             f"{time_s[np.argmax(np.abs(error))]:.3f} s"
    assert np.max(np.abs(error)) < 0.65   # measured 0.559 m/s
    assert np.max(np.abs(error[time_s > 5.0])) < 0.5   # after the launch from rest
    assert us06_run.summary["max_speed_error_mps"] == pytest.approx(np.max(np.abs(error)), abs=1e-9)


@pytest.mark.slow
def test_us06_pedals_exclusive_and_in_range(us06_run):
    brake, accel = us06_run.trace["brake_pedal"], us06_run.trace["accel_pedal"]
    assert np.all((brake >= 0) & (brake <= 1) & (accel >= 0) & (accel <= 1))
    assert not np.any((brake > 0) & (accel > 0))
    assert accel.max() > 0.1 and brake.max() > 0.1   # the leg needs both


@pytest.mark.slow
def test_us06_distance_and_end_state(us06_run):
    trace = us06_run.trace
    fine_t = np.linspace(565.0, 600.0, 35_001)
    ideal = np.trapezoid(np.interp(fine_t, CYCLE_T, CYCLE_V), fine_t)   # ~357 m
    assert trace["distance_m"][-1] == pytest.approx(ideal, rel=0.01)
    assert trace["speed_mps"][-1] < 0.05 and np.all(trace["speed_mps"] >= 0)
    assert trace["soc"][-1] > trace["soc"][0] - 0.01 and trace["soc"][0] == 0.5
