"""The tested reactions to sensor and node faults, as measured: prints the README's table (single-thread
lockstep, emergency stop, dry, seed 1; the specs of tests/hil/run/test_fault_reactions.py).

    python scripts/fault_reactions_table.py [--surface dry] [--seed 1] [SPEC ...]
    python scripts/fault_reactions_table.py --estimation-table [--surfaces dry,wet,snow,ice] [SPEC ...]

Per fault: the ECU's safe-state intervals [s of simulated time], the plausibility rejections per check,
the inputs requalified after the fault (hil/nodes/plausibility.py, *Requalification*), whether the plant
applied its own safe state, and the stop distance over the ideal one. A few seconds in all.

--estimation-table: per fault (default: the wheel-speed noise bursts) and surface, the stop over the ideal
one with the paper's ECU (told V and the road) and with the estimating one (--estimation on), the latter's
speed-estimate error above 5 m/s and the stop without the fault. About a minute (ice stops take 26 s).
A fault on an input only the estimating ECU reads (``sensor:imu_accel:...``, the IMU_Accel accelerometer) has
no estimation-off run: its column shows "-".
"""
from __future__ import annotations

import argparse

from hil.run.faultrun import faulted_run
from hil.wire.faultspec import ESTIMATION_SENSORS, parse_fault

SPECS = (
    "sensor:wheel_speed_front:dropout@1.0-1.2",
    "sensor:wheel_speed_front:noise=20@1.0-1.1",
    "sensor:wheel_speed_front:stuck@1.0-1.5",
    "sensor:wheel_speed_rear:offset=3@1.0",
    "sensor:wheel_speed_front:scale=1.1@1.0",
    "sensor:vehicle_speed:dropout@1.0-1.2",
    "sensor:vehicle_speed:offset=3@1.0-1.5",
    "sensor:vehicle_speed:drift=12@1.0-1.5",
    "sensor:vehicle_accel:offset=20@1.0-1.2",
    "node:ecu:kill@1.0",
    "node:ecu:freeze=50ms@1.0",
    "node:ecu:restart@1.0",
    "node:plant:freeze=50ms@1.0",
)


def intervals(times: list[float], flags: list[bool], period_s: float) -> list[tuple[float, float]]:
    """The [first, last] tick times of each run of True in ``flags``."""
    runs, start = [], None
    for t, flag in zip(times, flags):
        if flag and start is None:
            start = t
        elif not flag and start is not None:
            runs.append((start, t - period_s))
            start = None
    if start is not None:
        runs.append((start, times[-1]))
    return runs


def reaction(spec: str, surface: str, seed: int) -> dict:
    run = faulted_run(spec, surface=surface, seed=seed)
    return {"spec": spec, "ecu_safe": intervals(list(run.t), list(run.ecu_safe), run.period_s),
            "plant_safe": intervals(list(run.t), list(run.plant_safe), run.period_s),
            "rejected": run.ecu_stats["implausible"], "requalified": run.ecu_stats["requalified"],
            "ratio": run.summary["distance_ratio"]}


NOISE_BURSTS = ("sensor:wheel_speed_front:noise=20@1.0-1.1", "sensor:wheel_speed_front:noise=5@1.0-1.5")


def _estimation_only(spec: str) -> bool:
    """A sensor fault on an input only the estimating ECU reads (IMU_Accel): no estimation-off run."""
    fault = parse_fault(spec)
    return fault.kind == "sensor" and fault.target in ESTIMATION_SENSORS


def _ratio(summary: dict) -> str:
    return f"{summary['distance_ratio']:.4f}" if summary["stopped"] else "not stopped"


def estimation_table(specs, surfaces, seed: int) -> None:
    """The stop ratios of ``specs`` on ``surfaces``, estimation off and on (see the module docstring)."""
    print("| fault | surface | stop / ideal, estimation off | stop / ideal, estimation on | speed estimate error "
          "(on, V > 5 m/s) | on, without the fault |")
    print("|---|---|---|---|---|---|")
    for spec in specs:
        for surface in surfaces:
            off = None if _estimation_only(spec) else faulted_run(spec, surface=surface, seed=seed).summary
            on = faulted_run(spec, surface=surface, seed=seed, estimation=True).summary
            clean = faulted_run(surface=surface, seed=seed, estimation=True).summary
            error = on.get("max_speed_estimate_error")
            print(f"| `{spec}` | {surface} | {'-' if off is None else _ratio(off)} | {_ratio(on)} | "
                  f"{'-' if error is None else f'{error:.2%}'} | {_ratio(clean)} |", flush=True)


def _spans(spans: list[tuple[float, float]]) -> str:
    shown = ", ".join(f"{a:.3f}-{b:.3f}" for a, b in spans[:3])
    return (shown + (f" (+{len(spans) - 3} more)" if len(spans) > 3 else "")) or "-"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("specs", nargs="*")
    parser.add_argument("--surface", default="dry")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--estimation-table", action="store_true",
                        help="stop ratios with estimation off and on, per fault and surface")
    parser.add_argument("--surfaces", default="dry,wet,snow,ice", help="for --estimation-table")
    args = parser.parse_args(argv)
    if args.estimation_table:
        estimation_table(args.specs or NOISE_BURSTS, [name for name in args.surfaces.split(",") if name], args.seed)
        return 0
    args.specs = args.specs or list(SPECS)
    print("| fault | ECU safe state [s] | rejected | requalified | plant safe state [s] | stop / ideal |")
    print("|---|---|---|---|---|---|")
    for spec in args.specs:
        row = reaction(spec, args.surface, args.seed)
        rejected = ", ".join(f"{k} {v}" for k, v in row["rejected"].items()) or "-"
        requalified = ", ".join(f"{k} {v}" for k, v in row["requalified"].items()) or "-"
        print(f"| `{spec}` | {_spans(row['ecu_safe'])} | {rejected} | {requalified} | {_spans(row['plant_safe'])} "
              f"| {row['ratio']:.4f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
