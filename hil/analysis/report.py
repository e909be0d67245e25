"""Markdown reports of a run folder (or of several runs side by side) and terminal tables.

A run folder holds ``trace.csv`` and ``summary.json`` (see :mod:`hil.run.runlog`), and
optionally ``timing.json`` ({"tick_latency_us": [...], "cycle_times_ms": {msg: [...]},
"expected_cycle_ms": {msg: ms}}). ``summary["us06_cycle_csv"]`` may name a
``time_s,speed_mph`` CSV of the whole US06 cycle (absolute, or relative to the run
folder or the working directory). ``summary["max_abs_s_by_speed"]`` (written by
`hil compare`) is a list of ``{"low_mps", "high_mps" (None = open), "max_abs_s"}``: the
largest |S| while braking in each speed band; it is shown after the max slip error.
``summary["frames"]`` is either flat (counter -> count) or per message (message ->
{"sent", "received", "dropped", "rejected"}); per message, the terminal prints one total
line (plus a line per message that lost frames) and report.md a table with a row per message.

A report.md has: the title, the paper cited by its full title (:data:`PAPER_TITLE`), the run
conditions (scenario, law, surface, seed, bus, clock, time scale, noise, disturbance, DBC, codec,
versions; "—" where the summary has no value, "none (hil sim)" for a run without a bus), the
metrics table with a definition of each metric under it, and every figure with its caption. A stop
reports stopping distance, ideal and ratio; a drive cycle the distance driven; the recovery time
is "—" unless the run started locked. Metrics an older summary lacks are computed from the trace.
A comparison report also says that the disturbance was applied to every law compared.
"""
from __future__ import annotations

import csv
import json
import math
import zlib
from pathlib import Path

import numpy as np

from hil.errors import HilError
from hil.analysis import metrics
from hil.analysis.conditions import interpreter_label, steal_label
from hil.analysis.figures import (COMPARISON_FIGURE_NAMES, FIGURE_NAMES, MAX_PLOT_ROWS, figure_caption, make_comparison_figures,
                                  make_figures, run_title)
from hil.run.runlog import TRACE_COLUMNS, read_summary, read_trace, trace_file

PAPER_TITLE = ("Sliding Mode Wheel Slip Control for Regenerative Braking of an All Wheel Drive "
               "Electric Vehicle")
MPS_PER_MPH = 0.44704
_FIGURE_KEYS = ("wheel_radius_m", "slip_opt", "motor_peak_torque_nm", "gear_ratio")
_TIMING_KEYS = (
    ("tick latency p50", "tick_latency_p50_us", "µs", 1.0, "{:.1f}"),
    ("tick latency p99", "tick_latency_p99_us", "µs", 1.0, "{:.1f}"),
    ("cycle jitter p99", "cycle_jitter_p99_us", "µs", 1.0, "{:.1f}"),
    ("deadline misses", "deadline_misses", "", 1.0, "{:d}"),
)
# (label, summary key, unit, scale, format): the metrics of hil.analysis.metrics.summarize.
_STOP_ROWS = (
    ("stopping distance", "stopping_distance_m", "m", 1.0, "{:.3f}"),
    ("ideal stopping distance", "ideal_stopping_distance_m", "m", 1.0, "{:.3f}"),
    ("distance ratio", "distance_ratio", "", 1.0, "{:.3f}"),
    ("stop time", "stop_time_s", "s", 1.0, "{:.3f}"),
)
_DRIVE_CYCLE_ROWS = (
    ("distance driven", "distance_driven_m", "m", 1.0, "{:.1f}"),
)
_METRIC_ROWS = (
    ("regenerated energy", "regen_energy_j", "kJ", 1e-3, "{:.2f}"),
    ("friction energy", "friction_energy_j", "kJ", 1e-3, "{:.2f}"),
    ("friction energy while moving", "friction_energy_moving_j", "kJ", 1e-3, "{:.2f}"),
    ("max slip error", "max_abs_slip_error", "", 1.0, "{:.4f}"),
    ("time unstable", "time_unstable_s", "s", 1.0, "{:.3f}"),
    ("recovery time", "recovery_time_s", "s", 1.0, "{:.3f}"),
    ("friction used", "friction_used", "", 1.0, "{}"),
    ("peak deceleration", "peak_decel_mps2", "m/s²", 1.0, "{:.2f}"),
    ("rear/front net torque ratio", "net_torque_ratio_rear_front", "", 1.0, "{:.3f}"),
    ("max speed estimate error", "max_speed_estimate_error", "%", 100.0, "{:.2f}"),
    ("speed probes", "speed_probes", "", 1.0, "{:d}"),
    ("road-friction tracking time", "friction_tracking_s", "s", 1.0, "{:.3f}"),
    ("time with the wrong road assumed", "friction_wrong_s", "s", 1.0, "{:.3f}"),
    ("recovery after a road change", "jump_recovery_s", "s", 1.0, "{:.3f}"),
    ("net torque tracking error", "net_torque_tracking_rms_nm", "N·m", 1.0, "{:.0f}"),
    ("net torque tracking error, friction rise", "net_torque_tracking_rise_rms_nm", "N·m", 1.0, "{:.0f}"),
    ("motor share of the friction rise", "motor_share_friction_rise", "%", 100.0, "{:.1f}"),
)
_OPTIONAL_KEYS = ("friction_energy_moving_j", "net_torque_ratio_rear_front", "max_speed_estimate_error",
                  "speed_probes", "jump_recovery_s", "friction_tracking_s", "friction_wrong_s", "net_torque_tracking_rms_nm",
                  "net_torque_tracking_rise_rms_nm", "motor_share_friction_rise")   # rows only when the summary has them
