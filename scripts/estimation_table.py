"""Print the README's tables for the ECU without the paper's oracles: `--estimation on` against the
paper mode on every surface, and the mu-jump / checkerboard roads (fresh `hil sim` runs, seed 1).

    python3 scripts/estimation_table.py            # both tables (Markdown)
    python3 scripts/estimation_table.py --offsets  # the speed estimate under other accelerometer offsets
"""
from __future__ import annotations

import dataclasses
import sys

import numpy as np

from hil.run.config import RunConfig
from hil.run.sim import run_cores, simulate
from plant.sensors import Accelerometer

SURFACES = ("dry", "wet", "snow", "ice")
ROADS = ("dry:ice@20", "ice:dry@20", "dry:ice@20/10", "ice:dry@20/10")


def _number(value, fmt: str, missing: str = "—") -> str:
    return missing if value is None else fmt.format(value)


def _row(name: str, summary: dict) -> str:
    return ("| " + " | ".join([
        name, "on" if summary["estimation"] else "off",
        _number(summary["stopping_distance_m"], "{:.3f} m"), _number(summary["ideal_stopping_distance_m"], "{:.3f} m"),
        _number(summary["distance_ratio"], "{:.4f}"), _number(summary["max_abs_slip_error"], "{:.3f}"),
        _number(summary["time_unstable_s"], "{:.3f} s"), _number(summary.get("jump_recovery_s"), "{:.3f} s"),
        _number(summary.get("max_speed_estimate_error"), "{:.2%}"),
        _number(summary.get("speed_probes"), "{:.0f}"),
        _number(summary["regen_energy_j"] / 1e3, "{:.1f} kJ"), _number(summary["friction_energy_j"] / 1e3, "{:.1f} kJ"),
    ]) + " |")


HEADER = ("| road | estimation | stop | ideal | ratio | max slip error | time unstable | recovery after a change "
          "| speed estimate error (V > 5 m/s) | rear releases | regen | friction |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|")


def offsets() -> None:
    """max |V_est - V|/V above 5 m/s while braking, for accelerometer offsets other than the default."""
    print("| surface | offset | seed | speed estimate error | stop |\n|---|---|---|---|---|")
    for surface in ("dry", "ice"):
        for bias in (-0.3, -0.1, 0.1, 0.3):
            for seed in (1, 2):
                setup = RunConfig("emergency", surface=surface, estimation=True, seed=seed).load()
                setup = dataclasses.replace(setup, settings=dataclasses.replace(
                    setup.settings, accelerometer=Accelerometer(bias_mps2=bias)))
                trace = run_cores(setup, exact=True).trace
                speed = trace["speed_mps"]
                mask = (speed > 5.0) & (trace["brake_pedal"] > 0.0)
                error = np.max(np.abs(trace["speed_est_mps"][mask] - speed[mask]) / speed[mask])
                print(f"| {surface} | {bias:+.1f} m/s² | {seed} | {error:.2%} | {trace['distance_m'][-1]:.2f} m |")


def main() -> None:
    if "--offsets" in sys.argv[1:]:
        offsets()
        return
    print(HEADER)
    for name in SURFACES + ROADS:
        for estimation in (False, True):
            print(_row(name, simulate(RunConfig("emergency", surface=name, estimation=estimation)).summary))


if __name__ == "__main__":
    main()
