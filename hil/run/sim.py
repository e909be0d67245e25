"""`hil sim`: the closed loop with no bus, the reference every bus run is judged against.

It runs the rig's one tick (:mod:`hil.nodes.tick`) by direct calls: the same plant and ECU cores
as the bus nodes, on the same DBC schedule (each sensor message at its GenMsgCycleTime, the
controller at the command frames' cycle time), with frames passed as ``(id, bytes)``. With
``quantize`` they are the real DBC frames (resolution, range clamp, E2E), exactly as on the wire,
so the lockstep bus runs reproduce it bit for bit; without it the frames carry full-precision
doubles (:class:`hil.wire.exact.ExactCodec`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from hil.nodes.ecu_side import EcuCore
from hil.nodes.plant_side import PlantCore
from hil.nodes.tick import run_ticks
from hil.run.config import RunConfig, RunSetup
from hil.run.metadata import run_summary, streamed_run_summary
from hil.run.tracestream import open_trace_stream
from hil.run.result import RunResult


def simulate(config: RunConfig, *, setup: RunSetup | None = None,
             on_tick: Callable[[float, float, float], None] | None = None, out_dir: Path | None = None) -> RunResult:
    """Run ``config``'s scenario to its end condition by direct calls, one thread; the result.

    ``on_tick(t_s, speed_mps, distance_m)`` drives a progress line. (The single-thread lockstep of
    :mod:`hil.run.busrun` runs the same cores with its bus logger on every frame.) With ``out_dir``
    and a streamed config (:attr:`RunConfig.streamed`) the trace goes to ``out_dir/trace.csv`` as
    the run makes it and nothing grows in memory; the result's ``trace`` is then None.
    """
    setup = setup if setup is not None else config.load()
    sink = open_trace_stream(setup, out_dir) if out_dir is not None and config.streamed else None
    try:
        run = run_cores(setup, exact=not config.quantize, on_tick=on_tick, sink=sink)
    finally:
        if sink is not None:
            sink.close()
    summary = run_summary(setup, run.trace) if sink is None else streamed_run_summary(setup, sink.summary)
    summary["quantized"] = not run.exact
    if run.exact and summary.get("secoc"):
        summary["secoc"] = "not used (no frames on a wire: hil sim without --quantize)"
    summary["loop_wall_s"] = run.loop_wall_s
    summary["controller_faults"] = run.ecu.guard.stats()
    if not run.exact:
        clamped: dict[str, int] = {}
        for codec in (run.plant.codec, run.ecu.codec):
            for key, count in codec.clamped.items():
                clamped[key] = clamped.get(key, 0) + count
        summary["clamped_signals"] = dict(sorted(clamped.items()))
    if sink is not None:
        summary["trace_decimate"] = sink.decimate
        summary["trace_rows"] = sink.rows_written
    return RunResult(run.trace, summary, trace_file=None if sink is None else sink.path)


@dataclass
class CoreRun:
    trace: dict[str, np.ndarray] | None   # None: the rows went to a sink
    plant: PlantCore
    ecu: EcuCore
    exact: bool
    loop_wall_s: float    # wall time of the tick loop alone [s]


def build_cores(setup: RunSetup, *, exact: bool) -> tuple[PlantCore, EcuCore]:
    """The plant and the ECU cores of a run, each with its own codec (each node numbers what it sends)."""
    plant = PlantCore(setup.vehicle, setup.settings, setup.db, setup.config.make_codec(setup.db, exact=exact))
    ecu = EcuCore(setup.db, setup.controller, setup.config.make_codec(setup.db, exact=exact),
                  compiled=setup.config.ecu_jit)
    return plant, ecu


def run_cores(setup: RunSetup, *, exact: bool, on_tick=None, sink=None) -> CoreRun:
    """Build the cores and run the ticks by direct calls, one thread (rows into ``sink`` if given)."""
    plant, ecu = build_cores(setup, exact=exact)
    started = time.perf_counter()
    trace = run_ticks(plant, ecu, on_tick=on_tick, sink=sink)
    return CoreRun(trace, plant, ecu, exact, time.perf_counter() - started)
