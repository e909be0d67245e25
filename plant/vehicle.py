"""Longitudinal two-axle vehicle model (Eq. 1-8, 12) and its integrator.

States: vehicle speed V [m/s], front and rear axle speeds omega_f, omega_r [rad/s], distance
travelled [m] and battery state of charge [0..1].

Corrections to the printed equations (derived, and checked in tests/plant):
- Eq. 4: F_z,r = M/l_0 * (g*l_f + V'*h_c)  (the print has l_r; the loads must sum to M*g).
- Eq. 12: substituting Eq. 3-5 into Eq. 1 gives
      V' = (g*(l_r*mu_f + l_f*mu_r) - 0.5*l_0*rho*C_d*A*V|V|/M) / (l_0 + h_c*(mu_f - mu_r));
  the print lacks g on the mu terms, 1/M on the drag term, and swaps l_f/l_r.
Rolling resistance acts on the wheels (Eq. 2), not on the body (Eq. 1), as in the paper.

Integration. The wheel-slip dynamics are stiff at low speed: linearising Eq. 2 about a rolling
wheel, d(omega')/d(omega) = -r_w^2 * F_z * mu'(lambda) / (J_w * V), a time constant
J_w*V/(r_w^2*F_z*mu') that is ~4 ms at 27 m/s and ~0.15 ms at 1 m/s for this car. The model is
advanced by classical RK4 with a substep h <= k * tau_min, where tau_min uses the steepest
slope of the tyre curve (B*C*D) and the present axle loads. RK4's real-axis stability limit
is h*|lambda| < 2.79; k = 1.5 keeps it stable with margin and its error in the slow modes at
fourth order, and the cost (many substeps) is only paid in the last metres of a stop. This
beats an implicit method here: the Jacobian changes sign across the tyre peak (the unstable
branch) where implicit Euler would add artificial damping, and the explicit scheme keeps the
friction-brake stick logic exact (below). The test in tests/plant/test_integration.py checks it
against scipy's Radau at rtol 1e-9.

Friction brakes oppose rotation and never drive a wheel backwards: a wheel at omega = 0 stays
locked while |other torques| <= tau_b (stick), and a substep that would carry a braked wheel
through zero ends at zero (no chattering through zero). The vehicle does not reverse.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from plant.battery import CellTable, electrical_power_w, operating_point, soc_rate_per_s
from plant.motor import clamp_to_machine_envelope
from plant.params import BodyParams, RollingResistanceParams, SurfaceParams, VehicleParams, WheelParams
from plant.tire import friction_coefficient, friction_slope, max_slope


# --- Eq. 7, 3-4, 8, 12 as pure functions ---------------------------------------------------------


def slip_ratio(omega_radps: float, speed_mps: float, radius_m: float, speed_floor_mps: float) -> float:
    """Longitudinal slip, Eq. 7: (omega*r - V) / max(|omega*r|, |V|, floor) [-].

    The floor keeps the ratio finite at standstill (V -> 0 and omega -> 0): below it the
    slip goes linearly to zero instead of to 0/0.
    """
    wheel_speed = omega_radps * radius_m
    return (wheel_speed - speed_mps) / max(abs(wheel_speed), abs(speed_mps), speed_floor_mps)


def axle_loads_n(acceleration_mps2: float, body: BodyParams) -> tuple[float, float]:
    """(F_z,f, F_z,r) with longitudinal weight transfer, Eq. 3 and corrected Eq. 4 [N]."""
    scale = body.mass_kg / body.wheelbase_m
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
            * _tanh(4.0 * speed_mps) * wheel.loaded_radius_m)


def _tanh(value: float) -> float:
    """tanh, short-cut where it equals +-1 in double precision (|x| > 19.1)."""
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
    """Both axles at the tyre-curve peak the whole way, plus aerodynamic drag [m].

    M*V' = -(mu_max*M*g + k*M*V^2) with k = rho*C_d*A/(2M) integrates to
    x = ln(1 + k*V0^2/(mu_max*g)) / (2k). Rolling resistance acts on the wheels, not the body.
    """
    from plant.tire import peak_friction

    mu_g = peak_friction(surface) * body.gravity_mps2
    k = 0.5 * body.air_density_kgpm3 * body.drag_coefficient * body.frontal_area_m2 / body.mass_kg
    return math.log1p(k * initial_speed_mps ** 2 / mu_g) / (2.0 * k)


# --- state and inputs ----------------------------------------------------------------------------


@dataclass(frozen=True)
class PlantState:
    speed_mps: float
    omega_front_radps: float
    omega_rear_radps: float
    distance_m: float
    soc: float


@dataclass(frozen=True)
class PlantInputs:
    """What acts on the plant during one control period (held constant over it)."""

    motor_torque_front_nm: float     # motor shaft torque request (the MCU clamps it to its envelope)
    motor_torque_rear_nm: float
    friction_torque_front_nm: float  # friction brake axle torque request (>= 0)
    friction_torque_rear_nm: float
    disturbance_front_nm: float = 0.0  # unknown axle torque, positive = driving
    disturbance_rear_nm: float = 0.0


@dataclass(frozen=True)
class PlantOutputs:
    """Algebraic quantities at a state (for sensors, traces and tests)."""

    slip_front: float
    slip_rear: float
    acceleration_mps2: float
    load_front_n: float
    load_rear_n: float
    force_front_n: float
    force_rear_n: float
    battery_current_a: float
    battery_voltage_v: float
    friction_power_w: float
    motor_torque_front_nm: float     # delivered (clamped) shaft torques
    motor_torque_rear_nm: float
    friction_torque_front_nm: float  # applied friction torque magnitude (<= request when stuck)
    friction_torque_rear_nm: float


@dataclass(frozen=True)
class IntegratorSettings:
    """Numerical settings of :class:`VehicleModel` (not physics)."""

    substep_factor: float = 1.5          # h <= factor * fastest wheel-slip time constant
    slip_speed_floor_mps: float = 0.5    # the floor in the Eq. 7 denominator
    max_substeps: int = 20000
    slip_window_per_step: float = 0.05   # slips assumed reachable within one control period (checked)


@dataclass(frozen=True, slots=True)
class _Constants:
    """Flattened parameters of the hot derivative evaluation."""

    slip_floor: float
    r_f: float
    r_r: float
    j_f: float
    j_r: float
    b_f: float
    b_r: float
    g_f: float
    g_r: float
    b: float
    c: float
    e: float
    mu_peak: float
    drag_coefficient: float
    g: float
    l_f: float
    l_r: float
    l0: float
    h: float
    mass: float
    load_scale: float
    rr_a: float
    rr_b: float
    rr_c: float
    rr_alpha: float
    rr_pressure_f: float
    rr_pressure_r: float


class VehicleModel:
    """The plant on one surface: pure functions of (state, inputs), no hidden mutable state."""

    def __init__(self, vehicle: VehicleParams, surface: SurfaceParams,
                 settings: IntegratorSettings = IntegratorSettings()):
        self.vehicle = vehicle
        self.surface = surface
        self.settings = settings
        self.cells = CellTable.of(vehicle)
        body = vehicle.body
        self._body = body
        self._r_f = vehicle.front_wheel.loaded_radius_m
        self._r_r = vehicle.rear_wheel.loaded_radius_m
        self._j_f = vehicle.axle_inertia_kgm2("front")
        self._j_r = vehicle.axle_inertia_kgm2("rear")
        self._b_f = vehicle.front_wheel.damping_nmspr
        self._b_r = vehicle.rear_wheel.damping_nmspr
        self._g_f = vehicle.front_motor.gear_ratio
        self._g_r = vehicle.rear_motor.gear_ratio
        self._slope_max = max_slope(surface)
        rolling = vehicle.rolling_resistance
        self._c = _Constants(
            slip_floor=settings.slip_speed_floor_mps, r_f=self._r_f, r_r=self._r_r, j_f=self._j_f, j_r=self._j_r,
            b_f=self._b_f, b_r=self._b_r, g_f=self._g_f, g_r=self._g_r, b=surface.stiffness_b, c=surface.shape_c,
            e=surface.curvature_e, mu_peak=surface.mu_scale * surface.peak_d,
            drag_coefficient=0.5 * body.air_density_kgpm3 * body.drag_coefficient * body.frontal_area_m2,
            g=body.gravity_mps2, l_f=body.cg_to_front_axle_m, l_r=body.cg_to_rear_axle_m, l0=body.wheelbase_m,
            h=body.cg_height_m, mass=body.mass_kg, load_scale=body.mass_kg / body.wheelbase_m,
            rr_a=rolling.coefficient_a, rr_b=rolling.coefficient_b_spm, rr_c=rolling.coefficient_c_s2pm2,
            rr_alpha=rolling.load_exponent,
            rr_pressure_f=vehicle.front_wheel.tire_pressure_pa ** rolling.pressure_exponent,
            rr_pressure_r=vehicle.rear_wheel.tire_pressure_pa ** rolling.pressure_exponent)

    # -- algebra ---------------------------------------------------------------------------------

    def delivered_motor_torques(self, state: PlantState, inputs: PlantInputs) -> tuple[float, float]:
        """The MCUs clamp the requests to peak torque and power at the present motor speed."""
        front = clamp_to_machine_envelope(inputs.motor_torque_front_nm, self._g_f * state.omega_front_radps,
                                          self.vehicle.front_motor)
        rear = clamp_to_machine_envelope(inputs.motor_torque_rear_nm, self._g_r * state.omega_rear_radps,
                                         self.vehicle.rear_motor)
        return front, rear

    def _forces(self, speed: float, omega_f: float, omega_r: float):
        floor = self.settings.slip_speed_floor_mps
        slip_f = slip_ratio(omega_f, speed, self._r_f, floor)
        slip_r = slip_ratio(omega_r, speed, self._r_r, floor)
        mu_f = friction_coefficient(slip_f, self.surface)
        mu_r = friction_coefficient(slip_r, self.surface)
        accel = explicit_acceleration_mps2(speed, mu_f, mu_r, self._body)      # Eq. 12
        load_f, load_r = axle_loads_n(accel, self._body)                         # Eq. 3-4
        return slip_f, slip_r, accel, load_f, load_r, mu_f * load_f, mu_r * load_r  # Eq. 5

    def _battery(self, omega_f: float, omega_r: float, soc: float, motor_f: float, motor_r: float):
        power = (electrical_power_w(motor_f, self._g_f * omega_f, self.vehicle.front_motor.efficiency)
                 + electrical_power_w(motor_r, self._g_r * omega_r, self.vehicle.rear_motor.efficiency))  # Eq. 9
        return operating_point(power, soc, self.vehicle.battery, self.cells)                           # Eq. 10

    def _derivatives(self, speed, omega_f, omega_r, motor_f, motor_r, inputs: PlantInputs,
                     direction_f: float | None = None, direction_r: float | None = None):
        """(V', omega_f', omega_r', x') of Eq. 12, 2 and the distance.

        ``direction_*`` fixes the sense the friction brake opposes (+1, -1, or 0 = stuck) for
        the later RK4 stages of a substep; None decides it from omega (the first stage).
        """
        # The same Eq. 7, 6, 12, 3-5, 8 and 2 as the module's pure functions (which the tests check
        # against each other and against Radau), inlined with precomputed constants: this is the hot path.
        c = self._c
        floor = c.slip_floor
        wheel_f = omega_f * c.r_f
        wheel_r = omega_r * c.r_r
        abs_v = speed if speed >= 0.0 else -speed
        slip_f = (wheel_f - speed) / max(wheel_f if wheel_f >= 0.0 else -wheel_f, abs_v, floor)       # Eq. 7
        slip_r = (wheel_r - speed) / max(wheel_r if wheel_r >= 0.0 else -wheel_r, abs_v, floor)
        b, e = c.b, c.e
        bx = b * slip_f
        mu_f = c.mu_peak * math.sin(c.c * math.atan(bx - e * (bx - math.atan(bx))))                     # Eq. 6
        bx = b * slip_r
        mu_r = c.mu_peak * math.sin(c.c * math.atan(bx - e * (bx - math.atan(bx))))
        drag = c.drag_coefficient * speed * abs_v                                                      # 0.5 rho Cd A V|V|
        accel = (c.g * (c.l_r * mu_f + c.l_f * mu_r) - c.l0 * drag / c.mass) / (c.l0 + c.h * (mu_f - mu_r))  # Eq. 12
        transfer = accel * c.h
        load_f = c.load_scale * (c.g * c.l_r - transfer)                                                # Eq. 3
        load_r = c.load_scale * (c.g * c.l_f + transfer)                                                # Eq. 4
        speed_term = (c.rr_a + c.rr_b * abs_v + c.rr_c * abs_v * abs_v) * _tanh(4.0 * speed)           # Eq. 8
        roll_f = load_f ** c.rr_alpha * c.rr_pressure_f * speed_term * c.r_f if load_f > 0.0 else 0.0
        roll_r = load_r ** c.rr_alpha * c.rr_pressure_r * speed_term * c.r_r if load_r > 0.0 else 0.0
        # Eq. 2 without the friction brake: tau_m*g - r_w*F_x - tau_roll - b_w*omega (+ disturbance)
        other_f = motor_f * c.g_f - c.r_f * mu_f * load_f - roll_f - c.b_f * omega_f + inputs.disturbance_front_nm
        other_r = motor_r * c.g_r - c.r_r * mu_r * load_r - roll_r - c.b_r * omega_r + inputs.disturbance_rear_nm
        domega_f = _braked_wheel_acceleration(omega_f, other_f, inputs.friction_torque_front_nm, c.j_f, direction_f)
        domega_r = _braked_wheel_acceleration(omega_r, other_r, inputs.friction_torque_rear_nm, c.j_r, direction_r)
        return accel, domega_f, domega_r, speed

    def outputs(self, state: PlantState, inputs: PlantInputs) -> PlantOutputs:
        """Slip, loads, forces, battery and friction power at ``state`` under ``inputs``."""
        motor_f, motor_r = self.delivered_motor_torques(state, inputs)
        slip_f, slip_r, accel, load_f, load_r, force_f, force_r = self._forces(
            state.speed_mps, state.omega_front_radps, state.omega_rear_radps)
        battery = self._battery(state.omega_front_radps, state.omega_rear_radps, state.soc, motor_f, motor_r)
        brake_f = inputs.friction_torque_front_nm
        brake_r = inputs.friction_torque_rear_nm
        friction_power = brake_f * abs(state.omega_front_radps) + brake_r * abs(state.omega_rear_radps)
        return PlantOutputs(slip_f, slip_r, accel, load_f, load_r, force_f, force_r, battery.current_a,
                            battery.voltage_v, friction_power, motor_f, motor_r, brake_f, brake_r)

    # -- integration -----------------------------------------------------------------------------

    def substep_count(self, state: PlantState, dt_s: float, slip_window: float | None = None) -> int:
        """Number of RK4 substeps for one period: h <= factor * the fastest wheel-slip time constant.

        The time constant J*V/(r^2*F_z*|mu'|) uses the steepest tyre slope the wheel can meet this
        period: over slips within ``slip_window`` of the present one (the slope is largest at
        lambda = 0 and falls off both ways, so that is the slope at the window's point nearest 0).
        ``None`` takes the global maximum B*C*D. :meth:`step` checks the window a posteriori.
        """
        floor = self.settings.slip_speed_floor_mps
        slip_f, slip_r, _, load_f, load_r, _, _ = self._forces(state.speed_mps, state.omega_front_radps,
                                                               state.omega_rear_radps)
        tau = math.inf
        for slip, omega, radius, inertia, load in (
                (slip_f, state.omega_front_radps, self._r_f, self._j_f, load_f),
                (slip_r, state.omega_rear_radps, self._r_r, self._j_r, load_r)):
            slope = self._slope_max if slip_window is None else self._window_slope(slip, slip_window)
            speed_scale = max(abs(state.speed_mps), abs(omega * radius), floor)
            tau = min(tau, inertia * speed_scale / (radius * radius * max(load, 1.0) * 1.2 * slope))
        # the body mode when both wheels are stuck: dV'/dV ~ g*mu'/max(V, floor)
        tau = min(tau, max(abs(state.speed_mps), floor) / (self._body.gravity_mps2 * self._slope_max))
        count = math.ceil(dt_s / (self.settings.substep_factor * tau))
        return max(1, min(count, self.settings.max_substeps))

    def _window_slope(self, slip: float, window: float) -> float:
        nearest_zero = 0.0 if abs(slip) <= window else slip - math.copysign(window, slip)
        return max(abs(friction_slope(nearest_zero, self.surface)), 1e-3 * self._slope_max)

    def step(self, state: PlantState, inputs: PlantInputs, dt_s: float) -> PlantState:
        """Advance the plant by one control period ``dt_s`` with the inputs held (zero-order hold).

        Substeps are sized for the slips within ``slip_window_per_step`` of the present ones; a
        period whose slips move further than that is recomputed with the global bound B*C*D.
        """
        window = self.settings.slip_window_per_step
        result = self._integrate(state, inputs, dt_s, self.substep_count(state, dt_s, window))
        floor = self.settings.slip_speed_floor_mps
        moved = max(abs(slip_ratio(result.omega_front_radps, result.speed_mps, self._r_f, floor)
                        - slip_ratio(state.omega_front_radps, state.speed_mps, self._r_f, floor)),
                    abs(slip_ratio(result.omega_rear_radps, result.speed_mps, self._r_r, floor)
                        - slip_ratio(state.omega_rear_radps, state.speed_mps, self._r_r, floor)))
        if moved > window:
            result = self._integrate(state, inputs, dt_s, self.substep_count(state, dt_s, None))
        return result

    def _integrate(self, state: PlantState, inputs: PlantInputs, dt_s: float, count: int) -> PlantState:
        motor_f, motor_r = self.delivered_motor_torques(state, inputs)
        h = dt_s / count
        speed, omega_f, omega_r, distance, soc = (state.speed_mps, state.omega_front_radps, state.omega_rear_radps,
                                                  state.distance_m, state.soc)
        derivatives = self._derivatives
        battery_params = self.vehicle.battery
        # SOC moves ~1e-5 per control period: its rate (Eq. 9-11) is taken once per period, at its start
        soc += dt_s * soc_rate_per_s(self._battery(omega_f, omega_r, soc, motor_f, motor_r).current_a, battery_params)
        for _ in range(count):
            k1 = derivatives(speed, omega_f, omega_r, motor_f, motor_r, inputs)
            # the brake's sense is decided once per substep (from omega, or from k1 at a stuck wheel),
            # so stages that dip below zero cannot flip it and cancel each other out
            dir_f = _brake_direction(omega_f, k1[1])
            dir_r = _brake_direction(omega_r, k1[2])
            k2 = derivatives(speed + 0.5 * h * k1[0], omega_f + 0.5 * h * k1[1], omega_r + 0.5 * h * k1[2],
                             motor_f, motor_r, inputs, dir_f, dir_r)
            k3 = derivatives(speed + 0.5 * h * k2[0], omega_f + 0.5 * h * k2[1], omega_r + 0.5 * h * k2[2],
                             motor_f, motor_r, inputs, dir_f, dir_r)
            k4 = derivatives(speed + h * k3[0], omega_f + h * k3[1], omega_r + h * k3[2], motor_f, motor_r, inputs,
                             dir_f, dir_r)
            sixth = h / 6.0
            new_speed = speed + sixth * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            new_omega_f = omega_f + sixth * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            new_omega_r = omega_r + sixth * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
            distance += sixth * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
            omega_f = _stick_at_zero(omega_f, new_omega_f, inputs.friction_torque_front_nm)
            omega_r = _stick_at_zero(omega_r, new_omega_r, inputs.friction_torque_rear_nm)
            speed = new_speed if new_speed > 0.0 else 0.0   # the model does not reverse
        return PlantState(speed, omega_f, omega_r, distance, soc)


def _brake_direction(omega: float, acceleration: float) -> float:
    """+1/-1: the sense of rotation the brake opposes this substep; 0: the wheel is stuck."""
    if omega != 0.0:
        return math.copysign(1.0, omega)
    return 0.0 if acceleration == 0.0 else math.copysign(1.0, acceleration)


def _braked_wheel_acceleration(omega: float, other_torque_nm: float, brake_torque_nm: float, inertia: float,
                               direction: float | None = None) -> float:
    """Eq. 2 with a friction brake that opposes rotation (Coulomb friction with stick at omega = 0)."""
    if direction is not None:
        return 0.0 if direction == 0.0 else (other_torque_nm - direction * brake_torque_nm) / inertia
    if omega > 0.0:
        return (other_torque_nm - brake_torque_nm) / inertia
    if omega < 0.0:
        return (other_torque_nm + brake_torque_nm) / inertia
    if abs(other_torque_nm) <= brake_torque_nm:
        return 0.0  # stuck: the brake holds the wheel locked
    return (other_torque_nm - math.copysign(brake_torque_nm, other_torque_nm)) / inertia


def _stick_at_zero(omega_old: float, omega_new: float, brake_torque_nm: float) -> float:
    """A braked wheel that would pass through zero within a substep stops (and sticks) at zero."""
    if brake_torque_nm > 0.0 and omega_old * omega_new < 0.0:
        return 0.0
    return omega_new
