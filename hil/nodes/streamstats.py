"""Fixed-size streaming summaries of whole-run statistics (compute times, lateness, cycle times).

A run of any length keeps each statistic in a :class:`StreamStats` of constant size: the exact
count, min, max and mean, and a log-bin histogram for the percentiles. Nothing grows with ticks.

**Percentile error.** Bin i holds the values in (γ^(i-1)·lo, γ^i·lo] with γ = (1 + α)/(1 − α),
and stands for the value 2·γ^i·lo/(γ + 1), which is within a relative α of every value in the
bin (the DDSketch construction). A percentile is read like ``numpy.percentile`` (linear
interpolation between the two order statistics around rank q/100·(n − 1)), each order statistic
replaced by its bin's value, then clipped to the exact [min, max]. So for values in [lo, hi]:

    |estimate − numpy.percentile(values, q)| <= α · numpy.percentile(values, q)

(``tests/hil/nodes/test_streamstats.py`` holds it to numpy on random data). Values at or below
``lo`` share one bin that stands for ``lo``: their error is at most ``lo`` in absolute terms (a
zero lateness reads as ``lo``, clipped to the exact min). Values above ``hi`` share an overflow
bin that stands for the exact max. The defaults, α = 0.5 %, lo = 1e-3, hi = 1e9, cover 1 ns to
1000 s in µs (and 1 µs to 11 days in ms) in 2 764 bins; JSON keeps only the bins in use.
"""
from __future__ import annotations

import math

RELATIVE_ERROR = 0.005     # α: the relative error bound of every percentile in [lo, hi]
LOW = 1e-3                 # values at or below share one bin (absolute error <= LOW)
HIGH = 1e9                 # values above share the overflow bin (reads as the exact max)


class StreamStats:
    """Count, min, max, mean and percentiles of a stream of non-negative values, in fixed space."""

    def __init__(self, relative_error: float = RELATIVE_ERROR, low: float = LOW, high: float = HIGH):
        if not 0.0 < relative_error < 1.0 or not 0.0 < low < high:
            raise ValueError("need 0 < relative_error < 1 and 0 < low < high")
        self.relative_error = relative_error
        self.low, self.high = low, high
        self._gamma = (1.0 + relative_error) / (1.0 - relative_error)
        self._inv_log_gamma = 1.0 / math.log(self._gamma)
        self._log_low = math.log(low)
        self._top = int(math.ceil((math.log(high) - self._log_low) * self._inv_log_gamma))
        self.counts = [0] * (self._top + 2)   # 0: <= low; 1..top: the log bins; top + 1: > high
        self.count = 0
        self.total = 0.0
        self.min = math.inf
        self.max = -math.inf

    def add(self, value: float) -> None:
        """One sample (NaN is ignored; negative values are an error: pass magnitudes)."""
        if value != value:
            return
        if value < 0.0:
            raise ValueError(f"StreamStats takes non-negative values, got {value!r}")
        self.count += 1
        self.total += value
        if value < self.min:
            self.min = value
        if value > self.max:
            self.max = value
        if value <= self.low:
            self.counts[0] += 1
        elif value > self.high:
            self.counts[-1] += 1
        else:
            index = int(math.ceil((math.log(value) - self._log_low) * self._inv_log_gamma))
            self.counts[min(max(index, 1), self._top)] += 1

    def extend(self, values) -> None:
        for value in values:
            self.add(float(value))

    def merge(self, other: "StreamStats") -> None:
        """Add ``other``'s samples (same binning) to this one."""
        if (other.relative_error, other.low, other.high) != (self.relative_error, self.low, self.high):
            raise ValueError("cannot merge StreamStats with different bins")
        self.counts = [a + b for a, b in zip(self.counts, other.counts)]
        self.count += other.count
        self.total += other.total
        self.min, self.max = min(self.min, other.min), max(self.max, other.max)

    @property
    def mean(self) -> float | None:
        return self.total / self.count if self.count else None

    def _bin_value(self, index: int) -> float:
        if index == 0:
            return self.low
        if index == len(self.counts) - 1:
            return self.max
        return 2.0 * self.low * self._gamma ** index / (self._gamma + 1.0)

    def _order_statistic(self, rank: int) -> float:
        if rank <= 0:
            return self.min            # the smallest and the largest sample are kept exactly
        if rank >= self.count - 1:
            return self.max
        seen = 0
        for index, count in enumerate(self.counts):
            seen += count
            if seen > rank:
                return self._bin_value(index)
        return self.max

    def percentile(self, q: float) -> float | None:
        """The q-th percentile (0..100), within the error stated in the module docstring; None when empty."""
        if not self.count:
            return None
        position = q / 100.0 * (self.count - 1)
        below = int(math.floor(position))
        fraction = position - below
        value = self._order_statistic(below)
        if fraction > 0.0:
            value += fraction * (self._order_statistic(below + 1) - value)
        return min(max(value, self.min), self.max)

    def bins(self) -> tuple[list[float], list[int]]:
        """(value each bin stands for, its count) of the bins in use, for a histogram figure."""
        used = [(self._bin_value(i), c) for i, c in enumerate(self.counts) if c]
        return [v for v, _ in used], [c for _, c in used]

    # -- JSON ---------------------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """A JSON-ready summary: exact count/min/max/mean, p50/p90/p99/p99.9 and the bins in use."""
        empty = not self.count
        return {"count": self.count, "min": None if empty else self.min, "max": None if empty else self.max,
                "mean": self.mean, "p50": self.percentile(50), "p90": self.percentile(90),
                "p99": self.percentile(99), "p999": self.percentile(99.9),
                "relative_error": self.relative_error, "low": self.low, "high": self.high,
                "bins": {str(i): c for i, c in enumerate(self.counts) if c}}

    @classmethod
    def from_dict(cls, data: dict) -> "StreamStats":
        stats = cls(float(data["relative_error"]), float(data["low"]), float(data["high"]))
        for index, count in dict(data.get("bins", {})).items():
            stats.counts[int(index)] = int(count)
        stats.count = int(data["count"])
        stats.total = float(data["mean"] or 0.0) * stats.count
        stats.min = math.inf if data.get("min") is None else float(data["min"])
        stats.max = -math.inf if data.get("max") is None else float(data["max"])
        return stats


def is_stream_stats(value) -> bool:
    """True for the JSON form of a :class:`StreamStats` (``to_dict``)."""
    return isinstance(value, dict) and "bins" in value and "relative_error" in value


class IntervalStats:
    """The intervals between consecutive timestamps of one stream (a message's cycle times), in
    fixed space: the count of timestamps, the first and last, and a :class:`StreamStats` of the
    intervals in ``scale`` units (1e3: ms from timestamps in s)."""

    def __init__(self, scale: float = 1e3):
        self.scale = scale
        self.count = 0
        self.first: float | None = None
        self.last: float | None = None
        self.intervals = StreamStats()

    def add(self, timestamp: float) -> None:
        if self.last is not None:
            self.intervals.add(max(0.0, (timestamp - self.last) * self.scale))
        else:
            self.first = timestamp
        self.last = timestamp
        self.count += 1
