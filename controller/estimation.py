r"""Vehicle-speed estimation in the ECU from the signals a car has (``--estimation on``).

Inputs: the two axle speeds (WSS_WheelSpeeds), the two motor speeds (MCU_MotorSpeeds) and the
longitudinal accelerometer (IMU_Accel, with an unknown offset and noise). No reference speed.

Method: a two-state Kalman filter on x = [V, b] (speed and accelerometer offset) that integrates
the accelerometer and takes the wheel speeds as a measurement of V only while a wheel is known
to roll freely, the fusion of Daiss & Kiencke (A. Daiss, U. Kiencke, "Estimation of vehicle
speed: fuzzy-estimation in comparison with Kalman-filtering", Proc. 4th IEEE Conf. on Control
Applications, 1995, pp. 281-284; likewise Kobayashi, Cheok, Watanabe, ACC 1995), where the
wheel-speed measurement is weighted by how far the wheel is from free rolling. With all four
wheels under continuous slip control (an AWD car braking on both axles) no wheel ever rolls
freely by itself, so the estimator asks for one, as a production ABS does for its reference
speed on a four-wheel-drive car (the "under-braked wheel"; Bosch, Automotive Handbook, ABS
reference speed; Savaresi & Tanelli, *Active Braking Control Systems Design for Vehicles*,
Springer 2010, ch. 2, who note that the wheel's re-acceleration phases are what make the speed
observable): when the filter's own speed uncertainty exceeds ``probe_rel_sigma`` x V, the
controller releases the rear axle (net torque 0) until its wheel has re-synchronised with the
body (r*omega' - a_meas below ``probe_resync_accel_mps2``, the wheel no longer spinning up), the
filter takes ``probe_measure_ticks`` measurements of V from it, and slip control resumes.

    predict   V <- V + T*(a_meas - b),  P <- F P F' + Q,  F = [[1, -T], [0, 1]]
    update    z = r_w*omega_wss/(1 + lambda_free) of a freely rolling axle, H = [1, 0]
    bound     while braking, V >= the fastest wheel's r_w*omega (a braked wheel never runs ahead): a wheel
              faster than the estimate is a measurement of V (an update, so the offset learns from it)

A released wheel still runs slightly slow: with no drive torque Eq. 2 leaves the road force
F_x = -(J_w*omega' + tau_roll + b_w*omega)/r_w that decelerates it (or, at the end of its
spin-up, still accelerates it) and overcomes its rolling resistance (Eq. 8), so it rolls at the
slip lambda_free = mu^-1(F_x/F_z) (Eq. 6 on the stable branch, F_z from Eq. 3-4 at the measured
deceleration, omega' from the motor speed): once rolling along with the body 0.07 % on dry, 0.4 %
on snow, 1.6 % on ice at 25 m/s. The measurement is corrected by it, with the road the controller
assumes; so the release may end while the wheel still spins up slowly (the tail of its recovery
on ice has a time constant J_w*V/(r_w^2*F_z*mu') of 0.12 s at 25 m/s).

Pure: no bus, no clock; one function :func:`estimate_speed` over an explicit frozen state.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from plant.equations import axle_loads_n, rolling_resistance_torque_nm
from plant.params import SurfaceParams, VehicleParams
from plant.tire import optimal_slip, slip_for_friction

PROBE_IDLE = 0        # slip control on both axles
PROBE_RELEASE = 1     # the rear axle is released and spinning up
PROBE_MEASURE = 2     # the rear wheel rolls freely: its speed measures V
DERIVATIVE_TICKS = 11  # the rear axle's acceleration: motor speed over the last 10 control periods (20 ms:
                       # two MCU_MotorSpeeds frames at 10 ms, noise-free and finer than the WSS quantisation)
GATE_SIGMAS = 3.0      # a wheel slower than V by more than this many sigma has not re-synchronised yet
VALID_SLIP_FRACTION = 0.5  # the free-wheel slip correction is trusted up to this fraction of lambda_opt
BRAKED_START_SIGMAS = 3.0  # a first accelerometer sample below -3 sigma of its offset prior: the car brakes, the
                           # wheels carry a brake force and so slip (a restart mid-stop: see _braked_start)
MOTOR_SPEED_LSB_RADPS = 0.05  # the resolution of MCU_MotorSpeeds' MotorSpeedRear (the DBC's factor) [rad/s]
GUARD_TICKS = 10           # the accelerometer guard decides on the mean of 10 control periods (2 IMU_Accel frames)


@dataclass(frozen=True)
class EstimatorParams:
    """``[estimation]`` of the controller TOML."""

    accel_noise_mps2: float         # white noise of the accelerometer the filter assumes (1 sigma)
    bias_prior_mps2: float          # 1 sigma of the accelerometer offset before any wheel fix
    bias_walk_mps2_per_sqrt_s: float  # random walk of the offset
    wheel_speed_noise_mps: float    # 1 sigma of a freely rolling wheel's speed as a measure of V
    initial_speed_sigma_mps: float  # 1 sigma of the first estimate (wheels rolling at the start)
    probe_rel_sigma: float          # release the rear axle when sigma_V > this x V
    probe_min_speed_mps: float      # no releases below this speed
    probe_min_interval_s: float     # at least this long between releases
    probe_max_s: float              # a release that has not re-synchronised by then is abandoned
    probe_resync_accel_mps2: float  # re-synchronised: r*omega' - a_meas below this [m/s^2]
    probe_measure_ticks: int        # measurements taken from the freely rolling wheel
    wheel_requalify_s: float        # a wheel whose frame failed the ECU's plausibility is left out this long [s]


@dataclass(frozen=True)
class SpeedEstimate:
    """The filter's state."""

    speed_mps: float = math.nan
    bias_mps2: float = 0.0
    p_vv: float = 0.0              # covariance of [V, b]
    p_vb: float = 0.0
    p_bb: float = 0.0
    phase: int = PROBE_IDLE
    phase_ticks: int = 0
    since_probe_s: float = math.inf           # since the last release ended [s]
    probe_s: float = 0.0                      # into the present release [s]
    rear_history_mps: tuple[float, ...] = ()   # the last DERIVATIVE_TICKS rear motor speeds as r*omega_m/g [m/s]
    probes: int = 0
    spun_up: bool = False                     # the released wheel has been seen re-accelerating
    interrupted: bool = False                 # the present release was braked (the safe state, a frozen ECU)
    qualified: bool = True                    # False from a braked start to its first fix (_braked_start): the
                                              # wheel measurements move V only, not the offset
    rear_outliers: int = 0                    # releases whose rear wheel read high beyond the gate (_reads_high):
                                              # from the first the ECU takes the rear wheel's speed from its
                                              # motor (latched, as a diagnostic trouble code; see rear_from_motor)
    guard_sum_mps2: float = 0.0               # the accelerometer guard's disagreements summed over this release's
    guard_ticks: int = 0                      # measurement ticks below the gate, and their count (_accel_guard_mps2)

    @property
    def initialized(self) -> bool:
        return not math.isnan(self.speed_mps)

    @property
    def speed_sigma_mps(self) -> float:
        return math.sqrt(max(self.p_vv, 0.0))

    @property
    def rear_from_motor(self) -> bool:
        """The rear wheel-speed sensor read high in a release (:func:`_reads_high`): the rear wheel's speed is to be
        taken from the rear motor's from now on."""
        return self.rear_outliers > 0

    @property
    def releases_rear(self) -> bool:
        """The controller shall hold the rear axle's net torque at zero this tick."""
        return self.phase != PROBE_IDLE


