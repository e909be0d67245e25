"""`hil sim` for N vehicles at once: the batch kernel's tick loop, and the per-case setups it runs.

:func:`simulate_batch` runs a list of :class:`hil.run.config.RunSetup` (each exactly what
:func:`hil.run.sim.simulate` would run for that case) as one batch, and returns for each the
summary metrics of :func:`hil.analysis.metrics.summarize`, computed by the same functions from the
same trace columns. The tick is the one of :mod:`hil.nodes.tick`, in the same order:

1. sense: the plant's outputs at x_k under the held inputs, the slip noise (each vehicle its own
   ``numpy`` generator from its seed, drawn in blocks: ``standard_normal(2 * B)`` is the same stream
   as B calls of ``standard_normal(2)``, tests/hil/run/test_batch.py checks it), the readings and
   the pedals; each sensor message on the ticks its DBC cycle time makes it due, its values held
   by the ECU until the next one (the supervisor's latest frame);
2. compute: :func:`controller.batch.step` on the held values;
3. apply: the command values, with ``quantize`` through the DBC's resolution and range
   (:mod:`hil.wire.quantize`, the fast codec's encode/decode elementwise);
4. record: the trace columns the metrics read;
5. advance: :meth:`plant.batch.BatchPlant.step`, unless the vehicle's scenario has ended; a
   finished vehicle leaves the batch.

No frame can be lost or corrupted here, so the supervisors' safe states of the bus runs do not
occur (as in `hil sim`). The drivers the batch knows are the pedal steps of the stop scenarios
(``emergency``, ``locked``); the US06 leg's PI tracker has no batch form (refused, one line).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from controller import batch as controller_batch
from hil.errors import HilError
from hil.run.batchsummary import vehicle_summary
from hil.run.config import RunSetup
from hil.wire.quantize import message_quantizers
from hil.wire.signals import rig_messages
from plant.batch import (BatchInputs, BatchPlant, BatchPlantParams, BatchState, charge_current_limit_a,
                         discharge_current_limit_a)
from plant.driver import StepBrake

NOISE_BLOCK_TICKS = 256      # slip-noise draws taken from each vehicle's generator at a time
_RECORDED = ("speed_mps", "distance_m", "slip_front", "slip_rear", "slip_ref_front", "slip_ref_rear",
             "battery_voltage_v", "battery_current_a", "friction_power_w", "mode", "torque_net_front_nm",
             "torque_net_rear_nm")


@dataclass(frozen=True)
class Overrides:
    """Case parameters beyond :class:`RunConfig`'s, applied to a loaded setup (:func:`case_setup`).

    ``mu_scale`` scales the road's friction (the plant's surface; the controller keeps assuming the
    named surface), ``initial_soc`` is the scenario's SOC at t = 0, ``eta_mps2``/``boundary_layer``/
    ``max_gain_per_tick`` are the controller's eta, phi and g_max, ``mass_kg`` and
    ``wheel_inertia_kgm2`` (each wheel) are the plant's (the controller keeps its own model);
    ``initial_speed_mps`` is the speed the stop starts from.
    None leaves the file's value.
    """

    mu_scale: float | None = None
    initial_soc: float | None = None
    eta_mps2: float | None = None
    boundary_layer: float | None = None
    max_gain_per_tick: float | None = None
    mass_kg: float | None = None
    wheel_inertia_kgm2: float | None = None
    initial_speed_mps: float | None = None


def case_setup(setup: RunSetup, overrides: Overrides) -> RunSetup:
    """``setup`` with ``overrides`` applied: what the scalar `hil sim` and the batch both run for a case."""
    vehicle, controller, settings = setup.vehicle, setup.controller, setup.settings
    if overrides.mu_scale is not None:   # every piece of a road of pieces (plant.road)
        from plant.road import parse_road

        names = parse_road(settings.surface_name, tuple(vehicle.surfaces)).names
        scaled = {name: dataclasses.replace(vehicle.surface(name), mu_scale=overrides.mu_scale) for name in names}
        vehicle = dataclasses.replace(vehicle, surfaces={**vehicle.surfaces, **scaled})
    if overrides.mass_kg is not None:
        vehicle = dataclasses.replace(vehicle, body=dataclasses.replace(vehicle.body, mass_kg=overrides.mass_kg))
    if overrides.wheel_inertia_kgm2 is not None:
        vehicle = dataclasses.replace(
            vehicle, front_wheel=dataclasses.replace(vehicle.front_wheel, wheel_inertia_kgm2=overrides.wheel_inertia_kgm2),
            rear_wheel=dataclasses.replace(vehicle.rear_wheel, wheel_inertia_kgm2=overrides.wheel_inertia_kgm2))
    smc = {name: getattr(overrides, name) for name in ("eta_mps2", "boundary_layer", "max_gain_per_tick")
           if getattr(overrides, name) is not None}
    if smc:
        controller = dataclasses.replace(controller, smc=dataclasses.replace(controller.smc, **smc))
    scenario = {name: getattr(overrides, name) for name in ("initial_soc", "initial_speed_mps")
                if getattr(overrides, name) is not None}
    if scenario:
        settings = dataclasses.replace(settings, scenario=dataclasses.replace(settings.scenario, **scenario))
    return dataclasses.replace(setup, vehicle=vehicle, controller=controller, settings=settings)


class _Wire:
    """The values each signal carries: exact (identity) or through the DBC's quantisation."""

    def __init__(self, db, quantize: bool):
        self.quantize = quantize
        messages = rig_messages(db)
        self.sensor_messages, self.command_messages = messages.sensor, messages.command
        self.sensor = {name: message_quantizers(db, name, tuple(fields)) for name, fields in messages.sensor.items()}
        self.command = {name: message_quantizers(db, name, tuple(fields)) for name, fields in messages.command.items()}

    def carry(self, quantizers: dict, signal: str, values: np.ndarray) -> np.ndarray:
        return quantizers[signal](values) if self.quantize else values


