"""PNG figures of one run (paper Figs 3-9) and overlays of several runs.

Every figure is FIGURE_SIZE_IN at FIGURE_DPI (1000 x 700 px), saved without
``bbox_inches="tight"`` so its pixel size is fixed, and closed right after saving.
Styling is per call; the global rcParams are left alone.

Summary keys read: ``scenario``, ``controller``, ``surface``, ``seed`` (title),
``wheel_radius_m``, ``slip_opt``, ``motor_peak_torque_nm``, ``gear_ratio``
(required), ``stop_time_s``, ``stopping_distance_m`` (optional stop marker),
``window_start_s``, ``window_end_s`` (US06 window, needed only with ``us06_cycle``),
``disturbance_nm`` (optional, named in the comparison title when non-zero).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (backend must be chosen first)
import numpy as np  # noqa: E402

from hil.analysis.metrics import cumulative_energy_j  # noqa: E402

FIGURE_SIZE_IN = (10.0, 7.0)
FIGURE_DPI = 100
_AXLES = (("front", "tab:blue"), ("rear", "tab:orange"))
_RUN_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:brown", "tab:olive")
_AXLE_STYLE = {"front": "-", "rear": "--"}


def make_figures(
    run_dir: Path,
    trace: dict[str, np.ndarray],
    summary: dict,
    *,
    timing: dict | None = None,
    us06_cycle: tuple[np.ndarray, np.ndarray] | None = None,
) -> list[Path]:
    """Write the figures of one run into ``run_dir``; returns the paths written.

    ``timing`` = {"tick_latency_us": array, "cycle_times_ms": {message: array},
    "expected_cycle_ms": {message: float}}; ``us06_cycle`` = (time_s, speed_mps)
    of the whole cycle.
    """
    run_dir = Path(run_dir)
    title = run_title(summary)
    t = np.asarray(trace["time_s"], dtype=float)
    written = [
        _save(_speed_figure(t, trace, summary, title), run_dir / "speed.png"),
        _save(_slip_figure(t, trace, summary, title), run_dir / "slip.png"),
        _save(_smc_figure(t, trace, title), run_dir / "smc_terms.png"),
        _save(_torque_figure({"": (trace, summary)}, title), run_dir / "torques.png"),
        _save(_energy_figure(t, trace, title), run_dir / "energy.png"),
    ]
    if us06_cycle is not None:
        written.append(_save(_us06_figure(us06_cycle, t, trace, summary, title),
                             run_dir / "us06_cycle.png"))
    if timing is not None:
        written.append(_save(_timing_figure(timing, title), run_dir / "timing.png"))
    return written


def make_comparison_figures(
    out_dir: Path, runs: dict[str, tuple[dict[str, np.ndarray], dict]]
) -> list[Path]:
    """Overlay several runs (labels = dict keys): speed, normalised slip, SMC terms, torques."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    title = "comparison: " + " vs ".join(runs)
    first = next(iter(runs.values()), None)
    if first is not None:
        meta = first[1]
        title += f"  |  {meta.get('scenario', '?')} / {meta.get('surface', '?')}"
        disturbance = meta.get("disturbance_nm")
        if isinstance(disturbance, (int, float)) and disturbance:
            title += f"  |  disturbance {float(disturbance):g} N·m per axle"
    return [
        _save(_compare_speed(runs, title), out_dir / "compare_speed.png"),
        _save(_compare_slip(runs, title), out_dir / "compare_slip.png"),
        _save(_compare_smc(runs, title), out_dir / "compare_smc_terms.png"),
        _save(_torque_figure(runs, title), out_dir / "compare_torques.png"),
    ]


def run_title(summary: dict) -> str:
    return (
        f"{summary.get('scenario', '?')} | controller: {summary.get('controller', '?')} | "
        f"surface: {summary.get('surface', '?')} | seed: {summary.get('seed', '?')}"
    )


# --- single-run figures ---------------------------------------------------------------


