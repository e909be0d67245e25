"""The ECU's input plausibility with its fast frame's checks compiled (``--ecu-jit on``, hil.nodes.plausibility_jit).

:class:`CompiledPlausibility` is the ``plausible(frame, previous, latest_frame)`` of the ECU's receive supervisor.
The frame that carries the vehicle speed, the acceleration and both axles' wheel and motor speeds (the FD profile's
``SNS_ChassisFast``: one per tick) goes to :func:`hil.nodes.plausibility_jit.fast_frame` where nothing unusual is
under way: a previous frame accepted, no wheel substituted, no vehicle speed held by the slip check. When every
check passes, the kernel's state is written back into the :class:`hil.nodes.plausibility.InputPlausibility`, and the
frame is accepted. Otherwise (any check failing, a signal found stuck, any other message, any unusual state) the
scalar check runs from the unchanged state and decides, counts, substitutes or requalifies, as without
``--ecu-jit``. So the verdicts, the counters and the state after each frame are the scalar check's
(tests/hil/nodes/test_compiled_plausibility.py replays streams with faults through both).

A profile without such a frame (the classical one: the speed, the wheels and the motors in three messages) keeps
the scalar check (:func:`compiled_plausibility` returns it). The kernel is compiled, or loaded from numba's cache,
when the ECU core is built (hil.nodes.compiled_law's rule), never inside a tick.
"""
from __future__ import annotations

import time
from operator import itemgetter

from hil.errors import HilError
from hil.nodes.plausibility import (SLIP_CHECK_MIN_SPEED_MPS, SLIP_GRID, InputPlausibility)
from hil.jit_cache import use_default_cache_dir
from hil.wire.e2e import COUNTER_MODULUS

_WHEELS = ("wheel_speed_front_radps", "wheel_speed_rear_radps")
_FIELDS = ("vehicle_speed_mps", "vehicle_accel_mps2") + _WHEELS + ("motor_speed_front_radps", "motor_speed_rear_radps")


