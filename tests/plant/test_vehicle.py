"""plant.equations and plant.vehicle: Eq. 7 slip, Eq. 3-4 loads, Eq. 12 against the implicit Eq. 1+3-5, Eq. 8, stick logic."""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from plant.equations import (axle_loads_n, explicit_acceleration_mps2, ideal_stopping_distance_m,
                             rolling_resistance_torque_nm, slip_ratio)
from plant.tire import friction_coefficient, peak_friction
from plant.vehicle import PlantInputs, PlantState, VehicleModel
from plant_testkit import SURFACE_NAMES, shipped_vehicle

VEHICLE = shipped_vehicle()
BODY = VEHICLE.body
M, G, L0, LF, H = 2650.0, 9.81, 3.094, 1.578, 0.58   # from the TOML, written out
LR = L0 - LF
RADIUS = 0.37
FLOOR = 0.1
DT = 0.002


def _drag_n(speed: float) -> float:
    return 0.5 * 1.2 * 0.29 * 2.7 * speed * abs(speed)


# --- Eq. 7 ----------------------------------------------------------------------------------------


def test_slip_braking_traction_standstill():
    assert slip_ratio(18.0 / RADIUS, 20.0, RADIUS, FLOOR) == pytest.approx(-0.1, rel=1e-12)     # braking
    assert slip_ratio(22.0 / RADIUS, 20.0, RADIUS, FLOOR) == pytest.approx(2.0 / 22.0, rel=1e-12)  # traction
    assert slip_ratio(20.0 / RADIUS, 20.0, RADIUS, FLOOR) == pytest.approx(0.0, abs=1e-15)      # free rolling
    assert slip_ratio(0.0, 20.0, RADIUS, FLOOR) == -1.0                                          # locked
    assert slip_ratio(5.0, 0.0, RADIUS, FLOOR) == 1.0                                            # spinning at rest
    assert slip_ratio(0.0, 0.0, RADIUS, FLOOR) == 0.0                                            # standstill
    # below the floor the slip goes linearly to zero instead of to 0/0
    assert slip_ratio(0.04 / RADIUS, 0.05, RADIUS, FLOOR) == pytest.approx(-0.1, rel=1e-12)


@given(omega=st.floats(0.0, 300.0), speed=st.floats(0.0, 80.0))
def test_slip_is_finite_and_bounded_for_forward_motion(omega, speed):
    slip = slip_ratio(omega, speed, RADIUS, FLOOR)
    assert math.isfinite(slip) and -1.0 <= slip <= 1.0
    if omega * RADIUS < speed:
        assert slip < 0
    if omega * RADIUS > speed:
        assert slip > 0


# --- Eq. 3, 4 (corrected) -------------------------------------------------------------------------


def test_static_loads_split_by_cg_position():
    front, rear = axle_loads_n(0.0, BODY)
    assert front == pytest.approx(M * G * LR / L0, rel=1e-12)
    assert rear == pytest.approx(M * G * LF / L0, rel=1e-12)
    assert front / (M * G) == pytest.approx(0.49, abs=0.001)   # the TOML's 49/51 split


@given(accel=st.floats(-15.0, 15.0))
def test_loads_sum_to_weight_and_balance_pitch(accel):
    front, rear = axle_loads_n(accel, BODY)
    assert front + rear == pytest.approx(M * G, rel=1e-12)
    # moment balance about the CG: the ground force M*a at height h pitches the body
    assert front * LF - rear * LR == pytest.approx(-M * accel * H, abs=1e-6)


def test_front_load_rises_under_braking():
    static_front, static_rear = axle_loads_n(0.0, BODY)
    front, rear = axle_loads_n(-9.0, BODY)
    assert front > static_front and rear < static_rear
    assert front - static_front == pytest.approx(M * 9.0 * H / L0, rel=1e-12)


# --- Eq. 12 explicit vs the implicit Eq. 1, 3-5 ---------------------------------------------------


def _implicit_acceleration(speed: float, mu_f: float, mu_r: float) -> float:
    """Root of M*a = mu_f*F_zf(a) + mu_r*F_zr(a) - drag with loads from first principles."""
    def residual(a: float) -> float:
        fz_f = M / L0 * (G * LR - a * H)
        fz_r = M / L0 * (G * LF + a * H)
        return M * a - (mu_f * fz_f + mu_r * fz_r - _drag_n(speed))
    return brentq(residual, -60.0, 60.0, xtol=1e-14, rtol=4 * 2.3e-16)


