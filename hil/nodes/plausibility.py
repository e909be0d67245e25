"""The ECU's input plausibility: physical bounds on what one sensor frame may say, from the car's data.

A production gateway rejects an input that no physics can produce, not only one with a bad CRC
(a frame with a right CRC may still be forged, stuck or replayed). The checks here are bounds,
not estimators, and each comes from the controller's own copy of the vehicle parameters
(``ControllerParams.model``), never from the plant:

* **wheel-speed rate** (``WSS_WheelSpeeds``): one axle's angular acceleration is bounded by the
  largest torque that can act on it, ``|d omega/dt| <= (T_fric,max + 2 T_motor,peak*g + mu_max*M*g0*r)
  / J_axle`` (Eq. 3: J_w omega' = torques on the axle; the road term takes the whole car's weight on
  one axle and the highest adhesion of any surface in the vehicle file). With the LYRIQ-like car:
  (9000 + 2 x 4840 + 9620) N m / 6.24 kg m^2 = 4.54e3 rad/s^2 front, i.e. 9.1 rad/s in one 2 ms
  cycle (the second 4840 N m: the unknown axle disturbance, bounded by the motor's peak axle torque).
  To that the wheel-speed sensor's own error is added: the rig's WSS reports slip with a 5 %
  relative noise (plant.sensors), so two readings may differ by up to ``6 x 0.05 x |lambda| x D / r``
  more (6 sigma of the difference of two draws, D the Eq. 7 denominator), plus two raw LSB.
* **motor-speed rate** (``MCU_MotorSpeeds``): the same axle bound times the gear ratio.
* **vehicle-speed rate** (``REF_VehicleMotion``): ``|dV/dt| <= mu_max*g0 + F_aero(V)/M + 0.05*g0``
  (Eq. 1: the tyres, drag, and a margin for rolling resistance and grade), and ``|a| <= the same``
  bound for the acceleration signal.
* **vehicle speed vs wheel speeds** (``vehicle_speed_vs_wheels``): the sign of the tyre forces is
  the sign of the slips (Eq. 6: the magic formula's mu(lambda) has the sign of lambda on every
  surface), and the car's acceleration is the tyre forces less drag (Eq. 12: V' = (g (l_r mu_f +
  l_f mu_r) - l_0 F_aero/M) / (l_0 + h_c (mu_f - mu_r))). So while **both** axles brake (omega*r < V
  on both, lambda < 0) the car cannot speed up: V' <= 0; and while both drive (omega*r > V) it cannot
  slow down faster than drag: V' >= -F_aero(V)/M x l_0 / (l_0 - h_c mu_max). Rolling resistance acts
  on the wheels, not the body (Eq. 2, 8); a road grade the model lacks gets the same 0.05 g margin as
  the rate bound. This holds for every genuine frame whatever the road, the driving disturbance or
  the drive cycle (it is the plant's own physics, not an estimate), so it never false-rejects where
  the static comparisons tried before did (us06 on ice with > 90 % traction slip on both axles, a
  +1000 N m driving disturbance while braking: there the slips' signs differ, or both say traction,
  and the check asks only what those signs imply). The check: every accepted wheel-speed frame
  classifies the sample as *both braking*, *both driving* or neither, against the latest accepted
  vehicle speed with a margin ``eps = r*LSB_omega + LSB_V + a_max*(skew + T)`` (the two frames'
  quantisation and the vehicle speed's largest change between the two samples; the WSS noise is
  relative to the slip, so it never flips its sign; a reading clamped at its DBC range limit says
  nothing: 163.8 rad/s is 60.6 m/s, which a wheel spinning under a +4000 N m disturbance in us06
  exceeds). Over a run of consecutive samples of one class
  (a lost wheel-speed sample ends the run: the class may have changed unseen), every two accepted
  vehicle speeds V_1 at t_1 < V_2 at t_2 of the run must satisfy ``V_2 - V_1 <= 0.05 g0 (t_2 - t_1) +
  slack`` (both braking) or ``V_2 - V_1 >= -(F_aero(V_top)/M l_0/(l_0 - h_c mu_max) + 0.05 g0)
  (t_2 - t_1) - slack`` (both driving; V_top the signal's DBC maximum, so the drag bound holds at any
  speed), kept as the run's minimum (maximum) of ``V - slope t``. ``slack = 2 LSB_V + a_max T``: the
  one sample interval after the last wheel-speed sample, in which the class may already have changed. What it catches: a vehicle speed that rises while both wheels
  brake, or falls faster than drag while both drive - a forged or drifting speed within the rate
  bound (tests/hil/nodes/test_speed_plausibility.py). What it cannot: a speed that is wrong but moves
  the right way (a scale factor; a stuck value while braking: the next check); only a redundant
  estimate (the ``--estimation on`` observer) or authentication (SecOC) helps there.
* **vehicle speed vs slip** (``vehicle_speed_vs_slip``): the magnitude of the slips, not only their
  sign. Both axles braking at a true slip of at least lambda: V' <= -(min |mu(lambda')| over the
  surfaces of the vehicle file and lambda' in [lambda, 1] - 0.05) g (Eq. 1: M V' = F_x,f + F_x,r -
  F_aero, the drag only adding to it; Eq. 6 with N_f + N_r = M g, Eq. 3-4; the 0.05 g grade margin).
  No torque enters, so the unknown axle disturbance does not (a torque balance, Eq. 2, is loose by
  its +-4840 N m per axle: +-10 m/s^2). ``PlausibilityBounds.braking_decel_mps2`` tabulates it per
  SLIP_GRID: 0 up to 0.06 (ice below 0.05), 0.16 m/s^2 at 0.10, 0.453 from 0.24 (ice locked, 0.096).
  Each accepted wheel sample bounds each axle's true slip from below: 1 - (omega r + r LSB) /
  ((1 - tol) (V - margin)), with V the latest accepted speed less the classification's margin, tol
  the radius tolerance (at least SLIP_RADIUS_TOLERANCE), divided by 1 + 6 x the WSS's 5 % relative
  noise; 0 below SLIP_CHECK_MIN_SPEED_MPS (Eq. 7's floor), for a clamped or a substituted reading.
  Over a run of consecutive samples (a lost one ends it; so does a bound of 0) the bound is
  integrated, each interval at the smaller of its two ends' bounds (a slip that is not below both
  ends inside one 2 ms cycle), and every accepted speed frame must keep V + integral <= the run's
  minimum of it + slack, ``slack = 2 LSB_V + 0.453 m/s^2 x 1.5 T`` (the integral starts at the
  wheel sample before the extreme's speed frame, at most 1.5 cycles before it). Refused: never
  requalified, and later frames with the same raw value are refused too (a held value; any other
  value is checked as usual). Detection: slack / bound = 7.6 ms once both slips are past 0.24; a
  stuck speed in a stop on dry goes to the safe state 56-60 ms after the fault's start, on wet 0.56 s
  (the controller holds the slips it sees against the held speed near its reference). Never refused
  a genuine frame in scripts/speed_plausibility_sweep.py nor in the runs of scripts/sim_digests.py.
* **stuck signals** (``wheel_speed_stuck``, ``vehicle_speed_stuck``): a noisy sensor's raw value
  changes between frames, so n frames with one raw value are refused (the check and its n:
  :mod:`controller.stuck_signal`, at most 1e-8 false detections per frame). The noise is what the
  ECU knows of each sensor (``[sensor_noise]`` of the controller file). A wheel's is relative to its
  slip, sigma = s |omega r - V| / r: each frame's sigma is bounded below from the difference to the
  latest vehicle speed (less the two quantisations, the skew margin above, the rolling radius's
  tolerance ``wheel_radius_tolerance`` x max(|omega r|, |V|), 5 %: without it an ECU whose radius
  is 5 % off, ``--mismatch rw=+5%``, refused 114 genuine frames in US06, and without a reference
  speed 6 sigma of the ECU's estimate) divided by 1 + 6 s, and a run needs the frames of its least
  noisy frame (12 at 2 LSB = 0.01 rad/s, 7 from 0.037 rad/s, 5 from 0.163 rad/s: a
  braked wheel at 10 % slip and 25 m/s has 0.35); a wheel rolling freely (sigma < 2 LSB) is
  never checked. The reference vehicle speed is noise-free (plant.sensors), so its check is off: a
  value stuck while braking is still not found in paper mode. ``--no-noise`` switches both off. A
  reading clamped at its DBC range's end (a spinning wheel at 163.8 rad/s, a speed of 0 at standstill)
  repeats by the clamp, not by a fault: it is not counted (neither does it end a run). Nor is a wheel
  frame while the speed it is compared with has not moved (2 LSB) since the wheel's run began: a
  frozen scene (a held stimulus such as ``hil conformance``'s, a speed that is itself stale) tells
  nothing of the slip; in a stop the speed moves ~18 LSB a frame, so this costs no frame there. A
  stuck wheel speed is substituted (below) where its motor speed is at hand; otherwise, and for a
  stuck vehicle speed, the signal's frames are refused while its value stays (not healed by
  requalification: the run of repeats is the fault), so the input goes stale and the safe state
  engages as for loss; the first frame with another value is checked as usual again.
* **substitution** (a stuck wheel speed, or one wheel beyond its rate bound): one wheel-speed sensor
  found stuck, or one wheel alone beyond its one-cycle *wheel-speed rate* bound (an offset step, a
  dropout to 0, a noise burst's draw, a scale jump), does not refuse the
  whole ``WSS_WheelSpeeds`` frame (both axles): that wheel alone is read from the redundant sensor of
  its axle the ECU already receives, the motor speed (the inverter's resolver, ``MCU_MotorSpeeds``;
  one wheel per axle and a rigid driveline, so omega = omega_motor / g, Eq. 3's axle; the plant's
  motor speed is the true axle speed times g, noise-free, LSB 0.05 rad/s = 0.005 rad/s of wheel on
  the LYRIQ-like car's g ~ 10, against the WSS's 0.005 rad/s and 5 % slip noise). The frame is
  accepted, the other wheel's reading stays in use, slip control runs on both axles, and
  ``FaultFlags`` InputOutOfRange (bit 3: "physically implausible") is raised for as long as a wheel
  is substituted (a degraded input, as for the stuck accelerometer: Mode stays the controller's,
  InputStale stays clear, which tells it from a refusal; no new bit). The substitute is the
  wheel's rate-bound reference while it lasts: a later reading beyond the one-cycle bound from it
  (the stuck value as the car slows, an offset, a dropout) keeps the wheel substituted, and the first
  reading that is not stuck and within the bound is the sensor's own again (a stuck value that ends:
  at once). The substitute's age: in the classic profile the motor frame is 10 ms (at most 3 cycles'
  timeout) older than the wheel frame; on the FD profile's fast frame, none. A substituted wheel says
  nothing to *vehicle speed vs wheel speeds* (its sign counts as unknown: a 10 ms old speed of a
  slip-controlled wheel is no sign of its slip). Both sources of an axle gone (the motor frame stale,
  or the frame's own motor speed implausible) or a stuck vehicle speed: the frame is refused as
  without substitution. Counted per wheel in ``substitutions`` (the ECU's stats ``substituted``).

  A wheel beyond its rate bound (*rate-caused*) is substituted only where the other wheel's own
  reading is within its bound and not stuck, the frame passes the checks after the wheels' (its own
  motor speeds' rate bounds, the stuck checks), and the motor corroborates the wheel: the substitute
  is within the rate bound of the wheel's reference or of its new reading, over the two samples'
  interval plus the motor frame's age (the bound grows with it: a 10 ms frame 8 ms old allows 45
  rad/s; the FD fast frame's own motor speed, one cycle's 4.5 rad/s from the reference, the noise
  term alone from the reading) plus the motor's LSB at the wheel. *Which is wrong, the new reading
  or the reference?* One sensor cannot tell; the axle's motor speed decides, by becoming the
  reference: the next reading is measured from the substitute, so a reading that agrees with the
  motor is the sensor's own again one frame later, whichever was wrong (a faulty reading stays
  substituted while it lasts; a faulty reference, a fault's value accepted within the bound, costs
  one substituted frame). A motor speed that agrees with neither is implausible against its own
  wheel: then, as with both wheels beyond their bounds or no fresh motor speed, the frame is refused
  as without substitution and *Requalification* (below) decides with the vehicle speed. Substituted
  frames are accepted, so they form no requalifying run: the redundant sensor outvotes a run of
  self-consistent readings, and a persistent offset stays substituted for as long as it lasts.
  Counted per wheel in ``rate_substitutions`` (the frames of a rate-caused substitution while the
  wheel is not found stuck; the ECU's stats ``substituted_rate``; ``substitutions`` counts all). The
  estimators read the motor speed while a wheel is substituted; its first own reading again counts as
  a refusal for them (``wheel_refused_s``: a burst's later draws may lie within the bound).

A bound is measured from the last *accepted* frame of the message (the reference) and grows with
the time since it, so a rejected value never becomes the reference by itself, and the genuine sender
is accepted again as soon as its value is reachable from the last accepted one. Rejected frames do
not refresh the input (see :class:`hil.wire.codec.ReceiveSupervisor`): a run of them makes it stale
and the ECU goes to its safe state within the freshness timeout.

**Requalification** (the debounce and healing of a signal qualified invalid, as an AUTOSAR ECU's
signal monitor does it). The reference can be a fault's value: an offset that stays within the
bounds is accepted once reachable (``sensor:vehicle_speed:offset=3@1.0-1.5``: after ~0.3 s, the
true deceleration being about the rate bound), and when the fault ends the genuine value is a step
from it that the bound catches up only at its 0.05 g margin: the genuine sender would stay locked
out until the car stops. So a frame refused by a *rate* bound (only those: a value outside a range,
or a vehicle speed against the wheels' physics, is never healed) joins the message's requalifying
run if it is within the rate bounds of the run's last frame (the interval by receive times or the
counter's cycles, as above; received within the freshness timeout after it), passes the checks that
need no reference (the acceleration range, vehicle speed vs wheels) and is corroborated by the other
speed sensor (below); otherwise the run ends, and a new one starts with the frame if it passes the
checks that need no reference and is corroborated. An accepted frame ends the run. The
``REQUALIFY_FRAMES``-th frame of a run is accepted if the input is stale by then (the last accepted
frame older than the freshness timeout: the ECU is in its safe state for it): it becomes the new
reference, counted per message in ``requalified`` (the ECU's stats, the run summary's
``faults.ecu_requalified``). N = ``REQUALIFY_FRAMES`` = 8:

* it outlasts the 3-cycle freshness timeout with margin, so a refused value held for fewer than N
  cycles shows only as the safe state, as for loss, and the reference stays the last genuine one;
* a run is N frames in a row of one message, each passing the E2E check (CRC and counter) and each
  within the rate bounds of the one before: random frames (fuzzing: 1 in 256 passes the CRC alone)
  do not form one, and forged or replayed frames interleaved with genuine ones do not either: the
  genuine frames are accepted and end the run. A forger must replace every frame of the message for
  the freshness timeout and N cycles with a self-consistent value the other sensor corroborates;
  without SecOC its frames are the genuine sender's to the ECU anyway (it may walk the value at the
  rate bound, 12 m/s^2 on the vehicle speed); SecOC removes it;
* white noise on a wheel speed (``noise=20`` rad/s: two draws differ by more than the one-cycle
  bound 3 times in 4) forms a run of 8 with a probability of ~0.25^7 = 6e-5;
* at a 2 ms cycle it takes 14 ms from the genuine sender's return (7 ms on the FD profile's 1 ms
  fast frame, 70 ms on the 10 ms motor speeds).

Corroboration: a requalified frame replaces the reference without continuity with it, so the other
speed sensor must agree with it: every wheel speed of the frame with the latest accepted vehicle
speed (a vehicle-speed frame: its speed with at least one of the latest accepted wheel speeds),
``|omega r - V| <= REQUALIFY_SLIP_MAX max(|omega r|, |V|) + r LSB_omega + LSB_V + a_max (skew + T)``
(the classification's margin above). ``REQUALIFY_SLIP_MAX`` = 0.8 of slip: twice the largest optimal
slip of the packaged surfaces (0.39, ice), which a controlled stop holds, while a sensor that
dropped out (a reading of 0 while the other says the car moves: slip 1) is outside it. Where the
two disagree (a locked wheel, > 80 % traction slip), the frame is not requalified: it waits until
it is reachable from the old reference, as without requalification. Motor speeds, and the wheel
speeds of an ECU without the reference speed (``--estimation on``), requalify by the run alone.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from controller.stuck_signal import StuckSignal, stuck_frames
from hil.wire.e2e import COUNTER_MODULUS

SENSOR_NOISE_SIGMAS = 6.0        # how many sigma of the WSS slip noise a reading may differ by
WSS_SLIP_NOISE_RELATIVE = 0.05   # the WSS's relative slip error (its data sheet: plant.sensors)
GRADE_MARGIN_G = 0.05            # rolling resistance and road grade, as a fraction of g [-]
_G0 = 9.80665                    # standard gravity [m/s^2] (the margin's g)
REQUALIFY_FRAMES = 8             # N: a run of this many consistent frames requalifies a stale input
REQUALIFY_SLIP_MAX = 0.8         # a requalifying speed agrees with the other sensor within this slip [-]
SLIP_GRID = 0.01                 # the braking-deceleration table's slip step [-]
SLIP_CHECK_MIN_SPEED_MPS = 2.0   # below this V the slip-implied deceleration is not checked (Eq. 7's floor) [m/s]
SLIP_RADIUS_TOLERANCE = 0.05     # the least rolling-radius tolerance that check assumes (the packaged figure) [-]
_RELATIVE = frozenset(("vehicle_speed_rate", "wheel_speed_rate", "motor_speed_rate"))   # checks with a reference
# the redundant sensor of each wheel speed: its axle's motor speed (the inverter's resolver), over the gear ratio
MOTOR_OF_WHEEL = {"wheel_speed_front_radps": "motor_speed_front_radps", "wheel_speed_rear_radps": "motor_speed_rear_radps"}


@dataclass(frozen=True)
class PlausibilityBounds:
    """Physical bounds of the ECU's inputs (SI units); see the module docstring for each."""

    wheel_accel_front_radps2: float
    wheel_accel_rear_radps2: float
    gear_ratio_front: float
    gear_ratio_rear: float
    vehicle_accel_mps2: float          # at zero speed; drag adds F_aero(V)/M
    drag_per_mass_per_v2: float        # 0.5 rho c_d A / M [1/m]
    radius_front_m: float
    radius_rear_m: float
    wheel_lsb_radps: float
    motor_lsb_radps: float
    speed_lsb_mps: float
    traction_drag_factor: float = 1.0  # l_0 / (l_0 - h_c mu_max): the drag's share of V' at most (Eq. 12)
    sample_period_s: float = 0.002     # the wheel-speed frames' cycle time T [s]
    top_speed_mps: float = 65.535      # the vehicle speed signal's DBC maximum [m/s]
    wheel_limit_radps: float = 163.835  # the wheel-speed signals' DBC range |limit| (readings there are clamped)
    # the least deceleration both axles braking at a slip of at least k*SLIP_GRID impose on any road, less the
    # grade margin (*vehicle speed vs slip*): (min over surfaces and slips >= k*SLIP_GRID of |mu| - 0.05) g [m/s^2]
    braking_decel_mps2: tuple[float, ...] = ()

    @classmethod
    def from_vehicle(cls, vehicle, db) -> "PlausibilityBounds":
        """The bounds of ``vehicle`` (a plant.params.VehicleParams: the controller's own copy)."""
        from hil.wire.signals import rig_messages

        body = vehicle.body
        g0 = body.gravity_mps2
        mu_max = max(surface.peak_d * surface.mu_scale for surface in vehicle.surfaces.values())
        brakes = vehicle.friction_brake
        rig = rig_messages(db)

        def axle(brake_nm: float, motor, wheel, name: str) -> float:
            road_nm = mu_max * body.mass_kg * g0 * wheel.loaded_radius_m
            # the unknown axle disturbance is bounded like the rig's (hil.run.config): by the motor's
            # peak axle torque, so it counts as a second motor
            torque = brake_nm + 2.0 * motor.peak_torque_nm * motor.gear_ratio + road_nm
            return torque / vehicle.axle_inertia_kgm2(name)

        def lsb(field: str) -> float:
            for name, mapping in rig.sensor.items():
                for signal, mapped in mapping.items():
                    if mapped == field:
                        return float(db.get_message_by_name(name).get_signal_by_name(signal).scale)
            return 0.0

        return cls(
            wheel_accel_front_radps2=axle(brakes.max_torque_front_nm, vehicle.front_motor, vehicle.front_wheel, "front"),
            wheel_accel_rear_radps2=axle(brakes.max_torque_rear_nm, vehicle.rear_motor, vehicle.rear_wheel, "rear"),
            gear_ratio_front=vehicle.front_motor.gear_ratio,
            gear_ratio_rear=vehicle.rear_motor.gear_ratio,
            vehicle_accel_mps2=(mu_max + GRADE_MARGIN_G) * g0,
            drag_per_mass_per_v2=0.5 * body.air_density_kgpm3 * body.drag_coefficient * body.frontal_area_m2
            / body.mass_kg,
            radius_front_m=vehicle.front_wheel.loaded_radius_m,
            radius_rear_m=vehicle.rear_wheel.loaded_radius_m,
            wheel_lsb_radps=lsb("wheel_speed_front_radps"),
            motor_lsb_radps=lsb("motor_speed_front_radps"),
            speed_lsb_mps=lsb("vehicle_speed_mps"),
            traction_drag_factor=body.wheelbase_m / (body.wheelbase_m - body.cg_height_m * mu_max),
            sample_period_s=_cycle_s(db, rig, "wheel_speed_front_radps"),
            top_speed_mps=_maximum(db, rig, "vehicle_speed_mps"),
            wheel_limit_radps=_maximum(db, rig, "wheel_speed_front_radps"),
            braking_decel_mps2=_braking_decel(vehicle),
        )