_FRAME_COUNTERS = ("sent", "received", "dropped", "rejected")
_MISSING = "—"


def _definitions() -> dict[str, str]:
    """label -> what the metric means (printed under the tables that show it)."""
    stop_v = f"{metrics.STOP_SPEED_MPS:g} m/s"
    min_v = f"{metrics.SLIP_CONTROL_MIN_SPEED_MPS:g} m/s"
    settle = f"{metrics.SETTLE_TIME_S:g} s"
    counted = f"counted while V > {min_v} (below it the ECU hands over to the pedal-only hold) and after the first {settle}"
    return {
        "stopping distance": f"distance travelled until V last falls to {stop_v} (interpolated between ticks).",
        "ideal stopping distance": "both axles at the tyre-curve peak the whole way, plus drag, from the same "
                                   "vehicle and surface parameters.",
        "distance ratio": "stopping distance / ideal stopping distance.",
        "stop time": f"time until V last falls to {stop_v}.",
        "distance driven": "distance travelled over the whole drive cycle.",
        "regenerated energy": "energy into the battery, ∫ max(0, −V_b·i_batt) dt.",
        "friction energy": "all the energy the friction brakes dissipated, including any hold at standstill.",
        "friction energy while moving": f"the part of the friction energy dissipated while V > {stop_v}.",
        "max slip error": "the largest absolute slip error |λ_ref − λ| over both axles (true slip, not normalised; "
                          f"the slip figures are normalised by |λ_opt|), while the brake pedal is pressed, {counted}.",
        "max |S|": "the largest |S| = |λ_ref − λ_meas| over both axles in each speed band while the brake pedal is "
                   f"pressed, after the first {settle}.",
        "time unstable": "time with either axle beyond the tyre-curve peak (|λ| > |λ_opt|, outside the stable "
                         f"region), {counted}.",
        "recovery time": "only for a locked start (both axles at λ = −1, the `locked` scenario): the time until "
                         "both axles' |λ| have first come inside the stable region |λ| ≤ |λ_opt| (the later axle); "
                         "— for any other start.",
        "friction used": f"yes when the friction brakes dissipated more than {metrics.FRICTION_USED_MIN_ENERGY_J:g} J "
                         f"while V > {stop_v} (friction energy while moving); a hold at standstill does not count.",
        "peak deceleration": "the largest tick-to-tick −ΔV/Δt.",
        "rear/front net torque ratio": "mean rear over mean front net torque request during SMC braking above "
                                       f"{metrics.TORQUE_RATIO_MIN_SPEED_MPS:g} m/s after the first {settle} "
                                       "(with equal slip on both axles it follows the axle loads).",
        "max speed error": "the largest |V − V_target| against the driver's target speed.",
        "max speed estimate error": "with --estimation on: the largest |V_est − V|/V of the ECU's speed estimate "
                                    "while braking above 5 m/s.",
        "recovery after a road change": "on a road of pieces (--surface A:B@X or A:B@X/L): the longest time from "
                                        "a surface change until both axles are back inside the new piece's stable "
                                        "region |λ| ≤ |λ_opt| for good (within 2 s, V > 1 m/s).",
        "road-friction tracking time": "with --estimation on: the longest time from the start of braking or a "
                                       "change of the road under the car until the μ_max the ECU assumes (its "
                                       "estimate) equals the road's for good (within 2 s, V > 1 m/s).",
        "time with the wrong road assumed": "with --estimation on: the total braking time (V > 1 m/s) in which the "
                                            "ECU's estimated μ_max differed from the road's under the car.",
        "speed probes": "with --estimation on: how often the speed estimator released the rear axle to "
                        "re-measure V from its freely rolling wheel.",
        "net torque tracking error": "with --actuators lagged, --lag-fill or --mismatch: the RMS of the applied "
                                     "net axle torque g·τ_m − τ_b (the actuators' output) minus the net torque the "
                                     f"ECU asked, both axles, in slip control above {min_v}.",
        "net torque tracking error, friction rise": "the same over the first 0.1 s of braking (the friction brake's "
                                                    "dead time and rise).",
        "motor share of the friction rise": "the motors' share of the braking torque applied at the axles over the "
                                            "first 0.1 s of braking.",
        "tick latency": "the ECU's wall-clock time per control tick for decode + control + encode "
                        "(50th / 99th percentile).",
        "cycle jitter p99": "99th percentile of |wake-up time − deadline| of the ECU's control ticks against its "
                            "wall-clock schedule.",
        "deadline misses": "control ticks (ECU + plant) that started more than half a wall-clock period late.",
        "frames": "per message: sent by its node; received, dropped (counter jumps) and rejected (bad CRC, "
                  "repeated counter, malformed) at its receiver.",
    }


