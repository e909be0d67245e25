"""The fast frame's input plausibility compiled with numba: :class:`hil.nodes.plausibility.InputPlausibility`'s
checks of one frame that carries the vehicle speed, the acceleration, both wheel speeds and both motor speeds (the
FD profile's ``SNS_ChassisFast``), for the frame that passes them all.

:func:`fast_frame` moves the check's state (an array, :data:`STATE`) on by one frame: it returns whether every check
passes (the vehicle-speed range and rate bounds, vehicle speed vs wheel speeds and vs slip, the wheel- and
motor-speed rate bounds, the stuck signals) and, if so, the state after :meth:`InputPlausibility._accepted` and the
stuck checks' samples. It never decides a refusal: a frame that fails any check, or finds a signal stuck, returns
``ok = 0`` and the caller (:mod:`hil.nodes.compiled_plausibility`) runs the scalar check from the unchanged state,
which decides, counts, substitutes or requalifies. The same operands in the same order as the scalar methods, and
Python's ``min``/``max``/``bisect_left`` semantics, so the state after a frame equals the scalar check's bit for bit
(tests/hil/nodes/test_compiled_plausibility.py holds replays with faults to it). Needs numba (the ``fast`` extra).
"""
from __future__ import annotations

import math

from numba import njit, types

from plant.jit_equations import CACHE

# the constants array's layout (hil.nodes.compiled_plausibility.constants_array fills it by these names)
CONSTANTS = (
    "cycle_s", "vehicle_accel_mps2", "drag_per_mass_per_v2", "speed_lsb2", "accel_front", "radius_front",
    "accel_rear", "radius_rear", "noise_relative", "wheel_lsb2", "motor_bound_front", "motor_bound_rear",
    "motor_lsb2", "slope_braking", "slope_driving", "signs_slack", "slip_slack", "margin_v_own", "slip_table",
    "slip_scale", "slip_bound_divisor", "wheel_clamp", "quantum_front", "quantum_rear", "stale_s", "slip_grid",
    "slip_last", "counter_modulus", "stuck_checks", "wheel_stuck", "speed_stuck", "margin_front", "margin_rear",
    "radius_tolerance", "slip_noise", "slip_noise_divisor", "speed_noise", "speed_low", "speed_high",
    "least_sigma_wheel", "least_sigma_speed", "has_accel", "check_slip_min_speed", "needed_inf_wheel",
    "needed_inf_speed", "decel_at", "decel_len", "rising_wheel_at", "rising_wheel_len", "rising_speed_at",
    "rising_speed_len")
# after them in the same array, three tables: the braking deceleration per slip (PlausibilityBounds.braking_decel_mps2)
# and the wheels' and the speed's stuck checks' rising bounds (StuckSignal._rising), where the *_at/*_len say
(CYCLE, ACCEL_V, DRAG, SPEED_LSB2, ACCEL_F, RADIUS_F, ACCEL_R, RADIUS_R, NOISE_REL, WHEEL_LSB2, MOTOR_F, MOTOR_R,
 MOTOR_LSB2, SLOPE_B, SLOPE_D, SIGNS_SLACK, SLIP_SLACK, MARGIN_V, SLIP_TABLE, SLIP_SCALE, SLIP_DIV, CLAMP, QUANT_F,
 QUANT_R, STALE, GRID, SLIP_LAST, MODULUS, STUCK, WHEEL_STUCK, SPEED_STUCK, MARGIN_F, MARGIN_R, RADIUS_TOL,
 SLIP_NOISE, SLIP_NOISE_DIV, SPEED_NOISE, SPEED_LOW, SPEED_HIGH, LEAST_W, LEAST_V, HAS_ACCEL,
 SLIP_MIN_SPEED, NEEDED_INF_W, NEEDED_INF_V, DECEL_AT, DECEL_LEN, RISING_W_AT, RISING_W_LEN, RISING_V_AT,
 RISING_V_LEN) = range(len(CONSTANTS))

_jit = njit(cache=CACHE, fastmath=False, error_model="numpy", nogil=True)