def _uniform(setups: list[RunSetup], what: str, value) -> object:
    values = {value(s) for s in setups}
    if len(values) != 1:
        raise HilError(f"the cases of one batch must share the {what}")
    return values.pop()


KERNELS = ("auto", "numba", "numpy")
FAST_EXTRA_HINT = "pip install 'brake-hil[fast]'"


def choose_kernel(requested: str = "auto") -> tuple[str, str]:
    """(kernel, a sentence saying which and why): ``numba`` (the compiled kernel, :mod:`hil.run.batch_jit`)
    when numba imports, else ``numpy`` (this module); ``requested`` "numba" without numba is an error."""
    if requested not in KERNELS:
        raise HilError(f"kernel {requested!r}: choose one of {', '.join(KERNELS)}")
    if requested == "numpy":
        return "numpy", "batch kernel: numpy (as asked)"
    try:
        import numba
    except ImportError:
        if requested == "numba":
            raise HilError(f"kernel numba: numba is not installed ({FAST_EXTRA_HINT})") from None
        return "numpy", f"batch kernel: numpy (numba is not installed; {FAST_EXTRA_HINT} for the compiled kernel)"
    return "numba", f"batch kernel: numba {numba.__version__} (compiled)"


def simulate_batch(setups: list[RunSetup], *, quantize: bool, kernel: str = "auto") -> list[dict]:
    """Run every setup's scenario to its end condition; for each, summarize()'s metrics and ``simulated_s``
    (its simulated time). ``kernel``: :func:`choose_kernel`'s choice (numba where installed, else numpy);
    both give every vehicle its scalar `hil sim` result (tests/hil/run/test_batch.py)."""
    if choose_kernel(kernel)[0] == "numba":
        from hil.run.batch_jit import simulate_batch_jit

        return simulate_batch_jit(setups, quantize=quantize)
    # the kernel evaluates both sides of its np.where masks (e.g. P/omega at omega = 0): no warnings
    with np.errstate(all="ignore"):
        return _simulate_batch(setups, quantize=quantize)


