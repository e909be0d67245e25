"""The pack voltage the charge share is sized with (controller.battery_share): the measured voltage within the
BMS charge limit (bit for bit), past it the voltage the plant's own pack (Eq. 9-10) has at the limit."""
from __future__ import annotations

import pytest

from controller.battery_share import ChargeLimitVoltage, charge_limit_voltage_v
from hil.run.config import RunConfig
from plant.battery import CellTable, charge_current_limit_a, operating_point


@pytest.fixture(scope="module")
def vehicle():
    return RunConfig("emergency").load().vehicle


def _pack_at(current_a: float, soc: float, vehicle) -> float:
    """The plant's terminal voltage at ``current_a`` (< 0 charging): Eq. 10 via the plant's operating point."""
    cells = CellTable.of(vehicle)
    battery = vehicle.battery
    resistance = battery.cells_series * cells.rint_ohm(soc) / battery.cells_parallel
    open_circuit = battery.cells_series * cells.ocv_v(soc)
    power_w = current_a * (open_circuit - resistance * current_a)
    point = operating_point(power_w, soc, battery, cells)
    assert point.current_a == pytest.approx(current_a, rel=1e-9)
    return point.voltage_v


@pytest.mark.parametrize("soc", [0.3, 0.5, 0.9])
def test_past_the_limit_the_voltage_is_the_packs_at_the_limit_with_its_tolerance(vehicle, soc):
    limit_a = charge_current_limit_a(soc, vehicle.battery)
    tolerant_a = limit_a * (1 + ChargeLimitVoltage.REL) + ChargeLimitVoltage.ABS_A
    for over in (1.25, 1.64, 3.0):
        measured_v = _pack_at(-over * limit_a, soc, vehicle)
        assert charge_limit_voltage_v(measured_v, -over * limit_a, limit_a, soc, vehicle) == pytest.approx(
            _pack_at(-tolerant_a, soc, vehicle), rel=1e-12)
        assert charge_limit_voltage_v(measured_v, -over * limit_a, limit_a, soc, vehicle) < measured_v


@pytest.mark.parametrize("current_a", [0.0, -100.0, 200.0])
def test_within_the_limit_the_measured_voltage_is_returned_as_it_is(vehicle, current_a):
    share = ChargeLimitVoltage(vehicle)
    assert share(371.234567, current_a, 550.0, 0.5) == 371.234567


def test_the_pack_resistance_is_the_plants_cell_table(vehicle):
    cells, battery, share = CellTable.of(vehicle), vehicle.battery, ChargeLimitVoltage(vehicle)
    for soc in (-0.1, 0.0, 0.05, 0.33, 0.5, 0.77, 1.0, 1.2):
        assert share.pack_resistance_ohm(soc) == pytest.approx(
            battery.cells_series * cells.rint_ohm(soc) / battery.cells_parallel, rel=1e-12)


def test_the_tolerance_edge_at_plus_minus_eps(vehicle):
    share = ChargeLimitVoltage(vehicle)
    edge_a = 550.0 * (1 + share.REL) + share.ABS_A
    assert share(380.0, -edge_a + 1e-6, 550.0, 0.5) == 380.0
    assert share(380.0, -edge_a - 1e-3, 550.0, 0.5) < 380.0
    assert share(380.0, -edge_a - 1e-3, 550.0, 0.5) == pytest.approx(380.0 - share.pack_resistance_ohm(0.5) * 1e-3)
