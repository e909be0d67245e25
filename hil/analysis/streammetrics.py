"""The summary metrics of a run computed chunk by chunk, in fixed space: for runs of any length.

:class:`TraceSummary` takes the trace in chunks of rows (``add``), as the run produces it, and
returns the same keys as :func:`hil.analysis.metrics.summarize` (the definitions are there) plus,
for a run of several drive cycles, one row per cycle (``per_cycle``): distance driven, energy
regenerated into the battery, friction energy, max slip error and SOC at the end of the cycle.
It keeps only running sums, extremes and the last row of the previous chunk, never the trace.

On a road of pieces it adds the recovery after each road change, with ``--estimation on`` the speed and
road estimates' keys, and with lagged actuators, lag fill or a model mismatch the actuation keys
(:func:`hil.run.metadata.run_summary`'s keys, in its order, via :func:`hil.run.metadata.streamed_run_summary`).

Cross-checked against :func:`summarize` and ``run_summary`` on whole traces
(``tests/hil/analysis/test_streammetrics.py``): equal bit for bit, except the time unstable, the
rear/front torque ratio, the time with the wrong road and the actuation RMS and shares, whose sums are
added in a different order (relative difference ~1e-15).
"""
from __future__ import annotations

import math

import numpy as np

from hil.analysis.metrics import (AXLES, FRICTION_USED_MIN_ENERGY_J, SETTLE_TIME_S, SLIP_CONTROL_MIN_SPEED_MPS,
                                  SMC_BRAKING_MODE, STOP_SPEED_MPS, TORQUE_RATIO_MIN_SPEED_MPS, LOW_SPEED_HOLD_MODE,
                                  distance_ratio, latest_or_none)

_CYCLE_EPS_S = 1e-9   # a row at k x period (within float rounding) starts cycle k


