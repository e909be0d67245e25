"""The plant half of a tick, shared by `hil sim`, the single-thread lockstep and the plant node.

:class:`PlantSide` owns the plant state, the driver, the sensor noise and the hold-last
commands. It advances in control ticks of ``control_period_s`` (the DBC cycle time of the
command frames). :class:`PlantCore` is the plant's side of the tick core (the order of a tick is
documented once, in :mod:`hil.nodes.tick`): :meth:`PlantCore.sense` turns the sensor values into
the frames due on this tick (:func:`sensor_frames`: message m is due at tick k when
k % (cycle_m / T) == 0), :meth:`PlantCore.receive` + :meth:`PlantCore.apply` turn the received
command frames into plant inputs (:func:`command_inputs`). Frames are ``(arbitration_id, bytes)``.
This module never imports the controller: the plant node shares only the DBC with the ECU.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from operator import attrgetter

import numpy as np

from hil.errors import HilError
from hil.wire.codec import ReceiveSupervisor
from hil.wire.dbc import cycle_time_s, get_message
from hil.wire.signals import rig_messages
from plant.driver import PedalCommand
from plant.actuators import ActuatorSet, ActuatorStates, actuate
from plant.params import VehicleParams
from plant.road import parse_road
from plant.scenarios import Scenario
from plant.sensors import (Accelerometer, NormalStream, SensorFault, SensorReadings, SlipNoise,
                           accelerometer_reading, apply_sensor_faults, measure)
from plant.vehicle import PlantInputs, PlantOutputs, PlantState, VehicleModel
from plant.tire import optimal_slip, peak_friction

Frame = tuple[int, bytes]   # (arbitration_id, payload): what the tick core hands to and takes from a bus


@dataclass(frozen=True)
class RunSettings:
    """What defines a closed-loop run besides the parameter files."""

    scenario: Scenario
    surface_name: str
    seed: int
    disturbance_nm: float     # unknown constant axle torque on each axle, positive = driving
    noise: SlipNoise
    control_period_s: float
    sensor_faults: tuple[SensorFault, ...] = ()   # faults of the sensor readings (hil.wire.faultspec)
    fault_seed: int = 0                            # seed of the sensor faults' own generator
    estimation: bool = False  # the car's sensors (IMU_Accel, no reference speed on the bus), for an estimating ECU
    accelerometer: Accelerometer = Accelerometer()
    actuators: str = "ideal"  # "ideal" (the paper: the torque asked is applied) or "lagged" (plant.actuators)


def period_ticks(cycle_time_s: float, control_period_s: float) -> int:
    """A message's cycle time as a whole number of control ticks (at least 1)."""
    ticks = round(cycle_time_s / control_period_s)
    if ticks < 1 or not math.isclose(ticks * control_period_s, cycle_time_s, rel_tol=1e-9):
        raise ValueError(f"cycle time {cycle_time_s * 1e3:g} ms is not a multiple of the control period "
                         f"{control_period_s * 1e3:g} ms")
    return ticks


def sensor_schedule(db, control_period_s: float, estimation: bool = False) -> dict[str, int]:
    """Sensor message -> its cycle time in control ticks, from the DBC's GenMsgCycleTime (the paper's
    sensor set, or with ``estimation`` the car's: :meth:`hil.wire.signals.RigMessages.sensors`)."""
    return {name: period_ticks(cycle_time_s(db, name), control_period_s)
            for name in rig_messages(db).sensors(estimation)}


_READING_FIELDS = ("wheel_speed_front_radps", "wheel_speed_rear_radps", "vehicle_speed_mps", "vehicle_accel_mps2",
                   "motor_speed_front_radps", "motor_speed_rear_radps", "soc", "battery_voltage_v",
                   "battery_current_a", "charge_current_limit_a", "discharge_current_limit_a")
_reading_values = attrgetter(*_READING_FIELDS)


def sensor_fields(readings: SensorReadings, pedals: PedalCommand) -> dict[str, float]:
    """The values every sensor message could carry right now, keyed by measurement field."""
    values = dict(zip(_READING_FIELDS, _reading_values(readings)))
    values["long_accel_mps2"] = readings.long_accel_mps2
    values["brake_pedal"] = pedals.brake_pedal
    values["accel_pedal"] = pedals.accel_pedal
    return values


def sensor_frames(tick: int, values: dict[str, float], schedule: dict[str, int], codec,
                  skip: tuple[str, ...] = ()) -> list[Frame]:
    """The sensor frames due on ``tick`` (DBC schedule), encoded from the measurement ``values``.

    Physical values are clamped to their DBC range on the way out (a sensor saturates); ``skip``
    names messages another sender owns (the broadcast manager's periodic ``BMS_Limits``).
    """
    return SensorFramer(schedule, codec).frames(tick, values, skip)


