"""PNG figures of one run (paper Figs 3-9) and overlays of several runs, with their captions.

Every figure is FIGURE_SIZE_IN at FIGURE_DPI (1000 x 700 px), saved without
``bbox_inches="tight"`` so its pixel size is fixed, and closed right after saving.
Styling is per call; the global rcParams are left alone. The ``*_figure`` functions return
the open :class:`matplotlib.figure.Figure` (for tests); :func:`make_figures` and
:func:`make_comparison_figures` save and close them. :func:`figure_caption` says in words what
each figure shows (report.md prints it under the image).

Conventions shared by every figure:

- Slip is drawn normalised by |λ_opt| (the tyre-curve peak of the surface): the stable region
  |λ| <= |λ_opt| is the shaded band from −1 to 1.
- Torques are normalised by τ_peak·G (motor peak torque × gear ratio, the largest regenerative
  torque at the axle; 4840 N·m for the default vehicle) and use one sign convention
  (:data:`TORQUE_SIGN_CONVENTION`): negative brakes the wheel. The friction brake torque τ_b,
  logged as a magnitude >= 0, is drawn as −τ_b; the motor torque is drawn at the axle, τ_m·G.
- A dotted grey vertical line marks the hand-over to the pedal-only hold (controller mode 4,
  LOW_SPEED_HOLD, below 1 m/s) where slip control ends.

Summary keys read: ``scenario``, ``controller``, ``surface``, ``seed`` (title),
``wheel_radius_m``, ``slip_opt``, ``motor_peak_torque_nm``, ``gear_ratio``
(required), ``boundary_layer`` (φ; the ±φ lines, optional), ``stop_time_s``,
``stopping_distance_m`` (optional stop marker), ``window_start_s``, ``window_end_s``
(US06 window, needed only with ``us06_cycle``), ``disturbance_nm`` (optional, named in the
comparison title when non-zero).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from hil.analysis.metrics import (
    SLIP_CONTROL_MIN_SPEED_MPS, charge_power_w, cumulative_energy_j, handover_times_s)

FIGURE_SIZE_IN = (10.0, 7.0)
FIGURE_DPI = 100
FIGURE_NAMES = ("speed", "slip", "sliding", "smc_terms", "torques", "energy", "speed_estimate", "friction_estimate", "us06_cycle", "timing",
                "faults")
COMPARISON_FIGURE_NAMES = ("compare_speed", "compare_slip", "compare_smc_terms", "compare_torques")
TORQUE_SIGN_CONVENTION = ("Torques act on the wheel: negative brakes it, positive drives it; the friction "
                          "brake torque τ_b (logged as a magnitude) is drawn as −τ_b and the motor torque at "
                          "the axle, τ_m·G.")
HANDOVER_GID = "handover"
BOUNDARY_LAYER_GID = "boundary_layer"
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
    row_step: int = 1,
) -> list[Path]:
    """Write the figures of one run into ``run_dir``; returns the paths written. ``row_step`` = k: the
    trace given is already every k-th row of the trace file (a long run read for plotting).

    ``timing`` = {"tick_latency_us": array, "cycle_times_ms": {message: array},
    "expected_cycle_ms": {message: float}}; ``us06_cycle`` = (time_s, speed_mps)
    of the whole cycle.
    """
    run_dir = Path(run_dir)
    title = run_title(summary)
    trace, step = plot_rows(trace)
    step *= row_step
    if step > 1:
        title += f" (every {step}th trace row plotted)"
    single = {"": (trace, summary)}
    written = [
        _save(_mark_cycles(speed_figure(trace, summary, title), summary), run_dir / "speed.png"),
        _save(slip_figure(single, title), run_dir / "slip.png"),
        _save(sliding_figure(single, title), run_dir / "sliding.png"),
        _save(smc_figure(single, title), run_dir / "smc_terms.png"),
        _save(torque_figure(single, title), run_dir / "torques.png"),
        _save(_mark_cycles(energy_figure(trace, title), summary), run_dir / "energy.png"),
    ]
    if summary.get("max_speed_estimate_error") is not None:
        written.append(_save(speed_estimate_figure(trace, summary, title), run_dir / "speed_estimate.png"))
    if summary.get("friction_tracking_s") is not None:
        written.append(_save(friction_estimate_figure(trace, summary, title), run_dir / "friction_estimate.png"))
    if us06_cycle is not None:
        written.append(_save(us06_figure(us06_cycle, trace, summary, title), run_dir / "us06_cycle.png"))
    if timing is not None:
        written.append(_save(timing_figure(timing, title), run_dir / "timing.png"))
    if summary.get("faults"):   # the fault timeline with the ECU's reaction (hil.analysis.faultreport)
        from hil.analysis.faultreport import fault_figure

        written.append(_save(fault_figure(trace, summary, title, _figure, float(summary["wheel_radius_m"])),
                             run_dir / "faults.png"))
    return written


MAX_PLOT_ROWS = 20_000   # a long run's figures draw at most this many rows (every k-th; the metrics use all)


def plot_rows(trace: dict[str, np.ndarray], max_rows: int = MAX_PLOT_ROWS) -> tuple[dict[str, np.ndarray], int]:
    """The trace decimated for plotting (every k-th row and the last, k the smallest that fits) and k."""
    n = len(trace["time_s"])
    step = -(-n // max_rows) if n > max_rows else 1
    if step == 1:
        return trace, 1
    rows = np.unique(np.append(np.arange(0, n, step), n - 1))
    return {name: np.asarray(values)[rows] for name, values in trace.items()}, step


def _mark_cycles(fig, summary: dict):
    """Dotted vertical lines where each drive cycle after the first starts (``summary["per_cycle"]``)."""
    starts = [row.get("start_s") for row in summary.get("per_cycle") or ()][1:]
    starts = [float(value) for value in starts if _is_number(value)]
    for ax in fig.axes if starts else ():
        for index, start in enumerate(starts):
            ax.axvline(start, color="0.5", ls=":", lw=1.0, gid="cycle_start",
                       label="drive cycle starts" if index == 0 and ax is fig.axes[0] else None)
    if starts:
        fig.axes[0].legend(loc="best", fontsize=8)
    return fig


def make_comparison_figures(
    out_dir: Path, runs: dict[str, tuple[dict[str, np.ndarray], dict]]
) -> list[Path]:
    """Overlay several runs (labels = dict keys): speed and its difference, slip with its reference
    and S with ±φ, SMC terms, torques."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    title = comparison_title(runs)
    return [
        _save(compare_speed_figure(runs, title), out_dir / "compare_speed.png"),
        _save(compare_slip_figure(runs, title), out_dir / "compare_slip.png"),
        _save(smc_figure(runs, title), out_dir / "compare_smc_terms.png"),
        _save(torque_figure(runs, title), out_dir / "compare_torques.png"),
    ]