class TraceSummary:
    """Streaming :func:`~hil.analysis.metrics.summarize` (same keys) plus per-cycle rows.

    ``drive_cycle`` and ``locked_start`` are the scenario's (a stream cannot look ahead);
    ``cycle_period_s`` [s] splits the run into ``cycle_count`` cycles for :meth:`per_cycle` (None: no split).
    ``road``: a road of pieces (:class:`plant.road.Road`): the stable region is then the piece's under the car
    at each row (the trace's ``slip_opt_road``) and the result adds ``road_jumps_m`` and ``jump_recovery_s``
    (:func:`hil.analysis.metrics.jump_recovery_s`). ``estimation``: the ECU estimated V and the road (adds
    summarize()'s speed- and road-estimate keys); ``actuation_gear_ratio``: the run had lagged actuators, lag fill
    or a model mismatch (adds :func:`hil.analysis.actuation.actuation_summary`'s keys; the motors' gear ratio).
    """

    def __init__(self, *, slip_opt: float, ideal_stopping_distance_m: float, drive_cycle: bool, locked_start: bool,
                 cycle_period_s: float | None = None, cycle_count: int | None = None, stop_speed_mps: float = STOP_SPEED_MPS,
                 settle_time_s: float = SETTLE_TIME_S, slip_error_min_speed_mps: float = SLIP_CONTROL_MIN_SPEED_MPS,
                 friction_used_min_energy_j: float = FRICTION_USED_MIN_ENERGY_J, road=None, estimation: bool = False,
                 actuation_gear_ratio: float | None = None):
        self.slip_limit = abs(float(slip_opt))
        self.road = None if road is None or road.uniform else road
        self._jumps = _JumpRecovery(self.road, slip_error_min_speed_mps) if self.road is not None else None
        self._estimates = _Estimates(slip_error_min_speed_mps) if estimation else None
        self._actuation = _Actuation(actuation_gear_ratio) if actuation_gear_ratio is not None else None
        self.ideal = float(ideal_stopping_distance_m)
        self.drive_cycle, self.locked_start = bool(drive_cycle), bool(locked_start)
        self.cycle_period_s = cycle_period_s
        self.cycle_count = cycle_count        # the run's last row (at N x period) ends cycle N
        self.stop_speed, self.settle, self.slip_min_speed = stop_speed_mps, settle_time_s, slip_error_min_speed_mps
        self.friction_used_min_j = friction_used_min_energy_j
        self.rows = 0
        self._prev: dict[str, np.ndarray] | None = None     # the last row seen, as 1-row arrays
        self.t0 = self.d0 = math.nan
        self._any_moving = False
        self._stop_pair = None                               # (t, v, d) before and after the last fall to the stop speed
        self._regen_j = self._friction_j = self._friction_moving_j = 0.0
        self._max_slip_error = 0.0
        self._unstable_s = 0.0
        self._last_unstable = False
        self._last_gap_s = 0.0
        self._recovery: dict[str, float | None] = {axle: None for axle in AXLES}
        self._max_speed_error: float | None = None
        self._peak_decel = -math.inf
        self._torque_sums = [0.0, 0.0, 0]                    # front, rear, ticks
        self._handover: float | None = None
        self._cycles: dict[int, dict] = {}

    # -- feeding ------------------------------------------------------------------------------------

    def add(self, chunk: dict[str, np.ndarray]) -> None:
        """The next rows of the trace (columns of :data:`hil.nodes.trace.TRACE_COLUMNS`, in time order)."""
        n = len(chunk["time_s"])
        if n == 0:
            return
        chunk = {name: np.asarray(values, dtype=float) for name, values in chunk.items()}
        first = self._prev is None
        if first:
            self.t0, self.d0 = float(chunk["time_s"][0]), float(chunk["distance_m"][0])
        ext = chunk if first else {name: np.concatenate([self._prev[name], chunk[name]]) for name in chunk}
        offset = 0 if first else 1            # ext row offset + i is chunk row i
        t, v = ext["time_s"], ext["speed_mps"]

        # final stop: the last moving row and the row after it
        moving = np.nonzero(~(v <= self.stop_speed))[0]
        if moving.size:
            self._any_moving = True
            m = int(moving[-1])
            self._stop_pair = None if m == len(t) - 1 else \
                ((t[m], v[m], ext["distance_m"][m]), (t[m + 1], v[m + 1], ext["distance_m"][m + 1]))

        # energies: trapezoids over the steps, added in the order summarize's cumsum adds them
        if len(t) > 1:
            dt = np.diff(t)
            charge = np.nan_to_num(np.maximum(0.0, -ext["battery_voltage_v"] * ext["battery_current_a"]))
            friction = np.nan_to_num(ext["friction_power_w"])
            friction_moving = np.nan_to_num(np.where(v > self.stop_speed, ext["friction_power_w"], 0.0))
            regen_steps = 0.5 * (charge[1:] + charge[:-1]) * dt
            friction_steps = 0.5 * (friction[1:] + friction[:-1]) * dt
            self._regen_j = _running_sum(self._regen_j, regen_steps)
            self._friction_j = _running_sum(self._friction_j, friction_steps)
            self._friction_moving_j = _running_sum(
                self._friction_moving_j, 0.5 * (friction_moving[1:] + friction_moving[:-1]) * dt)
        else:
            dt = regen_steps = friction_steps = np.zeros(0)

        # slip metrics (over the new rows)
        slip_ticks = (t >= self.t0 + self.settle) & (v > self.slip_min_speed)
        braking = slip_ticks & (ext["brake_pedal"] > 0.0)
        errors = np.fmax(*(np.abs(ext[f"slip_ref_{axle}"] - ext[f"slip_{axle}"]) for axle in AXLES))
        errors_new = np.where(braking, errors, np.nan)[offset:]
        if np.any(np.isfinite(errors_new)):
            self._max_slip_error = max(self._max_slip_error, float(np.nanmax(errors_new)))
        worst = np.fmax(*(np.abs(ext[f"slip_{axle}"]) for axle in AXLES))
        limit = self.slip_limit if self.road is None else np.abs(ext["slip_opt_road"])   # the piece under the car
        unstable = slip_ticks & (worst > limit)
        if self._jumps is not None:
            self._jumps.add(ext, offset, (worst > limit) & (v > self.slip_min_speed))
        if self._estimates is not None:
            self._estimates.add(ext, offset, first)
        if self._actuation is not None:
            self._actuation.add(ext, offset)
        if len(t) > 1:
            self._unstable_s += float(np.sum(dt[unstable[:-1]]))
            self._last_gap_s = float(dt[-1])
        self._last_unstable = bool(unstable[-1])

        if self.locked_start:
            for axle in AXLES:
                if self._recovery[axle] is not None:
                    continue
                magnitude = np.abs(ext[f"slip_{axle}"])
                inside = np.nonzero(magnitude[offset:] <= (limit if self.road is None else limit[offset:]))[0]
                if inside.size:
                    k = int(inside[0]) + offset
                    if first and k == 0:
                        self._recovery[axle] = 0.0
                    else:
                        before = magnitude[k - 1]
                        level = self.slip_limit if self.road is None else float(limit[k])
                        frac = 1.0 if not np.isfinite(before) else _crossing_fraction(before, magnitude[k], level)
                        self._recovery[axle] = float(t[k - 1] + frac * (t[k] - t[k - 1]) - self.t0)

        ref = ext["speed_ref_mps"][offset:]
        has_ref = np.isfinite(ref)
        if np.any(has_ref):
            error = float(np.max(np.abs(v[offset:][has_ref] - ref[has_ref])))
            self._max_speed_error = error if self._max_speed_error is None else max(self._max_speed_error, error)

        if len(t) > 1:
            accel = np.diff(v) / np.where(dt > 0, dt, np.inf)
            if np.any(~np.isnan(accel)):
                self._peak_decel = max(self._peak_decel, float(np.nanmax(-accel)))

        window = ((ext["mode"] == SMC_BRAKING_MODE) & (v > TORQUE_RATIO_MIN_SPEED_MPS)
                  & (t >= self.t0 + self.settle))[offset:]
        if np.any(window):
            self._torque_sums[0] += float(np.sum(ext["torque_net_front_nm"][offset:][window]))
            self._torque_sums[1] += float(np.sum(ext["torque_net_rear_nm"][offset:][window]))
            self._torque_sums[2] += int(np.count_nonzero(window))

        if self._handover is None and len(t) > 1:
            codes = ext["mode"]
            entering = np.nonzero((codes[1:] == LOW_SPEED_HOLD_MODE) & (codes[:-1] != LOW_SPEED_HOLD_MODE))[0]
            if entering.size:
                self._handover = float(t[int(entering[0]) + 1])

        if self.cycle_period_s:
            self._add_cycles(ext, offset, dt, regen_steps, friction_steps, np.where(braking, errors, np.nan))

        self.rows += n
        self._prev = {name: values[-1:].copy() for name, values in chunk.items()}   # not a view of the caller's block

    def _add_cycles(self, ext, offset, dt, regen_steps, friction_steps, errors) -> None:
        t = ext["time_s"]
        index = np.floor((t - self.t0 + _CYCLE_EPS_S) / self.cycle_period_s).astype(int)
        if self.cycle_count:
            index = np.minimum(index, self.cycle_count - 1)
        steps_index = index[:-1]            # a step belongs to the cycle of the row it starts from
        for cycle in np.unique(index[offset:]).tolist():
            rows = np.nonzero(index == cycle)[0]
            new_rows = rows[rows >= offset]
            entry = self._cycles.get(cycle)
            if entry is None:
                start = int(new_rows[0])
                entry = self._cycles[cycle] = {"cycle": cycle + 1, "start_s": float(t[start]),
                                               "start_distance_m": float(ext["distance_m"][start]),
                                               "regen_energy_j": 0.0, "friction_energy_j": 0.0,
                                               "max_abs_slip_error": 0.0}
            last = int(new_rows[-1])
            entry["end_s"] = float(t[last])
            entry["distance_driven_m"] = float(ext["distance_m"][last]) - entry["start_distance_m"]
            entry["soc_end"] = float(ext["soc"][last])
            cycle_errors = errors[new_rows]
            if np.any(np.isfinite(cycle_errors)):
                entry["max_abs_slip_error"] = max(entry["max_abs_slip_error"], float(np.nanmax(cycle_errors)))
        for cycle in np.unique(steps_index).tolist():
            if cycle not in self._cycles:
                continue
            picked = steps_index == cycle
            self._cycles[cycle]["regen_energy_j"] += float(np.sum(regen_steps[picked]))
            self._cycles[cycle]["friction_energy_j"] += float(np.sum(friction_steps[picked]))

    # -- results ------------------------------------------------------------------------------------

    def result(self) -> dict:
        """The keys of :func:`hil.analysis.metrics.summarize` over every row added."""
        if self._prev is None:
            raise ValueError("trace is empty")
        last = {name: float(values[0]) for name, values in self._prev.items()}
        stop = None
        if last["speed_mps"] <= self.stop_speed:
            if not self._any_moving:
                stop = (self.t0, self.d0)
            elif self._stop_pair is not None:
                (t1, v1, d1), (t2, v2, d2) = self._stop_pair
                frac = _crossing_fraction(v1, v2, self.stop_speed)
                stop = (float(t1 + frac * (t2 - t1)), float(d1 + frac * (d2 - d1)))
        braking_stop = None if self.drive_cycle else stop
        stopping = None if braking_stop is None else braking_stop[1]
        ideal = None if self.drive_cycle else self.ideal
        unstable_s = self._unstable_s + (self._last_gap_s if self._last_unstable and self.rows > 1 else 0.0)
        front, rear, ticks = self._torque_sums
        ratio = None
        if ticks:
            ratio = (rear / ticks) / (front / ticks) if front != 0.0 else None
        recovery = self._recovery if self.locked_start else {axle: None for axle in AXLES}
        result = {
            "stopped": stop is not None,
            "stop_time_s": None if braking_stop is None else braking_stop[0],
            "stopping_distance_m": stopping,
            "ideal_stopping_distance_m": ideal,
            "distance_ratio": distance_ratio(stopping, ideal),
            "drive_cycle": self.drive_cycle,
            "distance_driven_m": float(last["distance_m"] - self.d0),
            "regen_energy_j": self._regen_j,
            "friction_energy_j": self._friction_j,
            "friction_energy_moving_j": self._friction_moving_j,
            "max_abs_slip_error": self._max_slip_error,
            "time_unstable_s": float(unstable_s),
            "locked_start": self.locked_start,
            "recovery_time_s": latest_or_none(recovery.values()),
            "recovery_time_front_s": recovery["front"],
            "recovery_time_rear_s": recovery["rear"],
            "friction_used": self._friction_moving_j > self.friction_used_min_j,
            "max_speed_error_mps": self._max_speed_error,
            "peak_decel_mps2": float(max(0.0, self._peak_decel)) if self.rows > 1 else 0.0,
            "net_torque_ratio_rear_front": ratio,
            "handover_time_s": self._handover,
            "duration_s": float(last["time_s"] - self.t0),
        }
        if self._estimates is not None:
            result.update(self._estimates.result(last["time_s"], self._last_gap_s))
        if self._jumps is not None:
            result.update(self._jumps.result(float(last["distance_m"]), last["time_s"], self._last_gap_s))
        return result

    def actuation(self) -> dict:
        """:func:`hil.analysis.actuation.actuation_summary` over every row added (``actuation_gear_ratio`` given)."""
        return self._actuation.result()

    def per_cycle(self) -> list[dict]:
        """One row per drive cycle (in order): cycle number, start/end time [s], distance driven [m],
        regenerated and friction energy [J], max slip error [-] and SOC at the end [0..1]."""
        keys = ("cycle", "start_s", "end_s", "distance_driven_m", "regen_energy_j", "friction_energy_j",
                "max_abs_slip_error", "soc_end")
        return [{key: self._cycles[cycle][key] for key in keys} for cycle in sorted(self._cycles)]


