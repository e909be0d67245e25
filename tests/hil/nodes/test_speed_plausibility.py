"""The vehicle speed checked against the wheel speeds (hil/nodes/plausibility.py): while both axles brake
the car cannot speed up, while both drive it cannot slow down faster than drag. Genuine runs on every
road, with driving and braking disturbances and the US06 cycle, are never rejected; a forged speed that
rises while both wheels brake (or falls while both drive), within the rate bound, is."""
from __future__ import annotations


import pytest

from hil.nodes.plausibility import REQUALIFY_FRAMES, InputPlausibility, PlausibilityBounds
from hil.nodes.tick import run_ticks
from hil.run.config import RunConfig
from hil.run.faultrun import faulted_run
from hil.run.sim import build_cores
from hil.wire.codec import DecodedFrame



class _Enough(Exception):
    pass


def _genuine(scenario: str, surface: str, disturbance_nm: float, ticks: int):
    return _genuine_config(RunConfig(scenario, surface=surface, disturbance_nm=disturbance_nm), ticks)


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


def _genuine_config(config: RunConfig, ticks: int):
    plant, ecu = build_cores(config.load(), exact=False)

    def stop_after(now_s, _speed, _distance):
        if plant.tick >= ticks:
            raise _Enough

    try:
        run_ticks(plant, ecu, on_tick=stop_after)
    except _Enough:
        pass
    return ecu


# vehicle speed vs slip where it is active (both axles braking at a slip that imposes a deceleration): the stop
# from a locked start, a road that jumps from ice to dry, the traditional law and lagged actuators on ice, noise
# off, and an ECU whose rolling radius is 5 % small (its wheels look 5 % slower: the tolerance). The full matrix
# (scripts/speed_plausibility_sweep.py, and the 18 runs of scripts/sim_digests.py unchanged) is in the README.
@pytest.mark.parametrize("config, ticks, checked", [
    (RunConfig("locked"), 700, 500), (RunConfig("emergency", surface="ice:dry@15"), 1700, 1000),
    (RunConfig("emergency", surface="ice", law="traditional"), 1500, 1000),
    (RunConfig("emergency", surface="snow", actuators="lagged"), 1500, 1000),
    (RunConfig("emergency", noise=False), 1400, 1000), (RunConfig("emergency", mismatch="rw=-5%"), 1400, 1000),
], ids=["locked", "ice-dry-jump", "ice-traditional", "snow-lagged", "no-noise", "radius-5%-small"])
def test_genuine_runs_never_break_the_slip_implied_deceleration(config, ticks, checked):
    ecu = _genuine_config(config, ticks)
    assert ecu.plausibility.rejected == {} and ecu.safe_state_ticks == 0
    assert ecu.plausibility.checked["slip"] > checked                  # the check was active, not skipped


def test_a_forged_speed_rising_while_braking_is_rejected_where_the_rate_bound_is_not():
    run = faulted_run("sensor:vehicle_speed:drift=12@1.0-1.5")      # V' = -9.8 + 12 = +2.2 m/s^2 < the rate bound
    rejected = run.ecu_stats["implausible"]
    assert rejected.get("vehicle_speed_vs_wheels", 0) > 100
    # found first by vehicle speed vs slip (the speed does not fall as the braking slips impose: 1.002 s), then by
    # the slips' signs (it rises); the one accepted drifted frame (1.478 s: the runs end as the margin of the last
    # accepted speed grows) makes the genuine speed's return a step: refused by the rate bound, requalified (8 frames)
    assert rejected.get("vehicle_speed_vs_slip", 0) > 0 and rejected.get("vehicle_speed_rate", 0) < REQUALIFY_FRAMES
    assert 1.0 < run.first(run.ecu_safe, 1.0) <= 1.01                 # 1.006 measured (1.018 by the signs alone)
    assert run.last(run.ecu_safe) <= 1.5 + 0.002 * (REQUALIFY_FRAMES - 1)   # the requalification after the window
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


def test_unit_the_least_braking_deceleration_is_the_lowest_tyre_curve_less_the_grade_margin():
    """The table of *vehicle speed vs slip* (hil.nodes.plausibility._braking_decel), cross-checked against the tyre
    curves themselves: from a slip of 0.3 on, the least |mu| of any road is ice's at a locked wheel (its curve peaks
    at 0.39 and falls slowly after), so the bound is (mu_ice(1) - 0.05) g; it never decreases with the slip, it is 0
    where the lowest curve is below the grade margin, and no road decelerates less at any slip from its own."""
    from plant.tire import friction_coefficient

    setup = RunConfig("emergency").load()
    model = setup.controller.model
    table = PlausibilityBounds.from_vehicle(model, setup.db).braking_decel_mps2
    g0 = model.body.gravity_mps2
    ice = model.surfaces["ice"]
    assert len(table) == 101
    assert table[30] == pytest.approx((abs(friction_coefficient(-1.0, ice)) - 0.05) * g0, rel=1e-12)
    assert all(a <= b for a, b in zip(table, table[1:])) and table[0] == 0.0
    first = next(k for k, a in enumerate(table) if a > 0.0)
    assert abs(friction_coefficient(-first / 100, ice)) > 0.05 >= abs(friction_coefficient(-(first - 1) / 100, ice))
    for k in range(0, 101, 5):
        for surface in model.surfaces.values():
            for slip in (k / 100, (k + 100) / 200, 1.0):
                if table[k] > 0.0:
                    assert abs(friction_coefficient(-slip, surface)) * g0 >= table[k] + 0.05 * g0 - 1e-12


