"""Benchmark: the ECU's compute per tick (decode + supervise + control + encode) on the FD profile, without and
with SecOC (AES-128-CMAC verify of every received authenticated frame, MAC of every sent one), and the cost of
one MAC. In-process, one thread, the tick core's run_ticks with the ECU's compute timed. Prints figures;
asserts nothing.

Run: python3 benchmarks/bench_secoc.py [--scenario emergency] [--runs N]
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
from hil.wire.dbc import default_dbc_path, load_dbc
from hil.wire.secoc import KEY_ENV, SecOC, SecocKey, secoc_profile

FD_DBC = Path(default_dbc_path()).with_name("brake_hil_fd.dbc")
BENCH_KEY = "000102030405060708090a0b0c0d0e0f"


class TimedEcu:
    """The ECU core with its compute timed (the tick core calls compute and row)."""

    def __init__(self, ecu):
        self.ecu = ecu
        self.compute_us: list[float] = []       # wall time [us]
        self.compute_cpu_us: list[float] = []   # this thread's CPU time [us]: what preemption does not inflate

    def compute(self, tick, now_s, frames):
        started_cpu, started = time.thread_time(), time.perf_counter()   # the CPU clock (a system call) first
        out = self.ecu.compute(tick, now_s, frames)
        self.compute_cpu_us.append((time.thread_time() - started_cpu) * 1e6)
        self.compute_us.append((time.perf_counter() - started) * 1e6)
        return out

    def row(self):
        return self.ecu.row()


def measure(config: RunConfig) -> tuple[np.ndarray, np.ndarray]:
    """(wall, CPU) compute time per tick [us] of one run."""
    setup = config.load()
    plant, ecu = build_cores(setup, exact=False)
    timed = TimedEcu(ecu)
    run_ticks(plant, timed)
    return np.array(timed.compute_us), np.array(timed.compute_cpu_us)


def main() -> None:
    import os
    import tempfile

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    os.environ.pop(KEY_ENV, None)
    with tempfile.TemporaryDirectory() as folder:
        key_file = Path(folder) / "bench.key"
        key_file.write_text(BENCH_KEY)
        configs = {"without SecOC": RunConfig(args.scenario, dbc_file=str(FD_DBC), quantize=True),
                   "with SecOC": RunConfig(args.scenario, dbc_file=str(FD_DBC), quantize=True, key_file=str(key_file))}
        figures = {}
        for label, config in configs.items():
            runs = [measure(config) for _ in range(args.runs)]
            figures[label] = {f"{kind}{q}": statistics.median(float(np.percentile(r[index], q)) for r in runs)
                              for index, kind in ((0, "wall"), (1, "cpu")) for q in (50, 99)}
            figures[label]["ticks"] = len(runs[0][0])
    print(f"ECU compute per tick, FD profile (1 ms), hil sim --quantize {args.scenario} loop, median of {args.runs} runs:")
    for label, figure in figures.items():
        print(f"  {label:14s} wall p50 {figure['wall50']:6.1f} us  p99 {figure['wall99']:8.1f} us;  thread CPU "
              f"p50 {figure['cpu50']:6.1f} us  p99 {figure['cpu99']:6.1f} us  ({figure['ticks']} ticks)")
    secoc = SecOC(secoc_profile(load_dbc(FD_DBC)), SecocKey(bytes.fromhex(BENCH_KEY)))
    channel = secoc._by_name["SNS_ChassisFast"]
    authentic = bytes(14)
    count = 20000
    started_cpu, started = time.thread_time(), time.perf_counter()   # the CPU clock (a system call) first
    for freshness in range(count):
        channel.mac(authentic, freshness)
    per_mac = (time.perf_counter() - started) / count * 1e6
    per_mac_cpu = (time.thread_time() - started_cpu) / count * 1e6
    print(f"  one truncated AES-128-CMAC (precomputed key schedule, copied per MAC): {per_mac:.2f} us wall, "
          f"{per_mac_cpu:.2f} us CPU")
    print("  per tick the ECU verifies 1-2 frames (SNS_ChassisFast every tick, the slower ones now and then) "
          "and MACs 1 (EBCM_BrakeCmd)")


if __name__ == "__main__":
    main()