def estimate_speed(state: SpeedEstimate, *, wheel_front_radps: float, wheel_rear_radps: float,
                   motor_front_radps: float, motor_rear_radps: float, accel_mps2: float, braking: bool,
                   free_rolling: bool, model: VehicleParams, surface: SurfaceParams, params: EstimatorParams,
                   period_s: float, front_qualified: bool = True, rear_qualified: bool = True) -> SpeedEstimate:
    """One control period of the filter. ``braking``: the brake pedal is applied (slip control may
    run); ``free_rolling``: neither pedal is applied (no torque: every wheel measures V);
    ``front_qualified``/``rear_qualified``: the wheel-speed sensor has passed the ECU's plausibility
    checks for ``wheel_requalify_s`` (False: its speed is no measurement of V, see :func:`_ahead_of_estimate`)."""
    # V from a freely rolling axle: the wheel-speed sensor (fresh every period; the motor speed frame is
    # up to 10 ms old, 0.09 m/s at 9 m/s^2); the motor speeds give the noise-free spin-up derivative
    radius_f, radius_r = model.front_wheel.loaded_radius_m, model.rear_wheel.loaded_radius_m
    axle_f = radius_f * wheel_front_radps
    axle_r = radius_r * wheel_rear_radps
    history = (state.rear_history_mps + (radius_r * motor_rear_radps / model.rear_motor.gear_ratio,))[-DERIVATIVE_TICKS:]
    if not state.initialized:
        if braking and not free_rolling and accel_mps2 < -BRAKED_START_SIGMAS * params.bias_prior_mps2:
            return _braked_start(max(axle_f, axle_r), history, surface, params)
        return SpeedEstimate(max(axle_f, axle_r), 0.0, params.initial_speed_sigma_mps ** 2, 0.0,
                             params.bias_prior_mps2 ** 2, rear_history_mps=history)
    dt = period_s
    speed, p_vv, p_vb, p_bb = _predict(state, accel_mps2, params, dt)
    bias = state.bias_mps2
    phase, phase_ticks, since, probes = state.phase, state.phase_ticks + 1, state.since_probe_s + dt, state.probes
    probe_s = state.probe_s + dt if phase != PROBE_IDLE else 0.0
    spun_up, interrupted, fixed = state.spun_up, state.interrupted, state.qualified
    outliers = state.rear_outliers
    guard_sum, guard_ticks = state.guard_sum_mps2, state.guard_ticks
    ahead_only = False
    measurements: list[float] = []
    if free_rolling or phase == PROBE_MEASURE:
        accel = accel_mps2 - bias
        load_f, load_r = axle_loads_n(accel, model.body)                                    # Eq. 3-4
        rear_accel = _wheel_acceleration(history, dt) if phase == PROBE_MEASURE else accel
        slip_r = free_wheel_slip(speed, wheel_rear_radps, rear_accel, load_r, "rear", model, surface)
        free_r = axle_r / (1.0 + slip_r)
    if free_rolling:
        free_f = axle_f / (1.0 + free_wheel_slip(speed, wheel_front_radps, accel, load_f, "front", model, surface))
        measurements = [z for z, qualified in ((free_f, front_qualified), (free_r, rear_qualified)) if qualified]
        phase, phase_ticks = PROBE_IDLE, 0
    elif not braking:
        phase, phase_ticks = PROBE_IDLE, 0
    elif phase == PROBE_IDLE:
        if (speed > params.probe_min_speed_mps and since >= params.probe_min_interval_s
                and math.sqrt(max(p_vv, 0.0)) > params.probe_rel_sigma * speed):
            phase, phase_ticks, probes, probe_s, spun_up = PROBE_RELEASE, 0, probes + 1, 0.0, False
            guard_sum, guard_ticks = 0.0, 0
            interrupted = False
    elif probe_s > params.probe_max_s:
        phase, phase_ticks, since = PROBE_IDLE, 0, 0.0     # not re-synchronised in time: abandoned
        rolls_along = _wheel_acceleration(history, dt) - accel_mps2 < params.probe_resync_accel_mps2
        if spun_up and rolls_along and rear_qualified and not interrupted:
            speed, p_vv, p_vb, p_bb = _reinitialised((speed, p_vv, p_vb, p_bb), state.bias_mps2, axle_r,
                                                     wheel_rear_radps, accel_mps2, model, surface, params)
    elif phase == PROBE_RELEASE:
        # re-synchronised: seen spinning up (the derivative lags by the 20 ms window and the motor
        # frame's age, so a slow start must not pass for the end), then no longer
        spin_up = _wheel_acceleration(history, dt) - accel_mps2
        spun_up = spun_up or spin_up >= params.probe_resync_accel_mps2
        if spun_up and phase_ticks >= DERIVATIVE_TICKS and spin_up < params.probe_resync_accel_mps2:
            phase, phase_ticks = PROBE_MEASURE, 0
    elif abs(slip_r) > VALID_SLIP_FRACTION * optimal_slip(surface):
        phase, phase_ticks = PROBE_RELEASE, 0    # still far from rolling freely: no measurement yet
    else:  # PROBE_MEASURE
        bound = _accel_guard_mps2(model, params, dt)
        below_gate = free_r - speed < -GATE_SIGMAS * math.sqrt(p_vv + params.wheel_speed_noise_mps ** 2)
        if fixed and below_gate:
            guard_sum, guard_ticks = guard_sum + accel_mps2 - bias - _wheel_acceleration(history, dt), guard_ticks + 1
        if guard_ticks >= GUARD_TICKS and guard_sum / guard_ticks > bound:
            # the wheel below the estimate beyond the gate, and the accelerometer reads a smaller deceleration than
            # the freely rolling wheel: not a wheel still recovering but an offset changed since it was learned;
            # restart on the wheel, the offset re-seeded from the difference with the bound / GATE_SIGMAS as its
            # sigma (see _accel_guard_mps2)
            bias += guard_sum / guard_ticks
            guard_sum, guard_ticks = 0.0, 0
            speed, p_vv, p_vb, p_bb = free_r, params.wheel_speed_noise_mps ** 2, 0.0, (bound / GATE_SIGMAS) ** 2
        measurements = [free_r] if rear_qualified else []
        if phase_ticks >= params.probe_measure_ticks:
            phase, phase_ticks, since = PROBE_IDLE, 0, 0.0
        if fixed and _reads_high(axle_r, axle_f, speed, p_vv + params.wheel_speed_noise_mps ** 2):
            if _motor_agrees(history[-1], axle_r, accel_mps2 - bias, model, params):
                # both sensors of the released axle ahead of the estimate beyond the gate: the estimate is low (an
                # accelerometer reading too much deceleration), not the wheel sensor high; restart on the wheel, the
                # offset unknown again (its prior)
                speed, p_vv, p_vb, p_bb = free_r, params.wheel_speed_noise_mps ** 2, 0.0, params.bias_prior_mps2 ** 2
                measurements = []
            else:
                measurements, phase, phase_ticks, since = [], PROBE_IDLE, 0, 0.0
                outliers += 1
    noise = params.wheel_speed_noise_mps ** 2
    if braking and not free_rolling and max(axle_f, axle_r) > speed and not measurements:
        # a braked wheel never runs ahead of the car: a one-sided measurement, of the fastest wheel inside the
        # validation gate (a wheel beyond it is a sensor outlier, not a measurement: see _ahead_of_estimate)
        qualified = [z for z, ok in ((axle_f, front_qualified), (axle_r, rear_qualified)) if ok]
        ahead = _ahead_of_estimate(qualified, speed, p_vv + noise)
        measurements = [ahead] if ahead is not None else []
        ahead_only = True
    for z in measurements:
        innovation_var = p_vv + noise
        gain_v, gain_b = p_vv / innovation_var, p_vb / innovation_var
        residual = z - speed
        # before the first fix V is a lower bound (the fastest wheel seen, integrated): a released wheel below it by
        # more than the wheel's noise and the offset prior integrated over the release is still recovering
        gate_var = innovation_var if fixed else noise + (params.bias_prior_mps2 * probe_s) ** 2
        if residual < -GATE_SIGMAS * math.sqrt(gate_var) and not free_rolling:
            phase, phase_ticks = PROBE_RELEASE, 0     # still slipping: keep the axle released
            break
        if not fixed:
            # before the first fix a wheel ahead is a lower bound of V (the released wheel spinning up, still slow),
            # not a measurement: V is raised to it, its uncertainty kept; the release's measurements move V alone
            # (the wheels' rise is that spin-up, not an accelerometer offset)
            if ahead_only:
                speed = max(speed, z)
            else:
                speed += gain_v * residual
                p_vv = (1.0 - gain_v) * p_vv
            p_vb = 0.0
            continue
        speed += gain_v * residual
        bias += gain_b * residual      # p_vb < 0 after a prediction: a positive residual lowers b
        p_vv, p_vb, p_bb = (1.0 - gain_v) * p_vv, (1.0 - gain_v) * p_vb, p_bb - gain_b * p_vb
    if not fixed:
        # fixed by the release's measurements (or its end): from then on the filter runs as after any fix
        fixed = phase == PROBE_IDLE
        p_vb = 0.0
    return SpeedEstimate(max(speed, 0.0), bias, p_vv, p_vb, p_bb, phase, phase_ticks, since, probe_s, history,
                         probes, spun_up, interrupted, fixed, outliers, guard_sum, guard_ticks)


