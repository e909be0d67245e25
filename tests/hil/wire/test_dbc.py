"""The rig DBC: strict load, attributes, E2E layout, ranges that cover the physics."""
from __future__ import annotations

import re

import cantools
import pytest

from hil.wire.codec import FrameCodec, ReceiveSupervisor
from hil.wire.dbc import cycle_time_s, dbc_path, default_dbc_path, get_message, load_dbc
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
    expected = {0x0A0: 2, 0x0A1: 2, 0x0C0: 2, 0x0C1: 2, 0x0C2: 10, 0x120: 10, 0x140: 10,
                0x150: 20, 0x151: 100, 0x200: 20, 0x201: 20, 0x202: 20, 0x203: 20}
    assert {m.frame_id: m.cycle_time for m in DB.messages if m.cycle_time} == expected


def test_e2e_messages_have_crc_counter_and_unique_data_id():
    codec = FrameCodec(DB)
    protected = {m.name for m in DB.messages if codec.e2e(m.name) is not None}
    # every message but the ECU's lockstep acknowledgement; the rig's control frame RIG_Sync too
    assert protected == {m.name for m in DB.messages} - {"EBCM_SyncAck"}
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


def _choices(message: str, signal: str) -> dict[int, str]:
    choices = DB.get_message_by_name(message).get_signal_by_name(signal).choices
    return {int(k): str(v) for k, v in choices.items()}


def test_value_tables():
    assert _choices("EBCM_Status", "Mode") == {
        0: "INIT", 1: "STANDBY", 2: "TRACTION", 3: "SMC_BRAKING", 4: "LOW_SPEED_HOLD", 5: "SAFE_STATE"}
    assert _choices("RIG_Sync", "RunState") == {0: "Idle", 1: "Run", 2: "Stop"}
    assert _choices("EBCM_SyncAck", "AckTick") == {0xFFFFFFFF: "Ready"}
    flags = DB.get_message_by_name("EBCM_Status").get_signal_by_name("FaultFlags").comment
    table = _choices("EBCM_Status", "FaultFlags")
    for bit, name in enumerate(("InputStale", "CrcError", "CounterJump", "InputOutOfRange")):
        assert f"bit{bit} {name}" in flags and table[1 << bit] == name
    assert len(table) == 4


def test_value_tables_stay_inside_the_ranges():
    """Strict encode skips the range check for VAL_ values; the rig's tables never need that."""
    for message in DB.messages:
        for signal in message.signals:
            for value in signal.choices or {}:
                assert signal.minimum <= value <= signal.maximum, (message.name, signal.name, value)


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


def test_dbc_remembers_its_file_and_errors_name_it():
    path = default_dbc_path()
    db = load_dbc(path)
    assert dbc_path(db) == path
    with pytest.raises(HilError, match=rf"^DBC file {re.escape(str(path))}: unknown CAN message 'NoSuchFrame'$"):
        get_message(db, "NoSuchFrame")
    with pytest.raises(HilError, match=rf"^DBC file {re.escape(str(path))}: CAN message RIG_Sync has no GenMsgCycleTime"):
        cycle_time_s(db, "RIG_Sync")
    with pytest.raises(HilError, match=rf"^DBC file {re.escape(str(path))}: unknown CAN message 'NoSuchFrame'$"):
        FrameCodec(db).encode("NoSuchFrame", {})
    with pytest.raises(HilError, match=rf"^DBC file {re.escape(str(path))}: unknown CAN message 'NoSuchFrame'$"):
        ReceiveSupervisor(FrameCodec(db)).is_stale("NoSuchFrame", 0.0)


def test_database_not_from_load_dbc_says_dbc():
    db = cantools.database.load_file(default_dbc_path(), database_format="dbc", strict=True)
    assert dbc_path(db) is None
    with pytest.raises(HilError, match=r"^DBC: unknown CAN message 'NoSuchFrame'$"):
        get_message(db, "NoSuchFrame")


def test_directory_as_dbc_is_reported_as_directory(tmp_path):
    with pytest.raises(HilError, match=rf"^DBC file {re.escape(str(tmp_path))}: is a directory$"):
        load_dbc(tmp_path)


@pytest.mark.parametrize("old, new, message", [
    ('BA_ "E2E_DataID" BO_ 161 18;', 'BA_ "E2E_DataID" BO_ 161 17;', "E2E_DataID values are not unique"),
    ('BA_ "E2E_DataID" BO_ 161 18;', "", "EBCM_FrictionBrakeReq is E2E protected but sets no E2E_DataID"),
    (" SG_ EBCM_FrictionBrakeReq_Counter : 8|4@1+ (1,0)", " SG_ EBCM_FrictionBrakeReq_Counter : 8|4@1+ (2,0)",
     "EBCM_FrictionBrakeReq_Counter must be an unsigned raw field"),
    (" SG_ EBCM_FrictionBrakeReq_CRC : 0|8@1+", " SG_ EBCM_FrictionBrakeReq_CRC : 7|8@0+",
     "CRC/Counter not at Profile 2 positions"),
])
def test_e2e_layout_errors_name_the_file(tmp_path, old, new, message):
    text = default_dbc_path().read_text()
    assert old in text
    path = tmp_path / "edited.dbc"
    path.write_text(text.replace(old, new))
    with pytest.raises(HilError) as info:
        FrameCodec(load_dbc(path))
    assert str(info.value).startswith(f"DBC file {path}: ") and message in str(info.value)
