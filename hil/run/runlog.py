"""Run folders: ``trace.csv`` (one row per control tick) and ``summary.json``.

The trace columns are the contract between the runners (`hil sim`, `hil run`),
the summary metrics and the report. All values are SI; slips are dimensionless,
pedals are 0..1, SOC is 0..1.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

TRACE_COLUMNS: tuple[str, ...] = (
    "time_s",                    # simulated time at the start of the control tick [s]
    "speed_mps",                 # vehicle speed V [m/s]
    "omega_front_radps",         # front axle speed [rad/s]
    "omega_rear_radps",          # rear axle speed [rad/s]
    "slip_front",                # true slip, Eq. 7 [-]
    "slip_rear",
    "slip_meas_front",           # slip the controller saw (with sensor noise) [-]
    "slip_meas_rear",
    "slip_ref_front",            # lambda_ref, Eq. 13-15 [-] (0 when not braking)
    "slip_ref_rear",
    "sliding_front",             # sliding variable S = lambda_ref - lambda_meas, Eq. 16 [-]
    "sliding_rear",
    "u_smc_x_front_nm",          # state-dependent term, Eq. 21 [N*m at the axle]
    "u_smc_x_rear_nm",
    "u_smc_s_front_nm",          # sliding-variable term, Eq. 22 [N*m at the axle]
    "u_smc_s_rear_nm",
    "torque_net_front_nm",       # requested net axle torque tau_n [N*m]
    "torque_net_rear_nm",
    "torque_motor_front_nm",     # motor shaft torque command tau_m [N*m] (x gear = at the axle)
    "torque_motor_rear_nm",
    "torque_friction_front_nm",  # friction brake torque command tau_b [N*m] (>= 0)
    "torque_friction_rear_nm",
    "brake_pedal",               # u_b [0..1]
    "accel_pedal",               # accelerator pedal [0..1]
    "speed_ref_mps",             # driver's target speed [m/s] (NaN when the scenario has none)
    "soc",                       # battery state of charge zeta [0..1]
    "battery_voltage_v",         # V_b, Eq. 10 [V]
    "battery_current_a",         # i_batt, Eq. 9 [A] (negative = charging)
    "friction_power_w",          # power dissipated by the friction brakes [W] (>= 0)
    "distance_m",                # distance travelled [m]
    "mode",                      # controller mode code (see controller.brake_controller.Mode)
)


def write_trace(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Write ``trace.csv`` with exactly :data:`TRACE_COLUMNS`, in that order."""
    missing = [name for name in TRACE_COLUMNS if name not in columns]
    if missing:
        raise ValueError(f"trace is missing columns: {', '.join(missing)}")
    rows = len(columns["time_s"])
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(TRACE_COLUMNS)
        data = [np.asarray(columns[name], dtype=float) for name in TRACE_COLUMNS]
        for index in range(rows):
            writer.writerow([_fmt(column[index]) for column in data])


def _fmt(value: float) -> str:
    if math.isnan(value):
        return "nan"
    return repr(float(value))


def read_trace(path: Path) -> dict[str, np.ndarray]:
    """Read a ``trace.csv`` back into float arrays keyed by column name."""
    with open(path, newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader)
        rows = [[float(cell) for cell in row] for row in reader]
    array = np.array(rows, dtype=float).reshape(len(rows), len(header))
    return {name: array[:, index] for index, name in enumerate(header)}


class NodeTrace:
    """A node's own per-tick CSV log (``ecu_trace.csv``, ``plant_trace.csv``); None path = no file."""

    def __init__(self, path: Path | None, header: tuple[str, ...]):
        self._file = open(path, "w", newline="") if path else None
        self._writer = csv.writer(self._file) if self._file else None
        if self._writer:
            self._writer.writerow(header)

    @property
    def enabled(self) -> bool:
        return self._writer is not None

    def write(self, row: list) -> None:
        if self._writer:
            self._writer.writerow(row)

    def close(self) -> None:
        """Flush and close (idempotent): called on every way out of a node's loop."""
        if self._file:
            self._file.flush()
            self._file.close()
            self._file = None
            self._writer = None


def write_summary(path: Path, summary: dict) -> None:
    with open(path, "w") as handle:
        json.dump(summary, handle, indent=2, sort_keys=False, default=_json_default)
        handle.write("\n")


def read_summary(path: Path) -> dict:
    with open(path) as handle:
        return json.load(handle)


def _json_default(value):
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
