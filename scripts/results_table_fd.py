#!/usr/bin/env python3
"""Print the README's "1 kHz" table: the classical profile (2 ms) beside the CAN FD profile (1 ms).

    python3 scripts/results_table_fd.py              # physics, bit-for-bit check, bus load (~2 min)
    sudo python3 scripts/results_table_fd.py --realtime   # + realtime figures (root: a network namespace)
    sudo python3 scripts/results_table_fd.py --realtime --rt-priority 80 [--ecu-jit on] [--idle-poll [ecu|all]]
        [--repeat N]

Per profile (``dbc/brake_hil.dbc``, ``dbc/brake_hil_fd.dbc``), through the CLI into temporary folders:

* disturbance: ``hil compare emergency --disturbance=-300`` (seed 1), the proposed / traditional max slip error;
* ``hil sim emergency`` on dry, wet, snow and ice: stopping distance / ideal;
* ``hil run emergency --bus virtual --clock lockstep`` against ``hil sim emergency --quantize``: equal bit
  for bit (every trace column) or not; the FD runs authenticated with a throw-away key;
* worst-case bus load (:func:`hil.wire.busload.compute_bus_load`);
* with ``--realtime``: ``hil run emergency`` and ``hil run us06`` as two processes on udp_multicast in a
  network namespace this script creates and deletes (lo only, hop limit 0), realtime at K = 1: deadline
  misses (ECU + plant ticks), cycle jitter p99 as a share of the period (the worse node), ECU compute p99
  (wall, and thread CPU time), the host's steal time over the loop (hil.run.steal); the FD profile without and
  with SecOC. These depend on the machine's load: say so when quoting them. ``--repeat N`` runs every realtime
  row N times, in rounds (each round every profile and scenario once, so the rows share the same minutes); a
  cell then gives the median run and the range, and a line per profile after the table says in how many rounds
  every realtime row without SecOC met the FD targets (misses < 0.1 %, jitter p99 <= 15 % of T, compute p99 <=
  100 us), each round's figures beside it.

Exit status 1 if a run fails.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

from hil.nodes.streamstats import StreamStats

sys.path.insert(0, str(Path(__file__).resolve().parent))
import results_table as base  # noqa: E402  (the per-run table's runner and formatting)

SURFACES = ("dry", "wet", "snow", "ice")
THROWAWAY_KEY = "0f0e0d0c0b0a09080706050403020100"


def profiles() -> dict[str, Path]:
    from hil.wire.dbc import default_dbc_path

    classical = Path(default_dbc_path())
    return {"classical 2 ms": classical, "FD 1 ms": classical.with_name("brake_hil_fd.dbc")}


def physics(dbc: Path, work: Path, key_file: Path | None, verbose: bool) -> dict:
    from hil.run.runlog import read_summary, read_trace
    from hil.wire.busload import compute_bus_load
    from hil.wire.dbc import load_dbc

    wire = ["--dbc", str(dbc)] + (["--key", str(key_file)] if key_file else [])
    figures: dict = {}
    out = work / "compare"
    base.run_cli(["compare", "emergency", "--disturbance=-300", "--seed", "1", *wire, "--out", str(out), "--quiet"],
                 verbose=verbose)
    laws = {law: read_summary(out / law / "summary.json") for law in ("proposed", "traditional")}
    figures["slip_error"] = {law: summary["max_abs_slip_error"] for law, summary in laws.items()}
    figures["disturbance_ratio"] = figures["slip_error"]["proposed"] / figures["slip_error"]["traditional"]
    figures["stop_ratio"] = {}
    for surface in SURFACES:
        out = work / f"sim-{surface}"
        base.run_cli(["sim", "emergency", "--surface", surface, "--seed", "1", *wire, "--out", str(out),
                      "--no-report", "--quiet"], verbose=verbose)
        figures["stop_ratio"][surface] = read_summary(out / "summary.json")["distance_ratio"]
    sim, lockstep = work / "sim-quantize", work / "lockstep"
    base.run_cli(["sim", "emergency", "--quantize", *wire, "--out", str(sim), "--no-report", "--quiet"],
                 verbose=verbose)
    base.run_cli(["run", "emergency", "--bus", "virtual", "--clock", "lockstep", *wire, "--out", str(lockstep),
                  "--no-report", "--quiet"], verbose=verbose)
    expected, got = read_trace(sim / "trace.csv"), read_trace(lockstep / "trace.csv")
    figures["bit_for_bit"] = all(expected[name].tobytes() == got[name].tobytes() for name in expected)   # bits, NaN too
    figures["ticks"] = len(expected["time_s"])
    figures["bus_load_pct"] = compute_bus_load(load_dbc(dbc)).total_load_pct
    return figures


FD_TARGETS = {"misses_pct": 0.1, "jitter_pct": 15.0, "compute_p99_us": 100.0}   # the 1 kHz row
RT_ROWS = (("rt_emergency", "realtime, udp_multicast netns, emergency"),
           ("rt_us06", "realtime, udp_multicast netns, US06 leg"),
           ("rt_emergency_secoc", "realtime, emergency, with SecOC"),
           ("rt_us06_secoc", "realtime, US06 leg, with SecOC"))


def realtime(dbc: Path, work: Path, key_file: Path | None, scenario: str, node_options: tuple[str, ...] = (),
             round_: int = 0) -> dict:
    """One realtime two-process run on udp_multicast in a fresh network namespace: its timing figures.
    ``node_options``: more `hil run` options (--rt-priority N, --ecu-jit on, --idle-poll)."""
    namespace = f"fdtable-{uuid.uuid4().hex[:8]}"
    out = work / f"rt-{scenario}-{'key' if key_file else 'nokey'}-{round_}"
    command = ["ip", "netns", "exec", namespace, sys.executable, "-m", "hil", "run", scenario, "--bus",
               "udp_multicast", "--clock", "realtime", "--dbc", str(dbc), "--out", str(out), "--no-report", "--quiet",
               *node_options]
    if key_file:
        command += ["--key", str(key_file)]
    subprocess.run(["ip", "netns", "add", namespace], check=True)
    try:
        subprocess.run(["ip", "netns", "exec", namespace, "ip", "link", "set", "lo", "up"], check=True)
        subprocess.run(["ip", "netns", "exec", namespace, "ip", "route", "add", "224.0.0.0/4", "dev", "lo"], check=True)
        result = subprocess.run(command, capture_output=True, text=True, timeout=1800)
        if result.returncode != 0:
            raise base.RunFailed(f"{' '.join(command[4:])}: exit {result.returncode}: {result.stderr.strip()[-300:]}")
    finally:
        subprocess.run(["ip", "netns", "delete", namespace], check=False)
    summary = json.loads((out / "summary.json").read_text())
    period_us = summary["control_period_s"] * 1e6
    ticks = misses = 0
    jitter = 0.0
    for node in ("ecu", "plant"):
        stats = json.loads((out / f"{node}_stats.json").read_text())
        lateness = StreamStats.from_dict(stats["lateness_abs_us"])   # fixed-size summaries, p within 0.5 %
        ticks += lateness.count
        misses += int(stats["deadline_misses"])
        jitter = max(jitter, float(lateness.percentile(99)))
        if node == "ecu":
            compute = float(StreamStats.from_dict(stats["compute_us"]).percentile(99))
            compute_cpu = float(StreamStats.from_dict(stats["compute_cpu_us"]).percentile(99))
    steal = summary.get("host_steal")   # the hypervisor's steal time over the loop (hil.run.steal)
    return {"misses_pct": 100.0 * misses / max(ticks, 1), "jitter_pct": 100.0 * jitter / period_us,
            "compute_p99_us": compute, "compute_cpu_p99_us": compute_cpu,
            "steal_ms": steal["steal_ms"] if steal else None}


def _rt_cell(runs: list[dict]) -> str:
    """One run's figures; of several, the run of median compute p99 with the range of each figure."""
    if len(runs) == 1:
        return _rt_figures(runs[0])
    ordered = sorted(runs, key=lambda figures: figures["compute_p99_us"])
    median = ordered[(len(ordered) - 1) // 2]
    compute = [figures["compute_p99_us"] for figures in runs]
    misses = [figures["misses_pct"] for figures in runs]
    jitter = [figures["jitter_pct"] for figures in runs]
    met = sum(figures["compute_p99_us"] <= FD_TARGETS["compute_p99_us"] for figures in runs)
    return (f"median of {len(runs)}: {_rt_figures(median)}; over the runs compute p99 {min(compute):.0f}–"
            f"{max(compute):.0f} µs (≤ 100 µs in {met} of {len(runs)}), misses {min(misses):.3f}–{max(misses):.3f} %, "
            f"jitter p99 {min(jitter):.1f}–{max(jitter):.1f} % of T")


def _rt_figures(figures: dict) -> str:
    steal = figures.get("steal_ms")
    return (f"misses {figures['misses_pct']:.3f} %, jitter p99 {figures['jitter_pct']:.1f} % of T, ECU compute p99 "
            f"{figures['compute_p99_us']:.0f} µs wall / {figures['compute_cpu_p99_us']:.0f} µs CPU, host steal "
            + ("unknown" if steal is None else f"{steal:.0f} ms"))


def meets_targets(figures: dict) -> bool:
    """The FD 1 kHz row's targets (:data:`FD_TARGETS`): misses below, jitter and compute at most."""
    return (figures["misses_pct"] < FD_TARGETS["misses_pct"] and figures["jitter_pct"] <= FD_TARGETS["jitter_pct"]
            and figures["compute_p99_us"] <= FD_TARGETS["compute_p99_us"])


def rounds_summary(results: dict[str, dict]) -> list[str]:
    """Per profile with repeated realtime rows: in how many rounds every row without SecOC met the FD targets,
    and each round's compute p99 per row."""
    lines = []
    for name, result in results.items():
        rows = [key for key, _ in RT_ROWS if key in result and not key.endswith("_secoc")]
        if not rows or len(result[rows[0]]) < 2:
            continue
        rounds = list(zip(*(result[key] for key in rows)))
        met = sum(all(meets_targets(figures) for figures in one) for one in rounds)
        each = "; ".join(" / ".join(f"{figures['compute_p99_us']:.0f}" for figures in one) + " (steal "
                         + " / ".join("?" if figures.get("steal_ms") is None else f"{figures['steal_ms']:.0f}"
                                      for figures in one) + " ms)" for one in rounds)
        lines.append(f"{name}: every realtime row without SecOC ({', '.join(key[3:] for key in rows)}) met misses "
                     f"< 0.1 %, jitter p99 ≤ 15 % of T and compute p99 ≤ 100 µs in {met} of {len(rounds)} rounds "
                     f"(compute p99 per round [µs], with the host's steal: {each})")
    return lines


def table(results: dict[str, dict]) -> str:
    names = list(results)
    rows = [["figure", *names]]
    rows.append(["disturbance −300 N·m: proposed / traditional max slip error",
                 *(f"{r['disturbance_ratio']:.3f} ({r['slip_error']['proposed']:.3f} vs "
                   f"{r['slip_error']['traditional']:.3f})" for r in results.values())])
    rows.append([f"emergency stop / ideal, {' '.join(SURFACES)}",
                 *(" / ".join(f"{r['stop_ratio'][s]:.4f}" for s in SURFACES) for r in results.values())])
    rows.append(["lockstep on virtual vs `hil sim --quantize`",
                 *(("bit for bit" if r["bit_for_bit"] else "DIFFERS") + f" ({r['ticks']} ticks)"
                   for r in results.values())])
    for key, label in RT_ROWS:
        if any(key in r for r in results.values()):
            rows.append([label, *(_rt_cell(r[key]) if key in r else base.MISSING for r in results.values())])
    rows.append(["worst-case bus load", *(f"{r['bus_load_pct']:.1f} %" for r in results.values())])
    return base._markdown(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--realtime", action="store_true", help="also the realtime figures (root; network namespace)")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="N",
                        help="--realtime: the node processes at SCHED_FIFO N (hil run --rt-priority; default off)")
    parser.add_argument("--ecu-jit", choices=("off", "on"), default="off",
                        help="--realtime: the ECU's compiled control step (hil run --ecu-jit; default off)")
    parser.add_argument("--idle-poll", nargs="?", const="ecu", choices=("ecu", "all"), default=None,
                        help="--realtime: hil run --idle-poll [ecu|all] (default off)")
    parser.add_argument("--repeat", type=int, default=1, metavar="N",
                        help="--realtime: every realtime row N times, in rounds (default 1)")
    parser.add_argument("--verbose", action="store_true", help="echo each run's CLI output to stderr")
    args = parser.parse_args(argv)
    if args.repeat < 1 or (args.repeat > 1 and not args.realtime):
        parser.error("--repeat N: N >= 1, and more than one only with --realtime")
    node_options = (("--rt-priority", str(args.rt_priority)) if args.rt_priority else ()) + \
        (("--ecu-jit", "on") if args.ecu_jit == "on" else ()) + (("--idle-poll", args.idle_poll) if args.idle_poll else ())
    results = {}
    with tempfile.TemporaryDirectory(prefix="results-fd-") as folder:
        work = Path(folder)
        key_file = work / "throwaway.key"
        key_file.write_text(THROWAWAY_KEY + "\n")
        places = {}
        try:
            for name, dbc in profiles().items():
                where = places[name] = work / name.split()[0]
                where.mkdir()
                results[name] = physics(dbc, where, key_file if "FD" in name else None, args.verbose)
            for round_ in range(args.repeat if args.realtime else 0):   # each round: every profile and scenario
                for name, dbc in profiles().items():
                    for scenario in ("emergency", "us06"):
                        for key_of_run in ((None, key_file) if "FD" in name else (None,)):
                            key = f"rt_{scenario}" + ("_secoc" if key_of_run else "")
                            results[name].setdefault(key, []).append(
                                realtime(dbc, places[name], key_of_run, scenario, node_options, round_))
        except base.RunFailed as exc:
            print(f"results_table_fd: {exc}", file=sys.stderr)
            return 1
    print(table(results))
    for line in rounds_summary(results):
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
