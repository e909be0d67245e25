#!/usr/bin/env python3
"""Print the README's two "Results" tables from fresh reference runs.

    python3 scripts/results_table.py > /tmp/results.md

Runs, through the CLI only (``hil.cli.main``) and into temporary folders that are removed
afterwards: ``hil sim emergency`` on dry, wet, snow and ice, ``hil sim locked`` and
``hil sim us06`` on dry (proposed law, default 5 % slip noise, seed 1), and
``hil compare emergency --disturbance=-300``. It reads each run's ``summary.json`` with
:func:`hil.run.runlog.read_summary` and prints two markdown tables to stdout: the per-run table
and the disturbance-rejection comparison. The CLI's own output goes to stderr only with
``--verbose``. Exit status 1 if a run fails or is not the run the table claims (law, seed, noise).

The formatting functions (:func:`results_row`, :func:`results_table`, :func:`disturbance_table`)
are pure: summary dicts in, markdown text out.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
from pathlib import Path

MPS_PER_MPH = 0.44704
SEED = 1
DISTURBANCE_NM = -300.0
SURFACES = ("dry", "wet", "snow", "ice")
LAWS = ("proposed", "traditional")
# (row label, scenario, surface) of the per-run table, in order
REFERENCE_RUNS = tuple((f"emergency, {surface}", "emergency", surface) for surface in SURFACES) + (
    ("locked, dry (λ = −1 at 60 mph)", "locked", "dry"),
    ("us06 leg, dry, SOC 50 %", "us06", "dry"),
)
RESULTS_HEADER = ("run", "stopping distance", "ideal", "ratio", "max slip error", "time unstable", "other")
MISSING = "—"


class RunFailed(RuntimeError):
    """A reference run exited non-zero or is not the run its table row claims."""


# --- running ------------------------------------------------------------------------------------


def sim_argv(scenario: str, surface: str, out_dir: Path) -> list[str]:
    return ["sim", scenario, "--surface", surface, "--seed", str(SEED), "--out", str(out_dir),
            "--no-report", "--quiet"]


def compare_argv(out_dir: Path) -> list[str]:
    return ["compare", "emergency", f"--disturbance={DISTURBANCE_NM:g}", "--seed", str(SEED),
            "--out", str(out_dir), "--quiet"]


def run_cli(argv: list[str], *, verbose: bool = False) -> None:
    """``hil <argv>`` in this process, its stdout captured (echoed to stderr with ``verbose``)."""
    from hil.cli import main

    captured = io.StringIO()
    with contextlib.redirect_stdout(captured):
        code = main(argv)
    if verbose or code != 0:
        sys.stderr.write(captured.getvalue())
    if code != 0:
        raise RunFailed(f"hil {' '.join(argv)} exited {code}")


def collect(work_dir: Path, *, verbose: bool = False) -> tuple[list[tuple[str, dict]], dict[str, dict]]:
    """Run every reference run under ``work_dir``: ([(row label, summary)], {law: summary})."""
    from hil.run.runlog import read_summary

    rows = []
    for label, scenario, surface in REFERENCE_RUNS:
        out = work_dir / f"{scenario}-{surface}"
        if verbose:
            print(f"results_table: hil sim {scenario} --surface {surface}", file=sys.stderr)
        run_cli(sim_argv(scenario, surface, out), verbose=verbose)
        summary = read_summary(out / "summary.json")
        check_reference(summary, law="proposed", disturbance_nm=0.0)
        rows.append((label, summary))
    out = work_dir / "compare-disturbance"
    if verbose:
        print(f"results_table: hil compare emergency --disturbance={DISTURBANCE_NM:g}", file=sys.stderr)
    run_cli(compare_argv(out), verbose=verbose)
    laws = {law: read_summary(out / law / "summary.json") for law in LAWS}
    for law, summary in laws.items():
        check_reference(summary, law=law, disturbance_nm=DISTURBANCE_NM)
    return rows, laws


def check_reference(summary: dict, *, law: str, disturbance_nm: float) -> None:
    """The run is what the tables say: the law, seed 1, slip noise on, the disturbance."""
    found = (summary.get("controller"), summary.get("seed"), summary.get("noise"), summary.get("disturbance_nm"))
    if found != (law, SEED, True, disturbance_nm):
        raise RunFailed(f"{summary.get('scenario')}/{summary.get('surface')}: expected law {law}, seed {SEED}, "
                        f"noise on, disturbance {disturbance_nm:g} N·m; got {found}")


# --- formatting (pure) --------------------------------------------------------------------------


def results_row(label: str, summary: dict) -> list[str]:
    """One row of the per-run table; a drive cycle has no stopping distance, ideal or ratio."""
    cycle = bool(summary.get("drive_cycle"))
    return [
        label,
        MISSING if cycle else _number(summary.get("stopping_distance_m"), "{:.3f}", " m"),
        MISSING if cycle else _number(summary.get("ideal_stopping_distance_m"), "{:.3f}", " m"),
        MISSING if cycle else _number(summary.get("distance_ratio"), "{:.4f}"),
        _number(summary.get("max_abs_slip_error"), "{:.3f}"),
        _seconds(summary.get("time_unstable_s")),
        other_cell(summary),
    ]


def other_cell(summary: dict) -> str:
    """The "other" column: what each kind of run shows beyond the common columns."""
    parts = []
    if summary.get("drive_cycle"):
        parts.append(f"distance driven {_number(summary.get('distance_driven_m'), '{:.1f}', ' m')}")
        parts.append("friction never used" if summary.get("friction_used") is False else
                     f"friction used ({_number(summary.get('friction_energy_moving_j'), '{:.0f}', ' J')} while moving)")
        error = summary.get("max_speed_error_mps")
        if _is_number(error):
            parts.append(f"speed error ≤ {error:.2f} m/s ({error / MPS_PER_MPH:.2f} mph)")
    elif summary.get("locked_start"):
        front, rear = summary.get("recovery_time_front_s"), summary.get("recovery_time_rear_s")
        text = f"both axles stable after **{_number(summary.get('recovery_time_s'), '{:.3f}', ' s')}**"
        if _is_number(front) and _is_number(rear):
            text += f" (front {front:.3f} / rear {rear:.3f} s)"
        parts.append(text)
    elif summary.get("surface") == "dry":
        ratio = summary.get("net_torque_ratio_rear_front")
        if _is_number(ratio):
            parts.append(f"rear/front net torque {ratio:.2f}")
    return "; ".join(parts)


def results_table(rows: list[tuple[str, dict]]) -> str:
    return _markdown([list(RESULTS_HEADER)] + [results_row(label, summary) for label, summary in rows])


def disturbance_table(laws: dict[str, dict]) -> str:
    """The comparison table: stopping distance, max slip error, max |S| per speed band, time unstable."""
    names = list(laws)
    summaries = list(laws.values())
    bands = (summaries[0].get("max_abs_s_by_speed") or []) if summaries else []
    band_label = "max \\|S\\|, V " + " / ".join(
        f"> {band['low_mps']:g}" if band.get("high_mps") is None else f"{band['low_mps']:g}–{band['high_mps']:g}"
        for band in bands) + " m/s"
    body = [
        ["stopping distance", *(_number(s.get("stopping_distance_m"), "{:.3f}", " m") for s in summaries)],
        ["max slip error", *(_number(s.get("max_abs_slip_error"), "{:.3f}") for s in summaries)],
    ]
    if bands:
        body.append([band_label, *(" / ".join(_number(band.get("max_abs_s"), "{:.3f}")
                                             for band in (s.get("max_abs_s_by_speed") or []))
                                   for s in summaries)])
    body.append(["time unstable", *(_seconds(s.get("time_unstable_s")) for s in summaries)])
    return _markdown([["", *names]] + body)


def _markdown(rows: list[list[str]]) -> str:
    header, *body = rows
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines).replace("|  |", "| |")


def _number(value, fmt: str, unit: str = "") -> str:
    return fmt.format(float(value)) + unit if _is_number(value) else MISSING


def _seconds(value) -> str:
    if not _is_number(value):
        return MISSING
    return "0 s" if float(value) == 0.0 else f"{float(value):.3f} s"


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and value == value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--verbose", action="store_true", help="echo each run's CLI output to stderr")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="results-table-") as work:
        try:
            rows, laws = collect(Path(work), verbose=args.verbose)
        except RunFailed as exc:
            print(f"results_table: {exc}", file=sys.stderr)
            return 1
    print(results_table(rows))
    print()
    print(disturbance_table(laws))
    return 0


if __name__ == "__main__":
    sys.exit(main())
