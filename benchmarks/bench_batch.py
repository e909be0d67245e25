"""Benchmark: the batch kernel's throughput, a 20 000-stop Monte Carlo on dask, and the scalar `hil sim`.

Prints three figures (not a test, nothing is asserted):

1. batch kernel: simulated vehicle-seconds per CPU-second (process CPU time) of one batch of
   ``--vehicles`` emergency stops on dry road with the slip noise on (each its own seed), one core;
2. Monte Carlo: wall time of ``hil sweep`` over ``--stops`` emergency stops (dry, mu_scale drawn
   uniform in [0.9, 1.0], a seed each) on a LocalCluster of ``--workers`` processes, including the
   command's start-up and the cluster's (skip with --stops 0);
3. scalar ``hil sim`` (emergency, dry): simulated seconds per wall second of the tick loop.

Run: python benchmarks/bench_batch.py [--vehicles N] [--stops N] [--workers N] [--chunk-size N]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def batch_throughput(vehicles: int) -> tuple[float, float, float]:
    """(vehicle-seconds, CPU seconds, wall seconds) of one batch."""
    import dataclasses

    from hil.run.batch import simulate_batch
    from hil.run.config import RunConfig

    base = RunConfig("emergency", surface="dry").load()
    setups = [dataclasses.replace(base, settings=dataclasses.replace(base.settings, seed=k)) for k in range(vehicles)]
    wall, cpu = time.perf_counter(), time.process_time()
    results = simulate_batch(setups, quantize=False)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    return sum(r["simulated_s"] for r in results), cpu, wall


def monte_carlo(stops: int, workers: int, chunk_size: int) -> dict:
    spec = (f'scenario = "emergency"\n[grid]\nsurface = ["dry"]\n[monte_carlo]\ncases = {stops}\nseed = 1\n'
            'mu_scale = { uniform = [0.9, 1.0] }\n')
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "mc.toml"
        path.write_text(spec)
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "hil", "sweep", str(path), "--out", str(Path(folder) / "out"),
                        "--workers", str(workers), "--chunk-size", str(chunk_size), "--quiet"], check=True,
                       stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - started
        record = json.loads((Path(folder) / "out" / "sweep.json").read_text())
    return {"wall_s": wall, **{k: record[k] for k in ("cases", "cpu_s", "simulated_vehicle_s")}}


def scalar_sim() -> tuple[float, float]:
    from hil.run.config import RunConfig
    from hil.run.sim import simulate

    result = simulate(RunConfig("emergency", surface="dry"))
    return result.summary["duration_s"], result.summary["loop_wall_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vehicles", type=int, default=2000)
    parser.add_argument("--stops", type=int, default=20000)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--chunk-size", type=int, default=1000)
    args = parser.parse_args()
    print(f"python {platform.python_version()}, {os.cpu_count()} cores; figures under whatever load the machine has")
    simulated, cpu, wall = batch_throughput(args.vehicles)
    print(f"batch kernel, {args.vehicles} emergency stops (dry, noise on), one core: {simulated:.0f} vehicle-s in "
          f"{cpu:.1f} s CPU ({wall:.1f} s wall): {simulated / cpu:.0f} simulated vehicle-seconds per CPU-second "
          "(target >= 10000)")
    if args.stops:
        mc = monte_carlo(args.stops, args.workers, args.chunk_size)
        print(f"Monte Carlo, {mc['cases']} stops on a LocalCluster of {args.workers} workers: {mc['wall_s']:.0f} s wall "
              f"including start-up (target <= 180 s), {mc['cpu_s']:.0f} s CPU, "
              f"{mc['simulated_vehicle_s'] / mc['cpu_s']:.0f} vehicle-s per CPU-second")
    duration, loop = scalar_sim()
    print(f"scalar hil sim (emergency, dry): {duration:.2f} s simulated in {loop:.2f} s: {duration / loop:.1f}x real time")


if __name__ == "__main__":
    main()
