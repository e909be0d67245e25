"""The plant's batch form: the equations of :mod:`plant.vehicle`, :mod:`plant.motor`, :mod:`plant.battery`
and :mod:`plant.sensors` over numpy arrays of N vehicles. The scalar code stays the reference.

Every expression here is the scalar one with the same operands in the same order (IEEE-754
arithmetic, ``sin``/``atan``/``cos``/``**`` are elementwise the same in numpy as in :mod:`math` on
this platform; ``tanh`` is not, so Eq. 8's tanh goes through :func:`math.tanh` on the few vehicles
below 4.8 m/s, where it is not +-1), so a vehicle of the batch follows its scalar run to the bit;
tests/plant/test_batch.py and tests/hil/run/test_batch.py hold it to that.

Each vehicle has its own parameters: a constant that differs between vehicles is an array of
shape (N,), one that all share stays a float (:class:`BatchPlantParams`).

Adaptive substeps (:meth:`BatchPlant.step`): every vehicle gets the substep count the scalar
:meth:`plant.vehicle.VehicleModel.step` would choose for it (the same a-priori count, the same
a-posteriori checks and recomputation), and integrates with its own h = T / count. The batch is
sorted by count at the start of the period, so on substep j the vehicles still integrating are a
prefix of the arrays (those with count > j); the others are frozen, their period done. Nothing is
shared between vehicles, so this changes no result: each vehicle sees exactly the sequence of RK4
substeps of its scalar run.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plant.params import SurfaceParams, VehicleParams
from plant.tire import max_slope
from plant.vehicle import IntegratorSettings

from plant.batch_equations import delivered_torque_nm, saturating_tanh  # noqa: F401 (re-exported)


def _uniform_or_array(values: list[float]):
    """A float when every vehicle has the same value, else an array (N,)."""
    first = values[0]
    if all(value == first for value in values):
        return float(first)
    return np.array(values, dtype=float)


# Per-vehicle constants of the plant, in the names of plant.vehicle._Constants (plus the battery, motors and
# the substep sizing). Each is computed by the scalar expression from the vehicle's own parameters.
_FIELDS = {
    "slip_floor_mps": lambda v, s, st: st.slip_speed_floor_mps,
    "radius_front_m": lambda v, s, st: v.front_wheel.loaded_radius_m,
    "radius_rear_m": lambda v, s, st: v.rear_wheel.loaded_radius_m,
    "inertia_front_kgm2": lambda v, s, st: v.axle_inertia_kgm2("front"),
    "inertia_rear_kgm2": lambda v, s, st: v.axle_inertia_kgm2("rear"),
    "damping_front_nmspr": lambda v, s, st: v.front_wheel.damping_nmspr,
    "damping_rear_nmspr": lambda v, s, st: v.rear_wheel.damping_nmspr,
    "gear_front": lambda v, s, st: v.front_motor.gear_ratio,
    "gear_rear": lambda v, s, st: v.rear_motor.gear_ratio,
    "peak_torque_front_nm": lambda v, s, st: v.front_motor.peak_torque_nm,
    "peak_torque_rear_nm": lambda v, s, st: v.rear_motor.peak_torque_nm,
    "peak_power_front_w": lambda v, s, st: v.front_motor.peak_power_w,
    "peak_power_rear_w": lambda v, s, st: v.rear_motor.peak_power_w,
    "efficiency_front": lambda v, s, st: v.front_motor.efficiency,
    "efficiency_rear": lambda v, s, st: v.rear_motor.efficiency,
    "regen_fade_front_radps": lambda v, s, st: v.front_motor.regen_fade_speed_radps,
    "regen_fade_rear_radps": lambda v, s, st: v.rear_motor.regen_fade_speed_radps,
    "fade_tau_front_s": lambda v, s, st: (v.axle_inertia_kgm2("front") * v.front_motor.regen_fade_speed_radps
                                          / (v.front_motor.gear_ratio ** 2 * v.front_motor.peak_torque_nm)),
    "fade_tau_rear_s": lambda v, s, st: (v.axle_inertia_kgm2("rear") * v.rear_motor.regen_fade_speed_radps
                                         / (v.rear_motor.gear_ratio ** 2 * v.rear_motor.peak_torque_nm)),
    "pacejka_b": lambda v, s, st: s.stiffness_b,
    "pacejka_c": lambda v, s, st: s.shape_c,
    "pacejka_e": lambda v, s, st: s.curvature_e,
    "peak_mu": lambda v, s, st: s.mu_scale * s.peak_d,
    "slope_max": lambda v, s, st: max_slope(s),
    "drag_factor_kgpm": lambda v, s, st: 0.5 * v.body.air_density_kgpm3 * v.body.drag_coefficient * v.body.frontal_area_m2,
    "gravity_mps2": lambda v, s, st: v.body.gravity_mps2,
    "cg_to_front_axle_m": lambda v, s, st: v.body.cg_to_front_axle_m,
    "cg_to_rear_axle_m": lambda v, s, st: v.body.cg_to_rear_axle_m,
    "wheelbase_m": lambda v, s, st: v.body.wheelbase_m,
    "cg_height_m": lambda v, s, st: v.body.cg_height_m,
    "mass_kg": lambda v, s, st: v.body.mass_kg,
    "load_scale_kgpm": lambda v, s, st: v.body.mass_kg / v.body.wheelbase_m,
    "rolling_a": lambda v, s, st: v.rolling_resistance.coefficient_a,
    "rolling_b_spm": lambda v, s, st: v.rolling_resistance.coefficient_b_spm,
    "rolling_c_s2pm2": lambda v, s, st: v.rolling_resistance.coefficient_c_s2pm2,
    "rolling_load_exponent": lambda v, s, st: v.rolling_resistance.load_exponent,
    "rolling_pressure_front": lambda v, s, st: v.front_wheel.tire_pressure_pa ** v.rolling_resistance.pressure_exponent,
    "rolling_pressure_rear": lambda v, s, st: v.rear_wheel.tire_pressure_pa ** v.rolling_resistance.pressure_exponent,
    "cells_series": lambda v, s, st: float(v.battery.cells_series),
    "cells_parallel": lambda v, s, st: float(v.battery.cells_parallel),
    "capacity_c": lambda v, s, st: v.battery.cell_capacity_c,
    "max_charge_current_a": lambda v, s, st: v.battery.max_charge_current_a,
    "max_discharge_current_a": lambda v, s, st: v.battery.max_discharge_current_a,
    "charge_taper_start_soc": lambda v, s, st: v.battery.charge_taper_start_soc,
    "substep_factor": lambda v, s, st: st.substep_factor,
}


class BatchPlantParams:
    """Per-vehicle plant constants: each attribute a float (shared) or an array (N,)."""

    __slots__ = tuple(_FIELDS) + ("size", "cells", "max_substeps", "slip_window")

    @classmethod
    def of(cls, vehicles: list[VehicleParams], surfaces: list[SurfaceParams],
           settings: IntegratorSettings = IntegratorSettings()) -> "BatchPlantParams":
        params = cls()
        for name, value in _FIELDS.items():
            setattr(params, name, _uniform_or_array([value(v, s, settings) for v, s in zip(vehicles, surfaces)]))
        tables = {(v.cell_soc, v.cell_ocv_v, v.cell_rint_ohm) for v in vehicles}
        if len(tables) != 1:
            raise ValueError("the vehicles of one batch must share one cell table")
        soc, ocv, rint = tables.pop()
        params.cells = (np.array(soc), np.array(ocv), np.array(rint))
        params.max_substeps = settings.max_substeps
        params.slip_window = settings.slip_window_per_step
        params.size = len(vehicles)
        return params

    def take(self, index: np.ndarray) -> "BatchPlantParams":
        """The constants of the vehicles ``index`` (an index array or a slice), in that order."""
        params = BatchPlantParams()
        for name in _FIELDS:
            value = getattr(self, name)
            setattr(params, name, value[index] if isinstance(value, np.ndarray) else value)
        params.cells, params.max_substeps, params.slip_window = self.cells, self.max_substeps, self.slip_window
        params.size = len(np.arange(self.size)[index])
        return params


@dataclass
class BatchState:
    """:class:`plant.vehicle.PlantState` of N vehicles (arrays (N,))."""

    speed_mps: np.ndarray
    omega_front_radps: np.ndarray
    omega_rear_radps: np.ndarray
    distance_m: np.ndarray
    soc: np.ndarray

    def take(self, index) -> "BatchState":
        return BatchState(*(getattr(self, f)[index].copy() for f in _STATE_FIELDS))

    def put(self, index, other: "BatchState") -> None:
        for f in _STATE_FIELDS:
            getattr(self, f)[index] = getattr(other, f)


_STATE_FIELDS = ("speed_mps", "omega_front_radps", "omega_rear_radps", "distance_m", "soc")


@dataclass
class BatchInputs:
    """:class:`plant.vehicle.PlantInputs` of N vehicles (arrays (N,)), held over the period."""

    motor_torque_front_nm: np.ndarray
    motor_torque_rear_nm: np.ndarray
    friction_torque_front_nm: np.ndarray
    friction_torque_rear_nm: np.ndarray
    disturbance_front_nm: np.ndarray
    disturbance_rear_nm: np.ndarray

    def take(self, index) -> "BatchInputs":
        return BatchInputs(*(getattr(self, f)[index] for f in _INPUT_FIELDS))


_INPUT_FIELDS = ("motor_torque_front_nm", "motor_torque_rear_nm", "friction_torque_front_nm",
                 "friction_torque_rear_nm", "disturbance_front_nm", "disturbance_rear_nm")


# --- battery (plant.battery) --------------------------------------------------------------------


def _interp(grid: np.ndarray, values: np.ndarray, soc: np.ndarray) -> np.ndarray:
    """:meth:`plant.battery.CellTable._interp` elementwise (bisect_right, the same expression)."""
    index = np.clip(np.searchsorted(grid, soc, side="right") - 1, 0, len(grid) - 2)
    fraction = (soc - grid[index]) / (grid[index + 1] - grid[index])
    inner = values[index] + fraction * (values[index + 1] - values[index])
    return np.where(soc <= grid[0], values[0], np.where(soc >= grid[-1], values[-1], inner))


def electrical_power_w(motor_torque_nm, motor_speed_radps, efficiency):
    """Eq. 9 numerator per motor, :func:`plant.battery.electrical_power_w` elementwise [W]."""
    mechanical = motor_torque_nm * motor_speed_radps
    return np.where(mechanical > 0, mechanical / efficiency, mechanical * efficiency)


def operating_point(power_w, soc, p: BatchPlantParams):
    """(current [A], voltage [V]): :func:`plant.battery.operating_point` elementwise (Eq. 9-10)."""
    grid, ocv, rint = p.cells
    open_circuit = p.cells_series * _interp(grid, ocv, soc)
    resistance = p.cells_series * _interp(grid, rint, soc) / p.cells_parallel
    discriminant = open_circuit * open_circuit - 4.0 * resistance * power_w
    limited = discriminant < 0.0
    root = np.sqrt(np.where(limited, 0.0, discriminant))
    current = np.where(limited, open_circuit / (2.0 * resistance), 2.0 * power_w / (open_circuit + root))
    return current, open_circuit - resistance * current


def battery(p: BatchPlantParams, omega_f, omega_r, soc, motor_f, motor_r):
    """:meth:`plant.vehicle.VehicleModel._battery`: (current, voltage) at the delivered motor torques."""
    power = (electrical_power_w(motor_f, p.gear_front * omega_f, p.efficiency_front)
             + electrical_power_w(motor_r, p.gear_rear * omega_r, p.efficiency_rear))   # Eq. 9
    return operating_point(power, soc, p)                                                 # Eq. 10


def charge_current_limit_a(soc, p: BatchPlantParams):
    """:func:`plant.battery.charge_current_limit_a` elementwise [A]."""
    start = p.charge_taper_start_soc
    taper = p.max_charge_current_a * (1.0 - soc) / (1.0 - start)
    return np.where(soc <= start, p.max_charge_current_a, np.where(soc >= 1.0, 0.0, taper))


def discharge_current_limit_a(soc, p: BatchPlantParams):
    """:func:`plant.battery.discharge_current_limit_a` elementwise [A]."""
    return np.where(soc > 0.0, p.max_discharge_current_a, 0.0)


# --- the vehicle model (plant.vehicle) ----------------------------------------------------------


def delivered_motor_torques(p: BatchPlantParams, omega_f, omega_r, request_f, request_r):
    front = delivered_torque_nm(request_f, p.gear_front * omega_f, p.peak_torque_front_nm, p.peak_power_front_w,
                                p.regen_fade_front_radps)
    rear = delivered_torque_nm(request_r, p.gear_rear * omega_r, p.peak_torque_rear_nm, p.peak_power_rear_w,
                               p.regen_fade_rear_radps)
    return front, rear


def _slip(omega, speed, radius, floor):
    wheel = omega * radius
    return (wheel - speed) / np.maximum(np.maximum(np.abs(wheel), np.abs(speed)), floor)     # Eq. 7


def _mu(slip, p: BatchPlantParams):
    bx = p.pacejka_b * slip
    return p.peak_mu * np.sin(p.pacejka_c * np.arctan(bx - p.pacejka_e * (bx - np.arctan(bx))))   # Eq. 6


def forces(p: BatchPlantParams, speed, omega_f, omega_r):
    """(slip_f, slip_r, V', F_z,f, F_z,r, mu_f, mu_r): :meth:`VehicleModel._forces` elementwise."""
    slip_f = _slip(omega_f, speed, p.radius_front_m, p.slip_floor_mps)
    slip_r = _slip(omega_r, speed, p.radius_rear_m, p.slip_floor_mps)
    mu_f, mu_r = _mu(slip_f, p), _mu(slip_r, p)
    drag = p.drag_factor_kgpm * speed * np.abs(speed)                                          # Eq. 1 drag
    accel = ((p.gravity_mps2 * (p.cg_to_rear_axle_m * mu_f + p.cg_to_front_axle_m * mu_r)
              - p.wheelbase_m * drag / p.mass_kg)
             / (p.wheelbase_m + p.cg_height_m * (mu_f - mu_r)))                                 # Eq. 12
    transfer = accel * p.cg_height_m
    scale = p.mass_kg / p.wheelbase_m
    load_f = scale * (p.gravity_mps2 * p.cg_to_rear_axle_m - transfer)                         # Eq. 3
    load_r = scale * (p.gravity_mps2 * p.cg_to_front_axle_m + transfer)                        # Eq. 4
    return slip_f, slip_r, accel, load_f, load_r, mu_f, mu_r


def _braked_wheel_acceleration(omega, other, brake, inertia, direction):
    """Eq. 2 with the Coulomb brake: ``direction`` +-1/0 (later stages), or None (first stage)."""
    if direction is not None:
        return np.where(direction == 0.0, 0.0, (other - direction * brake) / inertia)
    stuck = np.where(np.abs(other) <= brake, 0.0, (other - np.copysign(brake, other)) / inertia)
    return np.where(omega > 0.0, (other - brake) / inertia,
                    np.where(omega < 0.0, (other + brake) / inertia, stuck))


def derivatives(p: BatchPlantParams, speed, omega_f, omega_r, u: BatchInputs, dir_f=None, dir_r=None):
    """(V', omega_f', omega_r', x'): :meth:`VehicleModel._derivatives` elementwise (Eq. 12, 2)."""
    motor_f, motor_r = delivered_motor_torques(p, omega_f, omega_r, u.motor_torque_front_nm, u.motor_torque_rear_nm)
    floor = p.slip_floor_mps
    wheel_f = omega_f * p.radius_front_m
    wheel_r = omega_r * p.radius_rear_m
    abs_v = np.abs(speed)
    slip_f = (wheel_f - speed) / np.maximum(np.maximum(np.abs(wheel_f), abs_v), floor)          # Eq. 7
    slip_r = (wheel_r - speed) / np.maximum(np.maximum(np.abs(wheel_r), abs_v), floor)
    mu_f, mu_r = _mu(slip_f, p), _mu(slip_r, p)                                                # Eq. 6
    drag = p.drag_factor_kgpm * speed * abs_v                                                  # Eq. 1 drag
    accel = ((p.gravity_mps2 * (p.cg_to_rear_axle_m * mu_f + p.cg_to_front_axle_m * mu_r)
              - p.wheelbase_m * drag / p.mass_kg)
             / (p.wheelbase_m + p.cg_height_m * (mu_f - mu_r)))                                 # Eq. 12
    transfer = accel * p.cg_height_m
    load_f = p.load_scale_kgpm * (p.gravity_mps2 * p.cg_to_rear_axle_m - transfer)             # Eq. 3
    load_r = p.load_scale_kgpm * (p.gravity_mps2 * p.cg_to_front_axle_m + transfer)            # Eq. 4
    speed_term = ((p.rolling_a + p.rolling_b_spm * abs_v + p.rolling_c_s2pm2 * abs_v * abs_v)
                  * saturating_tanh(4.0 * speed))                                              # Eq. 8
    roll_f = np.where(load_f > 0.0, load_f ** p.rolling_load_exponent * p.rolling_pressure_front * speed_term
                      * p.radius_front_m, 0.0)
    roll_r = np.where(load_r > 0.0, load_r ** p.rolling_load_exponent * p.rolling_pressure_rear * speed_term
                      * p.radius_rear_m, 0.0)
    other_f = (motor_f * p.gear_front - p.radius_front_m * mu_f * load_f - roll_f
               - p.damping_front_nmspr * omega_f + u.disturbance_front_nm)                     # Eq. 2
    other_r = (motor_r * p.gear_rear - p.radius_rear_m * mu_r * load_r - roll_r
               - p.damping_rear_nmspr * omega_r + u.disturbance_rear_nm)
    domega_f = _braked_wheel_acceleration(omega_f, other_f, u.friction_torque_front_nm, p.inertia_front_kgm2, dir_f)
    domega_r = _braked_wheel_acceleration(omega_r, other_r, u.friction_torque_rear_nm, p.inertia_rear_kgm2, dir_r)
    return accel, domega_f, domega_r, speed


def _brake_direction(omega, acceleration):
    """:func:`plant.vehicle._brake_direction` elementwise."""
    return np.where(omega != 0.0, np.copysign(1.0, omega),
                    np.where(acceleration == 0.0, 0.0, np.copysign(1.0, acceleration)))


def _window_slope(slip, window, p: BatchPlantParams):
    """:meth:`VehicleModel._window_slope` elementwise (the slope of Eq. 6 nearest lambda = 0)."""
    nearest = np.where(np.abs(slip) <= window, 0.0, slip - np.copysign(window, slip))
    b, e = p.pacejka_b, p.pacejka_e
    bx = b * nearest
    x = bx - e * (bx - np.arctan(bx))
    dx = b * (1.0 - e) + e * b / (1.0 + bx * bx)
    slope = p.peak_mu * np.cos(p.pacejka_c * np.arctan(x)) * p.pacejka_c * dx / (1.0 + x * x)
    return np.maximum(np.abs(slope), 1e-3 * p.slope_max)


def substep_count(p: BatchPlantParams, state: BatchState, dt_s: float, global_slope: np.ndarray,
                  fade_f: np.ndarray, fade_r: np.ndarray) -> np.ndarray:
    """:meth:`VehicleModel.substep_count` per vehicle: ``global_slope`` True takes B*C*D (window None)."""
    floor = p.slip_floor_mps
    speed, omega_f, omega_r = state.speed_mps, state.omega_front_radps, state.omega_rear_radps
    slip_f, slip_r, _, load_f, load_r, _, _ = forces(p, speed, omega_f, omega_r)
    tau = np.full(speed.shape, math.inf)
    for slip, omega, radius, inertia, load in ((slip_f, omega_f, p.radius_front_m, p.inertia_front_kgm2, load_f),
                                               (slip_r, omega_r, p.radius_rear_m, p.inertia_rear_kgm2, load_r)):
        slope = np.where(global_slope, p.slope_max, _window_slope(slip, p.slip_window, p))
        speed_scale = np.maximum(np.maximum(np.abs(speed), np.abs(omega * radius)), floor)
        tau = np.minimum(tau, inertia * speed_scale / (radius * radius * np.maximum(load, 1.0) * 1.2 * slope))
    tau = np.minimum(tau, np.maximum(np.abs(speed), floor) / (p.gravity_mps2 * p.slope_max))
    tau = np.where(fade_f, np.minimum(tau, p.fade_tau_front_s), tau)
    tau = np.where(fade_r, np.minimum(tau, p.fade_tau_rear_s), tau)
    count = np.ceil(dt_s / (p.substep_factor * tau))
    return np.maximum(1, np.minimum(count, p.max_substeps)).astype(np.int64)


def _regen_fades(p: BatchPlantParams, u: BatchInputs, lowest_f, lowest_r):
    return ((u.motor_torque_front_nm < 0.0) & (p.gear_front * lowest_f < p.regen_fade_front_radps),
            (u.motor_torque_rear_nm < 0.0) & (p.gear_rear * lowest_r < p.regen_fade_rear_radps))


def _integrate(p: BatchPlantParams, state: BatchState, u: BatchInputs, dt_s: float, count: np.ndarray):
    """Each vehicle's ``count`` RK4 substeps of h = dt/count (sorted by count: on substep j the
    vehicles with count > j are a prefix); also the lowest axle speeds of any stage."""
    order = np.argsort(-count, kind="stable")
    p_s, u_s, x = p.take(order), u.take(order), state.take(order)
    counts = count[order]
    motor_f, motor_r = delivered_motor_torques(p_s, x.omega_front_radps, x.omega_rear_radps,
                                               u_s.motor_torque_front_nm, u_s.motor_torque_rear_nm)
    current, _ = battery(p_s, x.omega_front_radps, x.omega_rear_radps, x.soc, motor_f, motor_r)
    # SOC moves ~1e-5 per period: its rate (Eq. 9-11) once per period, at its start (as the scalar model)
    x.soc = x.soc + dt_s * (-current / (p_s.cells_parallel * p_s.capacity_c))
    h_all = dt_s / counts
    speed, omega_f, omega_r, distance = x.speed_mps, x.omega_front_radps, x.omega_rear_radps, x.distance_m
    lowest_f, lowest_r = omega_f.copy(), omega_r.copy()
    # number of vehicles still integrating on substep j: counts sorted descending
    active = np.searchsorted(-counts, -np.arange(1, int(counts[0]) + 1), side="right") if counts.size else []
    n_prev = -1
    for n in active:
        n = int(n)
        if n != n_prev:
            pp, uu = p_s.take(slice(0, n)), u_s.take(slice(0, n))
            h = h_all[:n]
            half, sixth = 0.5 * h, h / 6.0
            brake_f, brake_r = uu.friction_torque_front_nm, uu.friction_torque_rear_nm
            n_prev = n
        v, wf, wr = speed[:n], omega_f[:n], omega_r[:n]
        k1 = derivatives(pp, v, wf, wr, uu)
        dir_f = _brake_direction(wf, k1[1])
        dir_r = _brake_direction(wr, k1[2])
        s2f, s2r = wf + half * k1[1], wr + half * k1[2]
        k2 = derivatives(pp, v + half * k1[0], s2f, s2r, uu, dir_f, dir_r)
        s3f, s3r = wf + half * k2[1], wr + half * k2[2]
        k3 = derivatives(pp, v + half * k2[0], s3f, s3r, uu, dir_f, dir_r)
        s4f, s4r = wf + h * k3[1], wr + h * k3[2]
        k4 = derivatives(pp, v + h * k3[0], s4f, s4r, uu, dir_f, dir_r)
        low_f = np.minimum(np.minimum(np.minimum(lowest_f[:n], s2f), s3f), s4f)
        low_r = np.minimum(np.minimum(np.minimum(lowest_r[:n], s2r), s3r), s4r)
        new_v = v + sixth * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        new_f = wf + sixth * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        new_r = wr + sixth * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        distance[:n] += sixth * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
        new_f = np.where((brake_f > 0.0) & (wf * new_f < 0.0), 0.0, new_f)     # stick at zero
        new_r = np.where((brake_r > 0.0) & (wr * new_r < 0.0), 0.0, new_r)
        omega_f[:n] = new_f
        omega_r[:n] = new_r
        speed[:n] = np.where(new_v > 0.0, new_v, 0.0)                          # the model does not reverse
        lowest_f[:n] = np.minimum(low_f, new_f)
        lowest_r[:n] = np.minimum(low_r, new_r)
    back = np.empty_like(order)
    back[order] = np.arange(order.size)
    return x.take(back), lowest_f[back], lowest_r[back]


class BatchPlant:
    """The plant of N vehicles, each on its own road and parameters: :class:`plant.vehicle.VehicleModel`."""

    def __init__(self, params: BatchPlantParams):
        self.params = params

    def outputs(self, state: BatchState, u: BatchInputs, p: BatchPlantParams | None = None) -> dict:
        """Slips, V', loads (input-independent) and battery current/voltage under ``u``
        (:meth:`VehicleModel.outputs`, the fields the rig reads)."""
        p = self.params if p is None else p
        slip_f, slip_r, accel, load_f, load_r, _, _ = forces(p, state.speed_mps, state.omega_front_radps,
                                                             state.omega_rear_radps)
        out = {"slip_front": slip_f, "slip_rear": slip_r, "acceleration_mps2": accel}
        out.update(self.battery_under(state, u, p))
        return out

    def battery_under(self, state: BatchState, u: BatchInputs, p: BatchPlantParams | None = None) -> dict:
        p = self.params if p is None else p
        motor_f, motor_r = delivered_motor_torques(p, state.omega_front_radps, state.omega_rear_radps,
                                                   u.motor_torque_front_nm, u.motor_torque_rear_nm)
        current, voltage = battery(p, state.omega_front_radps, state.omega_rear_radps, state.soc, motor_f, motor_r)
        return {"battery_current_a": current, "battery_voltage_v": voltage}

    def step(self, state: BatchState, u: BatchInputs, dt_s: float, p: BatchPlantParams | None = None) -> BatchState:
        """:meth:`VehicleModel.step` for every vehicle: its own a-priori substep count, the same a-posteriori
        checks (slip window, regen fade) and recomputation; the result of each vehicle's accepted pass."""
        p = self.params if p is None else p
        window = p.slip_window
        floor = p.slip_floor_mps
        n = state.speed_mps.size
        fade_f, fade_r = _regen_fades(p, u, state.omega_front_radps, state.omega_rear_radps)
        global_slope = np.zeros(n, dtype=bool)
        count = substep_count(p, state, dt_s, global_slope, fade_f, fade_r)
        result = BatchState(*(np.empty(n) for _ in _STATE_FIELDS))
        pending = np.arange(n)
        while pending.size:
            pp, uu, x0 = p.take(pending), u.take(pending), state.take(pending)
            new, lowest_f, lowest_r = _integrate(pp, x0, uu, dt_s, count[pending])
            result.put(pending, new)
            moved = np.maximum(
                np.abs(_slip(new.omega_front_radps, new.speed_mps, pp.radius_front_m, floor)
                       - _slip(x0.omega_front_radps, x0.speed_mps, pp.radius_front_m, floor)),
                np.abs(_slip(new.omega_rear_radps, new.speed_mps, pp.radius_rear_m, floor)
                       - _slip(x0.omega_rear_radps, x0.speed_mps, pp.radius_rear_m, floor)))
            reached_f, reached_r = _regen_fades(pp, uu, lowest_f, lowest_r)
            old_g, old_f, old_r = global_slope[pending], fade_f[pending], fade_r[pending]
            new_g, new_f, new_r = old_g | (moved > window), old_f | reached_f, old_r | reached_r
            changed = (new_g != old_g) | (new_f != old_f) | (new_r != old_r)
            global_slope[pending], fade_f[pending], fade_r[pending] = new_g, new_f, new_r
            again = pending[changed]
            if not again.size:
                break
            needed = substep_count(p.take(again), state.take(again), dt_s, global_slope[again], fade_f[again],
                                   fade_r[again])
            more = needed > count[again]
            count[again[more]] = needed[more]
            pending = again[more]
        return result
