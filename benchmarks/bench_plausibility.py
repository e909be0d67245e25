"""Benchmark: the ECU's input plausibility per received sensor frame (hil/nodes/plausibility.py).

Records the calls the ECU's receive supervisor makes in one single-thread lockstep run of the scenario
(frame, its message's last accepted frame, the latest accepted frames of the other sensor messages), then
replays them through a fresh ``InputPlausibility`` in a tight loop, so the figure is the check alone, without
the codec or a timer per call. The check is built as the ECU builds it (its sensors' noise included, so the
stuck checks run), and the script says whether a replay of the genuine stream gives the ECU's verdicts. Prints
ns per call (median over the runs) for the genuine stream and for the same stream with every 10th vehicle-speed
frame replaced by an implausible step (the rejected path, which also tries requalification), and with every 10th
wheel-speed frame's front wheel 20 rad/s off (beyond its rate bound: the substitution from its motor speed); and the
genuine stream's wheel-speed frames alone (on the FD profile the fast frame, one per tick). Asserts nothing.

``--instructions``: the executed instructions per call instead of the time (valgrind callgrind, as
bench_ecu_instructions.py: the script runs itself under valgrind replaying once and twice, and the difference is
one replay; the recording and the checks' construction cancel), a figure the machine's load does not change
(it still moves by 1.5-3 % from run to run of the same code: compare repeated runs).
Needs valgrind on PATH; a few minutes.

``--ecu-jit on``: the check as an ECU with ``--ecu-jit on`` runs it (hil.nodes.compiled_plausibility: the FD fast
frame's accepting path compiled with numba, the scalar check for the rest); on the classical profile the same as
off. Under valgrind numba compiles for a generic x86-64 CPU, as in bench_ecu_instructions.py.

Run: python benchmarks/bench_plausibility.py [--dbc classical|fd|FILE] [--scenario emergency] [--runs 7]
         [--instructions] [--ecu-jit off|on] [--stream genuine|wheels|speed|wheel]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from types import MappingProxyType

from hil.nodes.plausibility import InputPlausibility
from hil.nodes.tick import run_ticks
from hil.run.config import RunConfig
from hil.run.sim import build_cores
from hil.wire.codec import DecodedFrame


def record(setup):
    """The (frame, previous, latest frames by name) of every plausibility call of one genuine run, and the ECU's
    verdict on each."""
    plant, ecu = build_cores(setup, exact=False)
    calls, verdicts = [], []
    check = ecu.supervisor.plausible
    names = tuple(check._fields)

    def recording(frame, previous, latest_frame):
        calls.append((frame, previous, {name: latest_frame(name) for name in names}))
        verdicts.append(check(frame, previous, latest_frame))
        return verdicts[-1]

    ecu.supervisor.plausible = recording
    run_ticks(plant, ecu)
    return calls, verdicts


def replayed_verdicts(setup, calls, compiled: bool) -> list[bool]:
    """The verdicts of a fresh check on the recorded calls: the ECU's own if the replay reproduces the run."""
    check = fresh_check(setup, compiled)
    return [check(frame, previous, latest.get) for frame, previous, latest in calls]


def with_steps(calls, every: int = 10, suffix: str = "VehicleSpeed", step: float = 5.0):
    """The calls with every ``every``-th frame carrying a signal ending in ``suffix`` ``step`` off (5 m/s on the
    vehicle speed: an implausible step; 20 rad/s on the front wheel: beyond its rate bound)."""
    out, seen = [], 0
    for frame, previous, latest in calls:
        signal = next((s for s in frame.signals if s.endswith(suffix)), None)
        if signal is not None:
            seen += 1
            if seen % every == 0:
                signals = dict(frame.signals)
                signals[signal] += step
                frame = DecodedFrame(frame.name, frame.arbitration_id, MappingProxyType(signals), frame.counter,
                                     frame.time_s, frame.lost_frames, frame.out_of_range)
        out.append((frame, previous, latest))
    return out


def fresh_check(setup, compiled: bool):
    """The check the ECU of ``setup`` builds (its sensors' noise included, so the stuck checks run as in the ECU);
    ``compiled``: as an ECU with ``--ecu-jit on`` builds it (its fast frame's accepting path compiled)."""
    check = InputPlausibility.for_controller(setup.controller, setup.db)
    if not compiled:
        return check
    from hil.nodes.compiled_plausibility import compiled_plausibility

    return compiled_plausibility(check)