def _speed_figure(t, trace, summary, title):
    fig, ax = _figure(title)
    r_w = float(summary["wheel_radius_m"])
    ax.plot(t, trace["speed_mps"], color="black", lw=2, label="vehicle speed V")
    for axle, colour in _AXLES:
        ax.plot(t, np.asarray(trace[f"omega_{axle}_radps"]) * r_w, color=colour, lw=1,
                label=f"{axle} wheel speed ω·r_w")
    ref = np.asarray(trace["speed_ref_mps"], dtype=float)
    if np.any(np.isfinite(ref)):
        ax.plot(t, ref, color="tab:green", ls=":", lw=1.5, label="speed reference")
    stop_t = summary.get("stop_time_s")
    if stop_t is not None:
        dist = summary.get("stopping_distance_m")
        label = f"stop at {stop_t:.3f} s" + (f", {dist:.2f} m" if dist is not None else "")
        ax.plot([stop_t], [0.0], marker="X", ms=12, color="tab:red", ls="none", label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [m/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def _slip_figure(t, trace, summary, title):
    fig, ax = _figure(title)
    scale = _slip_scale(summary)
    _shade_stable(ax)
    for axle, colour in _AXLES:
        ax.plot(t, np.asarray(trace[f"slip_meas_{axle}"]) / scale, color=colour, lw=0.6,
                alpha=0.25, label=f"λ_{axle} measured (noisy)")
    for axle, colour in _AXLES:
        ax.plot(t, np.asarray(trace[f"slip_{axle}"]) / scale, color=colour, lw=1.8,
                label=f"λ_{axle}")
        ax.plot(t, np.asarray(trace[f"slip_ref_{axle}"]) / scale, color=colour, lw=1.2,
                ls="--", label=f"λ_ref,{axle}")
    _slip_limits(ax, [trace], [scale])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("slip / |λ_opt|  [-]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", ncol=3, fontsize=8)
    return fig


def _smc_figure(t, trace, title):
    fig, ax = _figure(title)
    for axle, colour in _AXLES:
        ax.plot(t, trace[f"u_smc_x_{axle}_nm"], color=colour, lw=1.5, label=f"u_SMC,x {axle}")
        ax.plot(t, trace[f"u_smc_s_{axle}_nm"], color=colour, lw=1.0, ls="--",
                label=f"u_SMC,S {axle}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("SMC control term at the axle [N·m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def _torque_figure(runs, title):
    """Net / motor (at the axle) / friction torques, normalised by the peak motor torque at the axle."""
    fig, axes = _figure(title, rows=3)
    kinds = (("net", "torque_net_{}_nm", False), ("motor (at the axle)", "torque_motor_{}_nm", True),
             ("friction", "torque_friction_{}_nm", False))
    for index, (name, (trace, summary)) in enumerate(runs.items()):
        gear = float(summary["gear_ratio"])
        scale = abs(float(summary["motor_peak_torque_nm"]) * gear) or 1.0
        t = np.asarray(trace["time_s"], dtype=float)
        for ax, (kind, column, geared) in zip(axes, kinds):
            for axle, colour in _AXLES:
                values = np.asarray(trace[column.format(axle)], dtype=float)
                if geared:
                    values = values * gear
                if name:
                    colour = _RUN_COLOURS[index % len(_RUN_COLOURS)]
                label = f"{name + ' ' if name else ''}{axle}"
                ax.plot(t, values / scale, color=colour, ls=_AXLE_STYLE[axle], lw=1.3, label=label)
    for ax, (kind, _, _) in zip(axes, kinds):
        ax.set_ylabel(f"{kind}\n[τ / τ_m,peak·G]", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8, ncol=2)
    axes[-1].set_xlabel("time [s]")
    return fig


def _energy_figure(t, trace, title):
    fig, axes = _figure(title, rows=3)
    axes[0].plot(t, trace["battery_current_a"], color="tab:blue", label="battery current (− = charging)")
    axes[0].set_ylabel("current [A]")
    axes[1].plot(t, np.asarray(trace["soc"]) * 100.0, color="tab:green", label="state of charge")
    axes[1].set_ylabel("SOC [%]")
    charge_w = np.maximum(0.0, -np.asarray(trace["battery_voltage_v"]) * trace["battery_current_a"])
    axes[2].plot(t, cumulative_energy_j(charge_w, t) / 1e3, color="tab:blue",
                 label="regenerated into battery")
    axes[2].plot(t, cumulative_energy_j(trace["friction_power_w"], t) / 1e3, color="tab:red",
                 label="dissipated by friction brakes")
    axes[2].set_ylabel("energy [kJ]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    return fig


def _us06_figure(cycle, t, trace, summary, title):
    fig, ax = _figure(title)
    cycle_t, cycle_v = (np.asarray(a, dtype=float) for a in cycle)
    ax.plot(cycle_t, cycle_v, color="0.4", lw=1.0, label="US06 cycle")
    start = float(summary["window_start_s"])
    end = float(summary["window_end_s"])
    ax.axvspan(start, end, color="tab:orange", alpha=0.2, label=f"simulated window {start:g}–{end:g} s")
    ax.axvline(start, color="tab:orange", lw=1.5)
    ax.axvline(end, color="tab:orange", lw=1.5)
    ax.plot(start + (t - t[0]), trace["speed_mps"], color="tab:blue", lw=1.5, label="simulated V")
    ax.set_xlabel("cycle time [s]")
    ax.set_ylabel("speed [m/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    return fig


def _timing_figure(timing, title):
    cycles = dict(timing.get("cycle_times_ms") or {})
    expected = dict(timing.get("expected_cycle_ms") or {})
    panels = 1 + len(cycles)
    cols = 1 if panels == 1 else 2 if panels <= 4 else 3
    rows = -(-panels // cols)
    fig, axes = _figure(title, rows=rows, cols=cols, squeeze=False)
    flat = list(axes.ravel())
    latency = np.asarray(timing.get("tick_latency_us", []), dtype=float)
    _histogram(flat[0], latency, "tab:blue")
    flat[0].set_title("control tick latency", fontsize=9)
    flat[0].set_xlabel("latency [µs]", fontsize=8)
    flat[0].set_ylabel("ticks", fontsize=8)
    for ax, (message, values) in zip(flat[1:], cycles.items()):
        _histogram(ax, np.asarray(values, dtype=float), "tab:green")
        if message in expected:
            scale = float(timing.get("wall_per_simulated_s", 1.0))
            nominal = float(expected[message]) / scale if scale > 0 else float(expected[message])
            label = f"DBC cycle {nominal:g} ms" + ("" if abs(scale - 1.0) < 1e-9 else f" x {scale:.3g} (wall per sim)")
            ax.axvline(float(expected[message]), color="tab:red", lw=1.5, label=label)
            ax.legend(loc="best", fontsize=7)
        ax.set_title(f"{message} cycle time", fontsize=9)
        ax.set_xlabel("cycle time [ms]", fontsize=8)
        ax.set_ylabel("frames", fontsize=8)
    for ax in flat[panels:]:
        ax.set_visible(False)
    for ax in flat[:panels]:
        ax.tick_params(labelsize=7)
    return fig


# --- comparison figures ----------------------------------------------------------------


def _compare_speed(runs, title):
    fig, ax = _figure(title)
    for index, (name, (trace, summary)) in enumerate(runs.items()):
        colour = _RUN_COLOURS[index % len(_RUN_COLOURS)]
        ax.plot(trace["time_s"], trace["speed_mps"], color=colour, lw=2, label=f"{name}: V")
        stop_t = summary.get("stop_time_s")
        if stop_t is not None:
            ax.plot([stop_t], [0.0], marker="X", ms=10, color=colour, ls="none",
                    label=f"{name}: stop at {stop_t:.3f} s")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("vehicle speed [m/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def _compare_slip(runs, title):
    fig, ax = _figure(title)
    _shade_stable(ax)
    scales = []
    for index, (name, (trace, summary)) in enumerate(runs.items()):
        colour = _RUN_COLOURS[index % len(_RUN_COLOURS)]
        scale = _slip_scale(summary)
        scales.append(scale)
        for axle, _ in _AXLES:
            ax.plot(trace["time_s"], np.asarray(trace[f"slip_{axle}"]) / scale, color=colour,
                    ls=_AXLE_STYLE[axle], lw=1.4, label=f"{name}: λ_{axle}")
    _slip_limits(ax, [trace for trace, _ in runs.values()], scales)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("slip / |λ_opt|  [-]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncol=2)
    return fig


def _compare_smc(runs, title):
    fig, axes = _figure(title, rows=2)
    for index, (name, (trace, _)) in enumerate(runs.items()):
        colour = _RUN_COLOURS[index % len(_RUN_COLOURS)]
        for ax, term in zip(axes, ("x", "s")):
            for axle, _ in _AXLES:
                ax.plot(trace["time_s"], trace[f"u_smc_{term}_{axle}_nm"], color=colour,
                        ls=_AXLE_STYLE[axle], lw=1.2, label=f"{name}: {axle}")
    axes[0].set_ylabel("u_SMC,x [N·m]")
    axes[1].set_ylabel("u_SMC,S [N·m]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8, ncol=2)
    return fig


# --- helpers -----------------------------------------------------------------------------


def _figure(title, rows=1, cols=1, squeeze=True):
    fig, axes = plt.subplots(rows, cols, figsize=FIGURE_SIZE_IN, dpi=FIGURE_DPI, sharex=(cols == 1),
                             squeeze=squeeze, layout="constrained")
    fig.suptitle(title, fontsize=10)
    return fig, axes


def _save(fig, path: Path) -> Path:
    try:
        fig.savefig(path, dpi=FIGURE_DPI, format="png")
    finally:
        plt.close(fig)
    return Path(path)


def _slip_scale(summary) -> float:
    return abs(float(summary["slip_opt"])) or 1.0


def _shade_stable(ax):
    ax.axhspan(-1.0, 1.0, color="tab:green", alpha=0.08, label="stable region |λ| ≤ |λ_opt|")
    ax.axhline(-1.0, color="tab:green", lw=0.8, ls=":")


def _slip_limits(ax, traces, scales, slip_min_speed_mps: float = 1.0):
    """Y range from the true and reference slips while V > 1 m/s (slip control ends at the
    low-speed hand-over, where a locked wheel's -1 would squash the plot) and without sensor noise."""
    values = []
    for tr, scale in zip(traces, scales):
        moving = np.asarray(tr["speed_mps"], dtype=float) > slip_min_speed_mps
        for kind in ("slip", "slip_ref"):
            for axle, _ in _AXLES:
                values.append(np.asarray(tr[f"{kind}_{axle}"], dtype=float)[moving] / scale)
    finite = np.concatenate(values) if values else np.array([])
    finite = finite[np.isfinite(finite)]
    low = min(-1.5, float(finite.min()) if finite.size else -1.5)
    high = max(0.5, float(finite.max()) if finite.size else 0.5)
    margin = 0.05 * (high - low)
    ax.set_ylim(low - margin, high + margin)


def _histogram(ax, values, colour):
    values = values[np.isfinite(values)]
    if values.size:
        ax.hist(values, bins=50, color=colour, alpha=0.8)
    else:
        ax.text(0.5, 0.5, "no samples", ha="center", va="center", transform=ax.transAxes)
