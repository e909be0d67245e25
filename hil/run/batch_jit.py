"""The compiled batch kernel: `hil sim` for N vehicles, each vehicle's whole stop one numba loop.

:func:`simulate_batch_jit` takes what :func:`hil.run.batch.simulate_batch` takes and returns the
same metrics. Where the numpy kernel runs the tick over arrays of vehicles, this one runs the
tick of :mod:`hil.nodes.tick` (sense -> compute -> apply -> record -> advance) for one vehicle
at a time in compiled code (:mod:`plant.jit_vehicle`, :mod:`controller.jit_step`: the scalar
expressions, the same operands in the same order, the same libm), so a vehicle's per-tick cost is
its own substeps and nothing else: no array bookkeeping, no Python per tick.

- *Substeps*: each vehicle's own, the scalar model's choice (a-priori count, a-posteriori checks,
  recomputation); nothing to mask, since a vehicle runs alone.
- *Noise*: numba's generators are not numpy's PCG64, so each vehicle's slip noise is drawn in
  numpy from its own ``default_rng(seed)`` in blocks of :data:`BLOCK_TICKS` ticks
  (``standard_normal(2 * B)`` is the stream of B calls of ``standard_normal(2)``, tested) and
  passed to the loop, which runs one block per call.
- *Quantisation*: each signal's clamp, scale/offset and round-half-even of
  :class:`hil.wire.quantize.SignalQuantizer` (its ``divmod`` form for integer conversions too).
- *Compile time*: the first call in a process compiles (41-60 s measured on this 2-core machine under
  heavy load, benchmarks/bench_batch.py); numba's cache then keeps the machine code in ``NUMBA_CACHE_DIR`` (set here, if unset, to the user's cache folder
  ``~/.cache/brake-hil/numba/<digest of the compiled sources>``, see :mod:`hil.jit_cache`; never beside the sources),
  so later processes load it in a few seconds (2.8-4.4 s under the same load).

Needs numba (``pip install 'brake-hil[fast]'``); :func:`hil.run.batch.choose_kernel` falls back
to the numpy kernel without it and says so.
"""
from __future__ import annotations

import math

import numpy as np


from hil.jit_cache import use_default_cache_dir  # noqa: E402

use_default_cache_dir()   # before numba loads (hil.jit_cache)

from controller import jit_step  # noqa: E402  (after NUMBA_CACHE_DIR)
from controller.batch import _INIT  # noqa: E402
from hil.errors import HilError  # noqa: E402
from hil.run.batchsummary import vehicle_summary  # noqa: E402
from hil.run.config import RunSetup  # noqa: E402
from hil.wire.quantize import message_quantizers  # noqa: E402
from hil.wire.signals import rig_messages  # noqa: E402
from plant import jit_vehicle  # noqa: E402
from plant.driver import StepBrake  # noqa: E402
from plant.jit_equations import njit, pymax2  # noqa: E402

BLOCK_TICKS = 2048   # ticks of slip noise drawn per call of the compiled loop
_RECORDED = ("speed_mps", "distance_m", "slip_front", "slip_rear", "slip_ref_front", "slip_ref_rear",
             "battery_voltage_v", "battery_current_a", "friction_power_w", "mode", "torque_net_front_nm",
             "torque_net_rear_nm")
# the measurement fields of controller.brake_controller.Measurements, in the order of the held values
_FIELDS = ("wheel_speed_front_radps", "wheel_speed_rear_radps", "vehicle_speed_mps", "vehicle_accel_mps2",
           "motor_speed_front_radps", "motor_speed_rear_radps", "brake_pedal", "accel_pedal", "soc",
           "battery_voltage_v", "battery_current_a", "charge_current_limit_a", "discharge_current_limit_a")
_COMMANDS = ("motor_torque_front_nm", "motor_torque_rear_nm", "friction_torque_front_nm", "friction_torque_rear_nm")
_STATE, _INPUTS, _HELD, _MODE = 0, 5, 11, 11 + len(_FIELDS)   # offsets in the carried values


# --- the wire: hil.wire.quantize.SignalQuantizer for one value ------------------------------------


def _quantizer_row(quantizer) -> list[float]:
    """[has_min, min, has_max, max, identity, integer, scale, offset] of a SignalQuantizer."""
    return [float(quantizer.minimum is not None), float(quantizer.minimum or 0.0),
            float(quantizer.maximum is not None), float(quantizer.maximum or 0.0),
            float(quantizer.identity), float(quantizer.integer), float(quantizer.scale), float(quantizer.offset)]


@njit
def _rint(value):
    return np.rint(value)


@njit
def _divmod_quotient_is_exact(shifted, scale):
    """numpy's divmod(shifted, scale): (the floor quotient, whether the remainder is zero)."""
    mod = np.fmod(shifted, scale)
    div = (shifted - mod) / scale
    if mod != 0.0:
        if (scale < 0) != (mod < 0):
            div -= 1.0
        return 0.0, False
    if div != 0.0:
        floordiv = math.floor(div)
        if div - floordiv > 0.5:
            floordiv += 1.0
        return floordiv, True
    return math.copysign(0.0, shifted / scale), True