@settings(max_examples=400)
@given(speed=st.floats(0.0, 60.0), mu_f=st.floats(-1.2, 1.2), mu_r=st.floats(-1.2, 1.2))
def test_explicit_eq12_solves_the_implicit_equations(speed, mu_f, mu_r):
    explicit = explicit_acceleration_mps2(speed, mu_f, mu_r, BODY)
    assert explicit == pytest.approx(_implicit_acceleration(speed, mu_f, mu_r), abs=1e-9)
    # and the loads at that acceleration reproduce Eq. 1 with Eq. 5
    front, rear = axle_loads_n(explicit, BODY)
    assert M * explicit == pytest.approx(mu_f * front + mu_r * rear - _drag_n(speed), abs=1e-6)


def test_equal_mu_gives_mu_g_plus_drag():
    assert explicit_acceleration_mps2(20.0, -0.8, -0.8, BODY) == pytest.approx(-0.8 * G - _drag_n(20.0) / M, rel=1e-12)


# --- Eq. 8 ----------------------------------------------------------------------------------------


@given(speed=st.floats(-40.0, 40.0).filter(lambda v: v != 0.0), load=st.floats(1000.0, 20000.0))
def test_rolling_resistance_sign_follows_speed(speed, load):
    torque = rolling_resistance_torque_nm(load, speed, VEHICLE.front_wheel, VEHICLE.rolling_resistance)
    assert math.copysign(1.0, torque) == math.copysign(1.0, speed)
    assert torque == pytest.approx(-rolling_resistance_torque_nm(load, -speed, VEHICLE.front_wheel,
                                                                 VEHICLE.rolling_resistance), rel=1e-12)


def test_rolling_resistance_zero_at_rest_and_about_one_percent_of_load():
    wheel, rolling = VEHICLE.front_wheel, VEHICLE.rolling_resistance
    assert rolling_resistance_torque_nm(13000.0, 0.0, wheel, rolling) == 0.0
    assert rolling_resistance_torque_nm(0.0, 10.0, wheel, rolling) == 0.0
    assert rolling_resistance_torque_nm(-50.0, 10.0, wheel, rolling) == 0.0
    for load in axle_loads_n(0.0, BODY):
        coefficient = rolling_resistance_torque_nm(load, 2.0, wheel, rolling) / (RADIUS * load)
        # F^0.9 * P^-0.4 * (3.6 + 0.02 V + 0.0005 V^2) * tanh(4V) / F written out
        expected = load ** -0.1 * 250000.0 ** -0.4 * (3.6 + 0.04 + 0.002) * math.tanh(8.0)
        assert coefficient == pytest.approx(expected, rel=1e-12)
        assert 0.008 < coefficient < 0.012
    # ~0.012 at 27 m/s for a 13 kN axle (the TOML's calibration note)
    assert rolling_resistance_torque_nm(13000.0, 27.0, wheel, rolling) / (RADIUS * 13000.0) == pytest.approx(0.012,
                                                                                                             abs=0.001)


# --- ideal stopping distance ----------------------------------------------------------------------


@pytest.mark.parametrize("name", SURFACE_NAMES)
@pytest.mark.parametrize("speed", [5.0, 26.8224, 40.0])
def test_ideal_stopping_distance_matches_numerical_integration(name, speed):
    surface = VEHICLE.surface(name)
    mu_g = peak_friction(surface) * G
    k = 0.5 * 1.2 * 0.29 * 2.7 / M

    def stopped(t, y):
        return y[0]
    stopped.terminal = True
    solution = solve_ivp(lambda t, y: [-(mu_g + k * y[0] ** 2), y[0]], (0.0, 100.0), [speed, 0.0],
                         method="LSODA", rtol=1e-10, atol=1e-12, events=stopped)
    assert solution.status == 1
    numeric = solution.y_events[0][0][1]
    assert ideal_stopping_distance_m(speed, BODY, surface) == pytest.approx(numeric, rel=1e-4)
    # drag makes it shorter than V^2 / (2 mu g)
    assert ideal_stopping_distance_m(speed, BODY, surface) < speed ** 2 / (2 * mu_g)


# --- outputs ------------------------------------------------------------------------------------


