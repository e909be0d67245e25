"""The rig DBC: strict load, attributes, E2E layout, ranges that cover the physics."""
from __future__ import annotations

import pytest

from hil.wire.codec import FrameCodec, cycle_time_s, default_dbc_path, load_dbc
from hil.errors import HilError

DB = load_dbc()
NODES = {"EBCM", "WSS", "REF_IMU", "DRIVER", "MCU_F", "MCU_R", "BMS", "FBA", "HIL_RIG"}
EVENT_MESSAGES = {"RIG_Sync", "EBCM_SyncAck"}


def test_bus_attributes_and_nodes():
    assert DB.dbc.attributes["BusType"].value == "CAN"
    assert DB.dbc.attributes["DBName"].value == "brake_hil"
    assert DB.buses[0].baudrate == 1_000_000
    assert "1 Mbit/s" in DB.buses[0].comment
    assert {node.name for node in DB.nodes} == NODES
    assert all(node.comment for node in DB.nodes)


def test_cycle_time_or_event():
    for message in DB.messages:
        send_type = message.dbc.attributes["GenMsgSendType"].value
        if message.name in EVENT_MESSAGES:
            assert message.send_type == "Event" and not message.cycle_time
            with pytest.raises(HilError, match="no GenMsgCycleTime"):
                cycle_time_s(DB, message.name)
        else:
            assert send_type == 0 and message.send_type == "Cyclic"
            assert cycle_time_s(DB, message.name) == message.cycle_time / 1000 > 0


def test_schedule_matches_spec():
    expected = {0x0A0: 2, 0x0A1: 2, 0x0C0: 2, 0x0C1: 2, 0x120: 10, 0x140: 10,
                0x150: 20, 0x151: 100, 0x200: 20, 0x201: 20, 0x202: 20, 0x203: 20}
    assert {m.frame_id: m.cycle_time for m in DB.messages if m.cycle_time} == expected


def test_e2e_messages_have_crc_counter_and_unique_data_id():
    codec = FrameCodec(DB)
    protected = {m.name for m in DB.messages if codec.e2e(m.name) is not None}
    assert protected == {m.name for m in DB.messages} - EVENT_MESSAGES
    ids = [codec.e2e(name).data_id for name in protected]
    assert len(set(ids)) == len(ids)
    for name in protected:
        message = DB.get_message_by_name(name)
        crc = message.get_signal_by_name(f"{name}_CRC")
        counter = message.get_signal_by_name(f"{name}_Counter")
        assert (crc.start, crc.length, counter.start, counter.length) == (0, 8, 8, 4)
        assert message.length == 8
        assert all(s.start >= 16 for s in message.signals if s not in (crc, counter))


def test_every_signal_has_unit_comment_and_representable_range():
    for message in DB.messages:
        assert message.comment, message.name
        for signal in message.signals:
            assert signal.unit and signal.comment, f"{message.name}.{signal.name}"
            assert signal.byte_order == "little_endian"
            raw_low = -(1 << (signal.length - 1)) if signal.is_signed else 0
            raw_high = (1 << (signal.length - 1)) - 1 if signal.is_signed else (1 << signal.length) - 1
            assert raw_low * signal.scale <= signal.minimum + 1e-9, signal.name
            assert signal.maximum - 1e-9 <= raw_high * signal.scale, signal.name


def test_value_tables():
    mode = DB.get_message_by_name("EBCM_Status").get_signal_by_name("Mode")
    assert {int(k): str(v) for k, v in mode.choices.items()} == {
        0: "Init", 1: "Standby", 2: "Traction", 3: "SmcBraking", 4: "LowSpeedHold", 5: "SafeState"}
    run_state = DB.get_message_by_name("RIG_Sync").get_signal_by_name("RunState")
    assert {int(k): str(v) for k, v in run_state.choices.items()} == {0: "Idle", 1: "Run", 2: "Stop"}
    flags = DB.get_message_by_name("EBCM_Status").get_signal_by_name("FaultFlags").comment
    for bit in ("bit0 InputStale", "bit1 CrcError", "bit2 CounterJump", "bit3 InputOutOfRange"):
        assert bit in flags


@pytest.mark.parametrize("name, signals", [
    ("WSS_WheelSpeeds", {"WheelSpeedFront": 0.0, "WheelSpeedRear": 0.0}),          # locked wheels
    ("WSS_WheelSpeeds", {"WheelSpeedFront": 162.2, "WheelSpeedRear": -5.0}),       # 60 m/s / 0.37 m
    ("REF_VehicleMotion", {"VehicleSpeed": 60.0, "VehicleAccel": -12.0}),
    ("EBCM_MotorTorqueReq", {"MotorTorqueReqFront": -440.0, "MotorTorqueReqRear": 440.0}),
    ("EBCM_FrictionBrakeReq", {"FrictionTorqueReqFront": 16000.0, "FrictionTorqueReqRear": 0.0}),
    ("BMS_PackStatus", {"PackSoc": 1.0, "PackVoltage": 450.0, "PackCurrent": -600.0}),
    ("DRV_Pedals", {"BrakePedal": 1.0, "AccelPedal": 1.0}),
])
def test_required_physics_values_encode_strict(name, signals):
    codec = FrameCodec(DB)
    frame_id, data = codec.encode(name, signals)
    decoded = codec.decode(frame_id, data, 0.0).signals
    assert decoded == pytest.approx(signals, abs=1e-9)


@pytest.mark.parametrize("name, signals, bad", [
    ("EBCM_FrictionBrakeReq", {"FrictionTorqueReqFront": 16400.0, "FrictionTorqueReqRear": 0.0},
     "FrictionTorqueReqFront"),
    ("BMS_PackStatus", {"PackSoc": 1.01, "PackVoltage": 400.0, "PackCurrent": 0.0}, "PackSoc"),
    ("EBCM_MotorTorqueReq", {"MotorTorqueReqFront": 0.0, "MotorTorqueReqRear": -700.0},
     "MotorTorqueReqRear"),
    ("EBCM_Status", {"Mode": 6, "FaultFlags": 0, "SlipRefFront": 0.0, "SlipRefRear": 0.0}, "Mode"),
])
def test_beyond_range_fails_strict(name, signals, bad):
    with pytest.raises(HilError, match=bad):
        FrameCodec(DB).encode(name, signals)


def test_default_path_and_errors_name_the_file(tmp_path):
    assert default_dbc_path().name == "brake_hil.dbc" and default_dbc_path().is_file()
    missing = tmp_path / "missing.dbc"
    with pytest.raises(HilError, match="missing.dbc: not found"):
        load_dbc(missing)
    broken = tmp_path / "broken.dbc"
    broken.write_text('VERSION ""\nBO_ 12 X: 8 N\n SG_ A : 0|8@1+ (1,0) [0|1] "" N\n SG_ B : 4|8@1+ (1,0) [0|1] "" N\n')
    with pytest.raises(HilError) as info:
        load_dbc(broken)
    assert "broken.dbc" in str(info.value) and "\n" not in str(info.value)