class _Estimates:
    """The streaming form of summarize()'s ``--estimation on`` keys (hil.analysis.metrics: max_speed_estimate_error,
    speed_probes, friction_tracking_s, friction_wrong_s)."""

    def __init__(self, min_speed_mps: float, window_s: float = 2.0):
        self.min_speed, self.window_s = min_speed_mps, window_s
        self.max_error: float | None = None
        self.probes = 0
        self.wrong_s = 0.0
        self.any_braking = False
        self.worst = 0.0
        self.window = None          # [start_s, late_end_s or None] of the open tracking window
        self.pending_late = None    # the time of the previous row when it was braking with the wrong road
        self.pending_wrong = None   # the time of the previous row when it counts in friction_wrong_s

    def add(self, ext, offset: int, first: bool) -> None:
        from hil.analysis.metrics import SPEED_ESTIMATE_MIN_SPEED_MPS

        t, v, pedal = ext["time_s"], ext["speed_mps"], ext["brake_pedal"]
        mask = (v > SPEED_ESTIMATE_MIN_SPEED_MPS) & (pedal > 0.0)
        new = mask[offset:]
        if np.any(new):
            error = float(np.max(np.abs(ext["speed_est_mps"][offset:][new] - v[offset:][new]) / v[offset:][new]))
            self.max_error = error if self.max_error is None else max(self.max_error, error)
        probe = ext["speed_probe"] > 0.5
        self.probes += int(np.count_nonzero(probe[1:] & ~probe[:-1])) + (1 if first and probe[0] else 0)
        braking = (pedal > 0.0) & (v > self.min_speed)
        wrong = ~np.isclose(ext["mu_max_est"], ext["mu_max_road"], rtol=1e-9, atol=0.0)
        road = ext["mu_max_road"]
        for i in range(offset, len(t)):
            ti = float(t[i])
            if self.pending_wrong is not None:   # the previous row's duration: the gap to this one
                self.wrong_s += ti - self.pending_wrong
                self.pending_wrong = None
            if self.pending_late is not None:
                self.window[1] = self.pending_late + (ti - self.pending_late)
                self.pending_late = None
            if not braking[i]:
                if self.window is not None and ti >= self.window[0] + self.window_s:
                    self._close()
                continue
            changed = i > 0 and road[i] != road[i - 1]
            if not self.any_braking or changed:   # the start of braking, or a change of the road under the car
                if self.window is not None:
                    self._close()
                self.any_braking = True
                self.window = [ti, None]
            elif self.window is not None and ti >= self.window[0] + self.window_s:
                self._close()
            if wrong[i]:
                self.pending_wrong = ti
                if self.window is not None:
                    self.pending_late = ti

    def _close(self) -> None:
        start, late_end = self.window
        if late_end is not None:
            self.worst = max(self.worst, late_end - start)
        self.window = None

    def result(self, last_time_s: float, last_gap_s: float) -> dict:
        wrong_s, worst = self.wrong_s, self.worst
        if self.pending_wrong is not None:   # the last row: it lasts the gap before it
            wrong_s += last_gap_s
        if self.window is not None:
            start, late_end = self.window
            if self.pending_late is not None:
                late_end = last_time_s + last_gap_s
            if late_end is not None:
                worst = max(worst, late_end - start)
        return {"max_speed_estimate_error": self.max_error, "speed_probes": float(self.probes),
                "friction_tracking_s": worst if self.any_braking else None, "friction_wrong_s": float(wrong_s)}