def _braked_start(fastest_mps: float, history: tuple[float, ...], surface: SurfaceParams,
                  params: EstimatorParams) -> SpeedEstimate:
    """The first estimate of a filter that starts while the car brakes (an ECU reset or restart mid-stop).

    Started while the accelerometer reads a deceleration its offset cannot explain (below -BRAKED_START_SIGMAS x
    its prior sigma; at the start of a stop the brakes have not acted yet and the first sample reads ~0, which
    keeps the plain start). No wheel rolls freely: every wheel is held in slip near the road's peak, so the fastest one is only a lower
    bound of V (a braked wheel never runs ahead of the car), up to lambda_opt of the assumed road low (16 % on
    dry). Taking it as V with the 2 cm/s sigma of a free wheel (before) left the estimate 16 % low with a
    filter sure of it: the slip the controller saw was ~0, it braked the wheels into lock, the locked wheels kept
    the estimate down, and the stop took 28 x ideal. So the estimate starts unqualified: V at the bound, sigma_V
    the slip band above it (lambda_opt x V), and the rear axle released at once, as a production ABS does after
    a reset while braking, to get a wheel back to the vehicle speed before it trusts a reference speed (Bosch,
    Automotive Handbook, ABS reference speed from the re-accelerating wheel; Savaresi & Tanelli 2010, ch. 2:
    the wheel's re-acceleration is what makes V observable). The released wheel spinning up past the estimate is
    the one-sided measurement that lifts it (wide gate: sigma_V is large), and the release's measurement phase
    seeds it from the wheel once that rolls along with the car, as the first fix of the stop."""
    sigma = optimal_slip(surface) * fastest_mps
    # the release ends as any other: the wheel seen spinning up (a braked wheel does, when released), then no longer
    # (on ice the spin-up is slow and a lost motor-speed frame holds the derivative: a wheel not yet seen spinning
    # up is not taken for one rolling along)
    return SpeedEstimate(fastest_mps, 0.0, max(sigma, params.initial_speed_sigma_mps) ** 2, 0.0,
                         params.bias_prior_mps2 ** 2, phase=PROBE_RELEASE, rear_history_mps=history, probes=1,
                         qualified=False)


