"""Sliding-mode law (Eq. 16-22): the state term, the derivation, the gain floor, and the closed loop.

The derivation is checked twice: algebraically (the net torque plugged into an independent Eq. 2
and Eq. 12 gives S' = -k*sat(S/phi) exactly) and in closed loop on the plant (the sliding
variable in the trace moves by -T*k*sat(S_k/phi) per tick), with a printed-Eq.-20 and a
sign-flipped law shown to fail the same closed-loop check.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import controller.brake_controller as brake_controller
from controller import smc
from controller.smc import axle_terms, reaching_rate_per_s, saturation
from ecu_test_support import (SURFACES, closed_loop, ecu_params, indep_f1, indep_loads, indep_mu, indep_rolling_nm,
                              sliding_rate_residual)

SLIP_FLOOR = 0.1


def _terms(params, speed, slip_f, slip_r, slip_ref, rate):
    model = params.model
    return axle_terms(speed_mps=speed, omega_front_radps=speed * (1 + slip_f) / model.front_wheel.loaded_radius_m,
                      omega_rear_radps=speed * (1 + slip_r) / model.rear_wheel.loaded_radius_m, slip_ref=slip_ref,
                      reaching_rate=rate, boundary_layer=params.smc.boundary_layer, model=model,
                      surface=params.surface, slip_speed_floor_mps=SLIP_FLOOR)


def _independent_axle(params, speed, slip_f, slip_r):
    """Per axle: (omega, r_w, J_w, b_w, r_w*F_x, tau_roll) and f_1, from the independent model."""
    model = params.model
    body = model.body
    mu_f, mu_r = indep_mu(slip_f, params.surface), indep_mu(slip_r, params.surface)
    accel = indep_f1(speed, mu_f, mu_r, body)                                    # Eq. 12 (corrected)
    load_f, load_r = indep_loads(accel, body)                                    # Eq. 3-4
    axles = []
    for slip, mu, load, wheel, motor in ((slip_f, mu_f, load_f, model.front_wheel, model.front_motor),
                                         (slip_r, mu_r, load_r, model.rear_wheel, model.rear_motor)):
        radius = wheel.loaded_radius_m
        inertia = 2 * wheel.wheel_inertia_kgm2 + motor.rotor_inertia_kgm2 * motor.gear_ratio ** 2
        omega = speed * (1 + slip) / radius
        axles.append((omega, radius, inertia, wheel.damping_nmspr, radius * mu * load,
                      indep_rolling_nm(load, speed, wheel, model.rolling_resistance)))
    return axles, accel


_states = dict(speed=st.floats(2.0, 45.0), slip_f=st.floats(-1.0, 0.0), slip_r=st.floats(-1.0, 0.0),
               surface_name=st.sampled_from(SURFACES))


@settings(max_examples=200, deadline=None)
@given(**_states)
def test_state_term_matches_eq21_from_eq2_and_eq12(speed, slip_f, slip_r, surface_name):
    params = ecu_params(surface_name)
    front, rear = _terms(params, speed, slip_f, slip_r, -0.1, 1.0)
    axles, accel = _independent_axle(params, speed, slip_f, slip_r)
    for terms, (omega, _, inertia, damping, road, rolling) in zip((front, rear), axles):
        expected = road + damping * omega + rolling + inertia * omega * accel / speed    # Eq. 21 (with omega)
        assert terms.u_state_nm == pytest.approx(expected, rel=1e-9, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(slip_ref=st.floats(-0.35, 0.0), law=st.sampled_from(("proposed", "traditional")), **_states)
def test_net_torque_in_eq2_gives_the_reaching_law(speed, slip_f, slip_r, surface_name, slip_ref, law):
    """Derivation check: tau_n into Eq. 2, V' from Eq. 12, d/dt of Eq. 7 -> S' = -k*sat(S/phi)."""
    params = ecu_params(surface_name, law)
    eta, phi = params.smc.eta_mps2, params.smc.boundary_layer
    k = eta / max(speed, params.gain_speed_floor_mps) if law == "proposed" else eta / params.smc.traditional_gain_match_speed_mps
    front, rear = _terms(params, speed, slip_f, slip_r, slip_ref, k)
    axles, accel = _independent_axle(params, speed, slip_f, slip_r)
    for terms, slip, (omega, radius, inertia, damping, road, rolling) in zip((front, rear), (slip_f, slip_r), axles):
        omega_dot = (terms.net_torque_nm - road - rolling - damping * omega) / inertia      # Eq. 2
        slip_dot = radius / speed * (omega_dot - omega * accel / speed)                     # d/dt Eq. 7 (braking)
        sliding = slip_ref - slip                                                           # Eq. 16
        assert terms.sliding == pytest.approx(sliding, abs=1e-12)
        commanded = -k * max(-1.0, min(1.0, sliding / phi))
        assert -slip_dot == pytest.approx(commanded, abs=1e-7 * max(1.0, k))


def test_sliding_term_is_speed_independent_above_the_floor_only():
    """Eq. 22, proposed: u_SMC,S = (J_w/r_w)*eta*sat above V_floor, J_w*V/r_w*(eta/V_floor)*sat below."""
    params = ecu_params("dry")
    eta, floor = params.smc.eta_mps2, params.gain_speed_floor_mps
    model = params.model
    j_over_r = model.axle_inertia_kgm2("front") / model.front_wheel.loaded_radius_m
    for speed in (12.0, 20.0, 40.0):
        rate = reaching_rate_per_s("proposed", speed, eta, params.eta_traditional_per_s, floor)
        front, _ = _terms(params, speed, -0.05, -0.05, -0.15, rate)   # S = -0.1 = -phi: sat = -1
        assert front.u_sliding_nm == pytest.approx(-j_over_r * eta, rel=1e-12)
    for speed in (2.0, 4.0):
        rate = reaching_rate_per_s("proposed", speed, eta, params.eta_traditional_per_s, floor)
        front, _ = _terms(params, speed, -0.05, -0.05, -0.15, rate)
        assert front.u_sliding_nm == pytest.approx(-j_over_r * eta * speed / floor, rel=1e-12)


def test_gain_floor_follows_the_dbc_period():
    params = ecu_params("dry")
    assert params.control_period_s == pytest.approx(0.002)
    # V_floor = eta*T/(g_max*phi) = 200 * 0.002 / (0.35 * 0.1)
    assert params.gain_speed_floor_mps == pytest.approx(0.4 / 0.035, rel=1e-12)


@pytest.mark.parametrize("eps", [1e-9, 1e-6, 1e-3])
def test_reaching_rate_floor_swept_at_v_floor(eps):
    eta, eta_trad, floor = 200.0, 7.45, 8.0
    assert reaching_rate_per_s("proposed", floor + eps, eta, eta_trad, floor) == pytest.approx(eta / (floor + eps), rel=1e-14)
    assert reaching_rate_per_s("proposed", floor - eps, eta, eta_trad, floor) == eta / floor
    assert reaching_rate_per_s("proposed", floor, eta, eta_trad, floor) == eta / floor
    assert reaching_rate_per_s("proposed", 0.0, eta, eta_trad, floor) == eta / floor
    assert reaching_rate_per_s("proposed", 26.8224, eta, eta_trad, floor) == pytest.approx(200.0 / 26.8224)
    for speed in (0.0, floor - eps, floor + eps, 30.0):
        assert reaching_rate_per_s("traditional", speed, eta, eta_trad, floor) == eta_trad


@pytest.mark.parametrize("eps", [1e-12, 1e-6])
def test_saturation_at_plus_minus_one(eps):
    assert saturation(1.0 + eps) == 1.0
    assert saturation(1.0) == 1.0
    assert saturation(1.0 - eps) == pytest.approx(1.0 - eps, abs=1e-15) and saturation(1.0 - eps) < 1.0
    assert saturation(-1.0 - eps) == -1.0
    assert saturation(-1.0) == -1.0
    assert saturation(-1.0 + eps) == pytest.approx(-1.0 + eps, abs=1e-15) and saturation(-1.0 + eps) > -1.0
    assert saturation(0.0) == 0.0
    assert saturation(0.37) == 0.37
    assert saturation(-50.0) == -1.0


# --- closed loop: the derivation on the plant -------------------------------------------------------
#
# The ECU holds its torque over the 2 ms tick while the plant integrates. Inside a tick the tyre
# force moves with the slip, so the realised step deviates from T*S'(t_k) by about
# T/(2*tau_w) of the step, tau_w = J_w*V/(r_w^2*F_z*mu'(lambda)) the wheel-slip time constant.
# Near the tyre peak (where the controller works, and everywhere on the locked-wheel recovery)
# mu' is small and the deviation measured below is <= 0.4 % of the step (<= 0.03 1/s absolute);
# on the steep linear part (lambda ~ 0 at the very start of an emergency stop, tau_w ~ 5 ms at
# 27 m/s) it reaches 20 %, so those first ticks are left out of the emergency check.
# Tolerance: 2 % of the commanded rate + 0.05 1/s (1e-4 of S per tick). It catches
# - a flipped sign on u_SMC,S: the error is 2x the commanded rate while reaching (7.5 1/s);
# - the printed Eq. 20 (J_w*f_1/V without omega): an unmodelled torque J_w*f_1*(omega-1)/V, i.e.
#   an S' bias of ~ f_1/V = 0.36 1/s at 27 m/s and 3.2 1/s at 2 m/s.
REL_TOL = 0.02
ABS_TOL_PER_S = 0.05
CHECK_MIN_SPEED_MPS = 2.0


def _residual_excess(result, params, *, skip_until_inside: float | None = None, min_speed: float = CHECK_MIN_SPEED_MPS):
    """max over both axles of |measured - commanded| - tolerance (<= 0 means the law holds)."""
    worst = -math.inf
    for axle in ("front", "rear"):
        speed, sliding, measured, commanded, index = sliding_rate_residual(result, params, axle)
        keep = speed > min_speed
        if skip_until_inside is not None:
            inside = np.nonzero(np.abs(sliding) < skip_until_inside * params.smc.boundary_layer)[0]
            keep &= np.arange(len(speed)) >= inside[0]
        excess = np.abs(measured - commanded) - (REL_TOL * np.abs(commanded) + ABS_TOL_PER_S)
        worst = max(worst, float(excess[keep].max()))
    return worst


def _assert_net_torque_delivered(result, setup):
    """The check needs the requested tau_n to reach the wheel: no split or envelope saturation."""
    trace = result.trace
    smc_mode = trace["mode"] == 3
    vehicle = setup.vehicle
    for axle, motor, capacity in (("front", vehicle.front_motor, vehicle.friction_brake.max_torque_front_nm),
                                  ("rear", vehicle.rear_motor, vehicle.friction_brake.max_torque_rear_nm)):
        delivered = motor.gear_ratio * trace[f"torque_motor_{axle}_nm"] - trace[f"torque_friction_{axle}_nm"]
        np.testing.assert_allclose(delivered[smc_mode], trace[f"torque_net_{axle}_nm"][smc_mode], rtol=1e-9, atol=1e-6)
        motor_speed = np.abs(trace[f"omega_{axle}_radps"][smc_mode]) * motor.gear_ratio
        envelope = np.minimum(motor.peak_torque_nm, motor.peak_power_w / np.maximum(motor_speed, 1e-9))
        assert np.all(np.abs(trace[f"torque_motor_{axle}_nm"][smc_mode]) <= envelope + 1e-9)
        assert np.all(trace[f"torque_friction_{axle}_nm"][smc_mode] < capacity)


@pytest.mark.parametrize("surface_name", ["dry", "snow"])
@pytest.mark.parametrize("law", ["proposed", "traditional"])
def test_closed_loop_locked_recovery_follows_the_reaching_law(law, surface_name):
    result, setup = closed_loop("locked", surface_name, law, noise=False)
    _assert_net_torque_delivered(result, setup)
    speed, sliding, measured, commanded, _ = sliding_rate_residual(result, setup.controller, "front")
    assert sliding[0] > setup.controller.smc.boundary_layer   # starts outside the layer: reaching phase is checked
    assert _residual_excess(result, setup.controller) <= 0.0


@pytest.mark.parametrize("law", ["proposed", "traditional"])
def test_closed_loop_emergency_follows_the_reaching_law_once_near_the_peak(law):
    result, setup = closed_loop("emergency", "dry", law, noise=False)
    _assert_net_torque_delivered(result, setup)
    assert _residual_excess(result, setup.controller, skip_until_inside=0.3) <= 0.0
    # the skipped first ticks (steep tyre, lambda ~ 0) are where the ZOH deviation is large: measured < 25 %
    speed, sliding, measured, commanded, _ = sliding_rate_residual(result, setup.controller, "front")
    assert measured[0] / commanded[0] == pytest.approx(0.81, abs=0.05)


def _printed_eq20(real):
    """The printed Eq. 20/21: J_w*f_1/V instead of J_w*omega*f_1/V (the omega is missing)."""
    def wrong(**kw):
        front, rear = real(**kw)
        model = kw["model"]
        speed = max(kw["speed_mps"], kw["slip_speed_floor_mps"])
        accel = indep_f1(kw["speed_mps"], indep_mu(front.slip, kw["surface"]), indep_mu(rear.slip, kw["surface"]),
                         model.body)
        out = []
        for terms, omega, axle in ((front, kw["omega_front_radps"], "front"), (rear, kw["omega_rear_radps"], "rear")):
            inertia = model.axle_inertia_kgm2(axle)
            out.append(dataclasses.replace(terms, u_state_nm=terms.u_state_nm - inertia * omega * accel / speed
                                           + inertia * accel / speed))
        return tuple(out)
    return wrong


def _flipped_sign(real):
    def wrong(**kw):
        return tuple(dataclasses.replace(t, u_sliding_nm=-t.u_sliding_nm) for t in real(**kw))
    return wrong


@pytest.mark.parametrize("make_wrong,min_excess", [(_printed_eq20, 0.25), (_flipped_sign, 5.0)],
                         ids=["printed-eq20-no-omega", "flipped-sign"])
def test_closed_loop_check_rejects_a_wrong_law(monkeypatch, make_wrong, min_excess):
    monkeypatch.setattr(brake_controller, "axle_terms", make_wrong(smc.axle_terms))
    result, setup = closed_loop("locked", "dry", "proposed", noise=False)
    assert _residual_excess(result, setup.controller) > min_excess
    # and already at highway speed, not only where f_1/V is large
    assert _residual_excess(result, setup.controller, min_speed=15.0) > min_excess / 2


# --- disturbance: boundary-layer equilibrium S = -phi*r_w*d/(J_w*V*k) --------------------------------

DISTURBANCE_NM = -300.0


@pytest.fixture(scope="module")
def disturbed_runs():
    return {law: closed_loop("emergency", "dry", law, disturbance_nm=DISTURBANCE_NM, noise=False)
            for law in ("proposed", "traditional")}


def _sliding_at(result, speed_mps):
    trace = result.trace
    i = int(np.argmin(np.abs(trace["speed_mps"] - speed_mps)))
    assert abs(trace["speed_mps"][i] - speed_mps) < 0.05 and trace["mode"][i] == 3
    return trace["speed_mps"][i], trace["sliding_front"][i], trace["sliding_rear"][i]


@pytest.mark.parametrize("speed_mps", [25.0, 20.0, 12.0, 9.0, 6.0, 4.0, 3.0, 2.0])
def test_proposed_disturbance_equilibrium(disturbed_runs, speed_mps):
    result, setup = disturbed_runs["proposed"]
    vehicle, params = setup.vehicle, setup.controller
    r_w, j_w = vehicle.front_wheel.loaded_radius_m, vehicle.axle_inertia_kgm2("front")
    phi, eta, floor = params.smc.boundary_layer, params.smc.eta_mps2, params.gain_speed_floor_mps
    speed, s_front, s_rear = _sliding_at(result, speed_mps)
    if speed >= floor:
        expected = phi * r_w * abs(DISTURBANCE_NM) / (j_w * eta)                 # no V
    else:
        expected = phi * r_w * abs(DISTURBANCE_NM) / (j_w * speed * eta / floor)
    assert 0.0 < expected < phi
    # a braking disturbance (d < 0) pushes the wheel past the reference: S = lambda_ref - lambda > 0
    assert s_front == pytest.approx(expected, rel=0.10)
    assert s_rear == pytest.approx(expected, rel=0.10)


@pytest.mark.parametrize("speed_mps", [20.0, 12.0, 6.0, 3.0])
def test_traditional_disturbance_equilibrium_grows_as_the_car_slows(disturbed_runs, speed_mps):
    result, setup = disturbed_runs["traditional"]
    vehicle, params = setup.vehicle, setup.controller
    r_w, j_w = vehicle.front_wheel.loaded_radius_m, vehicle.axle_inertia_kgm2("front")
    eta_trad = params.smc.eta_mps2 / params.smc.traditional_gain_match_speed_mps
    speed, s_front, s_rear = _sliding_at(result, speed_mps)
    expected = params.smc.boundary_layer * r_w * abs(DISTURBANCE_NM) / (j_w * speed * eta_trad)
    assert 0.0 < expected < params.smc.boundary_layer
    assert s_front == pytest.approx(expected, rel=0.10)
    assert s_rear == pytest.approx(expected, rel=0.10)


def test_proposed_equilibrium_is_flat_above_the_floor(disturbed_runs):
    result, _ = disturbed_runs["proposed"]
    s_high = _sliding_at(result, 25.0)[1]
    s_low = _sliding_at(result, 12.0)[1]      # just above V_floor = 11.4 m/s
    assert s_low == pytest.approx(s_high, rel=0.01)
    s_traditional_high = _sliding_at(disturbed_runs["traditional"][0], 25.0)[1]
    s_traditional_low = _sliding_at(disturbed_runs["traditional"][0], 12.0)[1]
    assert s_traditional_low / s_traditional_high == pytest.approx(25.0 / 12.0, rel=0.05)
