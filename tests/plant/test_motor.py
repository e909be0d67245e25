"""plant.motor: the regen/drive torque envelope (peak torque, peak power, battery share), the MCU clamp and what it delivers."""
from __future__ import annotations

import pytest
from hypothesis import given, strategies as st

from plant.motor import clamp_to_machine_envelope, delivered_torque_nm, drive_torque_limit_nm, regen_torque_limit_nm
from plant_testkit import shipped_vehicle

MOTOR = shipped_vehicle().front_motor
PEAK_NM, PEAK_W, ETA = 440.0, 255_000.0, 0.92   # from the TOML
BASE = PEAK_W / PEAK_NM                          # 579.5 rad/s
HUGE_SHARE = 1e9
EPS = 1e-6


def test_base_speed():
    assert MOTOR.base_speed_radps == pytest.approx(579.545454545, rel=1e-9)


FADE = 2.5   # regen_fade_speed_radps from the TOML


@pytest.mark.parametrize("speed", [FADE, FADE * (1 + EPS), 100.0, BASE * (1 - EPS)])
def test_regen_limit_is_peak_torque_below_base_speed(speed):
    assert regen_torque_limit_nm(speed, MOTOR, HUGE_SHARE) == -PEAK_NM


@pytest.mark.parametrize("speed", [0.0, -EPS, -300.0, -1000.0])
def test_no_regen_at_standstill_or_turning_backwards(speed):
    """A negative torque there would motor the wheel backwards from the battery."""
    assert regen_torque_limit_nm(speed, MOTOR, HUGE_SHARE) == 0.0


@pytest.mark.parametrize("fraction", [EPS, 0.25, 0.5, 1 - EPS])
def test_regen_fades_linearly_below_the_fade_speed(fraction):
    assert regen_torque_limit_nm(FADE * fraction, MOTOR, HUGE_SHARE) == pytest.approx(-PEAK_NM * fraction, rel=1e-9)


@pytest.mark.parametrize("speed", [BASE * (1 + EPS), 800.0, 1500.0])
def test_regen_limit_is_peak_power_above_base_speed(speed):
    limit = regen_torque_limit_nm(speed, MOTOR, HUGE_SHARE)
    assert limit == pytest.approx(-PEAK_W / abs(speed), rel=1e-12)
    assert -limit < PEAK_NM


@pytest.mark.parametrize("speed, share", [(300.0, 50e3), (1000.0, 50e3), (1000.0, 150e3), (50.0, 10e3)])
def test_regen_limit_respects_the_battery_share(speed, share):
    limit = regen_torque_limit_nm(speed, MOTOR, share)
    expected = min(PEAK_NM, PEAK_W / speed, share / (ETA * speed))
    assert limit == pytest.approx(-expected, rel=1e-12)
    assert ETA * abs(limit * speed) <= share * (1 + 1e-12)   # electrical power into the pack
    if share / (ETA * speed) < min(PEAK_NM, PEAK_W / speed):
        assert ETA * abs(limit * speed) == pytest.approx(share, rel=1e-12)   # share is the binding limit


def test_regen_limit_with_no_charge_share_is_zero_when_turning():
    assert regen_torque_limit_nm(500.0, MOTOR, 0.0) == 0.0
    assert regen_torque_limit_nm(500.0, MOTOR, -5e3) == 0.0   # a negative share means none
    assert regen_torque_limit_nm(0.0, MOTOR, 0.0) == 0.0      # nothing to regenerate at standstill


@pytest.mark.parametrize("speed", [0.0, 200.0, BASE * (1 - EPS)])
def test_drive_limit_is_peak_torque_below_base_speed(speed):
    assert drive_torque_limit_nm(speed, MOTOR, HUGE_SHARE) == PEAK_NM


@pytest.mark.parametrize("speed", [BASE * (1 + EPS), 900.0])
def test_drive_limit_is_peak_power_above_base_speed(speed):
    assert drive_torque_limit_nm(speed, MOTOR, HUGE_SHARE) == pytest.approx(PEAK_W / speed, rel=1e-12)


@pytest.mark.parametrize("speed, share", [(300.0, 60e3), (1000.0, 100e3), (400.0, 1e3)])
def test_drive_limit_respects_the_battery_share(speed, share):
    limit = drive_torque_limit_nm(speed, MOTOR, share)
    assert limit == pytest.approx(min(PEAK_NM, PEAK_W / speed, share * ETA / speed), rel=1e-12)
    assert abs(limit * speed) / ETA <= share * (1 + 1e-12)   # electrical power drawn from the pack
    assert drive_torque_limit_nm(speed, MOTOR, -1.0) == 0.0


@given(speed=st.floats(-2000.0, 2000.0), share=st.floats(0.0, 1e6))
def test_envelope_never_exceeds_any_limit(speed, share):
    regen = regen_torque_limit_nm(speed, MOTOR, share)
    drive = drive_torque_limit_nm(speed, MOTOR, share)
    assert -PEAK_NM <= regen <= 0.0 <= drive <= PEAK_NM
    assert abs(regen * speed) <= PEAK_W * (1 + 1e-12) and abs(drive * speed) <= PEAK_W * (1 + 1e-12)
    assert ETA * abs(regen * speed) <= share * (1 + 1e-12) + 1e-9
    assert abs(drive * speed) / ETA <= share * (1 + 1e-12) + 1e-9


