"""One control tick, the one place where it is defined, and the direct loop that runs it.

Every run loop of the rig (`hil sim`; `hil run` in the single-thread lockstep; the plant and ECU
nodes in two-process lockstep and in realtime) performs these steps, in this order, through the
same two objects (:class:`hil.nodes.plant_side.PlantCore`, :class:`hil.nodes.ecu_side.EcuCore`):

1. **sense**: the plant samples its sensors at t_k = k x T and returns the frames due on tick k
   (DBC schedule). The sensors see the instant just before tick k's commands take effect.
2. **compute**: the ECU ingests the frames received since its last tick, checks them (E2E,
   freshness), steps the controller (or holds its safe state) and returns its command frames
   (and one status frame in rotation). In lockstep it answers tick k's sensor frames; in realtime
   it runs on its own deadlines, so the plant sees the latest commands that arrived in time.
3. **apply**: the plant feeds the command frames it received to its supervisor and holds the
   latest valid commands for the coming period (or its own safe state if they are stale).
4. **record**: one trace row describes the instant t_k: the state x_k, the inputs applied from
   t_k on, and the algebraic outputs (battery current, friction power) for that state and those
   inputs; the ECU's columns are its terms of the same tick.
5. **advance**: the plant integrates x_k -> x_{k+1} over T with the inputs held (zero-order hold),
   unless the scenario has ended.

Time bases: the tick core's times are simulated time, t = tick x T (the trace's ``time_s``, the
supervisors' freshness checks, the ECU's ``sim_time_s``); wall-clock figures (compute time,
lateness, cycle times measured on the bus) are monotonic wall time and say so in their names.
"""
from __future__ import annotations

from itertools import chain
from operator import itemgetter
from typing import Callable

import numpy as np

from hil.nodes.ecu_side import EcuCore
from hil.nodes.plant_side import Frame, PlantCore
from hil.nodes.trace import TRACE_COLUMNS

FramesHook = Callable[[float, list[Frame], list[Frame]], None]
TickHook = Callable[[float, float, float], None]


def run_ticks(plant: PlantCore, ecu: EcuCore, *, on_frames: FramesHook | None = None,
              on_tick: TickHook | None = None, sink=None, link=None) -> dict[str, np.ndarray] | None:
    """Step the plant and the ECU by direct calls, one thread, until the scenario ends; the trace.

    ``on_frames(t_s, sensor_frames, command_frames)`` sees every frame of a tick (the bus logger of
    the single-thread lockstep); ``on_tick(t_s, speed_mps, distance_m)`` drives a progress line.
    ``sink``: an object whose ``add(row)`` takes each row as it is made (a streamed trace,
    :class:`hil.run.tracestream.StreamedTrace`); then nothing is kept and None is returned.
    ``link`` (a :class:`hil.wire.faults.FaultLink`) is the bus between the two: the frames of steps
    1 and 2 pass its fault layer on their way (``to_ecu``, ``to_plant``), and ``on_frames`` sees
    them as the bus carried them.
    """
    rows: list[dict[str, float]] = []
    keep = rows.append if sink is None else sink.add
    try:
        while True:
            now_s = plant.time_s
            sensor = plant.sense()                                  # 1
            if link is not None:
                sensor = link.to_ecu(now_s, sensor)
            commands = ecu.compute(plant.tick, now_s, sensor)       # 2
            if link is not None:
                commands = link.to_plant(now_s, commands)
            plant.receive(commands)                                 # 3
            plant.apply()
            row = plant.row()                                       # 4
            row.update(ecu.row())
            keep(row)
            if on_frames is not None:
                on_frames(now_s, *((sensor, commands) if link is None else link.on_bus(sensor, commands)))
            if on_tick is not None:
                on_tick(now_s, row["speed_mps"], row["distance_m"])
            if plant.finished():
                break
            plant.advance()                                         # 5
    except KeyboardInterrupt:
        raise TicksInterrupted(_columns(rows) if sink is None else None) from None
    return _columns(rows) if sink is None else None


class TicksInterrupted(KeyboardInterrupt):
    """Ctrl-C / SIGTERM inside :func:`run_ticks`; ``trace`` holds the ticks completed so far (None
    with a sink: they are in the sink)."""

    def __init__(self, trace: dict[str, np.ndarray] | None):
        super().__init__()
        self.trace = trace


_row_values = itemgetter(*TRACE_COLUMNS)


def _columns(rows: list[dict[str, float]]) -> dict[str, np.ndarray]:
    """The trace: one float array per column of TRACE_COLUMNS (rows to columns in one numpy table)."""
    if not rows:
        return {name: np.array([], dtype=float) for name in TRACE_COLUMNS}
    # every row's values in TRACE_COLUMNS order, converted as np.array(..., dtype=float) converts them,
    # laid out column by column in one copy (each column a contiguous row of the transposed table)
    flat = np.fromiter(chain.from_iterable(map(_row_values, rows)), dtype=float,
                       count=len(rows) * len(TRACE_COLUMNS))
    table = flat.reshape(len(rows), len(TRACE_COLUMNS)).T.copy()
    return dict(zip(TRACE_COLUMNS, table))
