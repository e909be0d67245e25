"""VehicleModel.step (RK4 with adaptive substeps, zero-order-hold inputs) against scipy's Radau.

The reference integrates Eq. 1-8 written out here from plant.equations (slip_ratio,
friction_coefficient, axle_loads_n, explicit_acceleration_mps2, rolling_resistance_torque_nm; each
cross-checked in test_vehicle.py / test_tire.py) piecewise per 2 ms control period with the same held
inputs. Wheels stay rolling (omega > 0: no stick regime), so the friction brake is simply -tau_b.
The motor torque is what the MCU delivers at the instantaneous motor speed (plant.motor.delivered_torque_nm:
the envelope, and regen faded out below the fade speed).

Measured (2 ms period, Radau rtol 1e-10):
- dry, 26.8 m/s, ~-0.1 slip for 2.5 s then 0.5 s coast: distance error 2e-10 relative, wheel speed
  error <= 1.4e-5 of the range, speed error <= 8e-6 m/s.
- dry, 8 m/s down to 0.5 m/s at ~-0.08 slip: distance error 5e-9 relative, wheel speed error
  <= 3.3e-5 of the range.
- regen alone (no friction brake) at full motor torque on slow wheels at 2 m/s, every surface: the
  wheels spin down into the regen fade and settle where the faded regen balances the road torque;
  wheel speed error <= 4.4e-4 rad/s in the period that enters the fade band, <= 1.5e-5 rad/s after.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from plant.equations import axle_loads_n, explicit_acceleration_mps2, rolling_resistance_torque_nm, slip_ratio
from plant.motor import delivered_torque_nm
from plant.tire import friction_coefficient
from plant.vehicle import PlantInputs, PlantState, VehicleModel
from plant_testkit import shipped_vehicle

PERIOD_S = 0.002
MOTOR_NM = -150.0   # regen shaft torque per motor, inside the power envelope at every speed below 27 m/s


class Reference:
    """Eq. 1-8 as an ODE right-hand side y = (V, omega_f, omega_r, x), inputs held over a period."""

    def __init__(self, vehicle, surface, floor_mps):
        self.v, self.s, self.floor = vehicle, surface, floor_mps
        self.radius = (vehicle.front_wheel.loaded_radius_m, vehicle.rear_wheel.loaded_radius_m)
        self.inertia = (vehicle.axle_inertia_kgm2("front"), vehicle.axle_inertia_kgm2("rear"))
        self.gear = (vehicle.front_motor.gear_ratio, vehicle.rear_motor.gear_ratio)
        self.motors = (vehicle.front_motor, vehicle.rear_motor)
        self.wheels = (vehicle.front_wheel, vehicle.rear_wheel)

    def rhs(self, _t, y, inputs):
        speed, omegas = y[0], (y[1], y[2])
        motor, brake = (inputs[0], inputs[1]), (inputs[2], inputs[3])
        mu = [friction_coefficient(slip_ratio(omegas[i], speed, self.radius[i], self.floor), self.s) for i in (0, 1)]
        accel = explicit_acceleration_mps2(speed, mu[0], mu[1], self.v.body)            # Eq. 12
        loads = axle_loads_n(accel, self.v.body)                                          # Eq. 3-4
        domega = []
        for i in (0, 1):
            roll = rolling_resistance_torque_nm(loads[i], speed, self.wheels[i], self.v.rolling_resistance)  # Eq. 8
            delivered = delivered_torque_nm(motor[i], self.gear[i] * omegas[i], self.motors[i])
            torque = (delivered * self.gear[i] - brake[i] - self.radius[i] * mu[i] * loads[i] - roll
                      - self.wheels[i].damping_nmspr * omegas[i])                          # Eq. 2, 5
            domega.append(torque / self.inertia[i])
        return [accel, domega[0], domega[1], speed]

    def steady_net_torques(self, speed, slip):
        """Axle brake torques that hold both axles at ``slip`` at ``speed`` (for designing the commands)."""
        mu = friction_coefficient(slip, self.s)
        accel = explicit_acceleration_mps2(speed, mu, mu, self.v.body)
        loads = axle_loads_n(accel, self.v.body)
        out = []
        for i in (0, 1):
            r, wheel = self.radius[i], self.wheels[i]
            omega = speed * (1 + slip) / r
            out.append(-r * mu * loads[i] - self.inertia[i] * accel * (1 + slip) / r
                       - rolling_resistance_torque_nm(loads[i], speed, wheel, self.v.rolling_resistance)
                       - wheel.damping_nmspr * omega)
        return out


def _command(tick, brake_ticks, net_f, net_r, gear):
    """Deterministic pattern: +-1.5 % torque ripple that changes every control period, then coasting."""
    if tick >= brake_ticks:
        return (0.0, 0.0, 0.0, 0.0)
    ripple = 1.0 + 0.01 * math.sin(2 * math.pi * tick / 37.0) + 0.001 * ((tick * 7919) % 11 - 5)
    # net brake torque = tau_b - tau_m*g with tau_m < 0: the friction brake supplies the rest
    return (MOTOR_NM, MOTOR_NM, (net_f + MOTOR_NM * gear) * ripple, (net_r + MOTOR_NM * gear) * ripple)


def _compare(surface_name, speed0, slip, brake_s, coast_s, stop_speed_mps):
    vehicle = shipped_vehicle()
    surface = vehicle.surface(surface_name)
    model = VehicleModel(vehicle, surface)
    ref = Reference(vehicle, surface, model.settings.slip_speed_floor_mps)
    net_f, net_r = ref.steady_net_torques(speed0, slip)
    gear = vehicle.front_motor.gear_ratio
    radius = vehicle.front_wheel.loaded_radius_m
    state = PlantState(speed0, speed0 / radius, speed0 / vehicle.rear_wheel.loaded_radius_m, 0.0, 0.5)
    y = np.array([state.speed_mps, state.omega_front_radps, state.omega_rear_radps, 0.0])
    plant_rows, ref_rows = [], []
    brake_ticks = round(brake_s / PERIOD_S)
    for tick in range(round((brake_s + coast_s) / PERIOD_S)):
        held = _command(tick, brake_ticks, net_f, net_r, gear)
        inputs = PlantInputs(*held)
        assert model.delivered_motor_torques(state, inputs) == (held[0], held[1])  # no envelope clamp
        state = model.step(state, inputs, PERIOD_S)
        solution = solve_ivp(ref.rhs, (tick * PERIOD_S, (tick + 1) * PERIOD_S), y, method="Radau", rtol=1e-10,
                             atol=[1e-10, 1e-9, 1e-9, 1e-10], args=(held,))
        assert solution.success
        y = solution.y[:, -1]
        assert y[1] > 0 and y[2] > 0, "the reference left the rolling regime"
        plant_rows.append((state.speed_mps, state.omega_front_radps, state.omega_rear_radps, state.distance_m))
        ref_rows.append(tuple(y))
        if y[0] < stop_speed_mps:
            break
    plant_rows, ref_rows = np.array(plant_rows), np.array(ref_rows)
    slips = [slip_ratio(w, v, radius, 0.1) for v, w in zip(ref_rows[:, 0], ref_rows[:, 1])]
    return plant_rows, ref_rows, slips


def _errors(plant_rows, ref_rows):
    distance = abs(plant_rows[-1, 3] / ref_rows[-1, 3] - 1.0)
    wheel = max(np.max(np.abs(plant_rows[:, i] - ref_rows[:, i])) / np.ptp(ref_rows[:, i]) for i in (1, 2))
    speed = np.max(np.abs(plant_rows[:, 0] - ref_rows[:, 0]))
    return distance, wheel, speed


def _distance_at_speed(rows, threshold):
    """Distance where V first drops below ``threshold``, linear between ticks."""
    index = int(np.argmax(rows[:, 0] < threshold))
    assert rows[index, 0] < threshold <= rows[index - 1, 0]
    v0, v1, x0, x1 = rows[index - 1, 0], rows[index, 0], rows[index - 1, 3], rows[index, 3]
    return x0 + (x1 - x0) * (v0 - threshold) / (v0 - v1)


def test_rk4_matches_radau_braking_at_minus_0_1_slip_then_coasting():
    # measured: distance 2e-10 rel, wheel speeds 1.4e-5 of range, V 8e-6 m/s
    plant_rows, ref_rows, slips = _compare("dry", 26.8, -0.1, 2.5, 0.5, stop_speed_mps=0.0)
    assert -0.11 < min(slips[: round(2.5 / PERIOD_S)]) < -0.09   # the braking phase really sat near -0.1
    assert ref_rows[-1, 0] < 4.0 and abs(slips[-1]) < 0.01       # slowed down, then rolled free
    distance, wheel, speed = _errors(plant_rows, ref_rows)
    assert distance < 5e-3 and wheel < 1e-2
    assert distance < 1e-7 and wheel < 1e-4 and speed < 1e-4      # what it actually achieves (margin ~10x)
    assert _distance_at_speed(plant_rows, 10.0) == pytest.approx(_distance_at_speed(ref_rows, 10.0), rel=1e-7)


def test_rk4_matches_radau_down_to_half_a_metre_per_second():
    # the stiff end: the wheel-slip time constant falls to ~0.07 ms at 0.5 m/s
    # measured: distance 5e-9 rel, wheel speeds 3.3e-5 of range
    plant_rows, ref_rows, slips = _compare("dry", 8.0, -0.08, 5.0, 0.0, stop_speed_mps=0.5)
    assert ref_rows[-1, 0] < 0.5 and min(slips) > -0.1
    distance, wheel, speed = _errors(plant_rows, ref_rows)
    assert distance < 5e-3 and wheel < 1e-2
    assert distance < 1e-6 and wheel < 3e-4 and speed < 1e-4
    assert _distance_at_speed(plant_rows, 1.0) == pytest.approx(_distance_at_speed(ref_rows, 1.0), rel=1e-6)


def test_substeps_grow_as_the_car_slows():
    vehicle = shipped_vehicle()
    model = VehicleModel(vehicle, vehicle.surface("dry"))
    fast = model.substep_count(PlantState(27.0, 27.0 / 0.37, 27.0 / 0.37, 0.0, 0.5), PERIOD_S)
    slow = model.substep_count(PlantState(0.5, 0.5 / 0.37, 0.5 / 0.37, 0.0, 0.5), PERIOD_S)
    assert fast >= 1 and slow > 10 * fast



def _regen_into_the_fade(surface_name, speed0, omega0, duration_s):
    """Full regen request on both motors, no friction brake: (plant rows, reference rows, vehicle)."""
    vehicle = shipped_vehicle()
    model = VehicleModel(vehicle, vehicle.surface(surface_name))
    ref = Reference(vehicle, vehicle.surface(surface_name), model.settings.slip_speed_floor_mps)
    state = PlantState(speed0, omega0, omega0, 0.0, 0.5)
    y = np.array([state.speed_mps, state.omega_front_radps, state.omega_rear_radps, 0.0])
    held = (-vehicle.front_motor.peak_torque_nm, -vehicle.rear_motor.peak_torque_nm, 0.0, 0.0)
    plant_rows, ref_rows = [], []
    for tick in range(round(duration_s / PERIOD_S)):
        state = model.step(state, PlantInputs(*held), PERIOD_S)
        solution = solve_ivp(ref.rhs, (tick * PERIOD_S, (tick + 1) * PERIOD_S), y, method="Radau", rtol=1e-10,
                             atol=[1e-10, 1e-9, 1e-9, 1e-10], args=(held,))
        assert solution.success
        y = solution.y[:, -1]
        plant_rows.append((state.speed_mps, state.omega_front_radps, state.omega_rear_radps, state.distance_m))
        ref_rows.append(tuple(y))
    return np.array(plant_rows), np.array(ref_rows), vehicle


@pytest.mark.parametrize("surface_name", ["dry", "wet", "snow", "ice"])
def test_rk4_matches_radau_as_regen_alone_stops_a_wheel_in_the_fade(surface_name):
    # 2 m/s, axles at 0.45 rad/s (motors at ~2x the fade speed), full regen and no friction brake: the
    # regen fades as the wheels slow and they settle where it balances the road torque, turning forwards.
    # measured: wheel speeds within 4.4e-4 rad/s in the period that enters the band (the kink of the
    # fade inside a substep), 1.5e-5 rad/s after it; V within 7e-8 m/s; distance 1.2e-8 relative
    plant_rows, ref_rows, vehicle = _regen_into_the_fade(surface_name, 2.0, 0.45, 0.1)
    fade_axle_radps = vehicle.rear_motor.regen_fade_speed_radps / vehicle.rear_motor.gear_ratio
    assert 0.0 < ref_rows[-1, 2] < fade_axle_radps and 0.0 < plant_rows[-1, 2] < fade_axle_radps
    assert ref_rows[:, 1:3].min() > 0.0 and plant_rows[:, 1:3].min() > 0.0
    wheel_error = np.max(np.abs(plant_rows[:, 1:3] - ref_rows[:, 1:3]), axis=1)
    assert wheel_error.max() < 1e-3 and wheel_error[3:].max() < 1e-4
    assert np.max(np.abs(plant_rows[:, 0] - ref_rows[:, 0])) < 1e-6
    assert plant_rows[-1, 3] == pytest.approx(ref_rows[-1, 3], rel=1e-7)
