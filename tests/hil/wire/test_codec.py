"""E2E codec: golden frames, CRC cross-check, counter and staleness supervision."""
from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.wire.codec import FrameCodec, ReceiveSupervisor
from hil.wire.dbc import cycle_time_s, load_dbc
from hil.errors import HilError

DB = load_dbc()

# message -> (signals, expected frame with alive counter 0). Checked by hand against the
# DBC layout (little-endian raw = round(value / scale), byte 0 CRC, byte 1 low nibble counter).
GOLDEN = {
    "EBCM_MotorTorqueReq": ({"MotorTorqueReqFront": -440.0, "MotorTorqueReqRear": 123.46},
                            "f70010aa1d180000"),
    "EBCM_FrictionBrakeReq": ({"FrictionTorqueReqFront": 16000.0, "FrictionTorqueReqRear": 812.25},
                              "e80000fab10c0000"),
    "WSS_WheelSpeeds": ({"WheelSpeedFront": 0.0, "WheelSpeedRear": -1.25}, "8c00000006ff0000"),
    "REF_VehicleMotion": ({"VehicleSpeed": 26.822, "VehicleAccel": -9.5}, "4200c668e4da0000"),
    "IMU_Accel": ({"LongAccel": -9.5}, "9800e4da00000000"),   # -9500 = 0xdae4, Intel, at byte 2
    "DRV_Pedals": ({"BrakePedal": 0.75, "AccelPedal": 0.0}, "0f00ee0200000000"),
    "MCU_MotorSpeeds": ({"MotorSpeedFront": 812.5, "MotorSpeedRear": -3.2}, "6a007a3fc0ff0000"),
    "BMS_PackStatus": ({"PackSoc": 0.5, "PackVoltage": 396.48, "PackCurrent": -250.5},
                       "9a008813e09a6eec"),
    "BMS_Limits": ({"ChargeCurrentLimit": 400.0, "DischargeCurrentLimit": 1200.5},
                   "f100a00fe52e0000"),
    "EBCM_Status": ({"Mode": 3, "FaultFlags": 0b1010, "SlipRefFront": -0.08, "SlipRefRear": -0.0725},
                    "1a00a300e0fc2bfd"),
    "EBCM_SlidingVariable": ({"SlidingFront": 0.0123, "SlidingRear": -0.5}, "41007b0078ec0000"),
    "EBCM_SmcTermsFront": ({"USmcXFront": 2500.5, "USmcSFront": -120.0, "TorqueNetFront": -3000.0},
                           "6800891310ff90e8"),
    "EBCM_SmcTermsRear": ({"USmcXRear": 1500.0, "USmcSRear": 60.5, "TorqueNetRear": -1800.5},
                          "e300b80b7900eff1"),
    "RIG_Sync": ({"SyncTick": 123456, "RunState": 1}, "e60040e201000100"),
    "EBCM_SyncAck": ({"AckTick": 123456}, "40e20100"),
}

WHEELS = "WSS_WheelSpeeds"
WHEEL_SIGNALS = {"WheelSpeedFront": 50.0, "WheelSpeedRear": 49.5}


