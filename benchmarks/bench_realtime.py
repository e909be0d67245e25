"""Benchmark: realtime `hil run emergency` across two OS processes at the default control period.

Targets: cycle jitter p99 <= 20 % of the period, < 0.1 % deadline misses, ECU compute per tick
(decode + control + encode) p99 <= 100 us. Uses vcan0 when it is up, else udp_multicast inside a
throw-away network namespace (root; lo only, hop limit 0). Prints figures; asserts nothing.
Run: python benchmarks/bench_realtime.py [--scenario emergency] [--time-scale K] [--dbc FILE] [--key FILE]
         [--ecu-jit on] [--rt-priority N] [--idle-poll [ecu|all]]
(the FD profile at 1 ms: --dbc dbc/brake_hil_fd.dbc; with --key its frames are authenticated; --ecu-jit on: the
ECU's control step compiled with numba, compiled or loaded from numba's cache before the ECU's loop starts)
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

from hil.nodes.streamstats import StreamStats
from hil.analysis.conditions import interpreter_label, steal_label

from hil.wire.bus import vcan_state


def options(description: str = __doc__.splitlines()[0]) -> argparse.ArgumentParser:
    """The run's options (also bench_interpreter's)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--time-scale", default="1.0")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="N",
                        help="hil run --rt-priority N: the two node processes at SCHED_FIFO N, memory locked (the "
                             "runner and its logger stay SCHED_OTHER; root)")
    parser.add_argument("--idle-poll", nargs="?", const="ecu", choices=("ecu", "all"), default=None,
                        help="hil run --idle-poll [ecu|all]: the ECU's CPU (pinned) or every CPU never halts")
    parser.add_argument("--dbc", default=None, metavar="FILE", help="the DBC (profile) to run (default: classical)")
    parser.add_argument("--key", default=None, metavar="FILE", help="SecOC key file (an authenticated profile)")
    parser.add_argument("--ecu-jit", choices=("off", "on"), default=None,
                        help="the ECU's built-in law compiled with numba (hil run --ecu-jit; default off)")
    return parser


def main() -> None:
    args = options().parse_args()
    summary, ecu, plant, out = run_once(args)
    report(args, summary, ecu, plant, out)


def run_once(args, python: str = sys.executable):
    """One realtime run of ``args`` with both nodes on ``python`` (the runner starts them on its own interpreter):
    (summary, ECU stats, plant stats, run folder); the host's steal is the summary's ``host_steal``."""
    out = Path(tempfile.mkdtemp(prefix="bench-rt-"))
    command = [python, "-m", "hil", "run", args.scenario, "--clock", "realtime", "--time-scale",
               args.time_scale, "--out", str(out), "--no-report", "--quiet"]
    for option, value in (("--dbc", args.dbc), ("--key", args.key)):
        if value is not None:
            command += [option, str(Path(value).resolve())]
    if args.ecu_jit is not None:
        command += ["--ecu-jit", args.ecu_jit]
    if args.rt_priority:
        command += ["--rt-priority", str(args.rt_priority)]
    if args.idle_poll:
        command += ["--idle-poll", args.idle_poll]
    namespace = None
    if vcan_state("vcan0") == "up":
        command += ["--bus", "socketcan:vcan0"]
    else:
        namespace = f"bench-{uuid.uuid4().hex[:8]}"
        subprocess.run(["ip", "netns", "add", namespace], check=True)
        subprocess.run(["ip", "netns", "exec", namespace, "ip", "link", "set", "lo", "up"], check=True)
        subprocess.run(["ip", "netns", "exec", namespace, "ip", "route", "add", "224.0.0.0/4", "dev", "lo"], check=True)
        command = ["ip", "netns", "exec", namespace] + command + ["--bus", "udp_multicast"]
    try:
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL, cwd=tempfile.gettempdir())
    finally:
        if namespace:
            subprocess.run(["ip", "netns", "delete", namespace], check=False)
    summary = json.loads((out / "summary.json").read_text())
    ecu = json.loads((out / "ecu_stats.json").read_text())
    plant = json.loads((out / "plant_stats.json").read_text())
    return summary, ecu, plant, out


def report(args, summary, ecu, plant, out) -> None:
    """Print one run's figures."""
    period_us = summary["control_period_s"] * 1e6 / summary["time_scale"]
    compute = StreamStats.from_dict(ecu["compute_us"])    # fixed-size summaries (hil/nodes/streamstats.py)
    scheduling = (f"nodes at SCHED_FIFO {args.rt_priority}, memory locked "
                  f"{'yes' if summary['scheduling']['ecu'].get('memory_locked') else 'no'}"
                  if args.rt_priority else "SCHED_OTHER") + (f", idle poll {args.idle_poll}" if args.idle_poll else "")
    print(f"realtime hil run {args.scenario} on {summary['bus']}, period {period_us:.0f} us wall "
          f"(time scale {summary['time_scale']:g}, {scheduling}), {compute.count} ECU ticks, DBC {summary['dbc']}, "
          f"SecOC {summary.get('secoc') or 'none'} (percentiles within {compute.relative_error * 100:g} %)")
    for name, stats in (("ECU", ecu), ("plant", plant)):
        lateness = StreamStats.from_dict(stats["lateness_abs_us"])
        ticks = lateness.count
        print(f"  {name:5s} cycle jitter p50 {lateness.percentile(50):7.1f} us  p99 {lateness.percentile(99):7.1f} us "
              f"({lateness.percentile(99) / period_us * 100:.1f} % of the period; target <= 20 %, FD <= 15 %)  "
              f"deadline misses {stats['deadline_misses']} of {ticks} ({stats['deadline_misses'] / max(ticks, 1) * 100:.3f} %;"
              f" target < 0.1 %)")
    cpu = StreamStats.from_dict(ecu["compute_cpu_us"])
    print(f"  ECU compute per tick (decode + control + encode), wall: p50 {compute.percentile(50):.1f} us  "
          f"p99 {compute.percentile(99):.1f} us  max {compute.max:.1f} us (target p99 <= 100 us)")
    print(f"  the same in the ECU thread's CPU time (no preemption): p50 {cpu.percentile(50):.1f} us  "
          f"p99 {cpu.percentile(99):.1f} us")
    for name, stats in (("ECU", ecu), ("plant", plant)):
        collected = stats["gc"]
        print(f"  {name:5s} garbage collections ({collected['policy']}): gen0/1/2 "
              f"{'/'.join(map(str, collected['collections']))}, {collected['elsewhere']} inside a tick, "
              f"longest {collected['max_pause_us']:.0f} us")
    if ecu.get("compiled_step_ready_s") is not None:
        print(f"  ECU control step compiled (--ecu-jit on): ready {ecu['compiled_step_ready_s']:.2f} s after the "
              "ECU started building (compile, or numba cache load; before its loop)")
    print(f"  ECU interpreter: {interpreter_label(ecu['interpreter'])} ({ecu['interpreter']['executable']})")
    steal = summary.get("host_steal")
    print(f"  host steal during the loop: {steal_label(steal) if steal else 'unknown'} (/proc/stat, in steps of "
          f"{1e3 / os.sysconf('SC_CLK_TCK'):.0f} ms: the time the hypervisor ran something else on this VM's CPUs)")
    print(f"  stopping distance {summary['stopping_distance_m']:.3f} m (ratio {summary['distance_ratio']:.4f}), "
          f"run folder {out}")


if __name__ == "__main__":
    main()
