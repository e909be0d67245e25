"""The ECU's vehicle-speed estimator (controller/estimation.py), on its own and against the plant."""
from __future__ import annotations

import dataclasses
import math

import pytest

from controller.estimation import (GUARD_TICKS, PROBE_IDLE, PROBE_MEASURE, PROBE_RELEASE, SpeedEstimate,
                                   estimate_speed, free_wheel_slip, predict_speed)
from controller.params import load_controller
from plant.equations import axle_loads_n
from plant.params import load_vehicle
from plant.vehicle import PlantInputs, PlantState, VehicleModel

PERIOD_S = 0.002
CONTROLLER = load_controller(PERIOD_S, "dry")
ESTIMATOR = CONTROLLER.estimator
VEHICLE = load_vehicle()
RADIUS = VEHICLE.rear_wheel.loaded_radius_m
GEAR = VEHICLE.rear_motor.gear_ratio


def _tick(state, speed, slip_front, slip_rear, accel, *, braking=True, free=False, surface="dry", **qualified):
    wheel_f = speed * (1.0 + slip_front) / RADIUS
    wheel_r = speed * (1.0 + slip_rear) / RADIUS
    return estimate_speed(state, wheel_front_radps=wheel_f, wheel_rear_radps=wheel_r, motor_front_radps=wheel_f * GEAR,
                          motor_rear_radps=wheel_r * GEAR, accel_mps2=accel, braking=braking, free_rolling=free,
                          model=VEHICLE, surface=VEHICLE.surface(surface), params=ESTIMATOR, period_s=PERIOD_S,
                          **qualified)


def test_first_estimate_is_the_fastest_wheel_then_the_accelerometer_is_integrated():
    # the first sample of a stop: the brakes have not acted yet (a first deceleration is a braked start, below)
    state = _tick(SpeedEstimate(), 25.0, 0.0, -0.01, -0.1)
    assert state.speed_mps == pytest.approx(25.0)
    assert state.speed_sigma_mps == pytest.approx(ESTIMATOR.initial_speed_sigma_mps)
    # both wheels slip 10 %: no wheel measures V, the filter integrates a_meas - b (b = 0 so far)
    state = _tick(state, 24.99, -0.1, -0.1, -5.0)
    assert state.speed_mps == pytest.approx(25.0 - 5.0 * PERIOD_S)
    assert state.phase == PROBE_IDLE


def test_a_filter_started_while_braking_releases_the_rear_and_seeds_from_the_wheel_rolling_along():
    """An ECU restarted mid-stop: both wheels 16 % slow (dry's lambda_opt), the car at -9.5 m/s^2. The fastest wheel
    is only a lower bound: the estimate starts there, unqualified (sigma_V the slip band), with the rear axle
    released; as the rear wheel spins up V rises with it and the offset learns nothing from the rise; once the
    wheel rolls along its measurements seed V (within 0.5 %) and the filter runs on qualified. Before, the first
    estimate was the slow wheel with a free wheel's 2 cm/s sigma, and the stop took 28 x ideal."""
    decel, speed = -9.5, 17.0
    state = _tick(SpeedEstimate(), speed, -0.16, -0.17, decel)
    assert state.speed_mps == pytest.approx(speed * 0.84)
    assert not state.qualified and state.releases_rear
    assert state.speed_sigma_mps > 0.1 * state.speed_mps
    for k in range(1, 80):
        speed += decel * PERIOD_S
        rear_slip = -0.17 * max(0.0, 1.0 - k / 15)           # spun up to the car in 30 ms
        state = _tick(state, speed, -0.16, rear_slip, -6.0 if k < 15 else decel)
        assert state.bias_mps2 == 0.0 or state.qualified
        if state.qualified:
            break
    assert state.qualified and state.phase == PROBE_IDLE and 15 < k < 60
    assert state.speed_mps == pytest.approx(speed, rel=0.005)
    assert state.speed_sigma_mps < 0.05
    assert state.bias_mps2 == 0.0