class _Actuation:
    """The streaming form of :func:`hil.analysis.actuation.actuation_summary`."""

    def __init__(self, gear_ratio: float):
        self.gear = gear_ratio
        self.start_s = math.inf      # the first braking row
        self.squares = [0.0, 0]      # slip control: sum of squared errors, count (both axles)
        self.rise_squares = [0.0, 0]
        self.motor = self.friction = 0.0

    def add(self, ext, offset: int) -> None:
        from hil.analysis.actuation import RISE_WINDOW_S, SMC_BRAKING_MODE

        rows = {name: values[offset:] for name, values in ext.items()}
        braking = rows["brake_pedal"] > 0.0
        if math.isinf(self.start_s) and braking.any():
            self.start_s = float(rows["time_s"][np.argmax(braking)])
        control = braking & (rows["mode"] == SMC_BRAKING_MODE) & (rows["speed_mps"] > SLIP_CONTROL_MIN_SPEED_MPS)
        rise = control & (rows["time_s"] < self.start_s + RISE_WINDOW_S)
        for axle in AXLES:
            error = (self.gear * rows[f"torque_motor_{axle}_applied_nm"] - rows[f"torque_friction_{axle}_applied_nm"]
                     - rows[f"torque_net_{axle}_nm"])
            for totals, mask in ((self.squares, control), (self.rise_squares, rise)):
                totals[0] += float(np.sum(error[mask] ** 2))
                totals[1] += int(np.count_nonzero(mask))
            self.motor += float(np.sum(-self.gear * rows[f"torque_motor_{axle}_applied_nm"][rise]))
            self.friction += float(np.sum(rows[f"torque_friction_{axle}_applied_nm"][rise]))

    def result(self) -> dict:
        def rms(totals):
            return math.sqrt(totals[0] / totals[1]) if totals[1] else None

        total = self.motor + self.friction
        return {"net_torque_tracking_rms_nm": rms(self.squares), "net_torque_tracking_rise_rms_nm": rms(self.rise_squares),
                "motor_share_friction_rise": self.motor / total if total > 0 else None}


