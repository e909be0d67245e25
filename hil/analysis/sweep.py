"""The outputs of a sweep: results.csv, sweep.json, the figures its varied parameters call for, report.md.

Figures (each only when the sweep varies what it needs):

- ``heatmap_ratio.png``: the worst (largest) stopping-distance ratio over the first two varied
  parameters, worst case over everything else; the best cell (the calibration) marked;
- ``ratio_distribution.png``: the distribution of the ratio over seeds / Monte Carlo draws;
- ``slip_error_vs_disturbance.png``: max slip error against the disturbance, per surface.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from hil.analysis.metrics import summarize

# metric columns: summarize()'s keys (the names of summary.json), then the simulated time of the case
METRIC_COLUMNS = tuple(summarize({"time_s": np.array([0.0, 0.002]), "speed_mps": np.array([1.0, 0.0]),
                                  "distance_m": np.array([0.0, 0.001]), "slip_front": np.zeros(2),
                                  "slip_rear": np.zeros(2), "slip_ref_front": np.zeros(2),
                                  "slip_ref_rear": np.zeros(2), "brake_pedal": np.ones(2),
                                  "battery_voltage_v": np.ones(2), "battery_current_a": np.zeros(2),
                                  "friction_power_w": np.zeros(2), "mode": np.zeros(2),
                                  "torque_net_front_nm": np.zeros(2), "torque_net_rear_nm": np.zeros(2),
                                  "speed_ref_mps": np.full(2, np.nan)},
                                 slip_opt=-0.1, ideal_stopping_distance_m=1.0)) + ("simulated_s",)
# the figures of `hil sim`'s options and roads (cases on the scalar core): columns when some row has them
OPTION_METRIC_COLUMNS = ("jump_recovery_s", "max_speed_estimate_error", "speed_probes", "friction_tracking_s",
                         "friction_wrong_s", "net_torque_tracking_rms_nm", "net_torque_tracking_rise_rms_nm",
                         "motor_share_friction_rise")


def parameter_columns(spec) -> list[str]:
    names = list(spec.grid) + [name for name in spec.mc_distributions if name not in spec.grid]
    if spec.mc_cases and "seed" not in names:
        names.append("seed")
    return names


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_results_csv(path: Path, columns: list[str], rows: list[dict]) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_cell(row.get(column)) for column in columns])


def write_sweep_outputs(out: Path, spec, rows: list[dict], record: dict) -> dict:
    """results.csv, sweep.json, figures and report.md into ``out`` (each via a temporary file); the record
    as written to sweep.json (with its figures and calibration)."""
    columns = ["case", *parameter_columns(spec), *METRIC_COLUMNS]
    columns += [name for name in OPTION_METRIC_COLUMNS if any(name in row for row in rows)]
    rows = sorted(rows, key=lambda row: row["case"])
    _atomic(out / "results.csv", lambda p: write_results_csv(p, columns, rows))
    figures = write_figures(out, spec, rows)
    calibration = best_cell(spec, rows)
    record = {**record, "figures": figures, "calibration": calibration}
    _atomic(out / "sweep.json", lambda p: p.write_text(json.dumps(record, indent=2, default=str) + "\n"))
    _atomic(out / "report.md", lambda p: p.write_text(build_report(spec, rows, record)))
    return record


def _atomic(path: Path, write) -> None:
    temporary = path.with_name(path.name + ".tmp")
    write(temporary)
    temporary.replace(path)


def _ratio(row) -> float:
    value = row.get("distance_ratio")
    return math.inf if value is None else float(value)   # a car that did not stop is the worst case


def _heatmap_axes(spec) -> tuple[str, str] | None:
    varied = [name for name in spec.varied if name != "seed"]
    return (varied[0], varied[1]) if len(varied) >= 2 and all(name in spec.grid for name in varied[:2]) else None


def worst_ratio_table(spec, rows: list[dict]) -> tuple[list, list, np.ndarray] | None:
    """(x values, y values, worst ratio [len(y), len(x)]) over the heatmap's two parameters."""
    axes = _heatmap_axes(spec)
    if axes is None:
        return None
    x_name, y_name = axes
    xs, ys = spec.grid[x_name], spec.grid[y_name]
    table = np.full((len(ys), len(xs)), -math.inf)
    for row in rows:
        j, i = xs.index(row[x_name]), ys.index(row[y_name])
        table[i, j] = max(table[i, j], _ratio(row))
    return xs, ys, table


