"""Summary figures of one run, computed from its trace (see :data:`hil.run.runlog.TRACE_COLUMNS`).

Pure numpy: no bus, no clock, no files. One small function per metric; :func:`summarize`
composes them. Every value :func:`summarize` returns is a plain ``float``/``bool``/``None``
so the result can go straight into ``summary.json``.

Tick semantics: ``time_s`` is the start of a control tick; a tick lasts until the
next row's ``time_s`` (the last tick lasts as long as the one before it).

Definitions (the report prints them under its tables):

- *stopped*: the run ends with V <= ``STOP_SPEED_MPS`` (0.1 m/s). *Stop time* and *stopping
  distance* are where V falls to that speed for the last time (interpolated between ticks).
- A *drive cycle* is a run whose driver follows a target speed (the trace's ``speed_ref_mps``
  is finite somewhere, e.g. the US06 leg): it reports the *distance driven* and no stopping
  distance, ideal or ratio (a cycle that starts at rest has no braking distance to compare).
- *Distance ratio*: stopping distance / ideal stopping distance (both axles at the tyre-curve
  peak the whole way, plus drag).
- *Max slip error*: the largest absolute slip error |λ_ref − λ| over both axles (true slip, not
  normalised), while the brake pedal is pressed, V > ``SLIP_CONTROL_MIN_SPEED_MPS`` (1 m/s) and
  after the first ``SETTLE_TIME_S`` (0.2 s).
- *Time unstable*: the time [s] either axle spends with |λ| > |λ_opt| (beyond the tyre-curve
  peak), with V > 1 m/s and after the first 0.2 s.
- *Recovery time*: only for a *locked start* (both axles at λ = −1 on the first tick, the
  ``locked`` scenario): the time [s] until both axles' |λ| have first come inside the stable
  region |λ| <= |λ_opt| (each axle's crossing interpolated; the later one). None otherwise.
- *Friction energy*: all the energy [J] the friction brakes dissipated; the *moving* part is
  the share while V > 0.1 m/s (a hold at standstill dissipates next to nothing).
  *Friction used*: that moving part exceeds ``FRICTION_USED_MIN_ENERGY_J`` (1 J).
- *Rear/front net torque ratio*: mean rear net torque request over mean front, over the ticks
  in SMC braking (mode 3) with V > ``TORQUE_RATIO_MIN_SPEED_MPS`` (5 m/s) after the first 0.2 s
  (with equal slip on both axles it follows the axle loads; the paper's Fig. 5). None without such ticks.
- *Speed estimate error* (``--estimation on`` only; the keys are absent otherwise): the largest
  relative error |V_est − V|/V of the controller's speed estimate against the true speed, while the
  brake pedal is pressed and V > ``SPEED_ESTIMATE_MIN_SPEED_MPS`` (5 m/s). *Speed probes*: how many
  times the estimator released the rear axle to re-measure V.
- *Recovery after a road change* (a road of pieces only): :func:`jump_recovery_s`; the ideal
  stopping distance then follows the pieces (``plant.road.ideal_stopping_distance_m``), and *time
  unstable*, *recovery time* and the recovery after a road change use the λ_opt of the piece under the
  car at each tick (the trace's ``slip_opt_road``; the plant puts both axles on that piece).
- *Hand-over*: the first tick the controller enters ``LOW_SPEED_HOLD_MODE`` (mode 4,
  pedal-only friction braking below 1 m/s) from another mode.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

AXLES = ("front", "rear")
STOP_SPEED_MPS = 0.1              # at or below: the vehicle counts as stopped [m/s]
SETTLE_TIME_S = 0.2               # initial stretch (reaching phase) left out of the slip metrics [s]
SLIP_CONTROL_MIN_SPEED_MPS = 1.0  # below: the ECU hands over to pedal-only braking; slip metrics end [m/s]
FRICTION_USED_MIN_ENERGY_J = 1.0  # friction energy while moving above which "friction used" [J]
LOCKED_SLIP_MAGNITUDE = 0.99      # |λ| at or above this on the first tick, both axles: a locked start [-]
LOW_SPEED_HOLD_MODE = 4           # controller.brake_controller.Mode.LOW_SPEED_HOLD (trace column "mode")
SMC_BRAKING_MODE = 3              # controller.brake_controller.Mode.SMC_BRAKING
TORQUE_RATIO_MIN_SPEED_MPS = 5.0  # the rear/front torque ratio averages SMC braking above this speed [m/s]
SPEED_ESTIMATE_MIN_SPEED_MPS = 5.0  # the speed-estimate error counts above this speed [m/s]
SPEED_BANDS_MPS: tuple[tuple[float, float | None], ...] = ((20.0, None), (10.0, 20.0), (5.0, 10.0), (1.0, 5.0))


@dataclass(frozen=True)
class Stop:
    """Where the vehicle came to rest for the last time: time [s] and distance travelled [m]."""

    time_s: float
    distance_m: float


def summarize(
    trace: dict[str, np.ndarray],
    *,
    slip_opt: float,
    ideal_stopping_distance_m: float,
    stop_speed_mps: float = STOP_SPEED_MPS,
    settle_time_s: float = SETTLE_TIME_S,
    slip_error_min_speed_mps: float = SLIP_CONTROL_MIN_SPEED_MPS,
    friction_used_min_energy_j: float = FRICTION_USED_MIN_ENERGY_J,
    drive_cycle: bool | None = None,
    locked_start: bool | None = None,
    estimation: bool = False,
) -> dict:
    """Summary metrics of one run (definitions in the module docstring).

    ``slip_opt`` is the (negative, braking-side) optimal slip of the surface [-]; only its
    magnitude is used. ``stop_speed_mps`` [m/s] is the speed at or below which the vehicle
    counts as stopped; ``settle_time_s`` [s] is the initial stretch excluded from the
    slip-error and instability metrics; ``slip_error_min_speed_mps`` [m/s] excludes the
    low-speed end, where slip is ill-conditioned (Eq. 7 divides by V) and the ECU hands over
    to pedal-only friction braking (wheels may lock there, as under any ABS below its cut-out
    speed). ``drive_cycle`` / ``locked_start``: None = decided from the trace
    (:func:`is_drive_cycle`, :func:`is_locked_start`). ``estimation``: the ECU estimated V
    (adds the speed-estimate keys).
    """
    time_s = _column(trace, "time_s")
    if time_s.size == 0:
        raise ValueError("trace is empty")
    cycle = is_drive_cycle(trace) if drive_cycle is None else bool(drive_cycle)
    locked = is_locked_start(trace) if locked_start is None else bool(locked_start)
    stop = final_stop(trace, stop_speed_mps)
    braking_stop = None if cycle else stop
    stopping_distance = None if braking_stop is None else braking_stop.distance_m
    ideal = None if cycle else float(ideal_stopping_distance_m)
    recovery = recovery_times_s(trace, slip_opt) if locked else {axle: None for axle in AXLES}
    moving_friction_j = friction_energy_j(trace, min_speed_mps=stop_speed_mps)
    summary = {
        "stopped": stop is not None,
        "stop_time_s": None if braking_stop is None else braking_stop.time_s,
        "stopping_distance_m": stopping_distance,
        "ideal_stopping_distance_m": ideal,
        "distance_ratio": distance_ratio(stopping_distance, ideal),
        "drive_cycle": cycle,
        "distance_driven_m": distance_driven_m(trace),
        "regen_energy_j": regen_energy_j(trace),
        "friction_energy_j": friction_energy_j(trace),
        "friction_energy_moving_j": moving_friction_j,
        "max_abs_slip_error": max_abs_slip_error(
            trace, settle_time_s=settle_time_s, min_speed_mps=slip_error_min_speed_mps),
        "time_unstable_s": time_unstable_s(
            trace, slip_opt, settle_time_s=settle_time_s, min_speed_mps=slip_error_min_speed_mps),
        "locked_start": locked,
        "recovery_time_s": latest_or_none(recovery.values()),
        "recovery_time_front_s": recovery["front"],
        "recovery_time_rear_s": recovery["rear"],
        "friction_used": moving_friction_j > friction_used_min_energy_j,
        "max_speed_error_mps": max_speed_error_mps(trace),
        "peak_decel_mps2": peak_decel_mps2(trace),
        "net_torque_ratio_rear_front": net_torque_ratio_rear_front(trace, settle_time_s=settle_time_s),
        "handover_time_s": first_or_none(handover_times_s(trace)),
        "duration_s": float(time_s[-1] - time_s[0]),
    }
    if estimation:
        summary["max_speed_estimate_error"] = max_speed_estimate_error(trace)
        summary["speed_probes"] = speed_probes(trace)
        summary["friction_tracking_s"] = friction_tracking_s(trace)
        summary["friction_wrong_s"] = friction_wrong_s(trace)
    return summary


# --- what kind of run ---------------------------------------------------------------------


def is_drive_cycle(trace: dict[str, np.ndarray]) -> bool:
    """True when the driver follows a target speed (``speed_ref_mps`` finite on some tick)."""
    return bool(np.any(np.isfinite(_column(trace, "speed_ref_mps"))))


def is_locked_start(trace: dict[str, np.ndarray], locked_slip: float = LOCKED_SLIP_MAGNITUDE) -> bool:
    """True when both axles start locked: |λ| >= ``locked_slip`` on the first tick."""
    first = [abs(float(_column(trace, f"slip_{axle}")[0])) for axle in AXLES]
    return all(math.isfinite(value) and value >= locked_slip for value in first)


# --- distance and time ------------------------------------------------------------------------


def final_stop(trace: dict[str, np.ndarray], stop_speed_mps: float = STOP_SPEED_MPS) -> Stop | None:
    """Where V falls to ``stop_speed_mps`` [m/s] for the last time (None if the run ends moving).

    "Last time" so that a run starting from rest (the US06 leg) reports the stop at its end,
    not at t = 0. Time and distance are interpolated between the two ticks around the crossing.
    """
    time_s = _column(trace, "time_s")
    speed = _column(trace, "speed_mps")
    distance = _column(trace, "distance_m")
    if not speed[-1] <= stop_speed_mps:
        return None
    moving = np.nonzero(~(speed <= stop_speed_mps))[0]
    index = 0 if moving.size == 0 else int(moving[-1]) + 1
    if index == 0:
        return Stop(float(time_s[0]), float(distance[0]))
    frac = _crossing_fraction(speed[index - 1], speed[index], stop_speed_mps)
    return Stop(float(_lerp(time_s, index, frac)), float(_lerp(distance, index, frac)))


def distance_ratio(stopping_distance_m: float | None, ideal_stopping_distance_m: float | None) -> float | None:
    """Stopping distance over the ideal one [-]; None without a stop or without a positive ideal."""
    if stopping_distance_m is None or ideal_stopping_distance_m is None or not ideal_stopping_distance_m > 0:
        return None
    return float(stopping_distance_m / ideal_stopping_distance_m)


def distance_driven_m(trace: dict[str, np.ndarray]) -> float:
    """Distance travelled over the whole run [m]."""
    distance = _column(trace, "distance_m")
    return float(distance[-1] - distance[0])


def tick_durations_s(time_s: np.ndarray) -> np.ndarray:
    """Duration of each tick [s]: gap to the next row; the last tick repeats the gap before it."""
    time_s = np.asarray(time_s, dtype=float)
    if time_s.size < 2:
        return np.zeros_like(time_s)
    gaps = np.diff(time_s)
    return np.append(gaps, gaps[-1])


# --- energy -------------------------------------------------------------------------------------


def regen_energy_j(trace: dict[str, np.ndarray]) -> float:
    """Energy into the battery [J]: ∫ max(0, −V_b·i_batt) dt (i_batt < 0 when charging, Eq. 9-10)."""
    return integrate_j(charge_power_w(trace), _column(trace, "time_s"))


def charge_power_w(trace: dict[str, np.ndarray]) -> np.ndarray:
    """Power into the battery pack per tick [W] (>= 0; discharging counts as 0)."""
    return np.maximum(0.0, -_column(trace, "battery_voltage_v") * _column(trace, "battery_current_a"))


def friction_energy_j(trace: dict[str, np.ndarray], *, min_speed_mps: float | None = None) -> float:
    """Energy dissipated by the friction brakes [J]; with ``min_speed_mps`` only while V > it."""
    power = _column(trace, "friction_power_w")
    if min_speed_mps is not None:
        power = np.where(_column(trace, "speed_mps") > min_speed_mps, power, 0.0)
    return integrate_j(power, _column(trace, "time_s"))


def integrate_j(power_w: np.ndarray, time_s: np.ndarray) -> float:
    """Trapezoidal integral of a power [W] over time [s] -> energy [J] (NaN samples count as 0)."""
    return float(cumulative_energy_j(power_w, time_s)[-1]) if len(time_s) else 0.0


def cumulative_energy_j(power_w: np.ndarray, time_s: np.ndarray) -> np.ndarray:
    """Running trapezoidal integral of a power [W] over time [s], starting at 0 J."""
    power = np.nan_to_num(np.asarray(power_w, dtype=float))
    time_s = np.asarray(time_s, dtype=float)
    steps = 0.5 * (power[1:] + power[:-1]) * np.diff(time_s)
    return np.concatenate([[0.0], np.cumsum(steps)])


# --- slip ---------------------------------------------------------------------------------------


def slip_metric_mask(trace: dict[str, np.ndarray], *, settle_time_s: float = SETTLE_TIME_S,
                     min_speed_mps: float = SLIP_CONTROL_MIN_SPEED_MPS) -> np.ndarray:
    """Ticks the slip metrics count: after ``settle_time_s`` [s] and with V > ``min_speed_mps`` [m/s]."""
    time_s = _column(trace, "time_s")
    return (time_s >= time_s[0] + settle_time_s) & (_column(trace, "speed_mps") > min_speed_mps)


def max_abs_slip_error(trace: dict[str, np.ndarray], *, settle_time_s: float = SETTLE_TIME_S,
                       min_speed_mps: float = SLIP_CONTROL_MIN_SPEED_MPS) -> float:
    """Largest |λ_ref − λ| [-] over both axles while braking (pedal > 0) in the slip-metric ticks; 0 if none."""
    mask = slip_metric_mask(trace, settle_time_s=settle_time_s, min_speed_mps=min_speed_mps)
    mask &= _column(trace, "brake_pedal") > 0.0
    errors = np.concatenate([np.abs(_column(trace, f"slip_ref_{axle}") - _column(trace, f"slip_{axle}"))[mask]
                             for axle in AXLES])
    errors = errors[np.isfinite(errors)]
    return float(errors.max()) if errors.size else 0.0


def worst_abs_slip(trace: dict[str, np.ndarray]) -> np.ndarray:
    """max(|λ_front|, |λ_rear|) per tick [-]."""
    return np.fmax(*(np.abs(_column(trace, f"slip_{axle}")) for axle in AXLES))


def time_unstable_s(trace: dict[str, np.ndarray], slip_opt: float, *, settle_time_s: float = SETTLE_TIME_S,
                    min_speed_mps: float = SLIP_CONTROL_MIN_SPEED_MPS) -> float:
    """Time [s] with either axle's |λ| > |λ_opt| in the slip-metric ticks (``slip_opt``: one value, or
    one per tick on a road of pieces)."""
    mask = slip_metric_mask(trace, settle_time_s=settle_time_s, min_speed_mps=min_speed_mps)
    unstable = mask & (worst_abs_slip(trace) > np.abs(np.asarray(slip_opt, dtype=float)))
    return float(np.sum(tick_durations_s(_column(trace, "time_s"))[unstable]))


def jump_recovery_s(trace: dict[str, np.ndarray], slip_opt_per_tick: np.ndarray, jumps_m: list[float], *,
                    window_s: float = 2.0, min_speed_mps: float = SLIP_CONTROL_MIN_SPEED_MPS) -> float | None:
    """On a road of pieces: the longest time [s] from a surface change until both axles are back in
    the stable region |λ| <= |λ_opt| of the new piece for good (within ``window_s`` after the change,
    or until the next one; V > ``min_speed_mps``). 0 if neither axle left it; None if the car never
    reached a change while moving."""
    time_s, distance = _column(trace, "time_s"), _column(trace, "distance_m")
    unstable = (worst_abs_slip(trace) > np.abs(slip_opt_per_tick)) & (_column(trace, "speed_mps") > min_speed_mps)
    durations = tick_durations_s(time_s)
    worst = None
    for index, jump in enumerate(jumps_m):
        crossed = np.flatnonzero(distance >= jump)
        if crossed.size == 0 or _column(trace, "speed_mps")[crossed[0]] <= min_speed_mps:
            break
        start = crossed[0]
        following = jumps_m[index + 1] if index + 1 < len(jumps_m) else math.inf
        window = (time_s >= time_s[start]) & (time_s < time_s[start] + window_s) & (distance < following)
        late = np.flatnonzero(window & unstable)
        recovery = 0.0 if late.size == 0 else float(time_s[late[-1]] + durations[late[-1]] - time_s[start])
        worst = recovery if worst is None else max(worst, recovery)
    return worst


def recovery_times_s(trace: dict[str, np.ndarray], slip_opt) -> dict[str, float | None]:
    """Per axle, the time from the start [s] until |λ| first falls to |λ_opt| (interpolated; None if never);
    ``slip_opt``: one value, or one per tick on a road of pieces (the piece under the car)."""
    time_s = _column(trace, "time_s")
    per_tick = np.ndim(slip_opt) > 0
    limits = np.abs(np.asarray(slip_opt, dtype=float)) if per_tick else None
    limit = None if per_tick else abs(float(slip_opt))
    times = {}
    for axle in AXLES:
        magnitude = np.abs(_column(trace, f"slip_{axle}"))
        inside = np.nonzero(magnitude <= (limits if per_tick else limit))[0]
        if inside.size == 0:
            times[axle] = None
            continue
        k = int(inside[0])
        if k == 0:
            times[axle] = 0.0
            continue
        before = magnitude[k - 1]
        level = float(limits[k]) if per_tick else limit
        frac = 1.0 if not np.isfinite(before) else _crossing_fraction(before, magnitude[k], level)
        times[axle] = float(_lerp(time_s, k, frac) - time_s[0])
    return times


def max_abs_s_by_speed(
    trace: dict[str, np.ndarray],
    *,
    bands_mps: tuple[tuple[float, float | None], ...] = SPEED_BANDS_MPS,
    settle_time_s: float = SETTLE_TIME_S,
) -> list[dict]:
    """Largest |S| (Eq. 16, both axles, as the controller saw it) while braking, per speed band.

    A band ``(low, high)`` holds the ticks with ``low < V <= high`` [m/s] (``high`` None: no upper
    limit). "Braking": brake pedal > 0, after the first ``settle_time_s`` [s] (the reaching phase
    from S(0), excluded as in :func:`summarize`). Returns ``[{"low_mps", "high_mps", "max_abs_s"}]``
    in the order given; ``max_abs_s`` is None for a band the run never braked in.
    """
    time_s = _column(trace, "time_s")
    speed = _column(trace, "speed_mps")
    braking = _column(trace, "brake_pedal") > 0.0
    if time_s.size:
        braking &= time_s >= time_s[0] + settle_time_s
    sliding = np.fmax(*(np.abs(_column(trace, f"sliding_{axle}")) for axle in AXLES))
    bands = []
    for low, high in bands_mps:
        inside = braking & (speed > low) & (speed <= (math.inf if high is None else high))
        values = sliding[inside]
        values = values[np.isfinite(values)]
        bands.append({"low_mps": float(low), "high_mps": None if high is None else float(high),
                      "max_abs_s": float(values.max()) if values.size else None})
    return bands


# --- speed and mode -----------------------------------------------------------------------------


def max_speed_error_mps(trace: dict[str, np.ndarray]) -> float | None:
    """Largest |V − V_ref| [m/s] over the ticks with a target speed (None without one)."""
    speed_ref = _column(trace, "speed_ref_mps")
    has_ref = np.isfinite(speed_ref)
    if not np.any(has_ref):
        return None
    return float(np.max(np.abs(_column(trace, "speed_mps")[has_ref] - speed_ref[has_ref])))


def max_speed_estimate_error(trace: dict[str, np.ndarray],
                             min_speed_mps: float = SPEED_ESTIMATE_MIN_SPEED_MPS) -> float | None:
    """max |V_est - V|/V while braking above ``min_speed_mps`` [-]; None without such ticks."""
    speed = _column(trace, "speed_mps")
    mask = (speed > min_speed_mps) & (_column(trace, "brake_pedal") > 0.0)
    if not np.any(mask):
        return None
    return float(np.max(np.abs(_column(trace, "speed_est_mps")[mask] - speed[mask]) / speed[mask]))


def _friction_mask(trace: dict[str, np.ndarray], min_speed_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """(braking above ``min_speed_mps``, the assumed mu_max differs from the road's under the car) per tick."""
    braking = (_column(trace, "brake_pedal") > 0.0) & (_column(trace, "speed_mps") > min_speed_mps)
    wrong = ~np.isclose(_column(trace, "mu_max_est"), _column(trace, "mu_max_road"), rtol=1e-9, atol=0.0)
    return braking, wrong


def friction_tracking_s(trace: dict[str, np.ndarray], min_speed_mps: float = SLIP_CONTROL_MIN_SPEED_MPS,
                        window_s: float = 2.0) -> float | None:
    """The longest time [s] from the start of braking or a change of the road under the car until the
    mu_max the controller assumes equals the road's for good (within ``window_s``, or until the next
    change; braking, V > ``min_speed_mps``); 0 if it was right from the start. None without braking."""
    time_s = _column(trace, "time_s")
    braking, wrong = _friction_mask(trace, min_speed_mps)
    if not np.any(braking):
        return None
    road = _column(trace, "mu_max_road")
    starts = [int(np.flatnonzero(braking)[0])]
    starts += [int(k) + 1 for k in np.flatnonzero(np.diff(road) != 0.0) if braking[int(k) + 1]]
    durations = tick_durations_s(time_s)
    worst = 0.0
    for index, start in enumerate(starts):
        end = starts[index + 1] if index + 1 < len(starts) else time_s.size
        window = np.zeros(time_s.size, bool)
        window[start:end] = True
        window &= time_s < time_s[start] + window_s
        late = np.flatnonzero(window & braking & wrong)
        if late.size:
            worst = max(worst, float(time_s[late[-1]] + durations[late[-1]] - time_s[start]))
    return worst


def friction_wrong_s(trace: dict[str, np.ndarray], min_speed_mps: float = SLIP_CONTROL_MIN_SPEED_MPS) -> float:
    """Total braking time [s] (V > ``min_speed_mps``) in which the assumed mu_max was not the road's."""
    braking, wrong = _friction_mask(trace, min_speed_mps)
    return float(np.sum(tick_durations_s(_column(trace, "time_s"))[braking & wrong]))


def speed_probes(trace: dict[str, np.ndarray]) -> float:
    """How many times the speed estimator released the rear axle (rising edges of ``speed_probe``)."""
    probe = _column(trace, "speed_probe") > 0.5
    return float(np.count_nonzero(probe[1:] & ~probe[:-1]) + (1 if probe.size and probe[0] else 0))


def peak_decel_mps2(trace: dict[str, np.ndarray]) -> float:
    """Largest tick-to-tick deceleration −ΔV/Δt [m/s²] (0 when the car never slows)."""
    time_s = _column(trace, "time_s")
    if time_s.size < 2:
        return 0.0
    gaps = np.diff(time_s)
    accel = np.diff(_column(trace, "speed_mps")) / np.where(gaps > 0, gaps, np.inf)
    return float(max(0.0, np.nanmax(-accel)))


def net_torque_ratio_rear_front(trace: dict[str, np.ndarray], *, settle_time_s: float = SETTLE_TIME_S,
                                min_speed_mps: float = TORQUE_RATIO_MIN_SPEED_MPS) -> float | None:
    """Mean rear over mean front net torque request [-] in SMC braking above ``min_speed_mps`` [m/s]."""
    time_s = _column(trace, "time_s")
    window = ((_column(trace, "mode") == SMC_BRAKING_MODE) & (_column(trace, "speed_mps") > min_speed_mps)
              & (time_s >= time_s[0] + settle_time_s))
    if not np.any(window):
        return None
    front = float(np.mean(_column(trace, "torque_net_front_nm")[window]))
    rear = float(np.mean(_column(trace, "torque_net_rear_nm")[window]))
    return rear / front if front != 0.0 else None


def handover_times_s(trace: dict[str, np.ndarray], mode: int = LOW_SPEED_HOLD_MODE) -> np.ndarray:
    """Times [s] of the ticks where the controller enters ``mode`` from another one (not the first tick)."""
    codes = _column(trace, "mode")
    entering = np.nonzero((codes[1:] == mode) & (codes[:-1] != mode))[0] + 1
    return _column(trace, "time_s")[entering]


# --- helpers ------------------------------------------------------------------------------------


def first_or_none(values) -> float | None:
    values = list(values)
    return float(values[0]) if values else None


def latest_or_none(values) -> float | None:
    """The largest value, or None if any is None (an axle that never got there)."""
    values = list(values)
    if not values or any(value is None for value in values):
        return None
    return float(max(values))


def _crossing_fraction(before: float, after: float, level: float) -> float:
    """Where between two samples a straight line from ``before`` to ``after`` reaches ``level`` (0..1)."""
    if before == after:
        return 1.0
    return float(np.clip((before - level) / (before - after), 0.0, 1.0))


def _lerp(values: np.ndarray, index: int, frac: float) -> float:
    return float(values[index - 1] + frac * (values[index] - values[index - 1]))


def _column(trace: dict[str, np.ndarray], name: str) -> np.ndarray:
    try:
        return np.asarray(trace[name], dtype=float)
    except KeyError:
        raise ValueError(f"trace has no column {name!r}") from None
