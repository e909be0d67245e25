"""The garbage collector of a realtime node's loop (hil.nodes.collector): start-up frozen, the automatic collector
off in the loop, the same collections at the ticks' ends, every collection observed."""
from __future__ import annotations

import gc
from contextlib import contextmanager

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


@contextmanager
def _loop(between_ticks: bool, young_threshold: int):
    """A started collector (the automatic collector on before it, its youngest threshold set), stopped after."""
    gc.enable()
    gc.set_threshold(young_threshold, 10, 10)
    collector = LoopCollector(between_ticks=between_ticks)
    collector.start()
    try:
        yield collector
    finally:
        collector.stop()


def test_between_ticks_the_automatic_collector_is_off_and_after_tick_collects_by_cpython_rule():
    with _loop(True, 100) as collector:
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        collector.after_tick()            # nothing past a threshold yet: no collection
        assert collector.stats()["collections"] == [0, 0, 0]
        _cycles(300)                      # far past the youngest generation's threshold: no collection inside
        assert collector.stats()["collections"] == [0, 0, 0]
        collector.after_tick()
        stats = collector.stats()
        assert stats["collections"] == [1, 0, 0] and stats["elsewhere"] == 0
        assert gc.get_count()[0] < 100 and stats["max_pause_us"] > 0.0
        gc.collect(0)                     # not the collector's own: counted elsewhere
        assert collector.stats()["elsewhere"] == 1
        gc.set_threshold(100, 1, 10)
        collector.after_tick()            # generation 1's count (2 young collections) is past 1: it goes first
        assert collector.stats()["collections"][1] == 1
    assert gc.isenabled()


def test_the_automatic_policy_leaves_the_collector_on_and_counts_its_collections_inside_ticks():
    with _loop(False, 50) as collector:
        assert gc.isenabled()
        _cycles(200)
        collector.after_tick()            # no-op for this policy
        stats = collector.stats()
        assert stats["policy"] == "automatic"
        assert stats["collections"][0] >= 1 and stats["elsewhere"] == sum(stats["collections"])
    assert collector._observe not in gc.callbacks


def test_stop_leaves_a_collector_that_was_off_off():
    gc.disable()
    collector = LoopCollector(between_ticks=True)
    collector.start()
    collector.stop()
    assert not gc.isenabled()


def test_two_loops_of_one_interpreter_keep_the_collector_off_until_the_last_stops_and_share_its_collections():
    # nodes that are threads of one interpreter (--bus virtual): the first to stop must not turn it back on
    gc.enable()
    gc.set_threshold(100, 10, 10)
    first, second = LoopCollector(), LoopCollector()
    first.start()
    second.start()
    first.stop()                  # the loop that started first stops first
    assert not gc.isenabled()
    _cycles(300)
    second.after_tick()           # the other loop's collection at its tick's end
    assert second.stats()["collections"] == [1, 0, 0] and second.stats()["elsewhere"] == 0
    second.stop()
    assert gc.isenabled()
    third = LoopCollector()       # and a collection one loop starts is no collection elsewhere for another
    fourth = LoopCollector()
    third.start()
    fourth.start()
    try:
        _cycles(300)
        third.after_tick()
        assert fourth.stats()["collections"][0] == 1 and fourth.stats()["elsewhere"] == 0
    finally:
        third.stop()
        fourth.stop()