def _simulate_batch(setups: list[RunSetup], *, quantize: bool) -> list[dict]:
    from hil.nodes.plant_side import sensor_schedule

    if not setups:
        return []
    n = len(setups)
    period = _uniform(setups, "control period", lambda s: s.settings.control_period_s)
    db = setups[0].db
    schedule = sensor_schedule(db, period)
    for setup in setups:
        if not isinstance(setup.settings.scenario.driver, StepBrake):
            raise HilError(f"scenario {setup.settings.scenario.name!r} has no batch form "
                           "(the batch kernel runs the stop scenarios: emergency, locked)")
    wire = _Wire(db, quantize)
    vehicles = [s.vehicle for s in setups]
    surfaces = [s.vehicle.surface(s.settings.surface_name) for s in setups]
    params = BatchPlantParams.of(vehicles, surfaces)
    plant = BatchPlant(params)
    ctrl_params = controller_batch.BatchControllerParams([s.controller for s in setups])
    scenarios = [s.settings.scenario for s in setups]
    initial = [sc.initial_state(v) for sc, v in zip(scenarios, vehicles)]
    state = BatchState(*(np.array([getattr(x, f) for x in initial], dtype=float)
                         for f in ("speed_mps", "omega_front_radps", "omega_rear_radps", "distance_m", "soc")))
    disturbance = np.array([s.settings.disturbance_nm for s in setups], dtype=float)
    zeros = np.zeros(n)
    # the plant's safe inputs at t = 0: motors off, pedal 0 x pedal torque
    inputs = BatchInputs(zeros.copy(), zeros.copy(), 0.0 * np.array([v.friction_brake.pedal_torque_front_nm for v in vehicles]),
                         0.0 * np.array([v.friction_brake.pedal_torque_rear_nm for v in vehicles]),
                         disturbance, disturbance.copy())
    level = np.array([sc.driver.level for sc in scenarios], dtype=float)
    start = np.array([sc.driver.start_s for sc in scenarios], dtype=float)
    max_duration = np.array([sc.max_duration_s for sc in scenarios], dtype=float)
    stop_at = np.array([sc.stop_at_standstill for sc in scenarios], dtype=bool)
    standstill = np.array([sc.standstill_speed_mps for sc in scenarios], dtype=float)
    noise_on = np.array([s.settings.noise.enabled for s in setups], dtype=bool)
    sigma = np.array([s.settings.noise.relative_sigma for s in setups], dtype=float)
    generators = [np.random.default_rng(s.settings.seed) for s in setups]
    draws = np.zeros((n, NOISE_BLOCK_TICKS, 2))
    mode = np.full(n, controller_batch._INIT)
    held = {field: np.full(n, np.nan) for fields in wire.sensor_messages.values() for field in fields.values()}
    floor = params.slip_floor_mps
    gear_f, gear_r = params.gear_front, params.gear_rear

    capacity = 1024
    record = {name: np.empty((capacity, n)) for name in _RECORDED}
    ticks_run = np.zeros(n, dtype=np.int64)
    active = np.arange(n)
    p = params
    tick = 0
    while active.size:
        if active.size != p.size:
            p = params.take(active)
        t = tick * period
        # 1. sense (the noise of this tick: each vehicle's next two draws)
        block = tick % NOISE_BLOCK_TICKS
        if block == 0:
            for i in active:
                if noise_on[i]:
                    draws[i] = generators[i].standard_normal(2 * NOISE_BLOCK_TICKS).reshape(NOISE_BLOCK_TICKS, 2)
        sensed = plant.outputs(state, inputs, p)
        draw_f = np.where(noise_on[active], draws[active, block, 0], 0.0)
        draw_r = np.where(noise_on[active], draws[active, block, 1], 0.0)
        slip_meas_f = sensed["slip_front"] * (1.0 + sigma[active] * draw_f)
        slip_meas_r = sensed["slip_rear"] * (1.0 + sigma[active] * draw_r)
        speed = state.speed_mps
        values = {
            "wheel_speed_front_radps": _wheel_speed_for_slip(slip_meas_f, state.omega_front_radps, speed,
                                                             p.radius_front_m, floor),
            "wheel_speed_rear_radps": _wheel_speed_for_slip(slip_meas_r, state.omega_rear_radps, speed,
                                                            p.radius_rear_m, floor),
            "vehicle_speed_mps": speed,
            "vehicle_accel_mps2": sensed["acceleration_mps2"],
            "motor_speed_front_radps": state.omega_front_radps * p.gear_front,
            "motor_speed_rear_radps": state.omega_rear_radps * p.gear_rear,
            "soc": state.soc,
            "battery_voltage_v": sensed["battery_voltage_v"],
            "battery_current_a": sensed["battery_current_a"],
            "charge_current_limit_a": charge_current_limit_a(state.soc, p),
            "discharge_current_limit_a": discharge_current_limit_a(state.soc, p),
            "brake_pedal": np.where(t >= start[active], level[active], 0.0),
            "accel_pedal": np.zeros(active.size),
        }
        for name, ticks in schedule.items():
            if tick % ticks == 0:
                for signal, field in wire.sensor_messages[name].items():
                    held[field][active] = wire.carry(wire.sensor[name], signal, values[field])
        # 2. compute
        meas = {field: column[active] for field, column in held.items()}
        c = ctrl_params.take(active) if active.size != n else ctrl_params
        out = controller_batch.step(meas, mode[active], c)
        mode[active] = out["mode"]
        # 3. apply (the plant holds max(request, 0) of the friction torques)
        commanded = {}
        for name, fields in wire.command_messages.items():
            for signal, field in fields.items():
                commanded[field] = wire.carry(wire.command[name], signal, out[field])
        inputs = BatchInputs(commanded["motor_torque_front_nm"], commanded["motor_torque_rear_nm"],
                             np.maximum(commanded["friction_torque_front_nm"], 0.0),
                             np.maximum(commanded["friction_torque_rear_nm"], 0.0),
                             disturbance[active], disturbance[active])
        # 4. record
        if tick >= capacity:
            capacity *= 2
            for name in _RECORDED:
                grown = np.empty((capacity, n))
                grown[:tick] = record[name][:tick]
                record[name] = grown
        battery = plant.battery_under(state, inputs, p)
        row = {"speed_mps": speed, "distance_m": state.distance_m, "slip_front": sensed["slip_front"],
               "slip_rear": sensed["slip_rear"], "slip_ref_front": out["slip_ref_front"],
               "slip_ref_rear": out["slip_ref_rear"], "battery_voltage_v": battery["battery_voltage_v"],
               "battery_current_a": battery["battery_current_a"],
               "friction_power_w": (inputs.friction_torque_front_nm * np.abs(state.omega_front_radps)
                                    + inputs.friction_torque_rear_nm * np.abs(state.omega_rear_radps)),
               "mode": out["mode"], "torque_net_front_nm": out["net_torque_front_nm"],
               "torque_net_rear_nm": out["net_torque_rear_nm"]}
        for name in _RECORDED:
            record[name][tick, active] = row[name]
        ticks_run[active] = tick + 1
        # finished (PlantSide.finished) vehicles leave; the others advance
        done = (t >= max_duration[active] - 1e-9) | (stop_at[active] & (speed <= standstill[active])
                                                      & (values["brake_pedal"] > 0.0))
        if done.any():
            keep = ~done
            active = active[keep]
            state = state.take(keep)
            inputs = inputs.take(keep)
            if not active.size:
                break
            p = params.take(active)
        state = plant.step(state, inputs, period, p)
        tick += 1
    del gear_f, gear_r

    return [vehicle_summary(setup, {name: record[name][:int(ticks_run[i]), i].copy() for name in _RECORDED}, period)
            for i, setup in enumerate(setups)]


def _wheel_speed_for_slip(slip, omega_true, speed, radius, floor):
    """:func:`plant.sensors._wheel_speed_for_slip` elementwise: omega giving ``slip`` through Eq. 7 at V."""
    denominator = np.maximum(np.maximum(np.abs(omega_true * radius), np.abs(speed)), floor)
    return (speed + slip * denominator) / radius
