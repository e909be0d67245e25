"""The rate bounds of the ECU's input plausibility (hil/nodes/plausibility.py) measure the time between two
samples by the receive times or, if more, by the sender's E2E alive counter: a backlog of genuine frames read
at one instant (behind a frozen ECU, at a start-up) is the sender's samples a cycle apart each, not a jump."""
from __future__ import annotations

import pytest

from hil.nodes.plausibility import InputPlausibility, PlausibilityBounds
from hil.run.config import RunConfig
from hil.run.sim import build_cores
from hil.wire.codec import DecodedFrame

PERIOD = 0.002


@pytest.fixture
def check():
    setup = RunConfig("emergency").load()
    bounds = PlausibilityBounds.from_vehicle(setup.controller.model, setup.db)
    return InputPlausibility(bounds, setup.db), bounds


def _motion(time_s, speed, counter):
    return DecodedFrame("REF_VehicleMotion", 0, {"VehicleSpeed": speed, "VehicleAccel": 0.0}, counter, time_s, 0, ())


def test_unit_the_counter_gives_a_backlog_its_sampling_interval(check):
    plausibility, bounds = check
    bound_per_cycle = (bounds.vehicle_accel_mps2 + bounds.drag_per_mass_per_v2 * 20.0 ** 2) * PERIOD
    first = _motion(1.0, 20.0, 3)
    # read at the same instant as the one before, one counter step on: one cycle's change is allowed ...
    assert plausibility(_motion(1.0, 20.0 - 0.9 * bound_per_cycle, 4), first, {}.get)
    # ... and three counter steps (two frames lost between) allow three cycles', across the counter's wrap
    assert plausibility(_motion(1.0, 20.0 - 2.9 * bound_per_cycle, 6), first, {}.get)
    assert plausibility(_motion(1.0, 20.0 - 2.9 * bound_per_cycle, 1), _motion(1.0, 20.0, 14), {}.get)
    # but the counter buys no more than its steps: 1.5 cycles' change in one step at one instant is a jump
    assert not plausibility(_motion(1.0, 20.0 - 1.5 * bound_per_cycle - 2 * bounds.speed_lsb_mps, 4), first, {}.get)
    assert plausibility.rejected == {"vehicle_speed_rate": 1}
    # the receive times still count where they say more (a frame without a counter: receive time alone)
    assert plausibility(_motion(1.01, 20.0 - 4.0 * bound_per_cycle, None), _motion(1.0, 20.0, None), {}.get)


def _emergency_with_a_frozen_ecu(freeze_from: int, freeze_ticks: int):
    """The single-thread lockstep's emergency stop, but the ECU neither reads nor computes for
    ``freeze_ticks`` ticks from ``freeze_from`` and then reads what queued in one drain."""
    plant, ecu = build_cores(RunConfig("emergency").load(), exact=False)
    queued, safe_after_drain = [], []
    while not plant.finished():
        now_s = plant.time_s
        sensor = plant.sense()
        if freeze_from <= plant.tick < freeze_from + freeze_ticks:
            queued += sensor                      # the frames wait in the frozen ECU's receive buffer
        else:
            commands = ecu.compute(plant.tick, now_s, queued + sensor)
            if queued:
                safe_after_drain.append(ecu.in_safe_state)
            queued = []
            plant.receive(commands)
            if plant.tick > freeze_from + freeze_ticks:
                safe_after_drain.append(ecu.in_safe_state)
        plant.apply()
        plant.advance()
    return ecu, safe_after_drain


def test_a_genuine_backlog_read_in_one_drain_is_accepted():
    ecu, safe_after_drain = _emergency_with_a_frozen_ecu(freeze_from=300, freeze_ticks=50)
    assert ecu.plausibility.rejected == {}
    assert ecu.supervisor.stats()["messages"]["REF_VehicleMotion"]["received"] > 1000
    assert len(safe_after_drain) > 100 and not any(safe_after_drain)   # in control from the drain on


# ---------------------------------------------------------------- requalification (module docstring)
def _wheels(time_s, omega, counter):
    return DecodedFrame("WSS_WheelSpeeds", 0, {"WheelSpeedFront": omega, "WheelSpeedRear": omega}, counter, time_s, 0,
                        ())


class _Receiver:
    """The supervisor's part of the hand-off: the latest accepted frame per message is the check's reference."""

    def __init__(self, plausibility):
        self.plausibility, self.latest = plausibility, {}

    def feed(self, frame) -> bool:
        accepted = self.plausibility(frame, self.latest.get(frame.name), self.latest.get)
        if accepted:
            self.latest[frame.name] = frame
        return accepted