def _braking_decel(vehicle) -> tuple[float, ...]:
    """Per slip k*SLIP_GRID (k = 0..1/SLIP_GRID), the least deceleration [m/s^2] of a car whose two axles both brake
    at a slip of at least that: Eq. 1 (M V' = F_x,f + F_x,r - F_aero, the drag only adding to it), Eq. 6 (F_x =
    mu(lambda) N with N_f + N_r = M g, Eq. 3-4), so V' <= -min |mu| g over the surfaces of the vehicle file and the
    slips from k*SLIP_GRID to 1 (the magic formula, each surface's own curve), less the 0.05 g grade margin; 0 where
    that is not positive. The minimum over the slips: a grid of 1e-3 and the curve's end point (the curve rises to
    its peak and falls slowly after it, so the minimum over [lambda, 1] is at one of the ends)."""
    from plant.tire import friction_coefficient

    g0 = vehicle.body.gravity_mps2
    steps = round(1.0 / SLIP_GRID)
    fine = [k / 1000.0 for k in range(1001)]
    lowest = [min(abs(friction_coefficient(-slip, surface)) for surface in vehicle.surfaces.values()) for slip in fine]
    table = []
    for k in range(steps + 1):
        start = round(k * SLIP_GRID * 1000)
        mu = min(lowest[start:])
        table.append(max(0.0, (mu - GRADE_MARGIN_G) * g0))
    return tuple(table)