def predict_speed(state: SpeedEstimate, *, accel_mps2: float, params: EstimatorParams,
                  period_s: float) -> SpeedEstimate:
    """The filter's prediction alone over ``period_s`` [s]: V integrates the accelerometer, sigma_V grows; no wheel
    is a measurement; a release of the rear axle in progress starts over (the ECU's safe state braked the wheel,
    or a frozen ECU left it to the plant's safe state: what it had seen of the spin-up no longer holds). For the ticks on which the ECU does not step the controller (an input stale: its safe
    state; or frozen): the car goes on decelerating, so the estimate must too, or it stays behind at the speed
    of the last step (a 0.2 s wheel-speed loss in a dry stop left it 2 m/s high, and the stop took 2.5 x ideal).
    Integrating the accelerometer through a loss of the wheel speeds is what an ABS reference speed does
    between wheel-speed recoveries (the deceleration-limited slope; Bosch, Automotive Handbook, ABS)."""
    if not state.initialized:
        return state
    speed, p_vv, p_vb, p_bb = _predict(state, accel_mps2, params, period_s)
    predicted = dataclasses.replace(state, speed_mps=max(speed, 0.0), p_vv=p_vv, p_vb=p_vb, p_bb=p_bb,
                                    since_probe_s=state.since_probe_s + period_s)
    if state.phase == PROBE_IDLE:
        return predicted
    # the release's clock runs on: frequent short losses must not hold the rear axle released beyond probe_max_s
    return dataclasses.replace(predicted, phase=PROBE_RELEASE, phase_ticks=0, probe_s=state.probe_s + period_s,
                               rear_history_mps=(), spun_up=False, interrupted=True)