def _braking(receiver, radius, ticks, start=0, speed_at=lambda t: 20.0 - 9.0 * t, forged=None):
    """``ticks`` cycles of a stop at 9 m/s^2 with 10 % braking slip on both axles, the speed frame first; the
    verdicts on the speed frames (``forged(tick) -> speed or None`` replaces the speed frame's value)."""
    verdicts = []
    for tick in range(start, start + ticks):
        t, counter = tick * PERIOD, tick % 16
        true_speed = 20.0 - 9.0 * t
        speed = None if forged is None else forged(tick)
        speed = speed_at(t) if speed is None else speed
        verdicts.append(receiver.feed(_motion(t, speed, counter)))
        receiver.feed(_wheels(t, 0.9 * true_speed / radius, counter))
    return verdicts


def test_unit_the_genuine_speed_after_an_offset_reference_requalifies_with_the_8th_consistent_frame(check):
    from hil.nodes.plausibility import REQUALIFY_FRAMES

    plausibility, bounds = check
    receiver = _Receiver(plausibility)
    # the reference is the fault's: the speed 3 m/s high, accepted (reachable) before the window ended
    assert all(_braking(receiver, bounds.radius_front_m, 100, speed_at=lambda t: 23.0 - 9.0 * t))
    verdicts = _braking(receiver, bounds.radius_front_m, 20, start=100)       # the genuine speed, 3 m/s lower
    assert verdicts[:REQUALIFY_FRAMES - 1] == [False] * (REQUALIFY_FRAMES - 1)
    assert all(verdicts[REQUALIFY_FRAMES - 1:])                              # the run's 8th frame, then each
    assert plausibility.requalified == {"REF_VehicleMotion": 1}
    assert plausibility.rejected == {"vehicle_speed_rate": REQUALIFY_FRAMES - 1}
    assert receiver.latest["REF_VehicleMotion"].signals["VehicleSpeed"] == pytest.approx(20.0 - 9.0 * 0.238)


def test_unit_a_forged_speed_between_genuine_frames_never_requalifies(check):
    plausibility, bounds = check
    receiver = _Receiver(plausibility)
    assert all(_braking(receiver, bounds.radius_front_m, 50))
    # the genuine sender only every 4th cycle (the input goes stale between), a consistent forged value in the others
    verdicts = _braking(receiver, bounds.radius_front_m, 200, start=50, forged=lambda k: None if k % 4 == 0 else 12.0)
    assert verdicts == [k % 4 == 0 for k in range(50, 250)]
    assert plausibility.requalified == {}


def test_unit_no_requalification_before_the_input_is_stale(check):
    plausibility, bounds = check
    receiver = _Receiver(plausibility)
    radius = bounds.radius_front_m
    assert receiver.feed(_motion(1.0, 20.0, 0)) and receiver.feed(_wheels(1.0, 18.0 / radius, 0))
    # a backlog read 4 ms later (within the 6 ms freshness timeout): 10 frames a cycle apart each by their counters,
    # consistent with each other but a 5 m/s step from the reference
    assert not any(receiver.feed(_motion(1.004, 15.0 - 0.01 * k, 1 + k)) for k in range(10))
    assert plausibility.requalified == {} and plausibility.rejected == {"vehicle_speed_rate": 10}


def test_unit_a_dropped_out_speed_is_not_corroborated_by_the_wheels(check):
    plausibility, bounds = check
    receiver = _Receiver(plausibility)
    assert all(_braking(receiver, bounds.radius_front_m, 50))
    # a reading of 0 while both wheels say ~18 m/s: consistent with itself, but slip 1 against the wheels
    assert not any(_braking(receiver, bounds.radius_front_m, 100, start=50, speed_at=lambda t: 0.0))
    assert plausibility.requalified == {}
    # the genuine speed again: reachable from the last genuine reference at once
    assert all(_braking(receiver, bounds.radius_front_m, 10, start=150))


def test_unit_an_inconsistent_frame_restarts_the_run(check):
    from hil.nodes.plausibility import REQUALIFY_FRAMES

    plausibility, bounds = check
    receiver = _Receiver(plausibility)
    assert all(_braking(receiver, bounds.radius_front_m, 100, speed_at=lambda t: 23.0 - 9.0 * t))
    # the genuine speed, but its 6th frame 1 m/s low: a jump from the 5th, so a new run starts with it, and the
    # 7th frame (1 m/s up from it) starts another: the run of 8 consistent frames begins with the 7th
    verdicts = _braking(receiver, bounds.radius_front_m, 20, start=100,
                        forged=lambda k: 20.0 - 9.0 * k * PERIOD - 1.0 if k == 105 else None)
    assert verdicts.index(True) == 6 + REQUALIFY_FRAMES - 1
    assert plausibility.requalified == {"REF_VehicleMotion": 1}


