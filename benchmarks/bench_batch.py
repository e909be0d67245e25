"""Benchmark: the batch kernels' throughput, a 20 000-stop Monte Carlo on dask, and the scalar `hil sim`.

Prints the issue's figures (not a test, nothing is asserted):

1. simulated vehicle-seconds per CPU-second (process CPU time, one core) of emergency stops on dry
   road with the slip noise on (each stop its own seed), for the scalar `hil sim` tick loop, the numpy
   batch kernel (``--vehicles`` at once) and the numba batch kernel (``--vehicles``, compiled code
   loaded before the clock starts), with the metrics (summarize) included as the sweep computes them;
2. the numba kernel's start-up: compile time with an empty cache, and the load time from numba's cache;
3. Monte Carlo: wall time of ``hil sweep`` over ``--stops`` emergency stops (dry, mu_scale drawn
   uniform in [0.9, 1.0], a seed each) on a LocalCluster of ``--workers`` processes, including the
   command's start-up, the cluster's and (``--cold``, the default) the kernel's compilation in every
   worker with an empty numba cache (skip with --stops 0);
4. scalar ``hil sim`` (emergency, dry): simulated seconds per wall second of the tick loop.

Run: python benchmarks/bench_batch.py [--vehicles N] [--stops N] [--workers N] [--chunk-size N] [--warm]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _setups(vehicles: int):
    from hil.run.config import RunConfig

    base = RunConfig("emergency", surface="dry").load()
    return [dataclasses.replace(base, settings=dataclasses.replace(base.settings, seed=k)) for k in range(vehicles)]


def batch_throughput(vehicles: int, kernel: str) -> tuple[float, float, float]:
    """(vehicle-seconds, CPU seconds, wall seconds) of one batch on ``kernel``."""
    from hil.run.batch import simulate_batch

    setups = _setups(vehicles)
    if kernel == "numba":
        simulate_batch(setups[:1], quantize=False, kernel="numba")   # compile / load before the clock
    wall, cpu = time.perf_counter(), time.process_time()
    results = simulate_batch(setups, quantize=False, kernel=kernel)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    return sum(r["simulated_s"] for r in results), cpu, wall


def scalar_throughput(stops: int) -> tuple[float, float]:
    """(vehicle-seconds, CPU seconds) of ``stops`` scalar `hil sim` runs (the tick core and summarize)."""
    from hil.run.sim import simulate

    simulated, cpu = 0.0, time.process_time()
    for setup in _setups(stops):
        simulated += simulate(setup.config, setup=setup).summary["duration_s"] + setup.settings.control_period_s
    return simulated, time.process_time() - cpu


def numba_breakdown(vehicles: int) -> dict:
    """Where the numba kernel's CPU time goes: the compiled tick loop, summarize() (the metrics, Python), the rest;
    and the floor under the loop: RK4 substeps per tick (the scalar model's own count) x 4 derivative evaluations."""
    import math

    from numba import njit

    import hil.run.batch as batch
    import hil.run.batch_jit as batch_jit
    from plant import jit_vehicle
    from plant.vehicle import VehicleModel

    setups = _setups(vehicles)
    batch.simulate_batch(setups[:1], quantize=False, kernel="numba")
    spent = {"summary": 0.0}
    original = batch_jit.vehicle_summary

    def timed(*args):
        started = time.process_time()
        try:
            return original(*args)
        finally:
            spent["summary"] += time.process_time() - started

    batch_jit.vehicle_summary = timed
    try:
        cpu = time.process_time()
        results = batch.simulate_batch(setups, quantize=False, kernel="numba")
        cpu = time.process_time() - cpu
    finally:
        batch_jit.vehicle_summary = original
    ticks = sum(round(r["simulated_s"] / setups[0].settings.control_period_s) for r in results)
    # substeps per tick of one stop (the kernel's are the scalar model's: counted on the scalar model)
    counts = []
    integrate = VehicleModel._integrate
    VehicleModel._integrate = lambda self, state, inputs, dt, count: counts.append(count) or integrate(
        self, state, inputs, dt, count)
    try:
        from hil.run.sim import simulate

        simulate(setups[0].config, setup=setups[0])
    finally:
        VehicleModel._integrate = integrate
    substeps = sum(counts) / len(counts)
    vehicle = setups[0].vehicle
    p = jit_vehicle.plant_constants(vehicle, vehicle.surface("dry"))

    @njit
    def evaluations(p, n):
        total = 0.0
        for i in range(n):
            v = 20.0 + i * 1e-7
            k = jit_vehicle.derivatives(p, v, v / 0.35 * 0.95, v / 0.35 * 0.95, -100.0, -100.0, 500.0, 500.0, 0.0,
                                        0.0, math.nan, math.nan)
            total += k[0] + k[1]
        return total

    evaluations(p, 10)
    started = time.process_time()
    evaluations(p, 1_000_000)
    derivative_ns = (time.process_time() - started) * 1e3
    loop_s = cpu - spent["summary"]
    return {"vehicles": vehicles, "cpu_s": cpu, "summary_s": spent["summary"], "loop_us_per_tick": loop_s / ticks * 1e6,
            "summary_ms_per_stop": spent["summary"] / vehicles * 1e3, "substeps_per_tick": substeps,
            "derivative_ns": derivative_ns, "ticks_per_stop": ticks / vehicles,
            "floor_rate": 1.0 / (4 * substeps * derivative_ns * 1e-9 / setups[0].settings.control_period_s)}


def numba_start_up() -> tuple[float, float]:
    """(compile s with an empty cache, load s from the cache): a fresh process's first batch of one stop."""
    code = ("import time; t = time.perf_counter()\n"
            "from hil.run.batch import Overrides, case_setup, simulate_batch\n"
            "from hil.run.config import RunConfig\n"
            "s = case_setup(RunConfig('emergency', surface='dry').load(), Overrides(initial_speed_mps=1.0))\n"
            "t = time.perf_counter(); simulate_batch([s], quantize=False, kernel='numba')\n"
            "simulate_batch([s], quantize=True, kernel='numba'); print(time.perf_counter() - t)\n")
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        times = [float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                      check=True).stdout.split()[-1]) for _ in range(2)]
    return times[0], times[1]


