"""The ECU's reaction over time: its mode, fault flags and safe state, as intervals (for the run report).

:class:`ReactionTimeline` keeps a change point ``(t_s, mode, fault_flags, safe)`` whenever one of the
three changes (simulated time of the ECU's tick [s]). A node with an ``--out`` folder writes the points
to ``ecu_reaction.csv`` as they come, each flushed at once, and holds none of them (an hour-long realtime
soak, whose late ticks toggle InputStale, stays at constant memory; an ECU killed by a node fault leaves its
points up to the kill); in process they are kept in a list. Either way a
run under a fault that toggles every status cycle is capped (:data:`MAX_POINTS` in memory,
:data:`MAX_FILE_POINTS` in the file, ~17 bytes a point; ``truncated`` says so).

:func:`reaction_points` reads the points back, from the stats record or its file, for the fault summary
alone; :func:`reaction_intervals` turns them into what the report draws: the safe-state intervals, one
interval list per fault flag, and the mode's steps.
"""
from __future__ import annotations

import csv
from pathlib import Path

MAX_POINTS = 20_000
MAX_FILE_POINTS = 200_000
FLAG_NAMES = ("InputStale", "CrcError", "CounterJump", "InputOutOfRange")   # the ECU's FaultFlags, by bit
REACTION_FILE = "ecu_reaction.csv"
HEADER = "t_s,mode,fault_flags,safe_state\n"


class ReactionTimeline:
    """Change points of the ECU's (mode, fault flags, safe state), as the ECU computed them; written to
    ``path`` as they come (each flushed), or kept in memory without one."""

    def __init__(self, path: Path | None = None):
        self.points: list[list] = []
        self.count = 0
        self.truncated = False
        self._last = None
        self.end_s = 0.0
        self.path = path
        self._file = None
        if path is not None:
            self._file = open(path, "w", encoding="ascii")
            self._file.write(HEADER)

    def record(self, t_s: float, mode: int, flags: int, safe: bool) -> None:
        self.end_s = t_s
        now = (mode, flags, safe)
        if now == self._last:
            return
        self._last = now
        if self.count >= (MAX_POINTS if self._file is None else MAX_FILE_POINTS):
            self.truncated = True
            return
        self.count += 1
        point = [round(t_s, 6), mode, flags, int(safe)]
        if self._file is not None:   # flushed at once: a change point is rare, and a SIGKILLed ECU (a node
            self._file.write("%r,%d,%d,%d\n" % tuple(point))   # fault's kill or restart) keeps its reaction
            self._file.flush()
        elif self.path is None:
            self.points.append(point)   # in process; a closed file takes nothing more (the node's loop is over)

    def close(self) -> None:
        """Flush and close the file (idempotent; on every way out)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def to_json(self) -> dict:
        where = {"file": self.path.name} if self.path is not None else {"points": self.points}
        return {**where, "count": self.count, "end_s": round(self.end_s, 6), "truncated": self.truncated}


def reaction_points(record: dict, folder: Path) -> list[list]:
    """The change points of a stats ``record`` (``"reaction"`` of ecu_stats.json): its own, or its file's in
    ``folder``, which a killed ECU may have cut mid-line (that line is dropped)."""
    if "file" not in record:
        return list(record.get("points") or [])
    path = folder / record["file"]
    if not path.is_file():
        return []
    points = []
    with open(path, newline="", encoding="ascii") as handle:
        for row in csv.DictReader(handle):
            try:
                points.append([float(row["t_s"]), int(row["mode"]), int(row["fault_flags"]), int(row["safe_state"])])
            except (TypeError, ValueError):
                break
    return points


def reaction_intervals(record: dict, flag_bits: dict[str, int], period_s: float) -> dict:
    """{"safe_state": [[t0, t1], ...], "flags": {name: [[t0, t1], ...]}, "mode": [[t, mode], ...]}: an
    interval closes one period after the last tick it holds (a state held from t0 to t1 exclusive).
    ``record`` holds the points (:func:`reaction_points`) and ``end_s``."""
    points = record.get("points") or []
    end = float(record.get("end_s", 0.0)) + period_s

    def intervals(on) -> list[list[float]]:
        spans, start = [], None
        for point in points:
            if on(point) and start is None:
                start = point[0]
            elif not on(point) and start is not None:
                spans.append([start, point[0]])
                start = None
        if start is not None:
            spans.append([start, round(end, 6)])
        return spans

    return {"safe_state": intervals(lambda p: bool(p[3])),
            "flags": {name: intervals(lambda p, bit=bit: bool(p[2] & bit)) for name, bit in flag_bits.items()},
            "mode": [[p[0], p[1]] for k, p in enumerate(points) if k == 0 or p[1] != points[k - 1][1]]}
