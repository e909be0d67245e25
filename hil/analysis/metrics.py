"""Summary figures of one run, computed from its trace (see :data:`hil.run.runlog.TRACE_COLUMNS`).

Pure numpy: no bus, no clock, no files. Every value returned by :func:`summarize`
is a plain ``float``/``bool``/``None`` so the result can go straight into
``summary.json``.

Tick semantics: ``time_s`` is the start of a control tick; a tick lasts until the
next row's ``time_s`` (the last tick lasts as long as the one before it).
"""
from __future__ import annotations

import numpy as np


def summarize(
    trace: dict[str, np.ndarray],
    *,
    slip_opt: float,
    ideal_stopping_distance_m: float,
    stop_speed_mps: float = 0.1,
    settle_time_s: float = 0.2,
    slip_error_min_speed_mps: float = 1.0,
) -> dict:
    """Summary metrics of one run.

    ``slip_opt`` is the (negative, braking-side) optimal slip of the surface [-];
    only its magnitude is used. ``stop_speed_mps`` [m/s] is the speed at or below
    which the vehicle counts as stopped; ``settle_time_s`` [s] is the initial
    stretch excluded from the slip-error and instability metrics;
    ``slip_error_min_speed_mps`` [m/s] excludes the low-speed end, where slip is
    ill-conditioned (Eq. 7 divides by V) and the ECU hands over to pedal-only friction
    braking (wheels may lock there, as under any ABS below its cut-out speed): it bounds
    both the slip error and the time-unstable metrics.
    """
    time_s = _column(trace, "time_s")
    if time_s.size == 0:
        raise ValueError("trace is empty")
    speed = _column(trace, "speed_mps")
    distance = _column(trace, "distance_m")
    slip_f = _column(trace, "slip_front")
    slip_r = _column(trace, "slip_rear")
    slip_ref_f = _column(trace, "slip_ref_front")
    slip_ref_r = _column(trace, "slip_ref_rear")
    brake = _column(trace, "brake_pedal")
    limit = abs(float(slip_opt))
    t0 = float(time_s[0])
    dt = tick_durations_s(time_s)
    settled = time_s >= t0 + settle_time_s

    stop_index = _final_stop_index(speed, stop_speed_mps)
    stopped = stop_index is not None
    stop_time = stopping_distance = None
    if stopped:
        stop_time, stopping_distance = _interpolate_crossing(
            time_s, distance, speed, stop_speed_mps, stop_index
        )
    distance_ratio = None
    if stopping_distance is not None and ideal_stopping_distance_m > 0:
        distance_ratio = stopping_distance / ideal_stopping_distance_m

    # Battery power into the pack: P = -V_b * i_batt (i_batt < 0 when charging, Eq. 9-10).
    charge_power_w = np.maximum(
        0.0, -_column(trace, "battery_voltage_v") * _column(trace, "battery_current_a")
    )
    regen_energy = integrate_j(charge_power_w, time_s)
    friction_energy = integrate_j(_column(trace, "friction_power_w"), time_s)

    error_mask = settled & (speed > slip_error_min_speed_mps) & (brake > 0.0)
    errors = np.concatenate(
        [np.abs(slip_ref_f - slip_f)[error_mask], np.abs(slip_ref_r - slip_r)[error_mask]]
    )
    errors = errors[np.isfinite(errors)]
    max_slip_error = float(errors.max()) if errors.size else 0.0

    worst_slip = np.fmax(np.abs(slip_f), np.abs(slip_r))
    unstable = settled & (speed > slip_error_min_speed_mps) & (worst_slip > limit)
    time_unstable = float(np.sum(dt[unstable]))

    recovery_time = _recovery_time_s(time_s, worst_slip, limit)

    # friction *braking*: torque while the car moves (a friction hold at standstill dissipates nothing)
    moving = speed > stop_speed_mps
    friction_used = bool(
        np.any(moving & (_column(trace, "torque_friction_front_nm") > 1.0))
        or np.any(moving & (_column(trace, "torque_friction_rear_nm") > 1.0))
    )

    speed_ref = _column(trace, "speed_ref_mps")
    has_ref = np.isfinite(speed_ref)
    max_speed_error = (
        float(np.max(np.abs(speed[has_ref] - speed_ref[has_ref]))) if np.any(has_ref) else None
    )

    if time_s.size > 1:
        accel = np.diff(speed) / np.where(np.diff(time_s) > 0, np.diff(time_s), np.inf)
        peak_decel = float(max(0.0, np.nanmax(-accel)))
    else:
        peak_decel = 0.0

    return {
        "stopped": bool(stopped),
        "stop_time_s": _opt_float(stop_time),
        "stopping_distance_m": _opt_float(stopping_distance),
        "ideal_stopping_distance_m": float(ideal_stopping_distance_m),
        "distance_ratio": _opt_float(distance_ratio),
        "regen_energy_j": regen_energy,
        "friction_energy_j": friction_energy,
        "max_abs_slip_error": max_slip_error,
        "time_unstable_s": time_unstable,
        "recovery_time_s": _opt_float(recovery_time),
        "friction_used": friction_used,
        "max_speed_error_mps": max_speed_error,
        "peak_decel_mps2": peak_decel,
        "duration_s": float(time_s[-1] - t0),
    }