def run_title(summary: dict) -> str:
    return (
        f"{summary.get('scenario', '?')} | controller: {summary.get('controller', '?')} | "
        f"surface: {summary.get('surface', '?')} | seed: {summary.get('seed', '?')}"
    )


def comparison_title(runs: dict[str, tuple[dict[str, np.ndarray], dict]]) -> str:
    title = "comparison: " + " vs ".join(runs)
    first = next(iter(runs.values()), None)
    if first is not None:
        meta = first[1]
        title += f"  |  {meta.get('scenario', '?')} / {meta.get('surface', '?')}"
        disturbance = meta.get("disturbance_nm")
        if _is_number(disturbance) and disturbance:
            title += f"  |  disturbance {float(disturbance):g} N·m per axle (both laws)"
    return title


def torque_scale_nm(summary: dict) -> float:
    """τ_peak·G [N·m]: motor peak torque × gear ratio, the torque figures' unit."""
    return abs(float(summary["motor_peak_torque_nm"]) * float(summary["gear_ratio"])) or 1.0


def figure_caption(name: str, summary: dict, names: tuple[str, ...] = ()) -> str:
    """What figure ``name`` shows, in words (``summary``: the run's, or the first run's of a
    comparison; ``names``: the compared runs)."""
    slip_opt = abs(float(summary.get("slip_opt") or 0.0))
    phi = summary.get("boundary_layer")
    phi_text = (f"the dashed black lines are the boundary layer ±φ = ±{float(phi):g}, inside which the "
                f"reaching law is linear (sat(S/φ) = S/φ)" if _is_number(phi)
                else "no boundary layer φ in the summary, so no ±φ lines")
    if _is_number(summary.get("motor_peak_torque_nm")) and _is_number(summary.get("gear_ratio")):
        scale = (f"τ_peak·G = {float(summary['motor_peak_torque_nm']):g} N·m × {float(summary['gear_ratio']):g}"
                 f" = {torque_scale_nm(summary):.0f} N·m")
    else:
        scale = "τ_peak·G (motor peak torque × gear ratio)"
    handover = (("Dotted vertical lines in each run's colour mark" if names else "The dotted grey vertical line marks")
                + " the hand-over to the pedal-only hold (mode 4, LOW_SPEED_HOLD) below "
                f"{SLIP_CONTROL_MIN_SPEED_MPS:g} m/s, where slip control ends.")
    band = (f"the green band is the stable region |λ| ≤ |λ_opt| (|λ_opt| = {slip_opt:.3f} on this surface)"
            if not _road_of_pieces(summary) else
            "the green band is the stable region |λ| ≤ |λ_opt|, with |λ_opt| the tyre-curve peak of the road piece "
            "under the car at each instant (the trace's slip_opt_road)")
    laws = " and ".join(names) if names else "the runs"
    captions = {
        "speed": "Vehicle speed V (black), the front and rear wheel speeds ω·r_w, the driver's target speed "
                 "when the scenario has one, and the stop marker (V ≤ 0.1 m/s). " + handover,
        "slip": "Wheel slip per axle, normalised by |λ_opt| (−1 = the tyre-curve peak): true slip λ (solid), "
                "its reference λ_ref (dashed) and the noisy slip the controller measured (faint); "
                f"{band}. The y range covers V > 1 m/s. " + handover,
        "sliding": "Sliding variable S = λ_ref − λ_meas (Eq. 16) per axle, as the controller saw it; "
                   f"{phi_text}. " + handover,
        "smc_terms": "The two terms of the sliding-mode law per axle: the model-based u_SMC,x (Eq. 21, solid) and "
                     f"the reaching term u_SMC,S (Eq. 22, dashed), normalised by {scale}. "
                     + TORQUE_SIGN_CONVENTION,
        "torques": "Per axle: the net torque request τ_n, the motor torque at the axle τ_m·G and the friction brake "
                   f"torque −τ_b, normalised by {scale}; in this convention τ_n = τ_m·G + (−τ_b). "
                   + TORQUE_SIGN_CONVENTION,
        "energy": "Battery current (negative = charging), state of charge, and the cumulative energy regenerated "
                  "into the battery (∫max(0, −V_b·i_batt) dt) and dissipated by the friction brakes.",
        "speed_estimate": "Top: the true vehicle speed V (black, the plant's) and the ECU's estimate V_est from "
                          "wheel, motor and accelerometer signals (dashed); shaded: the rear axle released to "
                          "re-measure V. Bottom: the relative error (V_est − V)/V in %, with the ±2 % target "
                          "above 5 m/s.",
        "friction_estimate": "Top: the peak adhesion μ_max of the road under the car (black, the plant's) and the "
                             "one the ECU estimated (dashed: the peak of the tyre curve it classified the road as); "
                             "bottom: the same for the optimal slip |λ_opt|. Shaded: braking.",
        "us06_cycle": "The whole US06 cycle's target speed (grey) with the simulated window shaded, and the "
                      "simulated vehicle speed V over it.",
        "timing": "Histograms of the ECU's compute time per control tick (decode + control + encode) and of the "
                  "interval between consecutive frames of each periodic message as logged on the bus; the red "
                  "line is the DBC cycle time scaled to wall-clock time.",
        "faults": _fault_caption(),
        "compare_speed": f"Vehicle speed V of {laws} (top) and each run's speed minus the first run's (bottom, the "
                         "difference the top panel hides); crosses mark the stops. " + handover,
        "compare_slip": f"Top: slip per axle normalised by |λ_opt| for {laws} (solid front, dashed rear) with each "
                        f"law's reference λ_ref (dotted); {band}. Bottom: the sliding variable S per axle; "
                        f"{phi_text}. " + handover,
        "compare_smc_terms": f"The sliding-mode terms u_SMC,x (top) and u_SMC,S (bottom) per axle for {laws}, "
                             f"normalised by {scale}. " + TORQUE_SIGN_CONVENTION,
        "compare_torques": f"Net torque request τ_n, motor torque at the axle τ_m·G and friction brake torque −τ_b "
                           f"per axle for {laws}, normalised by {scale}. " + TORQUE_SIGN_CONVENTION,
    }
    return captions.get(name, name.replace("_", " "))


