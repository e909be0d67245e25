"""Benchmark: what staggering the plant's slow frames would save the ECU's tick (an experiment, not the rig's schedule).

Every sensor message of the DBC is sent at phase 0 of its cycle (``hil.nodes.plant_side.SensorFramer``), so on the
FD profile the pedals (10 ms), the pack status (20 ms) and the pack limits (100 ms) arrive in the same tick beside the
fast frame, and the ECU's status frame of that tick goes with them: those ~5 % of ticks carry the p99. This script runs
the ECU's compute in one process (``hil sim --quantize``'s loop, as ``bench_ecu_tick.py``) with the rig's phases and
with ``--offset MESSAGE=TICKS`` phases, alternating runs, and prints the p99 of each run and, per kind of tick (the
frames it received and sent), the share of ticks and their p50 / p90. Staggering changes the bus schedule, so the
ECU sees the slow inputs on other ticks and the results differ in their last digits: this measures the tick only.

``--sleep-us N`` idles N us after each tick as a realtime node does (default 900: a 1 ms tick's idle), and
``--idle-poll`` keeps the CPUs from halting meanwhile (``hil run --idle-poll``). Prints figures; asserts nothing.

Run: python benchmarks/bench_frame_phases.py [--dbc fd|classical|FILE] [--offset BMS_PackStatus=3 ...]
         [--pairs 6] [--runs 2] [--sleep-us 900] [--idle-poll] [--ecu-jit on|off]
"""
from __future__ import annotations

import argparse
import os
import statistics
from collections import defaultdict

import numpy as np

from bench_ecu_tick import TotalTimer, resolve_dbc
from hil.nodes.plant_side import SensorFramer
from hil.nodes.tick import run_ticks
from hil.run.config import RunConfig
from hil.run.sim import build_cores

SKIP_TICKS = 50   # the start (every input arriving for the first time) is no steady tick


class KindTimer(TotalTimer):
    """bench_ecu_tick's timer of the ECU's compute (wall and thread CPU, the idle after each tick), with the IDs
    each tick received and sent (the tick's kind)."""

    def __init__(self, ecu, sleep_s: float):
        super().__init__(ecu)
        self.sleep_s = sleep_s
        self.kinds: list[tuple[tuple[int, ...], tuple[int, ...]]] = []

    def compute(self, tick, now_s, frames):
        out = super().compute(tick, now_s, frames)
        self.kinds.append((tuple(sorted(f[0] for f in frames)), tuple(sorted(f[0] for f in out))))
        return out

    @property
    def ticks(self) -> list[tuple[tuple[int, ...], tuple[int, ...], float]]:
        """Per tick: the IDs received, the IDs sent, the compute's wall time [us]."""
        return [(received, sent, wall_us) for (received, sent), wall_us in zip(self.kinds, self.wall_us)]


def one_run(setup, offsets: dict[str, int], sleep_s: float) -> list:
    plant, ecu = build_cores(setup, exact=False)
    if offsets:
        plant._framer = SensorFramer(plant.schedule, plant.codec, offsets)
    timer = KindTimer(ecu, sleep_s)
    run_ticks(plant, timer)
    return timer.ticks[SKIP_TICKS:]


def parse_offset(text: str) -> tuple[str, int]:
    name, _, ticks = text.partition("=")
    try:
        return name, int(ticks)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--offset {text!r}: expected MESSAGE=TICKS") from None


def report(label: str, runs: list[list], names: dict[int, str]) -> None:
    p99s = [float(np.percentile([t[2] for t in ticks], 99)) for ticks in runs]
    print(f"{label}: p99 per run {' '.join(f'{p:.1f}' for p in p99s)} us, median {statistics.median(p99s):.1f}")
    kinds = defaultdict(list)
    for ticks in runs:
        for received, sent, spent_us in ticks:
            kinds[(received, sent)].append(spent_us)
    total = sum(len(v) for v in kinds.values())
    for (received, sent), values in sorted(kinds.items(), key=lambda kv: -float(np.median(kv[1]))):
        print(f"  {100 * len(values) / total:6.2f} % of ticks  p50 {np.median(values):6.1f}  p90 "
              f"{np.percentile(values, 90):6.1f} us  in: {'+'.join(names[i] for i in received)}  "
              f"out: {'+'.join(names[i] for i in sent)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", default="fd", help="fd, classical or a DBC file (default: fd)")
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--offset", type=parse_offset, action="append", default=None, metavar="MESSAGE=TICKS",
                        help="a sensor message's phase in ticks (repeatable; default BMS_PackStatus=3, "
                             "BMS_Limits=7: the pack's frames off the pedals' and the status frame's tick)")
    parser.add_argument("--pairs", type=int, default=6, help="alternations of the two schedules (default 6)")
    parser.add_argument("--runs", type=int, default=2, help="runs of each schedule per alternation (default 2)")
    parser.add_argument("--sleep-us", type=float, default=900.0)
    parser.add_argument("--idle-poll", action="store_true", help="a SCHED_IDLE busy loop on every CPU meanwhile")
    parser.add_argument("--ecu-jit", choices=("off", "on"), default="on")
    args = parser.parse_args()
    offsets = dict(args.offset or [("BMS_PackStatus", 3), ("BMS_Limits", 7)])
    dbc = resolve_dbc(args.dbc)
    setup = RunConfig(args.scenario, dbc_file=str(dbc), quantize=True, ecu_jit=args.ecu_jit == "on").load()
    names = {message.frame_id: message.name for message in setup.db.messages}
    pollers = None
    if args.idle_poll:
        from hil.run.idlepoll import IdlePollers

        pollers = IdlePollers(os.sched_getaffinity(0))
    try:
        base, staggered = [], []
        for _ in range(args.pairs):
            base += [one_run(setup, {}, args.sleep_us * 1e-6) for _ in range(args.runs)]
            staggered += [one_run(setup, offsets, args.sleep_us * 1e-6) for _ in range(args.runs)]
    finally:
        if pollers is not None:
            pollers.stop()
    print(f"ECU compute per tick [us], {dbc.name}, {args.scenario}, in process, {args.sleep_us:g} us idle per tick"
          + (", CPUs polled" if args.idle_poll else "") + f", {args.pairs} x {args.runs} runs of each schedule")
    report("every frame at phase 0 (the rig)", base, names)
    report(f"staggered ({', '.join(f'{k}={v}' for k, v in offsets.items())})", staggered, names)


if __name__ == "__main__":
    main()