def test_outputs_are_eq7_eq12_eq5_at_the_state():
    model = VehicleModel(VEHICLE, VEHICLE.surface("wet"))
    state = PlantState(25.0, 22.0 / RADIUS, 23.5 / RADIUS, 0.0, 0.5)
    out = model.outputs(state, PlantInputs(-100.0, -80.0, 500.0, 200.0))
    slip_f, slip_r = (22.0 - 25.0) / 25.0, (23.5 - 25.0) / 25.0
    assert (out.slip_front, out.slip_rear) == (pytest.approx(slip_f, rel=1e-12), pytest.approx(slip_r, rel=1e-12))
    mu_f = friction_coefficient(slip_f, VEHICLE.surface("wet"))
    mu_r = friction_coefficient(slip_r, VEHICLE.surface("wet"))
    assert out.acceleration_mps2 == pytest.approx(_implicit_acceleration(25.0, mu_f, mu_r), abs=1e-9)
    assert out.force_front_n == pytest.approx(mu_f * out.load_front_n, rel=1e-12)
    assert out.force_rear_n == pytest.approx(mu_r * out.load_rear_n, rel=1e-12)
    assert out.friction_power_w == pytest.approx(500.0 * 22.0 / RADIUS + 200.0 * 23.5 / RADIUS, rel=1e-12)
    assert out.battery_current_a < 0   # both motors regenerating charge the pack


# --- friction brakes, stick at zero, no reversing -------------------------------------------------


def _run(model, state, inputs, steps):
    states = []
    for _ in range(steps):
        state = model.step(state, inputs, DT)
        states.append(state)
    return states


def test_locked_wheel_under_brake_stays_exactly_at_zero_then_breaks_away():
    model = VehicleModel(VEHICLE, VEHICLE.surface("dry"))
    state = PlantState(20.0, 0.0, 0.0, 0.0, 0.5)
    brakes = PlantInputs(0.0, 0.0, 9000.0, 6000.0)
    # the road torque on a locked axle, r*|mu(-1)|*F_z, is below the brake torque on both axles
    out = model.outputs(state, brakes)
    assert RADIUS * abs(out.force_front_n) < 9000.0 and RADIUS * abs(out.force_rear_n) < 6000.0
    states = _run(model, state, brakes, 500)   # 1 s
    assert all(s.omega_front_radps == 0.0 and s.omega_rear_radps == 0.0 for s in states)
    assert states[-1].speed_mps < 20.0 - 8.0 * 0.99   # |mu(-1)| ~ 0.91 g for 1 s
    released = _run(model, states[-1], PlantInputs(0.0, 0.0, 0.0, 0.0), 100)
    assert released[0].omega_front_radps > 0.0 and released[0].omega_rear_radps > 0.0
    final = released[-1]
    assert slip_ratio(final.omega_front_radps, final.speed_mps, RADIUS, FLOOR) == pytest.approx(0.0, abs=0.01)


# Regression: RK4 stages used to pick the brake's sense from each stage's own omega; a stage that
# dipped below zero flipped it, the stages cancelled and the wheel chattered near zero for ever.
@pytest.mark.parametrize("speed", [15.0, 3.0, 0.8])
def test_braked_wheel_stops_at_zero_without_chattering_through_it(speed):
    model = VehicleModel(VEHICLE, VEHICLE.surface("dry"))
    # wheels at half the vehicle speed under brake torques above r*|mu(-1)|*F_z: both must lock
    state = PlantState(speed, 0.5 * speed / RADIUS, 0.5 * speed / RADIUS, 0.0, 0.5)
    states = _run(model, state, PlantInputs(0.0, 0.0, 9000.0, 6000.0), 300)
    for axle in ("omega_front_radps", "omega_rear_radps"):
        values = [getattr(s, axle) for s in states]
        assert min(values) == 0.0, f"{axle} never reaches exactly zero (min {min(values)!r})"
        first_zero = values.index(0.0)
        assert first_zero < 50
        assert all(value == 0.0 for value in values[first_zero:]), f"{axle} leaves zero again"


def test_wheel_held_by_brake_breaks_away_when_road_torque_exceeds_it():
    model = VehicleModel(VEHICLE, VEHICLE.surface("dry"))
    state = PlantState(20.0, 0.0, 0.0, 0.0, 0.5)
    states = _run(model, state, PlantInputs(0.0, 0.0, 1000.0, 1000.0), 5)   # well below r*mu*F_z
    assert states[0].omega_front_radps > 0.0 and states[0].omega_rear_radps > 0.0


def test_vehicle_speed_never_goes_negative_and_stays_at_rest():
    model = VehicleModel(VEHICLE, VEHICLE.surface("dry"))
    state = PlantState(0.3, 0.0, 0.0, 0.0, 0.5)
    states = _run(model, state, PlantInputs(0.0, 0.0, 9000.0, 6000.0), 200)
    speeds = [s.speed_mps for s in states]
    assert all(v >= 0.0 for v in speeds)
    # with locked wheels below the Eq. 7 floor (0.1 m/s) mu is linear in V: V decays exponentially
    assert speeds[-1] < 1e-12
    assert all(s.omega_front_radps == 0.0 and s.omega_rear_radps == 0.0 for s in states)
    assert states[-1].distance_m - states[-50].distance_m < 1e-12   # no creeping once stopped
    assert 0.0 < states[-1].distance_m < 0.3 ** 2 / (2 * 0.85 * G)


