"""The plant half of the closed loop, shared by `hil sim` and the plant-emulator node.

:class:`PlantSide` owns the plant state, the driver, the sensor noise and the hold-last
commands. It advances in control ticks of ``control_period_s`` (the DBC cycle time of the
command frames). Sensor messages are sampled on the DBC schedule: message m is refreshed at
tick k when k % (cycle_m / T) == 0, in the simulator and in the lockstep bus run alike.
This module never imports the controller: the plant node shares only the DBC with the ECU.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hil.wire.codec import cycle_time_s
from hil.wire.signals import SENSOR_MESSAGES
from plant.driver import PedalCommand
from plant.params import VehicleParams
from plant.scenarios import Scenario
from plant.sensors import SensorReadings, SlipNoise, measure
from plant.vehicle import PlantInputs, PlantOutputs, PlantState, VehicleModel


@dataclass(frozen=True)
class RunSettings:
    """What defines a closed-loop run besides the parameter files."""

    scenario: Scenario
    surface_name: str
    law: str
    seed: int
    disturbance_nm: float     # unknown constant axle torque on each axle, positive = driving
    noise: SlipNoise
    control_period_s: float


def period_ticks(cycle_time_s: float, control_period_s: float) -> int:
    """A message's cycle time as a whole number of control ticks (at least 1)."""
    ticks = round(cycle_time_s / control_period_s)
    if ticks < 1 or not math.isclose(ticks * control_period_s, cycle_time_s, rel_tol=1e-9):
        raise ValueError(f"cycle time {cycle_time_s * 1e3:g} ms is not a multiple of the control period "
                         f"{control_period_s * 1e3:g} ms")
    return ticks


def sensor_schedule(db, control_period_s: float) -> dict[str, int]:
    """Sensor message -> its cycle time in control ticks, from the DBC's GenMsgCycleTime."""
    return {name: period_ticks(cycle_time_s(db, name), control_period_s) for name in SENSOR_MESSAGES}


def sensor_fields(readings: SensorReadings, pedals: PedalCommand) -> dict[str, float]:
    """The values every sensor message could carry right now, keyed by measurement field."""
    values = {name: getattr(readings, name) for name in (
        "wheel_speed_front_radps", "wheel_speed_rear_radps", "vehicle_speed_mps", "vehicle_accel_mps2",
        "motor_speed_front_radps", "motor_speed_rear_radps", "soc", "battery_voltage_v", "battery_current_a",
        "charge_current_limit_a", "discharge_current_limit_a")}
    values["brake_pedal"] = pedals.brake_pedal
    values["accel_pedal"] = pedals.accel_pedal
    return values


def due_messages(tick: int, schedule: dict[str, int]) -> list[str]:
    """Sensor messages whose cycle falls on this tick."""
    return [name for name, ticks in schedule.items() if tick % ticks == 0]


class PlantSide:
    """Plant, driver and sensors; commands are held until new ones arrive."""

    def __init__(self, vehicle: VehicleParams, settings: RunSettings):
        self.vehicle = vehicle
        self.settings = settings
        self.surface = vehicle.surface(settings.surface_name)
        self.model = VehicleModel(vehicle, self.surface)
        self.state: PlantState = settings.scenario.initial_state(vehicle)
        self.rng = np.random.default_rng(settings.seed)
        self.driver_state = settings.scenario.driver.initial_state()
        self.tick = 0
        self.inputs = self.safe_inputs(0.0)
        self.last_pedals = PedalCommand(0.0, 0.0, float("nan"))

    @property
    def time_s(self) -> float:
        return self.tick * self.settings.control_period_s

    def safe_inputs(self, brake_pedal: float) -> PlantInputs:
        """The plant's own safe state when commands go stale: motors off, pedal-only friction."""
        brakes = self.vehicle.friction_brake
        disturbance = self.settings.disturbance_nm
        return PlantInputs(0.0, 0.0, brake_pedal * brakes.pedal_torque_front_nm,
                           brake_pedal * brakes.pedal_torque_rear_nm, disturbance, disturbance)

    def sense(self) -> tuple[SensorReadings, PedalCommand, PlantOutputs]:
        """Sensor readings and driver pedals at the start of the present tick (advances the driver)."""
        outputs = self.model.outputs(self.state, self.inputs)
        readings = measure(self.state, outputs, self.vehicle, self.settings.noise, self.rng,
                           self.model.settings.slip_speed_floor_mps)
        pedals, self.driver_state = self.settings.scenario.driver.command(
            self.time_s, self.state.speed_mps, self.driver_state, self.settings.control_period_s)
        self.last_pedals = pedals
        return readings, pedals, outputs

    def apply_commands(self, motor_front_nm: float, motor_rear_nm: float, friction_front_nm: float,
                       friction_rear_nm: float) -> None:
        disturbance = self.settings.disturbance_nm
        self.inputs = PlantInputs(motor_front_nm, motor_rear_nm, max(friction_front_nm, 0.0),
                                  max(friction_rear_nm, 0.0), disturbance, disturbance)

    def apply_safe_state(self) -> None:
        self.inputs = self.safe_inputs(self.last_pedals.brake_pedal)

    def advance(self) -> None:
        self.state = self.model.step(self.state, self.inputs, self.settings.control_period_s)
        self.tick += 1

    def finished(self) -> bool:
        scenario = self.settings.scenario
        if self.time_s >= scenario.max_duration_s - 1e-9:
            return True
        return (scenario.stop_at_standstill and self.state.speed_mps <= scenario.standstill_speed_mps
                and self.last_pedals.brake_pedal > 0.0)



def plant_trace_columns(time_s: float, plant_state: PlantState, outputs: PlantOutputs, readings: SensorReadings,
                        pedals: PedalCommand, applied: PlantInputs) -> dict[str, float]:
    """The plant-side trace.csv columns of one tick (see hil.run.runlog.TRACE_COLUMNS)."""
    return {
        "time_s": time_s,
        "speed_mps": plant_state.speed_mps,
        "omega_front_radps": plant_state.omega_front_radps,
        "omega_rear_radps": plant_state.omega_rear_radps,
        "slip_front": outputs.slip_front,
        "slip_rear": outputs.slip_rear,
        "slip_meas_front": readings.slip_meas_front,
        "slip_meas_rear": readings.slip_meas_rear,
        "torque_motor_front_nm": applied.motor_torque_front_nm,
        "torque_motor_rear_nm": applied.motor_torque_rear_nm,
        "torque_friction_front_nm": applied.friction_torque_front_nm,
        "torque_friction_rear_nm": applied.friction_torque_rear_nm,
        "brake_pedal": pedals.brake_pedal,
        "accel_pedal": pedals.accel_pedal,
        "speed_ref_mps": pedals.speed_ref_mps,
        "soc": plant_state.soc,
        "battery_voltage_v": outputs.battery_voltage_v,
        "battery_current_a": outputs.battery_current_a,
        "friction_power_w": applied.friction_torque_front_nm * abs(plant_state.omega_front_radps)
        + applied.friction_torque_rear_nm * abs(plant_state.omega_rear_radps),
        "distance_m": plant_state.distance_m,
    }
