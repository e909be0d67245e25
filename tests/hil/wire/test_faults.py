"""The fault layer: the grammar and the TOML schedule (one-line errors naming the field), what each
frame fault does to a frame stream, seeding, and bit-for-bit reproducible faulted lockstep runs."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hil.errors import HilError
from hil.wire.codec import FrameCodec, ReceiveSupervisor
from hil.wire.dbc import default_dbc_path, load_dbc
from hil.wire.faults import FaultLayer
from hil.wire.faultspec import check_against_dbc, load_schedule, parse_fault
from hil.wire.signals import rig_messages
from rig_testkit import fresh_virtual_channel, run_cli

DB = load_dbc()
WHEELS = "WSS_WheelSpeeds"
WHEEL_ID = DB.get_message_by_name(WHEELS).frame_id


def _stream(n=200, period=0.002):
    codec = FrameCodec(DB)
    return [(k * period, codec.encode(WHEELS, {"WheelSpeedFront": 50.0 + k * 0.01, "WheelSpeedRear": 49.0}))
            for k in range(n)]


def _through(specs, seed=1, n=200):
    layer = FaultLayer(DB, tuple(parse_fault(s) for s in specs), seed)
    out = []
    for t, frame in _stream(n):
        out.extend(layer.transfer(t, [frame]))
    out.extend(layer.release(math.inf))
    return layer, out


def test_minimal_grammar_and_the_issue_examples():
    spec = parse_fault("delay:EBCM_MotorTorqueReq:5ms@0.5-1.0")
    assert (spec.kind, spec.target, spec.delay_s, spec.window) == ("delay", "EBCM_MotorTorqueReq", 0.005, (0.5, 1.0))
    spec = parse_fault("drop:*:0.1")
    assert (spec.kind, spec.target, spec.probability, spec.window) == ("drop", "*", 0.1, (0.0, math.inf))
    assert parse_fault("forge:WSS_WheelSpeeds:0.05,WheelSpeedFront=30").signals == (("WheelSpeedFront", 30.0),)
    assert parse_fault("babble:*:2000/s").rate_hz == 2000.0
    assert parse_fault("node:ecu:freeze=50ms@1").delay_s == pytest.approx(0.05)
    assert parse_fault("sensor:wheel_speed_front:offset=2.5@1-2").value == 2.5
    imu = parse_fault("sensor:imu_accel:noise=0.5@1-2")
    assert (imu.kind, imu.target, imu.mode, imu.value, imu.window) == ("sensor", "imu_accel", "noise", 0.5, (1.0, 2.0))


@pytest.mark.parametrize("text, field", [
    ("dorp:*:0.1", "kind"), ("drop:*:1.5", "probability"), ("drop:*", "spec"), ("delay:*:5", "delay"),
    ("drop:*:0.1@2-1", "window"), ("babble:*:fast", "rate"), ("stuck:*:1,counter=up", "counter"),
    ("corrupt:*:0.1,bit=2", "option bit"), ("sensor:tyre:stuck", "sensor"), ("node:plant:kill@1", "node action"),
    ("sensor:imu_accel:wobble", "sensor mode"), ("sensor:imu_accel:noise=-1", "sensor noise"),
    ("sensor:imu_accel:offset=x", "sensor offset"), ("sensor:imu_accel:stuck=2", "sensor stuck"),
])
def test_a_bad_spec_is_one_line_naming_the_field(text, field):
    with pytest.raises(HilError) as error:
        parse_fault(text)
    assert str(error.value).startswith(f"--fault {text!r}: {field}:") and "\n" not in str(error.value)


def test_an_accelerometer_fault_needs_the_estimating_ecu():
    """IMU_Accel is sent only with --estimation on: a fault on it in paper mode would do nothing, so it is refused
    in one line naming the sensor; the bad target's error lists imu_accel among the sensors."""
    from hil.run.config import RunConfig

    spec = parse_fault("sensor:imu_accel:offset=1@1.0")
    with pytest.raises(HilError) as error:
        RunConfig("emergency", faults=(spec,))
    assert str(error.value).startswith("--fault 'sensor:imu_accel:offset=1@1.0': sensor: imu_accel")
    assert "--estimation on" in str(error.value) and "\n" not in str(error.value)
    assert RunConfig("emergency", estimation=True, faults=(spec,)).faults == (spec,)
    with pytest.raises(HilError, match="imu_accel"):
        parse_fault("sensor:accelerometer:stuck")


def test_dbc_names_are_checked():
    with pytest.raises(HilError, match="message: 'WSS_Wheels' is not a message of the DBC"):
        check_against_dbc((parse_fault("drop:WSS_Wheels:0.1"),), DB)
    with pytest.raises(HilError, match="signal Speed: not a payload signal of WSS_WheelSpeeds"):
        check_against_dbc((parse_fault("forge:WSS_WheelSpeeds:0.1,Speed=3"),), DB)


def test_toml_schedule_equals_the_grammar(tmp_path):
    path = tmp_path / "faults.toml"
    path.write_text('seed = 9\n[[fault]]\nkind = "delay"\ntarget = "EBCM_MotorTorqueReq"\narg = "5ms"\n'
                    'options = { p = 0.5 }\nwindow = [0.5, 1.0]\n[[fault]]\nkind = "drop"\nmessage = "*"\narg = 0.1\n')
    specs, seed = load_schedule(path)
    assert seed == 9
    assert specs[0] == parse_fault("delay:EBCM_MotorTorqueReq:5ms,p=0.5@0.5-1.0")
    assert specs[1] == parse_fault("drop:*:0.1")
    path.write_text('[[fault]]\nkind = "drop"\narg = 2\n')
    with pytest.raises(HilError, match=r"fault\[0\]: probability: '2' is outside"):
        load_schedule(path)