def _measuring(speed, rear_offset_mps, front_slip=-0.16):
    """A qualified filter at ``speed`` (sigma_V 5 cm/s) one tick into a release's measurement; the rear wheel rolls
    along with the car (its free-rolling slip) but its sensor reads ``rear_offset_mps`` high."""
    state = _tick(SpeedEstimate(), speed, 0.0, 0.0, 0.0, braking=False, free=True)
    state = dataclasses.replace(state, p_vv=0.05 ** 2, p_vb=0.0, p_bb=0.03 ** 2, phase=PROBE_MEASURE)
    decel = -6.0
    rear_slip = free_wheel_slip(speed, speed / RADIUS, decel, axle_loads_n(decel, VEHICLE.body)[1], "rear",
                                VEHICLE, VEHICLE.surface("dry"))
    wheel_r = speed * (1.0 + rear_slip) / RADIUS        # the motor speed carries no offset (another sensor)
    return estimate_speed(state, wheel_front_radps=speed * (1.0 + front_slip) / RADIUS,
                          wheel_rear_radps=wheel_r + rear_offset_mps / RADIUS, motor_front_radps=speed / RADIUS * GEAR,
                          motor_rear_radps=wheel_r * GEAR, accel_mps2=decel, braking=True, free_rolling=False,
                          model=VEHICLE, surface=VEHICLE.surface("dry"), params=ESTIMATOR, period_s=PERIOD_S)


def test_a_released_rear_wheel_reading_high_is_an_outlier_and_latches_the_rear_onto_its_motor_speed():
    """A persistent rear wheel-speed offset inside every plausibility bound (+3 rad/s, ~1 m/s): the released wheel
    reads far ahead of a filter sure of V while the braked front wheel does not: no measurement (V and the offset
    keep what they had; before, V jumped by the offset and the accelerometer offset by -0.9 m/s^2, and the dry stop
    did not stop), and the ECU is told to take the rear wheel's speed from its motor from now on. Within the gate,
    or with the front wheel ahead too (the estimate low, not the sensor high), the wheel is a measurement."""
    high = _measuring(12.0, 1.0)
    assert high.rear_from_motor and high.phase == PROBE_IDLE
    assert high.speed_mps == pytest.approx(12.0 - 6.0 * PERIOD_S, abs=1e-6) and high.bias_mps2 == 0.0
    near = _measuring(12.0, 0.1)
    assert not near.rear_from_motor and near.speed_mps > 12.0 - 6.0 * PERIOD_S + 0.05
    both = _measuring(12.0, 1.0, front_slip=0.09)          # the front wheel 1.1 m/s ahead as well
    assert not both.rear_from_motor and both.speed_mps > 12.5


def _measuring_with_accel(accel_error_mps2, speed=20.0, estimate_high_mps=0.3, decel=-6.0, wheel_spin_up_mps2=0.0,
                          seen=GUARD_TICKS - 1):
    """A qualified filter that has learned the accelerometer's offset (0.1 m/s^2, sigma 3 cm/s^2), in a release's
    measurement: the rear wheel rolls along with the car (decelerating at ``decel``, its tread
    ``wheel_spin_up_mps2`` faster over the derivative's window), the estimate ``estimate_high_mps`` above the car,
    and the accelerometer reads the car's deceleration + 0.1 + ``accel_error_mps2``; the guard has seen ``seen``
    ticks of this release's measurement like this one."""
    slip = free_wheel_slip(speed, speed / RADIUS, decel, axle_loads_n(decel, VEHICLE.body)[1], "rear",
                           VEHICLE, VEHICLE.surface("dry"))
    tread = speed * (1.0 + slip)
    history = tuple(tread - (decel + wheel_spin_up_mps2) * PERIOD_S * k for k in range(10, 0, -1))
    state = SpeedEstimate(speed + estimate_high_mps, 0.1, 0.05 ** 2, 0.0, 0.03 ** 2, PROBE_MEASURE, 1,
                          rear_history_mps=history, probes=1, spun_up=True,
                          guard_sum_mps2=seen * (accel_error_mps2 - wheel_spin_up_mps2), guard_ticks=seen)
    return estimate_speed(state, wheel_front_radps=speed * 0.9 / RADIUS, wheel_rear_radps=tread / RADIUS,
                          motor_front_radps=speed * 0.9 / RADIUS * GEAR, motor_rear_radps=tread / RADIUS * GEAR,
                          accel_mps2=decel + 0.1 + accel_error_mps2, braking=True, free_rolling=False, model=VEHICLE,
                          surface=VEHICLE.surface("dry"), params=ESTIMATOR, period_s=PERIOD_S)