def best_cell(spec, rows: list[dict]) -> dict | None:
    """The heatmap cell with the smallest worst-case ratio: the calibration result."""
    found = worst_ratio_table(spec, rows)
    if found is None:
        return None
    xs, ys, table = found
    i, j = np.unravel_index(int(np.argmin(table)), table.shape)
    x_name, y_name = _heatmap_axes(spec)
    return {x_name: xs[j], y_name: ys[i], "worst_distance_ratio": float(table[i, j]),
            "cases_per_cell": len(rows) // table.size}


def write_figures(out: Path, spec, rows: list[dict]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    found = worst_ratio_table(spec, rows)
    if found is not None:
        xs, ys, table = found
        x_name, y_name = _heatmap_axes(spec)
        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        shown = np.where(np.isfinite(table), table, np.nan)
        image = ax.imshow(shown, origin="lower", aspect="auto", cmap="viridis_r")
        ax.set_xticks(range(len(xs)), [f"{x:g}" if isinstance(x, float) else str(x) for x in xs])
        ax.set_yticks(range(len(ys)), [f"{y:g}" if isinstance(y, float) else str(y) for y in ys])
        ax.set_xlabel(x_name)
        ax.set_ylabel(y_name)
        for i in range(len(ys)):
            for j in range(len(xs)):
                ax.text(j, i, "no stop" if not np.isfinite(table[i, j]) else f"{table[i, j]:.3f}",
                        ha="center", va="center", fontsize=7, color="w")
        best = np.unravel_index(int(np.argmin(table)), table.shape)
        ax.add_patch(plt.Rectangle((best[1] - 0.5, best[0] - 0.5), 1, 1, fill=False, ec="red", lw=2))
        fig.colorbar(image, ax=ax, label="worst stopping-distance ratio")
        ax.set_title(f"{spec.scenario}: worst-case distance ratio (red: best)")
        fig.tight_layout()
        fig.savefig(out / "heatmap_ratio.png", dpi=110)
        plt.close(fig)
        written.append("heatmap_ratio.png")
    ratios = np.array([_ratio(row) for row in rows])
    if "seed" in spec.varied or spec.mc_cases:
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        finite = ratios[np.isfinite(ratios)]
        groups = sorted({row.get("surface", "dry") for row in rows})
        for surface in groups:
            values = np.array([_ratio(r) for r in rows if r.get("surface", "dry") == surface])
            values = values[np.isfinite(values)]
            if values.size:
                ax.hist(values, bins=min(40, max(5, values.size // 5)), alpha=0.6, label=surface)
        ax.set_xlabel("stopping-distance ratio")
        ax.set_ylabel("cases")
        ax.set_title(f"ratio over seeds / draws ({finite.size} stops)")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "ratio_distribution.png", dpi=110)
        plt.close(fig)
        written.append("ratio_distribution.png")
    if "disturbance_nm" in spec.varied:
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        for surface in sorted({row.get("surface", "dry") for row in rows}):
            sub = [r for r in rows if r.get("surface", "dry") == surface]
            ax.scatter([r["disturbance_nm"] for r in sub], [r["max_abs_slip_error"] for r in sub], s=12,
                       label=surface, alpha=0.7)
        ax.set_xlabel("disturbance_nm [N*m]")
        ax.set_ylabel("max_abs_slip_error [-]")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "slip_error_vs_disturbance.png", dpi=110)
        plt.close(fig)
        written.append("slip_error_vs_disturbance.png")
    return written


def build_report(spec, rows: list[dict], record: dict) -> str:
    ratios = np.array([_ratio(row) for row in rows])
    finite = ratios[np.isfinite(ratios)]
    lines = [f"# Sweep: {spec.scenario}, {record['cases']} cases", "",
             f"- varied: {', '.join(spec.varied) or 'nothing'}; quantize: {str(spec.quantize).lower()}",
             f"- {record['chunks']} chunks of {record['chunk_size']} on {record['scheduler']}",
             f"- wall {record['wall_s']:.1f} s, CPU {record['cpu_s']:.1f} s, simulated "
             f"{record['simulated_vehicle_s']:.0f} vehicle-seconds "
             f"({record['simulated_vehicle_s'] / max(record['cpu_s'], 1e-9):.0f} per CPU-second)",
             f"- stopped: {int(np.isfinite(ratios).sum())} of {len(rows)}", ""]
    if finite.size:
        lines += ["| distance_ratio | value |", "|---|---|",
                  f"| min | {finite.min():.4f} |", f"| median | {np.median(finite):.4f} |",
                  f"| max | {finite.max():.4f} |", ""]
    for name in spec.varied:
        if name not in spec.grid or name == "seed":
            continue
        lines += [f"## By {name}", "", f"| {name} | cases | worst ratio | median ratio | worst max_abs_slip_error |",
                  "|---|---|---|---|---|"]
        for value in spec.grid[name]:
            sub = [r for r in rows if r[name] == value]
            rs = np.array([_ratio(r) for r in sub])
            fin = rs[np.isfinite(rs)]
            worst = "no stop" if not np.all(np.isfinite(rs)) else f"{rs.max():.4f}"
            median = f"{np.median(fin):.4f}" if fin.size else "-"
            slip = max(r["max_abs_slip_error"] for r in sub)
            lines.append(f"| {value} | {len(sub)} | {worst} | {median} | {slip:.4f} |")
        lines.append("")
    calibration = record.get("calibration")
    if calibration:
        names = [k for k in calibration if k not in ("worst_distance_ratio", "cases_per_cell")]
        lines += ["## Calibration", "",
                  f"Smallest worst-case distance ratio over the other parameters: "
                  + ", ".join(f"{k} = {calibration[k]}" for k in names)
                  + f" gives {calibration['worst_distance_ratio']:.4f} "
                  f"({calibration['cases_per_cell']} cases per cell).", ""]
        lines += worst_cell_table(spec, rows) + [""]
    for figure in record.get("figures", []):
        lines += [f"![{figure}]({figure})", ""]
    lines += ["results.csv: one row per case, the swept parameters, then the summary metrics under the names of "
              "summary.json (definitions: hil/analysis/metrics.py).", ""]
    return "\n".join(lines)


def worst_cell_table(spec, rows: list[dict]) -> list[str]:
    """Markdown: the worst ratio of each heatmap cell and, in brackets, the other varied grid parameters of
    the case where it occurs (the best cell in bold)."""
    found = worst_ratio_table(spec, rows)
    if found is None:
        return []
    xs, ys, table = found
    x_name, y_name = _heatmap_axes(spec)
    others = [name for name in spec.varied if name in spec.grid and name not in (x_name, y_name)]
    best = np.unravel_index(int(np.argmin(table)), table.shape)
    lines = [f"| {y_name} \\ {x_name} | " + " | ".join(str(x) for x in xs) + " |",
             "|---|" + "---|" * len(xs)]
    for i, y in enumerate(ys):
        cells = []
        for j, x in enumerate(xs):
            cell = [r for r in rows if r[x_name] == x and r[y_name] == y]
            worst = max(cell, key=_ratio)
            text = "no stop" if not math.isfinite(table[i, j]) else f"{table[i, j]:.4f}"
            if others:
                text += " (" + ", ".join(f"{worst[name]}" for name in others) + ")"
            cells.append(f"**{text}**" if (i, j) == best else text)
        lines.append(f"| {y} | " + " | ".join(cells) + " |")
    if others:
        lines.append(f"\nIn brackets: {', '.join(others)} of the worst case of the cell.")
    return lines
