"""The ECU step: modes, hysteresis, what each mode commands, and the safe state."""
from __future__ import annotations

import dataclasses

import pytest

from controller.brake_controller import ControllerState, Mode, safe_state_output, step
from ecu_test_support import braking_measurements, ecu_params, indep_drive_limit_nm, indep_optimum, indep_regen_limit_nm

PARAMS = ecu_params("dry")
MODEL = PARAMS.model
GEAR = MODEL.front_motor.gear_ratio
BRAKES = MODEL.friction_brake
HANDOVER = PARAMS.low_speed.handover_speed_mps
RELEASE = PARAMS.low_speed.release_speed_mps
STANDSTILL = PARAMS.low_speed.standstill_speed_mps


def _step(meas, mode=Mode.INIT):
    return step(meas, ControllerState(mode), PARAMS)


def test_low_speed_parameters_as_shipped():
    assert (HANDOVER, RELEASE, STANDSTILL) == (1.0, 1.5, 0.1)


def test_standby_without_pedals_commands_nothing():
    out, state = _step(braking_measurements(PARAMS, brake_pedal=0.0, accel_pedal=0.0))
    assert out.mode == state.mode == Mode.STANDBY
    assert (out.motor_torque_front_nm, out.motor_torque_rear_nm, out.friction_torque_front_nm,
            out.friction_torque_rear_nm) == (0.0, 0.0, 0.0, 0.0)


def test_traction_splits_equally_at_the_pedal_torque():
    meas = braking_measurements(PARAMS, speed_mps=5.0, slip_front=0.0, slip_rear=0.0, brake_pedal=0.0, accel_pedal=0.4)
    out, _ = _step(meas)
    assert out.mode == Mode.TRACTION
    assert out.motor_torque_front_nm == out.motor_torque_rear_nm == pytest.approx(0.4 * MODEL.front_motor.peak_torque_nm)
    assert out.friction_torque_front_nm == out.friction_torque_rear_nm == 0.0
    assert out.net_torque_front_nm == pytest.approx(GEAR * out.motor_torque_front_nm)


def test_traction_takes_the_tighter_axle_limit_on_both_motors():
    # rear motor faster (spinning rear wheels) and a weak battery: the rear limit binds, both get it
    meas = dataclasses.replace(braking_measurements(PARAMS, speed_mps=25.0, slip_front=0.0, slip_rear=0.0,
                                                    brake_pedal=0.0, accel_pedal=1.0, discharge_limit_a=400.0),
                               motor_speed_rear_radps=900.0)
    out, _ = _step(meas)
    share = 0.5 * 400.0 * 350.0
    expected = min(indep_drive_limit_nm(meas.motor_speed_front_radps, MODEL.front_motor, share),
                   indep_drive_limit_nm(900.0, MODEL.rear_motor, share))
    assert expected < 0.9 * MODEL.front_motor.peak_torque_nm   # the limit really binds
    assert out.motor_torque_front_nm == out.motor_torque_rear_nm == pytest.approx(expected)


def test_brake_pedal_wins_over_accelerator():
    out, _ = _step(braking_measurements(PARAMS, brake_pedal=0.2, accel_pedal=0.8))
    assert out.mode == Mode.SMC_BRAKING


def test_smc_braking_command_is_consistent():
    meas = braking_measurements(PARAMS, speed_mps=25.0, slip_front=-0.04, slip_rear=-0.08)
    out, state = _step(meas)
    assert out.mode == state.mode == Mode.SMC_BRAKING
    lam_opt, _ = indep_optimum(PARAMS.surface)
    assert out.slip_ref_front == out.slip_ref_rear == pytest.approx(-0.9 * lam_opt, abs=1e-8)   # full pedal, Eq. 15
    assert out.slip_front == pytest.approx(-0.04, abs=1e-12)
    assert out.slip_rear == pytest.approx(-0.08, abs=1e-12)
    assert out.sliding_front == pytest.approx(out.slip_ref_front + 0.04, abs=1e-12)
    assert out.net_torque_front_nm == pytest.approx(out.u_state_front_nm + out.u_sliding_front_nm)
    assert out.net_torque_rear_nm == pytest.approx(out.u_state_rear_nm + out.u_sliding_rear_nm)
    for net, motor, friction, omega_m in ((out.net_torque_front_nm, out.motor_torque_front_nm,
                                           out.friction_torque_front_nm, meas.motor_speed_front_radps),
                                          (out.net_torque_rear_nm, out.motor_torque_rear_nm,
                                           out.friction_torque_rear_nm, meas.motor_speed_rear_radps)):
        assert net < 0.0
        assert GEAR * motor - friction == pytest.approx(net, rel=1e-12)
        # regen limit at the motor speed g*omega with half the BMS charge power (would be -440 at omega/g)
        assert motor == pytest.approx(indep_regen_limit_nm(omega_m, MODEL.front_motor, 0.5 * 550.0 * 350.0), rel=1e-12)
        assert motor > -0.5 * MODEL.front_motor.peak_torque_nm