def build_report(run_dir: Path) -> Path:
    """(Re)build the figures of ``run_dir`` and write ``run_dir/report.md``; returns its path."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise HilError(f"run folder not found: {run_dir}")
    summary = load_summary(run_dir / "summary.json")
    rows = summary.get("trace_rows")
    if "trace_decimate" in summary and _is_number(rows) and rows > MAX_PLOT_ROWS:
        # a long streamed run: its summary was computed from every tick on the way; the figures need
        # only every k-th row, read without parsing the others
        step = -(-int(rows) // MAX_PLOT_ROWS)
        trace = load_trace(trace_file(run_dir), every=step)
    else:
        step = 1
        trace = load_trace(trace_file(run_dir))
        summary = with_trace_metrics(summary, trace)
    timing = _load_timing(run_dir / "timing.json")
    cycle = _load_us06(summary.get("us06_cycle_csv"), run_dir)
    written = {path.stem for path in make_figures(run_dir, trace, summary, timing=timing, us06_cycle=cycle,
                                                  row_step=step)}

    lines = [f"# Run report: {run_title(summary)}", "", _paper_line(summary.get("controller")), ""]
    faults = controller_fault_lines(summary)
    if faults:
        lines += ["## Controller faults", "", *(f"- {line}" for line in faults), ""]
    lines += ["## Run conditions", ""]
    lines += _markdown_table(["condition", "value"], [[label, value] for label, value in condition_rows(summary)])
    per_message = _per_message_frames(summary.get("frames"))
    rows = _rows(summary, frames="none" if per_message else "full")
    lines += ["", "## Metrics", ""]
    lines += _markdown_table(["quantity", "value"], [[label, f"{value} {unit}".rstrip()] for label, value, unit in rows])
    lines += [""] + _definition_lines([label for label, _, _ in rows])
    lines += _per_cycle_lines(summary)
    if summary.get("faults"):
        from hil.analysis.faultreport import fault_lines

        end_s = float(trace["time_s"][-1]) if len(trace["time_s"]) else 0.0
        lines += ["", "## Faults and the ECU's reaction", "", *fault_lines(summary, end_s)]
    if per_message:
        lines += ["", "## frame counters", ""]
        lines += _markdown_table(["message", *_FRAME_COUNTERS], _frame_table(per_message, total=True))
        lines += ["", f"- **frames**: {_definitions()['frames']}"]
    names = tuple(name for name in FIGURE_NAMES if name in written)
    lines += ["", "## Figures", ""] + _figure_links(run_dir, names, summary, level=3)
    path = run_dir / "report.md"
    path.write_text("\n".join(lines).rstrip("\n") + "\n")
    return path


PER_CYCLE_HEADER = ["cycle", "start [s]", "distance [m]", "regenerated [kJ]", "friction [kJ]", "max slip error",
                    "SOC at end [%]"]


def per_cycle_rows(summary: dict) -> list[list[str]]:
    """The per-cycle table of a drive-cycle run (``summary["per_cycle"]``) with a totals row; [] without one."""
    cycles = summary.get("per_cycle") or []
    if not cycles:
        return []

    def row(label, start, distance, regen, friction, slip, soc):
        return [label, start, f"{distance:.1f}", f"{regen / 1e3:.1f}", f"{friction / 1e3:.2f}", f"{slip:.4f}",
                f"{soc * 100:.2f}"]

    rows = [row(str(c["cycle"]), f"{c['start_s']:.1f}", c["distance_driven_m"], c["regen_energy_j"],
                c["friction_energy_j"], c["max_abs_slip_error"], c["soc_end"]) for c in cycles]
    rows.append(row("total", "", sum(c["distance_driven_m"] for c in cycles), summary["regen_energy_j"],
                    summary["friction_energy_j"], summary["max_abs_slip_error"], cycles[-1]["soc_end"]))
    return rows


def _per_cycle_lines(summary: dict) -> list[str]:
    rows = per_cycle_rows(summary)
    if not rows:
        return []
    return (["", "## Per drive cycle", ""] + _markdown_table(PER_CYCLE_HEADER, rows)
            + ["", "- **per drive cycle**: distance driven, energy into the battery and dissipated by the friction "
                   "brakes (each step counted in the cycle it starts in), the largest slip error while braking "
                   "(as in the metrics above) and the SOC on the cycle's last tick; the total row is the whole run's."])


def build_comparison_report(out_dir: Path, runs: dict[str, tuple[dict[str, np.ndarray], dict]]) -> Path:
    """Write ``out_dir/report.md``: one table column per run and the overlaid figures."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    make_comparison_figures(out_dir, runs)
    names = list(runs)
    summaries = {name: summary for name, (_, summary) in runs.items()}
    lines = [f"# Comparison: {' vs '.join(names)}", ""] + _comparison_preamble(summaries)
    lines += ["## Metrics", ""]
    cells = _comparison_cells(summaries)
    lines += _markdown_table(["quantity", *names], cells)
    lines += [""] + _definition_lines([row[0] for row in cells])
    first = next(iter(summaries.values()), {})
    lines += ["", "## Figures", ""] + _figure_links(out_dir, COMPARISON_FIGURE_NAMES, first, run_names=tuple(names),
                                                    level=3)
    path = out_dir / "report.md"
    path.write_text("\n".join(lines).rstrip("\n") + "\n")
    return path


