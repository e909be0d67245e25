"""FaultyBus: the fault layer as a python-can bus wrapper (here on `virtual`; the same on udp/vcan0)."""
from __future__ import annotations

import can

from hil.wire.codec import FrameCodec
from hil.wire.dbc import load_dbc
from hil.wire.faults import FaultLayer, FaultyBus
from hil.wire.faultspec import parse_fault

DB = load_dbc()
WHEELS = "WSS_WheelSpeeds"
SIGNALS = {"WheelSpeedFront": 50.0, "WheelSpeedRear": 49.0}


def _wrapped(open_buses, *specs):
    inner, peer = open_buses(2)
    return FaultyBus(inner, FaultLayer(DB, tuple(parse_fault(s) for s in specs), 1)), peer


def _message(codec):
    frame_id, data = codec.encode(WHEELS, SIGNALS)
    return can.Message(arbitration_id=frame_id, data=data, is_extended_id=False)


def test_sent_and_received_frames_pass_the_layer(open_buses):
    bus, peer = _wrapped(open_buses, "drop:WSS_WheelSpeeds:1@0-1", "duplicate:WSS_WheelSpeeds:1@1-2")
    codec = FrameCodec(DB)
    bus.send(_message(codec))                 # t = 0: dropped on the way out
    assert peer.recv(timeout=0.2) is None
    peer.send(_message(codec))                # and on the way in
    assert bus.recv(timeout=0.2) is None
    bus.now_s = 1.5                           # the owner's simulated time: now duplicated
    peer.send(_message(codec))
    first, second = bus.recv(timeout=0.2), bus.recv(timeout=0.2)
    assert first is not None and second is not None and bytes(first.data) == bytes(second.data)
    assert bus.layer.counts == {"drop:WSS_WheelSpeeds": 2, "duplicate:WSS_WheelSpeeds": 1}


def test_delayed_frames_go_out_when_due_and_babble_reaches_the_bus(open_buses):
    bus, peer = _wrapped(open_buses, "delay:WSS_WheelSpeeds:5ms", "babble:EBCM_MotorTorqueReq:1000/s")
    codec = FrameCodec(DB)
    bus.send(_message(codec))
    assert peer.recv(timeout=0.1) is None     # held
    bus.now_s = 0.010
    bus.recv(timeout=0.0)                     # any call of the owner lets due frames and babble out
    received = []
    while (message := peer.recv(timeout=0.2)) is not None:
        received.append(message.arbitration_id)
    torque_id = DB.get_message_by_name("EBCM_MotorTorqueReq").frame_id
    assert received.count(DB.get_message_by_name(WHEELS).frame_id) == 1
    assert received.count(torque_id) == 10    # 1000/s over 10 ms
