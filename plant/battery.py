"""High-voltage battery: current from motor power (Eq. 9), terminal voltage (Eq. 10), SOC (Eq. 11).

Eq. 9 gives i_batt = P_elec / V_b and Eq. 10 gives V_b = n_s*(OCV - R_int*i_batt/n_p): together
P_elec = i*n_s*OCV - i^2*n_s*R_int/n_p, a quadratic in i solved exactly here (the physical root
is the one that tends to P/(n_s*OCV) as R_int -> 0), not by lagging V_b one step.
Sign convention (paper): positive current discharges the pack (motoring), negative charges it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from plant.params import BatteryParams, VehicleParams, cell_table_value
from plant.records import fast_init


@fast_init
@dataclass(frozen=True)
class BatteryOperatingPoint:
    current_a: float       # i_batt [A], negative = charging
    voltage_v: float       # V_b [V]
    power_w: float         # electrical power drawn from the pack P = V_b * i [W] (negative = charging)
    power_limited: bool    # True when the requested power exceeded what the pack can deliver


class CellTable:
    """OCV(SOC) and R_int(SOC) of one cell, linear interpolation, clamped at SOC 0 and 1."""

    def __init__(self, soc: tuple[float, ...], ocv_v: tuple[float, ...], rint_ohm: tuple[float, ...]):
        self._soc = soc
        self._ocv = ocv_v
        self._rint = rint_ohm
        self._last: tuple | None = None   # (soc, ocv, rint) of the last cell_point (looked up by identity)

    @classmethod
    def of(cls, vehicle: VehicleParams) -> "CellTable":
        return cls(vehicle.cell_soc, vehicle.cell_ocv_v, vehicle.cell_rint_ohm)

    def _interp(self, values: tuple[float, ...], soc: float) -> float:
        return cell_table_value(self._soc, values, soc)

    def ocv_v(self, soc: float) -> float:
        """Open-circuit voltage of one cell [V]."""
        return self._interp(self._ocv, soc)

    def rint_ohm(self, soc: float) -> float:
        """DC internal resistance of one cell [ohm]."""
        return self._interp(self._rint, soc)

    def cell_point(self, soc: float) -> tuple[float, float]:
        """(:meth:`ocv_v`, :meth:`rint_ohm`) at ``soc``; the plant asks twice per tick at the state's own
        SOC (its sensors and its trace row), so the last answer is kept for that SOC object."""
        last = self._last
        if last is not None and last[0] is soc:
            return last[1], last[2]
        ocv, rint = self._interp(self._ocv, soc), self._interp(self._rint, soc)
        self._last = (soc, ocv, rint)
        return ocv, rint


def electrical_power_w(motor_torque_nm: float, motor_speed_radps: float, efficiency: float) -> float:
    """Electrical power one motor draws, Eq. 9 numerator, per motor sign [W].

    Motoring (tau*omega > 0): P_mech / eta; generating (tau*omega <= 0): eta * P_mech.
    The paper's case split on tau is applied per motor on the sign of mechanical power.
    """
    mechanical = motor_torque_nm * motor_speed_radps
    return mechanical / efficiency if mechanical > 0 else mechanical * efficiency


def operating_point(power_w: float, soc: float, battery: BatteryParams, cells: CellTable) -> BatteryOperatingPoint:
    """Solve Eq. 9-10 exactly for (i_batt, V_b) at electrical power ``power_w``."""
    ns, n_par = battery.cells_series, battery.cells_parallel
    ocv, rint = cells.cell_point(soc)
    open_circuit = ns * ocv                   # n_s * OCV [V]
    resistance = ns * rint / n_par            # pack resistance [ohm]
    # resistance*i^2 - open_circuit*i + P = 0
    discriminant = open_circuit * open_circuit - 4.0 * resistance * power_w
    limited = discriminant < 0.0
    if limited:  # beyond the maximum deliverable power: the pack sits at its matched-load point
        discriminant = 0.0
    root = math.sqrt(discriminant)
    # numerically stable form of (open_circuit - root) / (2*resistance)
    current = 2.0 * power_w / (open_circuit + root) if not limited else open_circuit / (2.0 * resistance)
    voltage = open_circuit - resistance * current
    return BatteryOperatingPoint(current, voltage, voltage * current, limited)


def soc_rate_per_s(current_a: float, battery: BatteryParams) -> float:
    """d zeta / dt = -i_batt / (n_p * Q_n), Eq. 11 [1/s]."""
    return -current_a / (battery.cells_parallel * battery.cell_capacity_c)


def charge_current_limit_a(soc: float, battery: BatteryParams) -> float:
    """The BMS's charge-current limit [A] (>= 0): flat, then a linear taper to zero at full charge."""
    start = battery.charge_taper_start_soc
    if soc <= start:
        return battery.max_charge_current_a
    if soc >= 1.0:
        return 0.0
    return battery.max_charge_current_a * (1.0 - soc) / (1.0 - start)


def discharge_current_limit_a(soc: float, battery: BatteryParams) -> float:
    """The BMS's discharge-current limit [A] (>= 0): flat, zero at an empty pack."""
    return battery.max_discharge_current_a if soc > 0.0 else 0.0