@njit
def quantize_value(value, q):
    """SignalQuantizer.__call__ for one value: the DBC's clamp, encode (round half even) and decode."""
    if q[0] == 1.0 and value < q[1]:
        value = q[1]
    if q[2] == 1.0 and value > q[3]:
        value = q[3]
    if q[4] == 1.0:
        return _rint(value)
    scale, offset = q[6], q[7]
    shifted = value if offset == 0 else value - offset
    if q[5] == 1.0:
        quotient, exact = _divmod_quotient_is_exact(shifted, scale)
        raw = quotient if exact else _rint(shifted / scale)
    else:
        raw = _rint(shifted / scale)
    product = raw * scale
    return product if offset == 0 and scale > 0 else product + offset


# --- the tick loop of one vehicle (hil.nodes.tick) ------------------------------------------------


@njit
def run_block(p, cells, c, period, level, start_s, max_duration_s, stop_at_standstill, standstill_mps, sigma,
              draws, field_ticks, field_quant, command_quant, quantize, carry, tick, record):
    """Run ticks from ``tick`` for ``len(draws)`` ticks or to the scenario's end; (finished, next tick).

    ``carry`` holds the vehicle's state, held inputs, the ECU's held measurements and mode between calls;
    ``record[:, k]`` receives tick k's trace columns (_RECORDED).
    """
    values = np.empty(field_ticks.shape[0])
    held = carry[_HELD:_MODE]
    speed, omega_f, omega_r, distance, soc = carry[0], carry[1], carry[2], carry[3], carry[4]
    request_f, request_r, brake_f, brake_r, dist_f, dist_r = carry[5], carry[6], carry[7], carry[8], carry[9], carry[10]
    mode = carry[_MODE]
    for j in range(draws.shape[0]):
        if tick >= record.shape[1]:
            return -1, tick
        t = tick * period
        # 1. sense: the outputs at x_k under the inputs held from the last tick
        at_state = jit_vehicle.forces(p, speed, omega_f, omega_r)
        slip_f, slip_r, accel = at_state[0], at_state[1], at_state[2]
        motor_f, motor_r = jit_vehicle.delivered_motor_torques(p, omega_f, omega_r, request_f, request_r)
        current, voltage = jit_vehicle.battery(p, cells, omega_f, omega_r, soc, motor_f, motor_r)
        meas_f = slip_f * (1.0 + sigma * draws[j, 0])
        meas_r = slip_r * (1.0 + sigma * draws[j, 1])
        brake_pedal = level if t >= start_s else 0.0
        values[0] = jit_vehicle.wheel_speed_for_slip(meas_f, omega_f, speed, p.radius_front_m, p.slip_floor_mps)
        values[1] = jit_vehicle.wheel_speed_for_slip(meas_r, omega_r, speed, p.radius_rear_m, p.slip_floor_mps)
        values[2] = speed
        values[3] = accel
        values[4] = omega_f * p.gear_front
        values[5] = omega_r * p.gear_rear
        values[6] = brake_pedal
        values[7] = 0.0
        values[8] = soc
        values[9] = voltage
        values[10] = current
        values[11] = jit_vehicle.charge_current_limit_a(soc, p)
        values[12] = jit_vehicle.discharge_current_limit_a(soc, p)
        for f in range(values.shape[0]):
            if tick % field_ticks[f] == 0:
                held[f] = quantize_value(values[f], field_quant[f]) if quantize else values[f]
        # 2. compute
        out = jit_step.step(c, mode, held[0], held[1], held[2], held[6], held[7], held[4], held[5], held[9],
                            held[11], held[12])
        mode = out[0]
        # 3. apply (the plant holds max(request, 0) of the friction torques)
        if quantize:
            request_f = quantize_value(out[1], command_quant[0])
            request_r = quantize_value(out[2], command_quant[1])
            brake_f = pymax2(quantize_value(out[3], command_quant[2]), 0.0)
            brake_r = pymax2(quantize_value(out[4], command_quant[3]), 0.0)
        else:
            request_f, request_r = out[1], out[2]
            brake_f, brake_r = pymax2(out[3], 0.0), pymax2(out[4], 0.0)
        # 4. record
        motor_f, motor_r = jit_vehicle.delivered_motor_torques(p, omega_f, omega_r, request_f, request_r)
        current, voltage = jit_vehicle.battery(p, cells, omega_f, omega_r, soc, motor_f, motor_r)
        record[0, tick] = speed
        record[1, tick] = distance
        record[2, tick] = slip_f
        record[3, tick] = slip_r
        record[4, tick] = out[5]
        record[5, tick] = out[5]
        record[6, tick] = voltage
        record[7, tick] = current
        record[8, tick] = brake_f * abs(omega_f) + brake_r * abs(omega_r)
        record[9, tick] = mode
        record[10, tick] = out[6]
        record[11, tick] = out[7]
        # 5. advance, unless the scenario has ended (PlantSide.finished)
        if t >= max_duration_s - 1e-9 or (stop_at_standstill and speed <= standstill_mps and brake_pedal > 0.0):
            return 1, tick + 1
        speed, omega_f, omega_r, distance, soc = jit_vehicle.step(
            p, cells, speed, omega_f, omega_r, distance, soc, request_f, request_r, brake_f, brake_r, dist_f, dist_r,
            period, at_state)
        tick += 1
    carry[0], carry[1], carry[2], carry[3], carry[4] = speed, omega_f, omega_r, distance, soc
    carry[5], carry[6], carry[7], carry[8] = request_f, request_r, brake_f, brake_r
    carry[_MODE] = mode
    return 0, tick


