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


def _faulted_stop(plausibility, bounds, front=None, rear=None, frames=60, motor_age_s=0.0, motor_offset=0.0):
    """A stop at 9 m/s^2 from 25 m/s, both wheels at 10 % braking slip: REF_VehicleMotion and WSS_WheelSpeeds every
    2 ms, MCU_MotorSpeeds every 10 ms (its motors turning the true wheels, ``motor_offset`` [rad/s of wheel] off,
    the frame ``motor_age_s`` older). ``front``/``rear``: ``fault(k, true_omega) -> reading`` of that wheel in frame
    k (None: the genuine reading). Per frame (accepted, the substituted wheels then, the true front wheel)."""
    radius_f, radius_r = bounds.radius_front_m, bounds.radius_rear_m
    out, previous, latest = [], None, {}
    for k in range(frames):
        t = 1.0 + PERIOD * k
        speed = 25.0 - 9.0 * PERIOD * k
        true_f, true_r = 0.9 * speed / radius_f, 0.9 * speed / radius_r
        latest["REF_VehicleMotion"] = _motion(t, speed, k % 16)
        if k % 5 == 0:
            t_m = t - motor_age_s
            speed_m = 25.0 - 9.0 * (t_m - 1.0)
            latest["MCU_MotorSpeeds"] = _motor_speeds(t_m, 0.9 * speed_m / radius_f + motor_offset,
                                                      0.9 * speed_m / radius_r, (k // 5) % 16, bounds)
        frame = _axle_speeds(t, true_f if front is None else front(k, true_f),
                             true_r if rear is None else rear(k, true_r), k % 16)
        ok = plausibility(frame, previous, latest.get)
        previous = frame if ok else previous
        out.append((ok, dict(plausibility.substituted), true_f))
    return out


FRONT = "wheel_speed_front_radps"


@pytest.mark.parametrize("fault", [
    lambda k, omega: omega + 20.0 if 20 <= k < 40 else omega,                   # an offset step, 20 rad/s
    lambda k, omega: 0.0 if 20 <= k < 40 else omega,                            # a dropout to 0
    lambda k, omega: omega + (15.0, -13.0, 18.0, -16.0)[k % 4] if 20 <= k < 40 else omega,   # a noise burst
    lambda k, omega: 0.5 * omega if 20 <= k < 40 else omega,                    # a scale jump
], ids=["offset", "dropout", "noise", "scale"])
def test_unit_one_wheel_beyond_its_rate_bound_is_read_from_its_motor_and_its_own_again_after(check, fault):
    """Substitution for a rate breach: frames 20-39 of the front wheel beyond its one-cycle bound (9.1 rad/s) from
    its reference; the front motor speed (10 ms frames) is at hand and agrees with the reference, so each frame is
    accepted with the front wheel read from its motor (what the ECU's FaultFlags InputOutOfRange reads) and the
    rear's own reading; the rate bound of the front wheel measured from its substitute, the first genuine reading
    (frame 40) is the sensor's own again. Nothing is refused or requalified; every substituted frame counts as
    rate-caused, and the front wheel's first own reading again counts as refused for the ECU's estimators
    (hil.nodes.ecu_side: while substituted they read the motor speed)."""
    plausibility, bounds = check
    out = _faulted_stop(plausibility, bounds, front=fault)
    assert all(ok for ok, _substituted, _true in out)
    for k, (_ok, substituted, true_front) in enumerate(out):
        if 20 <= k < 40:     # every faulty reading is 13 rad/s or more off: beyond the bound (11 rad/s here)
            assert list(substituted) == [FRONT]                        # the rear wheel's own reading in use
            # the latest motor frame's speed (up to 8 ms older: the car slowed 0.2 rad/s of wheel since)
            assert substituted[FRONT] == pytest.approx(true_front, abs=0.25)
        else:
            assert substituted == {}
    assert plausibility.rejected == {} and plausibility.requalified == {}
    assert plausibility.substitutions == {FRONT: 20}
    assert plausibility.rate_substitutions == plausibility.substitutions
    # the first own reading again: the estimators leave it out for a while (a burst's tail within the bound)
    assert plausibility.wheel_refused_s == {FRONT: pytest.approx(1.0 + 40 * PERIOD)}


def test_unit_a_dropout_held_is_found_stuck_and_counted_as_such(noisy):
    """With the packaged sensor noise the held reading of 0 is also found stuck (controller.stuck_signal): the wheel
    stays substituted, the frames from then on count as stuck-caused, the first ones as rate-caused."""
    plausibility, bounds = noisy
    out = _faulted_stop(plausibility, bounds, front=lambda k, omega: 0.0 if 20 <= k < 40 else omega)
    assert all(ok for ok, _s, _t in out) and plausibility.rejected == {}
    assert [bool(s) for _ok, s, _t in out] == [20 <= k < 40 for k in range(60)]
    assert plausibility.substitutions == {FRONT: 20}
    assert 1 <= plausibility.rate_substitutions[FRONT] < 20
    assert plausibility.stuck[FRONT].stuck_at_s is not None


def test_unit_a_persistent_offset_stays_substituted_and_never_requalifies(check):
    """The motor speed at hand is the reference while substituted: a permanent 20 rad/s offset is beyond the bound
    from it in every frame, so the wheel stays read from its motor for as long as it lasts (a run of consistent
    offset readings is no requalification: those frames are accepted, not refused)."""
    plausibility, bounds = check
    out = _faulted_stop(plausibility, bounds, front=lambda k, omega: omega + 20.0 if k >= 10 else omega, frames=200)
    assert all(ok for ok, _s, _t in out)
    assert all(list(s) == [FRONT] for _ok, s, _t in out[10:])
    assert plausibility.requalified == {} and plausibility.rate_substitutions == {FRONT: 190}
    assert plausibility.wheel_refused_s == {}        # the estimators read the motor speed all along


def test_unit_both_wheels_beyond_their_rate_bounds_are_refused_as_before(check):
    plausibility, bounds = check
    step = lambda k, omega: omega + 20.0 if k == 20 else omega   # noqa: E731
    out = _faulted_stop(plausibility, bounds, front=step, rear=step, frames=22)
    assert [ok for ok, _s, _t in out] == [k != 20 for k in range(22)]
    assert plausibility.rejected == {"wheel_speed_rate": 1} and plausibility.substitutions == {}
    assert set(plausibility.wheel_refused_s) == {FRONT, "wheel_speed_rear_radps"}


@pytest.mark.parametrize("age_cycles, substituted", [(3.0 - 1e-6, True), (3.0 + 1e-6, False)])
def test_unit_a_wheel_beyond_its_bound_without_a_fresh_motor_speed_is_refused_as_before(check, age_cycles,
                                                                                       substituted):
    """The motor frame older than the receiver's 3-cycle timeout of its 10 ms frame (swept at +-eps): no substitute,
    the frame is refused (the input goes stale: the safe state), as without substitution."""
    plausibility, bounds = check
    age = age_cycles * 0.010 - 4 * PERIOD     # the motor frame (k = 20) at the offset's frame (k = 24): 8 ms more
    out = _faulted_stop(plausibility, bounds, front=lambda k, omega: omega + 20.0 if k == 24 else omega, frames=26,
                        motor_age_s=age)
    assert out[24][0] is substituted and out[25][0]
    assert plausibility.rejected == ({} if substituted else {"wheel_speed_rate": 1})
    assert plausibility.substitutions == ({FRONT: 1} if substituted else {})


@pytest.mark.parametrize("eps, substituted", [(-1e-6, True), (1e-6, False)])
def test_unit_a_motor_speed_agreeing_with_neither_reading_is_no_substitute(check, eps, substituted):
    """Which is wrong, the new reading or the reference? The motor speed stands in only where it agrees with the
    wheel's reference or with its new reading, each within the rate bound over the two samples' interval (the
    wheel's cycle plus the motor frame's age; here a fresh motor frame) and the motor's LSB at the wheel; one that
    agrees with neither is implausible against its own wheel: refused as without substitution. Swept at +-eps: a
    dropout (the new reading 0, far from both) and a motor speed off by the bound from the reference."""
    plausibility, bounds = check
    reference = 0.9 * (25.0 - 9.0 * PERIOD * 24) / bounds.radius_front_m      # the reference frame's (k = 24)
    # the noise term at the reference's slip against the latest vehicle speed (k = 25's)
    bound = plausibility._wheel_step(reference, bounds.wheel_accel_front_radps2, bounds.radius_front_m, PERIOD,
                                     25.0 - 9.0 * PERIOD * 25) + bounds.motor_lsb_radps / bounds.gear_ratio_front
    decel = 0.9 * 9.0 * PERIOD / bounds.radius_front_m     # the true wheel's fall from k = 24 to 25
    out = _faulted_stop(plausibility, bounds, front=lambda k, omega: 0.0 if k == 25 else omega, frames=26,
                        motor_offset=bound + decel + eps)
    assert all(ok for ok, _s, _t in out[:25]) and out[25][0] is substituted
    assert plausibility.rejected == ({} if substituted else {"wheel_speed_rate": 1})
    assert bound > 10.0                                    # 4540 rad/s^2 x 2 ms + 6 sigma of the slip noise


def test_unit_the_fast_frame_with_its_own_motor_speed_implausible_is_refused():
    """The FD profile's fast frame carries the motor speeds (no age): the substitute is the frame's own, and only
    while that itself passes the motor-speed rate bound."""
    from hil.wire.dbc import default_dbc_path

    setup = RunConfig("emergency", dbc_file=str(default_dbc_path().with_name("brake_hil_fd.dbc"))).load()
    bounds = PlausibilityBounds.from_vehicle(setup.controller.model, setup.db)

    def fast(k, front_reading, motor_jump=0.0):
        speed = 25.0 - 9.0 * 0.001 * k
        front, rear = 0.9 * speed / bounds.radius_front_m, 0.9 * speed / bounds.radius_rear_m
        signals = {"WheelSpeedFront": front_reading(front), "WheelSpeedRear": rear, "VehicleSpeed": speed,
                   "VehicleAccel": -9.0, "MotorSpeedFront": front * bounds.gear_ratio_front + motor_jump,
                   "MotorSpeedRear": rear * bounds.gear_ratio_rear}
        return DecodedFrame("SNS_ChassisFast", 0, signals, k % 16, 1.0 + 0.001 * k, 0, ())

    for jump, accepted in ((0.0, True), (200.0, False)):
        plausibility = InputPlausibility(bounds, setup.db)
        previous = fast(0, lambda omega: omega)
        assert plausibility(previous, None, {}.get)
        frame = fast(1, lambda omega: omega + 20.0, jump)
        assert plausibility(frame, previous, {}.get) is accepted
        assert plausibility.substituted == ({"wheel_speed_front_radps": frame.signals["MotorSpeedFront"]
                                             / bounds.gear_ratio_front} if accepted else {})


@pytest.mark.parametrize("dbc", ["classical", "fd"])
def test_unit_the_check_built_for_a_controller_is_the_ecus(dbc):
    """``InputPlausibility.for_controller`` is how the ECU builds its check (and a benchmark replays it): its
    sensors' noise arms the stuck checks, its vehicle model the BMS checks, and an estimating ECU reads no
    reference speed."""
    from pathlib import Path

    from hil.wire.dbc import default_dbc_path

    path = Path(default_dbc_path())
    setup = RunConfig("emergency", dbc_file=str(path if dbc == "classical" else path.with_name("brake_hil_fd.dbc"))
                      ).load()
    _plant, ecu = build_cores(setup, exact=False)
    built = InputPlausibility.for_controller(setup.controller, setup.db)
    assert sorted(built.stuck) == sorted(ecu.plausibility.stuck) and built.stuck
    assert built.pack is not None and sorted(built._pack_checks) == sorted(ecu.plausibility._pack_checks)
    assert built._fields == ecu.plausibility._fields
    assert built._speed_message is not None
    estimating = RunConfig("emergency", estimation=True).load()
    assert InputPlausibility.for_controller(estimating.controller, estimating.db)._speed_message is None
