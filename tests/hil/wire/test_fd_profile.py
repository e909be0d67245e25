"""The CAN FD profile (dbc/brake_hil_fd.dbc): FD frames, 1 ms from the DBC, the rig's messages found by their
signals, E2E over the authentic PDU, and the same loop as `hil sim --quantize` bit for bit on a virtual bus."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from cantools.autosar.end_to_end import check_profile2_crc
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.params import load_controller
from hil.cli import main
from hil.run.runlog import read_trace
from hil.wire.busload import FD_LENGTHS
from hil.wire.codec import FrameCodec
from hil.wire.dbc import default_dbc_path, load_dbc
from hil.wire.e2e import e2e_layout
from hil.wire.secoc import SecOC, SecocKey, secoc_profile
from hil.wire.signals import control_period_from_dbc, rig_messages

FD_DBC = Path(default_dbc_path()).with_name("brake_hil_fd.dbc")
DB = load_dbc(FD_DBC)
KEY = SecocKey(bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c"))


def test_every_frame_is_fd_with_bit_rate_switching_and_a_legal_length():
    attributes = DB.dbc.attributes
    assert int(attributes["Baudrate"].value) == 500_000
    assert int(attributes["BaudrateCANFD"].value) == 2_000_000
    for message in DB.messages:
        assert message.is_fd, message.name
        assert message.length in FD_LENGTHS, message.name
        message_attributes = message.dbc.attributes
        assert int(message_attributes["CANFD_BRS"].value) == 1, message.name
        # Vector's VFrameFormat: choice 14 = StandardCAN_FD
        assert int(message_attributes["VFrameFormat"].value) == 14, message.name


def test_one_fast_sensor_frame_and_one_fast_command_frame_at_1_ms():
    rig = rig_messages(DB)
    assert control_period_from_dbc(DB) == 0.001
    fast = [name for name in rig.sensor if DB.get_message_by_name(name).cycle_time == 1]
    assert fast == ["SNS_ChassisFast"]
    assert list(rig.command) == ["EBCM_BrakeCmd"]
    assert DB.get_message_by_name("EBCM_BrakeCmd").cycle_time == 1
    assert (rig.sync, rig.sync_ack, rig.mode_message) == ("RIG_Sync", "EBCM_SyncAck", "EBCM_Status")
    # the slower inputs keep their classical cycle times; the two inspection-only status frames take 40 ms
    # (classical 20 ms), which makes room for the 10 ms accelerometer in the 40 % bus budget
    classical = load_dbc()
    for name in ("DRV_Pedals", "BMS_PackStatus", "BMS_Limits", "IMU_Accel"):
        assert DB.get_message_by_name(name).cycle_time == classical.get_message_by_name(name).cycle_time
    assert [DB.get_message_by_name(name).cycle_time for name in rig.status] == [40, 40]


def test_command_torque_ranges_equal_the_classical_profiles():
    classical = load_dbc()
    for message in rig_messages(DB).command:
        for signal in DB.get_message_by_name(message).signals:
            if signal.name.endswith("TorqueReqFront") or signal.name.endswith("TorqueReqRear"):
                twin = next(s for m in classical.messages for s in m.signals if s.name == signal.name)
                assert (signal.minimum, signal.maximum, signal.scale) == (twin.minimum, twin.maximum, twin.scale)


def test_estimation_reads_the_accelerometer_and_not_the_reference_speed_of_the_fast_frame():
    rig = rig_messages(DB)
    rig.check_estimation("fd")
    assert list(rig.imu) == ["IMU_Accel"] and rig.reference == ()
    sensors = rig.sensors(True)
    assert "IMU_Accel" in sensors and "SNS_ChassisFast" in sensors
    read = {signal for mapping in sensors.values() for signal in mapping}
    assert not read & {"VehicleSpeed", "VehicleAccel"}
    assert {"WheelSpeedFront", "MotorSpeedRear", "LongAccel"} <= read
    assert "VehicleSpeed" in rig.sensor["SNS_ChassisFast"]       # the paper's runs still read it


def test_fd_estimation_runs_with_authenticated_accelerometer_frames(tmp_path):
    """--estimation on with the FD DBC: IMU_Accel every 10 ms, SecOC-accepted; the ECU's speed is its estimate,
    and a fast frame whose reference speed is wrong does not change what the ECU computes."""
    from hil.nodes.tick import run_ticks
    from hil.run.config import RunConfig
    from hil.run.sim import build_cores

    key_file = tmp_path / "key.txt"
    key_file.write_text(KEY.hex())
    setup = RunConfig("emergency", dbc_file=str(FD_DBC), quantize=True, estimation=True,
                      key_file=str(key_file)).load()
    traces = []
    for falsify in (False, True):
        plant, ecu = build_cores(setup, exact=False)
        if falsify:   # the plant reports a reference speed 10 m/s too high: the estimating ECU must not care
            encode = plant.codec.encode

            def wrong_reference(name, signals, **kwargs):
                if "VehicleSpeed" in signals:
                    signals = {**signals, "VehicleSpeed": signals["VehicleSpeed"] + 10.0}
                return encode(name, signals, **kwargs)
            plant.codec.encode = wrong_reference
        traces.append(run_ticks(plant, ecu))
        received = ecu.codec.rx["IMU_Accel"].received
        assert received >= len(traces[-1]["time_s"]) // 10 - 1
        assert ecu.codec.secoc.stats()["messages"]["IMU_Accel"]["accepted"] == received
    honest, falsified = traces
    assert np.nanmax(np.abs(honest["speed_est_mps"] - honest["speed_mps"])) < 0.01 * honest["speed_mps"][0]
    for name in ("speed_est_mps", "torque_net_front_nm", "torque_net_rear_nm", "slip_ref_front"):
        np.testing.assert_array_equal(falsified[name], honest[name], err_msg=name)


def test_the_speed_floor_follows_the_period_of_the_dbc():
    classical = load_controller(control_period_from_dbc(load_dbc()), "dry")
    fd = load_controller(control_period_from_dbc(DB), "dry")
    smc = fd.smc
    assert fd.gain_speed_floor_mps == pytest.approx(smc.eta_mps2 * 0.001 / (smc.max_gain_per_tick * smc.boundary_layer))
    assert fd.gain_speed_floor_mps == pytest.approx(classical.gain_speed_floor_mps / 2)


def test_sync_is_e2e_protected_and_every_rig_frame_but_the_diagnostics_is_authenticated():
    assert e2e_layout(DB.get_message_by_name("RIG_Sync")) is not None
    profile = secoc_profile(DB)
    assert set(profile.messages) == {m.name for m in DB.messages} - {"EBCM_Status", "EBCM_SmcDiag"}
    assert profile.window == 1000 and profile.freshness_value_bits == 64


def _values(message, draw):
    codec = FrameCodec(DB)
    values = {}
    for name in codec.payload_signals(message.name):
        signal = message.get_signal_by_name(name)
        values[name] = draw(st.floats(signal.minimum, signal.maximum, allow_nan=False))
    return values


@settings(max_examples=150, deadline=None)
@given(data=st.data(), index=st.integers(0, len(DB.messages) - 1), keyed=st.booleans())
def test_fast_codec_equals_cantools_on_fd_frames(data, index, keyed):
    """Bytes and decisions of the generated codec are cantools', with and without SecOC."""
    message = DB.messages[index]
    values = _values(message, data.draw)
    fast, reference = FrameCodec(DB), FrameCodec(DB, reference=True)
    receivers = FrameCodec(DB), FrameCodec(DB, reference=True)
    for codec in (fast, reference, *receivers):
        codec.attach_secoc(SecOC(secoc_profile(DB), KEY if keyed else None))
    frame_id, data_fast = fast.encode(message.name, values, clamp=True)
    assert reference.encode(message.name, values, clamp=True) == (frame_id, data_fast)
    layout = e2e_layout(message)
    # E2E Profile 2 over the authentic PDU only (cantools' own check), the SecOC trailer after it
    assert check_profile2_crc(data_fast[:layout.length or message.length], layout.data_id)
    decoded = [receiver.decode(frame_id, data_fast, 0.0) for receiver in receivers]
    assert decoded[0] is not None and decoded[1] is not None
    assert dict(decoded[0].signals) == dict(decoded[1].signals)
    flipped = bytes([data_fast[0] ^ 0x01]) + data_fast[1:]
    assert [receiver.decode(frame_id, flipped, 0.0) for receiver in receivers] == [None, None]