def test_torque_limit_switches_to_power_limit_at_base_speed():
    just_below, just_above = BASE * (1 - EPS), BASE * (1 + EPS)
    assert clamp_to_machine_envelope(1e4, just_below, MOTOR) == PEAK_NM                 # torque-limited
    above = clamp_to_machine_envelope(1e4, just_above, MOTOR)
    assert above < PEAK_NM and above == pytest.approx(PEAK_W / just_above, rel=1e-12)    # power-limited
    assert PEAK_NM - above == pytest.approx(PEAK_NM * EPS, rel=1e-3)                    # continuous at base speed


@pytest.mark.parametrize("speed", [0.0, 300.0, -300.0, 800.0, -1200.0])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_clamp_at_limit_plus_and_minus_epsilon(speed, sign):
    limit = PEAK_NM if abs(speed) <= BASE else PEAK_W / abs(speed)
    eps = 1e-6
    assert clamp_to_machine_envelope(sign * (limit + eps), speed, MOTOR) == pytest.approx(sign * limit, abs=1e-12)
    assert abs(clamp_to_machine_envelope(sign * (limit + eps), speed, MOTOR)) <= limit
    assert clamp_to_machine_envelope(sign * (limit - eps), speed, MOTOR) == sign * (limit - eps)   # passes untouched
    assert clamp_to_machine_envelope(sign * 10.0, speed, MOTOR) == sign * 10.0


def test_plant_delivers_the_clamped_torque():
    from plant.vehicle import PlantInputs, PlantState, VehicleModel

    vehicle = shipped_vehicle()
    model = VehicleModel(vehicle, vehicle.surface("dry"))
    omega_axle = 27.0 / 0.37                       # motor at 11 * 73 = 803 rad/s, above base speed
    state = PlantState(27.0, omega_axle, omega_axle, 0.0, 0.5)
    front, rear = model.delivered_motor_torques(state, PlantInputs(-440.0, 100.0, 0.0, 0.0))
    assert front == pytest.approx(-PEAK_W / (11.0 * omega_axle), rel=1e-12)
    assert rear == 100.0


# --- what the MCU delivers: the envelope, and regen only against forward rotation -------------------


@pytest.mark.parametrize("speed", [0.0, -EPS, -0.5, -300.0])
@pytest.mark.parametrize("request_nm", [-PEAK_NM, -10.0, -EPS])
def test_no_regen_torque_is_delivered_at_or_below_zero_speed(speed, request_nm):
    """A regen request at a stopped or backwards-turning motor delivers nothing (it would drive it backwards)."""
    assert delivered_torque_nm(request_nm, speed, MOTOR) == 0.0


@pytest.mark.parametrize("fraction", [EPS, 0.1, 0.5, 1 - EPS])
def test_delivered_regen_fades_linearly_below_the_fade_speed(fraction):
    assert delivered_torque_nm(-PEAK_NM, FADE * fraction, MOTOR) == pytest.approx(-PEAK_NM * fraction, rel=1e-9)
    assert delivered_torque_nm(-1e4, FADE * fraction, MOTOR) == pytest.approx(-PEAK_NM * fraction, rel=1e-9)
    small = 0.5 * PEAK_NM * fraction          # inside the faded limit: passes untouched
    assert delivered_torque_nm(-small, FADE * fraction, MOTOR) == -small


@pytest.mark.parametrize("speed", [0.0, 0.5 * FADE, -50.0])
def test_motoring_torque_is_not_faded(speed):
    assert delivered_torque_nm(100.0, speed, MOTOR) == 100.0
    assert delivered_torque_nm(1e4, speed, MOTOR) == PEAK_NM


@given(request_nm=st.floats(-2e3, 2e3), speed=st.floats(-2000.0, 2000.0))
def test_delivered_is_the_clamp_wherever_regen_is_possible(request_nm, speed):
    delivered = delivered_torque_nm(request_nm, speed, MOTOR)
    clamped = clamp_to_machine_envelope(request_nm, speed, MOTOR)
    if request_nm >= 0.0 or speed >= FADE:
        assert delivered == clamped
    else:
        assert clamped <= delivered <= 0.0   # the fade only ever takes regen away
        assert delivered >= regen_torque_limit_nm(speed, MOTOR, HUGE_SHARE)


def test_plant_delivers_no_regen_at_a_stopped_or_backwards_wheel():
    from plant.vehicle import PlantInputs, PlantState, VehicleModel

    vehicle = shipped_vehicle()
    model = VehicleModel(vehicle, vehicle.surface("ice"))
    inputs = PlantInputs(-440.0, -254.5, 0.0, 0.0)
    assert model.delivered_motor_torques(PlantState(1.0, 0.0, -0.2, 0.0, 0.5), inputs) == (0.0, 0.0)
    omega = 0.5 * FADE / vehicle.front_motor.gear_ratio          # half the fade speed at the motor
    front, rear = model.delivered_motor_torques(PlantState(1.0, omega, omega, 0.0, 0.5), inputs)
    assert front == pytest.approx(-0.5 * PEAK_NM, rel=1e-12) and rear == pytest.approx(-0.5 * PEAK_NM, rel=1e-12)
