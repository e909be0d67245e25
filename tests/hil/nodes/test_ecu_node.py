"""The ECU node on a bus passed in: receive supervision, safe state, CRC rejection (virtual and vcan0)."""
from __future__ import annotations

import can
import pytest

from controller.brake_controller import Mode
from controller.params import load_controller
from hil.nodes.ecu_node import EcuNode
from hil.nodes.plant_side import sensor_frames, sensor_schedule
from hil.wire.codec import FrameCodec
from hil.wire.dbc import load_dbc
from hil.wire.protocol import ProtocolConstants
from hil.wire.signals import rig_messages
from plant.params import load_vehicle

DB = load_dbc()
PERIOD = 0.002
PROTOCOL = ProtocolConstants.from_dbc(DB)
FAULT_CRC_ERROR, FAULT_INPUT_STALE = PROTOCOL.fault_crc_error, PROTOCOL.fault_input_stale
SENSORS = {
    "wheel_speed_front_radps": 62.0, "wheel_speed_rear_radps": 61.0, "vehicle_speed_mps": 25.0,
    "vehicle_accel_mps2": -9.0, "motor_speed_front_radps": 682.0, "motor_speed_rear_radps": 671.0,
    "soc": 0.5, "battery_voltage_v": 360.0, "battery_current_a": -100.0, "charge_current_limit_a": 550.0,
    "discharge_current_limit_a": 1500.0, "brake_pedal": 0.8, "accel_pedal": 0.0,
}


class SensorSide:
    """The plant's sensor frames for tick k on the DBC schedule (the tick core's own sensor_frames)."""

    def __init__(self, values=SENSORS):
        self.codec = FrameCodec(DB)
        self.values = dict(values)
        self.schedule = sensor_schedule(DB, PERIOD)

    def frames(self, tick: int, skip=()) -> list[can.Message]:
        return [can.Message(arbitration_id=frame_id, data=data, is_extended_id=False)
                for frame_id, data in sensor_frames(tick, self.values, self.schedule, self.codec, skip)]


def received_commands(listener: can.BusABC) -> list[dict]:
    """Decoded command frames the listener saw, in order."""
    codec = FrameCodec(DB)
    frames = []
    while (message := listener.recv(timeout=0.2)) is not None:
        frame = codec.decode(message.arbitration_id, bytes(message.data), 0.0)
        if frame is not None and frame.name in rig_messages(DB).command:
            frames.append((frame.name, dict(frame.signals)))
    return frames


def test_commands_reach_the_bus_and_decode(ecu_and_peer):
    node, listener = ecu_and_peer
    sensors = SensorSide()
    output = node.control_tick(0, 0.0, sensors.frames(0))
    assert output.mode == Mode.SMC_BRAKING
    frames = dict(received_commands(listener))
    assert set(frames) == set(rig_messages(DB).command)
    assert frames["EBCM_MotorTorqueReq"]["MotorTorqueReqFront"] == pytest.approx(output.motor_torque_front_nm, abs=0.02)
    assert frames["EBCM_FrictionBrakeReq"]["FrictionTorqueReqFront"] == pytest.approx(
        output.friction_torque_front_nm, abs=0.25)


def test_stale_wheel_speeds_enter_safe_state_within_three_cycles_and_leave_when_valid(ecu_and_peer):
    node, listener = ecu_and_peer
    sensors = SensorSide()
    for tick in range(10):
        assert node.control_tick(tick, tick * PERIOD, sensors.frames(tick)).mode == Mode.SMC_BRAKING
    # WSS_WheelSpeeds (2 ms cycle) stops: its first missing frame is due at tick 10
    modes = {}
    for tick in range(10, 20):
        modes[tick] = node.control_tick(tick, tick * PERIOD, sensors.frames(tick, skip=("WSS_WheelSpeeds",)))
    assert modes[12].mode == Mode.SMC_BRAKING          # age 6 ms = exactly 3 cycles: still valid
    assert modes[13].mode == Mode.SAFE_STATE           # 3 cycles after the first missing frame
    safe = modes[13]
    brakes = load_vehicle().friction_brake
    assert safe.motor_torque_front_nm == safe.motor_torque_rear_nm == 0.0
    assert safe.friction_torque_front_nm == pytest.approx(0.8 * brakes.pedal_torque_front_nm, abs=1.0)
    assert safe.friction_torque_rear_nm == pytest.approx(0.8 * brakes.pedal_torque_rear_nm, abs=1.0)
    assert node.core.safe_state_entries == 1
    recovered = node.control_tick(20, 20 * PERIOD, sensors.frames(20))
    assert recovered.mode == Mode.SMC_BRAKING
    assert node.core.fault_flags & FAULT_INPUT_STALE == 0