def test_an_accelerometer_reading_a_smaller_deceleration_than_the_free_wheel_is_re_seeded_from_it():
    """The accelerometer guard: in a release's measurement the accelerometer, less its learned offset, reads 0.5
    m/s^2 less deceleration than the freely rolling rear wheel's motor-speed derivative (r*omega' = V'): its offset
    changed, so on the GUARD_TICKS-th such tick V restarts on the wheel and the offset is re-seeded from the mean
    difference (0.6 m/s^2). Before, the estimate 0.3 m/s high refused the wheel for one still recovering. Within the
    bound (3 sigma of the noise + one motor-speed LSB over 20 ms: 0.23 m/s^2), with the wheel still spinning up,
    or on fewer ticks (a noisy accelerometer sample), nothing is re-seeded."""
    tripped = _measuring_with_accel(0.5)
    assert tripped.bias_mps2 == pytest.approx(0.6, abs=0.09)
    assert tripped.speed_mps == pytest.approx(20.0, abs=0.02)
    assert tripped.phase == PROBE_MEASURE
    for quiet in (_measuring_with_accel(0.15), _measuring_with_accel(0.5, wheel_spin_up_mps2=1.0),
                  _measuring_with_accel(0.5, seen=GUARD_TICKS - 2)):
        assert quiet.bias_mps2 == pytest.approx(0.1, abs=1e-3)
        assert quiet.speed_mps > 20.2               # the gate: the wheel below V is taken for one still recovering


def test_a_braked_wheel_bounds_the_estimate_from_below():
    state = _tick(SpeedEstimate(), 20.0, 0.0, 0.0, 0.0)
    for _ in range(50):
        state = _tick(state, 20.0, -0.05, -0.05, -30.0)   # an accelerometer reading far too negative
    # the accelerometer alone would say 20 - 50 * 0.06 = 17 m/s; the wheels at 19 m/s hold it up (a one-sided
    # measurement, so the offset learns the error: it moves towards the -30 m/s^2 reading)
    assert 19.0 - 0.6 < state.speed_mps < 19.0
    assert state.bias_mps2 < -1.0


def _braking_at(speed, accel=-9.0):
    """A filter in a stop at ``speed``, both wheels slipping 10 % (no wheel measures V)."""
    state = _tick(SpeedEstimate(), speed + 0.5, 0.0, 0.0, 0.0, braking=False, free=True)
    for k in range(25):
        state = _tick(state, speed + 0.5 + accel * PERIOD_S * (k + 1), -0.1, -0.1, accel)
    return state


def _predicted(state, accel):
    return state.speed_mps + PERIOD_S * (accel - state.bias_mps2)


def test_a_wheel_far_ahead_of_the_estimate_is_a_sensor_outlier_not_a_measurement():
    """A braked wheel never runs ahead of the car, but a wheel speed beyond the validation gate is a sensor
    reading high (a noise burst), not a drift of V: the estimate and the offset do not move. The same wheel
    inside the gate still bounds the estimate from below."""
    state = _braking_at(17.0)
    speed = state.speed_mps
    gate = 3.0 * math.sqrt(state.p_vv + ESTIMATOR.wheel_speed_noise_mps ** 2)
    assert gate < 0.2
    # a noise draw of +20 rad/s (7 m/s) on the front wheel: without the gate V took +1 m/s and the offset -1.4 m/s^2
    outlier = _tick(state, speed, 7.0 / speed, -0.1, -9.0)
    assert outlier.speed_mps == pytest.approx(_predicted(state, -9.0), abs=1e-12)
    assert outlier.bias_mps2 == state.bias_mps2
    # a wheel just ahead of the estimate, inside the gate: a one-sided measurement, V moves up towards it
    ahead = _tick(state, speed, 0.5 * gate / speed, -0.1, -9.0)
    assert _predicted(state, -9.0) < ahead.speed_mps < speed + 0.5 * gate


