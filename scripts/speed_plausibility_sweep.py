"""Genuine runs against the ECU's plausibility checks: prints, per scenario x road x disturbance, the
frames each check rejected (must be none) and how many vehicle-speed frames the speed-vs-wheels check
judged while both axles braked / both drove, and the speed-vs-slip check while both braked at a slip that
imposes a deceleration (hil/nodes/plausibility.py).

    python scripts/speed_plausibility_sweep.py [--scenarios us06,emergency,locked]
        [--surfaces dry,wet,snow,ice] [--disturbances 0,1000,-1000,4000]

Exits 1 if any genuine frame was rejected. Single-thread lockstep, noise on (seed 1); for the
default matrix on a loaded 2-core machine, 34 min measured (a run with a +1000 N m driving disturbance never stops: it
runs to the 60 s limit).
"""
from __future__ import annotations

import argparse
import itertools
import sys
import time

from hil.nodes.tick import run_ticks
from hil.run.config import RunConfig
from hil.run.sim import build_cores


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="us06,emergency,locked")
    parser.add_argument("--surfaces", default="dry,wet,snow,ice")
    parser.add_argument("--disturbances", default="0,1000,-1000,4000")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    rejected_any = 0
    print(f"{'scenario':10} {'road':5} {'dist [N m]':>10} {'ticks':>6} {'rejected':>9} {'braking':>8} {'driving':>8} "
          f"{'slip':>6}")
    for scenario, surface, disturbance in itertools.product(args.scenarios.split(","), args.surfaces.split(","),
                                                            [float(x) for x in args.disturbances.split(",")]):
        setup = RunConfig(scenario, surface=surface, disturbance_nm=disturbance).load()
        plant, ecu = build_cores(setup, exact=False)
        trace = run_ticks(plant, ecu)
        rejected = sum(ecu.plausibility.rejected.values())
        rejected_any += rejected
        checked = ecu.plausibility.checked
        print(f"{scenario:10} {surface:5} {disturbance:10.0f} {len(trace['time_s']):6d} {rejected:9d} "
              f"{checked['braking']:8d} {checked['driving']:8d} {checked['slip']:6d}"
              + (f"  {ecu.plausibility.rejected}" if rejected else ""), flush=True)
    print(f"genuine frames rejected: {rejected_any}; {time.perf_counter() - started:.0f} s")
    return 1 if rejected_any else 0


if __name__ == "__main__":
    sys.exit(main())
