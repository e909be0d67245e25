"""The streaming summaries hold their stated percentile error against numpy, in fixed space."""
from __future__ import annotations

import json

import numpy as np
import pytest

from hil.nodes.streamstats import RELATIVE_ERROR, IntervalStats, StreamStats

QUANTILES = (0, 1, 10, 25, 50, 75, 90, 99, 99.9, 100)


@pytest.mark.parametrize("draw", [
    lambda rng: rng.lognormal(5.0, 1.0, 20_000),               # compute times [us]: heavy right tail
    lambda rng: rng.uniform(0.01, 3000.0, 5_000),
    lambda rng: 2.0 + 0.01 * rng.standard_normal(10_000),       # cycle times [ms] around 2 ms
    lambda rng: np.abs(rng.standard_cauchy(10_000)) + 1e-2,     # lateness with outliers
    lambda rng: np.round(rng.exponential(100.0, 7_777), 1) + 0.1,
])
@pytest.mark.parametrize("seed", [1, 2])
def test_percentiles_within_the_stated_relative_error(draw, seed):
    values = draw(np.random.default_rng(seed))
    stats = StreamStats()
    stats.extend(values)
    assert stats.count == len(values)
    assert stats.min == values.min() and stats.max == values.max()
    assert stats.mean == pytest.approx(values.mean(), rel=1e-12)
    for q in QUANTILES:
        exact = float(np.percentile(values, q))
        assert abs(stats.percentile(q) - exact) <= RELATIVE_ERROR * exact * (1 + 1e-9), q


def test_a_tighter_error_is_held_too():
    values = np.random.default_rng(3).lognormal(3.0, 2.0, 5_000)
    stats = StreamStats(relative_error=1e-3)
    stats.extend(values)
    for q in QUANTILES:
        exact = float(np.percentile(values, q))
        assert abs(stats.percentile(q) - exact) <= 1e-3 * exact * (1 + 1e-9)


def test_the_error_bound_is_not_trivially_met():
    """A coarse histogram really is coarse: the bound is what the bins give, not zero error."""
    values = np.random.default_rng(4).uniform(100.0, 200.0, 5_000)
    stats = StreamStats(relative_error=0.05)
    stats.extend(values)
    errors = [abs(stats.percentile(q) - np.percentile(values, q)) / np.percentile(values, q) for q in (10, 50, 90)]
    assert max(errors) > 0.001 and max(errors) <= 0.05


def test_size_is_fixed_whatever_the_run_length():
    stats = StreamStats()
    size = len(stats.counts)
    stats.extend(np.random.default_rng(5).lognormal(5.0, 3.0, 50_000))
    assert len(stats.counts) == size
    assert len(json.dumps(stats.to_dict())) < 64_000


def test_zero_and_out_of_range_values():
    stats = StreamStats()
    stats.extend([0.0, 0.0, 5.0, 2e9])
    assert stats.percentile(0) == 0.0 and stats.percentile(100) == 2e9
    assert 0.0 < stats.percentile(25) <= 1e-3   # numpy: 0; values <= low: absolute error <= low
    with pytest.raises(ValueError):
        stats.add(-1.0)
    assert StreamStats().percentile(50) is None


def test_json_round_trip_and_merge():
    rng = np.random.default_rng(6)
    a, b = rng.lognormal(4.0, 1.0, 3000), rng.lognormal(5.0, 1.0, 2000)
    left, right, both = StreamStats(), StreamStats(), StreamStats()
    left.extend(a), right.extend(b), both.extend(np.concatenate([a, b]))
    left.merge(right)
    assert left.counts == both.counts and left.count == both.count
    again = StreamStats.from_dict(json.loads(json.dumps(left.to_dict())))
    assert again.counts == both.counts
    for q in QUANTILES:
        assert again.percentile(q) == pytest.approx(both.percentile(q), rel=1e-12)


def test_interval_stats_are_the_cycle_times():
    stamps = np.cumsum(np.random.default_rng(7).uniform(0.0019, 0.0021, 4000))
    intervals = IntervalStats()
    for stamp in stamps:
        intervals.add(float(stamp))
    assert intervals.count == 4000 and intervals.first == stamps[0] and intervals.last == stamps[-1]
    exact = np.diff(stamps) * 1e3
    assert intervals.intervals.count == 3999
    assert abs(intervals.intervals.percentile(50) - np.median(exact)) <= RELATIVE_ERROR * np.median(exact)
