"""Soak: memory and disk of a long run. Prints the RSS of every process at 10 % and at the end of the
run, the growth per simulated hour, and the run folder's size per simulated hour per file.

    python3 benchmarks/bench_soak.py                      # us06-full --repeat 6, single-thread lockstep (1 h)
    python3 benchmarks/bench_soak.py --repeat 1 --realtime --netns    # 10 min realtime, 2 processes, udp_multicast

The run is ``hil run us06-full`` as a subprocess; every 0.5 s of wall time this script reads
VmRSS from /proc of the runner and of each of its child processes (the ECU and plant nodes of a
two-process run) and the simulated time reached (the last row of the streamed trace.csv, or the
plant's progress in its node trace). "At 10 %" is the first sample at or past 10 % of the
simulated duration; "at the end" the last sample before the processes exit. Growth per simulated
hour = (RSS at the end − RSS at 10 %) / (simulated time between them) × 3600 s; the loop's own growth
(10 % → 90 %, inside the tick loop) is printed beside it, since the end includes the run's wrap-up
(the merge and the summary), a fixed cost that a per-hour rate of a short run would inflate.
Targets (the issue's): a 1-hour lockstep run grows ≤ 5 MB per process, and so does a 10-minute
realtime two-process run: the growth from 10 % to the end, over the run as measured.
``--netns`` creates a network namespace with only loopback for udp_multicast and deletes it after
(root). Exit status 1 when a target is missed (``--check``).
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

TARGET_MB = 5.0
PAGE_KB = os.sysconf("SC_PAGE_SIZE") // 1024


def rss_kb(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/statm") as handle:
            return int(handle.read().split()[1]) * PAGE_KB
    except (OSError, ValueError, IndexError):
        return None


def children(pid: int) -> list[int]:
    found = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as handle:
                found += [int(child) for child in handle.read().split()]
    except OSError:
        pass
    return found


def process_name(pid: int) -> str:
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return str(pid)
    words = [word.decode(errors="replace") for word in argv if word]
    for kind in ("ecu", "plant", "run"):
        if kind in words:
            return "runner (hil run)" if kind == "run" else f"{kind} node"
    return words[-1] if words else str(pid)


def last_time_s(path: Path, column: str = "time_s") -> float | None:
    """The ``column`` value of the last complete row of a CSV being written."""
    try:
        with open(path, "rb") as handle:
            header = handle.readline().decode().strip().split(",")
            handle.seek(0, os.SEEK_END)
            size = handle.tell()
            handle.seek(max(0, size - 8192))
            lines = handle.read().decode(errors="replace").split("\n")
    except OSError:
        return None
    if column not in header:
        return None
    for line in reversed(lines[:-1]):
        cells = line.split(",")
        if len(cells) == len(header):
            try:
                return float(cells[header.index(column)])
            except ValueError:
                continue
    return None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=6, help="US06 cycles of 600 s (default 6: one hour)")
    parser.add_argument("--scenario", choices=("us06-full", "us06"), default="us06-full",
                        help="us06-full (600 s per cycle, default) or the 35 s US06 leg (a quick look; --repeat ignored)")
    parser.add_argument("--realtime", action="store_true", help="realtime two processes (needs --netns here)")
    parser.add_argument("--netns", action="store_true", help="udp_multicast in a fresh network namespace (root)")
    parser.add_argument("--trace-decimate", type=int, default=10, metavar="K", help="trace.csv every K-th tick")
    parser.add_argument("--bus-log", default=None, choices=("log", "gz", "none"), help="the run's --bus-log: log, gz or none")
    parser.add_argument("--out", default=None, help="run folder (default: a temporary one, removed)")
    parser.add_argument("--check", action="store_true",
                        help="exit 1 when a process grows more than 5 MB over the run (10 %% -> end)")
    args = parser.parse_args()
    # SIGTERM (a CI that stops) unwinds like Ctrl-C, so the run below is stopped with this process
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    if args.realtime and not args.netns:
        parser.error("--realtime runs two processes on udp_multicast: add --netns (this machine has no vcan0)")

    temporary = None if args.out else tempfile.TemporaryDirectory(prefix="bench-soak-")
    out = Path(args.out) if args.out else Path(temporary.name) / "run"
    leg = args.scenario == "us06"
    # --trace-format csv: this script reads the simulated time reached from the last line of the growing
    # trace (a .gz stream has no readable tail); the gz writer's memory is fixed by construction (zlib's
    # window) and tests/hil/run/test_trace_format.py holds the streamed gz writer to a fixed peak
    command = [sys.executable, "-m", "hil", "run", args.scenario, *([] if leg else ["--repeat", str(args.repeat)]),
               "--trace-decimate", str(args.trace_decimate), "--trace-format", "csv",
               "--out", str(out), "--force", "--no-report", "--quiet"]
    if args.bus_log:
        command += ["--bus-log", args.bus_log]
    namespace = None
    if args.netns:
        namespace = f"hil-soak-{uuid.uuid4().hex[:8]}"
        subprocess.run(["ip", "netns", "add", namespace], check=True)
        subprocess.run(["ip", "netns", "exec", namespace, "ip", "link", "set", "lo", "up"], check=True)
        subprocess.run(["ip", "netns", "exec", namespace, "ip", "route", "add", "224.0.0.0/4", "dev", "lo"], check=True)
        command = ["ip", "netns", "exec", namespace] + command + ["--bus", "udp_multicast",
                                                                  "--clock", "realtime" if args.realtime else "lockstep"]
    else:
        command += ["--bus", "virtual", "--clock", "lockstep"]
    duration_s = 35.0 if leg else 600.0 * args.repeat
    samples: dict[int, list[tuple[float, float, int]]] = {}   # pid -> (wall_s, sim_s, rss_kb)
    names: dict[int, str] = {}
    started = time.monotonic()
    reached_s = None
    process = None
    try:
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL)
        root = process.pid
        while process.poll() is None:
            time.sleep(0.5)
            # the plant's own trace first (two processes: the runner writes trace.csv only when merging)
            sim_s = last_time_s(out / "plant_trace.csv")
            if sim_s is None:
                sim_s = last_time_s(out / "trace.csv")
            if sim_s is None:
                continue
            reached_s = sim_s = sim_s if reached_s is None else max(reached_s, sim_s)
            pids = [root] + children(root)
            if namespace:   # `ip netns exec` execs the runner itself; its children are the nodes
                pids += [grandchild for child in children(root) for grandchild in children(child)]
            for pid in dict.fromkeys(pids):
                kb = rss_kb(pid)
                if not kb:   # gone, or a zombie that has released its memory
                    continue
                names.setdefault(pid, process_name(pid))
                samples.setdefault(pid, []).append((time.monotonic() - started, sim_s, kb))
        code = process.wait()
        wall_s = time.monotonic() - started
    finally:
        if process is not None and process.poll() is None:   # interrupted: the run goes with this process
            process.send_signal(signal.SIGINT)   # hil run flushes its logs and stops its nodes on SIGINT
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        if namespace:
            subprocess.run(["ip", "netns", "delete", namespace], check=False)
    if code != 0:
        print(f"hil run exited {code}", file=sys.stderr)
        return 2
    summary = json.loads((out / "summary.json").read_text())
    simulated_s = float(summary["duration_s"])
    mode = ("realtime, two processes on udp_multicast in a network namespace" if args.realtime else
            "lockstep, two processes on udp_multicast in a network namespace" if args.netns else
            "single-thread lockstep on python-can's virtual bus")
    print(f"hil run {args.scenario}{'' if leg else f' --repeat {args.repeat}'} ({mode}), --trace-decimate {args.trace_decimate}"
          + (f", --bus-log {args.bus_log}" if args.bus_log else "")
          + f": {simulated_s:.0f} s simulated in {wall_s:.0f} s of wall time "
            f"({simulated_s / wall_s:.2f}x real time; measured on a shared, loaded 2-core VM)")
    worst = -float("inf")
    print(f"  {'process':18s} {'RSS at 10 %':>12s} {'at 90 %':>9s} {'RSS at end':>11s} {'loop':>9s} {'growth':>9s} "
          f"{'per sim. hour':>14s}   (loop: 10 % -> 90 %, inside the tick loop; growth: 10 % -> end, with the "
          "run's wrap-up)")
    for pid, rows in samples.items():
        if names[pid].startswith("ip") or len(rows) < 2:
            continue
        at_10 = next((row for row in rows if row[1] >= 0.1 * duration_s), rows[0])
        at_90 = next((row for row in rows if row[1] >= 0.9 * duration_s), rows[-1])
        end = rows[-1]
        span_s = end[1] - at_10[1]
        growth_mb = (end[2] - at_10[2]) / 1024.0
        per_hour = growth_mb / span_s * 3600.0 if span_s > 0 else float("nan")
        loop_mb = (at_90[2] - at_10[2]) / 1024.0
        worst = max(worst, growth_mb)
        print(f"  {names[pid]:18s} {at_10[2] / 1024:9.1f} MB {at_90[2] / 1024:6.1f} MB {end[2] / 1024:8.1f} MB "
              f"{loop_mb:+7.2f} MB {growth_mb:+7.2f} MB {per_hour:+9.2f} MB/h   (10 % at t = {at_10[1]:.0f} s, "
              f"end sample at t = {end[1]:.0f} s)")
    measured = worst > -float("inf")
    if measured:
        print(f"  target: each process grows <= {TARGET_MB:g} MB over this {simulated_s / 60:.0f}-minute run: "
              f"{'met' if worst <= TARGET_MB else 'MISSED'} (worst {worst:+.2f} MB)")
    else:
        print("  no process was sampled twice: the run was too short to measure", file=sys.stderr)
    hours = simulated_s / 3600.0
    total = 0
    print(f"  run folder per simulated hour ({out}):")
    for path in sorted(out.iterdir()):
        if path.is_file():
            size = path.stat().st_size
            total += size
            print(f"    {path.name:24s} {size / 1e6 / hours:9.1f} MB/h")
    print(f"    {'total':24s} {total / 1e6 / hours:9.1f} MB/h")
    if temporary is not None:
        temporary.cleanup()
    if not measured:
        return 2
    return 1 if args.check and worst > TARGET_MB else 0


if __name__ == "__main__":
    sys.exit(main())
