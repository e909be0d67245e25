"""Benchmark: lockstep `hil run emergency --bus virtual` (one thread, frames through the real codec and
the bus logger) against `hil sim emergency`, measured in the same run. Prints figures; asserts nothing.

Targets: >= 15x real time for the loop, and >= 0.7x the speed of `hil sim`.
Run: python3 benchmarks/bench_lockstep.py [--runs N] [--codec fast|reference]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from bench_sim import describe, measure_sim
from hil.run.busrun import run_on_bus
from hil.run.config import RunConfig
from hil.wire.bus import BusSpec


def measure_lockstep(config: RunConfig, runs: int) -> dict:
    setup = config.load()
    loops, cpus, walls, result = [], [], [], None
    for index in range(runs):
        with tempfile.TemporaryDirectory() as folder:
            wall0, cpu0 = time.perf_counter(), time.process_time()
            result = run_on_bus(setup, BusSpec("virtual", f"bench-{index}", "bench"), "lockstep", Path(folder))
            result.write(folder)
            cpus.append(time.process_time() - cpu0)
            walls.append(time.perf_counter() - wall0)
            loops.append(result.summary["loop_wall_s"])
    return {"simulated_s": result.summary["duration_s"], "ticks": len(result.trace["time_s"]),
            "loop_wall_s": statistics.median(loops), "cpu_s": statistics.median(cpus),
            "wall_s": statistics.median(walls), "frames": result.summary["logged_frames"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--codec", choices=("fast", "reference"), default="fast")
    args = parser.parse_args()
    config = RunConfig(args.scenario, codec=args.codec)
    sim = measure_sim(config, args.runs)
    lockstep = measure_lockstep(config, args.runs)
    print(describe(f"hil sim {args.scenario}, median of {args.runs}", sim))
    print(describe(f"lockstep hil run {args.scenario} --bus virtual ({args.codec} codec, {lockstep['frames']} frames "
                   f"logged), median of {args.runs}", lockstep))
    simulated = lockstep["simulated_s"]
    print(f"  including start-up and writing the run folder: {simulated / lockstep['wall_s']:.1f}x real time")
    ratio = (simulated / lockstep["loop_wall_s"]) / (sim["simulated_s"] / sim["loop_wall_s"])
    print(f"  lockstep speed / hil sim speed = {ratio:.2f} (target >= 0.7); lockstep loop "
          f"{simulated / lockstep['loop_wall_s']:.1f}x real time (target >= 15x)")


if __name__ == "__main__":
    main()