def test_drop_duplicate_reorder_delay_counts_and_effects():
    layer, out = _through(["drop:*:0.25"])
    assert len(out) == 200 - layer.counts["drop:*"] and 30 < layer.counts["drop:*"] < 70
    layer, out = _through(["duplicate:WSS_WheelSpeeds:0.1"])
    assert len(out) == 200 + layer.counts["duplicate:WSS_WheelSpeeds"]
    layer, out = _through(["reorder:WSS_WheelSpeeds:1"])
    counters = [data[1] & 0x0F for _, data in out]
    assert sorted(counters) == sorted(data[1] & 0x0F for _, (_, data) in _stream())
    assert counters[:4] == [1, 0, 3, 2]
    layer, out = _through(["delay:*:5ms@0.1-0.2"])
    assert len(out) == 200 and layer.counts["delay:*"] == 50


def test_stuck_hold_is_rejected_as_repeated_and_advance_passes_e2e():
    for mode, accepted_min in (("hold", 0), ("advance", 150)):
        layer, out = _through([f"stuck:WSS_WheelSpeeds:1,counter={mode}@0.04"])
        supervisor = ReceiveSupervisor(FrameCodec(DB))
        accepted = [supervisor.receive(i, d, 0.002 * k) for k, (i, d) in enumerate(out)]
        ok = [frame for frame in accepted[21:] if frame is not None]
        assert len(ok) >= accepted_min
        if mode == "advance":   # the payload at the window's start, new counters, valid CRCs
            values = {frame.signals["WheelSpeedFront"] for frame in ok}
            assert len(values) == 1 and values.pop() == pytest.approx(50.2, abs=0.005)
        else:
            assert supervisor.codec.rx[WHEELS].repeated >= 170


def test_forge_carries_a_valid_crc_and_the_next_counter_corrupt_fails_the_crc():
    layer, out = _through(["forge:WSS_WheelSpeeds:0.2,WheelSpeedFront=30"])
    codec = FrameCodec(DB, reference=True)
    decoded = [codec.decode(i, d, 0.0) for i, d in out]
    forged = [frame for frame in decoded if frame is not None and frame.signals["WheelSpeedFront"] == 30.0]
    assert len(forged) == layer.counts["forge:WSS_WheelSpeeds"] > 20
    assert codec.rx[WHEELS].rejected_crc == 0
    layer, out = _through(["corrupt:*:1"])
    assert all(FrameCodec(DB).decode(i, d, 0.0) is None for i, d in out)   # any 1-bit flip fails CRC8H2F


def test_babble_rate_and_fuzz_ids():
    layer = FaultLayer(DB, (parse_fault("babble:*:2000/s"),), 3)
    frames = []
    for k in range(501):
        frames.extend(layer.babble(k * 0.002))
    assert len(frames) == 2000
    rig_ids = {m.frame_id for m in DB.messages}
    assert 800 < sum(i in rig_ids for i, _ in frames) < 1200 and {len(d) for _, d in frames} == set(range(9))


def test_same_seed_same_frames_other_seed_other_frames():
    specs = ["drop:*:0.1", "corrupt:*:0.05", "duplicate:*:0.05", "replay:*:0.05,lag=20ms"]
    _, a = _through(specs, seed=4)
    _, b = _through(specs, seed=4)
    _, c = _through(specs, seed=5)
    assert a == b and a != c


@pytest.mark.parametrize("dbc", [None, str(default_dbc_path().with_name("brake_hil_fd.dbc"))], ids=["classical", "fd"])
def test_faulted_lockstep_run_is_reproducible_bit_for_bit(tmp_path, dbc):
    rig = rig_messages(load_dbc(dbc))
    faults = ["--fault", "drop:*:0.1", "--fault", "babble:*:500/s",
              "--fault", f"delay:{rig.control_period_message}:5ms@0.5-1.0",
              "--fault", f"forge:{rig.message_of('WheelSpeedFront')}:0.05", "--fault-seed", "11",
              *(["--dbc", dbc] if dbc else [])]
    channel = fresh_virtual_channel()   # one-thread lockstep: the channel names the log's lines only
    first, trace1 = run_cli(["run", "emergency", "--bus", channel, *faults], tmp_path / "a")
    second, trace2 = run_cli(["run", "emergency", "--bus", channel, *faults], tmp_path / "b")
    for name, column in trace1.items():
        np.testing.assert_array_equal(trace2[name], column, err_msg=name)
    volatile = {"loop_wall_s", "versions"}
    assert {k: v for k, v in first.items() if k not in volatile} == {k: v for k, v in second.items() if k not in volatile}
    assert (tmp_path / "a" / "bus.log").read_bytes() == (tmp_path / "b" / "bus.log").read_bytes()
    assert first["faults"]["inserted"]["drop:*"] > 100 and first["faults"]["inserted"]["babble:*"] > 1000
    # the receivers counted what the layer did: the ECU saw the dropped sensor frames as lost
    lost = sum(entry.get("lost_frames", 0) for entry in first["faults"]["ecu_received"].values())
    assert lost > 0
    assert first["stopped"] and first["distance_ratio"] <= 1.10