# --- the batch ------------------------------------------------------------------------------------


class _Wire:
    """Per sensor field its message's cycle in ticks and its quantiser row; per command its quantiser row."""

    def __init__(self, db, period: float):
        from hil.nodes.plant_side import sensor_schedule

        messages = rig_messages(db)
        schedule = sensor_schedule(db, period)
        ticks, rows = {}, {}
        for name, fields in messages.sensor.items():
            for signal, quantizer in message_quantizers(db, name, tuple(fields)).items():
                ticks[fields[signal]] = schedule[name]
                rows[fields[signal]] = _quantizer_row(quantizer)
        self.field_ticks = np.array([ticks[field] for field in _FIELDS], dtype=np.int64)
        self.field_quant = np.array([rows[field] for field in _FIELDS], dtype=float)
        commands = {}
        for name, fields in messages.command.items():
            for signal, quantizer in message_quantizers(db, name, tuple(fields)).items():
                commands[fields[signal]] = _quantizer_row(quantizer)
        self.command_quant = np.array([commands[field] for field in _COMMANDS], dtype=float)


def simulate_batch_jit(setups: list[RunSetup], *, quantize: bool) -> list[dict]:
    """:func:`hil.run.batch.simulate_batch` on the compiled kernel: every setup's scenario to its end,
    one vehicle after the other; for each, summarize()'s metrics and ``simulated_s``."""

    if not setups:
        return []
    periods = {s.settings.control_period_s for s in setups}
    if len(periods) != 1:
        raise HilError("the cases of one batch must share the control period")
    period = periods.pop()
    wires: dict = {}
    results = []
    buffers: dict = {}
    constants: dict = {}
    for setup in setups:
        settings = setup.settings
        scenario = settings.scenario
        if not isinstance(scenario.driver, StepBrake):
            raise HilError(f"scenario {scenario.name!r} has no batch form "
                           "(the batch kernel runs the stop scenarios: emergency, locked)")
        wire = wires.get(id(setup.db))
        if wire is None:
            wire = wires[id(setup.db)] = _Wire(setup.db, period)
        vehicle = setup.vehicle
        key = (id(vehicle), settings.surface_name, id(setup.controller))   # the setups hold them alive meanwhile
        if key not in constants:
            constants[key] = (jit_vehicle.plant_constants(vehicle, vehicle.surface(settings.surface_name)),
                              jit_vehicle.cell_table(vehicle), jit_step.controller_constants(setup.controller))
        p, cells, c = constants[key]
        state = scenario.initial_state(vehicle)
        carry = np.zeros(_MODE + 1)
        carry[:5] = (state.speed_mps, state.omega_front_radps, state.omega_rear_radps, state.distance_m, state.soc)
        brakes = vehicle.friction_brake
        # the plant's safe inputs at t = 0: motors off, pedal 0 x pedal torque, the disturbance on each axle
        carry[5:11] = (0.0, 0.0, 0.0 * brakes.pedal_torque_front_nm, 0.0 * brakes.pedal_torque_rear_nm,
                       settings.disturbance_nm, settings.disturbance_nm)
        carry[_HELD:_MODE] = np.nan
        carry[_MODE] = _INIT
        capacity = int(math.ceil(scenario.max_duration_s / period)) + 2
        record = buffers.get(capacity)
        if record is None:
            record = buffers[capacity] = np.empty((len(_RECORDED), capacity))
        noise = settings.noise
        rng = np.random.default_rng(settings.seed) if noise.enabled else None
        quiet = np.zeros((BLOCK_TICKS, 2))
        tick, finished = 0, 0
        while finished == 0:
            draws = quiet if rng is None else rng.standard_normal(2 * BLOCK_TICKS).reshape(BLOCK_TICKS, 2)
            finished, tick = run_block(p, cells, c, period, float(scenario.driver.level),
                                       float(scenario.driver.start_s), float(scenario.max_duration_s),
                                       bool(scenario.stop_at_standstill), float(scenario.standstill_speed_mps),
                                       float(noise.relative_sigma), draws, wire.field_ticks, wire.field_quant,
                                       wire.command_quant, bool(quantize), carry, tick, record)
        if finished < 0:
            raise HilError(f"scenario {scenario.name!r} ran past its {scenario.max_duration_s} s")
        recorded = {name: record[k, :tick] for k, name in enumerate(_RECORDED)}
        results.append(vehicle_summary(setup, recorded, period))
    return results