def build_grouped_comparison_report(
    out_dir: Path, groups: dict[str, dict[str, tuple[dict[str, np.ndarray], dict]]]
) -> Path:
    """Several comparisons in one ``out_dir/report.md`` (e.g. group = surface, run = law).

    One table with a column per (group, run), then per group its overlaid figures, written
    to ``out_dir/<group>/``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    columns = {f"{group} {name}": summary
               for group, runs in groups.items() for name, (_, summary) in runs.items()}
    names = list(next(iter(groups.values()), {}))
    lines = [f"# Comparison: {' vs '.join(names)} on {', '.join(groups)}", ""] + _comparison_preamble(columns)
    lines += ["## Metrics", ""]
    cells = _comparison_cells(columns)
    lines += _markdown_table(["quantity", *columns], cells)
    lines += [""] + _definition_lines([row[0] for row in cells])
    for group, runs in groups.items():
        make_comparison_figures(out_dir / group, runs)
        first = next(iter(runs.values()))[1] if runs else {}
        lines += ["", f"## {group}", ""]
        lines += _figure_links(out_dir / group, COMPARISON_FIGURE_NAMES, first, run_names=tuple(runs),
                               prefix=f"{group}/", level=3)
    path = out_dir / "report.md"
    path.write_text("\n".join(lines).rstrip("\n") + "\n")
    return path


def format_summary_table(summary: dict) -> str:
    """A short aligned plain-text table of the run's metrics, for the terminal.

    Per-message frame counters are condensed to one total line, plus one line for each
    message that dropped or rejected frames (or was received fewer times than sent).
    """
    per_message = _per_message_frames(summary.get("frames"))
    rows = _rows(summary, frames="none" if per_message else "full")
    label_w = max(len(label) for label, _, _ in rows)
    value_w = max(len(value) for _, value, _ in rows)
    lines = [f"{label.ljust(label_w)}  {value.rjust(value_w)} {unit}".rstrip() for label, value, unit in rows]
    if per_message:
        lines += _frame_lines(per_message)
    lines += controller_fault_lines(summary)
    return "\n".join(lines)


def controller_fault_lines(summary: dict) -> list[str]:
    """One line per kind of controller fault the ECU contained (summary ``controller_faults``); none: []."""
    record = summary.get("controller_faults")
    if not isinstance(record, dict) or not any((record.get("faults") or {}).values()):
        return []
    name = record.get("name", summary.get("controller"))
    meaning = {"raised": "raised an exception", "bad_output": "returned no valid ControllerOutput",
               "non_finite": "returned a NaN/inf command", "out_of_range": "returned a command outside the DBC range"}
    action = {"out_of_range": "clamped"}
    lines = []
    for kind, count in record["faults"].items():
        if count:
            first = record.get("first", {}).get(kind, "")
            lines.append(f"controller fault: {name} {meaning.get(kind, kind)} in {count} tick(s), "
                         f"{action.get(kind, 'ECU safe state')}; first at {first}")
    return lines


def format_comparison_table(rows: dict[str, dict]) -> str:
    """Aligned plain-text table with one column per run (``rows`` = run name -> summary)."""
    return _text_table([["", *rows], *_comparison_cells(rows)], header=True)


def summary_rows(summary: dict) -> list[tuple[str, str]]:
    """(label, formatted value with unit) rows: metrics, then timing and frame counters if present."""
    return [(label, f"{value} {unit}".rstrip()) for label, value, unit in _rows(summary)]


def condition_rows(summary: dict) -> list[tuple[str, str]]:
    """(label, value) rows of the run conditions for the report header; "—" where the summary has no value."""
    noise = summary.get("noise")
    sigma = summary.get("noise_relative_sigma")
    if noise is True:
        noise_text = f"on, relative σ {float(sigma) * 100:g} % of the slip" if _is_number(sigma) else "on"
    else:
        noise_text = "off" if noise is False else _MISSING
    disturbance = summary.get("disturbance_nm")
    if _is_number(disturbance):
        disturbance_text = f"{float(disturbance):g} N·m per axle" if disturbance else "none"
    else:
        disturbance_text = _MISSING
    time_scale = summary.get("time_scale")
    versions = summary.get("versions")
    if isinstance(versions, dict) and versions:
        versions_text = ", ".join(f"{name} {version}" for name, version in versions.items())
    else:
        versions_text = _MISSING
    rows = [
        ("scenario", _text(summary.get("scenario"))),
        ("law", _text(summary.get("controller"))),
        ("surface", _text(summary.get("surface"))),
        ("seed", _text(summary.get("seed"))),
        ("bus", _text(summary["bus"]) if summary.get("bus") is not None else "none (hil sim)"),
        ("clock", _text(summary.get("clock"))),
        ("time scale", f"{float(time_scale):g}" if _is_number(time_scale) else _MISSING),
        ("noise", noise_text),
        ("disturbance", disturbance_text),
        ("DBC", _text(summary.get("dbc"))),
        ("codec", _text(summary.get("codec"))),
        ("versions", versions_text),
    ]
    if summary.get("secoc") is not None:
        rows.insert(-1, ("SecOC", _text(summary["secoc"])))
    if isinstance(summary.get("interpreter"), dict):   # two processes: each node's interpreter (hil.run.interpreter)
        rows.append(("interpreter", _interpreter_text(summary["interpreter"])))
    if "host_steal" in summary:   # a run over the wall clock: the hypervisor's steal time in it (hil.run.steal)
        rows.append(("host steal", _steal_text(summary["host_steal"])))
    if isinstance(summary.get("quantized"), bool):
        rows.append(("signals quantised to the DBC", "yes" if summary["quantized"] else "no"))
    return rows


def _interpreter_text(nodes: dict) -> str:
    """``CPython 3.11.2 (libpython static)`` when every node ran on one interpreter, else each node's."""
    labels = {kind: interpreter_label(interpreter) for kind, interpreter in nodes.items() if isinstance(interpreter, dict)}
    if not labels:
        return _MISSING
    if len(set(labels.values())) == 1:
        return next(iter(labels.values()))
    return "; ".join(f"{kind} {text}" for kind, text in labels.items())