def test_fd_lockstep_on_virtual_equals_sim_quantize_bit_for_bit(tmp_path):
    """Both profiles pass this: the FD loop on a virtual bus (authenticated) is hil sim --quantize exactly."""
    key_file = tmp_path / "key.txt"
    key_file.write_text(KEY.hex() + "\n")
    common = ["emergency", "--dbc", str(FD_DBC), "--no-report", "--quiet", "--key", str(key_file)]
    assert main(["sim", *common, "--quantize", "--out", str(tmp_path / "sim")]) == 0
    assert main(["run", *common, "--bus", "virtual", "--clock", "lockstep", "--out", str(tmp_path / "ls")]) == 0
    expected, got = read_trace(tmp_path / "sim" / "trace.csv"), read_trace(tmp_path / "ls" / "trace.csv")
    assert len(expected["time_s"]) > 2000 and np.diff(expected["time_s"][:3]).tolist() == pytest.approx([0.001] * 2)
    for name, column in expected.items():
        np.testing.assert_array_equal(got[name], column, err_msg=name)
    lines = (tmp_path / "ls" / "bus.log").read_text().splitlines()
    assert lines and all("##1" in line for line in lines)    # every frame on the wire is FD with BRS


def test_dbc_takes_the_profile_names(tmp_path, monkeypatch, capsys):
    from hil.run.config import RunConfig
    from hil.wire.dbc import dbc_path, resolve_dbc

    monkeypatch.chdir(tmp_path)
    assert dbc_path(load_dbc("fd")) == FD_DBC and dbc_path(load_dbc("classical")) == default_dbc_path()
    assert main(["busload", "--dbc", "fd"]) == 0 and "39.79" in capsys.readouterr().out
    assert main(["sim", "emergency", "--dbc", "fd", "--quantize", "--no-report", "--quiet",
                 "--out", str(tmp_path / "run")]) == 0
    assert np.diff(read_trace(tmp_path / "run" / "trace.csv")["time_s"][:2]).tolist() == pytest.approx([0.001])
    assert RunConfig("emergency", dbc_file=str(resolve_dbc("fd"))).dbc_file == str(FD_DBC)
    (tmp_path / "fd").write_text(default_dbc_path().read_text())   # a file of that name in the folder wins
    assert resolve_dbc("fd") == "fd" and load_dbc("fd").get_message_by_name("EBCM_MotorTorqueReq")
