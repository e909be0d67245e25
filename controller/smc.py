r"""Sliding-mode slip control: the net axle torque from Eq. 16-22, derived (not transcribed).

Derivation (braking, omega*r_w <= V, so Eq. 7 reads lambda = omega*r_w/V - 1):

    lambda' = (r_w/V) * (omega' - omega*V'/V)                                       (d/dt of Eq. 7)
    S = lambda_ref - lambda                                                          (Eq. 16)
    S' = lambda_ref' - (r_w/V) * (omega' - omega*V'/V)

Impose the reaching law S' = -k * sat(S/phi), with k = eta/V (proposed, Eq. 17) or k = eta
(traditional, Eq. 18):

    (r_w/V) * (omega' - omega*V'/V) = lambda_ref' + k*sat(S/phi)      (Eq. 19; the print has the
                                                                       opposite sign on the left)
    omega' = (V/r_w) * (lambda_ref' + k*sat) + omega*V'/V

and Eq. 2, J_w*omega' = tau_n - r_w*F_x - tau_roll - b_w*omega with tau_n = tau_m*g - tau_b, with
V' = f_1(V, omega_f, omega_r) from Eq. 12, gives the net torque

    tau_n = r_w*F_x + b_w*omega + tau_roll + J_w*omega*f_1/V + (J_w*V/r_w)*(lambda_ref' + k*sat)   (Eq. 20)

    u_SMC,x = r_w*F_x + b_w*omega + tau_roll + J_w*omega*f_1/V                       (Eq. 21; the print
                                                                       drops omega in J_w*f_1/V)
    u_SMC,S = (J_w/r_w) * (V*lambda_ref' + eta*sat(S/phi))     proposed, k = eta/V   (Eq. 22)
    u_SMC,S = (J_w*V/r_w) * (lambda_ref' + eta*sat(S/phi))     traditional, k = eta

lambda_ref' is taken as zero, as in the paper ("the derivative of the reference slip ratio is
small"): a finite-difference estimate would turn every pedal step into a one-tick torque spike.

Disturbance rejection: an unknown axle torque d adds -(r_w/(J_w*V))*d to S'. In the boundary
layer the sliding variable settles at S = -phi*r_w*d/(J_w*V*k): -phi*r_w*d/(J_w*eta) for the
proposed law above V_floor (no V), but -phi*r_w*d/(J_w*V*eta) for the traditional one, which
grows as the car slows.

Sampled every T, the proposed gain eta/V is floored at V_floor = eta*T/(g_max*phi), i.e.
k = eta/max(V, V_floor): the per-tick gain T*k/phi of the boundary layer stays <= g_max
(smc.max_gain_per_tick; see ControllerParams.gain_speed_floor_mps).
"""
from __future__ import annotations

from dataclasses import dataclass

from controller.records import fast_init
from plant.equations import axle_loads_n, explicit_acceleration_mps2, rolling_resistance_torque_nm, slip_ratio
from plant.params import SurfaceParams, VehicleParams
from plant.tire import friction_coefficient


@fast_init
@dataclass(frozen=True)
class AxleSmcTerms:
    slip: float           # lambda seen by the controller [-]
    sliding: float        # sliding variable S = lambda_ref - lambda [-]
    u_state_nm: float     # u_SMC,x [N*m]
    u_sliding_nm: float   # u_SMC,S [N*m]

    @property
    def net_torque_nm(self) -> float:
        """tau_n = u_SMC,x + u_SMC,S (Eq. 20) [N*m]."""
        return self.u_state_nm + self.u_sliding_nm


def saturation(value: float) -> float:
    """sat(.) of Eq. 17: clamp to [-1, 1]."""
    return -1.0 if value <= -1.0 else (1.0 if value >= 1.0 else value)


def reaching_rate_per_s(law: str, speed_mps: float, eta_mps2: float, eta_traditional_per_s: float,
                        gain_speed_floor_mps: float) -> float:
    """k in S' = -k*sat(S/phi): eta/max(V, V_floor) (proposed, Eq. 17) or eta_trad (Eq. 18) [1/s]."""
    if law == "proposed":   # max(V, V_floor) written out: the operand max() returns, without its call
        return eta_mps2 / (gain_speed_floor_mps if gain_speed_floor_mps > speed_mps else speed_mps)
    return eta_traditional_per_s


def axle_terms(*, speed_mps: float, omega_front_radps: float, omega_rear_radps: float, slip_ref: float,
               reaching_rate: float, boundary_layer: float, model: VehicleParams, surface: SurfaceParams,
               slip_speed_floor_mps: float, inertias_kgm2: tuple[float, float] | None = None
               ) -> tuple[AxleSmcTerms, AxleSmcTerms]:
    """Eq. 16, 20-22 for both axles from the measured state and the controller's own model.

    ``inertias_kgm2``: the model's (front, rear) J_w if already known (ControllerParams.axle_inertias_kgm2)."""
    if inertias_kgm2 is None:
        inertias_kgm2 = model.axle_inertia_kgm2("front"), model.axle_inertia_kgm2("rear")
    body, front_wheel, rear_wheel = model.body, model.front_wheel, model.rear_wheel
    radius_f = front_wheel.loaded_radius_m
    radius_r = rear_wheel.loaded_radius_m
    slip_f = slip_ratio(omega_front_radps, speed_mps, radius_f, slip_speed_floor_mps)   # Eq. 7
    slip_r = slip_ratio(omega_rear_radps, speed_mps, radius_r, slip_speed_floor_mps)
    mu_f = friction_coefficient(slip_f, surface)                                        # Eq. 6
    mu_r = friction_coefficient(slip_r, surface)
    accel = explicit_acceleration_mps2(speed_mps, mu_f, mu_r, body)                    # f_1, Eq. 12
    load_f, load_r = axle_loads_n(accel, body)                                          # Eq. 3-4
    speed = slip_speed_floor_mps if slip_speed_floor_mps > speed_mps else speed_mps     # max(V, floor), written out
    rolling = model.rolling_resistance
    front_inertia, rear_inertia = inertias_kgm2
    return (_axle(slip_f, mu_f, load_f, omega_front_radps, radius_f, front_wheel, front_inertia,
                  speed_mps, speed, accel, slip_ref, reaching_rate, boundary_layer, rolling),
            _axle(slip_r, mu_r, load_r, omega_rear_radps, radius_r, rear_wheel, rear_inertia,
                  speed_mps, speed, accel, slip_ref, reaching_rate, boundary_layer, rolling))


def _axle(slip, mu, load, omega, radius, wheel, inertia, speed_mps, speed, accel, slip_ref, reaching_rate,
          boundary_layer, rolling_params) -> AxleSmcTerms:
    """One axle's Eq. 16, 21, 22 (``speed``: V floored for the divisions)."""
    rolling = rolling_resistance_torque_nm(load, speed_mps, wheel, rolling_params)       # Eq. 8
    u_state = radius * mu * load + wheel.damping_nmspr * omega + rolling + inertia * omega * accel / speed  # Eq. 21
    sliding_value = slip_ref - slip                                                      # Eq. 16
    value = sliding_value / boundary_layer                                               # sat(.) of Eq. 17
    sat = -1.0 if value <= -1.0 else (1.0 if value >= 1.0 else value)
    u_sliding = inertia * speed / radius * reaching_rate * sat                           # Eq. 22
    return AxleSmcTerms(slip, sliding_value, u_state, u_sliding)