def _reinitialised(predicted, bias_mps2: float, axle_r: float, omega_r: float, accel_mps2: float,
                   model: VehicleParams, surface: SurfaceParams, params: EstimatorParams):
    """(V, P_vv, P_vb, P_bb) re-initialised on the released rear wheel at the end of a release that timed out.

    The wheel was seen spinning up, has had no torque for probe_max_s (a release the safe state interrupted does
    not count: the wheel was braked; 1 s: many times the time constant of its
    recovery's tail, J_w V/(r^2 F_z mu'), 0.12 s on ice at 25 m/s, less on every other road) and no longer spins
    up (r omega' - a_meas below probe_resync_accel_mps2, the criterion a measurement starts on), so it rolls
    with the car whatever the filter says (at most tau x that rate slow: 0.36 m/s, 1.4 %, on ice at 25 m/s;
    nothing on dry). If its speed still failed the gate, the estimate is wrong beyond its own sigma
    (an offset learned from a bad measurement, a loss the filter bridged on a held sample), and the gate, which
    takes a wheel below the estimate for one still recovering, would keep refusing it at every release: the
    estimate would stay high to the end of the stop and the car need not stop. So the filter restarts on the
    wheel, as at its first estimate, with the offset's uncertainty back at its prior (the offset learned before
    is what failed): the re-initialisation of a Kalman filter whose consistency test (the normalised innovation) keeps failing
    (Bar-Shalom, Li & Kirubarajan 2001, on filter consistency and divergence)."""
    speed, p_vv, p_vb, p_bb = predicted
    accel = accel_mps2 - bias_mps2
    load_r = axle_loads_n(accel, model.body)[1]                                                     # Eq. 3-4
    free_r = axle_r / (1.0 + free_wheel_slip(speed, omega_r, accel, load_r, "rear", model, surface))
    noise = params.wheel_speed_noise_mps ** 2
    if abs(free_r - speed) <= GATE_SIGMAS * math.sqrt(p_vv + noise):
        return predicted            # the wheel agrees with the estimate: nothing failed
    return free_r, noise, 0.0, max(p_bb, params.bias_prior_mps2 ** 2)