def test_a_wheel_the_plausibility_refused_lately_is_no_measurement():
    """``front_qualified=False`` (the ECU's plausibility refused the front wheel's sensor within wheel_requalify_s):
    neither its one-sided bound while braking nor its free-rolling speed is taken; the rear still is."""
    state = _braking_at(17.0)
    speed = state.speed_mps
    inside = 0.3 * math.sqrt(state.p_vv + ESTIMATOR.wheel_speed_noise_mps ** 2) / speed
    assert _tick(state, speed, inside, -0.1, -9.0).speed_mps > _predicted(state, -9.0)
    left_out = _tick(state, speed, inside, -0.1, -9.0, front_qualified=False)
    assert left_out.speed_mps == pytest.approx(_predicted(state, -9.0), abs=1e-12)
    assert _tick(state, speed, -0.1, inside, -9.0, front_qualified=False).speed_mps > _predicted(state, -9.0)
    # rolling freely, the front 2 % fast: left out, the estimate is the rear's (as if the front read the rear's speed)
    free = _tick(SpeedEstimate(), 20.0, 0.0, 0.0, 0.0, braking=False, free=True)
    both = _tick(free, 20.0, 0.0, 0.0, 0.0, braking=False, free=True)
    fast_front = _tick(free, 20.0, 0.02, 0.0, 0.0, braking=False, free=True)
    left_out = _tick(free, 20.0, 0.02, 0.0, 0.0, braking=False, free=True, front_qualified=False)
    assert fast_front.speed_mps > both.speed_mps + 0.05
    assert abs(left_out.speed_mps - both.speed_mps) < 0.01


def test_prediction_alone_integrates_the_accelerometer_and_a_release_starts_over():
    """The ECU's safe state (an input stale) steps the filter by predict_speed: V follows a_meas - b, sigma_V grows,
    no wheel is a measurement, and a release of the rear axle in progress starts over (the safe state braked the
    wheel: the spin-up seen so far no longer says it rolls freely), within the time it had."""
    state = dataclasses.replace(_braking_at(17.0), phase=PROBE_MEASURE, phase_ticks=2, probe_s=0.1, spun_up=True)
    after = predict_speed(state, accel_mps2=-9.0, params=ESTIMATOR, period_s=0.2)
    assert after.speed_mps == pytest.approx(state.speed_mps + 0.2 * (-9.0 - state.bias_mps2), abs=1e-12)
    assert after.speed_sigma_mps > state.speed_sigma_mps
    assert after.phase == PROBE_RELEASE and after.releases_rear and not after.spun_up
    assert after.probe_s == pytest.approx(0.3)      # its clock runs on: a release never outlasts probe_max_s
    assert after.bias_mps2 == state.bias_mps2 and after.rear_history_mps == ()
    idle = predict_speed(_braking_at(17.0), accel_mps2=-9.0, params=ESTIMATOR, period_s=0.2)
    assert idle.phase == PROBE_IDLE and idle.rear_history_mps == _braking_at(17.0).rear_history_mps
    # one step of n periods is the same prediction as n steps of one (the ECU's elapsed time after a freeze)
    stepped = state
    for _ in range(4):
        stepped = predict_speed(stepped, accel_mps2=-9.0, params=ESTIMATOR, period_s=0.05)
    assert stepped.speed_mps == pytest.approx(after.speed_mps, abs=1e-9)
    assert predict_speed(SpeedEstimate(), accel_mps2=-9.0, params=ESTIMATOR, period_s=0.2) == SpeedEstimate()