def _fault_caption() -> str:
    from hil.analysis.faultreport import CAPTION

    return CAPTION


# --- single-run figures ---------------------------------------------------------------


def speed_figure(trace, summary, title):
    fig, ax = _figure(title)
    t = _col(trace, "time_s")
    r_w = float(summary["wheel_radius_m"])
    ax.plot(t, trace["speed_mps"], color="black", lw=2, label="vehicle speed V")
    for axle, colour in _AXLES:
        ax.plot(t, _col(trace, f"omega_{axle}_radps") * r_w, color=colour, lw=1,
                label=f"{axle} wheel speed ω·r_w")
    ref = _col(trace, "speed_ref_mps")
    if np.any(np.isfinite(ref)):
        ax.plot(t, ref, color="tab:green", ls=":", lw=1.5, label="target speed")
    stop_t = summary.get("stop_time_s")
    if stop_t is not None:
        dist = summary.get("stopping_distance_m")
        label = f"stop at {stop_t:.3f} s" + (f", {dist:.2f} m" if dist is not None else "")
        ax.plot([stop_t], [0.0], marker="X", ms=12, color="tab:red", ls="none", label=label)
    _mark_handover(ax, trace)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [m/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return fig


def speed_estimate_figure(trace, summary, title):
    fig, (top, bottom) = _figure(title, rows=2)
    t = _col(trace, "time_s")
    speed, estimate = _col(trace, "speed_mps"), _col(trace, "speed_est_mps")
    probe = _col(trace, "speed_probe") > 0.5
    top.plot(t, speed, color="black", lw=2, label="true V (plant)")
    top.plot(t, estimate, color="tab:orange", lw=1.2, ls="--", label="estimate V_est (ECU)")
    for ax in (top, bottom):
        ax.fill_between(t, 0, 1, where=probe, color="tab:blue", alpha=0.15, transform=ax.get_xaxis_transform(),
                        label="rear axle released" if ax is top else None)
        ax.grid(True, alpha=0.3)
    moving = speed > 5.0
    error = np.where(moving, 100.0 * (estimate - speed) / np.where(moving, speed, 1.0), np.nan)
    bottom.plot(t, error, color="tab:orange", lw=1)
    for level in (-2.0, 2.0):
        bottom.axhline(level, color="tab:red", ls=":", lw=1)
    top.set_ylabel("speed [m/s]")
    bottom.set_ylabel("(V_est − V)/V [%], V > 5 m/s")
    bottom.set_xlabel("time [s]")
    top.legend(loc="best", fontsize=8)
    return fig


def friction_estimate_figure(trace, summary, title):
    """mu_max and lambda_opt: the road's under the car (plant) against the ECU's estimate."""
    fig, (top, bottom) = _figure(title, rows=2)
    t = _col(trace, "time_s")
    braking = _col(trace, "brake_pedal") > 0.0
    for ax, truth, estimate, label in ((top, "mu_max_road", "mu_max_est", "μ_max"),
                                       (bottom, "slip_opt_road", "slip_opt_est", "|λ_opt|")):
        ax.step(t, _col(trace, truth), where="post", color="black", lw=2, label=f"road {label} (plant)")
        ax.step(t, _col(trace, estimate), where="post", color="tab:orange", lw=1.2, ls="--",
                label=f"estimated {label} (ECU)")
        ax.fill_between(t, 0, 1, where=braking, color="tab:grey", alpha=0.1, transform=ax.get_xaxis_transform(),
                        label="braking" if ax is top else None)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    bottom.set_xlabel("time [s]")
    top.legend(loc="best", fontsize=8)
    return fig


def slip_figure(runs, title):
    """Normalised slip with its reference and the stable band; one run: also the measured slip."""
    fig, ax = _figure(title)
    _slip_panel(ax, runs, measured=len(runs) == 1)
    ax.set_xlabel("time [s]")
    return fig


def sliding_figure(runs, title):
    """The sliding variable S per axle (and per run) with the boundary layer ±φ of the first run."""
    fig, ax = _figure(title)
    _sliding_panel(ax, runs)
    ax.set_xlabel("time [s]")
    return fig


def smc_figure(runs, title):
    """u_SMC,x and u_SMC,S per axle, normalised by τ_peak·G (one run: one panel; several: a panel per term)."""
    single = len(runs) == 1
    fig, axes = _figure(title, rows=1 if single else 2)
    axes = [axes, axes] if single else list(axes)
    for index, (name, (trace, summary)) in enumerate(runs.items()):
        scale = torque_scale_nm(summary)
        t = _col(trace, "time_s")
        for ax, term, style in ((axes[0], "x", None), (axes[1], "s", "--")):
            for axle, colour in _AXLES:
                colour = colour if single else _run_colour(index)
                ls = style if single else _AXLE_STYLE[axle]
                lw = 1.5 if (single and term == "x") else 1.2
                label = f"u_SMC,{'x' if term == 'x' else 'S'} {axle}" if single else f"{name}: {axle}"
                ax.plot(t, _col(trace, f"u_smc_{term}_{axle}_nm") / scale, color=colour, ls=ls or "-", lw=lw,
                        label=label)
    fig.supylabel(_torque_unit(next(iter(runs.values()))[1]), fontsize=9)
    if single:
        axes[0].set_ylabel("SMC term at the axle", fontsize=9)
    else:
        axes[0].set_ylabel("u_SMC,x", fontsize=9)
        axes[1].set_ylabel("u_SMC,S", fontsize=9)
    for ax in dict.fromkeys(axes):
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8, ncol=2)
    axes[-1].set_xlabel("time [s]")
    return fig