def test_unit_random_speeds_with_valid_counters_never_form_a_run(check):
    import numpy as np

    plausibility, bounds = check
    receiver = _Receiver(plausibility)
    assert all(_braking(receiver, bounds.radius_front_m, 50))
    # fuzzed vehicle-speed frames that passed the CRC and the counter check: random values over the DBC range,
    # the genuine sender silent (the input stale), the wheel speeds genuine
    draws = iter(np.random.default_rng(7).uniform(0.0, bounds.top_speed_mps, 2000))
    _braking(receiver, bounds.radius_front_m, 2000, start=50, forged=lambda k: float(next(draws)))
    assert plausibility.rejected["vehicle_speed_rate"] > 1000 and plausibility.requalified == {}


def _axle_speeds(time_s, front, rear, counter):
    return DecodedFrame("WSS_WheelSpeeds", 0, {"WheelSpeedFront": front, "WheelSpeedRear": rear}, counter, time_s, 0, ())


def test_unit_a_refused_wheel_speed_is_noted_per_wheel(check):
    """The ECU's estimators leave out a wheel whose sensor broke its rate bound (hil.nodes.ecu_side): the time of
    the refusal is noted for that wheel alone, and only for a frame refused, not for one accepted."""
    plausibility, bounds = check
    per_cycle = bounds.wheel_accel_front_radps2 * PERIOD
    first = _axle_speeds(1.0, 40.0, 40.0, 3)
    assert plausibility(_axle_speeds(1.002, 40.0 + 0.9 * per_cycle, 40.0, 4), first, {}.get)
    assert plausibility.wheel_refused_s == {}
    assert not plausibility(_axle_speeds(1.002, 40.0 + 3.0 * per_cycle, 40.0, 4), first, {}.get)
    assert plausibility.wheel_refused_s == {"wheel_speed_front_radps": 1.002}
    assert not plausibility(_axle_speeds(1.004, 40.0 + 3.0 * per_cycle, 40.0 - 3.0 * per_cycle, 4), first, {}.get)
    assert plausibility.wheel_refused_s == {"wheel_speed_front_radps": 1.004, "wheel_speed_rear_radps": 1.004}
    assert plausibility.rejected == {"wheel_speed_rate": 2}


@pytest.fixture
def noisy():
    """The ECU's check with the packaged sensor noise (controller/brake_ecu.toml [sensor_noise])."""
    setup = RunConfig("emergency").load()
    bounds = PlausibilityBounds.from_vehicle(setup.controller.model, setup.db)
    return InputPlausibility(bounds, setup.db, noise=setup.controller.sensor_noise), bounds


def _held_wheels(plausibility, front, rear, speed, frames, decel_mps2=9.0):
    """``frames`` wheel-speed frames 2 ms apart with one raw value each, against a reference speed ``speed`` [m/s]
    that falls at ``decel_mps2`` (a stop); which frames the check accepted."""
    accepted, previous = [], None
    for k in range(frames):
        motion = _motion(1.0 + 0.002 * k, speed - decel_mps2 * 0.002 * k, (3 + k) % 16)
        frame = _axle_speeds(1.0 + 0.002 * k, front, rear, (3 + k) % 16)
        ok = plausibility(frame, previous, {"REF_VehicleMotion": motion}.get)
        accepted.append(ok)
        previous = frame if ok else previous
    return accepted


def test_unit_a_braked_wheel_stuck_is_refused_from_the_fifth_frame_of_one_raw_value(noisy):
    """A front wheel at 20 % slip of 25 m/s (sigma 0.05 x 5 m/s / r = 0.7 rad/s: 5 frames), held: refused from the
    5th frame on, as long as it is held; the rear wheel rolling freely (slip ~0, no noise) repeats unchecked."""
    plausibility, bounds = noisy
    speed = 25.0
    front, rear = 0.8 * speed / bounds.radius_front_m, speed / bounds.radius_rear_m
    front, rear = round(front / bounds.wheel_lsb_radps) * bounds.wheel_lsb_radps, \
        round(rear / bounds.wheel_lsb_radps) * bounds.wheel_lsb_radps
    accepted = _held_wheels(plausibility, front, rear, speed, 8)
    assert accepted == [True] * 4 + [False] * 4
    assert plausibility.rejected == {"wheel_speed_stuck": 4}
    assert plausibility.stuck["wheel_speed_front_radps"].stuck_at_s == pytest.approx(1.008)
    assert plausibility.stuck["wheel_speed_rear_radps"].stuck_at_s is None
    # the first frame with another value is accepted again (checked as usual)
    moved = _axle_speeds(1.016, front - bounds.wheel_lsb_radps, rear, 11)
    assert plausibility(moved, _axle_speeds(1.006, front, rear, 6), {"REF_VehicleMotion": _motion(1.016, 24.9, 11)}.get)