def test_safe_state_is_reported_in_the_status_frame(ecu_and_peer):
    node, listener = ecu_and_peer
    sensors = SensorSide()
    node.control_tick(0, 0.0, sensors.frames(0))
    for tick in range(1, 31):   # BMS_Limits (100 ms) sent only at tick 0 -> stale after 300 ms; WSS stops at 1
        node.control_tick(tick, tick * PERIOD, sensors.frames(tick, skip=("WSS_WheelSpeeds",)))
    codec = FrameCodec(DB)
    statuses = []
    while (message := listener.recv(timeout=0.2)) is not None:
        frame = codec.decode(message.arbitration_id, bytes(message.data), 0.0)
        if frame is not None and frame.name == "EBCM_Status":
            statuses.append(dict(frame.signals))
    assert statuses[-1]["Mode"] == int(Mode.SAFE_STATE)
    assert int(statuses[-1]["FaultFlags"]) & FAULT_INPUT_STALE


def test_a_frame_with_a_bad_crc_never_changes_a_command(open_buses):
    clean_bus, tampered_bus = open_buses(2)
    clean = EcuNode(clean_bus, DB, load_controller(PERIOD, "dry"))
    tampered = EcuNode(tampered_bus, DB, load_controller(PERIOD, "dry"))
    sensors_clean, sensors_tampered = SensorSide(), SensorSide()
    liar = SensorSide(dict(SENSORS, vehicle_speed_mps=3.0, wheel_speed_front_radps=1.0, brake_pedal=0.1))
    outputs_clean, outputs_tampered = [], []
    for tick in range(40):
        outputs_clean.append(clean.control_tick(tick, tick * PERIOD, sensors_clean.frames(tick)))
        frames = sensors_tampered.frames(tick)
        for forged in liar.frames(tick):          # plausible values, counter in sequence, one byte flipped
            data = bytearray(forged.data)
            data[0] ^= 0x5A
            frames.append(can.Message(arbitration_id=forged.arbitration_id, data=bytes(data), is_extended_id=False))
        outputs_tampered.append(tampered.control_tick(tick, tick * PERIOD, frames))
    assert outputs_tampered == outputs_clean
    rejected = sum(counter.rejected_crc for counter in tampered.codec.rx.values())
    assert rejected == sum(len(liar.frames(tick)) for tick in range(40))
    clean.close()
    tampered.close()


def test_a_rejected_crc_raises_the_crc_fault_flag(ecu_and_peer):
    node, _ = ecu_and_peer
    sensors = SensorSide()
    node.control_tick(1, PERIOD, sensors.frames(1))
    assert node.core.fault_flags & FAULT_CRC_ERROR == 0
    forged = sensors.frames(2)[0]
    data = bytearray(forged.data)
    data[3] ^= 0x01
    node.control_tick(2, 2 * PERIOD, [can.Message(arbitration_id=forged.arbitration_id, data=bytes(data),
                                                  is_extended_id=False)])
    assert node.core.fault_flags & FAULT_CRC_ERROR


@pytest.mark.parametrize("backlog_ticks", [60, 1])
def test_realtime_startup_consumes_the_queued_frames_before_the_first_tick(ecu_and_peer, backlog_ticks):
    # a plant that started first (an ECU that compiled its step) has queued frames: the ECU's start-up ends once
    # every input is valid, and takes the rest of the queue with it, so its first tick does not drain a backlog
    from hil.run.clock import RealtimeClock

    node, peer = ecu_and_peer
    sensors = SensorSide()
    for tick in range(backlog_ticks):
        for message in sensors.frames(tick):
            peer.send(message)
    node._startup(RealtimeClock(PERIOD), None, timeout_s=5.0)
    counts = node.core.supervisor.stats()["messages"]
    queued = dict.fromkeys(node.core.inputs, 0)   # the frames of the ECU's inputs that were sent
    for tick in range(backlog_ticks):
        for message in sensors.frames(tick):
            name = DB.get_message_by_frame_id(message.arbitration_id).name
            if name in queued:
                queued[name] += 1
    assert all(queued.values())
    assert {name: counts[name]["received"] for name in queued} == queued
    assert node.drain_frames() == []   # the first tick starts on an empty queue