def _maximum(db, rig, field: str) -> float:
    for name, mapping in rig.sensor.items():
        for signal, mapped in mapping.items():
            if mapped == field:
                maximum = db.get_message_by_name(name).get_signal_by_name(signal).maximum
                return float(maximum) if maximum is not None else 100.0
    return 100.0


def _cycle_s(db, rig, field: str) -> float:
    for name, mapping in rig.sensor.items():
        if field in mapping.values():
            cycle = db.get_message_by_name(name).cycle_time
            return cycle * 1e-3 if cycle else 0.002
    return 0.002


class _MessagePlan:
    """What the checks read of one sensor message, fixed by the DBC and the bounds and so computed once (the hot
    path: one call per received sensor frame): its signals by measurement field, the signals of the speeds the
    checks need (None where the message lacks one), each check's per-wheel constants, its cycle time."""

    __slots__ = ("fields", "speed", "accel", "front", "rear", "wheel_checks", "motor_checks", "axles",
                 "stuck_checks", "cycle_s")

    def __init__(self, fields, bounds, wheel_checks, motor_checks, stuck_checks, cycle_s: float):
        b = bounds
        self.fields = fields
        self.speed = fields.get("vehicle_speed_mps")        # the signal names, None where not in the message
        self.accel = fields.get("vehicle_accel_mps2")
        self.front = fields.get("wheel_speed_front_radps")
        self.rear = fields.get("wheel_speed_rear_radps")
        self.wheel_checks = wheel_checks       # wheel-speed rate: (signal, bound [rad/s^2], radius [m]) per wheel
        self.motor_checks = motor_checks       # motor-speed rate: (signal, bound [rad/s^2]) per motor
        # vehicle speed vs wheel speeds and vs slip, on a frame with both wheels: per axle (front, rear), (signal,
        # field, radius [m], its quantisation at the road r*LSB_omega [m/s])
        self.axles = tuple((fields[field], field, radius, radius * b.wheel_lsb_radps) for field, radius in (
            ("wheel_speed_front_radps", b.radius_front_m), ("wheel_speed_rear_radps", b.radius_rear_m))
            if field in fields)
        # stuck signals: (signal, field, check, radius [m] or None for the vehicle speed, the wheel sigma's fixed
        # margin r LSB_omega + LSB_V + a_max T [m/s] or None)
        self.stuck_checks = stuck_checks
        self.cycle_s = cycle_s


