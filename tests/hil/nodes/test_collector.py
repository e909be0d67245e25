"""The garbage collector of a realtime node's loop (hil.nodes.collector): start-up frozen, the automatic collector
off in the loop, the same collections at the ticks' ends, every collection observed."""
from __future__ import annotations

import gc

import pytest

from hil.nodes.collector import LoopCollector


@pytest.fixture(autouse=True)
def _restore_the_collector():
    enabled, thresholds = gc.isenabled(), gc.get_threshold()
    yield
    gc.unfreeze()
    gc.set_threshold(*thresholds)
    (gc.enable if enabled else gc.disable)()


def _cycles(n: int) -> None:
    for _ in range(n):
        a = []
        a.append(a)   # a reference cycle: only the cyclic collector frees it


def test_between_ticks_the_automatic_collector_is_off_and_after_tick_collects_by_cpython_rule():
    gc.enable()
    gc.set_threshold(100, 10, 10)
    collector = LoopCollector(between_ticks=True)
    collector.start()
    try:
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        collector.after_tick()            # nothing past a threshold yet: no collection
        assert collector.stats()["collections"] == [0, 0, 0]
        _cycles(300)                      # far past the youngest generation's threshold: no collection inside
        assert collector.stats()["collections"] == [0, 0, 0]
        collector.after_tick()
        stats = collector.stats()
        assert stats["collections"] == [1, 0, 0] and stats["elsewhere"] == 0
        assert gc.get_count()[0] < 100 and stats["max_pause_us"] > 0.0
        gc.set_threshold(100, 0, 0)       # generation 1 past its threshold after one more young collection
        gc.collect(0)                     # not the collector's own: counted elsewhere
        assert collector.stats()["elsewhere"] == 1
        gc.set_threshold(100, 1, 10)
        collector.after_tick()            # generation 1's count (2) is past 1: the older generation first
        assert collector.stats()["collections"][1] == 1
    finally:
        collector.stop()
    assert gc.isenabled()


def test_the_automatic_policy_leaves_the_collector_on_and_counts_its_collections_inside_ticks():
    gc.enable()
    gc.set_threshold(50, 10, 10)
    collector = LoopCollector(between_ticks=False)
    collector.start()
    try:
        assert gc.isenabled()
        _cycles(200)
        collector.after_tick()            # no-op for this policy
        stats = collector.stats()
        assert stats["policy"] == "automatic"
        assert stats["collections"][0] >= 1 and stats["elsewhere"] == sum(stats["collections"])
    finally:
        collector.stop()
    assert collector._observe not in gc.callbacks


def test_stop_leaves_a_collector_that_was_off_off():
    gc.disable()
    collector = LoopCollector(between_ticks=True)
    collector.start()
    collector.stop()
    assert not gc.isenabled()
