"""Torque split (Eq. 23-24, corrected): motor first within its envelope, friction for the rest."""
from __future__ import annotations

import pytest
from hypothesis import assume, given, settings, strategies as st

from controller.torque_split import split_axle_torque
from ecu_test_support import ecu_params, indep_drive_limit_nm, indep_regen_limit_nm

MOTOR = ecu_params("dry").model.front_motor
GEAR = MOTOR.gear_ratio

_inputs = dict(net=st.floats(-20000.0, 8000.0), motor_speed=st.floats(0.0, 1500.0),
               charge=st.floats(0.0, 250000.0), discharge=st.floats(0.0, 300000.0),
               capacity=st.floats(0.0, 12000.0))


@settings(max_examples=500, deadline=None)
@given(**_inputs)
def test_split_properties(net, motor_speed, charge, discharge, capacity):
    out = split_axle_torque(net, motor_speed, MOTOR, charge, discharge, capacity)
    regen = indep_regen_limit_nm(motor_speed, MOTOR, charge)
    drive = indep_drive_limit_nm(motor_speed, MOTOR, discharge)
    scale = 1e-9 * max(1.0, abs(net))
    assert out.friction_torque_nm >= 0.0
    assert out.friction_torque_nm <= capacity + scale
    assert out.motor_torque_nm >= regen - scale            # never beyond the regen limit
    assert out.motor_torque_nm <= drive + scale            # nor beyond the motoring limit
    if out.friction_torque_nm > scale:                     # all of the regen envelope before any friction
        # (scale: g*(tau_n/g) - tau_n rounds to ~1e-17 N*m, not a friction request)
        assert out.motor_torque_nm == pytest.approx(regen, rel=1e-12, abs=1e-12)
    friction_needed = max(0.0, GEAR * regen - net)
    if friction_needed <= capacity and net <= GEAR * drive:
        assert GEAR * out.motor_torque_nm - out.friction_torque_nm == pytest.approx(net, rel=1e-12, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(**_inputs)
def test_friction_saturates_at_capacity_when_overdemanded(net, motor_speed, charge, discharge, capacity):
    regen = indep_regen_limit_nm(motor_speed, MOTOR, charge)
    assume(GEAR * regen - net > capacity)
    out = split_axle_torque(net, motor_speed, MOTOR, charge, discharge, capacity)
    assert out.friction_torque_nm == pytest.approx(capacity)
    assert out.motor_torque_nm == pytest.approx(regen)


@settings(max_examples=200, deadline=None)
@given(net=st.floats(0.0, 8000.0), motor_speed=st.floats(0.0, 1500.0), discharge=st.floats(0.0, 300000.0))
def test_drive_request_never_uses_the_friction_brake(net, motor_speed, discharge):
    out = split_axle_torque(net, motor_speed, MOTOR, 50000.0, discharge, 9000.0)
    assert out.friction_torque_nm == pytest.approx(0.0, abs=1e-12)
    assert out.motor_torque_nm == pytest.approx(min(net / GEAR, indep_drive_limit_nm(motor_speed, MOTOR, discharge)))


@pytest.mark.parametrize("axle_speed_radps", [30.0, 60.0, 72.0])
def test_regen_limit_is_taken_at_the_motor_speed(axle_speed_radps):
    """Heavy braking: the motor torque is tau_min(g*omega); at omega/g the limit would be the peak torque."""
    charge = 0.5 * 550.0 * 350.0
    at_motor_speed = indep_regen_limit_nm(GEAR * axle_speed_radps, MOTOR, charge)
    at_wrong_speed = indep_regen_limit_nm(axle_speed_radps / GEAR, MOTOR, charge)
    assert at_wrong_speed == -MOTOR.peak_torque_nm
    assert at_motor_speed > at_wrong_speed + 50.0   # the two readings differ by far more than any tolerance
    out = split_axle_torque(-6000.0, GEAR * axle_speed_radps, MOTOR, charge, 1e5, 9000.0)
    assert out.motor_torque_nm == pytest.approx(at_motor_speed, rel=1e-12)
    assert out.friction_torque_nm == pytest.approx(GEAR * at_motor_speed + 6000.0, rel=1e-12)


def test_full_battery_means_friction_only():
    out = split_axle_torque(-3000.0, 500.0, MOTOR, 0.0, 1e5, 9000.0)
    assert out.motor_torque_nm == 0.0
    assert out.friction_torque_nm == pytest.approx(3000.0)