# Regression: the MCUs used to deliver a regen request at any motor speed, so the ECU's request
# (planned on a motor speed up to 10 ms old) motored stopped wheels backwards. This is the locked-
# wheel run on ice at t = 25.256 s, when LOW_SPEED_HOLD asks the pedal torque motor-first: the rear
# axle reached -3.65 rad/s under -254.5 N*m of motor torque and no friction brake.
def test_stale_regen_request_cannot_turn_a_stopped_wheel_backwards():
    model = VehicleModel(VEHICLE, VEHICLE.surface("ice"))
    state = PlantState(0.999, 1.734, 1.727, 0.0, 0.5)
    held = PlantInputs(-440.0, -254.5455, 960.0, 0.0)    # what the ECU held for the next 5-7 ticks
    states = _run(model, state, held, 20)
    fronts = [s.omega_front_radps for s in states]
    rears = [s.omega_rear_radps for s in states]
    assert min(fronts) >= 0.0 and min(rears) >= 0.0
    # the road torque on ice is below the front brake: the front locks at exactly zero and stays there
    assert fronts.index(0.0) < 5 and all(value == 0.0 for value in fronts[fronts.index(0.0):])
    # the rear has no friction brake: the faded regen holds it at the small speed where it balances the
    # road torque, inside the fade band and turning forwards
    fade_axle_radps = VEHICLE.rear_motor.regen_fade_speed_radps / VEHICLE.rear_motor.gear_ratio
    assert all(0.0 < value < fade_axle_radps for value in rears[5:])
    assert max(rears[5:]) - min(rears[5:]) < 1e-3 * fade_axle_radps
    # and the motor delivers (almost) no torque there: what it cannot deliver it does not
    delivered_rear = model.delivered_motor_torques(states[-1], held)[1]
    assert -254.5455 < delivered_rear < 0.0 and abs(delivered_rear) < 0.2 * 254.5455


@settings(max_examples=60, deadline=None)
@given(speed=st.floats(0.0, 40.0), slip=st.floats(-1.0, 0.2), soc=st.floats(0.1, 0.9),
       motor=st.tuples(st.floats(-440.0, 440.0), st.floats(-440.0, 440.0)),
       brake=st.tuples(st.floats(0.0, 4000.0), st.floats(0.0, 4000.0)))
def test_outputs_under_new_inputs_equal_a_fresh_evaluation(speed, slip, soc, motor, brake):
    model = VehicleModel(VEHICLE, VEHICLE.surface("dry"))
    omega = speed * (1.0 + slip) / VEHICLE.front_wheel.loaded_radius_m
    state = PlantState(speed, omega, omega * 0.99, 0.0, soc)
    before = model.outputs(state, PlantInputs(-100.0, 50.0, 10.0, 20.0))
    inputs = PlantInputs(motor[0], motor[1], brake[0], brake[1])
    assert model.outputs_under(state, inputs, before) == model.outputs(state, inputs)


@settings(max_examples=500, deadline=None)
@given(request_nm=st.floats(-500.0, 500.0), omega=st.floats(-100.0, 200.0), fraction=st.floats(0.0, 1.0))
def test_hot_path_motor_pass_band_delivers_exactly_what_the_mcu_does(request_nm, omega, fraction):
    """Inside the per-period pass band the integrator uses the request itself: it must be what
    plant.motor.delivered_torque_nm returns there (also at the band's own edges)."""
    from plant.motor import delivered_torque_nm
    from plant.vehicle import _pass_band

    motor = VEHICLE.rear_motor
    request, low, high = _pass_band(request_nm, motor)
    assert request == request_nm
    for point in (omega, low, high, max(low, -1e3) + fraction * (min(high, 1e3) - max(low, -1e3))):
        if low <= point <= high and math.isfinite(point):
            assert delivered_torque_nm(request_nm, motor.gear_ratio * point, motor) == request_nm
    if request_nm < 0.0:
        assert low > 0.0   # regen is never passed through at or below zero speed


@settings(max_examples=300, deadline=None)
@given(request=st.tuples(st.sampled_from([0.0, -0.0, 1e-320, -1e-320, 440.0, -440.0, 600.0, -600.0])
                         | st.floats(-500.0, 500.0), st.floats(-500.0, 500.0)),
       omega=st.tuples(st.floats(-100.0, 300.0) | st.sampled_from([0.0, -0.0, 1e-6]), st.floats(-100.0, 300.0)))