def crc8h2f(data: bytes) -> int:
    """Independent AUTOSAR CRC8H2F: poly 0x2F, init 0xFF, xor-out 0xFF, not reflected."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x2F) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def data_id(name: str) -> int:
    return int(DB.get_message_by_name(name).dbc.attributes["E2E_DataID"].value)


def test_reference_crc_matches_autosar_check_value():
    assert crc8h2f(b"123456789") == 0xDF  # AUTOSAR SWS_Crc check value for CRC8H2F


def test_every_message_has_a_golden_frame():
    assert set(GOLDEN) == {m.name for m in DB.messages}


@pytest.mark.parametrize("reference", [False, True], ids=["fast", "reference"])
@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_golden_frame(name, reference):
    signals, expected_hex = GOLDEN[name]
    codec = FrameCodec(DB, reference=reference)
    frame_id, data = codec.encode(name, signals)
    assert frame_id == DB.get_message_by_name(name).frame_id
    assert data.hex() == expected_hex
    if codec.e2e(name) is not None:
        assert data[1] & 0x0F == 0 and data[1] >> 4 == 0      # counter 0, spare nibble 0
        assert data[0] == crc8h2f(data[1:] + bytes([data_id(name)]))
    frame = codec.decode(frame_id, data, now_s=0.0)
    assert frame is not None and frame.name == name
    for signal_name, value in signals.items():
        lsb = DB.get_message_by_name(name).get_signal_by_name(signal_name).scale
        assert abs(frame.signals[signal_name] - value) <= lsb


def test_golden_payload_layout_is_little_endian_raw():
    _, data = FrameCodec(DB).encode("EBCM_MotorTorqueReq", GOLDEN["EBCM_MotorTorqueReq"][0])
    assert int.from_bytes(data[2:4], "little", signed=True) == -22000   # -440 Nm / 0.02
    assert int.from_bytes(data[4:6], "little", signed=True) == 6173     # 123.46 Nm / 0.02


def test_counter_wraps_without_jump():
    codec = FrameCodec(DB)
    supervisor = ReceiveSupervisor(codec)
    counters = []
    for tick in range(18):
        frame_id, data = codec.encode(WHEELS, WHEEL_SIGNALS)
        frame = supervisor.receive(frame_id, data, now_s=tick * 0.005)
        counters.append(frame.counter)
    assert counters == list(range(16)) + [0, 1]
    stats = supervisor.stats()["messages"][WHEELS]
    assert stats["counter_jumps"] == 0 and stats["received"] == 18


def test_tampered_frame_rejected_and_never_latest():
    codec = FrameCodec(DB)
    supervisor = ReceiveSupervisor(codec)
    frame_id, good = codec.encode(WHEELS, WHEEL_SIGNALS)
    assert supervisor.receive(frame_id, good, 0.0) is not None
    frame_id, second = codec.encode(WHEELS, {"WheelSpeedFront": 10.0, "WheelSpeedRear": 10.0})
    tampered = bytearray(second)
    tampered[3] ^= 0x01
    assert supervisor.receive(frame_id, bytes(tampered), 0.005) is None
    assert supervisor.latest(WHEELS) == WHEEL_SIGNALS
    assert supervisor.stats()["messages"][WHEELS]["rejected_crc"] == 1
    # the untampered frame with the same counter is still accepted afterwards
    assert supervisor.receive(frame_id, second, 0.006) is not None


def test_counter_jump_counted_frame_accepted():
    codec = FrameCodec(DB)
    supervisor = ReceiveSupervisor(codec)
    supervisor.receive(*codec.encode(WHEELS, WHEEL_SIGNALS), now_s=0.0)
    codec.encode(WHEELS, WHEEL_SIGNALS)                       # lost on the bus
    codec.encode(WHEELS, WHEEL_SIGNALS)                       # lost on the bus
    frame = supervisor.receive(*codec.encode(WHEELS, WHEEL_SIGNALS), now_s=0.02)
    assert frame is not None and frame.lost_frames == 2
    stats = supervisor.stats()["messages"][WHEELS]
    assert stats["counter_jumps"] == 1 and stats["lost_frames"] == 2   # one event, two frames
    codec.encode(WHEELS, WHEEL_SIGNALS)                       # one more lost: still OK-SOME-LOST
    supervisor.receive(*codec.encode(WHEELS, WHEEL_SIGNALS), now_s=0.03)
    stats = supervisor.stats()["messages"][WHEELS]
    assert stats["counter_jumps"] == 2 and stats["lost_frames"] == 3


def test_wrong_sequence_rejected_then_resynchronised_after_sync_frames():
    from hil.wire.e2e import MAX_DELTA_COUNTER, SYNC_FRAMES

    codec = FrameCodec(DB)
    supervisor = ReceiveSupervisor(codec)
    supervisor.receive(*codec.encode(WHEELS, WHEEL_SIGNALS), now_s=0.0)
    for _ in range(MAX_DELTA_COUNTER):                        # a step of MAX_DELTA_COUNTER + 1
        codec.encode(WHEELS, WHEEL_SIGNALS)
    assert supervisor.receive(*codec.encode(WHEELS, WHEEL_SIGNALS), now_s=0.01) is None
    accepted = [supervisor.receive(*codec.encode(WHEELS, WHEEL_SIGNALS), now_s=0.012 + 0.002 * k) is not None
                for k in range(SYNC_FRAMES + 1)]
    assert accepted == [False] * (SYNC_FRAMES - 1) + [True, True]
    stats = supervisor.stats()["messages"][WHEELS]
    assert stats["wrong_sequence"] == 1 and stats["resync"] == SYNC_FRAMES - 1 and stats["lost_frames"] == 0


@pytest.mark.parametrize("reference", [False, True], ids=["fast", "reference"])
def test_burst_of_forged_right_crc_frames_does_not_lock_out_the_genuine_sender(reference):
    import numpy as np

    from hil.wire.e2e import SYNC_FRAMES

    genuine, forger = FrameCodec(DB), FrameCodec(DB)
    receiver = FrameCodec(DB, reference=reference)
    supervisor = ReceiveSupervisor(receiver)
    rng = np.random.default_rng(3)
    t = 0.0
    for _ in range(5):
        t += 0.002
        assert supervisor.receive(*genuine.encode(WHEELS, WHEEL_SIGNALS), now_s=t) is not None
    for _ in range(200):                                      # interleaved forged frames, right CRC, any counter
        t += 0.001
        supervisor.receive(*forger.encode(WHEELS, {"WheelSpeedFront": 10.0, "WheelSpeedRear": 10.0},
                                          counter=int(rng.integers(16))), now_s=t)
        if rng.random() < 0.5:
            supervisor.receive(*genuine.encode(WHEELS, WHEEL_SIGNALS), now_s=t)
    results = []
    for _ in range(SYNC_FRAMES + 3):                          # the burst is over: only the genuine sender
        t += 0.002
        results.append(supervisor.receive(*genuine.encode(WHEELS, WHEEL_SIGNALS), now_s=t) is not None)
    assert all(results[SYNC_FRAMES:])
    assert supervisor.latest(WHEELS) == WHEEL_SIGNALS


def test_repeated_counter_rejected():
    codec = FrameCodec(DB)
    supervisor = ReceiveSupervisor(codec)
    frame_id, data = codec.encode(WHEELS, WHEEL_SIGNALS)
    assert supervisor.receive(frame_id, data, 0.0) is not None
    assert supervisor.receive(frame_id, data, 0.001) is None
    stats = supervisor.stats()["messages"][WHEELS]
    assert stats["repeated"] == 1 and stats["received"] == 1
    assert supervisor.latest_frame(WHEELS).time_s == 0.0


def test_unknown_id_and_wrong_length_counted():
    codec = FrameCodec(DB)
    assert codec.decode(0x123, bytes(8), 0.0) is None
    frame_id, data = codec.encode(WHEELS, WHEEL_SIGNALS)
    assert codec.decode(frame_id, data[:7], 0.0) is None
    assert codec.stats()["unknown_ids"] == {"0x123": 1}
    assert codec.rx[WHEELS].malformed == 1


def test_staleness_boundary():
    codec = FrameCodec(DB)
    supervisor = ReceiveSupervisor(codec)                     # k = 3 by default
    timeout = 3 * cycle_time_s(DB, WHEELS)
    assert supervisor.timeout_s(WHEELS) == timeout
    assert supervisor.is_stale(WHEELS, 0.0)                   # nothing received yet
    supervisor.receive(*codec.encode(WHEELS, WHEEL_SIGNALS), now_s=0.0)
    assert not supervisor.is_stale(WHEELS, timeout - 1e-9)
    assert not supervisor.is_stale(WHEELS, timeout)           # exactly at the boundary: valid
    assert supervisor.all_valid([WHEELS], timeout)
    assert supervisor.is_stale(WHEELS, timeout + 1e-9)
    assert supervisor.is_stale(WHEELS, timeout + 1.0)         # still the same stale episode
    assert supervisor.stats()["messages"][WHEELS]["stale_events"] == 1


def test_stale_names_of_a_tuple_match_is_stale_per_message():
    """The ECU polls one tuple of inputs every tick (its lookups kept per tuple): the same answers and
    stale events as is_stale on a twin supervisor, across the boundary, a refresh and an unknown name."""
    names = (WHEELS, "REF_VehicleMotion")
    codecs = FrameCodec(DB), FrameCodec(DB)
    polled, single = (ReceiveSupervisor(codec, timeout_cycles=2) for codec in codecs)
    timeout = 2 * cycle_time_s(DB, WHEELS)
    for now_s, send in ((0.0, True), (timeout, False), (timeout + 1e-9, False), (0.5, True),
                        (0.5 + timeout, False), (1.0, False)):
        if send:
            for codec, supervisor in zip(codecs, (polled, single)):
                supervisor.receive(*codec.encode(WHEELS, WHEEL_SIGNALS), now_s=now_s)
        expected = tuple(name for name in names if single.is_stale(name, now_s))
        assert polled.stale_names(names, now_s) == expected
        assert polled.stale_names(list(names), now_s) == expected      # a list: looked up each call
    assert polled.stats()["messages"] == single.stats()["messages"]
    assert polled.stats()["messages"][WHEELS]["stale_events"] == 2
    with pytest.raises(HilError, match="NoSuchMessage"):
        polled.stale_names((WHEELS, "NoSuchMessage"), 0.0)


def test_all_valid_needs_every_message():
    codec = FrameCodec(DB)
    supervisor = ReceiveSupervisor(codec, timeout_cycles=2)
    supervisor.receive(*codec.encode(WHEELS, WHEEL_SIGNALS), now_s=0.0)
    names = [WHEELS, "REF_VehicleMotion"]
    assert not supervisor.all_valid(names, 0.001)
    assert supervisor.stale_names(names, 0.001) == ("REF_VehicleMotion",)


def test_clamp_saturates_and_counts():
    codec = FrameCodec(DB)
    with pytest.raises(HilError, match="BrakePedal"):
        codec.encode("DRV_Pedals", {"BrakePedal": 1.2, "AccelPedal": 0.0})
    _, data = codec.encode("DRV_Pedals", {"BrakePedal": 1.2, "AccelPedal": -0.1}, clamp=True)
    assert codec.decode(0x120, data, 0.0).signals == {"BrakePedal": 1.0, "AccelPedal": 0.0}
    assert codec.clamped == {"DRV_Pedals.BrakePedal": 1, "DRV_Pedals.AccelPedal": 1}


def test_encode_rejects_missing_extra_and_nan():
    codec = FrameCodec(DB)
    with pytest.raises(HilError, match="missing WheelSpeedRear"):
        codec.encode(WHEELS, {"WheelSpeedFront": 1.0})
    with pytest.raises(HilError, match="unexpected WSS_WheelSpeeds_Counter"):
        codec.encode(WHEELS, {**WHEEL_SIGNALS, "WSS_WheelSpeeds_Counter": 3})
    with pytest.raises(HilError, match="not a number"):
        codec.encode(WHEELS, {"WheelSpeedFront": float("nan"), "WheelSpeedRear": 0.0}, clamp=True)


def test_quantize_matches_wire_and_keeps_counter_state():
    codec = FrameCodec(DB)
    signals = {"VehicleSpeed": 12.34567, "VehicleAccel": -3.21049}
    assert codec.quantize("REF_VehicleMotion", signals) == pytest.approx(
        {"VehicleSpeed": 12.346, "VehicleAccel": -3.210}, abs=1e-12)
    frame_id, data = codec.encode("REF_VehicleMotion", signals)
    assert data[1] & 0x0F == 0                                 # quantize did not advance it
    assert dict(codec.decode(frame_id, data, 0.0).signals) == codec.quantize("REF_VehicleMotion", signals)


E2E_MESSAGES = sorted(m.name for m in DB.messages if FrameCodec(DB).e2e(m.name) is not None)


@st.composite
def in_range_signals(draw):
    name = draw(st.sampled_from(E2E_MESSAGES))
    message = DB.get_message_by_name(name)
    values = {}
    for signal_name in FrameCodec(DB).payload_signals(name):
        signal = message.get_signal_by_name(signal_name)
        if signal.scale == 1:
            values[signal_name] = draw(st.integers(int(signal.minimum), int(signal.maximum)))
        else:
            values[signal_name] = draw(st.floats(signal.minimum, signal.maximum,
                                                 allow_nan=False, allow_infinity=False))
    counter = draw(st.integers(0, 15))
    return name, values, counter


@settings(max_examples=300, deadline=None)
@given(in_range_signals())
def test_in_range_signals_round_trip_within_half_lsb(case):
    name, values, counter = case
    codec = FrameCodec(DB)
    frame_id, data = codec.encode(name, values, counter=counter)
    assert data[0] == crc8h2f(data[1:] + bytes([data_id(name)]))
    frame = codec.decode(frame_id, data, now_s=0.0)
    assert frame is not None and frame.counter == counter and frame.out_of_range == ()
    message = DB.get_message_by_name(name)
    for signal_name, value in values.items():
        half_lsb = message.get_signal_by_name(signal_name).scale / 2
        assert abs(frame.signals[signal_name] - value) <= half_lsb * (1 + 1e-9)


@pytest.mark.parametrize("reference", [False, True], ids=["fast", "reference"])
def test_both_codecs_report_range_errors_alike(reference):
    codec = FrameCodec(DB, reference=reference)
    with pytest.raises(HilError) as info:
        codec.encode("DRV_Pedals", {"BrakePedal": 1.0 + 2e-9, "AccelPedal": 0.0})
    assert str(info.value) == ('encode DRV_Pedals: Expected signal "BrakePedal" value smaller than or '
                               'equal to 1 in message "DRV_Pedals", but got 1.000000002.')
    # within cantools' tolerance (|scale| * 1e-6) the value is accepted and rounds to the maximum
    _, data = codec.encode("DRV_Pedals", {"BrakePedal": 1.0 + 9e-10, "AccelPedal": 0.0})
    assert codec.decode(0x120, data, 0.0).signals["BrakePedal"] == 1.0
    with pytest.raises(HilError, match="cannot convert float infinity to integer"):
        codec.encode("DRV_Pedals", {"BrakePedal": float("inf"), "AccelPedal": 0.0})
    with pytest.raises(HilError, match="counter 16 outside 0..15"):
        codec.encode("DRV_Pedals", {"BrakePedal": 0.0, "AccelPedal": 0.0}, counter=16)


def test_decode_accepts_bytearray_and_memoryview():
    codec = FrameCodec(DB)
    frame_id, data = codec.encode(WHEELS, WHEEL_SIGNALS)
    assert codec.decode(frame_id, bytearray(data), 0.0).signals == WHEEL_SIGNALS
    frame_id, data = codec.encode(WHEELS, WHEEL_SIGNALS)
    assert codec.decode(frame_id, memoryview(data), 0.0).signals == WHEEL_SIGNALS
