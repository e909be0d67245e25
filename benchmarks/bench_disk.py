"""Disk cost per simulated hour of each logging level of `hil run` (single-thread lockstep).

    python3 benchmarks/bench_disk.py                 # the US06 leg (35 s), scaled to one hour
    python3 benchmarks/bench_disk.py --scenario us06-full   # the whole 600 s cycle

Each level is one run into a fresh folder; the size of every file is divided by the simulated
time and scaled to an hour. The control period is the DBC's (EBCM_MotorTorqueReq's
GenMsgCycleTime; 2 ms in the classical brake_hil.dbc), printed with the figures. Levels:

- ``summary``: --bus-log none --trace-decimate 100 (summary, stats, a trace row every 100 ticks);
- ``trace/10``: --bus-log none --trace-decimate 10;
- ``bus.log.gz + trace/10``: every frame, gzip-compressed, and every 10th tick;
- ``bus.log.gz + trace/2``: every frame, compressed, and every 2nd tick (4 ms at the 2 ms profile);
- ``full``: every frame (bus.log.gz) and every tick (--trace-decimate 1);
- ``full, uncompressed``: bus.log and every tick.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

LEVELS = (
    ("summary", ["--bus-log", "none", "--trace-decimate", "100"]),
    ("trace/10", ["--bus-log", "none", "--trace-decimate", "10"]),
    ("bus.log.gz + trace/10", ["--bus-log", "gz", "--trace-decimate", "10"]),
    ("bus.log.gz + trace/2", ["--bus-log", "gz", "--trace-decimate", "2"]),
    ("full (bus.log.gz + every tick)", ["--bus-log", "gz", "--trace-decimate", "1"]),
    ("full, uncompressed (bus.log)", ["--bus-log", "log", "--trace-decimate", "1"]),
)
TARGET_MB_PER_HOUR = 500.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="us06", help="us06 (the 35 s leg, default) or us06-full")
    parser.add_argument("--dbc", default=None, help="another DBC (its control period is used)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-disk-") as scratch:
        rows = []
        for name, options in LEVELS:
            out = Path(scratch) / name.split()[0].replace("/", "-")
            command = [sys.executable, "-m", "hil", "run", args.scenario, "--bus", "virtual", "--clock", "lockstep",
                       "--out", str(out), "--no-report", "--quiet", *options]
            if args.dbc:
                command += ["--dbc", args.dbc]
            subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
            summary = json.loads((out / "summary.json").read_text())
            hours = float(summary["duration_s"]) / 3600.0
            sizes = {path.name: path.stat().st_size for path in out.iterdir() if path.is_file()}
            rows.append((name, options, summary, hours, sizes))
    period_ms = rows[0][2]["control_period_s"] * 1e3
    print(f"disk per simulated hour, hil run {args.scenario} (single-thread lockstep), control period "
          f"{period_ms:g} ms, {rows[0][2]['logged_frames'] / rows[0][3] / 3600:.0f} frames/s on the bus:")
    for name, options, summary, hours, sizes in rows:
        total = sum(sizes.values()) / 1e6 / hours
        parts = ", ".join(f"{file} {size / 1e6 / hours:.1f}" for file, size in sorted(sizes.items())
                          if size / 1e6 / hours >= 0.05)
        mark = "" if "bus.log" not in name else ("  (target <= 500 MB/h: " +
                                                   ("met" if total <= TARGET_MB_PER_HOUR else "MISSED") + ")")
        print(f"  {name:32s} {total:8.1f} MB/h  [{parts}]{mark}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