def replay_ns(setup, calls, runs: int, compiled: bool) -> float:
    per_call = []
    for _ in range(runs):
        check = fresh_check(setup, compiled)
        prepared = [(frame, previous, latest.get) for frame, previous, latest in calls]
        started = time.perf_counter_ns()
        for frame, previous, latest_frame in prepared:
            check(frame, previous, latest_frame)
        per_call.append((time.perf_counter_ns() - started) / len(prepared))
    return statistics.median(per_call)


def wheel_frames(calls):
    """The calls of the wheel-speed message alone (the FD fast frame: the compiled path's frames). On the classical
    profile the vehicle speed's own frames are left out too, so its speed-vs-wheels runs differ: a timing only."""
    name = next((frame.name for frame, _, _ in calls if any(s.endswith("WheelSpeedFront") for s in frame.signals)),
                None)
    return [call for call in calls if call[0].name == name]


STREAMS = {   # name: (label, the stream from the genuine calls)
    "genuine": ("genuine stream:                        ", lambda calls: calls),
    "wheels": ("the wheel-speed message's frames alone: ", wheel_frames),
    "speed": ("every 10th speed frame a 5 m/s step:   ", with_steps),
    "wheel": ("every 10th front wheel 20 rad/s off:   ",
              lambda calls: with_steps(calls, suffix="WheelSpeedFront", step=20.0)),
}


def replay_count(setup, calls, replays: int, compiled: bool) -> None:
    """The replay under valgrind: two fresh checks built in every run (they cancel), ``replays`` of them run."""
    prepared = [(frame, previous, latest.get) for frame, previous, latest in calls]
    for check in [fresh_check(setup, compiled) for _ in range(2)][:replays]:
        for frame, previous, latest_frame in prepared:
            check(frame, previous, latest_frame)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", default="classical")
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--instructions", action="store_true",
                        help="executed instructions per call (valgrind callgrind) instead of the time")
    parser.add_argument("--ecu-jit", choices=("off", "on"), default="off",
                        help="the check as an ECU with --ecu-jit on runs it (default off: the scalar check)")
    parser.add_argument("--replays", type=int, default=None, help=argparse.SUPPRESS)   # the run under valgrind
    parser.add_argument("--stream", choices=tuple(STREAMS), default=None,
                        help="only this stream (default: every one)")
    args = parser.parse_args(argv)
    compiled = args.ecu_jit == "on"
    if compiled and (args.instructions or args.replays is not None):
        import os

        os.environ["NUMBA_CPU_NAME"] = "generic"   # valgrind's CPU is not the host's (bench_ecu_instructions.py)
    setup = RunConfig(args.scenario, dbc_file=args.dbc).load()
    if compiled:
        fresh_check(setup, True)    # compile (or load from numba's cache) before any count
    streams = {name: entry for name, entry in STREAMS.items() if args.stream in (None, name)}
    calls, verdicts = record(setup)
    if args.replays is not None:
        replay_count(setup, STREAMS[args.stream][1](calls), args.replays, compiled)
        return 0
    if args.instructions:
        from callgrind import instructions

        print(f"input plausibility, {args.scenario}, {args.dbc}, --ecu-jit {args.ecu_jit}: {len(calls)} calls, "
              "valgrind callgrind")
        with tempfile.TemporaryDirectory(prefix="bench_plausibility-") as folder:
            for name, (label, stream) in streams.items():
                argv = ["--dbc", args.dbc, "--scenario", args.scenario, "--stream", name, "--ecu-jit", args.ecu_jit]
                once, twice = instructions(__file__, argv, 1, folder), instructions(__file__, argv, 2, folder)
                print(f"  {label}{(twice - once) / len(stream(calls)):7.0f} instructions per call", flush=True)
        return 0
    same = replayed_verdicts(setup, calls, compiled) == verdicts
    print(f"input plausibility, {args.scenario}, {args.dbc}, --ecu-jit {args.ecu_jit}: {len(calls)} calls "
          f"({verdicts.count(False)} refused), "
          f"median of {args.runs} replays; the replay {'reproduces' if same else 'does NOT reproduce'} the ECU's "
          "verdicts")
    for label, stream in streams.values():
        print(f"  {label}{replay_ns(setup, stream(calls), args.runs, compiled):7.0f} ns per call", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