class InputPlausibility:
    """``plausible(frame, previous, latest_frame) -> bool`` for :class:`hil.wire.codec.ReceiveSupervisor`.

    Counts its rejections per check in :attr:`rejected` and the inputs it requalified per message in
    :attr:`requalified` (for the ECU's stats; see *Requalification* in the module docstring).
    """

    def __init__(self, bounds: PlausibilityBounds, db, sensors=None, timeout_cycles: float = 3.0, noise=None,
                 pack=None):
        """``sensors``: the messages the ECU reads, ``{message: {signal: field}}`` (default: the DBC's sensor
        messages; an estimating ECU passes ``rig_messages(db).sensors(True)``, without the reference speed).
        ``timeout_cycles``: the receiver's freshness timeout (:class:`hil.wire.codec.ReceiveSupervisor`); an
        input requalifies only once it has been refused that long (stale). ``noise``: what the ECU knows of its
        sensors' noise (controller.params.SensorNoiseParams) for the stuck-signal checks (*Stuck signals* in the
        module docstring); None or zeros: off. ``pack``: the ECU's model of the vehicle (plant.params.VehicleParams)
        for the BMS frames' checks (:mod:`hil.nodes.pack_plausibility`); None: those frames pass unchecked."""
        from hil.wire.signals import rig_messages

        self.bounds = bounds
        self.rejected: dict[str, int] = {}
        sensors = rig_messages(db).sensor if sensors is None else sensors
        # per sensor message, the signals (by measurement field) the checks need: DBC-driven, so the same
        # checks hold for any profile's layout (one message per quantity or one fast frame for all)
        self._fields = {name: {field: signal for signal, field in mapping.items()} for name, mapping in sensors.items()}
        self._speed_message = next((name for name, fields in self._fields.items() if "vehicle_speed_mps" in fields), None)
        # hot path (one call per received sensor frame): per message, the (signal, bound, radius) of each check
        b = bounds
        self._wheel_checks = {name: tuple((fields[field], accel, radius) for field, accel, radius in (
            ("wheel_speed_front_radps", b.wheel_accel_front_radps2, b.radius_front_m),
            ("wheel_speed_rear_radps", b.wheel_accel_rear_radps2, b.radius_rear_m)) if field in fields)
            if "wheel_speed_front_radps" in fields else () for name, fields in self._fields.items()}
        self._motor_checks = {name: tuple((fields[field], bound) for field, bound in (
            ("motor_speed_front_radps", b.wheel_accel_front_radps2 * b.gear_ratio_front),
            ("motor_speed_rear_radps", b.wheel_accel_rear_radps2 * b.gear_ratio_rear)) if field in fields)
            for name, fields in self._fields.items()}
        self._cycle_s = {name: (db.get_message_by_name(name).cycle_time or 0) * 1e-3 for name in self._fields}
        # the messages a speed check applies to (a vehicle, wheel or motor speed): the others (pedals; the battery's,
        # which hil.nodes.pack_plausibility checks) pass
        # at once, as every check would pass them (nothing to check, nothing to remember)
        self._checked = {name: fields for name, fields in self._fields.items()
                         if "vehicle_speed_mps" in fields or self._wheel_checks[name] or self._motor_checks[name]}
        # the BMS frames (hil.nodes.pack_plausibility): per message its check, for the messages no speed check reads
        self.pack = None
        self._pack_checks: dict[str, tuple] = {}
        if pack is not None:
            from hil.nodes.pack_plausibility import PackPlausibility

            self.pack = PackPlausibility(pack, sensors, db)
            self._pack_checks = {name: check for name, check in self.pack.checks.items() if name not in self._checked}
        self.checked = {"braking": 0, "driving": 0, "slip": 0}   # vehicle-speed frames checked against the wheels
        # vehicle speed vs slip (module docstring): the run's integral of the least deceleration [m/s], the bound at
        # its last wheel sample [m/s^2], that sample's time [s], the run's min of V + integral [m/s]; a speed value
        # refused by it (refused while it stays)
        self._slip_integral, self._slip_decel, self._slip_last_s, self._slip_extreme = 0.0, 0.0, -math.inf, None
        self._held_speed = None
        self._class = 0                  # the wheel samples' run: -1 both braking, +1 both driving, 0 neither
        self._extreme = None             # the run's min (braking) / max (driving) of V - slope*t [m/s]
        self._last_wheel_s = -math.inf   # the last accepted wheel-speed sample [s]
        # requalification: per message its run of refused frames consistent with each other (last frame, length)
        self.requalified: dict[str, int] = {}    # per message, the runs that requalified it
        self._runs: dict[str, tuple] = {}
        self._timeout_s = {name: timeout_cycles * cycle for name, cycle in self._cycle_s.items()}
        self._wheel_message = next((name for name, fields in self._fields.items()
                                    if "wheel_speed_front_radps" in fields), None)
        # per wheel-speed field, the time of the last frame refused because that wheel broke its rate bound [s]
        # (the ECU's estimators leave a wheel out for a while after it: hil.nodes.ecu_side)
        self.wheel_refused_s: dict[str, float] = {}
        # stuck signals (controller.stuck_signal): per sensor message, (signal, field, check) of the checked signals;
        # a wheel's noise is relative to its slip (sigma per frame), the reference speed's is fixed
        slip_noise = noise.wheel_slip_noise_relative if noise is not None else 0.0
        speed_frames = stuck_frames(noise.vehicle_speed_noise_mps, b.speed_lsb_mps) if noise is not None else None
        self._slip_noise = slip_noise
        self._radius_tolerance = noise.wheel_radius_tolerance if noise is not None else 0.0
        self._slip_radius_tolerance = max(self._radius_tolerance, SLIP_RADIUS_TOLERANCE)
        # per checked wheel field: (its held value, V when it began), None before its first frame
        self._run_start: dict[str, tuple[float, float] | None] = {}
        self._speed_noise = noise.vehicle_speed_noise_mps if speed_frames is not None else 0.0
        self.stuck: dict[str, StuckSignal] = {}   # per measurement field
        self._stuck_checks: dict[str, tuple] = {}
        for name, fields in self._fields.items():
            checks = []
            for field, signal in fields.items():
                if field in ("wheel_speed_front_radps", "wheel_speed_rear_radps") and slip_noise > 0.0:
                    radius = b.radius_front_m if field == "wheel_speed_front_radps" else b.radius_rear_m
                    margin = radius * b.wheel_lsb_radps + b.speed_lsb_mps + b.vehicle_accel_mps2 * b.sample_period_s
                    checks.append((signal, field, StuckSignal(None, lsb=b.wheel_lsb_radps, latch=False), radius,
                                   margin))
                    self._run_start[field] = None
                elif field == "vehicle_speed_mps" and speed_frames is not None:
                    checks.append((signal, field, StuckSignal(None, lsb=b.speed_lsb_mps, latch=False), None, None))
            for _, field, check, _, _ in checks:
                self.stuck[field] = check
            if checks:
                self._stuck_checks[name] = tuple(checks)
        # --estimation on (no reference speed): the ECU's estimate (V [m/s], its sigma [m/s]), set by the ECU
        self.speed_estimate: tuple[float, float] | None = None
        # substitution (*Substitution* in the module docstring): per wheel field, where its motor speed is read
        # (message, signal, gear ratio); the wheels of the latest accepted wheel-speed frame read from their motor
        # ({field: substitute [rad/s]}, empty when none), that frame, and the substituted frames per wheel field
        self._motor_source = {field: (name, fields[motor], gear) for field, motor, gear in (
            ("wheel_speed_front_radps", "motor_speed_front_radps", b.gear_ratio_front),
            ("wheel_speed_rear_radps", "motor_speed_rear_radps", b.gear_ratio_rear))
            for name, fields in self._fields.items() if motor in fields}
        self.substituted: dict[str, float] = {}
        self._substituted_frame = None
        self.substitutions: dict[str, int] = {}
        # of those, the frames substituted because the wheel broke its rate bound (not found stuck), per wheel field;
        # the fields of the current substitution so caused
        self.rate_substitutions: dict[str, int] = {}
        self._rate_fields: list[str] = []
        self._stuck_now: list[str] = []       # the fields the last stuck check found stuck
        self._degraded_over: list[str] = []   # substituted wheels' signals whose new reading broke the rate bound
        # the hot path's constants: per checked message its plan, and the bounds' per-frame-constant terms
        self._plans = {name: _MessagePlan(fields, b, self._wheel_checks[name], self._motor_checks[name],
                                          self._stuck_checks.get(name, ()), self._cycle_s[name])
                       for name, fields in self._checked.items()}
        self._speed_signal = self._fields[self._speed_message]["vehicle_speed_mps"] if self._speed_message else None
        self._wheel_lsb2 = 2 * b.wheel_lsb_radps
        self._motor_lsb2 = 2 * b.motor_lsb_radps
        self._speed_lsb2 = 2 * b.speed_lsb_mps
        self._wheel_clamp = b.wheel_limit_radps - 2 * b.wheel_lsb_radps   # a reading at or beyond it is clamped
        self._speed_low, self._speed_high = 2 * b.speed_lsb_mps, b.top_speed_mps - 2 * b.speed_lsb_mps
        self._stale_s = 1.5 * b.sample_period_s      # no wheel sample within it before a frame: a stale run
        self._slope_braking = GRADE_MARGIN_G * _G0   # _slope's two values
        self._slope_driving = -(b.drag_per_mass_per_v2 * b.top_speed_mps ** 2 * b.traction_drag_factor
                                + GRADE_MARGIN_G * _G0)
        # the slacks of vehicle speed vs wheel speeds and vs slip (see _speed_vs_signs, _speed_vs_slip)
        self._signs_slack = 2 * b.speed_lsb_mps + b.vehicle_accel_mps2 * b.sample_period_s
        self._slip_slack = 2 * b.speed_lsb_mps + b.braking_decel_mps2[-1] * 1.5 * b.sample_period_s \
            if b.braking_decel_mps2 else None
        self._slip_scale = 1.0 - self._slip_radius_tolerance
        self._noise_relative = SENSOR_NOISE_SIGMAS * WSS_SLIP_NOISE_RELATIVE   # 6 sigma of the WSS's relative error
        self._slip_noise_divisor = 1.0 + SENSOR_NOISE_SIGMAS * slip_noise
        self._slip_bound_divisor = 1.0 + SENSOR_NOISE_SIGMAS * WSS_SLIP_NOISE_RELATIVE
        self._slip_table, self._slip_last = bool(b.braking_decel_mps2), len(b.braking_decel_mps2) - 1
        # the classification's margin LSB_V + a_max (skew + T) of a frame carrying its own vehicle speed (skew 0)
        self._margin_v_own = b.speed_lsb_mps + b.vehicle_accel_mps2 * (0.0 + b.sample_period_s)

    @classmethod
    def for_controller(cls, params, db, timeout_cycles: float = 3.0) -> "InputPlausibility":
        """The check an ECU of ``params`` (controller.params.ControllerParams) runs on ``db``'s frames: its model's
        bounds, the sensor messages it reads (without the reference speed when it estimates), its sensors' noise
        (the stuck checks) and its vehicle model (the BMS frames' checks)."""
        from hil.wire.signals import rig_messages

        return cls(PlausibilityBounds.from_vehicle(params.model, db), db, rig_messages(db).sensors(params.estimation),
                   timeout_cycles, noise=params.sensor_noise, pack=params.model)

    def __call__(self, frame, previous, latest_frame) -> bool:
        plan = self._plans.get(frame.name)   # the hot path: one call per received sensor frame
        if plan is None:                     # (a get, not a KeyError raised for every pedal and BMS frame)
            return self._unchecked(frame)
        self._degraded_over = self._stuck_now = ()
        dt = None if previous is None else self._interval_s(frame, previous)   # once for every rate bound
        speed = None if plan.speed is None else frame.signals[plan.speed]
        # the chain of _reason, inlined (the hot path)
        reason = (self._motion(frame, previous, plan, dt, speed) or self._speed_vs_wheels(frame, plan, speed)
                  or self._wheels(frame, previous, plan, latest_frame, dt) or self._motors(frame, previous, plan, dt))
        if reason is None and self._stuck_checks:
            reason = self._stuck(frame, plan, latest_frame)
        substitutes = None
        if reason is None:
            if self._degraded_over:
                substitutes = self._substitutes(frame, plan.fields, latest_frame)
                if substitutes is None:   # a substituted wheel still implausible, its motor speed gone: refused
                    reason = "wheel_speed_rate"
        elif reason == "wheel_speed_stuck":
            substitutes = self._substitutes(frame, plan.fields, latest_frame)
            if substitutes is not None:
                reason = None
        elif reason == "wheel_speed_rate" and self._motor_source:
            substitutes = self._rate_substitutes(frame, previous, plan, latest_frame, dt)
            if substitutes is not None:
                reason = None
        if reason is None:
            if self._runs:                         # an accepted frame ends a requalifying run
                self._runs.pop(frame.name, None)
            if substitutes is not None or self._substituted_frame is not None and frame.name == self._wheel_message:
                self._substitute(frame, substitutes or {})
            self._accepted(frame, plan, latest_frame)
            return True
        if reason in _RELATIVE and self._requalifies(frame, previous, plan, latest_frame):
            self.requalified[frame.name] = self.requalified.get(frame.name, 0) + 1
            if frame.name == self._wheel_message:
                self._substitute(frame, {})
            self._accepted(frame, plan, latest_frame)
            return True
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        if reason == "wheel_speed_rate":
            self._refused_wheels(frame, previous, plan, latest_frame, dt)
        return False

    def _unchecked(self, frame) -> bool:
        """A frame no speed check reads: a BMS frame's check (hil.nodes.pack_plausibility), or none (it passes)."""
        check = self._pack_checks.get(frame.name)
        if check is None:
            return True
        reason = self.pack.reason(check, frame.signals)
        if reason is None:
            return True
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        return False

    def _substitutes(self, frame, fields, latest_frame) -> dict[str, float] | None:
        """The motor-speed substitutes of the wheels of ``frame`` found faulty (stuck, or substituted before and
        still beyond the rate bound from their substitute): ``{field: omega_motor / gear [rad/s]}``, or None where
        any faulty input has no substitute (a stuck vehicle speed; a motor speed not in this frame and stale or
        never received): the frame is then refused as without substitution (*Substitution*, module docstring)."""
        faulty = set(self._stuck_now)
        for signal in self._degraded_over:
            faulty.update(field for field in MOTOR_OF_WHEEL if fields.get(field) == signal)
        if not faulty or not faulty <= self._motor_source.keys():
            return None
        substitutes = {}
        for field in faulty:
            source = self._motor_frame(field, frame, latest_frame)
            if source is None:
                return None
            _, signal, gear = self._motor_source[field]
            substitutes[field] = source.signals[signal] / gear
        return substitutes

    def _motor_frame(self, field, frame, latest_frame):
        """The frame that carries wheel ``field``'s motor speed: ``frame`` itself (the FD fast frame), or that
        message's latest frame where it is fresh (within its timeout of ``frame``); None where stale or never
        received."""
        name = self._motor_source[field][0]
        if name == frame.name:
            return frame
        source = latest_frame(name)
        if source is None or frame.time_s - source.time_s > self._timeout_s[name]:
            return None
        return source

    def _rate_substitutes(self, frame, previous, plan, latest_frame, dt: float) -> dict[str, float] | None:
        """``frame`` (refused by ``wheel_speed_rate``) with one wheel beyond its rate bound: ``{field: omega_motor /
        gear [rad/s]}`` where that wheel's motor speed may stand in for it, else None (refused as without
        substitution). The conditions (*substitution*, module docstring): that wheel alone broke its bound (the
        other's own reading within its bound, not stuck), the frame passes the checks after the wheels' (its own
        motor speeds' rate bounds, the stuck checks), the motor speed is fresh, and the substitute is within the rate
        bound of the wheel's reference or of its new reading (the motor corroborates one of them). ``dt``: the
        interval from ``previous`` (:meth:`_interval_s`)."""
        fields = plan.fields
        over = self._wheels_over(frame, previous, plan, latest_frame, dt, False)
        if len(over) != 1 or self._degraded_over:   # both wheels (a substituted one still beyond, and another)
            return None
        signal = over[0]
        field = next((field for field in self._motor_source if fields.get(field) == signal), None)
        if field is None or self._motors(frame, previous, plan, dt) is not None:
            return None
        source = self._motor_frame(field, frame, latest_frame)
        if source is None:
            return None
        _, motor, gear = self._motor_source[field]
        substitute = source.signals[motor] / gear
        accel, radius = next((accel, radius) for checked, accel, radius in plan.wheel_checks if checked == signal)
        speed = self._speed(previous, plan, latest_frame)
        age = abs(frame.time_s - source.time_s)
        old, new = previous.signals[signal], frame.signals[signal]
        quantum = self.bounds.motor_lsb_radps / gear      # the substitute's own quantisation at the wheel
        # the reference, sampled dt before the frame, and the substitute, age before it: at most dt + age apart
        if abs(substitute - old) <= self._wheel_step(old, accel, radius, dt + age, speed) + quantum \
                or abs(substitute - new) <= self._wheel_step(new, accel, radius, age, speed) + quantum:
            # last, as on an accepted frame: the stuck checks (sampled only where the frame is otherwise accepted)
            if self._stuck_checks and self._stuck(frame, plan, latest_frame) is not None:
                return None     # the other wheel (or the frame's vehicle speed) stuck too
            return {field: substitute}
        return None

    def _wheel_step(self, old: float, accel: float, radius: float, dt: float, speed: float | None) -> float:
        """The largest change [rad/s] the rate bound allows a wheel speed from ``old`` in ``dt`` [s] (*wheel-speed
        rate*, module docstring: the axle's bound, 6 sigma of the WSS's slip noise at ``old``'s slip against
        ``speed``, two LSB); :meth:`_wheels_over` inlines it (the hot path)."""
        old_surface = old * radius
        reference = speed if speed is not None else old_surface
        surface = max(abs(old_surface), abs(reference))
        slip = abs(old_surface - reference) / max(surface, 1e-6)
        noise = SENSOR_NOISE_SIGMAS * WSS_SLIP_NOISE_RELATIVE * slip * surface / radius
        return accel * dt + noise + 2 * self.bounds.wheel_lsb_radps

    def _substitute(self, frame, substitutes: dict[str, float]) -> None:
        """``frame`` (the wheel-speed message's) is accepted with ``substitutes`` for its faulty wheels: they become
        the rate bounds' reference of those wheels, and the ECU reads those wheels from their motors. A wheel newly
        substituted and not found stuck broke its rate bound (:meth:`_rate_substitutes`: the stuck path substitutes
        only stuck wheels and those substituted before); it counts as rate-caused while it stays substituted and is
        not found stuck (``rate_substitutions``). Its first own reading again counts as refused for the ECU's
        estimators (``wheel_refused_s``: the readings after a noise burst's last breach may still carry it within
        the bound; while substituted they read the motor speed, a measurement)."""
        stuck, before, rate_before = self._stuck_now, self.substituted, self._rate_fields
        self._rate_fields = [field for field in substitutes
                             if field not in stuck and (field not in before or field in rate_before)]
        self.substituted = substitutes
        self._substituted_frame = frame if substitutes else None
        for field in substitutes:
            self.substitutions[field] = self.substitutions.get(field, 0) + 1
        for field in self._rate_fields:
            self.rate_substitutions[field] = self.rate_substitutions.get(field, 0) + 1
        for field in rate_before:
            if field not in substitutes:   # its own reading again, perhaps still faulty within the bound (a burst)
                self.wheel_refused_s[field] = frame.time_s

    def _reason(self, frame, previous, plan, latest_frame, dt: float | None) -> str | None:
        """The first check ``frame`` fails against ``previous`` (the rate bounds' reference, ``dt`` before it:
        :meth:`_interval_s`; both None for the checks that need no reference), None if it passes."""
        speed = None if plan.speed is None else frame.signals[plan.speed]
        return (self._motion(frame, previous, plan, dt, speed) or self._speed_vs_wheels(frame, plan, speed)
                or self._wheels(frame, previous, plan, latest_frame, dt) or self._motors(frame, previous, plan, dt))

    def _stuck(self, frame, plan, latest_frame) -> str | None:
        """A wheel or vehicle speed whose raw value repeats beyond what its noise allows (*Stuck signals* in the
        module docstring); every frame of the message passing the other checks is one sample."""
        checks = plan.stuck_checks
        if not checks:
            return None
        reason = None
        stuck_now = self._stuck_now = []
        signals, now_s = frame.signals, frame.time_s
        reference = self._wheel_reference(frame, plan, latest_frame) if self._run_start else None   # for the wheels
        for signal, field, check, radius, margin in checks:
            value = signals[signal]
            if radius is None:   # the vehicle speed: a reading at its DBC range's ends (standstill: 0) is clamped
                sigma = self._speed_noise if self._speed_low < value < self._speed_high else None
            else:
                sigma = self._wheel_sigma(field, value, radius, margin, reference)
            if check.sample(value, now_s, sigma):
                stuck_now.append(field)
                if reason is None:
                    reason = "vehicle_speed_stuck" if field == "vehicle_speed_mps" else "wheel_speed_stuck"
        return reason

    def _wheel_reference(self, frame, plan, latest_frame) -> tuple[float, float] | None:
        """The speed a wheel frame's sigma is measured against and its margin [m/s] (:meth:`_wheel_sigma`): the
        frame's own vehicle speed; the latest one, less the skew at the largest acceleration; without a reference
        speed the ECU's estimate, less its 6 sigma; None when the ECU has no speed to compare with."""
        if plan.speed is not None:
            return frame.signals[plan.speed], 0.0
        if self._speed_message is not None:
            motion = latest_frame(self._speed_message)
            if motion is None:
                return None
            skew_margin = self.bounds.vehicle_accel_mps2 * abs(frame.time_s - motion.time_s)
            return motion.signals[self._speed_signal], skew_margin
        if self.speed_estimate is not None:
            speed, sigma_v = self.speed_estimate
            return speed, SENSOR_NOISE_SIGMAS * sigma_v
        return None

    def _wheel_sigma(self, field, omega, radius, lsb_margin, reference) -> float | None:
        """A lower bound of the wheel-speed sensor's noise in this frame [rad/s]: s |omega r - V| / r (plant.sensors:
        the error is relative to the slip), the difference less the speeds' quantisation and skew (``lsb_margin`` =
        r LSB_omega + LSB_V + a_max T, and the reference's own margin), the radius's tolerance times the larger speed
        (and the estimate's 6 sigma without a reference speed: ``reference``, :meth:`_wheel_reference`) and divided
        by 1 + 6 s (the reading's own noise); None when the ECU has no speed to compare with."""
        if abs(omega) >= self._wheel_clamp:   # clamped at its DBC range: says nothing
            return None
        if reference is None:
            return None
        speed, margin = reference
        surface = omega * radius
        start = self._run_start[field]
        if start is None or start[0] != omega:     # a new value: its run begins at this speed
            self._run_start[field] = (omega, speed)
        elif abs(speed - start[1]) <= self._speed_lsb2:
            # the speed has not moved since the run began: a frozen scene (a held stimulus, a stale speed) says
            # nothing about the wheel's slip, so its repeats say nothing either
            return None
        speed_abs, surface_abs = abs(speed), abs(surface)
        margin += lsb_margin + self._radius_tolerance * (speed_abs if speed_abs > surface_abs else surface_abs)
        difference = abs(surface - speed) - margin
        if not difference > 0.0:
            return 0.0
        return self._slip_noise * difference / self._slip_noise_divisor / radius

    def _requalifies(self, frame, previous, plan, latest_frame) -> bool:
        """Signal requalification (module docstring): ``frame``, refused by a rate bound against the last
        accepted frame ``previous``, extends the message's run of frames consistent with each other; the
        REQUALIFY_FRAMES-th of a run, with the input stale, is accepted and becomes the new reference."""
        name = frame.name
        run = self._runs.get(name)
        if not self._corroborated(frame, plan.fields, latest_frame):
            length = 0
        elif run is not None and frame.time_s - run[0].time_s <= self._timeout_s[name] \
                and self._reason(frame, run[0], plan, latest_frame, self._interval_s(frame, run[0])) is None:
            length = run[1] + 1
        else:   # a new run starts here if the frame passes the checks that need no reference
            length = 1 if self._reason(frame, None, plan, latest_frame, None) is None else 0
        if length == 0:
            self._runs.pop(name, None)
            return False
        if length >= REQUALIFY_FRAMES and previous is not None \
                and frame.time_s - previous.time_s > self._timeout_s[name]:
            self._runs.pop(name, None)
            return True
        self._runs[name] = (frame, length)
        return False

    def _corroborated(self, frame, fields, latest_frame) -> bool:
        """A requalifying wheel or vehicle speed must agree with the other sensor (module docstring): every wheel
        speed of the frame with the latest vehicle speed, or the frame's vehicle speed with one of the latest
        wheel speeds, within REQUALIFY_SLIP_MAX of slip plus the quantisation and the skew margin."""
        has_wheels, has_speed = "wheel_speed_front_radps" in fields, "vehicle_speed_mps" in fields
        if has_speed:
            speed, speed_s = frame.signals[fields["vehicle_speed_mps"]], frame.time_s
        elif has_wheels and self._speed_message is not None:
            motion = latest_frame(self._speed_message)
            if motion is None:
                return False
            speed, speed_s = motion.signals[self._fields[self._speed_message]["vehicle_speed_mps"]], motion.time_s
        else:
            return True    # motor speeds, or wheels without a speed sensor (--estimation on): the run alone
        wheels, wheel_fields = frame, fields
        if not has_wheels:
            wheels = latest_frame(self._wheel_message) if self._wheel_message else None
            if wheels is None:
                return not self._wheel_message
            wheel_fields = self._fields[self._wheel_message]
        b = self.bounds
        margin = b.speed_lsb_mps + b.vehicle_accel_mps2 * (abs(wheels.time_s - speed_s) + b.sample_period_s)
        agree = [abs(surface - speed) <= REQUALIFY_SLIP_MAX * max(abs(surface), abs(speed)) + radius * b.wheel_lsb_radps
                 + margin for surface, radius in (
                     (wheels.signals[wheel_fields[field]] * radius, radius) for field, radius in (
                         ("wheel_speed_front_radps", b.radius_front_m), ("wheel_speed_rear_radps", b.radius_rear_m))
                     if field in wheel_fields)]
        return all(agree) if has_wheels else any(agree)

    def _interval_s(self, frame, previous) -> float:
        """The time between two samples of one message [s], for a rate bound: the receive times'
        difference, or, if more, the sender's cycles between them by the E2E alive counter. A node
        reads its bus once a tick, so a backlog (behind a frozen process, a start-up, a late tick)
        arrives at one instant although its samples were a cycle apart each; measured by receive time
        alone, a backlog of genuine frames would be a run of jumps, and a reference accepted from
        it would lock the sender out until the bound caught up (at 0.05 g in a full stop: tenths
        of a second). The counter is the sender's claim: a forger with valid counters can stretch
        the interval to at most 15 cycles, and only while its counters pass the E2E sequence check."""
        dt = frame.time_s - previous.time_s
        if frame.counter is not None and previous.counter is not None:
            cycles_s = ((frame.counter - previous.counter) % COUNTER_MODULUS) * self._cycle_s[frame.name]
            dt = cycles_s if cycles_s > dt else dt     # max(dt, cycles_s)
        return 0.0 if 0.0 > dt else dt                 # max(dt, 0.0)

    def _speed_vs_wheels(self, frame, plan, speed) -> str | None:
        """The vehicle speed's change against what the wheel slips' signs allow (module docstring), then against the
        deceleration their magnitude imposes (*vehicle speed vs slip*); ``speed``: the frame's vehicle speed."""
        if speed is None:
            return None
        if self._held_speed is not None:     # a value refused by the slip check is refused while it stays
            if speed == self._held_speed:
                return "vehicle_speed_vs_slip"
            self._held_speed = None
        stale = plan.front is None and frame.time_s - self._last_wheel_s > self._stale_s   # _stale_run, inlined
        return self._speed_vs_signs(frame, speed, stale) or self._speed_vs_slip(speed, stale)

    def _speed_vs_slip(self, speed: float, stale: bool) -> str | None:
        """Both axles braking at a known least slip: the vehicle speed must fall by the integral of the least
        deceleration that slip imposes on any road (*vehicle speed vs slip*, module docstring)."""
        if self._slip_extreme is None or stale:
            return None
        self.checked["slip"] += 1
        # slack (_slip_slack): the two speeds' quantisation, and the integral's start at the wheel sample before the
        # extreme's speed frame (at most 1.5 cycles before it, _stale_run) at the largest deceleration of the table
        if speed + self._slip_integral > self._slip_extreme + self._slip_slack:
            self._held_speed = speed
            return "vehicle_speed_vs_slip"
        return None

    def _slip_sample(self, now_s: float, least: float, speed: float, signal) -> None:
        """A wheel-speed sample at ``now_s`` moves the run of *vehicle speed vs slip*: ``least``, the least true
        braking slip of both axles (from the readings less their quantisation, the radius tolerance, the speed's
        margin and the WSS noise: :meth:`_accepted`), gives the least deceleration over the interval since the last
        sample (the smaller of its two ends')."""
        if least > 0.0:
            index, last = int(least / SLIP_GRID), self._slip_last
            decel = self.bounds.braking_decel_mps2[last if last < index else index]   # table[min(index, last)]
        else:
            decel = 0.0
        gap = now_s - self._slip_last_s
        if decel <= 0.0 or self._slip_decel <= 0.0 or gap > self._stale_s:   # a new run (or none)
            self._slip_integral, self._slip_extreme = 0.0, None
        else:
            previous = self._slip_decel
            self._slip_integral += (previous if previous < decel else decel) * gap   # min(decel, previous)
        self._slip_decel, self._slip_last_s = decel, now_s
        if decel > 0.0 and signal is not None:   # the frame's own speed (a fast frame carrying it)
            value = speed + self._slip_integral
            extreme = self._slip_extreme
            self._slip_extreme = value if extreme is None or value < extreme else extreme

    def _speed_vs_signs(self, frame, speed: float, stale: bool) -> str | None:
        cls = self._class
        if cls == 0 or self._extreme is None or stale:
            return None
        value = speed - (self._slope_braking if cls < 0 else self._slope_driving) * frame.time_s   # _slope()
        self.checked["braking" if cls < 0 else "driving"] += 1
        if (value > self._extreme + self._signs_slack) if cls < 0 else (value < self._extreme - self._signs_slack):
            return "vehicle_speed_vs_wheels"
        return None

    def _stale_run(self, frame, plan) -> bool:
        """No wheel-speed sample within 1.5 cycles before this frame: the run says nothing about now (inlined in
        _speed_vs_wheels and _accepted, the hot path)."""
        return plan.front is None and frame.time_s - self._last_wheel_s > self._stale_s

    def _slope(self) -> float:
        """The fastest V' the run's class allows [m/s^2]: 0.05 g braking, -(drag at the DBC's top speed + 0.05 g)
        driving (the drag bound must hold at every speed the run may reach); computed once (``_slope_braking``,
        ``_slope_driving``)."""
        return self._slope_braking if self._class < 0 else self._slope_driving

    def _accepted(self, frame, plan, latest_frame) -> None:
        """Move the run of wheel-speed samples on with an accepted frame; a speed frame in a run moves the run's
        extreme of V - slope*t (its minimum while braking, its maximum while driving)."""
        signal, now_s = plan.speed, frame.time_s
        if signal is not None and not (plan.front is None and now_s - self._last_wheel_s > self._stale_s):  # _stale_run
            speed = frame.signals[signal]
            cls = self._class
            if cls != 0:
                value = speed - (self._slope_braking if cls < 0 else self._slope_driving) * now_s   # _slope()
                extreme = self._extreme
                if extreme is None:
                    self._extreme = value
                elif cls < 0:
                    self._extreme = value if value < extreme else extreme   # min(extreme, value)
                else:
                    self._extreme = value if value > extreme else extreme   # max(extreme, value)
            if self._slip_decel > 0.0 and plan.front is None:
                value = speed + self._slip_integral
                extreme = self._slip_extreme
                self._slip_extreme = value if extreme is None or value < extreme else extreme
        if plan.front is None or plan.rear is None:
            return
        gap = now_s - self._last_wheel_s
        self._last_wheel_s = now_s
        if signal is not None:
            speed, margin_v = frame.signals[signal], self._margin_v_own
        else:
            motion = latest_frame(self._speed_message) if self._speed_message else None
            if motion is None:
                self._class, self._extreme = 0, None
                self._slip_decel, self._slip_extreme = 0.0, None
                return
            speed = motion.signals[self._speed_signal]
            b = self.bounds
            margin_v = b.speed_lsb_mps + b.vehicle_accel_mps2 * (abs(now_s - motion.time_s) + b.sample_period_s)
        # per axle: the sign of its slip for *vehicle speed vs wheel speeds* and the least true braking slip of both
        # for *vehicle speed vs slip* (1 - (omega r + r LSB) / ((1 - tol) (V - margin)), less the WSS noise; 0 below
        # SLIP_CHECK_MIN_SPEED_MPS, for a clamped or a substituted reading)
        slip_on = self._slip_table and not speed - margin_v < SLIP_CHECK_MIN_SPEED_MPS
        least = 1.0 if slip_on else 0.0
        scale = self._slip_scale * (speed - margin_v) if slip_on else None
        signals, clamp, substituted = frame.signals, self._wheel_clamp, self.substituted
        divisor = self._slip_bound_divisor
        now = None   # the sample's class: the axles' common sign, 0 where they differ
        for wheel, field, radius, quantum in plan.axles:
            omega = signals[wheel]
            if abs(omega) >= clamp or field in substituted:
                sign = 0   # clamped at the DBC range, or a faulty reading read from the motor: unknown
                least, slip_on = 0.0, False
            else:
                road = omega * radius
                difference = road - speed
                eps = quantum + margin_v
                sign = -1 if difference < -eps else (1 if difference > eps else 0)
                if slip_on:
                    surface = (0.0 if 0.0 > road else road) + quantum        # max(omega r, 0) + r LSB
                    slip = 1.0 - surface / scale
                    slip = (0.0 if 0.0 > slip else slip) / divisor          # max(slip, 0) / (1 + 6 s)
                    least = slip if slip < least else least                 # min(least, slip)
            now = sign if now is None or sign == now else 0
        self._slip_sample(now_s, least, speed, signal)
        if now != self._class or gap > self._stale_s:   # a lost sample: the class may have changed
            self._class = now
            self._extreme = None if now == 0 or signal is None else speed - self._slope() * now_s

    def _speed(self, frame, plan, latest_frame) -> float | None:
        if plan.speed is not None:
            return frame.signals[plan.speed]
        motion = latest_frame(self._speed_message) if self._speed_message else None
        return None if motion is None else motion.signals[self._speed_signal]

    def _wheels(self, frame, previous, plan, latest_frame, dt: float | None) -> str | None:
        if previous is None or not plan.wheel_checks:
            return None
        if previous is self._substituted_frame:
            # a substituted wheel beyond the rate bound from its substitute stays substituted (_substitutes)
            over = self._wheels_over(frame, previous, plan, latest_frame, dt, False)
            degraded = [plan.fields[field] for field in self.substituted]
            self._degraded_over = [signal for signal in over if signal in degraded]
            return "wheel_speed_rate" if len(over) > len(self._degraded_over) else None
        return "wheel_speed_rate" if self._wheels_over(frame, previous, plan, latest_frame, dt, True) else None

    def _refused_wheels(self, frame, previous, plan, latest_frame, dt: float) -> None:
        """Note the time of ``frame`` for each wheel whose change from ``previous`` broke the rate bound."""
        fields = plan.fields
        for signal in self._wheels_over(frame, previous, plan, latest_frame, dt, False):
            for field in ("wheel_speed_front_radps", "wheel_speed_rear_radps"):
                if fields.get(field) == signal:
                    self.wheel_refused_s[field] = frame.time_s

    def _wheels_over(self, frame, previous, plan, latest_frame, dt: float, first: bool) -> list[str]:
        """The wheel-speed signals of ``frame`` whose change from ``previous`` (``dt`` before it) breaks the rate
        bound (the first one only if ``first``)."""
        checks = plan.wheel_checks
        if previous is None or not checks:
            return []
        speed = previous.signals[plan.speed] if plan.speed is not None else self._speed(previous, plan, latest_frame)
        lsb2, noise_relative = self._wheel_lsb2, self._noise_relative
        old_signals, new_signals = previous.signals, frame.signals
        # a wheel read from its motor in ``previous``: its substitute is the reference
        substitutes = {plan.fields[field]: value for field, value in self.substituted.items()} \
            if previous is self._substituted_frame else None
        over = []
        for signal, accel, radius in checks:
            old = old_signals[signal] if substitutes is None else substitutes.get(signal, old_signals[signal])
            new = new_signals[signal]
            # _wheel_step, inlined (the hot path)
            old_surface = old * radius
            reference = speed if speed is not None else old_surface
            surface, reference_abs = abs(old_surface), abs(reference)
            surface = reference_abs if reference_abs > surface else surface              # max(|old r|, |reference|)
            slip = abs(old_surface - reference) / (1e-6 if 1e-6 > surface else surface)  # / max(surface, 1e-6)
            noise = noise_relative * slip * surface / radius
            if abs(new - old) > accel * dt + noise + lsb2:
                over.append(signal)
                if first:
                    break
        return over

    def _motors(self, frame, previous, plan, dt: float | None) -> str | None:
        checks = plan.motor_checks
        if previous is None or not checks:
            return None
        lsb2 = self._motor_lsb2
        old_signals, new_signals = previous.signals, frame.signals
        for signal, bound in checks:
            if abs(new_signals[signal] - old_signals[signal]) > bound * dt + lsb2:
                return "motor_speed_rate"
        return None

    def _motion(self, frame, previous, plan, dt: float | None, speed) -> str | None:
        if speed is None:
            return None
        b = self.bounds
        accel_bound = b.vehicle_accel_mps2 + b.drag_per_mass_per_v2 * speed * speed
        accel_signal = plan.accel
        if not math.isfinite(speed) or (accel_signal is not None and abs(frame.signals[accel_signal]) > accel_bound):
            return "vehicle_accel_range"
        if previous is not None:
            if abs(speed - previous.signals[plan.speed]) > accel_bound * dt + self._speed_lsb2:
                return "vehicle_speed_rate"
        return None