def _predict(state: SpeedEstimate, accel_mps2: float, params: EstimatorParams, dt: float):
    """(V, P_vv, P_vb, P_bb) predicted over ``dt``: V' = a_meas - b, P <- F P F' + Q."""
    speed = state.speed_mps + dt * (accel_mps2 - state.bias_mps2)
    p_vv = (state.p_vv - 2.0 * dt * state.p_vb + dt * dt * state.p_bb + (params.accel_noise_mps2 * dt) ** 2)
    p_vb = state.p_vb - dt * state.p_bb
    p_bb = state.p_bb + params.bias_walk_mps2_per_sqrt_s ** 2 * dt
    return speed, p_vv, p_vb, p_bb


def free_wheel_slip(speed_mps: float, omega_radps: float, wheel_accel_mps2: float, load_n: float, axle: str,
                    model: VehicleParams, surface: SurfaceParams) -> float:
    """The slip of a wheel with no drive or brake torque whose tread accelerates at ``wheel_accel_mps2``
    (r_w*omega'; the body's acceleration once it rolls along) [-] (Eq. 2, 6, 8)."""
    wheel = model.front_wheel if axle == "front" else model.rear_wheel
    rolling = rolling_resistance_torque_nm(load_n, speed_mps, wheel, model.rolling_resistance)     # Eq. 8
    omega_dot = wheel_accel_mps2 / wheel.loaded_radius_m
    force = -(model.axle_inertia_kgm2(axle) * omega_dot + rolling + wheel.damping_nmspr * omega_radps) \
        / wheel.loaded_radius_m                                                                    # Eq. 2, tau_n = 0
    return slip_for_friction(force / max(load_n, 1.0), surface)                                    # Eq. 6 inverted