def test_a_released_rear_wheel_ahead_with_its_motor_agreeing_restarts_a_low_estimate():
    """The released rear wheel ahead of the estimate beyond the gate and the front not ahead: with the rear motor's
    speed agreeing (both sensors of the axle) the estimate is low and restarts on the wheel, the offset back at its
    prior, no outlier counted; with the motor disagreeing (the WSS reads high) it is an outlier, as before."""
    from controller.estimation import _motor_agrees

    assert _motor_agrees(20.0, 20.05, -9.0, VEHICLE, ESTIMATOR)
    assert not _motor_agrees(20.0, 21.0, -9.0, VEHICLE, ESTIMATOR)
    low = _measuring(20.0, 0.0)
    low = dataclasses.replace(low, speed_mps=19.0, phase=PROBE_MEASURE, phase_ticks=1)   # 1 m/s low, both rear sensors at 20
    after = _tick(low, 20.0, -0.16, 0.0, -9.0)
    assert after.rear_outliers == 0 and after.speed_mps == pytest.approx(20.0, abs=0.05)
    assert after.p_bb == pytest.approx(ESTIMATOR.bias_prior_mps2 ** 2)


def _release_with_a_wrong_estimate(error_mps: float, spins_up: bool = True):
    """A stop at -6 m/s^2 whose estimate is ``error_mps`` too high and sure of it (sigma_V 2 cm/s, the offset
    learned to 5 mm/s^2, so sigma_V grows by 5 mm/s a second): the first release (forced) runs its full
    probe_max_s because the freely rolling rear wheel fails the gate. The rear wheel rolls freely 40 ms into a
    release if ``spins_up``, else it keeps slipping 10 %."""
    decel, speed = -6.0, 22.0
    state = dataclasses.replace(_tick(SpeedEstimate(), speed, 0.0, 0.0, 0.0, braking=False, free=True),
                                speed_mps=speed + error_mps, p_vv=0.02 ** 2, p_vb=0.0, p_bb=0.005 ** 2)
    state = dataclasses.replace(state, phase=PROBE_RELEASE, probes=1)
    released_for = 0
    for _ in range(int(1.5 / PERIOD_S)):
        released_for = released_for + 1 if state.releases_rear else 0
        free = spins_up and released_for >= 20
        rear_slip = free_wheel_slip(speed, speed / RADIUS, decel, axle_loads_n(decel, VEHICLE.body)[1], "rear",
                                    VEHICLE, VEHICLE.surface("dry")) if free else -0.1
        # the rear motor speed spins up with the wheel (what the estimator's derivative sees)
        state = _tick(state, speed, -0.1, rear_slip, decel)
        speed += decel * PERIOD_S
        if state.phase == PROBE_IDLE:
            return state, speed
    raise AssertionError("the release did not end")


def test_a_release_that_times_out_on_a_freely_rolling_wheel_restarts_a_wrong_estimate():
    """The gate takes a released wheel below the estimate for one still recovering. If the wheel was seen spinning
    up and, after probe_max_s without torque, still fails it, the estimate is what is wrong: the filter restarts
    on the wheel (before, the 0.5 m/s error stayed, and every later release was refused the same way)."""
    state, speed = _release_with_a_wrong_estimate(0.5)
    assert state.probe_s > ESTIMATOR.probe_max_s - 2 * PERIOD_S           # refused to the end
    assert abs(state.speed_mps - speed) < 0.05
    assert state.p_bb >= ESTIMATOR.bias_prior_mps2 ** 2 * 0.99            # the offset is to be learned again
    # a wheel that never spun up (still slipping) is no evidence: the estimate keeps integrating the accelerometer
    stuck, speed = _release_with_a_wrong_estimate(0.5, spins_up=False)
    assert stuck.speed_mps - speed == pytest.approx(0.5, abs=1e-6)
    # nor is a release the safe state interrupted (the wheel was braked on the way): at its time-out no restart
    rolling = _tick(_tick(SpeedEstimate(), 20.0, 0.0, 0.0, 0.0, braking=False, free=True), 20.0, 0.0, 0.0, 0.0,
                    braking=False, free=True)
    late = dataclasses.replace(rolling, speed_mps=20.5, p_vv=0.02 ** 2, p_vb=0.0, p_bb=0.005 ** 2, phase=PROBE_RELEASE,
                               probe_s=ESTIMATOR.probe_max_s, spun_up=True)
    assert abs(_tick(late, 20.0, -0.1, 0.0, 0.0).speed_mps - 20.0) < 0.05
    interrupted = _tick(dataclasses.replace(late, interrupted=True), 20.0, -0.1, 0.0, 0.0)
    assert interrupted.phase == PROBE_IDLE and interrupted.speed_mps == pytest.approx(20.5, abs=1e-3)


