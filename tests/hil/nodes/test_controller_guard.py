"""The ECU's controller guard: its one-comparison acceptance of a well-behaved output decides as the full check.

Every command signal's DBC limit swept at +-eps (and at the limit itself), with floats, ints, a numpy float,
NaN and inf: the guard returns the same output, the same state and the same counts whether it takes its
fast path or not (``_bounded = False`` forces the full check of every field).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controller.brake_controller import ControllerOutput, Mode
from controller.params import load_controller
from hil.nodes.controller_guard import ControllerGuard
from hil.wire.dbc import load_dbc

BASE = ControllerOutput(Mode.SMC_BRAKING, -120.0, -80.0, 1500.0, 900.0)


class Fixed:
    """A controller that returns one output, whatever it is given."""

    def __init__(self, output):
        self.output = output

    def step(self, meas, state):
        return self.output, ("next", state)


def _guards(dbc: str) -> tuple[ControllerGuard, ControllerGuard]:
    db = load_dbc(dbc)
    fast, full = ControllerGuard(db, "fixed"), ControllerGuard(db, "fixed")
    full._bounded = False
    return fast, full


def _values(low: float, high: float) -> list:
    values = [low, high, math.nextafter(low, -math.inf), math.nextafter(low, math.inf),
              math.nextafter(high, -math.inf), math.nextafter(high, math.inf), 0.5 * (low + high),
              int(low), int(high), np.float64(high), np.float64(math.nextafter(high, math.inf)),
              math.nan, math.inf, -math.inf]
    if low == 0.0:
        values.append(-0.0)
    return values


@pytest.mark.parametrize("dbc", ["classical", "fd"])
def test_fast_acceptance_decides_as_the_full_check_at_every_limit(dbc):
    fast, full = _guards(dbc)
    assert fast._bounded   # the rig's command signals all have finite DBC ranges
    params = load_controller(0.002, "dry")
    meas = type("Meas", (), {"brake_pedal": 0.5})()
    checked = 0
    for field, low, high in fast._limits:
        for value in _values(low, high):
            output = dataclasses.replace(BASE, **{field: value})
            fast_result = fast.step(Fixed(output), meas, "state", 7, params)
            full_result = full.step(Fixed(output), meas, "state", 7, params)
            assert fast_result == full_result, (field, value)
            if value.__class__ is float and low <= value <= high:
                assert fast_result == (output, ("next", "state")) and fast_result[0] is output
            checked += 1
        assert fast.counts == full.counts and fast.first == full.first and fast.safe_state_ticks == full.safe_state_ticks
    assert checked >= 4 * 14
    assert fast.counts["out_of_range"] > 0 and fast.counts["non_finite"] > 0
