"""The paper's test scenarios: initial state, driver and end condition.

- ``emergency``: 60-0 mph with the brake pedal stepped to 1 at t = 0, free-rolling wheels, until
  standstill (Sec. 4.1).
- ``us06``: the final 35 s of US06 (cycle t = 565-600 s) at SOC 50 %, driven by the PI tracker
  (Sec. 4.2).
- ``us06-full``: the whole US06 cycle (t = 0-600 s) from rest at SOC 50 %, driven by the PI
  tracker; with ``repeat`` N, N cycles back to back in one run (SOC and the controller's state
  carry over: it is one continuous run).
- ``cycle``: a user's drive cycle (``cycle_file``, the US06 file's format, see
  :meth:`plant.driver.SpeedTrace.from_csv`) from its first sample at SOC 50 %; ``repeat`` as above.
- ``locked``: both axles locked (lambda = -1, omega = 0) at 60 mph under full brake pedal
  (Sec. 4.3; the paper does not state the speed, 60 mph matches the emergency stop).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Union

from plant.driver import MPH_TO_MPS, CycleFileError, PiSpeedTracker, SpeedTrace, StepBrake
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
    cycle_period_s: float | None = None   # one cycle of a full drive cycle [s] (us06-full, cycle)
    repeat: int = 1                        # cycles driven back to back
    cycle_start_s: float = 0.0             # simulation t = 0 is this cycle time [s]

    def initial_state(self, vehicle: VehicleParams) -> PlantState:
        """Wheel speeds from the initial slip through Eq. 7 (braking branch)."""
        speed = self.initial_speed_mps
        omega_f = speed * (1.0 + self.initial_slip) / vehicle.front_wheel.loaded_radius_m
        omega_r = speed * (1.0 + self.initial_slip) / vehicle.rear_wheel.loaded_radius_m
        return PlantState(speed, omega_f, omega_r, 0.0, self.initial_soc)


def scenario_names() -> tuple[str, ...]:
    return ("emergency", "us06", "us06-full", "cycle", "locked")


FULL_CYCLE_SOC = 0.5   # the stated initial SOC of the full-cycle scenarios (us06-full, cycle) [-]
MAX_REPEAT = 1000      # cycles in one run


def get_scenario(name: str, *, repeat: int = 1, cycle_file: Path | str | None = None) -> Scenario:
    """The named scenario; ScenarioError names the unknown one and lists the known.

    ``repeat``: drive a full cycle (us06-full, cycle) that many times back to back. ``cycle_file``:
    the speed trace of the ``cycle`` scenario (and only of it).
    """
    if isinstance(repeat, bool) or not isinstance(repeat, int) or not 1 <= repeat <= MAX_REPEAT:
        raise ScenarioError(f"--repeat must be an integer in 1..{MAX_REPEAT}, got {repeat!r}")
    if name not in scenario_names():
        raise ScenarioError(f"unknown scenario {name!r} (known: {', '.join(scenario_names())})")
    if cycle_file is not None and name != "cycle":
        raise ScenarioError(f"--cycle drives a file of your own: use it with the scenario 'cycle', not {name!r}")
    if repeat != 1 and name not in ("us06-full", "cycle"):
        raise ScenarioError(f"--repeat applies to the full drive cycles (us06-full, cycle), not {name!r}")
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
    if name == "cycle" and cycle_file is None:
        raise ScenarioError("the scenario 'cycle' needs --cycle FILE.csv (time_s,speed_<mph|kmh|mps>)")
    path = US06_CSV if name == "us06-full" else Path(cycle_file)
    try:
        one = SpeedTrace.from_csv(path)
    except CycleFileError as exc:
        raise ScenarioError(str(exc)) from None
    trace = one.repeated(repeat)
    return Scenario(name, trace.speed_mps[0], 0.0, FULL_CYCLE_SOC, PiSpeedTracker(trace, trace.time_s[0]), False,
                    (repeat - 1) * one.period_s + one.duration_s, cycle_csv=path, cycle_period_s=one.period_s,
                    repeat=repeat,
                    cycle_start_s=one.time_s[0])
