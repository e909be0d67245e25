"""Benchmark: how many times faster than real time `hil sim emergency` runs (target >= 20x).

Prints wall-clock and CPU-time figures (median of N runs); not a test, nothing is asserted.
Run: python benchmarks/bench_sim.py [--runs N] [--scenario emergency]
"""
from __future__ import annotations

import argparse
import statistics
import time

from controller.params import load_controller
from hil.wire.codec import load_dbc
from hil.nodes.plant_side import RunSettings
from hil.wire.signals import control_period_from_dbc
from hil.run.sim import run_closed_loop
from plant.params import load_vehicle
from plant.scenarios import get_scenario
from plant.sensors import SlipNoise


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--surface", default="dry")
    args = parser.parse_args()
    db = load_dbc()
    period = control_period_from_dbc(db)
    vehicle = load_vehicle()
    controller = load_controller(period, args.surface)
    settings = RunSettings(get_scenario(args.scenario), args.surface, controller.law, 1, 0.0, SlipNoise(), period)
    walls, cpus, simulated = [], [], 0.0
    for _ in range(args.runs):
        wall0, cpu0 = time.perf_counter(), time.process_time()
        result = run_closed_loop(vehicle, controller, settings, db)
        cpus.append(time.process_time() - cpu0)
        walls.append(time.perf_counter() - wall0)
        simulated = float(result.trace["time_s"][-1])
    wall, cpu = statistics.median(walls), statistics.median(cpus)
    print(f"hil sim {args.scenario} ({args.surface}): {simulated:.3f} s simulated, {len(result.trace['time_s'])} ticks "
          f"of {period * 1e3:g} ms")
    print(f"  wall {wall * 1e3:.1f} ms (median of {args.runs}) -> {simulated / wall:.1f}x real time")
    print(f"  cpu  {cpu * 1e3:.1f} ms -> {simulated / cpu:.1f}x real time; per tick {cpu / len(result.trace['time_s']) * 1e6:.1f} us")
    print("  target: >= 20x real time")


if __name__ == "__main__":
    main()