def monte_carlo(stops: int, workers: int, chunk_size: int, cold: bool) -> dict:
    spec = (f'scenario = "emergency"\n[grid]\nsurface = ["dry"]\n[monte_carlo]\ncases = {stops}\nseed = 1\n'
            'mu_scale = { uniform = [0.9, 1.0] }\n')
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "mc.toml"
        path.write_text(spec)
        env = dict(os.environ)
        if cold:
            env["NUMBA_CACHE_DIR"] = str(Path(folder) / "numba-cache")
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "hil", "sweep", str(path), "--out", str(Path(folder) / "out"),
                        "--workers", str(workers), "--chunk-size", str(chunk_size), "--quiet"], check=True,
                       stdout=subprocess.DEVNULL, env=env)
        wall = time.perf_counter() - started
        record = json.loads((Path(folder) / "out" / "sweep.json").read_text())
    return {"wall_s": wall, **{k: record[k] for k in ("cases", "cpu_s", "simulated_vehicle_s", "kernel")}}


def scalar_sim() -> tuple[float, float]:
    from hil.run.config import RunConfig
    from hil.run.sim import simulate

    result = simulate(RunConfig("emergency", surface="dry"))
    return result.summary["duration_s"], result.summary["loop_wall_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vehicles", type=int, default=1000, help="stops per batch for the kernels' figures")
    parser.add_argument("--scalar-stops", type=int, default=20, help="scalar `hil sim` stops for its figure")
    parser.add_argument("--stops", type=int, default=20000, help="Monte Carlo stops (0: skip)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--chunk-size", type=int, default=1000)
    parser.add_argument("--warm", action="store_true", help="Monte Carlo with numba's cache as it is (not emptied)")
    args = parser.parse_args()
    print(f"python {platform.python_version()}, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f}: figures under whatever load the machine has")
    simulated, cpu = scalar_throughput(args.scalar_stops)
    scalar_rate = simulated / cpu
    print(f"scalar hil sim, {args.scalar_stops} emergency stops (dry, noise on): {simulated:.0f} vehicle-s in "
          f"{cpu:.1f} s CPU: {scalar_rate:.0f} simulated vehicle-seconds per CPU-second")
    for kernel in ("numpy", "numba"):
        if kernel == "numba":
            try:
                import numba  # noqa: F401
            except ImportError:
                print("numba batch kernel: numba is not installed (pip install 'brake-hil[fast]')")
                continue
        simulated, cpu, wall = batch_throughput(args.vehicles, kernel)
        print(f"{kernel} batch kernel, {args.vehicles} emergency stops (dry, noise on), one core: {simulated:.0f} "
              f"vehicle-s in {cpu:.1f} s CPU ({wall:.1f} s wall): {simulated / cpu:.0f} simulated vehicle-seconds "
              f"per CPU-second ({simulated / cpu / scalar_rate:.0f}x scalar; target >= 10000)")
        if kernel == "numba":
            b = numba_breakdown(min(args.vehicles, 300))
            print(f"  where it goes ({b['vehicles']} stops, {b['ticks_per_stop']:.0f} ticks each): the compiled loop "
                  f"{b['loop_us_per_tick']:.2f} us per 2 ms tick; summarize() (the metrics, Python) "
                  f"{b['summary_ms_per_stop']:.2f} ms per stop ({b['summary_s'] / b['cpu_s']:.0%} of the CPU time). "
                  f"The loop's floor: {b['substeps_per_tick']:.2f} RK4 substeps per tick x 4 evaluations of Eq. 1-12 "
                  f"at {b['derivative_ns']:.0f} ns = {4 * b['substeps_per_tick'] * b['derivative_ns'] / 1e3:.2f} us "
                  f"per tick, i.e. at most {b['floor_rate']:.0f} vehicle-s per CPU-second for the integrator alone")
            compile_s, load_s = numba_start_up()
            print(f"numba start-up in a fresh process: {compile_s:.1f} s compiling (empty cache), "
                  f"{load_s:.1f} s loading from numba's cache")
    if args.stops:
        mc = monte_carlo(args.stops, args.workers, args.chunk_size, cold=not args.warm)
        print(f"Monte Carlo, {mc['cases']} stops on a LocalCluster of {args.workers} workers ({mc['kernel']} kernel, "
              f"{'cache as it was' if args.warm else 'empty numba cache: compiling included'}): {mc['wall_s']:.0f} s "
              f"wall including start-up (target <= 180 s), {mc['cpu_s']:.0f} s CPU, "
              f"{mc['simulated_vehicle_s'] / mc['cpu_s']:.0f} vehicle-s per CPU-second")
    duration, loop = scalar_sim()
    print(f"scalar hil sim (emergency, dry): {duration:.2f} s simulated in {loop:.2f} s: {duration / loop:.1f}x real time")


if __name__ == "__main__":
    main()
