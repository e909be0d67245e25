"""Benchmark: the ECU's compute per tick as a count of executed machine instructions (valgrind), not a time.

On a shared machine the times of ``bench_ecu_tick.py`` move by 10-50 % with the load; an instruction count
does not depend on the load, so a change to the ECU's code is compared before/after here, and its time on a
quiet machine with bench_ecu_tick (with a random string-hash seed the count moved by 1-2 %; it is fixed here).

The frames the ECU receives in one ``hil sim --quantize`` loop of the scenario are recorded, then replayed
into fresh ECU cores (``EcuCore.compute`` and its trace ``row()`` per tick, as the loop calls them). The
script runs itself twice under ``valgrind --tool=callgrind`` (instruction counting only, no cache model),
replaying once and twice; the difference of the two totals is one replay: the start-up, the recorded loop
and the cores' construction cancel. Needs valgrind on PATH; a few minutes (valgrind runs Python ~50x slower).
Prints figures; asserts nothing.

``--ecu-jit on``: the built-in law's step compiled with numba (hil.nodes.compiled_law); the run outside valgrind
compiles it into numba's cache first, the runs under valgrind load it (the load cancels like the construction).
All three compile for a generic x86-64 CPU (``NUMBA_CPU_NAME=generic``): numba keys its cache by the CPU, and
valgrind's emulated CPU is not the host's, so otherwise the first run under valgrind compiles and the second
loads, and the difference is meaningless. The host's own build may use wider instructions (fewer of them).

Run: python benchmarks/bench_ecu_instructions.py [--dbc fd|classical|FILE] [--key FILE] [--scenario emergency]
         [--ecu-jit off|on]
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile

from bench_ecu_tick import resolve_dbc
from callgrind import instructions
from ecu_replay import record_ecu_frames


def replay(config, replays: int) -> int:
    """Record the ECU's received frames in one loop, replay them ``replays`` times; the tick count."""
    from hil.run.sim import build_cores

    setup = config.load()
    recorded = record_ecu_frames(setup)
    fresh = [build_cores(setup, exact=False)[1] for _ in range(2)]   # both built in every run: they cancel
    for core in fresh[:replays]:
        compute, row = core.compute, core.row
        for tick, now_s, frames in recorded:
            compute(tick, now_s, frames)
            row()
    return len(recorded)


def main() -> None:
    from hil.run.config import RunConfig

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", default="fd", help="fd, classical or a DBC file (default: fd)")
    parser.add_argument("--key", default=None, metavar="FILE", help="SecOC key file (authenticated frames)")
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--ecu-jit", choices=("off", "on"), default="off",
                        help="the ECU's built-in law compiled with numba (default off: the scalar step)")
    parser.add_argument("--replays", type=int, default=None, help=argparse.SUPPRESS)   # the run under valgrind
    args = parser.parse_args()
    if args.ecu_jit == "on":
        os.environ["NUMBA_CPU_NAME"] = "generic"   # one cache entry inside and outside valgrind (before numba loads)
    dbc = resolve_dbc(args.dbc)
    config = RunConfig(args.scenario, dbc_file=str(dbc), quantize=True, key_file=args.key,
                       ecu_jit=args.ecu_jit == "on")
    if args.replays is not None:
        print(replay(config, args.replays))
        return
    if shutil.which("valgrind") is None:
        print("bench_ecu_instructions: needs valgrind on PATH (apt-get install valgrind)", file=sys.stderr)
        sys.exit(2)
    ticks = replay(config, 0)
    argv = (["--dbc", str(dbc), "--scenario", args.scenario, "--ecu-jit", args.ecu_jit]
            + (["--key", args.key] if args.key else []))
    with tempfile.TemporaryDirectory(prefix="bench_ecu_instructions-") as folder:
        once, twice = instructions(__file__, argv, 1, folder), instructions(__file__, argv, 2, folder)
    print(f"ECU compute + row per tick: {dbc.name}, SecOC {'on' if args.key else 'off'}, hil sim --quantize "
          f"{args.scenario} loop ({ticks} ticks), valgrind callgrind"
          + (", control step compiled (--ecu-jit on)" if config.ecu_jit else ""))
    print(f"  instructions per tick {(twice - once) / ticks:10.0f}   (one replay: {twice - once} of "
          f"{once} and {twice} in total)")


if __name__ == "__main__":
    main()
