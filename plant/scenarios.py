"""The paper's test scenarios: initial state, driver and end condition.

- ``emergency``: 60-0 mph with the brake pedal stepped to 1 at t = 0, free-rolling wheels, until
  standstill (Sec. 4.1).
- ``us06``: the final 35 s of US06 (cycle t = 565-600 s) at SOC 50 %, driven by the PI tracker
  (Sec. 4.2).
- ``locked``: both axles locked (lambda = -1, omega = 0) at 60 mph under full brake pedal
  (Sec. 4.3; the paper does not state the speed, 60 mph matches the emergency stop).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Union

from plant.driver import MPH_TO_MPS, PiSpeedTracker, SpeedTrace, StepBrake
from plant.params import VehicleParams, data_file
from plant.vehicle import PlantState

US06_CSV = data_file("us06.csv")  # shipped in plant/data/ (importlib.resources)


class ScenarioError(ValueError):
    """Unknown scenario name (one line)."""


@dataclass(frozen=True)
class Scenario:
    name: str
    initial_speed_mps: float
    initial_slip: float             # both axles; -1 = locked, 0 = free rolling
    initial_soc: float
    driver: Union[StepBrake, PiSpeedTracker]
    stop_at_standstill: bool        # end when V <= standstill_speed_mps (with the brake pedal applied)
    max_duration_s: float
    standstill_speed_mps: float = 0.05
    window_start_s: float | None = None   # drive-cycle window (us06)
    window_end_s: float | None = None
    cycle_csv: Path | None = None

    def initial_state(self, vehicle: VehicleParams) -> PlantState:
        """Wheel speeds from the initial slip through Eq. 7 (braking branch)."""
        speed = self.initial_speed_mps
        omega_f = speed * (1.0 + self.initial_slip) / vehicle.front_wheel.loaded_radius_m
        omega_r = speed * (1.0 + self.initial_slip) / vehicle.rear_wheel.loaded_radius_m
        return PlantState(speed, omega_f, omega_r, 0.0, self.initial_soc)


def scenario_names() -> tuple[str, ...]:
    return ("emergency", "us06", "locked")


def get_scenario(name: str) -> Scenario:
    """The named scenario; ScenarioError names the unknown one and lists the known."""
    sixty_mph = 60.0 * MPH_TO_MPS
    if name == "emergency":
        return Scenario("emergency", sixty_mph, 0.0, 0.5, StepBrake(1.0, 0.0), True, 60.0)
    if name == "locked":
        return Scenario("locked", sixty_mph, -1.0, 0.5, StepBrake(1.0, 0.0), True, 60.0)
    if name == "us06":
        trace = SpeedTrace.from_csv_mph(US06_CSV)
        start, end = 565.0, 600.0
        return Scenario("us06", trace.speed_at(start), 0.0, 0.5, PiSpeedTracker(trace, start), False, end - start,
                        window_start_s=start, window_end_s=end, cycle_csv=US06_CSV)
    raise ScenarioError(f"unknown scenario {name!r} (known: {', '.join(scenario_names())})")
