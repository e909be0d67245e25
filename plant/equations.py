"""The vehicle model's algebra (Eq. 3-4, 7, 8, 12), shared by the plant's integrator and the ECU.

Pure functions of parameters and values: no state, no integrator. ``plant.vehicle`` integrates
them; ``controller.smc`` evaluates them on its own copy of the parameters (its model), so the
ECU imports this module and never the plant's integrator, driver, sensors or scenarios.

Corrections to the printed equations (derived, and checked in tests/plant/test_vehicle.py):
- Eq. 4: F_z,r = M/l_0 * (g*l_f + V'*h_c)  (the print has l_r; the loads must sum to M*g).
- Eq. 12: substituting Eq. 3-5 into Eq. 1 gives
      V' = (g*(l_r*mu_f + l_f*mu_r) - 0.5*l_0*rho*C_d*A*V|V|/M) / (l_0 + h_c*(mu_f - mu_r));
  the print lacks g on the mu terms, 1/M on the drag term, and swaps l_f/l_r.
Rolling resistance acts on the wheels (Eq. 2), not on the body (Eq. 1), as in the paper.
"""
from __future__ import annotations

import math

from plant.params import BodyParams, RollingResistanceParams, SurfaceParams, WheelParams
from plant.tire import peak_friction


def slip_ratio(omega_radps: float, speed_mps: float, radius_m: float, speed_floor_mps: float) -> float:
    """Longitudinal slip, Eq. 7: (omega*r - V) / max(|omega*r|, |V|, floor) [-].

    The floor keeps the ratio finite at standstill (V -> 0 and omega -> 0): below it the
    slip goes linearly to zero instead of to 0/0.
    """
    wheel_speed = omega_radps * radius_m
    return (wheel_speed - speed_mps) / max(abs(wheel_speed), abs(speed_mps), speed_floor_mps)


def axle_loads_n(acceleration_mps2: float, body: BodyParams) -> tuple[float, float]:
    """(F_z,f, F_z,r) with longitudinal weight transfer, Eq. 3 and corrected Eq. 4 [N]."""
    scale = body.load_scale_kgpm                                               # M / l_0
    transfer = acceleration_mps2 * body.cg_height_m
    front = scale * (body.gravity_mps2 * body.cg_to_rear_axle_m - transfer)   # Eq. 3
    rear = scale * (body.gravity_mps2 * body.cg_to_front_axle_m + transfer)   # Eq. 4 (corrected)
    return front, rear


def rolling_resistance_torque_nm(load_n: float, speed_mps: float, wheel: WheelParams,
                                 rolling: RollingResistanceParams) -> float:
    """tau_roll = F_z^alpha * P^beta * (a + b|V| + c V^2) * tanh(4V) * r_w, Eq. 8 [N*m]."""
    if load_n <= 0.0:
        return 0.0
    speed = abs(speed_mps)
    return (load_n ** rolling.load_exponent * wheel.tire_pressure_pa ** rolling.pressure_exponent
            * (rolling.coefficient_a + rolling.coefficient_b_spm * speed + rolling.coefficient_c_s2pm2 * speed * speed)
            * saturating_tanh(4.0 * speed_mps) * wheel.loaded_radius_m)


def saturating_tanh(value: float) -> float:
    """tanh, short-cut where it equals +-1 in double precision (|x| > 19.1); Eq. 8's tanh(4V)."""
    if value > 19.1:
        return 1.0
    if value < -19.1:
        return -1.0
    return math.tanh(value)


def explicit_acceleration_mps2(speed_mps: float, mu_front: float, mu_rear: float, body: BodyParams) -> float:
    """V' = f_1(V, omega_f, omega_r), the explicit form of Eq. 1 with Eq. 3-5 (corrected Eq. 12)."""
    l0 = body.wheelbase_m
    numerator = (body.gravity_mps2 * (body.cg_to_rear_axle_m * mu_front + body.cg_to_front_axle_m * mu_rear)
                 - l0 * body.drag_force_n(speed_mps) / body.mass_kg)
    return numerator / (l0 + body.cg_height_m * (mu_front - mu_rear))


def ideal_stopping_distance_m(initial_speed_mps: float, body: BodyParams, surface: SurfaceParams) -> float:
    """Both axles at the tyre-curve peak the whole way, plus aerodynamic drag (Eq. 1) [m].

    M*V' = -(mu_max*M*g + k*M*V^2) with k = rho*C_d*A/(2M) integrates to
    x = ln(1 + k*V0^2/(mu_max*g)) / (2k). Rolling resistance acts on the wheels, not the body.
    """
    mu_g = peak_friction(surface) * body.gravity_mps2
    k = 0.5 * body.air_density_kgpm3 * body.drag_coefficient * body.frontal_area_m2 / body.mass_kg
    return math.log1p(k * initial_speed_mps ** 2 / mu_g) / (2.0 * k)
