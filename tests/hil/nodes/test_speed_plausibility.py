"""The vehicle speed checked against the wheel speeds (hil/nodes/plausibility.py): while both axles brake
the car cannot speed up, while both drive it cannot slow down faster than drag. Genuine runs on every
road, with driving and braking disturbances and the US06 cycle, are never rejected; a forged speed that
rises while both wheels brake (or falls while both drive), within the rate bound, is."""
from __future__ import annotations


import pytest

from hil.nodes.plausibility import InputPlausibility, PlausibilityBounds
from hil.nodes.tick import run_ticks
from hil.run.config import RunConfig
from hil.run.faultrun import faulted_run
from hil.run.sim import build_cores
from hil.wire.codec import DecodedFrame



class _Enough(Exception):
    pass


def _genuine(scenario: str, surface: str, disturbance_nm: float, ticks: int):
    setup = RunConfig(scenario, surface=surface, disturbance_nm=disturbance_nm).load()
    plant, ecu = build_cores(setup, exact=False)

    def stop_after(now_s, _speed, _distance):
        if plant.tick >= ticks:
            raise _Enough

    try:
        run_ticks(plant, ecu, on_tick=stop_after)
    except _Enough:
        pass
    return ecu


# the cases that defeated the static comparisons: us06 on ice (both axles > 90 % traction slip), a +1000 N m
# driving disturbance while braking; and a braking disturbance. The full sweep (us06 and the emergency stop,
# 4 roads x 0, +-1000, +4000 N m: 0 rejections) is in the module docstring of hil/nodes/plausibility.py.
@pytest.mark.parametrize("scenario, surface, disturbance_nm, ticks, checked", [
    ("us06", "ice", 1000.0, 4000, 500), ("us06", "dry", -1000.0, 4000, 1000), ("emergency", "ice", 1000.0, 2500, 600),
    ("emergency", "snow", 0.0, 2500, 600),
    ("us06", "dry", 4000.0, 4000, 50),   # from 7.2 s both wheels spin past the WSS signal's range (clamped)
])
def test_genuine_runs_are_never_rejected(scenario, surface, disturbance_nm, ticks, checked):
    ecu = _genuine(scenario, surface, disturbance_nm, ticks)
    assert ecu.plausibility.rejected == {} and ecu.plausibility.substitutions == {}
    assert ecu.safe_state_ticks == 0
    assert sum(ecu.plausibility.checked.values()) > checked         # the check was active, not skipped


def test_a_forged_speed_rising_while_braking_is_rejected_where_the_rate_bound_is_not():
    run = faulted_run("sensor:vehicle_speed:drift=12@1.0-1.5")      # V' = -9.8 + 12 = +2.2 m/s^2 < the rate bound
    rejected = run.ecu_stats["implausible"]
    assert rejected.get("vehicle_speed_vs_wheels", 0) > 100 and "vehicle_speed_rate" not in rejected
    assert 1.0 < run.first(run.ecu_safe, 1.0) <= 1.03                 # a rise of 2 LSB + slack, then 3 cycles
    assert run.last(run.ecu_safe) < 1.5 + 0.01                        # back as soon as the genuine speed returns
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.04


def test_a_forged_speed_on_ice_is_rejected():
    run = faulted_run("sensor:vehicle_speed:drift=3@1.0-1.5", surface="ice")
    assert run.ecu_stats["implausible"].get("vehicle_speed_vs_wheels", 0) > 100


def _frame(name, time_s, **signals):
    return DecodedFrame(name, 0, signals, 0, time_s, 0, False)


@pytest.fixture
def check():
    setup = RunConfig("emergency").load()
    bounds = PlausibilityBounds.from_vehicle(setup.controller.model, setup.db)
    return InputPlausibility(bounds, setup.db), bounds


def _feed(plausibility, samples):
    """samples: (t, V, wheel speed front = rear [rad/s]); returns the accepted flags of the speed frames."""
    latest = {}
    verdicts = []
    for t, speed, omega in samples:
        motion = _frame("REF_VehicleMotion", t, VehicleSpeed=speed, VehicleAccel=0.0)
        ok = plausibility(motion, latest.get("REF_VehicleMotion"), latest.get)
        verdicts.append(ok)
        if ok:
            latest["REF_VehicleMotion"] = motion
        wheels = _frame("WSS_WheelSpeeds", t, WheelSpeedFront=omega, WheelSpeedRear=omega)
        if plausibility(wheels, latest.get("WSS_WheelSpeeds"), latest.get):
            latest["WSS_WheelSpeeds"] = wheels
    return verdicts


def test_unit_both_driving_the_speed_may_not_fall_faster_than_drag(check):
    plausibility, bounds = check
    radius = bounds.radius_front_m
    # wheels spinning (omega*r = V + 5 m/s): a speed falling at 1 m/s^2 is genuine (drag + 0.05 g allows 1.6)
    slow = [(k * 0.002, 20.0 - 1.0 * k * 0.002, (25.0 - 1.0 * k * 0.002) / radius) for k in range(200)]
    assert all(_feed(plausibility, slow))
    forged = [(0.4 + k * 0.002, 19.6 - 4.0 * k * 0.002, 30.0 / radius) for k in range(200)]
    verdicts = _feed(plausibility, forged)
    assert not verdicts[-1] and plausibility.rejected["vehicle_speed_vs_wheels"] > 100


def test_unit_a_lost_wheel_sample_ends_the_run(check):
    plausibility, bounds = check
    radius = bounds.radius_front_m
    braking = [(k * 0.002, 20.0 - 5.0 * k * 0.002, 10.0 / radius) for k in range(50)]
    assert all(_feed(plausibility, braking))
    # a 20 ms gap in both frames, then the speed 0.2 m/s higher: the run restarted, nothing to compare
    after = [(0.12 + k * 0.002, 19.95 + 0.0 * k, 10.0 / radius) for k in range(5)]
    assert all(_feed(plausibility, after))