def _steal_text(record) -> str:
    """``310 ms over 8.4 s (1.9 % of the machine's CPU time)``; the missing mark for a record that is not one."""
    if not isinstance(record, dict) or not all(_is_number(record.get(key)) for key in ("steal_ms", "wall_s", "share")):
        return _MISSING
    return steal_label(record)


def with_trace_metrics(summary: dict, trace: dict[str, np.ndarray]) -> dict:
    """``summary`` plus the metrics it lacks, computed from ``trace`` (a run folder written before a
    metric existed); the values the summary has are kept as recorded."""
    ideal = summary.get("ideal_stopping_distance_m")
    computed = metrics.summarize(trace, slip_opt=float(summary["slip_opt"]),
                                 ideal_stopping_distance_m=float(ideal) if _is_number(ideal) else 0.0,
                                 estimation=summary.get("estimation") is True)
    return {**computed, **summary}


def is_drive_cycle(summary: dict) -> bool:
    """The summary's own ``drive_cycle``; for older summaries, a US06 window means a drive cycle."""
    if isinstance(summary.get("drive_cycle"), bool):
        return summary["drive_cycle"]
    return summary.get("window_start_s") is not None or bool(summary.get("us06_cycle_csv"))


def is_locked_start(summary: dict) -> bool:
    """The summary's own ``locked_start``; for older summaries, the ``locked`` scenario."""
    if isinstance(summary.get("locked_start"), bool):
        return summary["locked_start"]
    return summary.get("scenario") == "locked"


