"""Benchmark: the ECU tick with the scalar control step vs the compiled one (``--ecu-jit on``), side by side.

The frames the ECU receives in one ``hil sim --quantize`` loop of the scenario are recorded, then replayed
into two fresh ECU cores, the scalar and the compiled, alternating tick by tick (which goes first alternates
too), so both see the same load at the same moments: on a shared machine the comparison holds although the
absolute times move with the load. Each ``EcuCore.compute`` is timed in this thread's CPU time and in wall
time; the controller stage (the guarded control step) is timed alone in a second pass. Both cores' frames
are checked equal tick by tick (the compiled step's commands are the scalar's, bit for bit). Prints the compile
(or numba cache load) time and the figures; asserts nothing but that equality.

``--call-overhead``: instead, the compiled step's call alone (timeit, the best of 7), its constants passed as the
48-field named tuple (``jit_step.step_terms``) or as the float64 array the ECU passes (``jit_step.ecu_step``), and
the ECU's whole compiled law (``CompiledLaw.step``: measurements in, a ControllerOutput out) and the scalar step.

Run: python benchmarks/bench_ecu_jit.py [--dbc fd|classical|FILE] [--key FILE] [--scenario emergency]
         [--passes N] [--call-overhead]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from bench_ecu_tick import resolve_dbc
from ecu_replay import record_ecu_frames
from hil.run.config import RunConfig
from hil.run.sim import build_cores
from stage_timing import timed


def replay(setups, recorded, staged: bool):
    """Per core (scalar, compiled): the CPU and wall time of each compute [us] (``staged``: the controller stage's)."""
    cores = [build_cores(setup, exact=False)[1] for setup in setups]
    spent = [{"controller": 0.0} for _ in cores]
    if staged:
        for core, box in zip(cores, spent):
            core.guard.step = timed(core.guard.step, box, "controller")
    cpu = [[], []]
    wall = [[], []]
    for index, (tick, now_s, frames) in enumerate(recorded):
        order = (0, 1) if index % 2 == 0 else (1, 0)
        out = [None, None]
        for which in order:
            core = cores[which]
            spent[which]["controller"] = 0.0
            started_cpu, started = time.thread_time(), time.perf_counter()   # the CPU clock (a system call) first
            out[which] = core.compute(tick, now_s, frames)
            cpu_us = (time.thread_time() - started_cpu) * 1e6
            wall_us = (time.perf_counter() - started) * 1e6
            core.row()
            cpu[which].append(spent[which]["controller"] * 1e6 if staged else cpu_us)
            wall[which].append(wall_us)
        if out[0] != out[1]:
            raise SystemExit(f"bench_ecu_jit: tick {tick}: the compiled ECU's frames differ from the scalar's")
    return cores, cpu, wall


def call_overhead(setup) -> None:
    """The compiled step's call: named tuple vs array of constants, and the law around it [us per call]."""
    import timeit

    from controller import jit_step
    from controller.brake_controller import ControllerState, Measurements, Mode
    from controller.brake_controller import step as scalar_step

    law = build_cores(setup, exact=False)[1].controller   # CompiledLaw, compiled or loaded
    params = setup.controller
    state = ControllerState(Mode.SMC_BRAKING)
    named, array = jit_step.controller_constants(params), jit_step.constants_array(params)
    # full pedal: the reference saturates at lambda_opt (the emergency stop); part pedal: Eq. 6's inverse (bisection)
    for pedal, label in ((1.0, "full pedal (emergency stop)"), (0.3, "part pedal (bisection of Eq. 6's inverse)")):
        meas = Measurements(80.0, 78.0, 25.0, -5.0, 800.0, 790.0, pedal, 0.0, 0.7, 400.0, -10.0, 200.0, 300.0)
        arguments = (3.0, 80.0, 78.0, 25.0, pedal, 0.0, 800.0, 790.0, 400.0, 200.0, 300.0)
        jit_step.step_terms(named, *arguments)   # compiled for the named tuple (not cached with the ECU's entry)
        cases = (("step_terms(named tuple of 48, ...)", lambda: jit_step.step_terms(named, *arguments)),
                 ("ecu_step(float64 array, ...)", lambda: jit_step.ecu_step(array, *arguments)),
                 ("CompiledLaw.step(meas, state)", lambda: law.step(meas, state, params=params)),
                 ("scalar controller.brake_controller.step", lambda: scalar_step(meas, state, params)))
        print(f"  one slip-control tick, {label}, best of 7 timeit repeats [us per call]:")
        for name, call in cases:
            number = 2000
            print(f"    {name:42s} {min(timeit.repeat(call, number=number, repeat=7)) / number * 1e6:7.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", default="fd", help="fd, classical or a DBC file (default: fd)")
    parser.add_argument("--key", default=None, metavar="FILE", help="SecOC key file (authenticated frames)")
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--passes", type=int, default=3, help="replays of the recorded loop (default 3)")
    parser.add_argument("--call-overhead", action="store_true", help="time the compiled step's call alone")
    args = parser.parse_args()
    dbc = resolve_dbc(args.dbc)
    config = RunConfig(args.scenario, dbc_file=str(dbc), quantize=True, key_file=args.key)
    setups = (config.load(), config.replace(ecu_jit=True).load())
    started = time.perf_counter()
    first = build_cores(setups[1], exact=False)[1]
    print(f"ECU tick, scalar vs compiled control step: {dbc.name}, SecOC {'on' if args.key else 'off'}, "
          + ("the control step's call alone" if args.call_overhead else
             f"hil sim --quantize {args.scenario} loop, alternating tick by tick, {args.passes} passes [us]"))
    print(f"  compiled step ready in {first.compile_s:.2f} s (numba import + compile or cache load; the core built "
          f"in {time.perf_counter() - started:.2f} s)")
    if args.call_overhead:
        call_overhead(setups[1])
        return
    recorded = record_ecu_frames(setups[0])
    totals = [[], []]
    walls = [[], []]
    stages = [[], []]
    for _ in range(args.passes):
        _, cpu, wall = replay(setups, recorded, staged=False)
        for which in (0, 1):
            totals[which] += cpu[which]
            walls[which] += wall[which]
        _, cpu, _ = replay(setups, recorded, staged=True)
        for which in (0, 1):
            stages[which] += cpu[which]
    print(f"  {len(recorded)} ticks a pass; {'':24s} {'p50':>7s} {'p90':>7s} {'p99':>7s}")
    for label, values in (("compute, thread CPU", totals), ("compute, wall", walls),
                          ("controller stage, wall", stages)):
        for which, name in ((0, "scalar"), (1, "compiled")):
            p50, p90, p99 = np.percentile(values[which], (50, 90, 99))
            print(f"  {label + ', ' + name:44s} {p50:7.1f} {p90:7.1f} {p99:7.1f}")
    difference = np.array(totals[0]) - np.array(totals[1])
    print(f"  per tick, scalar - compiled (thread CPU): p50 {np.percentile(difference, 50):.1f} us, "
          f"mean {difference.mean():.1f} us")


if __name__ == "__main__":
    main()
