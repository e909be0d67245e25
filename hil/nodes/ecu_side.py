"""The ECU's side of the tick core: ``EcuCore.compute(tick, now_s, frames) -> frames`` (opendbc's way).

:meth:`EcuCore.compute` decodes and supervises the received frames, steps the controller (or
holds the safe state) and encodes the command frames plus, in rotation, one status frame. It
never sends: the caller (the direct loop of :mod:`hil.nodes.tick` or the ECU node) does.

Supervision, like a production gateway: every input message must be valid (CRC, counter) and
fresh within ``timeout_cycles`` x its DBC cycle time; otherwise SAFE_STATE (no regen, friction
braking from the last valid pedal alone), reported in EBCM_Status.Mode/FaultFlags and left as
soon as every input is valid again. CRC, counter and range faults raise their FaultFlags bit for
one status cycle. This module never imports the plant's dynamics (the controller uses the
plant's pure model functions with its own parameter copy, see controller/params.py).
"""
from __future__ import annotations

import dataclasses
import math
from operator import attrgetter, itemgetter
from pathlib import Path

from controller.accel_stuck import StuckSignal, commanded_acceleration_mps2, stuck_frames
from controller.battery_share import ChargeLimitVoltage
from controller.brake_controller import ControllerOutput, Measurements, safe_state_output
from controller.estimation import SpeedEstimate, estimate_speed, predict_speed
from controller.friction_estimation import estimate_friction, estimated_peak, initial_estimate
from controller.params import ControllerParams
from controller.protocol import takes_ecu_context
from hil.errors import HilError
from hil.nodes.controller_guard import ControllerGuard
from hil.nodes.controllers import build_controller
from hil.nodes.plausibility import MOTOR_OF_WHEEL, InputPlausibility
from hil.nodes.reaction import ReactionTimeline
from hil.wire.codec import ReceiveSupervisor
from hil.wire.dbc import cycle_time_s, dbc_label, get_message
from hil.wire.protocol import ProtocolConstants
from hil.wire.signals import PEDAL_SIGNAL, rig_messages
from plant.equations import slip_ratio
from plant.road import parse_road

Frame = tuple[int, bytes]


