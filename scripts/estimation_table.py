"""Print the README's tables for the ECU without the paper's oracles: `--estimation on` against the
paper mode on every surface, and the mu-jump / checkerboard roads (fresh `hil sim` runs, seed 1).

    python3 scripts/estimation_table.py            # both tables (Markdown) with the targets checked
    python3 scripts/estimation_table.py --offsets  # the speed estimate under other accelerometer offsets
    python3 scripts/estimation_table.py --figure DIR   # also DIR/friction_jumps.png: mu_max/lambda_opt, road
                                                       # against estimate, around the jumps of dry:ice@20, ice:dry@20
    python3 scripts/estimation_table.py --pieces   # paper mode on the roads of pieces: the ticks the ECU was told a
                                                   # piece other than the plant's, and its odometer against the
                                                   # plant's distance (trapezoid, and the old sum of V*T)

With --estimation on the ECU estimates both the speed and the road (controller/estimation.py,
controller/friction_estimation.py); "off" is the paper mode, told V and the surface under the car at
every instant: the bound.
"""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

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
        _number(summary.get("friction_tracking_s"), "{:.3f} s"), _number(summary.get("friction_wrong_s"), "{:.3f} s"),
        _number(summary["regen_energy_j"] / 1e3, "{:.1f} kJ"), _number(summary["friction_energy_j"] / 1e3, "{:.1f} kJ"),
    ]) + " |")


HEADER = ("| road | estimation | stop | ideal | ratio | max slip error | time unstable | recovery after a change "
          "| speed estimate error (V > 5 m/s) | rear releases | road tracking time | wrong road assumed | regen "
          "| friction |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")

# the targets with --estimation on: (stop ratio bound, jump recovery bound) per road
TARGETS = {"dry": 1.03, "wet": 1.03, "snow": 1.03, "ice": 1.03, "dry:ice@20": 1.05, "ice:dry@20": 1.05}
RECOVERY_TARGET_S = 0.3
SPEED_ERROR_TARGET = 0.02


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


def _check(name: str, summary: dict) -> str:
    """One line: the targets of this road with --estimation on, met or missed by how much."""
    notes = []
    ratio, bound = summary["distance_ratio"], TARGETS[name]
    notes.append(f"stop {ratio:.4f} <= {bound} x ideal: " + ("met" if ratio <= bound else f"MISSED by {ratio - bound:.4f}"))
    error = summary["max_speed_estimate_error"]
    notes.append(f"speed error {error:.2%} <= 2 %: " + ("met" if error <= SPEED_ERROR_TARGET else "MISSED"))
    if summary.get("jump_recovery_s") is not None:
        recovery = summary["jump_recovery_s"]
        notes.append(f"recovery {recovery:.3f} s <= {RECOVERY_TARGET_S} s: "
                     + ("met" if recovery <= RECOVERY_TARGET_S else f"MISSED by {recovery - RECOVERY_TARGET_S:.3f} s"))
    return f"- {name}: " + "; ".join(notes)


def pieces() -> None:
    """Paper mode, each road of pieces: the ticks the ECU was told another piece than the plant's under the car
    (mu_max_est != mu_max_road), and the largest gap between the plant's distance and an odometer summing the
    ECU's speed by the trapezoid (what the ECU does) or by V*T (what it did before)."""
    print("| road | ticks told another piece | trapezoid odometer - distance, max | sum of V*T - distance, max |\n"
          "|---|---|---|---|")
    for name in ROADS:
        trace = simulate(RunConfig("emergency", surface=name)).trace
        period = float(np.median(np.diff(trace["time_s"])))
        speed, distance = trace["speed_est_mps"], trace["distance_m"]
        trapezoid = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * period)])
        rectangle = np.concatenate([[0.0], np.cumsum(speed[:-1] * period)])
        told = int(np.count_nonzero(trace["mu_max_est"] != trace["mu_max_road"]))
        print(f"| {name} | {told} | {np.max(np.abs(trapezoid - distance)):.1e} m | "
              f"{np.max(rectangle - distance) * 100:.2f} cm |")


def friction_figure(out_dir: Path) -> Path:
    """mu_max and |lambda_opt| of the road under the car (plant) against the ECU's estimate, 0.3 s either
    side of the jump at 20 m, for dry:ice@20 and ice:dry@20 (--estimation on)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex="col", constrained_layout=True)
    for column, spec in enumerate(("dry:ice@20", "ice:dry@20")):
        trace = simulate(RunConfig("emergency", surface=spec, estimation=True)).trace
        time_s = trace["time_s"]
        jump = time_s[np.flatnonzero(trace["distance_m"] >= 20.0)[0]]
        near = (time_s > jump - 0.1) & (time_s < jump + 0.3)
        t_ms = 1e3 * (time_s[near] - jump)
        for row, (truth, estimate, label) in enumerate((("mu_max_road", "mu_max_est", "μ_max"),
                                                        ("slip_opt_road", "slip_opt_est", "|λ_opt|"))):
            ax = axes[row, column]
            ax.step(t_ms, trace[truth][near], where="post", color="black", lw=2, label="road under the car (plant)")
            ax.step(t_ms, trace[estimate][near], where="post", color="tab:orange", ls="--", lw=1.5,
                    label="ECU estimate")
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        axes[0, column].set_title(f"{spec}, --estimation on")
        axes[1, column].set_xlabel("time from the jump at 20 m [ms]")
    axes[0, 0].legend(loc="best", fontsize=8)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "friction_jumps.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main() -> None:
    args = sys.argv[1:]
    if "--offsets" in args:
        offsets()
        return
    if "--pieces" in args:
        pieces()
        return
    if "--figure" in args:
        index = args.index("--figure")
        if index + 1 >= len(args):
            print("--figure needs a folder", file=sys.stderr)
            sys.exit(2)
        print(friction_figure(Path(args[index + 1])))
    print(HEADER)
    checks = []
    for name in SURFACES + ROADS:
        for estimation in (False, True):
            summary = simulate(RunConfig("emergency", surface=name, estimation=estimation)).summary
            print(_row(name, summary))
            if estimation and name in TARGETS:
                checks.append(_check(name, summary))
    print("\nTargets with --estimation on (speed and road estimated):")
    print("\n".join(checks))


if __name__ == "__main__":
    main()
