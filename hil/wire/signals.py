"""Which DBC signal carries which physical quantity: the one map the nodes and `hil sim` share.

The maps are keyed by **signal**: a signal's name carries its physical meaning and is the same in
every profile of the rig bus (``dbc/brake_hil.dbc``, classical CAN at 2 ms; ``dbc/brake_hil_fd.dbc``,
CAN FD at 1 ms). Which message carries a signal, and at which cycle time, is the DBC's business:
:func:`rig_messages` reads it from the database and groups the signals by message.

Sensor signals go plant -> ECU and fill :class:`controller.brake_controller.Measurements`;
command signals go ECU -> plant; status signals are for inspection. Field names on the right are
attribute names of the plant's readings / the controller's measurements and outputs.

The rig's own messages are found by the signals they carry as well: the sync message carries
``SyncTick``/``RunState``, the acknowledgement ``AckTick``, the status message the controller's
``Mode``/``FaultFlags``. The control period T is the cycle time of the command message(s), which
must all share it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

# plant -> ECU: signal -> measurement field
SENSOR_SIGNALS: dict[str, str] = {
    "WheelSpeedFront": "wheel_speed_front_radps", "WheelSpeedRear": "wheel_speed_rear_radps",
    "VehicleSpeed": "vehicle_speed_mps", "VehicleAccel": "vehicle_accel_mps2",
    "BrakePedal": "brake_pedal", "AccelPedal": "accel_pedal",
    "MotorSpeedFront": "motor_speed_front_radps", "MotorSpeedRear": "motor_speed_rear_radps",
    "PackSoc": "soc", "PackVoltage": "battery_voltage_v", "PackCurrent": "battery_current_a",
    "ChargeCurrentLimit": "charge_current_limit_a", "DischargeCurrentLimit": "discharge_current_limit_a",
}

# plant -> ECU with --estimation on: the inertial sensor (IMU_Accel in the classical DBC), sent instead of
# the message(s) carrying the reference speed (REFERENCE_SIGNALS), which stays in the plant's trace only
IMU_SIGNALS: dict[str, str] = {"LongAccel": "long_accel_mps2"}
REFERENCE_SIGNALS = ("VehicleSpeed", "VehicleAccel")

# ECU -> plant: signal -> controller output field
COMMAND_SIGNALS: dict[str, str] = {
    "MotorTorqueReqFront": "motor_torque_front_nm", "MotorTorqueReqRear": "motor_torque_rear_nm",
    "FrictionTorqueReqFront": "friction_torque_front_nm", "FrictionTorqueReqRear": "friction_torque_rear_nm",
}

# ECU -> rig, inspection only: signal -> controller output field
STATUS_SIGNALS: dict[str, str] = {
    "SlipRefFront": "slip_ref_front", "SlipRefRear": "slip_ref_rear",
    "SlidingFront": "sliding_front", "SlidingRear": "sliding_rear",
    "USmcXFront": "u_state_front_nm", "USmcSFront": "u_sliding_front_nm", "TorqueNetFront": "net_torque_front_nm",
    "USmcXRear": "u_state_rear_nm", "USmcSRear": "u_sliding_rear_nm", "TorqueNetRear": "net_torque_rear_nm",
}

MODE_SIGNALS = ("Mode", "FaultFlags")        # filled by the ECU node, in the status message that has them
SYNC_SIGNALS = ("SyncTick", "RunState")      # plant (HIL_RIG) -> ECU, lockstep tick
SYNC_ACK_SIGNALS = ("AckTick",)              # ECU -> plant
PEDAL_SIGNAL = "BrakePedal"                  # the ECU's safe state brakes from the last valid one
# sensor signals whose message the plant hands to python-can's send_periodic in realtime (the kernel's
# broadcast manager on SocketCAN): the slowest, rarely-changing battery limits
PERIODIC_BY_BCM_SIGNALS = ("ChargeCurrentLimit",)

# the attribute under which rig_messages caches its result on a cantools Database
_CACHE_ATTRIBUTE = "hil_rig_messages"


@dataclass(frozen=True)
class RigMessages:
    """The rig's view of one DBC: its messages by role, each as ``{signal: field}`` (DBC order)."""

    sensor: Mapping[str, Mapping[str, str]]     # message -> {signal: measurement field}
    command: Mapping[str, Mapping[str, str]]    # message -> {signal: controller output field}
    status: Mapping[str, Mapping[str, str]]     # message -> {signal: controller output field}
    mode_message: str                           # the status message carrying Mode and FaultFlags
    sync: str                                   # RIG_Sync in the classical profile
    sync_ack: str                               # EBCM_SyncAck in the classical profile
    pedal_message: str                          # the sensor message carrying BrakePedal
    periodic_by_bcm: tuple[str, ...]            # sensor messages sent by send_periodic in realtime
    control_period_message: str                 # the first command message (all share its cycle time)
    imu: Mapping[str, Mapping[str, str]] = field(default_factory=dict)   # message -> {signal: field}: the accelerometer
    reference: tuple[str, ...] = ()             # the sensor messages that carry only the reference speed

    def sensors(self, estimation: bool) -> Mapping[str, Mapping[str, str]]:
        """The sensor messages of a run: the paper's (with the reference speed), or with ``estimation``
        the car's own (without the reference-speed message, with the accelerometer)."""
        if not estimation:
            return self.sensor
        # a reference-only message stays off the bus; reference signals that share a frame with the car's
        # own sensors (the FD profile's fast frame) stay on it, and the ECU does not read them
        chosen = {name: mapping if not set(mapping) & set(REFERENCE_SIGNALS) else MappingProxyType(
                      {signal: field for signal, field in mapping.items() if signal not in REFERENCE_SIGNALS})
                  for name, mapping in self.sensor.items() if name not in self.reference}
        chosen.update(self.imu)
        return MappingProxyType(chosen)

    def check_estimation(self, label: str) -> None:
        """A DBC an estimating run can use: an accelerometer message, the reference speed alone in its own."""
        from hil.errors import HilError

        if not self.imu:
            raise HilError(f"{label}: --estimation on needs a message carrying {', '.join(IMU_SIGNALS)} "
                           "(the accelerometer), which this DBC lacks")
        mixed = [name for name in self.imu if name in self.sensor]
        if mixed:
            raise HilError(f"{label}: --estimation on needs {', '.join(IMU_SIGNALS)} in a message of its own, "
                           f"not in the sensor message {mixed[0]}")

    def message_of(self, signal: str) -> str:
        for group in (self.sensor, self.command, self.status):
            for name, mapping in group.items():
                if signal in mapping:
                    return name
        raise KeyError(signal)


