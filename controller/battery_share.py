"""The pack voltage the torque split sizes the battery's charge share with (Eq. 9-10, Eq. 23-24).

The BMS gives a charge-current limit I_ch; the power it admits is the pack's power *at that current*,
I_ch x V_b(-I_ch) = I_ch (V_oc + R I_ch) (Eq. 10: V_b = n_s OCV - R_pack i, i < 0 charging), not at the
present current. The controller's split takes I_ch x V_b with V_b as measured. Below the limit that is
conservative (the pack's voltage rises with the charge current, so the voltage measured is at most the
one at the limit). Past the limit it is not: a pack driven beyond I_ch (the plant holding a torque sized
at a lower motor speed, a late, lost or forged command) sits above V_b(-I_ch), and a share sized from
that voltage asks for more than the BMS admits: the over-current feeds itself.

:func:`charge_limit_voltage_v` gives the voltage a production ECU sizes with: the measured voltage, or,
when the measured current is past the charge limit, the voltage the pack has at the limit, from the
voltage and current of one BMS frame (one instant: the two signals of ``BMS_PackStatus``) and the pack's
resistance from the ECU's own model of the battery (its copy of the cell table at the measured SOC,
interpolated as the plant's ``plant.battery.CellTable`` does; the controller imports no plant simulation
module):

    V_lim = V_b + R_pack (i + I_ch')         (i + I_ch' < 0: past the limit; V_lim < V_b)

with I_ch' = I_ch (1 + 5 %) + 1 A, the limit with its tolerance (:class:`ChargeLimitVoltage`). Within
that the measured voltage is returned unchanged (bit for bit), so a run that never passes the limit by
more computes what it always did. Pure: no bus, no clock.
"""
from __future__ import annotations


from plant.params import VehicleParams, cell_table_value


class ChargeLimitVoltage:
    """:func:`charge_limit_voltage_v` for one vehicle model (its cell table laid out once).

    ``REL`` x I_ch + ``ABS_A`` (5 % + 1 A): the current past the limit the correction tolerates. Within a
    control period the pack passes its limit a little on its own: the torque is sized at the motor speed of
    the period's start, and a wheel spinning up within it (a slip cycle, a change of road, the lagged
    actuators' motor filling the friction brake's lag) draws more; measured in the fault-free runs of
    ``scripts/sim_digests.py``: at most 2.5 % (lagged actuators), 2.1 % (the dry/wet checkerboard). A stale,
    late or forged command drives it 25-64 % past (``hil faults``). What the tolerance leaves in the share is
    R_pack (5 % I_ch + 1 A) / V_b, 0.25 % on the packaged car, a quarter of the 1 % the rig's envelope check
    allows the ECU.
    """

    REL, ABS_A = 0.05, 1.0

    def __init__(self, model: VehicleParams):
        self._soc, self._rint, self._ocv = tuple(model.cell_soc), tuple(model.cell_rint_ohm), tuple(model.cell_ocv_v)
        battery = model.battery
        self._series = battery.cells_series
        self._series_over_parallel = battery.cells_series / battery.cells_parallel

    def pack_resistance_ohm(self, soc: float) -> float:
        """R_pack = n_s R_int(SOC) / n_p [ohm] (Eq. 10; R_int linear in SOC between the table's points, clamped)."""
        return self._series_over_parallel * cell_table_value(self._soc, self._rint, soc)

    def open_circuit_voltage_v(self, soc: float) -> float:
        """n_s OCV(SOC) [V]: the pack's open-circuit voltage (Eq. 10; OCV interpolated like R_int)."""
        return self._series * cell_table_value(self._soc, self._ocv, soc)

    def __call__(self, voltage_v: float, current_a: float, charge_limit_a: float, soc: float) -> float:
        """The pack voltage [V] to size the charge share with (``current_a`` < 0 charging [A])."""
        past_a = current_a + charge_limit_a * (1.0 + self.REL) + self.ABS_A    # < 0: charging beyond the limit
        if past_a >= 0.0:
            return voltage_v
        return voltage_v + self.pack_resistance_ohm(soc) * past_a


def charge_limit_voltage_v(voltage_v: float, current_a: float, charge_limit_a: float, soc: float,
                           model: VehicleParams) -> float:
    """The measured pack voltage [V], or past the BMS charge limit the voltage at the limit (module doc)."""
    return ChargeLimitVoltage(model)(voltage_v, current_a, charge_limit_a, soc)