class _JumpRecovery:
    """The streaming form of :func:`hil.analysis.metrics.jump_recovery_s`: per surface change, from the first
    row at or beyond it (V above ``min_speed_mps`` there, else no later change counts), the end of the last
    unstable row in the window (2 s, or until the next change)."""

    def __init__(self, road, min_speed_mps: float, window_s: float = 2.0):
        self.road, self.min_speed, self.window_s = road, min_speed_mps, window_s
        self.next_jump = road.switch_m          # the first change; later ones from road.jumps_m
        self.done = False                       # a change reached at V <= min_speed: no later change counts
        self.window = None                      # [jump, start_s, following_m, late_end_s or None] of the open window
        self.recoveries: list[tuple[float, float]] = []   # (jump [m], recovery [s]) of each closed window
        self.pending_late = None                # the time of the previous row when it was unstable in the window

    def _following(self, jump: float) -> float:
        """The change after ``jump`` (the same sums as :meth:`plant.road.Road.pieces`)."""
        return math.inf if self.road.period_m is None else jump + self.road.period_m

    def _close(self) -> None:
        jump, start, _, late_end = self.window
        self.recoveries.append((jump, 0.0 if late_end is None else late_end - start))
        self.window = None

    def add(self, ext, offset: int, unstable: np.ndarray) -> None:
        t, d, v = ext["time_s"], ext["distance_m"], ext["speed_mps"]
        for i in range(offset, len(t)):
            ti, di = float(t[i]), float(d[i])
            if self.pending_late is not None:   # the previous row was unstable: it lasted until this one
                self.window[3] = self.pending_late + (ti - self.pending_late)
                self.pending_late = None
            if self.window is not None and (ti >= self.window[1] + self.window_s or di >= self.window[2]):
                self._close()
            while not self.done and di >= self.next_jump:
                if float(v[i]) <= self.min_speed:
                    self.done = True
                    break
                following = self._following(self.next_jump)
                self.window = [self.next_jump, ti, following, None]
                self.next_jump = following
                if di >= following:        # a piece shorter than one row: an empty window
                    self._close()
            if self.window is not None and unstable[i]:
                self.pending_late = ti

    def result(self, final_distance_m: float, last_time_s: float, last_gap_s: float) -> dict:
        recoveries = list(self.recoveries)
        if self.window is not None:
            jump, start, _, late_end = self.window
            if self.pending_late is not None:   # the run's last row was unstable: it lasts the gap before it
                late_end = last_time_s + last_gap_s
            recoveries.append((jump, 0.0 if late_end is None else late_end - start))
        jumps = self.road.jumps_m(final_distance_m)
        counted = [recovery for jump, recovery in recoveries if jump < final_distance_m]
        return {"road_jumps_m": jumps, "jump_recovery_s": max(counted) if counted else None}


def _running_sum(total: float, steps: np.ndarray) -> float:
    """``total`` plus ``steps`` one by one (the order of numpy's cumsum over the whole trace)."""
    if not steps.size:
        return total
    return float(np.cumsum(np.concatenate([[total], steps]))[-1])


def _crossing_fraction(before: float, after: float, level: float) -> float:
    if before == after:
        return 1.0
    return float(np.clip((before - level) / (before - after), 0.0, 1.0))
