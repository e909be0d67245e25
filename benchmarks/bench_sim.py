"""Benchmark: `hil sim emergency` (no bus), times faster than real time. Prints figures; asserts nothing.

The figure is the tick loop alone (``loop_wall_s``: no start-up, no run folder), median of N runs,
in wall time and in this process's CPU time. Run: python3 benchmarks/bench_sim.py [--runs N]
"""
from __future__ import annotations

import argparse
import statistics
import time

from hil.run.config import RunConfig
from hil.run.sim import simulate


def measure_sim(config: RunConfig, runs: int) -> dict:
    """Median loop wall time, CPU time and the simulated duration of ``runs`` `hil sim` runs."""
    setup = config.load()
    loops, cpus, result = [], [], None
    for _ in range(runs):
        cpu0 = time.process_time()
        result = simulate(config, setup=setup)
        cpus.append(time.process_time() - cpu0)
        loops.append(result.summary["loop_wall_s"])
    return {"simulated_s": result.summary["duration_s"], "ticks": len(result.trace["time_s"]),
            "loop_wall_s": statistics.median(loops), "cpu_s": statistics.median(cpus)}


def describe(name: str, figures: dict) -> str:
    simulated, loop, ticks = figures["simulated_s"], figures["loop_wall_s"], figures["ticks"]
    return (f"{name}: {simulated:.3f} s simulated in {loop * 1e3:.1f} ms of loop wall time -> "
            f"{simulated / loop:.1f}x real time ({loop / ticks * 1e6:.0f} us per tick); "
            f"CPU {simulated / figures['cpu_s']:.1f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--surface", default="dry")
    args = parser.parse_args()
    figures = measure_sim(RunConfig(args.scenario, surface=args.surface), args.runs)
    print(describe(f"hil sim {args.scenario} ({args.surface}), median of {args.runs}", figures))
    print("  target: not slower than 22x real time (the previous figure)")


if __name__ == "__main__":
    main()