def torque_figure(runs, title):
    """Net / motor (at the axle) / friction (−τ_b) torques, normalised by τ_peak·G, one sign convention."""
    fig, axes = _figure(title, rows=3)
    kinds = (("net τ_n", "torque_net_{}_nm", "net"), ("motor τ_m·G", "torque_motor_{}_nm", "motor"),
             ("friction −τ_b", "torque_friction_{}_nm", "friction"))
    for index, (name, (trace, summary)) in enumerate(runs.items()):
        scale = torque_scale_nm(summary)
        t = _col(trace, "time_s")
        for ax, (_, column, kind) in zip(axes, kinds):
            for axle, colour in _AXLES:
                values = signed_torque_nm(trace, kind, axle, summary)
                if name:
                    colour = _run_colour(index)
                label = f"{name + ' ' if name else ''}{axle}"
                ax.plot(t, values / scale, color=colour, ls=_AXLE_STYLE[axle], lw=1.3, label=label)
    fig.supylabel(_torque_unit(next(iter(runs.values()))[1]), fontsize=9)
    for ax, (kind, _, _) in zip(axes, kinds):
        ax.set_ylabel(kind, fontsize=9)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8, ncol=2)
    axes[-1].set_xlabel("time [s]")
    return fig


def signed_torque_nm(trace, kind: str, axle: str, summary: dict) -> np.ndarray:
    """Torque on the ``axle`` in the figures' sign convention [N·m at the axle]: negative brakes.

    ``kind``: "net" (τ_n as logged), "motor" (τ_m·G, the shaft torque through the gear) or
    "friction" (−τ_b; the trace logs the brake torque as a magnitude >= 0).
    """
    if kind == "net":
        return _col(trace, f"torque_net_{axle}_nm")
    if kind == "motor":
        return _col(trace, f"torque_motor_{axle}_nm") * float(summary["gear_ratio"])
    if kind == "friction":
        return -np.abs(_col(trace, f"torque_friction_{axle}_nm"))
    raise ValueError(f"unknown torque kind {kind!r}")


