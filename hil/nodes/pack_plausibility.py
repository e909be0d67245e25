r"""Plausibility of the battery management system's frames at the ECU (``BMS_PackStatus``, ``BMS_Limits``).

The ECU sizes its regenerative torque from them (the battery's charge share I_ch x V_b, Eq. 9-10 and
23-24), so a forged BMS frame steers the motor commands: in a realtime fuzz at 40 000 frames/s one
random ``BMS_PackStatus`` payload with a valid CRC and counter read 499.65 V for a pack at ~372 V, and the
ECU sized regen 34 % past the battery's limit until the next genuine frame. Like the speed checks
(:mod:`hil.nodes.plausibility`), these are bounds a genuine frame always meets:

* **pack voltage vs its model** (``pack_voltage_vs_model``): the three signals of one frame are one
  instant of Eq. 10, V_b = n_s OCV(SOC) - R_pack(SOC) i (i > 0 discharging), with the ECU's own copy of
  the cell table (:class:`controller.battery_share.ChargeLimitVoltage`; ``--mismatch`` never changes the
  pack). A frame is refused where ``|V_b - (n_s OCV - R_pack i)| > 1 % n_s OCV + 1 V``. The wire's
  quantisation moves the model by < 0.05 V (LSBs: SOC 1e-4, current 0.05 A, voltage 0.01 V), so a
  genuine frame passes with ~80x margin; a random payload passes with a probability of ~1 % (a band of
  ~9 V in the signal's 655 V range), on top of the CRC's 1/256 and the counter's check.
* **BMS limits within the pack's ratings** (``bms_limit_over_rating``): 0 <= I_ch <= I_ch,max (1 % + 1 A)
  and 0 <= I_dis <= I_dis,max (1 % + 1 A), the ratings of the ECU's model of the pack. A forged limit
  inside the rating, above the taper the BMS applies near full charge, is not found: only SecOC (the FD
  profile's ``--key``) removes it.

A refused frame does not refresh the input (:class:`hil.wire.codec.ReceiveSupervisor`), so the input goes
stale after its timeout and the safe state engages as for loss; a single refused frame between genuine
ones changes nothing. Pure: no bus, no clock.
"""
from __future__ import annotations

from controller.battery_share import ChargeLimitVoltage

REL, ABS_V, ABS_A = 0.01, 1.0, 1.0   # the bounds' tolerances (module doc)


class PackPlausibility:
    """The BMS checks for one vehicle model; ``sensors`` maps each sensor message to ``{signal: field}``."""

    def __init__(self, model, sensors, db):
        self._pack = ChargeLimitVoltage(model)
        self._current_range: dict[str, tuple[float, float]] = {}   # per status message: the current's wire range [A]
        battery = model.battery
        self._ratings = {"charge_current_limit_a": battery.max_charge_current_a * (1.0 + REL) + ABS_A,
                         "discharge_current_limit_a": battery.max_discharge_current_a * (1.0 + REL) + ABS_A}
        self.checks: dict[str, tuple] = {}   # per message: ("status", soc, voltage, current signals) or ("limits", ...)
        for name, mapping in sensors.items():
            signal = {field: sig for sig, field in mapping.items()}
            if {"soc", "battery_voltage_v", "battery_current_a"} <= signal.keys():
                self.checks[name] = ("status", signal["soc"], signal["battery_voltage_v"], signal["battery_current_a"])
                wire = db.get_message_by_name(name).get_signal_by_name(signal["battery_current_a"])
                lsb = abs(wire.scale)
                self._current_range[signal["battery_current_a"]] = (wire.minimum + lsb, wire.maximum - lsb)
            limits = tuple((signal[field], bound) for field, bound in self._ratings.items() if field in signal)
            if limits and name not in self.checks:
                self.checks[name] = ("limits", limits)

    def voltage_residual_v(self, soc: float, voltage_v: float, current_a: float) -> float:
        """V_b - (n_s OCV(SOC) - R_pack(SOC) i) [V] (Eq. 10)."""
        pack = self._pack
        return voltage_v - (pack.open_circuit_voltage_v(soc) - pack.pack_resistance_ohm(soc) * current_a)

    def voltage_bound_v(self, soc: float) -> float:
        return REL * self._pack.open_circuit_voltage_v(soc) + ABS_V

    def reason(self, check: tuple, signals) -> str | None:
        """The check a frame of a BMS message fails (``check``: :attr:`checks` of its message), None if it passes."""
        if check[0] == "status":
            soc, current = signals[check[1]], signals[check[3]]
            residual = self.voltage_residual_v(soc, signals[check[2]], current)
            bound = self.voltage_bound_v(soc)
            low, high = self._current_range[check[3]]
            if residual > bound and current > low or residual < -bound and current < high:
                return "pack_voltage_vs_model"   # (at a clamped current only the side the clamp cannot explain)
            return None
        for signal, bound in check[1]:
            value = signals[signal]
            if not 0.0 <= value <= bound:
                return "bms_limit_over_rating"
        return None
