"""Which DBC signal carries which physical quantity: the one map the nodes and `hil sim` share.

Sensor messages go plant -> ECU and fill :class:`controller.brake_controller.Measurements`;
command messages go ECU -> plant; status messages are for inspection. Field names on the right
are attribute names of the plant's readings / the controller's measurements and outputs.
"""
from __future__ import annotations

# plant -> ECU: message -> {signal: measurement field}
SENSOR_MESSAGES: dict[str, dict[str, str]] = {
    "WSS_WheelSpeeds": {"WheelSpeedFront": "wheel_speed_front_radps", "WheelSpeedRear": "wheel_speed_rear_radps"},
    "REF_VehicleMotion": {"VehicleSpeed": "vehicle_speed_mps", "VehicleAccel": "vehicle_accel_mps2"},
    "DRV_Pedals": {"BrakePedal": "brake_pedal", "AccelPedal": "accel_pedal"},
    "MCU_MotorSpeeds": {"MotorSpeedFront": "motor_speed_front_radps", "MotorSpeedRear": "motor_speed_rear_radps"},
    "BMS_PackStatus": {"PackSoc": "soc", "PackVoltage": "battery_voltage_v", "PackCurrent": "battery_current_a"},
    "BMS_Limits": {"ChargeCurrentLimit": "charge_current_limit_a",
                   "DischargeCurrentLimit": "discharge_current_limit_a"},
}

# plant -> ECU with --estimation on: the inertial sensor, sent instead of the reference speed
# (REFERENCE_MOTION_MESSAGE), which stays in the plant's trace only
IMU_MESSAGES: dict[str, dict[str, str]] = {
    "IMU_Accel": {"LongAccel": "long_accel_mps2"},
}
REFERENCE_MOTION_MESSAGE = "REF_VehicleMotion"


def sensor_messages(estimation: bool) -> dict[str, dict[str, str]]:
    """The sensor messages of a run: the paper's set (with the reference speed), or with ``estimation``
    the car's own (the same without REF_VehicleMotion, plus the accelerometer of IMU_MESSAGES)."""
    if not estimation:
        return SENSOR_MESSAGES
    chosen = {name: mapping for name, mapping in SENSOR_MESSAGES.items() if name != REFERENCE_MOTION_MESSAGE}
    chosen.update(IMU_MESSAGES)
    return chosen


# ECU -> plant: message -> {signal: controller output field}
COMMAND_MESSAGES: dict[str, dict[str, str]] = {
    "EBCM_MotorTorqueReq": {"MotorTorqueReqFront": "motor_torque_front_nm", "MotorTorqueReqRear": "motor_torque_rear_nm"},
    "EBCM_FrictionBrakeReq": {"FrictionTorqueReqFront": "friction_torque_front_nm",
                              "FrictionTorqueReqRear": "friction_torque_rear_nm"},
}

# ECU -> rig, inspection only: message -> {signal: controller output field}; Mode/FaultFlags are filled by the node
STATUS_MESSAGES: dict[str, dict[str, str]] = {
    "EBCM_Status": {"SlipRefFront": "slip_ref_front", "SlipRefRear": "slip_ref_rear"},
    "EBCM_SlidingVariable": {"SlidingFront": "sliding_front", "SlidingRear": "sliding_rear"},
    "EBCM_SmcTermsFront": {"USmcXFront": "u_state_front_nm", "USmcSFront": "u_sliding_front_nm",
                           "TorqueNetFront": "net_torque_front_nm"},
    "EBCM_SmcTermsRear": {"USmcXRear": "u_state_rear_nm", "USmcSRear": "u_sliding_rear_nm",
                          "TorqueNetRear": "net_torque_rear_nm"},
}

CONTROL_PERIOD_MESSAGE = "EBCM_MotorTorqueReq"   # its GenMsgCycleTime is the ECU's control period
SYNC_MESSAGE = "RIG_Sync"
SYNC_ACK_MESSAGE = "EBCM_SyncAck"


def control_period_from_dbc(db) -> float:
    """The ECU's control period: the GenMsgCycleTime of the command frames [s]."""
    from hil.wire.codec import cycle_time_s

    return cycle_time_s(db, CONTROL_PERIOD_MESSAGE)


def signals_from_fields(mapping: dict[str, str], source) -> dict[str, float]:
    """{signal: value} for one message from an object with the mapped attributes (or a dict)."""
    if isinstance(source, dict):
        return {signal: float(source[field]) for signal, field in mapping.items()}
    return {signal: float(getattr(source, field)) for signal, field in mapping.items()}


def fields_from_signals(mapping: dict[str, str], signals: dict[str, float]) -> dict[str, float]:
    """{field: value} for one decoded message."""
    return {field: float(signals[signal]) for signal, field in mapping.items()}
