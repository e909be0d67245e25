"""One-line progress display of a running simulation, redrawn in place with ``\\r``.

Throttled on *simulated* time, so this module needs no clock.
"""
from __future__ import annotations

from typing import TextIO


class Progress:
    """Redraws ``t, V, distance`` at most every ``min_interval_s`` of simulated time [s].

    Callers pass ``enabled = not quiet and stream.isatty()``; when disabled nothing is written.
    """

    def __init__(self, stream: TextIO, enabled: bool, *, min_interval_s: float = 0.2) -> None:
        self._stream = stream
        self._enabled = bool(enabled)
        self._min_interval_s = float(min_interval_s)
        self._last_time_s: float | None = None
        self._width = 0

    def update(self, sim_time_s: float, speed_mps: float, distance_m: float | None) -> None:
        """``distance_m`` None: not known to the caller (a bus observer sees no distance)."""
        if not self._enabled:
            return
        # 1 ns tolerance: ticks summed in floating point land a hair short of the interval.
        if self._last_time_s is not None and sim_time_s - self._last_time_s < self._min_interval_s - 1e-9:
            return
        self._last_time_s = sim_time_s
        distance = "       —" if distance_m is None else f"{distance_m:8.2f}"
        text = f"t = {sim_time_s:7.2f} s   V = {speed_mps:6.2f} m/s   distance = {distance} m"
        padding = " " * max(0, self._width - len(text))
        self._width = len(text)
        self._stream.write("\r" + text + padding)
        self._stream.flush()

    def close(self) -> None:
        """End the progress line (only if something was drawn)."""
        if self._enabled and self._last_time_s is not None:
            self._stream.write("\n")
            self._stream.flush()
        self._last_time_s = None
        self._width = 0