def _braking_run(plausibility, speeds, slip=0.5):
    """Wheel-speed and vehicle-speed frames 2 ms apart (one tick each, as the lockstep sends them): both wheels at
    ``slip`` of the vehicle speed, which takes the values ``speeds`` [m/s]; the verdicts on the speed frames."""
    b = plausibility.bounds
    verdicts, previous_wheels, previous_motion = [], None, None
    latest = {}
    for k, speed in enumerate(speeds):
        t = 1.0 + 0.002 * k
        front = round((1 - slip) * speed / b.radius_front_m / b.wheel_lsb_radps) * b.wheel_lsb_radps
        rear = round((1 - slip) * speed / b.radius_rear_m / b.wheel_lsb_radps) * b.wheel_lsb_radps
        wheels = _axle_speeds(t, front, rear, k % 16)
        assert plausibility(wheels, previous_wheels, latest.get)
        previous_wheels = wheels
        motion = DecodedFrame("REF_VehicleMotion", 0, {"VehicleSpeed": speed, "VehicleAccel": 0.0}, k % 16, t, 0, ())
        ok = plausibility(motion, previous_motion, latest.get)
        verdicts.append(ok)
        if ok:
            previous_motion = latest["REF_VehicleMotion"] = motion
    return verdicts


def _axle_speeds(time_s, front, rear, counter):
    return DecodedFrame("WSS_WheelSpeeds", 0, {"WheelSpeedFront": front, "WheelSpeedRear": rear}, counter, time_s, 0, ())


@pytest.mark.parametrize("eps, refused", [(-1e-6, False), (1e-6, True)])
def test_unit_a_speed_that_falls_slower_than_the_slip_imposes_is_refused_at_the_bound(eps, refused):
    """Both wheels at 50 % braking slip (the least true slip, less the margins, beyond 0.24: the table's plateau a):
    a speed falling at d < a is refused once (a - d) t passes the slack (2 LSB + a x 1.5 cycles); with d set so that
    this happens on frame 25 exactly, +-eps decides it. (The run starts with the second wheel frame, the first with a
    speed to compare with: 24 cycles to frame 25.)"""
    setup = RunConfig("emergency").load()
    bounds = PlausibilityBounds.from_vehicle(setup.controller.model, setup.db)
    plausibility = InputPlausibility(bounds, setup.db)
    a = bounds.braking_decel_mps2[-1]
    slack = 2 * bounds.speed_lsb_mps + a * 1.5 * 0.002
    d = a - (slack + eps) / (24 * 0.002)
    verdicts = _braking_run(plausibility, [20.0 - d * 0.002 * k for k in range(26)])
    assert verdicts[:25] == [True] * 25
    assert verdicts[25] is (not refused)
    assert plausibility.rejected == ({"vehicle_speed_vs_slip": 1} if refused else {})


def test_unit_a_held_speed_is_refused_within_a_few_cycles_and_while_it_holds():
    """A speed held while both wheels brake at 50 % slip: refused from the 5th frame (slack / a = 7.6 ms), and every
    later frame with the held value too; another value is checked as usual again (here: the true speed, accepted)."""
    setup = RunConfig("emergency").load()
    bounds = PlausibilityBounds.from_vehicle(setup.controller.model, setup.db)
    plausibility = InputPlausibility(bounds, setup.db)
    verdicts = _braking_run(plausibility, [20.0] * 12)
    assert verdicts == [True] * 5 + [False] * 7
    assert plausibility.rejected == {"vehicle_speed_vs_slip": 7}
    assert plausibility.checked["slip"] >= 4      # the held frames after the first refusal: by their value


def test_a_vehicle_speed_stuck_while_braking_is_found_and_the_safe_state_engages():
    """``sensor:vehicle_speed:stuck@1.0`` in paper mode on dry (the reference speed is noise-free: the stuck-signal
    check is off): the wheels' braking slip against the held speed imposes a deceleration it does not show, found
    at 1.056 s, the safe state from 1.060 s to the end. Measured 1.0545; before: not found, 1.698."""
    run = faulted_run("sensor:vehicle_speed:stuck@1.0")
    assert run.ecu_stats["implausible"]["vehicle_speed_vs_slip"] > 500
    assert 1.0 < run.first(run.ecu_safe, 1.0) <= 1.07
    assert run.ecu_safe[run.t >= 1.07].all()
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.065


def test_a_vehicle_speed_stuck_for_half_a_second_is_refused_while_held_and_read_again_after():
    """``sensor:vehicle_speed:stuck@1.0-1.5``: the safe state from 1.060 s to the window's end, the genuine speed
    accepted again at once (a value other than the held one, reachable from the last accepted). Measured 1.0246."""
    run = faulted_run("sensor:vehicle_speed:stuck@1.0-1.5")
    assert 1.0 < run.first(run.ecu_safe, 1.0) <= 1.07 and run.last(run.ecu_safe) < 1.5 + 0.01
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.03