class EcuCore:
    """Controller state, receive supervision and the frames of one tick; no bus, no clock."""

    compile_s = None   # --ecu-jit on: the compiled step's compile (or cache load) time [s]; None: the scalar step

    def __init__(self, db, params: ControllerParams, codec, timeout_cycles: float = 3.0,
                 reaction_path: Path | None = None, *, compiled: bool = False):
        """``compiled``: the built-in law's step compiled with numba (``--ecu-jit on``, hil.nodes.compiled_law), and
        the FD fast frame's plausibility (hil.nodes.compiled_plausibility), compiled or loaded here, before any tick;
        the same commands, verdicts and stats bit for bit."""
        self.params = params
        self.codec = codec
        self.protocol = ProtocolConstants.from_dbc(db)
        self.plausibility = InputPlausibility.for_controller(params, db, timeout_cycles)
        self.supervisor = ReceiveSupervisor(codec, timeout_cycles, plausible=self.plausibility)
        self.controller, self.state = build_controller(params.controller_name, params)   # hil.nodes.controllers
        self.guard = ControllerGuard(db, params.controller_name)
        if compiled:
            from hil.nodes.compiled_law import compiled_law
            from hil.nodes.compiled_plausibility import compiled_plausibility

            self.controller = compiled_law(self.controller, params)
            self.compile_s = self.controller.compile_s
            # the FD fast frame's accepting checks compiled too: the same verdicts and state (compiled_plausibility)
            plausible = self.supervisor.plausible = compiled_plausibility(self.plausibility)
            if plausible is not self.plausibility:
                self.compile_s += plausible.compile_s
        self._takes_context = takes_ecu_context(self.controller)
        rig = self.rig = rig_messages(db)
        self.estimating = params.estimation      # V from wheels, motors and accelerometer (no reference speed)
        self.estimate = SpeedEstimate()
        if self.estimating:
            rig.check_estimation(dbc_label(db))
        inputs = rig.sensors(self.estimating)
        self.inputs = tuple(inputs)
        self.input_ids = frozenset(get_message(db, name).frame_id for name in inputs)
        period = params.control_period_s
        self._status_names = tuple(rig.status)
        self.status_ticks = max(1, round(cycle_time_s(db, self._status_names[0]) / period))
        if any(round(cycle_time_s(db, name) / period) != self.status_ticks for name in self._status_names) \
                or self.status_ticks < len(self._status_names):
            raise HilError("DBC: the EBCM status frames must share one cycle time of at least "
                           f"{len(self._status_names)} control periods")
        # hot path: which signal carries which field, laid out once
        self._input_fields = tuple((name, tuple(mapping.items())) for name, mapping in inputs.items())
        # per input message, a getter of its signals' values (in the order of self._input_order's fields)
        self._input_getters = tuple((name, _getter(mapping, itemgetter)) for name, mapping in inputs.items())
        self._input_order = tuple(field for mapping in inputs.values() for field in mapping.values())
        # told the vehicle speed (paper mode), the inputs are Measurements' fields: the values, put in its order
        # (a field carried twice: the later, as a dict of them would hold)
        position = {field: index for index, field in enumerate(self._input_order)}
        names = [field.name for field in dataclasses.fields(Measurements)]
        self._measurement_order = (_getter([position[name] for name in names], itemgetter)
                                   if not self.estimating and set(position) == set(names) else None)
        self._commands = tuple((name, tuple(mapping), _getter(mapping.values()))
                               for name, mapping in rig.command.items())
        # the status frames in rotation: (name, signals, getter of their output fields, carries Mode and FaultFlags)
        self._status = tuple((name, tuple(mapping), _getter(mapping.values()), name == rig.mode_message)
                             for name, mapping in rig.status.items())
        self._input_counters = tuple(codec.rx[name] for name in inputs)
        self.output: ControllerOutput | None = None
        self.speed_used_mps = float("nan")
        # a road of pieces: told the surface under the car (the paper's known mu), found from the ECU's own
        # odometer (the integral of the speed it uses)
        self.road = parse_road(params.surface_name, tuple(params.model.surfaces))
        # --estimation on: not told the road; it classifies it among its model's tyre curves
        # (controller.friction_estimation), and every surface it knows may become the one it assumes
        self._surface_names = tuple(params.model.surfaces) if self.estimating else self.road.names
        self._piece_params = {name: dataclasses.replace(params, surface=params.model.surface(name))
                              for name in self._surface_names}
        self._candidates = tuple(params.model.surface(name) for name in self._surface_names)
        self.friction = initial_estimate(self._surface_names, params.friction_estimator) if self.estimating else None
        self._imu_name = next((name for name, pairs in self._input_fields
                               if any(field == "long_accel_mps2" for _, field in pairs)), None)
        self._imu_period_s = cycle_time_s(db, self._imu_name) if self._imu_name else period
        self._imu_accel_signal = next((signal for name, pairs in self._input_fields if name == self._imu_name
                                       for signal, field in pairs if field == "long_accel_mps2"), None)
        # the stuck-signal check of the accelerometer (controller.accel_stuck): n frames with one raw value
        lsb = (get_message(db, self._imu_name).get_signal_by_name(self._imu_accel_signal).scale
               if self._imu_accel_signal else 0.0)
        self.imu_stuck = StuckSignal(stuck_frames(params.estimator.accel_noise_mps2, lsb) if self.estimating else None)
        self._estimated_tick = None   # the tick of the speed filter's last step
        self._imu_stamp = None   # (receive time, counter) of the accelerometer frame the classifier last used
        self.odometer_m = 0.0   # the distance travelled [m] at the present tick's start, by the speed the ECU uses
        self._odometer_last = None   # (tick, speed [m/s]) of the odometer's last sample
        self._now_s, self._tick = 0.0, 0
        self._params_now = params
        self.fault_flags = 0
        self.in_safe_state = False
        self.ticks = 0
        self.safe_state_ticks = 0
        self.safe_state_entries = 0
        self._sticky_faults = 0
        self._seen = (0, 0, 0)   # CRC rejections, counter jumps, out-of-range inputs already flagged
        # mode, fault flags, safe state over time (the run report): written to reaction_path as it goes
        self.reaction = ReactionTimeline(reaction_path)
        # past the BMS charge limit, the pack voltage at the limit sizes the charge share (controller.battery_share)
        self._charge_limit_voltage = ChargeLimitVoltage(params.model)
        self.charge_voltage_corrections = 0   # ticks sized at the limit's voltage (the current past the limit)

    def compute(self, tick: int, now_s: float, frames) -> list[Frame]:
        """Ingest ``frames`` received since the last tick at simulated time ``now_s`` [s]; the frames to send."""
        self._now_s, self._tick = now_s, tick
        supervisor, input_ids = self.supervisor, self.input_ids
        for arbitration_id, data in frames:
            if arbitration_id in input_ids:
                supervisor.receive(arbitration_id, data, now_s)
        stale = bool(supervisor.stale_names(self.inputs, now_s))
        if stale:
            pedals = supervisor.latest_frame(self.rig.pedal_message)
            output = safe_state_output(pedals.signals[PEDAL_SIGNAL] if pedals else 0.0, self.params)
            if not self.in_safe_state:
                self.safe_state_entries += 1
            self.in_safe_state = True
            self.safe_state_ticks += 1
            if self.estimating:
                self._predict_only(tick)
        else:
            self.in_safe_state = False
            measurements = self._measurements()
            self._advance_odometer(tick, measurements.vehicle_speed_mps)
            if measurements.battery_current_a + measurements.charge_current_limit_a < 0.0:   # past the limit
                measurements = self._at_charge_limit(measurements)
            params = self._params_now = self._surface_params()
            # the built-in laws take the ECU's road knowledge (paper mode) and its speed probes (an ECU told the
            # speed never probes: its estimate stays the initial one, so its property is not read every tick)
            output, self.state = self.guard.step(self.controller, measurements, self.state, tick, params,
                                                 self._takes_context,
                                                 self.estimating and self.estimate.releases_rear)
            self.speed_used_mps = measurements.vehicle_speed_mps
        self.output = output
        self.ticks += 1
        encode = self.codec.encode
        out = []   # a loop, not a list comprehension (on Python 3.11 that is a function built and called per tick)
        for name, signals, values in self._commands:
            out.append(encode(name, dict(zip(signals, values(output))), clamp=True))
        flags = self.fault_flags = self._fault_flags(stale)
        self.reaction.record(now_s, int(output.mode), flags, self.in_safe_state)
        status = self._status_frame(tick, output, flags)
        if status is not None:
            out.append(status)
        return out

    def _measurements(self) -> Measurements:
        latest = self.supervisor.latest_frame
        values: tuple[float, ...] = ()
        for name, getter in self._input_getters:
            values += getter(latest(name).signals)
        substituted = self.plausibility.substituted
        if self._measurement_order is not None and not substituted:
            return Measurements(*self._measurement_order(values))
        fields = dict(zip(self._input_order, values))
        for field in substituted:   # a wheel-speed reading found faulty: its axle's motor speed instead
            self._wheel_from_motor(fields, field)
        if self.estimating:
            self._estimate(fields)
        return Measurements(**fields)

    def _wheel_from_motor(self, values: dict[str, float], field: str) -> None:
        """Replace the wheel speed ``field`` of ``values`` by its axle's motor speed over the gear ratio [rad/s]: the
        redundant sensor of the axle (one wheel per axle; the inverter's resolver, MCU_MotorSpeeds), for a wheel
        whose own sensor is found faulty (hil.nodes.plausibility, *Substitution*) or reads high (estimation.py)."""
        motor = self.params.model.front_motor if field == "wheel_speed_front_radps" else self.params.model.rear_motor
        values[field] = values[MOTOR_OF_WHEEL[field]] / motor.gear_ratio

    def _at_charge_limit(self, meas: Measurements) -> Measurements:
        """``meas`` with the pack voltage at the BMS charge limit, from the voltage and current of one
        ``BMS_PackStatus`` frame (:mod:`controller.battery_share`): the pack charging past its limit sits above
        that voltage, and a share sized from it would ask for more than the BMS admits."""
        voltage = self._charge_limit_voltage(meas.battery_voltage_v, meas.battery_current_a,
                                             meas.charge_current_limit_a, meas.soc)
        if voltage == meas.battery_voltage_v:   # within the limit's tolerance
            return meas
        self.charge_voltage_corrections += 1
        return dataclasses.replace(meas, battery_voltage_v=voltage)

    def _estimate(self, values: dict[str, float]) -> None:
        """Replace the reference speed the paper assumes by the estimate (controller.estimation)."""
        model = self.params.model
        accel = values.pop("long_accel_mps2")
        imu = self.supervisor.latest_frame(self._imu_name)
        fresh, self._imu_stamp = (imu.time_s, imu.counter) != self._imu_stamp, (imu.time_s, imu.counter)
        if fresh and self.imu_stuck.sample(accel, self._now_s):
            # found stuck: what the filter learned of the sensor's offset goes with it (controller.accel_stuck)
            prior = self.params.estimator.bias_prior_mps2
            self.estimate = dataclasses.replace(self.estimate, bias_mps2=0.0, p_vb=0.0, p_bb=prior * prior)
        if self.imu_stuck.stuck:
            accel = self._commanded_accel_mps2()
        braking = values["brake_pedal"] > 0.0
        # a wheel whose sensor broke a plausibility bound lately is no measurement (its accepted frames carry the
        # same fault: a noise burst's draws inside the rate bound), for the speed filter nor the road classifier
        refused, healing = self.plausibility.wheel_refused_s, self.params.estimator.wheel_requalify_s
        front_ok = not refused or self._now_s - refused.get("wheel_speed_front_radps", -math.inf) > healing
        rear_ok = not refused or self._now_s - refused.get("wheel_speed_rear_radps", -math.inf) > healing
        if self.estimate.rear_from_motor:   # the rear wheel-speed sensor read high in a release (estimation.py)
            self._wheel_from_motor(values, "wheel_speed_rear_radps")
        self._catch_up()
        self.estimate = estimate_speed(
            self.estimate, wheel_front_radps=values["wheel_speed_front_radps"],
            wheel_rear_radps=values["wheel_speed_rear_radps"], motor_front_radps=values["motor_speed_front_radps"],
            motor_rear_radps=values["motor_speed_rear_radps"], accel_mps2=accel, braking=braking,
            free_rolling=not braking and values["accel_pedal"] <= 0.0,
            model=model, surface=self._params_now.surface, params=self.params.estimator,
            period_s=self.params.control_period_s, front_qualified=front_ok, rear_qualified=rear_ok)
        values["vehicle_speed_mps"] = self.estimate.speed_mps
        # the wheel-speed stuck check's reference without a reference speed (hil.nodes.plausibility)
        self.plausibility.speed_estimate = (self.estimate.speed_mps, self.estimate.speed_sigma_mps)
        values["vehicle_accel_mps2"] = accel - self.estimate.bias_mps2
        if not fresh or not (front_ok and rear_ok) or self.imu_stuck.stuck:
            # the road classifier pairs each accelerometer sample with the slips of the same instant (a stuck
            # sensor has none: the classifier keeps the road it has)
            return
        floor = self.params.model_settings.slip_speed_floor_mps
        self.friction = estimate_friction(
            self.friction, accel_mps2=values["vehicle_accel_mps2"], speed_mps=self.estimate.speed_mps, braking=braking,
            slip_front=slip_ratio(values["wheel_speed_front_radps"], self.estimate.speed_mps,
                                  model.front_wheel.loaded_radius_m, floor),                       # Eq. 7
            slip_rear=slip_ratio(values["wheel_speed_rear_radps"], self.estimate.speed_mps,
                                 model.rear_wheel.loaded_radius_m, floor),
            body=model.body, candidates=self._candidates, params=self.params.friction_estimator,
            period_s=self._imu_period_s, accel_sigma_mps2=self.estimate.p_bb ** 0.5)

    def _catch_up(self) -> None:
        """The ticks since the speed filter's last step that the ECU did not compute (frozen), predicted from the
        latest accelerometer sample (controller.estimation.predict_speed): the car went on decelerating."""
        skipped = 0 if self._estimated_tick is None else self._tick - self._estimated_tick - 1
        self._estimated_tick = self._tick
        if skipped > 0:
            self._predict(skipped * self.params.control_period_s)

    def _predict(self, period_s: float) -> None:
        imu = self.supervisor.latest_frame(self._imu_name)
        if imu is not None:
            accel = self._commanded_accel_mps2() if self.imu_stuck.stuck else imu.signals[self._imu_accel_signal]
            self.estimate = predict_speed(self.estimate, accel_mps2=accel, params=self.params.estimator,
                                          period_s=period_s)

    def _commanded_accel_mps2(self) -> float:
        """The accelerometer's substitute once it is found stuck: V' from the net axle torques of the ECU's last
        commands (controller.accel_stuck)."""
        output, speed = self.output, self.estimate.speed_mps
        if output is None or not self.estimate.initialized:
            return 0.0
        return commanded_acceleration_mps2(output.net_torque_front_nm, output.net_torque_rear_nm, speed,
                                           self.params.model)

    def _predict_only(self, tick: int) -> None:
        """An input is stale (the safe state): the speed filter integrates the latest accelerometer sample alone
        (controller.estimation.predict_speed), so its estimate follows the car through the loss."""
        self._tick = tick
        self._catch_up()
        self._predict(self.params.control_period_s)
        self.speed_used_mps = self.estimate.speed_mps    # the trace's speed_est_mps: the estimate through the loss
        self.plausibility.speed_estimate = (self.estimate.speed_mps, self.estimate.speed_sigma_mps)

    def _advance_odometer(self, tick: int, speed_mps: float) -> None:
        """The odometer at this tick's start: the trapezoid of the speed since its last sample (the plant's
        distance to a few 1e-6 m; a sum of V*T ran up to 2.7 cm ahead of it when braking and told a piece early)."""
        if self._odometer_last is not None:
            last_tick, last_speed = self._odometer_last
            self.odometer_m += 0.5 * (last_speed + speed_mps) * (tick - last_tick) * self.params.control_period_s
        self._odometer_last = (tick, speed_mps)

    def _surface_params(self) -> ControllerParams:
        """The controller's parameters with the surface it assumes now: estimated (--estimation on), else the
        road's (the paper's known mu; on a road of pieces the piece under the car by the ECU's odometer)."""
        if self.estimating:
            return self._piece_params[self._surface_names[self.friction.surface_index]]
        return self.params if self.road.uniform else self._piece_params[self.road.surface_at(self.odometer_m)]

    def _fault_flags(self, stale: bool) -> int:
        crc = jumps = out_of_range = 0
        for entry in self._input_counters:
            crc += entry.rejected_crc
            jumps += entry.counter_jumps
            out_of_range += entry.implausible
        seen = (crc, jumps, out_of_range)
        protocol = self.protocol
        if seen != self._seen:     # a counter moved (they only grow): its event flag
            for now, before, bit in zip(seen, self._seen, (protocol.fault_crc_error, protocol.fault_counter_jump,
                                                           protocol.fault_input_out_of_range)):
                if now > before:
                    self._sticky_faults |= bit
            self._seen = seen
        flags = self._sticky_faults | (protocol.fault_input_stale if stale else 0)
        # a stuck accelerometer, or a wheel speed read from its motor, is an implausible input, flagged for as long
        # as it is out of use
        if self.imu_stuck.stuck or self.plausibility.substituted:
            flags |= protocol.fault_input_out_of_range
        return flags

    def _status_frame(self, tick: int, output: ControllerOutput, faults: int) -> Frame | None:
        """The inspection frames go out one per tick in rotation (each at its DBC cycle), to even the load."""
        phase = tick % self.status_ticks
        if phase >= len(self._status):
            return None
        name, names, values, carries_mode = self._status[phase]
        signals = dict(zip(names, map(float, values(output))))     # hil.wire.signals.signals_from_fields
        if carries_mode:
            signals["Mode"] = float(int(output.mode))
            signals["FaultFlags"] = float(faults)
            self._sticky_faults = 0   # reported: event flags restart for the next status cycle
        return self.codec.encode(name, signals, clamp=True)

    def row(self) -> dict[str, float]:
        """The controller's trace columns of the last computed tick."""
        row = controller_trace_columns(self.output)
        row["speed_est_mps"] = self.speed_used_mps
        row["accel_bias_est_mps2"] = self.estimate.bias_mps2 if self.estimating else math.nan
        row["speed_probe"] = float(self.estimating and self.estimate.releases_rear)   # told the speed: never
        surface = self._params_now.surface     # the surface the controller assumed (estimated, or told)
        # peak_friction(surface), optimal_slip(surface): computed once per surface, read without the two calls
        row["mu_max_est"], row["slip_opt_est"] = surface.peak_friction, surface.optimal_slip
        return row

    def stats(self) -> dict:
        """Tick, safe-state and frame counters for the ECU's stats file."""
        return {"ticks": self.ticks, "safe_state_ticks": self.safe_state_ticks, "speed_probes": self.estimate.probes,
                "surface_switches": self.friction.switches if self.friction else 0,
                "safe_state_entries": self.safe_state_entries, "codec": self.codec.stats(),
                "receive": self.supervisor.stats(), "controller": self.guard.stats(),
                "implausible": dict(sorted(self.plausibility.rejected.items())), "reaction": self.reaction.to_json(),
                "requalified": dict(sorted(self.plausibility.requalified.items())),
                "substituted": dict(sorted(self.plausibility.substitutions.items())),
                "substituted_rate": dict(sorted(self.plausibility.rate_substitutions.items())),
                "charge_voltage_corrections": self.charge_voltage_corrections,
                "imu_stuck_at_s": self.imu_stuck.stuck_at_s, "imu_stuck_frames": self.imu_stuck.frames,
                "stuck_at_s": {field: check.stuck_at_s for field, check in sorted(self.plausibility.stuck.items())
                               if check.stuck_at_s is not None}}