def _rows(summary: dict, frames: str = "full") -> list[tuple[str, str, str]]:
    """(label, value, unit) rows; ``frames`` = "full" (every counter, flattened) or "none".

    A stop shows its stopping distance, ideal and ratio; a drive cycle the distance driven.
    The recovery time is "—" unless the run started locked.
    """
    rows = []
    for label, key, unit, scale, fmt in (_DRIVE_CYCLE_ROWS if is_drive_cycle(summary) else _STOP_ROWS):
        rows.append((label, _format(summary.get(key), scale, fmt), unit))
    for label, key, unit, scale, fmt in _METRIC_ROWS:
        if key in _OPTIONAL_KEYS and key not in summary:
            continue
        value = summary.get(key)
        if key == "recovery_time_s" and not is_locked_start(summary):
            value = None
        rows.append((label, _format(value, scale, fmt), unit))
        if key == "max_abs_slip_error":
            rows += _band_rows(summary.get("max_abs_s_by_speed"))
        if key == "recovery_time_s" and value is not None:
            front, rear = summary.get("recovery_time_front_s"), summary.get("recovery_time_rear_s")
            if _is_number(front) and _is_number(rear):
                rows.append(("recovery time front / rear", f"{front:.3f} / {rear:.3f}", "s"))
    if summary.get("max_speed_error_mps") is not None:
        rows.append(("max speed error", _format(summary["max_speed_error_mps"], 1.0, "{:.3f}"), "m/s"))
    rows += [(label, _format(summary[key], scale, fmt), unit)
             for label, key, unit, scale, fmt in _TIMING_KEYS if key in summary]
    if summary.get("secoc"):
        rows.append(("SecOC", str(summary["secoc"]), ""))
    frames_value = summary.get("frames")
    if isinstance(frames_value, dict) and frames == "full":
        rows += [(f"frames {name}", str(value), "") for name, value in _flatten(frames_value)]
    return [(label, value, "" if value == _MISSING else unit) for label, value, unit in rows]


def _definition_lines(labels: list[str]) -> list[str]:
    """A bullet per metric shown (in table order): what it means."""
    definitions = _definitions()
    lines, seen = [], set()
    for label in labels:
        matches = [name for name in definitions
                   if label == name or label.startswith(name + " ") or label.startswith(name + ",")]
        key = max(matches, key=len) if matches else None   # "friction energy while moving" before "friction energy"
        if key is None and label.startswith("frames "):
            key = "frames"
        if key is None or key in seen:
            continue
        seen.add(key)
        lines.append(f"- **{key}**: {definitions[key]}")
    return ["Definitions:", ""] + lines if lines else []


ABS_LINE = ("the rule-based ABS baseline (`--controller abs`, controller/abs.py): the Bosch wheel-deceleration/slip "
            "threshold cycle (build, hold, release on −a, +a, +A and λ₁) per axle, not told μ, its axle torque through "
            "the same torque split (Eq. 23-24); its slip error is measured against the SMC's reference (Eq. 13-15)")


def _paper_line(law) -> str:
    laws = {"proposed": "the proposed law, Ṡ = −(η/V)·sat(S/φ), Eq. 17",
            "traditional": "the traditional law, Ṡ = −η·sat(S/φ), Eq. 18"}
    from controller.params import LAWS

    if law == "external ECU":
        return ("Controller: an external ECU on the bus (not the rig's); the plant's side is the whole record, and "
                "the controller's terms (slip reference, sliding variable, u_SMC, net torque, mode) are absent.")
    if law == "abs":
        return f"Controller: {ABS_LINE}."
    if law is not None and law not in LAWS:
        return f"Controller: `{law}` (a controller plugged in through `--controller`)."
    which = f" ({laws[law]})" if law in laws else ""
    return (f"Controller: the sliding-mode wheel-slip controller of “{PAPER_TITLE}”{which}; slip is "
            "normalised by |λ_opt| in the figures, torques by τ_peak·G.")


def _comparison_preamble(summaries: dict[str, dict]) -> list[str]:
    """The paper line, the shared conditions (one line and a table) and the both-laws disturbance sentence."""
    lines = [f"Controllers: the sliding-mode wheel-slip laws of “{PAPER_TITLE}” "
             "(proposed: Ṡ = −(η/V)·sat(S/φ), Eq. 17; traditional: Ṡ = −η·sat(S/φ), Eq. 18), "
             "run one after the other on the same plant.", ""]
    if any(summary.get("controller") == "abs" for summary in summaries.values()):
        lines += [f"Baseline `abs`: {ABS_LINE}.", ""]
    conditions = _common_conditions(list(summaries.values()))
    if conditions:
        lines += [conditions, ""]
    lines += [_disturbance_sentence(summaries), ""]
    lines += ["## Run conditions", ""]
    per_run = [dict(condition_rows(summary)) for summary in summaries.values()]
    rows = []
    for label in (per_run[0] if per_run else {}):
        values = [conditions_of.get(label, _MISSING) for conditions_of in per_run]
        rows.append([label, " / ".join(dict.fromkeys(values))])   # differing values in run order
    lines += _markdown_table(["condition", "value"], rows) + [""]
    return lines