class CompiledPlausibility:
    """``check`` (an InputPlausibility) with the fast frame's accepting path compiled; see the module docstring."""

    def __init__(self, check: InputPlausibility, kernel, name: str):
        import numpy as np

        self.check = check
        self.name = name
        # the one compiled overload's entry point (its explicit signature): the same machine code as calling the
        # dispatcher, without the dispatcher's per-call choice of an overload by the arguments' types (about half the
        # call's cost); the arguments are always of those types (two float64 arrays built here, floats, ints)
        dispatcher = kernel.fast_frame
        self._layout = kernel    # the state array's offsets (STUCK_*, START_*)
        self._kernel = dispatcher.overloads[dispatcher.signatures[0]].entry_point
        plan = check._plans[name]
        fields = plan.fields
        self._values = itemgetter(*(fields.get(field, fields["vehicle_speed_mps"]) for field in _FIELDS))
        b = check.bounds
        # the stuck checks (signal, field, StuckSignal, radius or None, margin) by field: the wheels', the speed's
        stuck = {entry[1]: entry for entry in plan.stuck_checks}
        self._stuck = tuple(stuck[field][2] if field in stuck else None for field in _WHEELS + ("vehicle_speed_mps",))
        wheel_stuck = all(self._stuck[:2])
        speed_stuck = self._stuck[2] is not None
        margins = {field: entry[4] for field, entry in stuck.items() if entry[3] is not None}
        quanta = {field: quantum for _, field, _, quantum in plan.axles}   # r LSB_omega per wheel [m/s]
        wheel_checks = {signal: (accel, radius) for signal, accel, radius in plan.wheel_checks}
        motor_checks = dict(plan.motor_checks)
        values = dict(
            cycle_s=check._cycle_s[name], vehicle_accel_mps2=b.vehicle_accel_mps2,
            drag_per_mass_per_v2=b.drag_per_mass_per_v2, speed_lsb2=check._speed_lsb2,
            accel_front=wheel_checks[fields[_WHEELS[0]]][0], radius_front=wheel_checks[fields[_WHEELS[0]]][1],
            accel_rear=wheel_checks[fields[_WHEELS[1]]][0], radius_rear=wheel_checks[fields[_WHEELS[1]]][1],
            noise_relative=check._noise_relative, wheel_lsb2=check._wheel_lsb2,
            motor_bound_front=motor_checks[fields["motor_speed_front_radps"]],
            motor_bound_rear=motor_checks[fields["motor_speed_rear_radps"]], motor_lsb2=check._motor_lsb2,
            slope_braking=check._slope_braking, slope_driving=check._slope_driving, signs_slack=check._signs_slack,
            slip_slack=check._slip_slack if check._slip_slack is not None else 0.0, margin_v_own=check._margin_v_own,
            slip_table=float(check._slip_table), slip_scale=check._slip_scale,
            slip_bound_divisor=check._slip_bound_divisor, wheel_clamp=check._wheel_clamp,
            quantum_front=quanta[_WHEELS[0]], quantum_rear=quanta[_WHEELS[1]],
            stale_s=check._stale_s, slip_grid=SLIP_GRID, slip_last=float(check._slip_last),
            counter_modulus=float(COUNTER_MODULUS), stuck_checks=float(bool(check._stuck_checks and plan.stuck_checks)),
            wheel_stuck=float(wheel_stuck), speed_stuck=float(speed_stuck),
            margin_front=margins.get(_WHEELS[0], 0.0), margin_rear=margins.get(_WHEELS[1], 0.0),
            radius_tolerance=check._radius_tolerance, slip_noise=check._slip_noise,
            slip_noise_divisor=check._slip_noise_divisor, speed_noise=check._speed_noise,
            speed_low=check._speed_low, speed_high=check._speed_high,
            least_sigma_wheel=self._stuck[0]._least_sigma if wheel_stuck else 0.0,
            least_sigma_speed=self._stuck[2]._least_sigma if speed_stuck else 0.0,
            has_accel=float(plan.accel is not None), check_slip_min_speed=SLIP_CHECK_MIN_SPEED_MPS,
            needed_inf_wheel=self._stuck[0]._needed_inf if wheel_stuck else 0.0,
            needed_inf_speed=self._stuck[2]._needed_inf if speed_stuck else 0.0)
        # the tables after the constants, in one array (each array argument adds to the kernel's call)
        tables = (b.braking_decel_mps2 or (0.0,), self._stuck[0]._rising if wheel_stuck else (0.0,),
                  self._stuck[2]._rising if speed_stuck else (0.0,))
        at = len(kernel.CONSTANTS)
        for table_name, table in zip(("decel", "rising_wheel", "rising_speed"), tables):
            values[f"{table_name}_at"], values[f"{table_name}_len"] = at, len(table)
            at += len(table)
        if set(values) != set(kernel.CONSTANTS):   # one list of names, checked
            raise HilError(f"compiled plausibility: constants differ: {sorted(set(values) ^ set(kernel.CONSTANTS))}")
        self._constants = np.array([float(values[name]) for name in kernel.CONSTANTS]
                                   + [float(value) for table in tables for value in table])
        self._stuck_front, self._stuck_rear, self._stuck_speed = (signal if signal is not None else _NoCheck()
                                                                   for signal in self._stuck)
        self._wheel_stuck, self._speed_stuck = wheel_stuck, speed_stuck
        self._samples_stuck = bool(values["stuck_checks"])   # the scalar _stuck runs (and resets _stuck_now)
        self._bits = (kernel.OK, kernel.BRAKING, kernel.DRIVING, kernel.SLIP)
        # the kernel's state: ahead of the check's attributes after it accepted frames (pushed before the scalar
        # check runs a frame of a checked message), behind them after the scalar check ran one (pulled before the
        # kernel's next frame)
        self._state = np.zeros(len(kernel.STATE))
        self._ahead = False
        self._behind = True
        self.compiled_frames = 0   # frames the kernel accepted (the others ran the scalar check)
        self.compile_s = 0.0       # the kernel's compile or cache load [s] (compiled_plausibility)

    def __call__(self, frame, previous, latest_frame) -> bool:
        check = self.check
        if frame.name != self.name:
            if frame.name not in check._plans:    # a message no speed check reads (pedals, the pack): no shared state
                return check._unchecked(frame)
            return self._scalar(frame, previous, latest_frame)
        if previous is None or check._substituted_frame is not None or check._held_speed is not None:
            return self._scalar(frame, previous, latest_frame)
        if self._behind:
            self._pull()
        v, a, wf, wr, mf, mr = self._values(frame.signals)
        vp, _, wfp, wrp, mfp, mrp = self._values(previous.signals)
        counter, counter_p = frame.counter, previous.counter
        result = self._kernel(self._constants, self._state,
                              frame.time_s, -1 if counter is None else counter, v, a, wf, wr, mf, mr,
                              previous.time_s, -1 if counter_p is None else counter_p, vp, wfp, wrp, mfp, mrp)
        ok, braking, driving, slip = self._bits
        if not result & ok:
            return self._scalar(frame, previous, latest_frame)
        self._ahead = True
        if result & (braking | driving | slip):
            checked = check.checked
            if result & braking:
                checked["braking"] += 1
            if result & driving:
                checked["driving"] += 1
            if result & slip:
                checked["slip"] += 1
        if check._runs:                    # an accepted frame ends a requalifying run
            check._runs.pop(self.name, None)
        self.compiled_frames += 1
        return True

    def _scalar(self, frame, previous, latest_frame) -> bool:
        """The scalar check decides ``frame``, from the state the kernel left."""
        if self._ahead:
            self.sync()
        self._behind = True
        return self.check(frame, previous, latest_frame)

    def sync(self) -> None:
        """Write the kernel's state into the check's attributes (after it accepted frames; the scalar check and
        whoever reads the check's state see what the scalar check would have)."""
        if not self._ahead:
            return
        check, state = self.check, self._state.tolist()   # STATE's order (hil.nodes.plausibility_jit)
        check._class = int(state[0])
        check._extreme = state[2] if state[1] else None
        check._last_wheel_s, check._slip_integral, check._slip_decel, check._slip_last_s = state[3:7]
        check._slip_extreme = state[8] if state[7] else None
        check._degraded_over = ()
        check._stuck_now = [] if self._samples_stuck else ()
        kernel = self._layout
        for at, signal, used in ((kernel.STUCK_FRONT, self._stuck_front, self._wheel_stuck),
                                 (kernel.STUCK_REAR, self._stuck_rear, self._wheel_stuck),
                                 (kernel.STUCK_SPEED, self._stuck_speed, self._speed_stuck)):
            if used:
                has, value, repeats, sigma, needed, stuck = state[at:at + 6]
                signal._value = value if has else None
                signal._repeats, signal._sigma, signal._run_needed, signal.stuck = int(repeats), sigma, int(needed), \
                    bool(stuck)
        if self._wheel_stuck:
            for at, field in ((kernel.START_FRONT, _WHEELS[0]), (kernel.START_REAR, _WHEELS[1])):
                has, omega, speed = state[at:at + 3]
                check._run_start[field] = (omega, speed) if has else None
        self._ahead = False

    def _pull(self) -> None:
        """Read the check's attributes into the kernel's state (after the scalar check ran a frame)."""
        check = self.check
        extreme, slip_extreme = check._extreme, check._slip_extreme
        state = [float(check._class), extreme is not None, 0.0 if extreme is None else extreme, check._last_wheel_s,
                 check._slip_integral, check._slip_decel, check._slip_last_s, slip_extreme is not None,
                 0.0 if slip_extreme is None else slip_extreme]
        for signal in (self._stuck_front, self._stuck_rear, self._stuck_speed):
            value = signal._value
            state += [value is not None, 0.0 if value is None else value, signal._repeats, signal._sigma,
                      signal._run_needed, signal.stuck]
        for field in _WHEELS:
            start = check._run_start.get(field) if self._wheel_stuck else None
            state += [start is not None, start[0] if start else 0.0, start[1] if start else 0.0]
        self._state[:] = state
        self._behind = False