def _ahead_of_estimate(axle_speeds_mps, speed_mps: float, innovation_var: float) -> float | None:
    """The one-sided measurement of V from the axle speeds r*omega that run ahead of the estimate, None if none
    qualifies [m/s].

    A braked wheel never runs ahead of the car, so a wheel faster than the estimate says the estimate is low,
    but one sensor says so only by as much as the filter's own uncertainty allows: the estimate drifts from
    the truth by about its sigma_V (the accelerometer offset's uncertainty integrated), so one wheel beyond
    GATE_SIGMAS x the innovation's sigma is not a drift of V but that wheel's sensor reading high (a noise
    burst, an offset, a forged frame the rate bound let through). That is the validation gate of a Kalman
    filter on the normalised innovation (Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking
    and Navigation*, Wiley 2001, on validation gates and filter consistency). Without it the one-sided
    measurement took any reading above V with the small sigma of a freely rolling wheel: one +7 m/s noise sample
    moved V by +1 m/s and, through the V-offset covariance, the offset by -1.4 m/s^2, so V ran away between
    samples too and the car did not stop. Inside the gate the fastest wheel is the measurement (as before: in
    the emergency stops without faults no one-sided residual exceeds 1.1 sigma). Beyond it, two independent
    sensors that both run ahead outvote the filter (two out of two: the estimate is low, e.g. under an
    accelerometer fault larger than its prior), and the slower of them is the measurement; one sensor alone is
    ignored.
    """
    ahead = [z for z in axle_speeds_mps if z > speed_mps]
    gate = GATE_SIGMAS * math.sqrt(innovation_var)
    inside = [z for z in ahead if z <= speed_mps + gate]
    if inside:
        return max(inside)
    return min(ahead) if len(ahead) >= 2 else None


MOTOR_FRAME_S = 0.010   # MCU_MotorSpeeds' cycle time: the rear motor speed is up to this much older than the WSS's


def _motor_agrees(motor_rear_mps: float, axle_rear_mps: float, accel_mps2: float, model: VehicleParams,
                  params: EstimatorParams) -> bool:
    """The rear motor's speed over its gear (r omega_m / g [m/s], the latest MCU_MotorSpeeds frame) agrees with the
    rear wheel-speed sensor's r omega [m/s]: within 3 sigma of a free wheel's noise, one MotorSpeedRear LSB and the
    motor frame's age at the car's deceleration. Two independent sensors of one axle that agree, ahead of the
    estimate, say the estimate is low; a wheel-speed sensor reading high (an offset, a scale) the motor contradicts."""
    radius, gear = model.rear_wheel.loaded_radius_m, model.rear_motor.gear_ratio
    tolerance = (GATE_SIGMAS * params.wheel_speed_noise_mps + MOTOR_SPEED_LSB_RADPS * radius / gear
                 + MOTOR_FRAME_S * abs(accel_mps2))
    return abs(motor_rear_mps - axle_rear_mps) <= tolerance


def _reads_high(axle_rear_mps: float, axle_front_mps: float, speed_mps: float, innovation_var: float) -> bool:
    """The released rear wheel's raw reading r*omega is faster than the estimate by more than the validation gate
    while the braked front wheel does not run ahead of it: the rear sensor reads high (a persistent offset inside
    every plausibility bound, a scale), not the estimate low.

    A released wheel of a braking car rolls slightly slower than the car (the road force that decelerates it is a
    braking slip: 0.07 % on dry, 1.6 % on ice at 25 m/s), so its raw reading, before the free-rolling correction
    (whose model error on ice alone passed the gate once in the fault-free ice stop), never runs ahead of V: one
    far ahead of a filter sure of its V (sigma_V ~ 0.4 % of V: that sigma is what starts a release) says more
    about that wheel than about V. Taking it (before) with the 2 cm/s sigma of a free wheel
    moved V up by the whole offset and the accelerometer offset the other way (+3 rad/s on the rear wheel, 1 m/s:
    b from +0.14 to -0.78 m/s^2): V then ran away between releases, the slips looked large, the controller let
    go and the dry stop did not stop. A low estimate (an accelerometer fault beyond its prior) shows on both
    axles: the braked front wheel then runs ahead of the estimate as well, and the measurement is taken, as the
    two-out-of-two rule of :func:`_ahead_of_estimate`. The validation gate on the normalised innovation, one
    sensor against the filter and the other sensor (Bar-Shalom, Li & Kirubarajan 2001).

    From the first such release the rear wheel-speed sensor is latched out (:attr:`SpeedEstimate.rear_from_motor`):
    the ECU takes the rear wheel's speed from the rear motor's speed over its gear instead, an independent sensor
    of the same axle (MCU_MotorSpeeds, up to 10 ms older). Without that the slip controller kept the high reading:
    after the release it saw the freely rolling wheel 1 m/s ahead of V as traction slip and commanded drive torque
    on the rear for the rest of the stop (1.8 x ideal on dry), and the road classifier took the small braking slip
    at a large deceleration for ice."""
    gate = GATE_SIGMAS * math.sqrt(innovation_var)
    return axle_rear_mps > speed_mps + gate and axle_front_mps <= speed_mps