def test_unit_a_wheel_rolling_freely_and_a_sensor_without_noise_are_never_checked(check, noisy):
    plausibility, bounds = noisy
    speed = 25.0
    rolling = round(speed / bounds.radius_front_m / bounds.wheel_lsb_radps) * bounds.wheel_lsb_radps
    assert all(_held_wheels(plausibility, rolling, rolling, speed, 40, 1.0))   # coasting: within V's margins
    # an ECU whose rolling radius is 5 % off (--mismatch rw=+5%) sees a free-rolling wheel 5 % fast: the tolerance
    fast = round(1.05 * rolling / bounds.wheel_lsb_radps) * bounds.wheel_lsb_radps
    assert all(_held_wheels(plausibility, fast, fast, speed, 40, 1.0))
    # a frozen scene (the speed held too: a held stimulus, hil conformance's) says nothing of the slip
    braked = round(0.8 * speed / bounds.radius_front_m / bounds.wheel_lsb_radps) * bounds.wheel_lsb_radps
    assert all(_held_wheels(plausibility, braked, braked, speed, 40, 0.0))
    assert plausibility.rejected == {}
    quiet, bounds = check                                                   # no noise figure (--no-noise): off
    braked = round(0.8 * speed / bounds.radius_front_m / bounds.wheel_lsb_radps) * bounds.wheel_lsb_radps
    assert all(_held_wheels(quiet, braked, braked, speed, 40)) and quiet.rejected == {} and quiet.stuck == {}
    assert RunConfig("emergency", noise=False).load_controller().sensor_noise.wheel_slip_noise_relative == 0.0


def test_unit_the_reference_speed_is_checked_only_with_a_noise_figure():
    """The packaged reference speed sensor is noise-free (no check); with a sigma the ECU knows, its repeats are."""
    import dataclasses

    from controller.params import SensorNoiseParams
    from controller.stuck_signal import stuck_frames

    setup = RunConfig("emergency").load()
    bounds = PlausibilityBounds.from_vehicle(setup.controller.model, setup.db)
    assert "vehicle_speed_mps" not in InputPlausibility(bounds, setup.db, noise=setup.controller.sensor_noise).stuck
    noise = dataclasses.replace(setup.controller.sensor_noise, vehicle_speed_noise_mps=0.05)
    plausibility = InputPlausibility(bounds, setup.db, noise=noise)
    assert stuck_frames(0.05, bounds.speed_lsb_mps) == 5                 # sigma 50 LSB: as the accelerometer
    previous, accepted = None, []
    for k in range(6):
        frame = _motion(1.0 + 0.01 * k, 20.0, 3 + k)
        ok = plausibility(frame, previous, {}.get)
        accepted.append(ok)
        previous = frame if ok else previous
    assert accepted == [True] * 4 + [False] * 2 and plausibility.rejected == {"vehicle_speed_stuck": 2}
    standstill, previous = InputPlausibility(bounds, setup.db, noise=noise), None    # 0 is the DBC's end: clamped
    for k in range(20):
        frame = _motion(2.0 + 0.01 * k, 0.0, k % 16)
        assert standstill(frame, previous, {}.get)
        previous = frame
    assert SensorNoiseParams() == SensorNoiseParams(0.0, 0.0, 0.0)      # no figures: every check off


def _motor_speeds(time_s, front_wheel, rear_wheel, counter, bounds):
    """An MCU_MotorSpeeds frame whose motors turn the wheels at ``front_wheel``/``rear_wheel`` [rad/s]."""
    return DecodedFrame("MCU_MotorSpeeds", 0, {"MotorSpeedFront": front_wheel * bounds.gear_ratio_front,
                                               "MotorSpeedRear": rear_wheel * bounds.gear_ratio_rear},
                        counter, time_s, 0, ())