def _getter(fields, getter=attrgetter):
    """A callable returning the tuple of ``fields`` of an object (``getter``: attrgetter, or itemgetter for a
    mapping's keys or a sequence's indexes; a tuple even for one field)."""
    fields = tuple(fields)
    if len(fields) == 1:
        single = getter(fields[0])
        return lambda obj: (single(obj),)
    return getter(*fields)


def controller_trace_columns(command: ControllerOutput) -> dict[str, float]:
    """The controller-side trace.csv columns of one tick (see hil.run.runlog.TRACE_COLUMNS)."""
    return {
        "slip_ref_front": command.slip_ref_front,
        "slip_ref_rear": command.slip_ref_rear,
        "sliding_front": command.sliding_front,
        "sliding_rear": command.sliding_rear,
        "u_smc_x_front_nm": command.u_state_front_nm,
        "u_smc_x_rear_nm": command.u_state_rear_nm,
        "u_smc_s_front_nm": command.u_sliding_front_nm,
        "u_smc_s_rear_nm": command.u_sliding_rear_nm,
        "torque_net_front_nm": command.net_torque_front_nm,
        "torque_net_rear_nm": command.net_torque_rear_nm,
        "mode": float(command.mode),   # an IntEnum (or int) member: float() of it is float(int()) of it
    }
