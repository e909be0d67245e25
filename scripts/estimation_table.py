"""Print the README's tables for the ECU without the paper's oracles: `--estimation on` against the
paper mode on every surface, and the mu-jump / checkerboard roads (fresh `hil sim` runs, seed 1).

    python3 scripts/estimation_table.py            # both tables (Markdown)
"""
from __future__ import annotations

from hil.run.config import RunConfig
from hil.run.sim import simulate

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


def main() -> None:
    print(HEADER)
    for name in SURFACES + ROADS:
        for estimation in (False, True):
            print(_row(name, simulate(RunConfig("emergency", surface=name, estimation=estimation)).summary))


if __name__ == "__main__":
    main()
