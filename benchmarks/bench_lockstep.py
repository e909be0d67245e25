"""Benchmark: lockstep `hil run emergency` on python-can's virtual bus, times faster than real time
(target >= 10x). Both nodes and the logger run in this process, as `hil run` does on `virtual`.

Prints figures; asserts nothing. Run: python benchmarks/bench_lockstep.py [--runs N]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from hil.wire.bus import BusSpec
from hil.run.runner import RigOptions, run_in_process
from hil.run.runsetup import load_run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--scenario", default="emergency")
    args = parser.parse_args()
    namespace = argparse.Namespace(scenario=args.scenario, controller=None, surface="dry", seed=1, disturbance=0.0,
                                   no_noise=False, vehicle=str(Path("plant/vehicles/lyriq_awd.toml")),
                                   controller_config=str(Path("controller/brake_ecu.toml")), dbc=None)
    setup = load_run(namespace)
    walls, cpus, loops, simulated, ticks = [], [], [], 0.0, 0
    for index in range(args.runs):
        with tempfile.TemporaryDirectory() as folder:
            options = RigOptions(BusSpec("virtual", f"bench-{index}", "bench"), "lockstep", 1.0, Path(folder))
            wall0, cpu0 = time.perf_counter(), time.process_time()
            summary = run_in_process(setup, options)
            cpus.append(time.process_time() - cpu0)
            walls.append(time.perf_counter() - wall0)
            simulated = summary["duration_s"]
            loops.append(summary["loop_wall_s"])
            ticks = summary["frames"]["EBCM_MotorTorqueReq"]["sent"]
    wall, cpu = statistics.median(walls), statistics.median(cpus)
    print(f"lockstep hil run {args.scenario} on virtual: {simulated:.3f} s simulated, {ticks} ticks")
    print(f"  wall {wall:.3f} s (median of {args.runs}) -> {simulated / wall:.1f}x real time, "
          f"{wall / ticks * 1e6:.0f} us per tick (both nodes + logger, incl. run-folder writing)")
    loop = statistics.median(loops)
    print(f"  the lockstep loop alone (no start-up, no run-folder writing): {loop:.3f} s -> "
          f"{simulated / loop:.1f}x real time, {loop / ticks * 1e6:.0f} us per tick")
    print(f"  cpu  {cpu:.3f} s -> {simulated / cpu:.1f}x real time")
    print("  target: >= 10x real time")


if __name__ == "__main__":
    main()