def test_closed_loop_with_synthetic_releases_tracks_speed_and_learns_the_offset():
    """A stop at -6 m/s^2 from 25 m/s with a +0.15 m/s^2 accelerometer offset; the rear wheel rolls
    freely (after a 40 ms spin-up) whenever the estimator releases it, slips 10 % otherwise."""
    bias, decel = 0.15, -6.0
    speed, released_for = 25.0, 0
    state = _tick(SpeedEstimate(), speed, 0.0, 0.0, 0.0, braking=False, free=True)   # rolling before the stop
    worst = 0.0
    while speed > 5.0:
        released_for = released_for + 1 if state.releases_rear else 0
        rear_slip = -0.1 if released_for < 20 else free_wheel_slip(speed, speed / RADIUS, decel, axle_loads_n(
            decel, VEHICLE.body)[1], "rear", VEHICLE, VEHICLE.surface("dry"))
        state = _tick(state, speed, -0.1, rear_slip, decel + bias)
        speed += decel * PERIOD_S
        worst = max(worst, abs(state.speed_mps - speed) / speed)
    assert state.probes >= 2
    assert worst < 0.01
    assert state.bias_mps2 == pytest.approx(bias, abs=0.05)
    # without the releases the same offset drifts by bias * t = 0.5 m/s, 10 % at 5 m/s
    assert bias * (20.0 / 6.0) / 5.0 > 0.09


def test_a_wheel_that_does_not_resynchronise_is_not_believed_and_the_release_ends():
    """The released rear wheel keeps slipping 10 %: its speed fails the gate, V stays the integral of
    the accelerometer, and the release is abandoned after probe_max_s."""
    state = _tick(SpeedEstimate(), 25.0, 0.0, 0.0, 0.0)   # started before the brakes act (not a braked start)
    speed = 25.0
    phases = []
    for _ in range(int(2.0 / PERIOD_S)):
        speed -= 5.0 * PERIOD_S
        state = _tick(state, speed, -0.1, -0.1, -5.0)
        phases.append(state.phase)
    start = phases.index(PROBE_RELEASE)
    end = start + phases[start:].index(PROBE_IDLE)
    assert (end - start) * PERIOD_S == pytest.approx(ESTIMATOR.probe_max_s, abs=2 * PERIOD_S)
    assert state.speed_mps == pytest.approx(speed, abs=1e-9)   # the accelerometer alone (no offset here)
    assert state.bias_mps2 == 0.0


@pytest.mark.parametrize("surface", ["dry", "snow", "ice"])
def test_free_wheel_slip_matches_the_plant(surface):
    """A coasting car (no torque anywhere): the plant's settled wheel slip equals free_wheel_slip."""
    model = VehicleModel(VEHICLE, VEHICLE.surface(surface))
    state = PlantState(25.0, 25.0 / RADIUS, 25.0 / RADIUS, 0.0, 0.5)
    inputs = PlantInputs(0.0, 0.0, 0.0, 0.0)
    for _ in range(500):   # 1 s: many wheel time constants
        state = model.step(state, inputs, PERIOD_S)
    outputs = model.outputs(state, inputs)
    predicted = free_wheel_slip(state.speed_mps, state.omega_rear_radps, outputs.acceleration_mps2,
                                outputs.load_rear_n, "rear", VEHICLE, VEHICLE.surface(surface))
    assert predicted < 0.0
    assert predicted == pytest.approx(outputs.slip_rear, rel=0.05)


