"""Benchmark: the plant side and the loop of `hil sim` per tick as a count of executed machine instructions
(valgrind), not a time.

On a shared machine the times of ``bench_sim.py`` move by 10-50 % with the load; an instruction count does
not depend on the load, so a change to the plant's code (plant/, hil/nodes/plant_side.py, the tick loop and
its trace) is compared before/after here, and its time on a quiet machine with bench_sim (its second line).

As in bench_sim's second line, the ECU's answers of one `hil sim` loop of the scenario (its command frames
and trace columns of every tick) are recorded, then replayed into fresh plant cores through the tick loop
(:func:`hil.nodes.tick.run_ticks`: sense, receive, apply, row, advance, the trace's columns at the end): a
tick that costs the ECU nothing. The script runs itself twice under ``valgrind --tool=callgrind``
(instruction counting only, no cache model), replaying once and twice; the difference of the two totals is
one replay: the start-up, the recorded loop and the cores' construction cancel (the string-hash seed is
fixed: the dicts' layout, hence the count, is the same in every run). Needs valgrind on PATH; a few
minutes (valgrind runs Python ~50x slower). Prints figures; asserts nothing (it says whether the replay
reproduced the recorded run's trace).

Run: python benchmarks/bench_plant_instructions.py [--scenario emergency] [--surface dry] [--quantize]
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile

from callgrind import instructions


def replay(config, replays: int) -> tuple[int, bool]:
    """Record the ECU's answers in one loop, replay them into ``replays`` fresh plant cores; the tick
    count and whether every replay reproduced the recorded trace bit for bit."""
    from bench_sim import _Recorder, _Replay
    from hil.nodes.tick import run_ticks
    from hil.run.sim import build_cores

    setup = config.load()
    exact = not config.quantize
    plant, ecu = build_cores(setup, exact=exact)
    recorder = _Recorder(ecu)
    reference = run_ticks(plant, recorder)
    fresh = [build_cores(setup, exact=exact)[0] for _ in range(2)]   # both built in every run: they cancel
    same = True
    for core in fresh[:replays]:
        trace = run_ticks(core, _Replay(recorder))
        same = same and all(trace[name].tobytes() == reference[name].tobytes() for name in reference)
    return len(reference["time_s"]), same


def main() -> None:
    from hil.run.config import RunConfig

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--surface", default="dry")
    parser.add_argument("--quantize", action="store_true", help="the real DBC frames (hil sim --quantize)")
    parser.add_argument("--replays", type=int, default=None, help=argparse.SUPPRESS)   # the run under valgrind
    args = parser.parse_args()
    config = RunConfig(args.scenario, surface=args.surface, quantize=args.quantize)
    if args.replays is not None:
        ticks, same = replay(config, args.replays)
        print(ticks, same)
        return
    if shutil.which("valgrind") is None:
        print("bench_plant_instructions: needs valgrind on PATH (apt-get install valgrind)", file=sys.stderr)
        sys.exit(2)
    ticks, same = replay(config, 1)
    argv = ["--scenario", args.scenario, "--surface", args.surface] + (["--quantize"] if args.quantize else [])
    with tempfile.TemporaryDirectory(prefix="bench_plant_instructions-") as folder:
        once, twice = instructions(__file__, argv, 1, folder), instructions(__file__, argv, 2, folder)
    label = f"{args.scenario} ({args.surface}{', quantized' if args.quantize else ''})"
    replayed = "the ECU's answers replayed" + ("" if same else ", NOT reproducing the run")
    print(f"plant side and loop per tick: hil sim {label} loop ({ticks} ticks, {replayed}), valgrind callgrind")
    print(f"  instructions per tick {(twice - once) / ticks:10.0f}   (one replay: {twice - once} of "
          f"{once} and {twice} in total)")


if __name__ == "__main__":
    main()
