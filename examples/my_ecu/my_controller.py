"""A user's controller for the brake-hil rig: equivalent control plus a PI loop on the slip.

It keeps the paper's model-based term u_SMC,x (Eq. 21) but replaces the sliding-mode switching
term (Eq. 22) with a PI law on the sliding variable S = lambda_ref - lambda (Eq. 16):

    tau_n = u_SMC,x + (J_w V / r_w) (k_p S + k_i int S dt)

so that S' = -k_p S - k_i int S, a second-order linear error decay whose integral rejects an
unknown constant axle torque. Outside SMC braking (standstill, traction, the low-speed hold) it
uses the built-in law. The rig finds it as ``--controller my_controller:PiSlipController``.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from controller.brake_controller import ControllerOutput, ControllerState, Measurements, Mode
from controller.params import ControllerParams
from controller.protocol import SlidingModeLaw
from controller.torque_split import split_axle_torque


@dataclass(frozen=True)
class PiState:
    inner: ControllerState = ControllerState()   # the built-in law's mode state
    integral_front: float = 0.0                  # int S dt per axle [s]
    integral_rear: float = 0.0


class PiSlipController:
    """Model-based term + PI on the sliding variable; the controller protocol of controller/protocol.py."""

    def __init__(self, params: ControllerParams, kp_per_s: float = 75.0, ki_per_s2: float = 500.0,
                 speed_floor_mps: float = 2.0):
        self.params = params
        self.kp_per_s = kp_per_s
        self.ki_per_s2 = ki_per_s2
        self.speed_floor_mps = speed_floor_mps
        self._builtin = SlidingModeLaw(params)

    def initial_state(self) -> PiState:
        return PiState()

    def step(self, meas: Measurements, state: PiState) -> tuple[ControllerOutput, PiState]:
        base, inner = self._builtin.step(meas, state.inner)
        if base.mode != Mode.SMC_BRAKING:
            return base, PiState(inner)
        period = self.params.control_period_s
        model = self.params.model
        speed = max(meas.vehicle_speed_mps, self.speed_floor_mps)
        integral_f = state.integral_front + base.sliding_front * period
        integral_r = state.integral_rear + base.sliding_rear * period
        u_f = model.axle_inertia_kgm2("front") * speed / model.front_wheel.loaded_radius_m * (
            self.kp_per_s * base.sliding_front + self.ki_per_s2 * integral_f)
        u_r = model.axle_inertia_kgm2("rear") * speed / model.rear_wheel.loaded_radius_m * (
            self.kp_per_s * base.sliding_rear + self.ki_per_s2 * integral_r)
        net_f, net_r = base.u_state_front_nm + u_f, base.u_state_rear_nm + u_r
        # torque split, motors first (Eq. 23-24), the battery's charge power shared by the two motors
        charge = 0.5 * meas.charge_current_limit_a * meas.battery_voltage_v
        discharge = 0.5 * meas.discharge_current_limit_a * meas.battery_voltage_v
        brakes = model.friction_brake
        front = split_axle_torque(net_f, meas.motor_speed_front_radps, model.front_motor, charge, discharge,
                                  brakes.max_torque_front_nm)
        rear = split_axle_torque(net_r, meas.motor_speed_rear_radps, model.rear_motor, charge, discharge,
                                 brakes.max_torque_rear_nm)
        output = replace(base, motor_torque_front_nm=front.motor_torque_nm, motor_torque_rear_nm=rear.motor_torque_nm,
                         friction_torque_front_nm=front.friction_torque_nm,
                         friction_torque_rear_nm=rear.friction_torque_nm, u_sliding_front_nm=u_f,
                         u_sliding_rear_nm=u_r, net_torque_front_nm=net_f, net_torque_rear_nm=net_r)
        return output, PiState(inner, integral_f, integral_r)
