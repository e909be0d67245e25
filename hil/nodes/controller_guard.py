"""Containment of the controller behind the ECU: whatever a control law does, the ECU keeps its contract.

:class:`ControllerGuard` calls ``controller.step`` for :class:`hil.nodes.ecu_side.EcuCore` and checks
what comes back against :mod:`controller.protocol`'s contract and the DBC:

- the step raised, returned something that is not a ``ControllerOutput`` (with a valid mode), or a
  NaN/inf torque command: **safe state** for this tick (no regen, friction from the pedal alone,
  mode SAFE_STATE in EBCM_Status), the controller's state kept as it was, counted by kind;
- a finite torque command outside its DBC signal's range: **clamped** to the range and counted.

The counts and the first fault of each kind (tick and text) go to the ECU's stats and from there to
``summary.json["controller_faults"]`` and the report. The rig never dies of its controller.
"""
from __future__ import annotations

import dataclasses
import math
from operator import attrgetter

from controller.brake_controller import ControllerOutput, Mode, safe_state_output
from hil.wire.dbc import get_message
from hil.wire.signals import rig_messages

FAULT_KINDS = ("raised", "bad_output", "non_finite", "out_of_range")
_MODES = frozenset(int(mode) for mode in Mode)


class ControllerGuard:
    """Steps a controller and contains its faults; counts them per kind."""

    def __init__(self, db, name: str):
        self.name = name
        # (output field, minimum, maximum) of every command signal, from the DBC
        limits = []
        for message_name, mapping in rig_messages(db).command.items():
            signals = {signal.name: signal for signal in get_message(db, message_name).signals}
            for signal_name, field in mapping.items():
                signal = signals[signal_name]
                low = -math.inf if signal.minimum is None else float(signal.minimum)
                high = math.inf if signal.maximum is None else float(signal.maximum)
                limits.append((field, low, high))
        self._limits = tuple(limits)
        self._fields = tuple(field for field, _, _ in limits)
        # hot path: the commands read at once, and their (low, high); with finite limits a float inside them
        # is finite too, so one comparison per command accepts a well-behaved output
        self._commands = attrgetter(*self._fields) if len(self._fields) > 1 else None
        self._bounds = tuple((low, high) for _, low, high in limits)
        self._bounded = len(self._fields) > 1 and all(math.isfinite(low) and math.isfinite(high)
                                                      for low, high in self._bounds)
        self.counts = dict.fromkeys(FAULT_KINDS, 0)
        self.first: dict[str, str] = {}
        self.safe_state_ticks = 0

    def step(self, controller, meas, state, tick: int, params, ecu_context: bool = False,
             release_rear: bool = False):
        """``(output, state)``: the controller's, clamped, or the safe state with ``state`` unchanged.
        ``ecu_context``: the controller takes the ECU's context (the built-in laws,
        :func:`controller.protocol.takes_ecu_context`): it is called with ``params=params,
        release_rear=release_rear`` as keywords (named, not a dict unpacked: ~0.3 us less a tick)."""
        try:
            result = (controller.step(meas, state, params=params, release_rear=release_rear) if ecu_context
                      else controller.step(meas, state))
        except Exception as exc:  # noqa: BLE001 -- containment is the point
            return self._safe(tick, "raised", f"{type(exc).__name__}: {exc}", meas, state, params)
        try:
            output, new_state = result
        except (TypeError, ValueError):
            return self._safe(tick, "bad_output", f"step returned {type(result).__name__}, not (output, state)",
                              meas, state, params)
        if not isinstance(output, ControllerOutput):
            return self._safe(tick, "bad_output", f"output is a {type(output).__name__}, not a ControllerOutput",
                              meas, state, params)
        mode = output.mode
        if mode.__class__ is not Mode and (not isinstance(mode, int) or int(mode) not in _MODES):
            return self._safe(tick, "bad_output", f"mode {output.mode!r} is not a Mode", meas, state, params)
        if self._bounded and _within(self._commands(output), self._bounds):
            return output, new_state
        clamped = None
        for field, low, high in self._limits:
            value = getattr(output, field)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                return self._safe(tick, "non_finite", f"{field} = {value!r}", meas, state, params)
            if value < low or value > high:
                clamped = clamped or {}
                clamped[field] = min(max(value, low), high)
                self._count(tick, "out_of_range", f"{field} = {value:g} outside [{low:g}, {high:g}], clamped")
        if clamped:
            output = dataclasses.replace(output, **clamped)
        return output, new_state

    def _safe(self, tick: int, kind: str, text: str, meas, state, params):
        self._count(tick, kind, text)
        self.safe_state_ticks += 1
        return safe_state_output(meas.brake_pedal, params), state

    def _count(self, tick: int, kind: str, text: str) -> None:
        self.counts[kind] += 1
        self.first.setdefault(kind, f"tick {tick}: {text}")

    @property
    def faulted(self) -> bool:
        return any(self.counts.values())

    def stats(self) -> dict:
        return {"name": self.name, "faults": dict(self.counts), "first": dict(self.first),
                "safe_state_ticks": self.safe_state_ticks}


def _within(values: tuple, bounds: tuple) -> bool:
    """Every value a float (not a subclass) within its finite (low, high): nothing for the guard to do."""
    for value, (low, high) in zip(values, bounds):
        if value.__class__ is not float or not low <= value <= high:
            return False
    return True