def rig_messages(db) -> RigMessages:
    """The rig's messages in ``db``, found by the signals they carry (cached on ``db``).

    A signal the rig needs that no message carries, a message mixing roles, or command messages
    with different cycle times are one-line :class:`hil.errors.HilError` naming the DBC.
    """
    cached = getattr(db, _CACHE_ATTRIBUTE, None)
    if cached is not None:
        return cached
    from hil.errors import HilError
    from hil.wire.dbc import dbc_label

    label = dbc_label(db)
    carriers: dict[str, str] = {}
    for message in db.messages:
        for signal in message.signals:
            if signal.name in carriers:
                raise HilError(f"{label}: signal {signal.name} is in both {carriers[signal.name]} and {message.name}")
            carriers[signal.name] = message.name
    roles = (("sensor", SENSOR_SIGNALS), ("command", COMMAND_SIGNALS), ("status", STATUS_SIGNALS))
    needed = [name for _, mapping in roles for name in mapping] + list(MODE_SIGNALS) + list(SYNC_SIGNALS) \
        + list(SYNC_ACK_SIGNALS)
    missing = [name for name in needed if name not in carriers]
    if missing:
        raise HilError(f"{label}: no CAN message carries signal{'s' if len(missing) > 1 else ''} "
                       f"{', '.join(missing)}, which the rig needs")
    groups: dict[str, dict[str, dict[str, str]]] = {role: {} for role, _ in roles}
    role_of: dict[str, str] = {}
    for message in db.messages:                      # DBC order of messages, and of signals in each
        for signal in message.signals:
            for role, mapping in roles:
                if signal.name in mapping:
                    if role_of.setdefault(message.name, role) != role:
                        raise HilError(f"{label}: CAN message {message.name} carries both {role_of[message.name]} "
                                       f"and {role} signals")
                    groups[role].setdefault(message.name, {})[signal.name] = mapping[signal.name]
    mode_message = carriers[MODE_SIGNALS[0]]
    if carriers[MODE_SIGNALS[1]] != mode_message or mode_message not in groups["status"]:
        raise HilError(f"{label}: Mode and FaultFlags must be in one status message of the EBCM")
    sync, sync_ack = carriers[SYNC_SIGNALS[0]], carriers[SYNC_ACK_SIGNALS[0]]
    if carriers[SYNC_SIGNALS[1]] != sync:
        raise HilError(f"{label}: SyncTick and RunState must be in one message")
    commands = tuple(groups["command"])
    cycles = {db.get_message_by_name(name).cycle_time for name in commands}
    if len(cycles) > 1:
        raise HilError(f"{label}: the command messages {', '.join(commands)} have different GenMsgCycleTime "
                       f"({', '.join(str(c) for c in sorted(cycles, key=lambda c: c or 0))} ms); "
                       "their common cycle time is the ECU's control period")
    imu: dict[str, dict[str, str]] = {}
    for message in db.messages:
        for signal in message.signals:
            if signal.name in IMU_SIGNALS:
                imu.setdefault(message.name, {})[signal.name] = IMU_SIGNALS[signal.name]
    reference = tuple(name for name, mapping in groups["sensor"].items() if set(mapping) <= set(REFERENCE_SIGNALS))
    freeze = lambda group: MappingProxyType({name: MappingProxyType(m) for name, m in group.items()})  # noqa: E731
    result = RigMessages(
        sensor=freeze(groups["sensor"]), command=freeze(groups["command"]), status=freeze(groups["status"]),
        mode_message=mode_message, sync=sync, sync_ack=sync_ack, pedal_message=carriers[PEDAL_SIGNAL],
        periodic_by_bcm=tuple(dict.fromkeys(carriers[name] for name in PERIODIC_BY_BCM_SIGNALS)),
        control_period_message=commands[0], imu=freeze(imu), reference=reference)
    setattr(db, _CACHE_ATTRIBUTE, result)
    return result


def control_period_from_dbc(db) -> float:
    """The ECU's control period T: the GenMsgCycleTime of the command frames [s]."""
    from hil.wire.dbc import cycle_time_s

    return cycle_time_s(db, rig_messages(db).control_period_message)


def signals_from_fields(mapping: Mapping[str, str], source) -> dict[str, float]:
    """{signal: value} for one message from an object with the mapped attributes (or a dict)."""
    if isinstance(source, dict):
        return {signal: float(source[field]) for signal, field in mapping.items()}
    return {signal: float(getattr(source, field)) for signal, field in mapping.items()}


def fields_from_signals(mapping: Mapping[str, str], signals: dict[str, float]) -> dict[str, float]:
    """{field: value} for one decoded message."""
    return {field: float(signals[signal]) for signal, field in mapping.items()}
