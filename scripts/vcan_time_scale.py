#!/usr/bin/env python3
"""Print the largest realtime time scale K at which the rig holds on kernel vcan0 (< 1 % plant deadline misses).

    scripts/vcan-vm --timeout 3000 -- python3 scripts/vcan_time_scale.py          # in the QEMU guest
    python3 scripts/vcan_time_scale.py --dbc fd --scales 0.2,0.1,0.05           # one profile, other scales
    python3 scripts/vcan_time_scale.py --rt-priority 50                         # the nodes at SCHED_FIFO 50

Per profile (classical ``dbc/brake_hil.dbc`` at 2 ms, FD ``dbc/brake_hil_fd.dbc`` at 1 ms), ``hil run SCENARIO
--bus socketcan:vcan0 --clock realtime --time-scale K`` for K from the largest of ``--scales`` down; the first K
whose plant node misses fewer than ``--max-plant-misses`` % of its ticks is the figure (a slower scale only
holds better: every period is stretched by 1/K). For each K tried it prints the plant's and the ECU's deadline
misses and the stopping distance over the ideal one (the host's `hil sim` figure is the reference). The FD profile needs the FD MTU:
as root the script sets it (``hil vcan up --fd``) and restores the MTU it found. Runs go to a temporary folder.

Exit status 1 if a run fails or no K of the list holds; 2 if vcan0 is not up.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PROFILES = {"classical": REPO / "dbc" / "brake_hil.dbc", "fd": REPO / "dbc" / "brake_hil_fd.dbc"}


def hil(*args: str, timeout: float = 3000) -> None:
    result = subprocess.run([sys.executable, "-m", "hil", *args], cwd=REPO, capture_output=True, text=True,
                            timeout=timeout)
    if result.returncode != 0:
        raise RuntimeError(f"hil {' '.join(args[:6])} ...: exit {result.returncode}: {result.stderr.strip()[-400:]}")


def run_figures(out: Path) -> dict:
    """Plant and ECU deadline misses [% of their ticks] and the stopping distance of one run folder."""
    figures = {"distance_ratio": json.loads((out / "summary.json").read_text())["distance_ratio"]}
    for node in ("plant", "ecu"):
        stats = json.loads((out / f"{node}_stats.json").read_text())
        ticks = int(stats["lateness_abs_us"]["count"])
        figures[f"{node}_misses_pct"] = 100.0 * int(stats["deadline_misses"]) / max(ticks, 1)
        figures[f"{node}_ticks"] = ticks
    return figures


def search(profile: str, scales: list[float], scenario: str, limit_pct: float, root: Path,
           rt_priority: int = 0) -> float | None:
    dbc = str(PROFILES.get(profile, Path(profile)))
    common = [scenario, "--dbc", dbc, "--bus", "socketcan:vcan0", "--no-report", "--quiet", "--force"]
    if rt_priority:
        common += ["--rt-priority", str(rt_priority)]
    for scale in sorted(scales, reverse=True):
        out = root / f"{profile}-K{scale:g}"
        hil("run", *common, "--clock", "realtime", "--time-scale", repr(scale), "--startup-timeout", "600",
            "--out", str(out))
        figures = run_figures(out)
        holds = figures["plant_misses_pct"] < limit_pct
        print(f"  {profile:9s} K = {scale:<5g} plant misses {figures['plant_misses_pct']:6.2f} % of "
              f"{figures['plant_ticks']} ticks, ECU misses {figures['ecu_misses_pct']:6.2f} %, stopping distance / "
              f"ideal {figures['distance_ratio']:.4f}{'  <- holds' if holds else ''}",
              flush=True)
        if holds:
            return scale
    return None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", action="append", help="classical, fd or a DBC file (repeatable; default both)")
    parser.add_argument("--scales", default="0.5,0.2,0.1,0.05,0.02", help="the K to try, comma-separated")
    parser.add_argument("--scenario", default="emergency")
    parser.add_argument("--max-plant-misses", type=float, default=1.0, metavar="PCT")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="N",
                        help="the node processes at SCHED_FIFO N (hil run --rt-priority; default off)")
    args = parser.parse_args()
    sys.path.insert(0, str(REPO))
    from hil.wire.bus import CANFD_MTU, interface_mtu, vcan_state

    if vcan_state("vcan0") != "up":
        print("vcan_time_scale: vcan0 is not up (run it in the guest: scripts/vcan-vm -- python3 "
              "scripts/vcan_time_scale.py)", file=sys.stderr)
        return 2
    profiles = args.dbc or ["classical", "fd"]
    scales = [float(text) for text in args.scales.split(",")]
    mtu_before = interface_mtu("vcan0")
    found: dict[str, float | None] = {}
    try:
        if mtu_before != CANFD_MTU:
            hil("vcan", "up", "--fd")
        with tempfile.TemporaryDirectory(prefix="vcan-K-") as folder:
            print(f"largest realtime time scale K on vcan0 with < {args.max_plant_misses:g} % plant deadline misses "
                  f"({args.scenario}):", flush=True)
            for profile in profiles:
                found[profile] = search(profile, scales, args.scenario, args.max_plant_misses, Path(folder),
                                        args.rt_priority)
    finally:
        if mtu_before is not None and mtu_before != CANFD_MTU:
            for words in (("down",), ("mtu", str(mtu_before)), ("up",)):
                subprocess.run(["ip", "link", "set", "vcan0", *words], check=False)
    for profile, scale in found.items():
        print(f"{profile}: K = {scale:g}" if scale is not None else f"{profile}: no K of {args.scales} holds")
    return 0 if all(scale is not None for scale in found.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
