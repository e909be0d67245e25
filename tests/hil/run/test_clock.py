"""hil.run.clock.RealtimeClock with an injected clock: absolute deadlines, misses, no bunching, time scale."""
from __future__ import annotations

import pytest

from hil.run.clock import MAX_SKIP_EVENTS, RealtimeClock


class FakeTime:
    def __init__(self):
        self.now = 100.0
        self.slept = []

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += seconds


def make(period=0.002, scale=1.0):
    fake = FakeTime()
    return RealtimeClock(period, scale, now=fake.monotonic, sleep=fake.sleep), fake


def test_ticks_fall_on_absolute_deadlines_despite_work():
    clock, fake = make()
    for expected in range(5):
        assert clock.wait_next() == expected
        assert fake.now == pytest.approx(100.0 + expected * 0.002)
        fake.now += 0.0013                    # work that takes 1.3 ms does not shift the schedule
    assert clock.timing.misses == 0


def test_time_scale_stretches_wall_period_and_keeps_simulated_time():
    clock, fake = make(period=0.002, scale=0.05)
    assert clock.wall_period_s == pytest.approx(0.04)
    clock.wait_next()
    clock.wait_next()
    assert fake.now - 100.0 == pytest.approx(0.04)
    assert clock.sim_time_s() == pytest.approx(0.002)


@pytest.mark.parametrize("late_fraction, missed", [(0.5 - 1e-6, 0), (0.5 + 1e-6, 1)])
def test_a_tick_later_than_half_a_period_is_a_miss(late_fraction, missed):
    clock, fake = make()
    clock.wait_next()
    fake.now += 0.002 * (1 + late_fraction)    # overrun into the next tick
    clock.wait_next()
    assert clock.timing.misses == missed


def test_a_long_stall_skips_deadlines_instead_of_bunching():
    clock, fake = make()
    clock.wait_next()
    fake.now += 0.0105                         # 10.5 ms stall: five deadlines passed
    tick = clock.wait_next()
    assert tick == 5 and clock.timing.skipped == 4 and clock.timing.misses == 1
    # where it was, for the diagnosis: at tick 1, 4 ticks skipped, 8.5 ms late (the stall less one period)
    fake.now += 0.0001
    assert clock.wait_next() == 6              # the next one waits for its own deadline
    assert fake.slept[-1] == pytest.approx(0.002 - 0.0001 - 0.0005, abs=1e-9)
    # where it was, for the diagnosis: at tick 1, 4 ticks skipped, 8.5 ms late (the stall less one period)
    assert clock.timing_stats()["skip_events"] == [[1, 4, 8.5]]


def test_the_skip_events_are_capped():
    clock, fake = make()
    clock.wait_next()
    for _ in range(MAX_SKIP_EVENTS + 5):
        fake.now += 0.0065                     # a stall of three periods, again and again
        clock.wait_next()
    assert len(clock.timing.skip_events) == MAX_SKIP_EVENTS
    assert clock.timing.misses == MAX_SKIP_EVENTS + 5 and clock.timing.skipped > 2 * MAX_SKIP_EVENTS


def test_align_after_a_start_up_wait_counts_no_miss():
    clock, fake = make()
    fake.now += 1.0
    clock.align()
    clock.wait_next()
    assert clock.timing.misses == 0