def _stuck_front(plausibility, bounds, motor_age_s=0.0, frames=8):
    """The front wheel at 20 % slip of 25 m/s held for ``frames`` frames (found stuck at the 5th) while the car and
    the front motor go on: the motor frame ``motor_age_s`` old. The verdicts and the last accepted frame."""
    speed = 25.0
    front = round(0.8 * speed / bounds.radius_front_m / bounds.wheel_lsb_radps) * bounds.wheel_lsb_radps
    rear = round(speed / bounds.radius_rear_m / bounds.wheel_lsb_radps) * bounds.wheel_lsb_radps
    accepted, previous, latest = [], None, {}
    for k in range(frames):
        t = 1.0 + 0.002 * k
        latest["REF_VehicleMotion"] = _motion(t, speed - 9.0 * 0.002 * k, (3 + k) % 16)
        latest["MCU_MotorSpeeds"] = _motor_speeds(t - motor_age_s, front - 0.5 * k, rear, k % 16, bounds)
        frame = _axle_speeds(t, front, rear, (3 + k) % 16)
        ok = plausibility(frame, previous, latest.get)
        accepted.append(ok)
        previous = frame if ok else previous
    return accepted, previous, latest, front, rear


def test_unit_a_stuck_wheel_is_read_from_its_motor_the_frame_accepted(noisy):
    """Substitution: from the 5th frame of one raw value the front wheel is read from the front motor's speed over
    the gear ratio (the latest MCU_MotorSpeeds frame); the frame is accepted (the rear wheel's reading stays in use),
    nothing is refused, and the rear wheel, rolling freely, is never substituted."""
    plausibility, bounds = noisy
    accepted, _previous, latest, front, _rear = _stuck_front(plausibility, bounds)
    assert accepted == [True] * 8
    assert plausibility.rejected == {}
    assert plausibility.substitutions == {"wheel_speed_front_radps": 4}
    motor = latest["MCU_MotorSpeeds"].signals["MotorSpeedFront"]
    assert plausibility.substituted == {"wheel_speed_front_radps": motor / bounds.gear_ratio_front}
    assert plausibility.substituted["wheel_speed_front_radps"] == pytest.approx(front - 3.5)


@pytest.mark.parametrize("age_cycles, substituted", [(3.0 - 1e-6, True), (3.0 + 1e-6, False)])
def test_unit_a_stuck_wheel_without_a_fresh_motor_speed_is_refused_as_before(noisy, age_cycles, substituted):
    """No substitute where the motor speed is stale (older than the receiver's 3-cycle timeout of its 10 ms frame,
    swept at +-eps): the wheel-speed frame is refused as without substitution (its input goes stale: safe state)."""
    plausibility, bounds = noisy
    accepted, *_ = _stuck_front(plausibility, bounds, motor_age_s=age_cycles * 0.010)
    if substituted:
        assert accepted == [True] * 8 and plausibility.rejected == {}
    else:
        assert accepted == [True] * 4 + [False] * 4 and plausibility.rejected == {"wheel_speed_stuck": 4}
        assert plausibility.substituted == {} and plausibility.substitutions == {}


@pytest.mark.parametrize("step_eps, healed", [(-1e-6, True), (1e-6, False)])
def test_unit_a_substituted_wheel_is_its_own_reading_again_once_within_the_rate_bound_of_its_substitute(
        noisy, step_eps, healed):
    """While substituted, the substitute is the wheel's rate reference: a new reading within the one-cycle bound of
    it (the free-rolling substitute: no noise term; bound = accel T + 2 LSB, swept at +-eps) is the sensor's own
    again; one beyond it (an offset, a dropout) stays substituted, with the frame accepted."""
    plausibility, bounds = noisy
    _accepted, previous, latest, _front, rear = _stuck_front(plausibility, bounds)
    substitute = plausibility.substituted["wheel_speed_front_radps"]
    t = previous.time_s + 0.002
    # the car at the substitute's tread speed: the substitute's slip is 0, so the bound has no noise term
    latest["REF_VehicleMotion"] = _motion(t, substitute * bounds.radius_front_m, 0)
    bound = bounds.wheel_accel_front_radps2 * 0.002 + 2 * bounds.wheel_lsb_radps
    frame = _axle_speeds(t, substitute + bound + step_eps, rear, (previous.counter + 1) % 16)
    assert plausibility(frame, previous, latest.get)
    assert plausibility.rejected == {}
    assert plausibility.substituted == ({} if healed else {"wheel_speed_front_radps": substitute})