class SensorFramer:
    """:func:`sensor_frames` for one schedule and codec, laid out once for the hot path: each message
    with its period in ticks, its phase and its (signal, measurement field) pairs, in schedule order.

    ``offsets``: per message, the tick of its period it is sent on (message m is due at tick k when
    k % period_m == offset_m % period_m); default 0 for every message, the rig's schedule. Only
    ``benchmarks/bench_frame_phases.py`` sets it (what staggering the slow frames would save the ECU's tick)."""

    def __init__(self, schedule: dict[str, int], codec, offsets: dict[str, int] | None = None):
        rig = rig_messages(codec.db)
        sensor = {**rig.sensor, **rig.imu}
        offsets = offsets or {}
        unknown = sorted(set(offsets) - set(schedule))
        if unknown:
            raise HilError(f"frame offsets: {unknown[0]} is no scheduled sensor message ({', '.join(schedule)})")
        self.codec = codec
        self.plan = tuple((name, ticks, offsets.get(name, 0) % ticks, tuple(sensor[name].items()))
                          for name, ticks in schedule.items())

    def frames(self, tick: int, values: dict[str, float], skip: tuple[str, ...] = ()) -> list[Frame]:
        """The frames due on ``tick``, encoded from ``values`` (each message's signals as
        :func:`hil.wire.signals.signals_from_fields` maps them)."""
        encode = self.codec.encode
        return [encode(name, {signal: float(values[field]) for signal, field in pairs}, clamp=True)
                for name, ticks, phase, pairs in self.plan if tick % ticks == phase and name not in skip]


def command_fields(db) -> tuple[tuple[str, tuple[tuple[str, str], ...]], ...]:
    """(command message, ((signal, plant input field), ...)) of ``db``, laid out once for the hot path."""
    return tuple((name, tuple(mapping.items())) for name, mapping in rig_messages(db).command.items())


def command_inputs(supervisor: ReceiveSupervisor, now_s: float, fields=None) -> dict[str, float] | None:
    """The plant inputs the latest valid command frames ask for, or None if any is stale (safe state).

    ``fields``: :func:`command_fields` of the supervisor's DBC (computed here when not given).
    """
    fields = command_fields(supervisor.codec.db) if fields is None else fields
    if supervisor.stale_names([name for name, _ in fields], now_s):
        return None
    latest = supervisor.latest_frame
    values: dict[str, float] = {}
    for name, pairs in fields:
        signals = latest(name).signals
        for signal, field in pairs:
            values[field] = signals[signal]
    return values


