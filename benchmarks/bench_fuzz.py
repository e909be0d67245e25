"""Benchmark: the fuzz target, >= 100 000 fuzzed frames (random IDs, the rig's own among them, random DLC,
random payloads) during the emergency stop, in lockstep and in realtime on udp_multicast.

Prints for each: fuzzed frames, ECU exits (the ECU left its loop before the plant's end of run), envelope
violations, the ECU's and the plant's ticks (and deadline misses, realtime), and the stop ratio, against
the targets 0 exits, 0 violations, every tick, stop <= 1.02 x ideal.

* lockstep: one single-thread run with the fault layer's fuzzer (``babble:*:40000/s`` of simulated time)
  and the campaign's envelope monitor (hil/run/campaign.py).
* realtime: `hil run emergency --bus udp_multicast --clock realtime` as two node processes inside a
  throw-away network namespace (root; lo only, hop limit 0), and a third process (benchmarks/fuzzer.py)
  fuzzing the bus at ``--rate`` frames per second of wall time from before the run starts until it ends;
  envelope violations from the plant's applied commands in trace.csv (campaign.trace_envelope_violations).

Run (root): python benchmarks/bench_fuzz.py [--rate 40000] [--time-scale 1.0] [--scenario S] [--surface S]
    [--rt-priority N] [--skip-lockstep] [--skip-realtime]

40 000 frames/s (the default, >= 100 000 frames within the 3 s emergency stop) is several times what a CAN bus
carries (1 Mbit/s classical: ~9 000 frames/s of 8 bytes, less the rig's own third); ``--scenario us06 --rate
5000`` puts >= 100 000 fuzzed frames into the 35 s US06 leg at a rate the bus could carry, and ``--surface ice
--rate 5000`` as many into the 26 s emergency stop on ice, which has a stop ratio.
Asserts nothing; exits 0. Figures measured on a loaded shared machine are "under load".
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def lockstep(surface: str) -> None:
    from hil.run.campaign import FUZZ_RATE_HZ, Case, run_case
    from hil.run.config import RunConfig

    started = time.perf_counter()
    spec = f"babble:*:{FUZZ_RATE_HZ:g}/s"
    row = run_case(Case("babble", "*", f"{FUZZ_RATE_HZ:g}/s", surface, 1, spec), RunConfig("emergency"))
    fuzzed = sum(row["_inserted"].values())
    _print("lockstep", fuzzed, row["ecu_exit"], row["envelope_violations"], row["_ecu_ticks"], row["_plant_ticks"],
           0, row["distance_ratio"], time.perf_counter() - started)


def realtime(rate: float, time_scale: str, scenario: str, surface: str, rt_priority: int = 0) -> None:
    from hil.run.campaign import trace_envelope_violations, trace_overcurrent_ticks
    from hil.run.config import RunConfig
    from hil.run.runlog import read_trace

    namespace = f"benchfuzz-{uuid.uuid4().hex[:8]}"
    out = Path(tempfile.mkdtemp(prefix="bench-fuzz-"))
    ip = lambda *words: subprocess.run(["ip", *words], check=True, capture_output=True)   # noqa: E731
    ip("netns", "add", namespace)
    try:
        ip("netns", "exec", namespace, "ip", "link", "set", "lo", "up")
        ip("netns", "exec", namespace, "ip", "route", "add", "224.0.0.0/4", "dev", "lo")
        inside = ["ip", "netns", "exec", namespace, sys.executable]
        fuzzer = subprocess.Popen([*inside, str(ROOT / "benchmarks" / "fuzzer.py"), "--bus", "udp_multicast",
                                   "--rate", repr(rate)], stdout=subprocess.PIPE, text=True)
        time.sleep(0.5)
        started = time.perf_counter()
        run = subprocess.run([*inside, "-m", "hil", "run", scenario, "--bus", "udp_multicast", "--clock",
                              "realtime", "--time-scale", time_scale, "--surface", surface, "--out", str(out),
                              "--no-report", "--quiet"] + (["--rt-priority", str(rt_priority)] if rt_priority else []),
                             capture_output=True, text=True, env=dict(os.environ))
        wall_s = time.perf_counter() - started
        fuzzer.send_signal(signal.SIGTERM)
        fuzzed = int((fuzzer.communicate(timeout=30)[0] or "0").split()[-1])
    finally:
        subprocess.run(["ip", "netns", "delete", namespace], capture_output=True)
    if run.returncode != 0:
        print(f"realtime: hil run exited {run.returncode}: {run.stderr.strip().splitlines()[-1:]}")
        _print("realtime", fuzzed, 1, None, None, None, None, None, wall_s)
        return
    summary = json.loads((out / "summary.json").read_text())
    ecu = json.loads((out / "ecu_stats.json").read_text())
    plant = json.loads((out / "plant_stats.json").read_text())
    trace, setup = read_trace(out / "trace.csv"), RunConfig(scenario, surface=surface).load()
    violations = trace_envelope_violations(trace, setup)
    exited = int(not str(summary.get("ecu_end") or "").startswith("plant's Stop"))
    _print("realtime", fuzzed, exited, sum(violations.values()), ecu.get("ticks"), plant.get("ticks"),
           summary.get("deadline_misses"), summary.get("distance_ratio"), wall_s,
           int(ecu.get("skipped_ticks") or 0) + int(plant.get("skipped_ticks") or 0))
    print(f"  battery over-current ticks {trace_overcurrent_ticks(trace, setup)} (the pack's true current past its "
          "BMS limits, any cause; not a target)")
    figures = lambda name: ecu.get(name) or {}   # noqa: E731
    print("  ECU per tick [us]: compute p50 {p50} p99 {p99}".format(**_rounded(figures("compute_us")))
          + ", CPU p50 {p50} p99 {p99}".format(**_rounded(figures("compute_cpu_us")))
          + "; bus read + acceptance filter p50 {p50} p99 {p99}".format(**_rounded(figures("drain_us"))))
    print(f"  (run folder {out}; ECU end: {summary.get('ecu_end')}; ECU unknown IDs "
          f"{ecu.get('receive', {}).get('unknown_ids')}; logger socket drops {summary.get('logger_socket_drops')})")


def _rounded(stats: dict) -> dict:
    return {key: "-" if stats.get(key) is None else f"{stats[key]:.0f}" for key in ("p50", "p99")}


def _print(mode, fuzzed, exits, violations, ecu_ticks, plant_ticks, misses, ratio, wall_s, skipped=0) -> None:
    """One line of figures. "Every tick": neither clock skipped a deadline (a tick more than one period late is
    skipped, hil/run/clock.py; each node's stats list where, ``skip_events``) and the ECU ticked at least as often
    as the plant. The ECU has a few ticks more, its hand-shakes': it ticks once its inputs are valid, before the
    plant sees its first commands, and after the plant's last tick until every input is stale (3 cycles), 5-6
    ticks in all. A deadline miss (a tick started > T/2 late, but run) is printed beside it."""
    every = (ecu_ticks is not None and plant_ticks is not None and ecu_ticks >= plant_ticks and skipped == 0)
    met = (fuzzed >= 100_000 and exits == 0 and violations == 0 and every and ratio is not None and ratio <= 1.02)
    share = "" if not misses or not plant_ticks else f" ({100.0 * misses / (ecu_ticks + plant_ticks):.3f} %)"
    print(f"{mode:9} fuzzed frames {fuzzed:7d} | ECU exits {exits} | envelope violations {violations} | "
          f"ticks ECU {ecu_ticks} plant {plant_ticks}, skipped {skipped}, deadline misses {misses}{share} | stop "
          f"{'-' if ratio is None else f'{ratio:.4f}'} x ideal | {wall_s:.1f} s wall | target {'met' if met else 'NOT met'}",
          flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=40000.0, help="realtime fuzz frames per second of wall time")
    parser.add_argument("--time-scale", default="1.0", help="the realtime run's time scale (1 = realtime)")
    parser.add_argument("--scenario", default="emergency",
                        help="the realtime run's scenario (us06: the 35 s leg, >= 100 000 frames at a rate a CAN bus "
                             "can carry, e.g. --rate 5000)")
    parser.add_argument("--surface", default="dry",
                        help="the road (ice: a 26 s emergency stop, >= 100 000 frames at --rate 5000, a rate a CAN "
                             "bus can carry, with a stop ratio)")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="N",
                        help="realtime: hil run --rt-priority N, the two node processes at SCHED_FIFO N (the fuzzer "
                             "and the logger stay SCHED_OTHER; default off)")
    parser.add_argument("--skip-lockstep", action="store_true")
    parser.add_argument("--skip-realtime", action="store_true")
    args = parser.parse_args()
    if not args.skip_lockstep:
        lockstep(args.surface)
    if not args.skip_realtime:
        realtime(args.rate, args.time_scale, args.scenario, args.surface, args.rt_priority)
    return 0


if __name__ == "__main__":
    sys.exit(main())