def test_delivered_motor_torques_are_the_mcus_to_the_bit(request, omega):
    """The pass-band short cut of VehicleModel.delivered_motor_torques returns what
    plant.motor.delivered_torque_nm does, to the bit (signed zeros included)."""
    from plant.motor import delivered_torque_nm

    model = VehicleModel(VEHICLE, VEHICLE.surface("dry"))
    state = PlantState(20.0, omega[0], omega[1], 0.0, 0.5)
    got = model.delivered_motor_torques(state, PlantInputs(request[0], request[1], 0.0, 0.0))
    expected = (delivered_torque_nm(request[0], VEHICLE.front_motor.gear_ratio * omega[0], VEHICLE.front_motor),
                delivered_torque_nm(request[1], VEHICLE.rear_motor.gear_ratio * omega[1], VEHICLE.rear_motor))
    assert [(value, math.copysign(1.0, value)) for value in got] == \
        [(value, math.copysign(1.0, value)) for value in expected]


def test_one_model_stepping_several_states_equals_a_fresh_model_for_each():
    """The model's memo (the last state's forces, the last (state, inputs) pair's motor torques and
    battery point) never carries a result over to another state or inputs."""
    shared = VehicleModel(VEHICLE, VEHICLE.surface("wet"))
    states = [PlantState(26.0, 70.0, 69.0, 0.0, 0.6), PlantState(3.0, 7.5, 8.0, 40.0, 0.6),
              PlantState(0.4, 0.0, 0.9, 60.0, 0.6)]
    inputs = [PlantInputs(-200.0, -100.0, 800.0, 300.0), PlantInputs(0.0, 0.0, 0.0, 0.0, 5.0, 5.0)]
    for _ in range(2):
        for state in states:
            for held in inputs:
                fresh = VehicleModel(VEHICLE, VEHICLE.surface("wet"))
                assert shared.outputs(state, held) == fresh.outputs(state, held)
                assert shared.step(state, held, DT) == fresh.step(state, held, DT)
                assert shared.substep_count(state, DT, 0.05) == fresh.substep_count(state, DT, 0.05)


# --- the hot path's inlined copies against the functions they copy ---------------------------------


@settings(max_examples=300, deadline=None)
@given(surface=st.sampled_from(SURFACE_NAMES), speed=st.floats(-2.0, 60.0),
       omega_f=st.floats(-20.0, 200.0), omega_r=st.floats(-20.0, 200.0),
       window=st.floats(0.0, 0.3), torque_f=st.floats(-400.0, 400.0), torque_r=st.floats(-400.0, 400.0))
def test_the_inlined_forces_slope_and_power_equal_the_functions_they_copy_bit_for_bit(
        surface, speed, omega_f, omega_r, window, torque_f, torque_r):
    """VehicleModel._forces, _window_slope and _battery inline plant.equations, plant.tire and plant.battery for
    speed; they must compute exactly what those functions compute (==, not approx)."""
    from plant.battery import electrical_power_w, operating_point
    from plant.tire import friction_slope

    road = VEHICLE.surface(surface)
    model = VehicleModel(VEHICLE, road)
    floor = model.settings.slip_speed_floor_mps
    slip_f = slip_ratio(omega_f, speed, VEHICLE.front_wheel.loaded_radius_m, floor)                 # Eq. 7
    slip_r = slip_ratio(omega_r, speed, VEHICLE.rear_wheel.loaded_radius_m, floor)
    mu_f, mu_r = friction_coefficient(slip_f, road), friction_coefficient(slip_r, road)              # Eq. 6
    accel = explicit_acceleration_mps2(speed, mu_f, mu_r, BODY)                                      # Eq. 12
    load_f, load_r = axle_loads_n(accel, BODY)                                                       # Eq. 3-4
    assert model._forces(speed, omega_f, omega_r) == (slip_f, slip_r, accel, load_f, load_r,
                                                      mu_f * load_f, mu_r * load_r)                  # Eq. 5

    nearest = 0.0 if abs(slip_f) <= window else slip_f - math.copysign(window, slip_f)
    assert model._window_slope(slip_f, window) == max(abs(friction_slope(nearest, road)), 1e-3 * model._slope_max)

    front, rear = VEHICLE.front_motor, VEHICLE.rear_motor
    power = (electrical_power_w(torque_f, front.gear_ratio * omega_f, front.efficiency)
             + electrical_power_w(torque_r, rear.gear_ratio * omega_r, rear.efficiency))             # Eq. 9
    assert model._battery(omega_f, omega_r, 0.5, torque_f, torque_r) == operating_point(
        power, 0.5, VEHICLE.battery, model.cells)                                                    # Eq. 10