class PlantSide:
    """Plant, driver and sensors; commands are held until new ones arrive."""

    def __init__(self, vehicle: VehicleParams, settings: RunSettings):
        self.vehicle = vehicle
        self.settings = settings
        self.road = parse_road(settings.surface_name, tuple(vehicle.surfaces))   # a surface, a jump, a checkerboard
        self.models = {name: VehicleModel(vehicle, vehicle.surface(name)) for name in self.road.names}
        self.surface = vehicle.surface(self.road.first)
        self.model = self.models[self.road.first]
        self.state: PlantState = settings.scenario.initial_state(vehicle)
        self.rng = np.random.default_rng(settings.seed)
        self.slip_draws = NormalStream(self.rng)   # the slip noise's draws from rng, a block at a time
        self.imu_rng = np.random.default_rng((settings.seed, 1))   # its own stream: the slip noise is unchanged
        self.driver_state = settings.scenario.driver.initial_state()
        self.tick = 0
        self.time_s = 0.0   # simulated time of the present tick, tick x T [s] (advance() keeps it)
        self.inputs = self.safe_inputs(0.0)
        self.commanded = self.inputs          # what the commands ask; self.inputs is what the actuators apply
        self.actuators = ActuatorSet.of(vehicle) if settings.actuators == "lagged" else None
        self.actuator_states = ActuatorStates()
        self.last_pedals = PedalCommand(0.0, 0.0, float("nan"))
        self.sensed_outputs: PlantOutputs | None = None   # outputs at the last sense (inputs of the tick before)
        self.fault_rng = np.random.default_rng([settings.fault_seed, 1 << 20])   # apart from the slip noise
        self._held_readings: dict = {}

    def safe_inputs(self, brake_pedal: float) -> PlantInputs:
        """The plant's own safe state when commands go stale: motors off, pedal-only friction."""
        brakes = self.vehicle.friction_brake
        disturbance = self.settings.disturbance_nm
        return PlantInputs(0.0, 0.0, brake_pedal * brakes.pedal_torque_front_nm,
                           brake_pedal * brakes.pedal_torque_rear_nm, disturbance, disturbance)

    def sense(self) -> tuple[SensorReadings, PedalCommand]:
        """Sensor readings and driver pedals at the start of the present tick (advances the driver).

        The sensors see the instant just before this tick's commands take effect: the battery
        current is the one of the inputs still held from the last tick.
        """
        if not self.road.uniform:   # the road under the car for this period (at its start)
            self.model = self.models[self.road.surface_at(self.state.distance_m)]
        outputs = self.sensed_outputs = self.model.outputs(self.state, self.inputs)
        readings = measure(self.state, outputs, self.vehicle, self.settings.noise, self.slip_draws,
                           self.model.settings.slip_speed_floor_mps)
        if self.settings.estimation:
            readings = dataclasses.replace(readings, long_accel_mps2=accelerometer_reading(
                outputs.acceleration_mps2, self.settings.accelerometer, self.imu_rng))
        if self.settings.sensor_faults:
            readings = apply_sensor_faults(readings, self.settings.sensor_faults, self.time_s,
                                           self._held_readings, self.fault_rng)
        pedals, self.driver_state = self.settings.scenario.driver.command(
            self.time_s, self.state.speed_mps, self.driver_state, self.settings.control_period_s)
        self.last_pedals = pedals
        return readings, pedals

    def apply_commands(self, commands: dict[str, float]) -> None:
        """Hold the commanded torques (the plant input fields of COMMAND_SIGNALS) for the coming period."""
        disturbance = self.settings.disturbance_nm
        self._actuate(PlantInputs(commands["motor_torque_front_nm"], commands["motor_torque_rear_nm"],
                                  max(commands["friction_torque_front_nm"], 0.0),
                                  max(commands["friction_torque_rear_nm"], 0.0), disturbance, disturbance))

    def apply_safe_state(self) -> None:
        self._actuate(self.safe_inputs(self.last_pedals.brake_pedal))

    def _actuate(self, commanded: PlantInputs) -> None:
        """Hold ``commanded`` for the coming period: as asked (ideal actuators), or the lagged actuators'
        mean response over the period (plant.actuators; their state advances by one period)."""
        self.commanded = commanded
        if self.actuators is None:
            self.inputs = commanded
            return
        self.actuator_states, applied = actuate(
            self.actuator_states, (commanded.motor_torque_front_nm, commanded.motor_torque_rear_nm,
                                   commanded.friction_torque_front_nm, commanded.friction_torque_rear_nm),
            self.settings.control_period_s, self.actuators)
        self.inputs = dataclasses.replace(commanded, motor_torque_front_nm=applied[0], motor_torque_rear_nm=applied[1],
                                          friction_torque_front_nm=applied[2], friction_torque_rear_nm=applied[3])

    def advance(self) -> None:
        self.state = self.model.step(self.state, self.inputs, self.settings.control_period_s)
        self.tick += 1
        self.time_s = self.tick * self.settings.control_period_s

    def finished(self) -> bool:
        scenario = self.settings.scenario
        if self.time_s >= scenario.max_duration_s - 1e-9:
            return True
        return (scenario.stop_at_standstill and self.state.speed_mps <= scenario.standstill_speed_mps
                and self.last_pedals.brake_pedal > 0.0)


