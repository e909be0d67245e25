"""Benchmark: one ECU tick (``EcuCore.compute``) of a profile, total and per stage.

Stages: receive (codec decode: length, SecOC verify if keyed, E2E CRC/counter, scaling; then the
supervisor's range and plausibility checks), freshness (every input's age), measurements (the
controller's input object from the latest frames), controller (the guarded control step: reference
Eq. 13-15, sliding mode Eq. 16-22, split Eq. 23-24, the DBC-range check), encode (the command frames
and the status frame in rotation, E2E and SecOC MAC if keyed), other (the rest of compute: safe-state
logic, fault flags). In-process, one thread, the tick core's run_ticks over the ``hil sim --quantize``
loop of the scenario; the ECU's compute is timed with time.perf_counter and time.thread_time.

The total is measured in separate runs WITHOUT the stage timers (they cost ~0.2 us each); the
per-stage figures come from runs with them (their sum exceeds the total by that overhead).
``--sleep-us N`` sleeps N us after every tick (the timed runs only), as a realtime node idles between its
ticks: the compute then starts with colder caches, nearer the realtime nodes' figure than the back-to-back
loop. "CPU, best run": the run with the lowest CPU p50 (on a shared machine, the least disturbed one).
Prints figures; asserts nothing.

``--idle-poll``: with ``--sleep-us``, the machine's CPUs polled meanwhile (hil.run.idlepoll, as `hil run --idle-poll`):
what a sleep costs the next tick when the CPU halts, against when it does not.

``--ecu-jit on``: the built-in law's step compiled with numba (hil.nodes.compiled_law); the compile (or numba
cache load) happens when the cores are built, outside the timed ticks, and its time is printed.

Run: python benchmarks/bench_ecu_tick.py [--dbc fd|classical|FILE] [--key FILE] [--scenario emergency] [--runs N]
         [--sleep-us N [--idle-poll]] [--ecu-jit off|on]
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from hil.nodes.tick import run_ticks
from hil.run.config import RunConfig
from hil.run.sim import build_cores
from hil.wire.dbc import default_dbc_path
from stage_timing import timed

PROFILES = {"classical": Path(default_dbc_path()), "fd": Path(default_dbc_path()).with_name("brake_hil_fd.dbc")}
STAGES = ("receive", "freshness", "measurements", "controller", "encode")


class StageTimer:
    """Wraps the bound methods the ECU calls per stage on the instances (not the classes) with a timer."""

    def __init__(self, ecu):
        self.ecu = ecu
        self.spent = dict.fromkeys(STAGES, 0.0)     # this tick's time per stage [s]
        self.ticks: list[dict[str, float]] = []     # per tick, per stage [us]
        self.totals: list[float] = []               # per tick, the whole compute [us]
        self._wrap(ecu.supervisor, "receive", "receive")
        self._wrap(ecu.supervisor, "stale_names", "freshness")
        self._wrap(ecu, "_measurements", "measurements")
        self._wrap(ecu.guard, "step", "controller")
        self._wrap(ecu.codec, "encode", "encode")

    def _wrap(self, owner, attribute: str, stage: str) -> None:
        setattr(owner, attribute, timed(getattr(owner, attribute), self.spent, stage))

    def compute(self, tick, now_s, frames):
        spent = self.spent
        for stage in STAGES:
            spent[stage] = 0.0
        started = time.perf_counter()
        out = self.ecu.compute(tick, now_s, frames)
        total = (time.perf_counter() - started) * 1e6
        self.totals.append(total)
        row = {stage: spent[stage] * 1e6 for stage in STAGES}
        row["other"] = total - sum(row.values())
        self.ticks.append(row)
        return out

    def row(self):
        return self.ecu.row()


class TotalTimer:
    """The ECU's compute timed as a whole (wall and this thread's CPU time), nothing else wrapped."""

    sleep_s = 0.0     # idle after each tick [s] (--sleep-us)

    def __init__(self, ecu):
        self.ecu = ecu
        self.wall_us: list[float] = []
        self.cpu_us: list[float] = []

    def compute(self, tick, now_s, frames):
        started_cpu, started = time.thread_time(), time.perf_counter()   # the CPU clock (a system call) first
        out = self.ecu.compute(tick, now_s, frames)
        self.cpu_us.append((time.thread_time() - started_cpu) * 1e6)
        self.wall_us.append((time.perf_counter() - started) * 1e6)
        if self.sleep_s:
            time.sleep(self.sleep_s)
        return out

    def row(self):
        return self.ecu.row()


def resolve_dbc(text: str) -> Path:
    return PROFILES.get(text, Path(text))


def run(config: RunConfig, timer_class):
    plant, ecu = build_cores(config.load(), exact=False)
    run.compile_s.append(ecu.compile_s)
    timer = timer_class(ecu)
    run_ticks(plant, timer)
    return timer


run.compile_s = []   # per run: the compiled step's compile or cache-load time [s] (None: scalar)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", default="fd", help="fd, classical or a DBC file (default: fd)")
    parser.add_argument("--key", default=None, metavar="FILE", help="SecOC key file (authenticated frames)")
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--sleep-us", type=float, default=0.0, help="idle after every timed tick [us] (default 0)")
    parser.add_argument("--idle-poll", action="store_true",
                        help="a SCHED_IDLE busy loop on every CPU during the runs (hil run --idle-poll)")
    parser.add_argument("--ecu-jit", choices=("off", "on"), default="off",
                        help="the ECU's built-in law compiled with numba (default off: the scalar step)")
    args = parser.parse_args()
    TotalTimer.sleep_s = args.sleep_us * 1e-6
    dbc = resolve_dbc(args.dbc)
    config = RunConfig(args.scenario, dbc_file=str(dbc), quantize=True, key_file=args.key,
                       ecu_jit=args.ecu_jit == "on")
    pollers = None
    if args.idle_poll:
        import os

        from hil.run.idlepoll import IdlePollers

        pollers = IdlePollers(os.sched_getaffinity(0))
    try:
        totals = [run(config, TotalTimer) for _ in range(args.runs)]
        staged = [run(config, StageTimer) for _ in range(args.runs)]
    finally:
        if pollers is not None:
            pollers.stop()

    def median_of(values_per_run, q):
        return statistics.median(float(np.percentile(values, q)) for values in values_per_run)

    ticks = len(totals[0].wall_us)
    print(f"ECU compute per tick: {dbc.name}, SecOC {'on' if args.key else 'off'}, hil sim --quantize "
          f"{args.scenario} loop ({ticks} ticks), median over {args.runs} runs [us]"
          + (f", total after {args.sleep_us:g} us idle per tick" if args.sleep_us else "")
          + (", CPUs polled when idle" if args.idle_poll else "")
          + (", control step compiled (--ecu-jit on)" if config.ecu_jit else ""))
    if config.ecu_jit:
        first, *later = run.compile_s
        print(f"  compiled step ready in {first:.2f} s in the first core (compile, or numba cache load), "
              f"then {max(later, default=0.0) * 1e3:.1f} ms at most per core")
    print(f"  {'':14s} {'mean':>7s} {'p50':>7s} {'p99':>7s} {'max':>8s}")
    for label, values in (("total wall", [t.wall_us for t in totals]), ("total CPU", [t.cpu_us for t in totals])):
        means = statistics.median(float(np.mean(v)) for v in values)
        print(f"  {label:14s} {means:7.1f} {median_of(values, 50):7.1f} {median_of(values, 99):7.1f} "
              f"{statistics.median(float(np.max(v)) for v in values):8.1f}")
    # on a shared machine the least disturbed run is the nearest to a quiet one: the run of the lowest CPU p50
    best = min((t.cpu_us for t in totals), key=lambda v: float(np.percentile(v, 50)))
    print(f"  {'CPU, best run':14s} {float(np.mean(best)):7.1f} {float(np.percentile(best, 50)):7.1f} "
          f"{float(np.percentile(best, 99)):7.1f} {float(np.max(best)):8.1f}")
    print("  per stage (timed runs):")
    for stage in STAGES + ("other",):
        values = [[row[stage] for row in s.ticks] for s in staged]
        means = statistics.median(float(np.mean(v)) for v in values)
        print(f"  {stage:14s} {means:7.1f} {median_of(values, 50):7.1f} {median_of(values, 99):7.1f} "
              f"{statistics.median(float(np.max(v)) for v in values):8.1f}")


if __name__ == "__main__":
    main()
