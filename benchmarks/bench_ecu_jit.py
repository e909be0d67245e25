"""Benchmark: the ECU tick with the scalar control step vs the compiled one (``--ecu-jit on``), side by side.

The frames the ECU receives in one ``hil sim --quantize`` loop of the scenario are recorded, then replayed
into two fresh ECU cores, the scalar and the compiled, alternating tick by tick (which goes first alternates
too), so both see the same load at the same moments: on a shared machine the comparison holds although the
absolute times move with the load. Each ``EcuCore.compute`` is timed in this thread's CPU time and in wall
time; the controller stage (the guarded control step) is timed alone in a second pass. Both cores' frames
are checked equal tick by tick (the compiled step's commands are the scalar's, bit for bit). Prints the compile
(or numba cache load) time and the figures; asserts nothing but that equality.

Run: python benchmarks/bench_ecu_jit.py [--dbc fd|classical|FILE] [--key FILE] [--scenario emergency]
         [--passes N]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from bench_ecu_tick import resolve_dbc
from hil.nodes.tick import run_ticks
from hil.run.config import RunConfig
from hil.run.sim import build_cores
from stage_timing import timed


def record(setup):
    plant, ecu = build_cores(setup, exact=False)
    recorded = []

    class Recorder:
        def compute(self, tick, now_s, frames):
            frames = list(frames)
            recorded.append((tick, now_s, frames))
            return ecu.compute(tick, now_s, frames)

        def row(self):
            return ecu.row()

    run_ticks(plant, Recorder())
    return recorded


def replay(setups, recorded, staged: bool):
    """Per core (scalar, compiled): the CPU and wall time of each compute [us] (``staged``: the controller stage's)."""
    cores = [build_cores(setup, exact=False)[1] for setup in setups]
    spent = [{"controller": 0.0} for _ in cores]
    if staged:
        for core, box in zip(cores, spent):
            core.guard.step = timed(core.guard.step, box, "controller")
    cpu = [[], []]
    wall = [[], []]
    for index, (tick, now_s, frames) in enumerate(recorded):
        order = (0, 1) if index % 2 == 0 else (1, 0)
        out = [None, None]
        for which in order:
            core = cores[which]
            spent[which]["controller"] = 0.0
            started, started_cpu = time.perf_counter(), time.thread_time()
            out[which] = core.compute(tick, now_s, frames)
            cpu_us = (time.thread_time() - started_cpu) * 1e6
            wall_us = (time.perf_counter() - started) * 1e6
            core.row()
            cpu[which].append(spent[which]["controller"] * 1e6 if staged else cpu_us)
            wall[which].append(wall_us)
        if out[0] != out[1]:
            raise SystemExit(f"bench_ecu_jit: tick {tick}: the compiled ECU's frames differ from the scalar's")
    return cores, cpu, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", default="fd", help="fd, classical or a DBC file (default: fd)")
    parser.add_argument("--key", default=None, metavar="FILE", help="SecOC key file (authenticated frames)")
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--passes", type=int, default=3, help="replays of the recorded loop (default 3)")
    args = parser.parse_args()
    dbc = resolve_dbc(args.dbc)
    config = RunConfig(args.scenario, dbc_file=str(dbc), quantize=True, key_file=args.key)
    setups = (config.load(), config.replace(ecu_jit=True).load())
    started = time.perf_counter()
    first = build_cores(setups[1], exact=False)[1]
    print(f"ECU tick, scalar vs compiled control step: {dbc.name}, SecOC {'on' if args.key else 'off'}, "
          f"hil sim --quantize {args.scenario} loop, alternating tick by tick, {args.passes} passes [us]")
    print(f"  compiled step ready in {first.compile_s:.2f} s (numba import + compile or cache load; the core built "
          f"in {time.perf_counter() - started:.2f} s)")
    recorded = record(setups[0])
    totals = [[], []]
    walls = [[], []]
    stages = [[], []]
    for _ in range(args.passes):
        _, cpu, wall = replay(setups, recorded, staged=False)
        for which in (0, 1):
            totals[which] += cpu[which]
            walls[which] += wall[which]
        _, cpu, _ = replay(setups, recorded, staged=True)
        for which in (0, 1):
            stages[which] += cpu[which]
    print(f"  {len(recorded)} ticks a pass; {'':24s} {'p50':>7s} {'p90':>7s} {'p99':>7s}")
    for label, values in (("compute, thread CPU", totals), ("compute, wall", walls),
                          ("controller stage, wall", stages)):
        for which, name in ((0, "scalar"), (1, "compiled")):
            p50, p90, p99 = np.percentile(values[which], (50, 90, 99))
            print(f"  {label + ', ' + name:44s} {p50:7.1f} {p90:7.1f} {p99:7.1f}")
    difference = np.array(totals[0]) - np.array(totals[1])
    print(f"  per tick, scalar - compiled (thread CPU): p50 {np.percentile(difference, 50):.1f} us, "
          f"mean {difference.mean():.1f} us")


if __name__ == "__main__":
    main()