class _NoCheck:
    """A stuck check the profile does not run: the kernel's arguments for it, never read back."""

    _value = None
    _repeats = 0
    _sigma = 0.0
    _run_needed = 0
    stuck = False


def fast_frame_name(check: InputPlausibility) -> str | None:
    """The checked message that carries the vehicle speed, its acceleration and both axles' wheel and motor speeds
    (the kernel's frame), None where the profile has none."""
    for name, plan in check._plans.items():
        fields = plan.fields
        if all(field in fields for field in _FIELDS if field != "vehicle_accel_mps2") \
                and len(plan.wheel_checks) == 2 and len(plan.motor_checks) == 2 and len(plan.axles) == 2:
            return name
    return None


def compiled_plausibility(check: InputPlausibility):
    """``check`` with its fast frame's accepting path compiled (compiled or loaded from numba's cache now: its time
    in ``compile_s``), or ``check`` itself where the profile has no such frame or its stuck checks have no
    compiled form; a one-line HilError without numba."""
    name = fast_frame_name(check)
    if name is None:
        return check
    plan = check._plans[name]
    for _, _, signal, _, _ in plan.stuck_checks:
        if signal.frames is not None or signal.latch or signal._rising is None:
            return check
    if any(entry[3] is not None for entry in plan.stuck_checks) and \
            not all(any(entry[1] == field for entry in plan.stuck_checks) for field in _WHEELS):
        return check     # one wheel checked, the other not: no compiled form
    use_default_cache_dir()   # hil.jit_cache: one folder per version of the compiled sources
    from hil.nodes.compiled_law import NEEDS_NUMBA

    started = time.perf_counter()
    try:
        from hil.nodes import plausibility_jit
    except ImportError:
        raise HilError(NEEDS_NUMBA) from None
    compiled = CompiledPlausibility(check, plausibility_jit, name)
    compiled.compile_s = time.perf_counter() - started
    return compiled