def test_free_wheel_slip_grows_as_the_road_gets_slippery():
    args = (25.0, 25.0 / RADIUS, -0.3, 12000.0, "rear", VEHICLE)
    dry, ice = (free_wheel_slip(*args, VEHICLE.surface(name)) for name in ("dry", "ice"))
    assert abs(ice) > 10 * abs(dry)
    assert 0.005 < abs(ice) < 0.03


def test_estimation_needs_the_estimation_section(tmp_path):
    text = (CONTROLLER_FILE := _controller_text())
    stripped = text.split("[estimation]")[0]
    path = tmp_path / "ecu.toml"
    path.write_text(stripped)
    params = load_controller(PERIOD_S, "dry", path)
    assert params.estimator is None and params.estimation is False
    with pytest.raises(ValueError, match=r"--estimation on: the controller file has no \[estimation\] section"):
        params.with_estimation(True)
    assert load_controller(PERIOD_S, "dry").with_estimation(True).estimation is True
    bad = CONTROLLER_FILE.replace("probe_rel_sigma = 0.004", "probe_rel_sigma = 0")
    path.write_text(bad)
    with pytest.raises(ValueError, match="estimation.probe_rel_sigma: must be positive"):
        load_controller(PERIOD_S, "dry", path)


def _controller_text() -> str:
    from controller.params import DEFAULT_CONTROLLER_FILE

    text = DEFAULT_CONTROLLER_FILE.read_text()
    assert "[estimation]" in text
    return text.replace('vehicle_file = "lyriq_awd.toml"', f'vehicle_file = "{_vehicle_path()}"')


def _vehicle_path() -> str:
    from plant.params import DEFAULT_VEHICLE_FILE

    return str(DEFAULT_VEHICLE_FILE)


def test_release_holds_the_rear_net_torque_at_zero():
    from controller.brake_controller import ControllerState, Measurements, Mode, step

    meas = Measurements(wheel_speed_front_radps=60.0, wheel_speed_rear_radps=60.0, vehicle_speed_mps=25.0,
                        vehicle_accel_mps2=-8.0, motor_speed_front_radps=660.0, motor_speed_rear_radps=660.0,
                        brake_pedal=1.0, accel_pedal=0.0, soc=0.5, battery_voltage_v=380.0, battery_current_a=0.0,
                        charge_current_limit_a=500.0, discharge_current_limit_a=1500.0)
    state = ControllerState(Mode.SMC_BRAKING)
    normal, _ = step(meas, state, CONTROLLER)
    released, _ = step(meas, state, CONTROLLER, release_rear=True)
    assert normal.net_torque_rear_nm < -500.0
    assert released.net_torque_rear_nm == 0.0
    assert released.motor_torque_rear_nm == 0.0 and released.friction_torque_rear_nm == 0.0
    assert dataclasses.replace(released, net_torque_rear_nm=normal.net_torque_rear_nm, motor_torque_rear_nm=normal.motor_torque_rear_nm,
                               friction_torque_rear_nm=normal.friction_torque_rear_nm) == normal
    assert math.isfinite(released.sliding_rear)


@pytest.mark.parametrize("profile", ["brake_hil.dbc", "brake_hil_fd.dbc"])
def test_the_guards_motor_speed_resolution_is_the_dbcs(profile):
    """The accelerometer guard's bound counts one MotorSpeedRear LSB: the factor both DBCs give that signal."""
    from controller.estimation import MOTOR_SPEED_LSB_RADPS
    from hil.wire.dbc import default_dbc_path, load_dbc

    db = load_dbc(default_dbc_path().with_name(profile))
    (signal,) = [s for m in db.messages for s in m.signals if s.name == "MotorSpeedRear"]
    assert signal.scale == MOTOR_SPEED_LSB_RADPS