def _accel_guard_mps2(model: VehicleParams, params: EstimatorParams, period_s: float) -> float:
    """The bound of the accelerometer guard [m/s^2]: in a release's measurement phase (the wheel rolls freely, so
    r*omega' = V') of a qualified filter, when the released wheel is below the estimate beyond the validation gate,
    an offset-corrected accelerometer reading a smaller deceleration than the wheel's tread (r*omega' from the
    motor speed) by more than this, on the mean of the release's GUARD_TICKS such ticks, has changed its offset
    since it was learned: V restarts on the wheel and the offset is re-seeded from the mean difference, with this
    bound / GATE_SIGMAS as its sigma (restarting it at its 0.2 m/s^2 prior instead let the next release's
    still-recovering wheel on snow pull it 0.5 m/s^2 too far: 1.46 x ideal). The mean over 2 accelerometer frames,
    not one sample: on one sample a noisy accelerometer (sigma 0.5 m/s^2) re-seeded the offset from its noise, and
    the ice stop took 1.25 x ideal instead of 1.041.

    The gate condition decides what the gate alone could not: a wheel below the estimate is either still
    recovering or the estimate is high. Without it a lost MCU_MotorSpeeds frame (held, then a 2-LSB step in the
    20 ms window) passed for a wheel decelerating twice as fast as the car, and 10 % loss of every message on
    dry (seed 2) took 1.52 x ideal instead of 1.046.

    The plausibility check of the longitudinal acceleration sensor against the wheel-speed-derived deceleration of
    an ESC/ABS (Bosch, Automotive Handbook, ESC sensor monitoring; Savaresi & Tanelli 2010, ch. 2, the
    wheel's free-rolling phases as the reference of V). One-sided: a released wheel that has not quite
    re-synchronised still spins up (r*omega' above V', by up to probe_resync_accel_mps2: in the fault-free
    stops the difference here is -0.5 to -3.0 m/s^2), so it can only make the accelerometer look low, never
    high. Bound: GATE_SIGMAS x the accelerometer's noise (0.15 m/s^2 at 0.05) plus the derivative's
    resolution, one motor-speed LSB over the DERIVATIVE_TICKS window (0.05 rad/s x r_w/g over 20 ms:
    0.084 m/s^2), 0.23 m/s^2 in all. Without it an offset step of +0.5 m/s^2 after the offset was learned
    left V high, the gate took the released wheel below it for one still recovering, every release ran its full
    probe_max_s, and the dry stop took 1.18 x ideal. A reading too low (the offset the other way, a stuck
    sample) is not seen here: a wheel still spinning up looks the same."""
    window_s = (DERIVATIVE_TICKS - 1) * period_s
    resolution = MOTOR_SPEED_LSB_RADPS * model.rear_wheel.loaded_radius_m / model.rear_motor.gear_ratio / window_s
    return GATE_SIGMAS * params.accel_noise_mps2 + resolution


def _wheel_acceleration(history: tuple[float, ...], dt: float) -> float:
    """r*omega' over the history [m/s^2] (a difference over several periods beats the WSS quantisation)."""
    if len(history) < 2:
        return 0.0
    return (history[-1] - history[0]) / ((len(history) - 1) * dt)