def _disturbance_sentence(summaries: dict[str, dict]) -> str:
    values = [summary.get("disturbance_nm") for summary in summaries.values()]
    names = " and ".join(summaries) if len(summaries) <= 2 else ", ".join(summaries)
    if values and all(_is_number(value) for value in values) and len(set(values)) == 1:
        if float(values[0]):
            return (f"The disturbance, an unknown torque of {float(values[0]):g} N·m on each axle that the "
                    f"controller does not model, was applied to both laws ({names}), with the same scenario, "
                    "surface, seed and slip noise.")
        return f"No disturbance was applied to either law ({names}); same scenario, surface, seed and slip noise."
    return "The runs differ in their disturbance: " + "; ".join(
        f"{name}: {_text(value)} N·m" for name, value in zip(summaries, values)) + "."


def _band_rows(bands) -> list[tuple[str, str, str]]:
    """One row per speed band of ``summary["max_abs_s_by_speed"]`` (see the module docstring)."""
    if not isinstance(bands, list):
        return []
    rows = []
    for band in bands:
        low, high = band.get("low_mps"), band.get("high_mps")
        where = f"V > {low:g} m/s" if high is None else f"V {low:g}–{high:g} m/s"
        rows.append((f"max |S|, {where}", _format(band.get("max_abs_s"), 1.0, "{:.4f}"), ""))
    return rows


def _per_message_frames(frames) -> dict[str, dict] | None:
    """``frames`` if it maps every message to a dict of counters, else None."""
    if isinstance(frames, dict) and frames and all(isinstance(value, dict) for value in frames.values()):
        return frames
    return None


def _frame_table(per_message: dict[str, dict], *, total: bool) -> list[list[str]]:
    rows = [[name, *(str(counts.get(key, 0)) for key in _FRAME_COUNTERS)] for name, counts in per_message.items()]
    if total:
        rows.append(["total", *(str(_frame_total(per_message, key)) for key in _FRAME_COUNTERS)])
    return rows


def _frame_total(per_message: dict[str, dict], key: str) -> int:
    return sum(int(counts.get(key, 0) or 0) for counts in per_message.values())


def _frame_lines(per_message: dict[str, dict]) -> list[str]:
    """One total line, then a line for each message that lost frames (dropped, rejected, or not all received)."""
    def counts_text(get) -> str:
        return ", ".join(f"{get(key)} {key}" for key in _FRAME_COUNTERS)

    lines = [f"frames: {counts_text(lambda key: _frame_total(per_message, key))} ({len(per_message)} messages)"]
    for name, counts in per_message.items():
        get = lambda key, counts=counts: int(counts.get(key, 0) or 0)  # noqa: E731
        if get("dropped") or get("rejected") or get("received") < get("sent"):
            lines.append(f"  {name}: {counts_text(get)}")
    return lines


def _common_conditions(summaries: list[dict]) -> str:
    """'scenario emergency · seed 1 · ...': the run conditions every summary shares."""
    def shared(key):
        values = [summary.get(key) for summary in summaries]
        return values[0] if values and all(value == values[0] for value in values) else None

    parts = []
    for label, key in (("scenario", "scenario"), ("surface", "surface"), ("seed", "seed")):
        if shared(key) is not None:
            parts.append(f"{label} {shared(key)}")
    disturbance = shared("disturbance_nm")
    if _is_number(disturbance):
        parts.append(f"disturbance {float(disturbance):g} N·m per axle" if disturbance else "no disturbance")
    noise = shared("noise")
    if isinstance(noise, bool):
        sigma = shared("noise_relative_sigma")
        parts.append(f"slip noise {float(sigma) * 100:g} %" if noise and _is_number(sigma) else
                     "slip noise on" if noise else "no slip noise")
    return " · ".join(parts)


def load_trace(path: Path, every: int = 1) -> dict[str, np.ndarray]:
    """Read ``trace.csv`` or ``trace.csv.gz`` (every k-th row and the last with ``every``); a missing or
    malformed file is a :class:`HilError` naming it."""
    if not path.is_file():
        raise HilError(f"{path}: no such file")
    try:
        trace = read_trace(path, every=every)
    except (ValueError, StopIteration, OSError, EOFError, zlib.error) as exc:
        raise HilError(f"{path}: malformed trace ({exc})") from None
    missing = [name for name in TRACE_COLUMNS if name not in trace]
    if missing:
        raise HilError(f"{path}: missing columns {', '.join(missing)}")
    if len(trace["time_s"]) == 0:
        raise HilError(f"{path}: trace has no rows")
    return trace