def tick_durations_s(time_s: np.ndarray) -> np.ndarray:
    """Duration of each tick [s]: gap to the next row; the last tick repeats the gap before it."""
    time_s = np.asarray(time_s, dtype=float)
    if time_s.size < 2:
        return np.zeros_like(time_s)
    gaps = np.diff(time_s)
    return np.append(gaps, gaps[-1])


def integrate_j(power_w: np.ndarray, time_s: np.ndarray) -> float:
    """Trapezoidal integral of a power [W] over time [s] -> energy [J] (NaN samples count as 0)."""
    return float(cumulative_energy_j(power_w, time_s)[-1]) if len(time_s) else 0.0


def cumulative_energy_j(power_w: np.ndarray, time_s: np.ndarray) -> np.ndarray:
    """Running trapezoidal integral of a power [W] over time [s], starting at 0 J."""
    power = np.nan_to_num(np.asarray(power_w, dtype=float))
    time_s = np.asarray(time_s, dtype=float)
    steps = 0.5 * (power[1:] + power[:-1]) * np.diff(time_s)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _column(trace: dict[str, np.ndarray], name: str) -> np.ndarray:
    try:
        return np.asarray(trace[name], dtype=float)
    except KeyError:
        raise ValueError(f"trace has no column {name!r}") from None


def _final_stop_index(speed: np.ndarray, stop_speed_mps: float) -> int | None:
    """First index of the final stretch with speed <= stop speed (None if the run ends moving).

    "Final stretch" so that a run starting from rest (the US06 leg) reports the stop
    at its end, not at t = 0.
    """
    if not speed[-1] <= stop_speed_mps:
        return None
    moving = np.nonzero(~(speed <= stop_speed_mps))[0]
    return 0 if moving.size == 0 else int(moving[-1]) + 1


def _interpolate_crossing(
    time_s: np.ndarray, distance: np.ndarray, speed: np.ndarray, level: float, index: int
) -> tuple[float, float]:
    """Time and distance where ``speed`` falls to ``level`` between rows index-1 and index."""
    if index == 0:
        return float(time_s[0]), float(distance[0])
    v0, v1 = speed[index - 1], speed[index]
    frac = 1.0 if v0 == v1 else float(np.clip((v0 - level) / (v0 - v1), 0.0, 1.0))
    t = time_s[index - 1] + frac * (time_s[index] - time_s[index - 1])
    d = distance[index - 1] + frac * (distance[index] - distance[index - 1])
    return float(t), float(d)


def _recovery_time_s(time_s: np.ndarray, worst_slip: np.ndarray, limit: float) -> float | None:
    """Time from the start until max(|slip_f|, |slip_r|) first falls to ``limit`` (interpolated)."""
    inside = np.nonzero(worst_slip <= limit)[0]
    if inside.size == 0:
        return None
    k = int(inside[0])
    if k == 0:
        return 0.0
    s0, s1 = worst_slip[k - 1], worst_slip[k]
    frac = 1.0 if not np.isfinite(s0) or s0 == s1 else float(np.clip((s0 - limit) / (s0 - s1), 0, 1))
    crossing = time_s[k - 1] + frac * (time_s[k] - time_s[k - 1])
    return float(crossing - time_s[0])


def _opt_float(value) -> float | None:
    return None if value is None else float(value)