def energy_figure(trace, title):
    fig, axes = _figure(title, rows=3)
    t = _col(trace, "time_s")
    axes[0].plot(t, trace["battery_current_a"], color="tab:blue", label="battery current (− = charging)")
    axes[0].set_ylabel("current [A]")
    axes[1].plot(t, _col(trace, "soc") * 100.0, color="tab:green", label="state of charge")
    axes[1].set_ylabel("SOC [%]")
    axes[2].plot(t, cumulative_energy_j(charge_power_w(trace), t) / 1e3, color="tab:blue",
                 label="regenerated into battery")
    axes[2].plot(t, cumulative_energy_j(trace["friction_power_w"], t) / 1e3, color="tab:red",
                 label="dissipated by friction brakes")
    axes[2].set_ylabel("energy [kJ]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    return fig


def us06_figure(cycle, trace, summary, title):
    fig, ax = _figure(title)
    t = _col(trace, "time_s")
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


def timing_figure(timing, title):
    # a run's fixed-size summaries (StreamStats.to_dict), or the per-frame lists of an older run folder
    cycles = dict(timing.get("cycle_time_summary_ms") or timing.get("cycle_times_ms") or {})
    expected = dict(timing.get("expected_cycle_ms") or {})
    panels = 1 + len(cycles)
    cols = 1 if panels == 1 else 2 if panels <= 4 else 3
    rows = -(-panels // cols)
    fig, axes = _figure(title, rows=rows, cols=cols, squeeze=False)
    flat = list(axes.ravel())
    latency = timing.get("tick_latency_summary_us") or timing.get("tick_latency_us", [])
    _histogram(flat[0], latency, "tab:blue")
    flat[0].set_title("ECU compute time per control tick", fontsize=9)
    flat[0].set_xlabel("compute time [µs]", fontsize=8)
    flat[0].set_ylabel("ticks", fontsize=8)
    for ax, (message, values) in zip(flat[1:], cycles.items()):
        _histogram(ax, values, "tab:green")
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


def compare_speed_figure(runs, title):
    """V per run (top) and V minus the first run's V on the same time axis (bottom)."""
    fig, axes = _figure(title, rows=2)
    base_t, base_v = None, None
    for index, (name, (trace, summary)) in enumerate(runs.items()):
        colour = _run_colour(index)
        t, v = _col(trace, "time_s"), _col(trace, "speed_mps")
        axes[0].plot(t, v, color=colour, lw=2, label=f"{name}: V")
        stop_t = summary.get("stop_time_s")
        if stop_t is not None:
            axes[0].plot([stop_t], [0.0], marker="X", ms=10, color=colour, ls="none",
                         label=f"{name}: stop at {stop_t:.3f} s")
        _mark_handover(axes[0], trace, colour=colour, name=name)
        if base_t is None:
            base_t, base_v, base_name = t, v, name
        # beyond the first run's end its speed is held at its last value (at rest)
        label = f"{name} (reference, 0)" if name == base_name else f"{name} − {base_name}"
        axes[1].plot(t, v - np.interp(t, base_t, base_v), color=colour, lw=1.5, label=label)
    axes[0].set_ylabel("vehicle speed [m/s]")
    axes[1].set_ylabel("V − V_first [m/s]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    return fig


def compare_slip_figure(runs, title):
    """Top: normalised slip and λ_ref per run with the stable band; bottom: S per run with ±φ."""
    fig, axes = _figure(title, rows=2)
    _slip_panel(axes[0], runs, measured=False)
    _sliding_panel(axes[1], runs)
    axes[1].set_xlabel("time [s]")
    return fig


# --- panels ---------------------------------------------------------------------------------


def _slip_panel(ax, runs, *, measured: bool):
    _shade_stable(ax)
    single = len(runs) == 1
    scales = []
    for index, (name, (trace, summary)) in enumerate(runs.items()):
        scale = _slip_scale(summary, trace)
        scales.append(scale)
        t = _col(trace, "time_s")
        prefix = f"{name}: " if name and not single else ""
        for axle, colour in _AXLES:
            colour = colour if single else _run_colour(index)
            if measured:
                ax.plot(t, _col(trace, f"slip_meas_{axle}") / scale, color=colour, lw=0.6, alpha=0.25,
                        label=f"λ_{axle} measured (noisy)")
            ax.plot(t, _col(trace, f"slip_{axle}") / scale, color=colour, lw=1.6,
                    ls="-" if single else _AXLE_STYLE[axle], label=f"{prefix}λ_{axle}")
            ax.plot(t, _col(trace, f"slip_ref_{axle}") / scale, color=colour, lw=1.1,
                    ls="--" if single else ":", label=f"{prefix}λ_ref,{axle}")
        _mark_handover(ax, trace, colour=None if single else _run_colour(index), name=None if single else name)
    _slip_limits(ax, [trace for trace, _ in runs.values()], scales)
    ax.set_ylabel("slip / |λ_opt|  [-]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", ncol=3, fontsize=7)


def _sliding_panel(ax, runs):
    single = len(runs) == 1
    values = []
    for index, (name, (trace, _)) in enumerate(runs.items()):
        t = _col(trace, "time_s")
        prefix = f"{name}: " if name and not single else ""
        for axle, colour in _AXLES:
            s = _col(trace, f"sliding_{axle}")
            values.append(s[_col(trace, "speed_mps") > SLIP_CONTROL_MIN_SPEED_MPS])
            ax.plot(t, s, color=colour if single else _run_colour(index), ls=_AXLE_STYLE[axle], lw=1.2,
                    label=f"{prefix}S_{axle}")
        _mark_handover(ax, trace, colour=None if single else _run_colour(index), name=None if single else name)
    phi = next(iter(runs.values()))[1].get("boundary_layer")
    limits = [0.0]
    if _is_number(phi):
        phi = float(phi)
        for sign in (1.0, -1.0):
            ax.axhline(sign * phi, color="black", ls="--", lw=1.0, gid=BOUNDARY_LAYER_GID,
                       label=f"boundary layer ±φ = ±{phi:g}" if sign > 0 else None)
        limits.append(phi)
    finite = np.concatenate(values) if values else np.array([])
    finite = finite[np.isfinite(finite)]
    if finite.size:
        limits.append(float(np.max(np.abs(finite))))
    span = 1.15 * max(limits) or 1.0
    ax.set_ylim(-span, span)
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("sliding variable S = λ_ref − λ_meas  [-]", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", ncol=3, fontsize=7)


# --- helpers -----------------------------------------------------------------------------


def _pyplot():
    """matplotlib.pyplot on the Agg backend, imported on first use: importing this module (the report's
    summary table, ``hil run --no-report``) costs no matplotlib (~30 MB of RSS)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _figure(title, rows=1, cols=1, squeeze=True):
    fig, axes = _pyplot().subplots(rows, cols, figsize=FIGURE_SIZE_IN, dpi=FIGURE_DPI, sharex=(cols == 1),
                             squeeze=squeeze, layout="constrained")
    fig.suptitle(title, fontsize=10)
    return fig, axes


def _save(fig, path: Path) -> Path:
    try:
        fig.savefig(path, dpi=FIGURE_DPI, format="png")
    finally:
        _pyplot().close(fig)
    return Path(path)


def _col(trace, name: str) -> np.ndarray:
    return np.asarray(trace[name], dtype=float)


def _run_colour(index: int) -> str:
    return _RUN_COLOURS[index % len(_RUN_COLOURS)]


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(float(value))


def _torque_unit(summary) -> str:
    """The torque axes' label: the normalisation with its value."""
    return (f"torque / τ_peak·G  [-],  τ_peak·G = {float(summary['motor_peak_torque_nm']):g} N·m × "
            f"{float(summary['gear_ratio']):g} = {torque_scale_nm(summary):.0f} N·m  (negative = braking)")


def _mark_handover(ax, trace, *, colour=None, name=None):
    """A dotted vertical line at each entry into the pedal-only hold (mode 4)."""
    for index, time_s in enumerate(handover_times_s(trace)):
        who = f"{name}: " if name else ""
        label = f"{who}hand-over to pedal-only hold at {time_s:.3f} s" if index == 0 else None
        ax.axvline(float(time_s), color=colour or "0.35", ls=":", lw=1.4, gid=HANDOVER_GID, label=label)


def _slip_scale(summary, trace=None):
    """|λ_opt| [-]: the surface's; on a road of pieces the piece's under the car at each tick (the trace's
    ``slip_opt_road``), so that -1 is the tyre-curve peak of the road the wheels are on."""
    if _road_of_pieces(summary) and trace is not None and "slip_opt_road" in trace:
        per_tick = np.abs(_col(trace, "slip_opt_road"))
        if per_tick.size and np.all(np.isfinite(per_tick) & (per_tick > 0)):
            return per_tick
    return abs(float(summary["slip_opt"])) or 1.0


def _road_of_pieces(summary) -> bool:
    return bool(summary.get("road_jumps_m")) or ":" in str(summary.get("surface") or "")


def _shade_stable(ax):
    ax.axhspan(-1.0, 1.0, color="tab:green", alpha=0.08, label="stable region |λ| ≤ |λ_opt|")
    ax.axhline(-1.0, color="tab:green", lw=0.8, ls=":")


def _slip_limits(ax, traces, scales, slip_min_speed_mps: float = SLIP_CONTROL_MIN_SPEED_MPS):
    """Y range from the true and reference slips while V > 1 m/s (slip control ends at the
    low-speed hand-over, where a locked wheel's -1 would squash the plot) and without sensor noise."""
    values = []
    for tr, scale in zip(traces, scales):
        moving = _col(tr, "speed_mps") > slip_min_speed_mps
        for kind in ("slip", "slip_ref"):
            for axle, _ in _AXLES:
                values.append(_col(tr, f"{kind}_{axle}")[moving] / (scale[moving] if np.ndim(scale) else scale))
    finite = np.concatenate(values) if values else np.array([])
    finite = finite[np.isfinite(finite)]
    low = min(-1.5, float(finite.min()) if finite.size else -1.5)
    high = max(0.5, float(finite.max()) if finite.size else 0.5)
    margin = 0.05 * (high - low)
    ax.set_ylim(low - margin, high + margin)


def _histogram(ax, values, colour):
    weights = None
    if isinstance(values, dict) and "bins" in values:    # a StreamStats summary: its bins, weighted
        from hil.nodes.streamstats import StreamStats

        centres, counts = StreamStats.from_dict(values).bins()
        values, weights = np.asarray(centres, dtype=float), np.asarray(counts, dtype=float)
    values = np.asarray(values, dtype=float)
    finite = np.isfinite(values)
    values = values[finite]
    weights = None if weights is None else weights[finite]
    if values.size:
        ax.hist(values, bins=50, weights=weights, color=colour, alpha=0.8)
    else:
        ax.text(0.5, 0.5, "no samples", ha="center", va="center", transform=ax.transAxes)