@_jit
def _needed(sigma, least, rising):
    """controller.stuck_signal.StuckSignal._needed by the bisection of its rising table; -1 for None."""
    if not sigma >= least:
        return -1
    x = -sigma
    lo, hi = 0, len(rising)
    while lo < hi:                      # bisect.bisect_left(rising, -sigma)
        mid = (lo + hi) // 2
        if rising[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo + 2 if lo < len(rising) else -1


@_jit
def _sample(value, sigma, has_sigma, least, rising, has_value, old_value, repeats, run_sigma, run_needed, stuck,
            needed_inf):
    """StuckSignal.sample (latch off, a state-dependent noise) without its detection: (found stuck, repeats, the
    run's sigma, its frames needed, its stuck flag after the sample); the caller falls back on True. The flag may
    stay set on a False: a value found stuck before whose run now needs more frames (a lower sigma)."""
    if not has_value or value != old_value:
        repeats, run_sigma, run_needed, stuck = 0, math.inf, needed_inf, False
    needed = _needed(sigma, least, rising) if has_sigma else -1
    if needed < 0:
        return stuck, repeats, run_sigma, run_needed, stuck
    if sigma < run_sigma:
        run_sigma, run_needed = sigma, needed
    repeats += 1
    if repeats >= run_needed:
        return True, repeats, run_sigma, run_needed, True
    return False, repeats, run_sigma, run_needed, stuck


@_jit
def _wheel_sigma(c, omega, radius, lsb_margin, speed, has_start, start_omega, start_speed):
    """InputPlausibility._wheel_sigma against the frame's own speed: (has sigma, sigma, run start set anew)."""
    if abs(omega) >= c[CLAMP]:
        return False, 0.0, False
    surface = omega * radius
    restart = not has_start or start_omega != omega
    if not restart and abs(speed - start_speed) <= c[SPEED_LSB2]:
        return False, 0.0, False
    speed_abs, surface_abs = abs(speed), abs(surface)
    margin = 0.0
    margin += lsb_margin + c[RADIUS_TOL] * (speed_abs if speed_abs > surface_abs else surface_abs)
    difference = abs(surface - speed) - margin
    if not difference > 0.0:
        return True, 0.0, restart
    return True, c[SLIP_NOISE] * difference / c[SLIP_NOISE_DIV] / radius, restart


@_jit
def _wheel_over(c, old, new, accel, radius, speed, dt):
    """One wheel of InputPlausibility._wheels_over (its reference the previous frame's own speed)."""
    old_surface = old * radius
    reference = speed
    surface, reference_abs = abs(old_surface), abs(reference)
    surface = reference_abs if reference_abs > surface else surface
    slip = abs(old_surface - reference) / (1e-6 if 1e-6 > surface else surface)
    noise = c[NOISE_REL] * slip * surface / radius
    return abs(new - old) > accel * dt + noise + c[WHEEL_LSB2]


# the state array's layout (hil.nodes.compiled_plausibility moves it to and from the scalar check's attributes): the
# run of speed-vs-wheels and speed-vs-slip, then per stuck check (front wheel, rear wheel, vehicle speed) its
# StuckSignal's state, then per wheel the start of its run of one value (InputPlausibility._run_start)
STATE = ("class", "has_extreme", "extreme", "last_wheel_s", "slip_integral", "slip_decel", "slip_last_s",
         "has_slip_extreme", "slip_extreme") + tuple(
    f"{check}_{name}" for check in ("front", "rear", "speed")
    for name in ("has_value", "value", "repeats", "sigma", "run_needed", "stuck")) + tuple(
    f"start_{wheel}_{name}" for wheel in ("front", "rear") for name in ("has", "omega", "speed"))
# where each stuck check's six values and each wheel's run start (has, omega, speed) begin in it
STUCK_FRONT, STUCK_REAR, STUCK_SPEED = (STATE.index(f"{check}_has_value") for check in ("front", "rear", "speed"))
START_FRONT, START_REAR = (STATE.index(f"start_{wheel}_has") for wheel in ("front", "rear"))


@_jit
def _wheel_stuck(c, s, k, omega, speed, rising, needed_inf):
    """Wheel ``k``'s (0 front, 1 rear) stuck check on a reading ``omega``: _wheel_sigma, then StuckSignal.sample, from
    the state in ``s`` (not written): (found stuck, repeats, the run's sigma, its frames needed, stuck flag, run
    start set anew)."""
    at, start = (STUCK_FRONT, START_FRONT) if k == 0 else (STUCK_REAR, START_REAR)
    radius, margin = (c[RADIUS_F], c[MARGIN_F]) if k == 0 else (c[RADIUS_R], c[MARGIN_R])
    has_sigma, sigma, restart = _wheel_sigma(c, omega, radius, margin, speed, s[start] > 0.0, s[start + 1],
                                             s[start + 2])
    found, repeats, run_sigma, needed, stuck = _sample(omega, sigma, has_sigma, c[LEAST_W], rising, s[at] > 0.0,
                                                       s[at + 1], int(s[at + 2]), s[at + 3], int(s[at + 4]),
                                                       s[at + 5] > 0.0, needed_inf)
    return found, repeats, run_sigma, needed, stuck, restart


@_jit
def _wheel_stuck_moved(s, k, omega, speed, result):
    """Write wheel ``k``'s stuck check on, by a :func:`_wheel_stuck` ``result`` of an accepted frame."""
    at, start = (STUCK_FRONT, START_FRONT) if k == 0 else (STUCK_REAR, START_REAR)
    _, repeats, run_sigma, needed, stuck, restart = result
    s[at], s[at + 1], s[at + 2], s[at + 3], s[at + 4], s[at + 5] = 1.0, omega, repeats, run_sigma, needed, stuck
    if restart:
        s[start], s[start + 1], s[start + 2] = 1.0, omega, speed


OK, BRAKING, DRIVING, SLIP = 1, 2, 4, 8     # fast_frame's result: bits

_F, _I, _A = types.float64, types.int64, types.float64[::1]
SIGNATURE = (_A, _A) + (_F, _I) + (_F,) * 6 + (_F, _I) + (_F,) * 5   # two arrays: each one adds to the call


@njit(types.int64(*SIGNATURE), cache=CACHE, fastmath=False, error_model="numpy", nogil=True)
def fast_frame(c, s,
               t, counter, v, a, wf, wr, mf, mr,
               tp, counter_p, vp, wfp, wrp, mfp, mrp):
    """One fast frame (``t`` [s], alive ``counter`` or -1, its speeds) against the last accepted one (``tp`` ...) and
    the check's state ``s`` (:data:`STATE`), ``c`` the constants and tables (:data:`CONSTANTS`); see the module
    docstring. Returns OK plus the checked counts it made
    (BRAKING, DRIVING, SLIP), with ``s`` moved on; 0, with ``s`` unchanged, where the scalar check must decide."""
    cls = int(s[0])
    has_ext, ext, last_wheel_s, slip_int, slip_decel, slip_last_s = s[1] > 0.0, s[2], s[3], s[4], s[5], s[6]
    has_sext, sext = s[7] > 0.0, s[8]
    sp = STUCK_SPEED
    sv_has, sv_val, sv_rep, sv_sig, sv_need = s[sp] > 0.0, s[sp + 1], int(s[sp + 2]), s[sp + 3], int(s[sp + 4])
    sv_stuck = s[sp + 5] > 0.0
    needed_inf_wheel, needed_inf_speed = int(c[NEEDED_INF_W]), int(c[NEEDED_INF_V])
    decel = c[int(c[DECEL_AT]):int(c[DECEL_AT]) + int(c[DECEL_LEN])]
    rising_wheel = c[int(c[RISING_W_AT]):int(c[RISING_W_AT]) + int(c[RISING_W_LEN])]
    rising_speed = c[int(c[RISING_V_AT]):int(c[RISING_V_AT]) + int(c[RISING_V_LEN])]
    # _interval_s
    dt = t - tp
    if counter >= 0 and counter_p >= 0:
        cycles_s = ((counter - counter_p) % int(c[MODULUS])) * c[CYCLE]
        dt = cycles_s if cycles_s > dt else dt
    dt = 0.0 if 0.0 > dt else dt
    # _motion
    accel_bound = c[ACCEL_V] + c[DRAG] * v * v
    if not (v - v == 0.0):     # not math.isfinite(v)
        return 0
    if c[HAS_ACCEL] > 0.0 and abs(a) > accel_bound:
        return 0
    if abs(v - vp) > accel_bound * dt + c[SPEED_LSB2]:
        return 0
    # _speed_vs_wheels (no held speed, never stale: the frame carries the wheels): _speed_vs_signs, _speed_vs_slip
    braking = driving = slip_checked = 0
    if cls != 0 and has_ext:
        value = v - (c[SLOPE_B] if cls < 0 else c[SLOPE_D]) * t
        if cls < 0:
            braking = 1
            if value > ext + c[SIGNS_SLACK]:
                return 0
        else:
            driving = 1
            if value < ext - c[SIGNS_SLACK]:
                return 0
    if has_sext:
        slip_checked = 1
        if v + slip_int > sext + c[SLIP_SLACK]:
            return 0
    # _wheels (no substitution), _motors
    if _wheel_over(c, wfp, wf, c[ACCEL_F], c[RADIUS_F], vp, dt) or _wheel_over(c, wrp, wr, c[ACCEL_R], c[RADIUS_R],
                                                                              vp, dt):
        return 0
    if abs(mf - mfp) > c[MOTOR_F] * dt + c[MOTOR_LSB2] or abs(mr - mrp) > c[MOTOR_R] * dt + c[MOTOR_LSB2]:
        return 0
    # _stuck: the wheels' sigma against the frame's own speed, then each check's sample
    wheel_stuck = c[STUCK] > 0.0 and c[WHEEL_STUCK] > 0.0
    front = rear = (False, 0, 0.0, 0, False, False)
    if wheel_stuck:
        front = _wheel_stuck(c, s, 0, wf, v, rising_wheel, needed_inf_wheel)
        if front[0]:
            return 0
        rear = _wheel_stuck(c, s, 1, wr, v, rising_wheel, needed_inf_wheel)
        if rear[0]:
            return 0
    if c[STUCK] > 0.0:
        if c[SPEED_STUCK] > 0.0:
            in_range = c[SPEED_LOW] < v < c[SPEED_HIGH]
            found, sv_rep, sv_sig, sv_need, sv_stuck = _sample(v, c[SPEED_NOISE], in_range, c[LEAST_V], rising_speed,
                                                               sv_has, sv_val, sv_rep, sv_sig, sv_need, sv_stuck,
                                                               needed_inf_speed)
            if found:
                return 0
    # _accepted (the frame's own speed; both wheels; no wheel substituted)
    if cls != 0:
        value = v - (c[SLOPE_B] if cls < 0 else c[SLOPE_D]) * t
        if not has_ext:
            ext, has_ext = value, True
        elif cls < 0:
            ext = value if value < ext else ext
        else:
            ext = value if value > ext else ext
    gap = t - last_wheel_s
    last_wheel_s = t
    margin_v = c[MARGIN_V]
    slip_on = c[SLIP_TABLE] > 0.0 and not v - margin_v < c[SLIP_MIN_SPEED]
    least = 1.0 if slip_on else 0.0
    scale = c[SLIP_SCALE] * (v - margin_v) if slip_on else 0.0
    divisor = c[SLIP_DIV]
    now = 2                  # None
    for axle in range(2):
        omega = wf if axle == 0 else wr
        radius = c[RADIUS_F] if axle == 0 else c[RADIUS_R]
        quantum = c[QUANT_F] if axle == 0 else c[QUANT_R]
        if abs(omega) >= c[CLAMP]:
            sign = 0
            least, slip_on = 0.0, False
        else:
            road = omega * radius
            difference = road - v
            eps = quantum + margin_v
            sign = -1 if difference < -eps else (1 if difference > eps else 0)
            if slip_on:
                surface = (0.0 if 0.0 > road else road) + quantum
                slip = 1.0 - surface / scale
                slip = (0.0 if 0.0 > slip else slip) / divisor
                least = slip if slip < least else least
        now = sign if now == 2 or sign == now else 0
    # _slip_sample
    if least > 0.0:
        index, last = int(least / c[GRID]), int(c[SLIP_LAST])
        new_decel = decel[last if last < index else index]
    else:
        new_decel = 0.0
    slip_gap = t - slip_last_s
    if new_decel <= 0.0 or slip_decel <= 0.0 or slip_gap > c[STALE]:
        slip_int, has_sext = 0.0, False
    else:
        previous = slip_decel
        slip_int += (previous if previous < new_decel else new_decel) * slip_gap
    slip_decel, slip_last_s = new_decel, t
    if new_decel > 0.0:
        value = v + slip_int
        if not has_sext or value < sext:
            sext = value
        has_sext = True
    if now != cls or gap > c[STALE]:
        cls = now
        if now == 0:
            has_ext = False
        else:
            ext, has_ext = v - (c[SLOPE_B] if now < 0 else c[SLOPE_D]) * t, True
    s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8] = (cls, has_ext, ext, last_wheel_s, slip_int, slip_decel,
                                                          slip_last_s, has_sext, sext)
    if wheel_stuck:
        _wheel_stuck_moved(s, 0, wf, v, front)
        _wheel_stuck_moved(s, 1, wr, v, rear)
    if c[STUCK] > 0.0:
        if c[SPEED_STUCK] > 0.0:
            s[sp], s[sp + 1], s[sp + 2], s[sp + 3], s[sp + 4], s[sp + 5] = True, v, sv_rep, sv_sig, sv_need, sv_stuck
    return OK + BRAKING * braking + DRIVING * driving + SLIP * slip_checked
