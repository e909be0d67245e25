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
from typing import Callable

import numpy as np

from hil.nodes.ecu_side import EcuCore
from hil.nodes.plant_side import PlantCore
from hil.nodes.tick import run_ticks
from hil.run.config import RunConfig, RunSetup
from hil.run.metadata import run_summary
from hil.run.result import RunResult


def simulate(config: RunConfig, *, setup: RunSetup | None = None,
             on_tick: Callable[[float, float, float], None] | None = None) -> RunResult:
    """Run ``config``'s scenario to its end condition by direct calls, one thread; the result.

    ``on_tick(t_s, speed_mps, distance_m)`` drives a progress line. (The single-thread lockstep of
    :mod:`hil.run.busrun` runs the same cores with its bus logger on every frame.)
    """
    setup = setup if setup is not None else config.load()
    run = run_cores(setup, exact=not config.quantize, on_tick=on_tick)
    summary = run_summary(setup, run.trace)
    summary["quantized"] = not run.exact
    if run.exact and summary.get("secoc"):
        summary["secoc"] = "not used (no frames on a wire: hil sim without --quantize)"
    summary["loop_wall_s"] = run.loop_wall_s
    if not run.exact:
        clamped: dict[str, int] = {}
        for codec in (run.plant.codec, run.ecu.codec):
            for key, count in codec.clamped.items():
                clamped[key] = clamped.get(key, 0) + count
        summary["clamped_signals"] = dict(sorted(clamped.items()))
    return RunResult(run.trace, summary)


@dataclass
class CoreRun:
    trace: dict[str, np.ndarray]
    plant: PlantCore
    ecu: EcuCore
    exact: bool
    loop_wall_s: float    # wall time of the tick loop alone [s]


def build_cores(setup: RunSetup, *, exact: bool) -> tuple[PlantCore, EcuCore]:
    """The plant and the ECU cores of a run, each with its own codec (each node numbers what it sends)."""
    plant = PlantCore(setup.vehicle, setup.settings, setup.db, setup.config.make_codec(setup.db, exact=exact))
    ecu = EcuCore(setup.db, setup.controller, setup.config.make_codec(setup.db, exact=exact))
    return plant, ecu


def run_cores(setup: RunSetup, *, exact: bool, on_tick=None) -> CoreRun:
    """Build the cores and run the ticks by direct calls, one thread."""
    plant, ecu = build_cores(setup, exact=exact)
    started = time.perf_counter()
    trace = run_ticks(plant, ecu, on_tick=on_tick)
    return CoreRun(trace, plant, ecu, exact, time.perf_counter() - started)