@pytest.mark.parametrize("eps", [1e-9, 1e-4])
def test_hand_over_to_low_speed_hold_with_hysteresis(eps):
    def mode_at(speed, previous):
        return _step(braking_measurements(PARAMS, speed_mps=speed), previous)[0].mode

    for previous in (Mode.SMC_BRAKING, Mode.STANDBY, Mode.TRACTION, Mode.INIT):
        assert mode_at(HANDOVER - eps, previous) == Mode.LOW_SPEED_HOLD
        assert mode_at(HANDOVER + eps, previous) == Mode.SMC_BRAKING
        assert mode_at(0.5 * (HANDOVER + RELEASE), previous) == Mode.SMC_BRAKING
    # once in the hold it stays there up to the release speed
    assert mode_at(HANDOVER + eps, Mode.LOW_SPEED_HOLD) == Mode.LOW_SPEED_HOLD
    assert mode_at(0.5 * (HANDOVER + RELEASE), Mode.LOW_SPEED_HOLD) == Mode.LOW_SPEED_HOLD
    assert mode_at(RELEASE - eps, Mode.LOW_SPEED_HOLD) == Mode.LOW_SPEED_HOLD
    assert mode_at(RELEASE + eps, Mode.LOW_SPEED_HOLD) == Mode.SMC_BRAKING


def test_releasing_the_pedal_in_the_hold_goes_to_standby():
    out, _ = _step(braking_measurements(PARAMS, speed_mps=0.5, brake_pedal=0.0), Mode.LOW_SPEED_HOLD)
    assert out.mode == Mode.STANDBY


@pytest.mark.parametrize("pedal", [0.3, 1.0])
def test_low_speed_hold_asks_pedal_torque_motor_first(pedal):
    meas = braking_measurements(PARAMS, speed_mps=0.6, slip_front=-0.5, slip_rear=-0.5, brake_pedal=pedal)
    out, _ = _step(meas, Mode.SMC_BRAKING)
    assert out.mode == Mode.LOW_SPEED_HOLD
    charge = 0.5 * 550.0 * 350.0
    for net, motor, friction, omega_m in (
            (-pedal * BRAKES.pedal_torque_front_nm, out.motor_torque_front_nm, out.friction_torque_front_nm,
             meas.motor_speed_front_radps),
            (-pedal * BRAKES.pedal_torque_rear_nm, out.motor_torque_rear_nm, out.friction_torque_rear_nm,
             meas.motor_speed_rear_radps)):
        expected_motor = max(net / GEAR, indep_regen_limit_nm(omega_m, MODEL.front_motor, charge))
        assert motor == pytest.approx(expected_motor)
        assert friction == pytest.approx(GEAR * expected_motor - net)
        assert GEAR * motor - friction == pytest.approx(net)
    assert out.net_torque_front_nm == pytest.approx(-pedal * BRAKES.pedal_torque_front_nm)


@pytest.mark.parametrize("eps", [1e-9, 1e-4])
def test_standstill_is_friction_only(eps):
    for speed in (0.0, STANDSTILL - eps, STANDSTILL):
        out, _ = _step(braking_measurements(PARAMS, speed_mps=speed, brake_pedal=0.7), Mode.LOW_SPEED_HOLD)
        assert out.mode == Mode.LOW_SPEED_HOLD
        assert out.motor_torque_front_nm == out.motor_torque_rear_nm == 0.0
        assert out.friction_torque_front_nm == pytest.approx(0.7 * BRAKES.pedal_torque_front_nm)
        assert out.friction_torque_rear_nm == pytest.approx(0.7 * BRAKES.pedal_torque_rear_nm)
    out, _ = _step(braking_measurements(PARAMS, speed_mps=STANDSTILL + eps, brake_pedal=0.7), Mode.LOW_SPEED_HOLD)
    assert out.motor_torque_front_nm < 0.0   # just above standstill the motors regenerate again


@pytest.mark.parametrize("pedal", [0.0, 0.45, 1.0])
def test_safe_state_is_pedal_friction_without_regen(pedal):
    out = safe_state_output(pedal, PARAMS)
    assert out.mode == Mode.SAFE_STATE
    assert out.motor_torque_front_nm == out.motor_torque_rear_nm == 0.0
    assert out.friction_torque_front_nm == pytest.approx(pedal * BRAKES.pedal_torque_front_nm)
    assert out.friction_torque_rear_nm == pytest.approx(pedal * BRAKES.pedal_torque_rear_nm)
    assert out.friction_torque_front_nm >= 0.0 and out.friction_torque_rear_nm >= 0.0
