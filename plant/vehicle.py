"""Longitudinal two-axle vehicle model (Eq. 1-12) and its integrator.

States: vehicle speed V [m/s], front and rear axle speeds omega_f, omega_r [rad/s], distance
travelled [m] and battery state of charge [0..1]. The algebra (Eq. 3-4, 7, 8, 12, with the
corrections to the print) lives in :mod:`plant.equations`; this module integrates it.

Integration. The wheel-slip dynamics are stiff at low speed: linearising Eq. 2 about a rolling
wheel, d(omega')/d(omega) = -r_w^2 * F_z * mu'(lambda) / (J_w * V), a time constant
J_w*V/(r_w^2*F_z*mu') that is ~4 ms at 27 m/s and ~0.15 ms at 1 m/s for this car. The model is
advanced by classical RK4 with a substep h <= k * tau_min (k = 1.5). tau_min uses the steepest
tyre slope the wheel can meet in the period: the slope of Eq. 6 at the point of the slip window
(present slip +- 0.05, ``IntegratorSettings.slip_window_per_step``) nearest lambda = 0 (the slope
is largest at 0 and falls off both ways), with the present axle loads and a 20 % margin; and the
body mode when both wheels are stuck (g*mu'/V). The window is checked a posteriori: a period in
which either slip moved by more than 0.05 is recomputed with the global bound B*C*D. RK4's
real-axis stability limit is h*|lambda| < 2.79; k = 1.5 keeps it stable with margin and its error
in the slow modes at fourth order, and the cost (many substeps) is only paid in the last metres
of a stop. This beats an implicit method here: the Jacobian changes sign across the tyre peak
(the unstable branch) where implicit Euler would add artificial damping, and the explicit scheme
keeps the friction-brake stick logic exact (below). tests/plant/test_integration.py checks it
against scipy's Radau (rtol 1e-10) over braking runs on dry road with the wheels rolling: from
26.8 m/s, distance within 1e-7 relative and wheel speeds within 1e-4 of their range; from 8 m/s
down to 0.5 m/s, distance within 1e-6 relative and wheel speeds within 3e-4 of their range; and
regen alone spinning slow wheels down into the regen fade on every surface, wheel speeds within
1e-3 rad/s in the period that enters the fade band and 1e-4 rad/s after it.

Motor torque. The request is held over the control period, but what the motor controllers
deliver (plant.motor.delivered_torque_nm: peak torque and power, and regen only against forward
rotation, faded out linearly below the fade speed and none at or below zero) is evaluated in every
RK4 stage at that stage's motor speed. In the fade band the regen torque acts as a damper of
g^2*tau_peak/omega_fade at the axle, time constant J_w*omega_fade/(g^2*tau_peak) (~0.3 ms here), so
a period in which a regenerating motor starts, or any stage dips, below the fade speed is sized
(or recomputed) with that time constant too. A wheel the ECU still asks to regenerate after it
has stopped (the ECU sees the motor speed in a frame up to 10 ms old) therefore settles at the
small forward speed where the faded regen balances the road torque instead of being motored
backwards, and one also held by its friction brake sticks at zero.

Friction brakes oppose rotation and never drive a wheel backwards: a wheel at omega = 0 stays
locked while |other torques| <= tau_b (stick), and a substep that would carry a braked wheel
through zero ends at zero (no chattering through zero). The vehicle does not reverse.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from plant.battery import CellTable, operating_point, soc_rate_per_s
from plant.motor import delivered_torque_nm
from plant.params import MotorParams, SurfaceParams, VehicleParams
from plant.records import fast_init
from plant.tire import max_slope

_atan, _sin, _tanh, _copysign = math.atan, math.sin, math.tanh, math.copysign   # the hot path's (bound once)


# --- state and inputs ----------------------------------------------------------------------------


@fast_init
@dataclass(frozen=True)
class PlantState:
    speed_mps: float
    omega_front_radps: float
    omega_rear_radps: float
    distance_m: float
    soc: float


@fast_init
@dataclass(frozen=True)
class PlantInputs:
    """What acts on the plant during one control period (held constant over it)."""

    motor_torque_front_nm: float     # motor shaft torque request (the MCU delivers delivered_torque_nm of it)
    motor_torque_rear_nm: float
    friction_torque_front_nm: float  # friction brake axle torque request (>= 0)
    friction_torque_rear_nm: float
    disturbance_front_nm: float = 0.0  # unknown axle torque, positive = driving
    disturbance_rear_nm: float = 0.0


@fast_init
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
    motor_torque_front_nm: float     # delivered shaft torques at this state (plant.motor.delivered_torque_nm)
    motor_torque_rear_nm: float
    friction_torque_front_nm: float  # applied friction torque magnitude (<= request when stuck)
    friction_torque_rear_nm: float


@dataclass(frozen=True)
class IntegratorSettings:
    """Numerical settings of :class:`VehicleModel` (not physics)."""

    substep_factor: float = 1.5          # h <= factor * fastest time constant (wheel slip, regen fade)
    slip_speed_floor_mps: float = 0.5    # the floor in the Eq. 7 denominator
    max_substeps: int = 20000
    slip_window_per_step: float = 0.05   # slips assumed reachable within one control period (checked)


@dataclass(frozen=True, slots=True)
class _Constants:
    """Flattened parameters of the hot derivative evaluation (SI units, as in plant.params)."""

    slip_floor_mps: float           # the floor in the Eq. 7 denominator
    radius_front_m: float           # r_w
    radius_rear_m: float
    inertia_front_kgm2: float       # J_w of the axle (wheels + reflected rotor)
    inertia_rear_kgm2: float
    damping_front_nmspr: float      # b_w
    damping_rear_nmspr: float
    gear_front: float               # g_i, motor speed / axle speed
    gear_rear: float
    front_motor: MotorParams        # envelope and regen fade (plant.motor.delivered_torque_nm)
    rear_motor: MotorParams
    regen_fade_front_radps: float
    regen_fade_rear_radps: float
    pacejka_b: float                # Eq. 6 stiffness B
    pacejka_c: float                # Eq. 6 shape C
    pacejka_e: float                # Eq. 6 curvature E
    peak_mu: float                  # mu_scale * D
    drag_factor_kgpm: float         # 0.5 * rho * C_d * A: drag force = factor * V|V|
    gravity_mps2: float
    cg_to_front_axle_m: float       # l_f
    cg_to_rear_axle_m: float        # l_r
    wheelbase_m: float              # l_0
    cg_height_m: float              # h_c
    mass_kg: float
    load_scale_kgpm: float          # M / l_0 (Eq. 3-4)
    rolling_a: float                # Eq. 8 a
    rolling_b_spm: float            # Eq. 8 b
    rolling_c_s2pm2: float          # Eq. 8 c
    rolling_load_exponent: float    # Eq. 8 alpha
    rolling_pressure_front: float   # P_tire^beta (Eq. 8)
    rolling_pressure_rear: float


class VehicleModel:
    """The plant on one road surface: pure functions of (state, inputs).

    Its only mutable state is a memo that never changes a result: the tick evaluates the same
    algebra at the same frozen state several times (the sensors at x_k, the trace row, the substep
    count and the integrator's first stage, the a-posteriori slip check of x_{k+1}), so the
    input-independent forces of the last state and the motor torques and battery operating point of
    the last (state, inputs) pair are kept, looked up by identity (:meth:`_forces_at`,
    :meth:`_motor_and_battery`, :meth:`_bands`).
    """

    def __init__(self, vehicle: VehicleParams, surface: SurfaceParams,
                 settings: IntegratorSettings = IntegratorSettings()):
        self.vehicle = vehicle
        self.surface = surface
        self.settings = settings
        self.cells = CellTable.of(vehicle)
        body = vehicle.body
        self._body = body
        self._radius_front_m = vehicle.front_wheel.loaded_radius_m
        self._radius_rear_m = vehicle.rear_wheel.loaded_radius_m
        self._inertia_front_kgm2 = vehicle.axle_inertia_kgm2("front")
        self._inertia_rear_kgm2 = vehicle.axle_inertia_kgm2("rear")
        self._gear_front = vehicle.front_motor.gear_ratio
        self._gear_rear = vehicle.rear_motor.gear_ratio
        self._slope_max = max_slope(surface)
        self._efficiencies = (vehicle.front_motor.efficiency, vehicle.rear_motor.efficiency)
        rolling = vehicle.rolling_resistance
        self._c = _Constants(
            slip_floor_mps=settings.slip_speed_floor_mps,
            radius_front_m=self._radius_front_m, radius_rear_m=self._radius_rear_m,
            inertia_front_kgm2=self._inertia_front_kgm2, inertia_rear_kgm2=self._inertia_rear_kgm2,
            damping_front_nmspr=vehicle.front_wheel.damping_nmspr, damping_rear_nmspr=vehicle.rear_wheel.damping_nmspr,
            gear_front=self._gear_front, gear_rear=self._gear_rear,
            front_motor=vehicle.front_motor, rear_motor=vehicle.rear_motor,
            regen_fade_front_radps=vehicle.front_motor.regen_fade_speed_radps,
            regen_fade_rear_radps=vehicle.rear_motor.regen_fade_speed_radps,
            pacejka_b=surface.stiffness_b, pacejka_c=surface.shape_c, pacejka_e=surface.curvature_e,
            peak_mu=surface.peak_mu,
            drag_factor_kgpm=body.drag_factor_kgpm,
            gravity_mps2=body.gravity_mps2, cg_to_front_axle_m=body.cg_to_front_axle_m,
            cg_to_rear_axle_m=body.cg_to_rear_axle_m, wheelbase_m=body.wheelbase_m, cg_height_m=body.cg_height_m,
            mass_kg=body.mass_kg, load_scale_kgpm=body.load_scale_kgpm,
            rolling_a=rolling.coefficient_a, rolling_b_spm=rolling.coefficient_b_spm,
            rolling_c_s2pm2=rolling.coefficient_c_s2pm2, rolling_load_exponent=rolling.load_exponent,
            rolling_pressure_front=vehicle.front_wheel.tire_pressure_pa ** rolling.pressure_exponent,
            rolling_pressure_rear=vehicle.rear_wheel.tire_pressure_pa ** rolling.pressure_exponent)
        self._fade_time_constants_s = (self._fade_time_constant_s("front"), self._fade_time_constant_s("rear"))
        # memos by identity (see the class docstring): (state, forces), (state, inputs, torques and
        # battery), (inputs, pass bands)
        self._forces_memo: tuple | None = None
        self._motor_memo: tuple | None = None
        self._bands_memo: tuple | None = None

    # -- algebra ---------------------------------------------------------------------------------

    def delivered_motor_torques(self, state: PlantState, inputs: PlantInputs) -> tuple[float, float]:
        """What the MCUs deliver at ``state``: the requests within peak torque and power, and regen
        only against forward rotation (faded out below the fade speed, none at or below zero).

        :func:`plant.motor.delivered_torque_nm` itself, short-cut where it returns the request unchanged:
        a nonzero request with the axle speed inside its pass band (:func:`_pass_band`)."""
        _, low_f, high_f, _, low_r, high_r = self._bands(inputs)
        request_f, request_r = inputs.motor_torque_front_nm, inputs.motor_torque_rear_nm
        omega_f, omega_r = state.omega_front_radps, state.omega_rear_radps
        front = request_f if request_f != 0.0 and low_f <= omega_f <= high_f else delivered_torque_nm(
            request_f, self._gear_front * omega_f, self.vehicle.front_motor)
        rear = request_r if request_r != 0.0 and low_r <= omega_r <= high_r else delivered_torque_nm(
            request_r, self._gear_rear * omega_r, self.vehicle.rear_motor)
        return front, rear

    def _forces_at(self, state: PlantState):
        """:meth:`_forces` at ``state`` (the memo of the last state asked for)."""
        memo = self._forces_memo
        if memo is not None and memo[0] is state:
            return memo[1]
        forces = self._forces(state.speed_mps, state.omega_front_radps, state.omega_rear_radps)
        self._forces_memo = (state, forces)
        return forces

    def _motor_and_battery(self, state: PlantState, inputs: PlantInputs):
        """(front, rear delivered motor torque, battery operating point) at ``state`` under ``inputs``
        (the memo of the last pair asked for)."""
        memo = self._motor_memo
        if memo is not None and memo[0] is state and memo[1] is inputs:
            return memo[2]
        motor_f, motor_r = self.delivered_motor_torques(state, inputs)
        value = (motor_f, motor_r,
                 self._battery(state.omega_front_radps, state.omega_rear_radps, state.soc, motor_f, motor_r))
        self._motor_memo = (state, inputs, value)
        return value

    def _bands(self, inputs: PlantInputs) -> tuple:
        """:func:`_pass_band` of both axles for ``inputs`` (the memo of the last inputs asked for)."""
        memo = self._bands_memo
        if memo is not None and memo[0] is inputs:
            return memo[1]
        bands = (_pass_band(inputs.motor_torque_front_nm, self.vehicle.front_motor)
                 + _pass_band(inputs.motor_torque_rear_nm, self.vehicle.rear_motor))
        self._bands_memo = (inputs, bands)
        return bands

    def _forces(self, speed: float, omega_f: float, omega_r: float):
        """(slip_f, slip_r, V', F_z,f, F_z,r, F_x,f, F_x,r) at a state.

        plant.equations' slip_ratio, explicit_acceleration_mps2 and axle_loads_n and plant.tire's
        friction_coefficient, inlined with the flattened constants: the same operations in the same
        order (bit for bit; tests/plant/test_vehicle.py holds them to each other)."""
        c = self._c
        floor = c.slip_floor_mps
        abs_v = abs(speed)
        wheel_f = omega_f * c.radius_front_m
        wheel_r = omega_r * c.radius_rear_m
        slip_f = (wheel_f - speed) / max(abs(wheel_f), abs_v, floor)                     # Eq. 7
        slip_r = (wheel_r - speed) / max(abs(wheel_r), abs_v, floor)
        pacejka_b, pacejka_e, pacejka_c, peak_mu = c.pacejka_b, c.pacejka_e, c.pacejka_c, c.peak_mu
        bx = pacejka_b * slip_f
        mu_f = peak_mu * _sin(pacejka_c * _atan(bx - pacejka_e * (bx - _atan(bx))))      # Eq. 6
        bx = pacejka_b * slip_r
        mu_r = peak_mu * _sin(pacejka_c * _atan(bx - pacejka_e * (bx - _atan(bx))))
        l0 = c.wheelbase_m
        accel = ((c.gravity_mps2 * (c.cg_to_rear_axle_m * mu_f + c.cg_to_front_axle_m * mu_r)
                  - l0 * (c.drag_factor_kgpm * speed * abs_v) / c.mass_kg)
                 / (l0 + c.cg_height_m * (mu_f - mu_r)))                                 # Eq. 12
        transfer = accel * c.cg_height_m
        load_f = c.load_scale_kgpm * (c.gravity_mps2 * c.cg_to_rear_axle_m - transfer)   # Eq. 3
        load_r = c.load_scale_kgpm * (c.gravity_mps2 * c.cg_to_front_axle_m + transfer)  # Eq. 4
        return slip_f, slip_r, accel, load_f, load_r, mu_f * load_f, mu_r * load_r       # Eq. 5

    def _battery(self, omega_f: float, omega_r: float, soc: float, motor_f: float, motor_r: float):
        # plant.battery.electrical_power_w of each motor, inlined (the same operations): P_mech / eta
        # motoring, eta * P_mech generating
        mechanical_f = motor_f * (self._gear_front * omega_f)
        mechanical_r = motor_r * (self._gear_rear * omega_r)
        efficiency_f, efficiency_r = self._efficiencies
        power = ((mechanical_f / efficiency_f if mechanical_f > 0 else mechanical_f * efficiency_f)
                 + (mechanical_r / efficiency_r if mechanical_r > 0 else mechanical_r * efficiency_r))      # Eq. 9
        return operating_point(power, soc, self.vehicle.battery, self.cells)                                   # Eq. 10

    def _derivatives(self, speed, omega_f, omega_r, inputs: PlantInputs, bands: tuple,
                     direction_f: float | None = None, direction_r: float | None = None):
        """(V', omega_f', omega_r', x') of Eq. 12, 2 and the distance.

        The motor torques are what the MCUs deliver at this stage's motor speeds (the request is
        held over the period, the envelope and the regen fade are not); ``bands`` is
        :func:`_pass_band` of both axles. ``direction_*`` fixes the sense the friction brake opposes
        (+1, -1, or 0 = stuck) for the later RK4 stages of a substep; None decides it from omega
        (the first stage).
        """
        # The same Eq. 7, 6, 12, 3-5, 8 and 2 as plant.equations, plant.tire and plant.motor (which the
        # tests check against each other and against Radau), inlined with precomputed constants: this
        # is the hot path.
        c = self._c
        # the motor torques the MCUs deliver at this stage's motor speeds: the request itself inside
        # its pass band (precomputed per period), plant.motor.delivered_torque_nm outside it
        request_f, low_f, high_f, request_r, low_r, high_r = bands
        motor_f = request_f if low_f <= omega_f <= high_f else delivered_torque_nm(
            request_f, c.gear_front * omega_f, c.front_motor)
        motor_r = request_r if low_r <= omega_r <= high_r else delivered_torque_nm(
            request_r, c.gear_rear * omega_r, c.rear_motor)
        floor = c.slip_floor_mps
        wheel_f = omega_f * c.radius_front_m
        wheel_r = omega_r * c.radius_rear_m
        abs_v = speed if speed >= 0.0 else -speed
        # Eq. 7's denominators max(|omega*r|, |V|, floor), the comparisons builtin max makes (in its order)
        scale_f = wheel_f if wheel_f >= 0.0 else -wheel_f
        if abs_v > scale_f:
            scale_f = abs_v
        if floor > scale_f:
            scale_f = floor
        scale_r = wheel_r if wheel_r >= 0.0 else -wheel_r
        if abs_v > scale_r:
            scale_r = abs_v
        if floor > scale_r:
            scale_r = floor
        slip_f = (wheel_f - speed) / scale_f                                                             # Eq. 7
        slip_r = (wheel_r - speed) / scale_r
        pacejka_b, pacejka_e, pacejka_c, peak_mu = c.pacejka_b, c.pacejka_e, c.pacejka_c, c.peak_mu
        bx = pacejka_b * slip_f
        mu_f = peak_mu * _sin(pacejka_c * _atan(bx - pacejka_e * (bx - _atan(bx))))                     # Eq. 6
        bx = pacejka_b * slip_r
        mu_r = peak_mu * _sin(pacejka_c * _atan(bx - pacejka_e * (bx - _atan(bx))))
        drag = c.drag_factor_kgpm * speed * abs_v                                                        # Eq. 1 drag
        accel = ((c.gravity_mps2 * (c.cg_to_rear_axle_m * mu_f + c.cg_to_front_axle_m * mu_r)
                  - c.wheelbase_m * drag / c.mass_kg)
                 / (c.wheelbase_m + c.cg_height_m * (mu_f - mu_r)))                                      # Eq. 12
        transfer = accel * c.cg_height_m
        load_f = c.load_scale_kgpm * (c.gravity_mps2 * c.cg_to_rear_axle_m - transfer)                   # Eq. 3
        load_r = c.load_scale_kgpm * (c.gravity_mps2 * c.cg_to_front_axle_m + transfer)                  # Eq. 4
        tanh_arg = 4.0 * speed   # plant.equations.saturating_tanh(4V), inlined
        speed_term = ((c.rolling_a + c.rolling_b_spm * abs_v + c.rolling_c_s2pm2 * abs_v * abs_v)
                      * (1.0 if tanh_arg > 19.1 else -1.0 if tanh_arg < -19.1 else _tanh(tanh_arg)))     # Eq. 8
        roll_f = (load_f ** c.rolling_load_exponent * c.rolling_pressure_front * speed_term * c.radius_front_m
                  if load_f > 0.0 else 0.0)
        roll_r = (load_r ** c.rolling_load_exponent * c.rolling_pressure_rear * speed_term * c.radius_rear_m
                  if load_r > 0.0 else 0.0)
        # Eq. 2 without the friction brake: tau_m*g - r_w*F_x - tau_roll - b_w*omega (+ disturbance)
        other_f = (motor_f * c.gear_front - c.radius_front_m * mu_f * load_f - roll_f
                   - c.damping_front_nmspr * omega_f + inputs.disturbance_front_nm)
        other_r = (motor_r * c.gear_rear - c.radius_rear_m * mu_r * load_r - roll_r
                   - c.damping_rear_nmspr * omega_r + inputs.disturbance_rear_nm)
        # _braked_wheel_acceleration; with the brake's sense given (the later stages) inlined
        if direction_f is None:   # the first stage: _braked_wheel_acceleration, inlined for a forward wheel
            domega_f = ((other_f - inputs.friction_torque_front_nm) / c.inertia_front_kgm2 if omega_f > 0.0
                        else _braked_wheel_acceleration(omega_f, other_f, inputs.friction_torque_front_nm,
                                                        c.inertia_front_kgm2))
        else:
            domega_f = (0.0 if direction_f == 0.0
                        else (other_f - direction_f * inputs.friction_torque_front_nm) / c.inertia_front_kgm2)
        if direction_r is None:
            domega_r = ((other_r - inputs.friction_torque_rear_nm) / c.inertia_rear_kgm2 if omega_r > 0.0
                        else _braked_wheel_acceleration(omega_r, other_r, inputs.friction_torque_rear_nm,
                                                        c.inertia_rear_kgm2))
        else:
            domega_r = (0.0 if direction_r == 0.0
                        else (other_r - direction_r * inputs.friction_torque_rear_nm) / c.inertia_rear_kgm2)
        return accel, domega_f, domega_r, speed

    def outputs(self, state: PlantState, inputs: PlantInputs) -> PlantOutputs:
        """Slip, loads, forces, battery and friction power at ``state`` under ``inputs``."""
        motor_f, motor_r, battery = self._motor_and_battery(state, inputs)
        slip_f, slip_r, accel, load_f, load_r, force_f, force_r = self._forces_at(state)
        brake_f = inputs.friction_torque_front_nm
        brake_r = inputs.friction_torque_rear_nm
        friction_power = brake_f * abs(state.omega_front_radps) + brake_r * abs(state.omega_rear_radps)
        return PlantOutputs(slip_f, slip_r, accel, load_f, load_r, force_f, force_r, battery.current_a,
                            battery.voltage_v, friction_power, motor_f, motor_r, brake_f, brake_r)

    def outputs_under(self, state: PlantState, inputs: PlantInputs, same_state: PlantOutputs) -> PlantOutputs:
        """:meth:`outputs` at ``state`` under new ``inputs``, reusing the input-independent part (slips,
        acceleration, loads, tyre forces) of ``same_state``, the outputs of the same state under other inputs."""
        motor_f, motor_r, battery = self._motor_and_battery(state, inputs)
        brake_f = inputs.friction_torque_front_nm
        brake_r = inputs.friction_torque_rear_nm
        friction_power = brake_f * abs(state.omega_front_radps) + brake_r * abs(state.omega_rear_radps)
        base = same_state
        return PlantOutputs(base.slip_front, base.slip_rear, base.acceleration_mps2, base.load_front_n,
                            base.load_rear_n, base.force_front_n, base.force_rear_n, battery.current_a,
                            battery.voltage_v, friction_power, motor_f, motor_r, brake_f, brake_r)

    # -- integration -----------------------------------------------------------------------------

    def substep_count(self, state: PlantState, dt_s: float, slip_window: float | None = None,
                      regen_fade: tuple[bool, bool] = (False, False)) -> int:
        """Number of RK4 substeps for one period: h <= factor * the fastest time constant.

        The wheel-slip time constant J*V/(r^2*F_z*|mu'|) uses the steepest tyre slope the wheel can
        meet this period: over slips within ``slip_window`` of the present one (the slope is largest
        at lambda = 0 and falls off both ways, so that is the slope at the window's point nearest 0).
        ``None`` takes the global maximum B*C*D. ``regen_fade`` (front, rear) adds the regen fade of
        an axle whose motor regenerates below its fade speed this period (:meth:`_fade_time_constant_s`).
        :meth:`step` checks both a posteriori.
        """
        return self._substep_count(state, self._forces_at(state), dt_s, slip_window, regen_fade)

    def _substep_count(self, state: PlantState, forces: tuple, dt_s: float, slip_window: float | None,
                       regen_fade: tuple[bool, bool]) -> int:
        """:meth:`substep_count` with :meth:`_forces` of ``state`` given."""
        floor = self.settings.slip_speed_floor_mps
        slip_f, slip_r, _, load_f, load_r, _, _ = forces
        if slip_window is None:
            slope_f = slope_r = self._slope_max
        else:
            slope_f, slope_r = self._window_slope(slip_f, slip_window), self._window_slope(slip_r, slip_window)
        # each wheel's J*V/(r^2*F_z*|mu'|), with 20 % margin on the slope; the max/min of the
        # denominators and time constants as the comparisons builtin max and min make (in their order)
        speed = abs(state.speed_mps)
        radius_f, radius_r = self._radius_front_m, self._radius_rear_m
        scale_f = _max3(speed, abs(state.omega_front_radps * radius_f), floor)
        scale_r = _max3(speed, abs(state.omega_rear_radps * radius_r), floor)
        if 1.0 > load_f:
            load_f = 1.0
        if 1.0 > load_r:
            load_r = 1.0
        tau = self._inertia_front_kgm2 * scale_f / (radius_f * radius_f * load_f * 1.2 * slope_f)
        if not tau < math.inf:    # min(inf, tau)
            tau = math.inf
        rear = self._inertia_rear_kgm2 * scale_r / (radius_r * radius_r * load_r * 1.2 * slope_r)
        if rear < tau:
            tau = rear
        # the body mode when both wheels are stuck: dV'/dV ~ g*mu'/max(V, floor)
        body = (floor if floor > speed else speed) / (self._body.gravity_mps2 * self._slope_max)
        if body < tau:
            tau = body
        if regen_fade[0] and self._fade_time_constants_s[0] < tau:
            tau = self._fade_time_constants_s[0]
        if regen_fade[1] and self._fade_time_constants_s[1] < tau:
            tau = self._fade_time_constants_s[1]
        count = math.ceil(dt_s / (self.settings.substep_factor * tau))
        return max(1, min(count, self.settings.max_substeps))

    def _fade_time_constant_s(self, axle: str) -> float:
        """J_w*omega_fade/(g^2*tau_peak): in the fade band the delivered regen torque is
        -tau_peak*g*omega/omega_fade, a damper of g^2*tau_peak/omega_fade at the axle [s]."""
        motor = self.vehicle.front_motor if axle == "front" else self.vehicle.rear_motor
        return (self.vehicle.axle_inertia_kgm2(axle) * motor.regen_fade_speed_radps
                / (motor.gear_ratio ** 2 * motor.peak_torque_nm))

    def _regen_fades(self, inputs: PlantInputs, lowest_omega_front_radps: float,
                     lowest_omega_rear_radps: float) -> tuple[bool, bool]:
        """(front, rear): the motor is asked to regenerate and its speed was below the fade speed."""
        c = self._c
        return (inputs.motor_torque_front_nm < 0.0 and c.gear_front * lowest_omega_front_radps < c.regen_fade_front_radps,
                inputs.motor_torque_rear_nm < 0.0 and c.gear_rear * lowest_omega_rear_radps < c.regen_fade_rear_radps)

    def _window_slope(self, slip: float, window: float) -> float:
        nearest_zero = 0.0 if abs(slip) <= window else slip - math.copysign(window, slip)
        # plant.tire.friction_slope(nearest_zero, surface), inlined (the same operations): d mu / d lambda, Eq. 6
        c = self._c
        b, e = c.pacejka_b, c.pacejka_e
        bx = b * nearest_zero
        x = bx - e * (bx - _atan(bx))
        dx = b * (1.0 - e) + e * b / (1.0 + bx * bx)
        slope = c.peak_mu * math.cos(c.pacejka_c * _atan(x)) * c.pacejka_c * dx / (1.0 + x * x)
        slope, least = abs(slope), 1e-3 * self._slope_max
        return least if least > slope else slope   # max(slope, least)

    def step(self, state: PlantState, inputs: PlantInputs, dt_s: float) -> PlantState:
        """Advance the plant by one control period ``dt_s`` with the inputs held (zero-order hold).

        Substeps are sized for the slips within ``slip_window_per_step`` of the present ones and for
        the regen fade of a motor that starts the period below its fade speed. Checked a posteriori:
        a period whose slips moved further than the window is recomputed with the global bound
        B*C*D, one in which a regenerating motor dropped below its fade speed with the fade's time
        constant too.
        """
        window = self.settings.slip_window_per_step
        fades = self._regen_fades(inputs, state.omega_front_radps, state.omega_rear_radps)
        global_slope = False
        forces = self._forces_at(state)
        count = self._substep_count(state, forces, dt_s, window, fades)
        while True:
            result, lowest_f, lowest_r = self._integrate(state, inputs, dt_s, count)
            # the slips (Eq. 7) at the end of the period, with the rest of its forces: the next sense
            # and substep count at ``result`` take them from the memo
            after = self._forces(result.speed_mps, result.omega_front_radps, result.omega_rear_radps)
            moved = max(abs(after[0] - forces[0]), abs(after[1] - forces[1]))
            reached = self._regen_fades(inputs, lowest_f, lowest_r)
            checked = (global_slope or moved > window, (fades[0] or reached[0], fades[1] or reached[1]))
            if checked != (global_slope, fades):
                global_slope, fades = checked
                needed = self._substep_count(state, forces, dt_s, None if global_slope else window, fades)
                if needed > count:
                    count = needed
                    continue
            self._forces_memo = (result, after)
            return result

    def _integrate(self, state: PlantState, inputs: PlantInputs, dt_s: float,
                   count: int) -> tuple[PlantState, float, float]:
        """``count`` RK4 substeps; also the lowest front and rear axle speeds of any stage or substep end."""
        h = dt_s / count
        speed, omega_f, omega_r, distance, soc = (state.speed_mps, state.omega_front_radps, state.omega_rear_radps,
                                                  state.distance_m, state.soc)
        derivatives = self._derivatives
        battery_params = self.vehicle.battery
        # SOC moves ~1e-5 per control period: its rate (Eq. 9-11) is taken once per period, at its start
        soc += dt_s * soc_rate_per_s(self._motor_and_battery(state, inputs)[2].current_a, battery_params)
        half, sixth = 0.5 * h, h / 6.0
        bands = self._bands(inputs)
        lowest_f, lowest_r = omega_f, omega_r
        brake_f, brake_r = inputs.friction_torque_front_nm, inputs.friction_torque_rear_nm
        for _ in range(count):
            # stage i's derivatives: (V', omega_f', omega_r', x') = (v_i, f_i, r_i, x_i)
            v1, f1, r1, x1 = derivatives(speed, omega_f, omega_r, inputs, bands)
            # the brake's sense is decided once per substep (from omega, or from k1 at a stuck wheel),
            # so stages that dip below zero cannot flip it and cancel each other out (_brake_direction,
            # inlined where the wheel turns)
            dir_f = _copysign(1.0, omega_f) if omega_f != 0.0 else _brake_direction(omega_f, f1)
            dir_r = _copysign(1.0, omega_r) if omega_r != 0.0 else _brake_direction(omega_r, r1)
            stage2_f, stage2_r = omega_f + half * f1, omega_r + half * r1
            v2, f2, r2, x2 = derivatives(speed + half * v1, stage2_f, stage2_r, inputs, bands, dir_f, dir_r)
            stage3_f, stage3_r = omega_f + half * f2, omega_r + half * r2
            v3, f3, r3, x3 = derivatives(speed + half * v2, stage3_f, stage3_r, inputs, bands, dir_f, dir_r)
            stage4_f, stage4_r = omega_f + h * f3, omega_r + h * r3
            v4, f4, r4, x4 = derivatives(speed + h * v3, stage4_f, stage4_r, inputs, bands, dir_f, dir_r)
            # the lowest axle speeds any stage saw: step() checks them against the regen fade band
            # (builtin min's comparisons, in its order)
            if stage2_f < lowest_f:
                lowest_f = stage2_f
            if stage3_f < lowest_f:
                lowest_f = stage3_f
            if stage4_f < lowest_f:
                lowest_f = stage4_f
            if stage2_r < lowest_r:
                lowest_r = stage2_r
            if stage3_r < lowest_r:
                lowest_r = stage3_r
            if stage4_r < lowest_r:
                lowest_r = stage4_r
            new_speed = speed + sixth * (v1 + 2 * v2 + 2 * v3 + v4)
            new_omega_f = omega_f + sixth * (f1 + 2 * f2 + 2 * f3 + f4)
            new_omega_r = omega_r + sixth * (r1 + 2 * r2 + 2 * r3 + r4)
            distance += sixth * (x1 + 2 * x2 + 2 * x3 + x4)
            # _stick_at_zero, inlined: a braked wheel that would pass through zero stops there
            omega_f = 0.0 if brake_f > 0.0 and omega_f * new_omega_f < 0.0 else new_omega_f
            omega_r = 0.0 if brake_r > 0.0 and omega_r * new_omega_r < 0.0 else new_omega_r
            speed = new_speed if new_speed > 0.0 else 0.0   # the model does not reverse
            if omega_f < lowest_f:
                lowest_f = omega_f
            if omega_r < lowest_r:
                lowest_r = omega_r
        return PlantState(speed, omega_f, omega_r, distance, soc), lowest_f, lowest_r


def _max3(first: float, second: float, third: float) -> float:
    """max(first, second, third) with builtin max's comparisons, in its order (NaNs fall the same way)."""
    if second > first:
        first = second
    if third > first:
        first = third
    return first


def _pass_band(request_nm: float, motor: MotorParams) -> tuple[float, float, float]:
    """(request, low, high): for axle speeds low <= omega <= high the MCU delivers the request itself.

    Outside the band :func:`plant.motor.delivered_torque_nm` may not: above it the power limit
    P/|omega_m| binds, below it (regen) the fade. The band is shrunk by 1e-9 relative, so inside
    it the request is strictly within every limit and delivered_torque_nm returns it unchanged.
    """
    if request_nm == 0.0:
        return 0.0, -math.inf, math.inf
    magnitude = abs(request_nm)
    if magnitude > motor.peak_torque_nm:
        return request_nm, math.inf, -math.inf       # empty: always clamped
    # capped where the motor speed g*omega would overflow to inf (only a denormal request gets there)
    high = min(motor.peak_power_w / (magnitude * motor.gear_ratio) * (1.0 - 1e-9), 1e300)
    if request_nm > 0.0:
        return request_nm, -high, high
    low = motor.regen_fade_speed_radps * magnitude / (motor.peak_torque_nm * motor.gear_ratio) * (1.0 + 1e-9)
    return request_nm, max(low, math.ulp(0.0)), high   # > 0 even where a denormal request underflows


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