def load_summary(path: Path) -> dict:
    """Read ``summary.json``; missing, not JSON, or lacking the figure keys -> :class:`HilError`."""
    if not path.is_file():
        raise HilError(f"{path}: no such file")
    try:
        summary = read_summary(path)
    except (ValueError, OSError) as exc:
        raise HilError(f"{path}: malformed summary ({exc})") from None
    if not isinstance(summary, dict):
        raise HilError(f"{path}: malformed summary (expected a JSON object)")
    missing = [key for key in _FIGURE_KEYS if not _is_number(summary.get(key))]
    if missing:
        raise HilError(f"{path}: malformed summary (missing or non-numeric {', '.join(missing)})")
    return summary


def _load_timing(path: Path) -> dict | None:
    if not path.is_file():
        return None
    try:
        raw = json.loads(path.read_text())
        return {
            "tick_latency_summary_us": raw.get("tick_latency_summary_us"),
            "cycle_time_summary_ms": dict(raw.get("cycle_time_summary_ms") or {}),
            "tick_latency_us": np.asarray(raw.get("tick_latency_us", []), dtype=float),
            "cycle_times_ms": {str(name): np.asarray(values, dtype=float)
                               for name, values in dict(raw.get("cycle_times_ms", {})).items()},
            "expected_cycle_ms": {str(name): float(value)
                                  for name, value in dict(raw.get("expected_cycle_ms", {})).items()},
            "wall_per_simulated_s": float(raw.get("wall_per_simulated_s", 1.0)),
        }
    except (ValueError, TypeError, AttributeError, OSError) as exc:
        raise HilError(f"{path}: malformed timing ({exc})") from None


def _load_us06(name, run_dir: Path) -> tuple[np.ndarray, np.ndarray] | None:
    if not name:
        return None
    candidate = Path(name)
    if not candidate.is_absolute() and (run_dir / candidate).is_file():
        candidate = run_dir / candidate
    if not candidate.is_file():
        raise HilError(f"{candidate}: no such file (us06_cycle_csv in summary.json)")
    try:
        with open(candidate, newline="") as handle:
            rows = list(csv.DictReader(handle))
        time_s = np.array([float(row["time_s"]) for row in rows])
        speed_mps = np.array([float(row["speed_mph"]) for row in rows]) * MPS_PER_MPH
    except (KeyError, ValueError, TypeError, OSError) as exc:
        raise HilError(f"{candidate}: malformed drive cycle, need time_s,speed_mph ({exc})") from None
    return time_s, speed_mps


def _comparison_cells(summaries: dict[str, dict]) -> list[list[str]]:
    per_run = [dict(summary_rows(summary)) for summary in summaries.values()]
    labels: list[str] = []
    for rows in per_run:
        labels += [label for label in rows if label not in labels]
    return [[label, *(rows.get(label, "—") for rows in per_run)] for label in labels]


def _format(value, scale: float, fmt: str) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if fmt == "{:d}" and _is_number(value):
        return str(int(value))
    if _is_number(value):
        return fmt.format(float(value) * scale)
    return str(value)


def _is_number(value) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(float(value)))


def _flatten(mapping: dict, prefix: str = "") -> list[tuple[str, object]]:
    items = []
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            items += _flatten(value, prefix=f"{name}.")
        else:
            items.append((name, value))
    return items


def _markdown_table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(cell).replace("|", "\\|") for cell in row) + " |" for row in rows]
    return lines


def _text_table(rows: list[list[str]], header: bool = False) -> str:
    widths = [max(len(str(row[col])) for row in rows) for col in range(len(rows[0]))]
    lines = []
    for index, row in enumerate(rows):
        cells = [str(row[0]).ljust(widths[0])] + [str(cell).rjust(w) for cell, w in zip(row[1:], widths[1:])]
        lines.append("  ".join(cells).rstrip())
        if header and index == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _figure_links(folder: Path, names: tuple[str, ...], summary: dict, *, run_names: tuple[str, ...] = (),
                  prefix: str = "", level: int = 2) -> list[str]:
    """Headed image links to the figures that exist in ``folder`` (linked as ``prefix + name.png``),
    each followed by its caption (:func:`hil.analysis.figures.figure_caption`)."""
    lines = []
    for name in names:
        if (folder / f"{name}.png").is_file():
            caption = figure_caption(name, summary, run_names)
            lines += [f"{'#' * level} {name.replace('_', ' ')}", "", f"![]({prefix}{name}.png)", "",
                      f"*Figure ({name.replace('_', ' ')}).* {caption}", ""]
    return lines


def _text(value) -> str:
    return _MISSING if value is None or value == "" else str(value)
