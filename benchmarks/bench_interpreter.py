"""Benchmark: the realtime ECU compute on two (or more) Python interpreters, alternating run by run.

The ECU's tick is interpreted Python, so the interpreter's build moves it (hil.run.interpreter). Each round runs
``bench_realtime.py``'s run (``hil run`` as two processes, udp_multicast in a network namespace, or vcan0 when it
is up) once on every ``--python`` in turn; the runner starts both nodes on that interpreter. Alternating puts the
interpreters in the same minutes of a machine whose speed moves with the hour. Prints each run's ECU compute
p50 / p99 and deadline misses, then per interpreter the median p50 and p99 and the runs with p99 <= 100 us, and
the second interpreter's p99 over the first's, round by round. Root (a network namespace). Prints figures;
asserts nothing.

Make an interpreter's environment with ``scripts/node-venv DIR [--python PATH]``.

Run: sudo python3 benchmarks/bench_interpreter.py --python python3 --python DIR/bin/python [--rounds 8]
         [bench_realtime options: --dbc dbc/brake_hil_fd.dbc --rt-priority 80 --ecu-jit on --idle-poll ...]
"""
from __future__ import annotations

import statistics
import subprocess
import sys

from bench_realtime import options, run_once
from hil.nodes.streamstats import StreamStats
from hil.analysis.conditions import interpreter_label as label


def main() -> None:
    parser = options(__doc__.splitlines()[0])
    parser.add_argument("--python", action="append", required=True, metavar="PATH",
                        help="an interpreter with the rig installed (give two or more)")
    parser.add_argument("--rounds", type=int, default=8, help="runs per interpreter, alternating (default 8)")
    args = parser.parse_args()
    if len(args.python) < 2 or args.rounds < 1:
        parser.error("give --python at least twice and --rounds >= 1")
    for python in args.python:
        probe = subprocess.run([python, "-c", "import hil"], capture_output=True, text=True)
        if probe.returncode != 0:
            parser.error(f"{python} does not import the rig (scripts/node-venv makes an environment that does)")
    figures: dict[str, list[tuple[float, float]]] = {python: [] for python in args.python}
    names: dict[str, str] = {}
    for round_index in range(args.rounds):
        for python in args.python:
            summary, ecu, plant, _ = run_once(args, python)
            steal = summary.get("host_steal")   # hil.run.steal
            stolen = f"{steal['steal_ms']:.0f} ms" if steal else "unknown"
            compute = StreamStats.from_dict(ecu["compute_us"])
            p50, p99 = compute.percentile(50), compute.percentile(99)
            figures[python].append((p50, p99))
            names[python] = f"{label(ecu['interpreter'])}, {ecu['interpreter']['executable']}"
            print(f"round {round_index + 1}: {python}: ECU compute p50 {p50:.1f} us  p99 {p99:.1f} us, deadline "
                  f"misses ECU {ecu['deadline_misses']} plant {plant['deadline_misses']}, steal {stolen}, "
                  f"distance ratio {summary['distance_ratio']:.4f}", flush=True)
    print(f"{summary['scenario']} on {summary['bus']}, DBC {summary['dbc']}, period "
          f"{summary['control_period_s'] * 1e6 / summary['time_scale']:.0f} us wall, {args.rounds} rounds:")
    for python, runs in figures.items():
        p99s = [p99 for _, p99 in runs]
        print(f"  {names[python]}: median p50 {statistics.median(p50 for p50, _ in runs):.1f} us, median p99 "
              f"{statistics.median(p99s):.1f} us (range {min(p99s):.1f}-{max(p99s):.1f}), "
              f"p99 <= 100 us in {sum(p99 <= 100.0 for p99 in p99s)} of {len(p99s)}")
    first, *others = args.python
    for other in others:
        ratios = [b[1] / a[1] for a, b in zip(figures[first], figures[other])]
        print(f"  p99 of {other} / {first}, round by round: " + ", ".join(f"{r:.2f}" for r in ratios)
              + f" (median {statistics.median(ratios):.2f})")


if __name__ == "__main__":
    sys.exit(main())