class PlantCore:
    """The plant's side of the tick core: sense -> due frames; command frames -> inputs; row; advance.

    Pure of I/O: frames go in and out as ``(arbitration_id, bytes)``; the caller (the direct loop of
    :mod:`hil.nodes.tick` or the plant node) moves them. ``codec`` numbers what the plant sends and
    checks what it receives (a :class:`hil.wire.codec.FrameCodec`, or :class:`hil.wire.exact.ExactCodec`
    for the full-precision `hil sim`).
    """

    def __init__(self, vehicle: VehicleParams, settings: RunSettings, db, codec, timeout_cycles: float = 3.0):
        self.side = PlantSide(vehicle, settings)
        self.codec = codec
        self.supervisor = ReceiveSupervisor(codec, timeout_cycles)
        self.schedule = sensor_schedule(db, settings.control_period_s, settings.estimation)
        self._framer = SensorFramer(self.schedule, codec)
        self._road_peaks = {model: (peak_friction(model.surface), optimal_slip(model.surface))
                            for model in self.side.models.values()}
        self.command_fields = command_fields(db)
        self.command_names = tuple(name for name, _ in self.command_fields)
        self.command_ids = frozenset(get_message(db, name).frame_id for name in self.command_names)
        self.values: dict[str, float] = {}
        self.readings: SensorReadings | None = None
        self.pedals: PedalCommand | None = None
        self.commands_valid = False
        self.safe_state_ticks = 0

    @property
    def tick(self) -> int:
        return self.side.tick

    @property
    def time_s(self) -> float:
        """Simulated time of the present tick, tick x T [s]."""
        return self.side.time_s

    def sense(self, skip: tuple[str, ...] = ()) -> list[Frame]:
        """Step 1 of a tick: sample the sensors and return the frames due now."""
        self.readings, self.pedals = self.side.sense()
        self.values = sensor_fields(self.readings, self.pedals)
        return self._framer.frames(self.side.tick, self.values, skip)

    def receive(self, frames) -> None:
        """Feed received frames (any IDs; only the command frames are the plant's) to its supervisor."""
        now_s = self.side.time_s
        for arbitration_id, data in frames:
            if arbitration_id in self.command_ids:
                self.supervisor.receive(arbitration_id, data, now_s)

    def apply(self) -> bool:
        """Step 3: hold the latest valid commands, or the plant's safe state if any is stale."""
        commands = command_inputs(self.supervisor, self.side.time_s, self.command_fields)
        self.commands_valid = commands is not None
        if commands is None:
            self.side.apply_safe_state()
            self.safe_state_ticks += 1
        else:
            self.side.apply_commands(commands)
        return self.commands_valid

    def row(self) -> dict[str, float]:
        """Step 4: the plant's trace columns of this instant, with the inputs just applied."""
        side = self.side
        outputs = side.model.outputs_under(side.state, side.inputs, side.sensed_outputs)
        row = plant_trace_columns(side.time_s, side.state, outputs, self.readings, self.pedals, side.inputs,
                                  side.commanded)
        # the true road under the car this period: peak_friction and optimal_slip of its surface
        row["mu_max_road"], row["slip_opt_road"] = self._road_peaks[side.model]
        return row

    def finished(self) -> bool:
        return self.side.finished()

    def stats(self) -> dict:
        """Safe-state and frame counters for the plant's stats file."""
        return {"safe_state_ticks": self.safe_state_ticks, "codec": self.codec.stats(),
                "receive": self.supervisor.stats()}

    def advance(self) -> None:
        """Step 5: integrate the plant over one control period with the held inputs."""
        self.side.advance()


def plant_trace_columns(time_s: float, plant_state: PlantState, outputs: PlantOutputs, readings: SensorReadings,
                        pedals: PedalCommand, applied: PlantInputs,
                        commanded: PlantInputs | None = None) -> dict[str, float]:
    """The plant-side trace.csv columns of one tick (see hil.run.runlog.TRACE_COLUMNS): the torques as
    commanded (``commanded``, default ``applied``) and as the actuators apply them (``applied``)."""
    commanded = applied if commanded is None else commanded
    return {
        "time_s": time_s,
        "speed_mps": plant_state.speed_mps,
        "omega_front_radps": plant_state.omega_front_radps,
        "omega_rear_radps": plant_state.omega_rear_radps,
        "slip_front": outputs.slip_front,
        "slip_rear": outputs.slip_rear,
        "slip_meas_front": readings.slip_meas_front,
        "slip_meas_rear": readings.slip_meas_rear,
        "torque_motor_front_nm": commanded.motor_torque_front_nm,
        "torque_motor_rear_nm": commanded.motor_torque_rear_nm,
        "torque_friction_front_nm": commanded.friction_torque_front_nm,
        "torque_friction_rear_nm": commanded.friction_torque_rear_nm,
        "torque_motor_front_applied_nm": applied.motor_torque_front_nm,
        "torque_motor_rear_applied_nm": applied.motor_torque_rear_nm,
        "torque_friction_front_applied_nm": applied.friction_torque_front_nm,
        "torque_friction_rear_applied_nm": applied.friction_torque_rear_nm,
        "brake_pedal": pedals.brake_pedal,
        "accel_pedal": pedals.accel_pedal,
        "speed_ref_mps": pedals.speed_ref_mps,
        "soc": plant_state.soc,
        "battery_voltage_v": outputs.battery_voltage_v,
        "battery_current_a": outputs.battery_current_a,
        "friction_power_w": applied.friction_torque_front_nm * abs(plant_state.omega_front_radps)
        + applied.friction_torque_rear_nm * abs(plant_state.omega_rear_radps),
        "distance_m": plant_state.distance_m,
        "accel_meas_mps2": readings.long_accel_mps2,
    }
