"""Worst-case bus load of the DBC schedule and `hil busload`."""
from __future__ import annotations

import pytest

from hil.wire.busload import compute_bus_load, worst_case_frame_bits
from hil.cli import main
from hil.wire.dbc import load_dbc
from hil.errors import HilError


def test_frame_bits_dlc8_hand_computed():
    # 8*8 data + 47 overhead + floor((34 + 64 - 1) / 4) = 64 + 47 + 24
    assert worst_case_frame_bits(8) == 135
    assert worst_case_frame_bits(0) == 55        # 47 + floor(33 / 4) = 47 + 8
    with pytest.raises(HilError):
        worst_case_frame_bits(9)


def test_default_schedule_at_most_40_percent():
    load = compute_bus_load(load_dbc())
    assert load.bitrate_bps == 1_000_000
    assert load.total_load_pct <= 40.0
    # 4 x 2 ms + 3 x 10 ms (IMU_Accel counted too, though it replaces REF_VehicleMotion's 2 ms frame
    # with --estimation on) + 5 x 20 ms + 1 x 100 ms frames of 135 bits
    assert load.total_bits_per_s == pytest.approx(135 * (4 * 500 + 3 * 100 + 5 * 50 + 10))
    assert set(load.event_messages) == {"RIG_Sync", "EBCM_SyncAck"}
    assert sum(r.load_pct for r in load.rows) == pytest.approx(load.total_load_pct)


def test_cli_prints_total(capsys):
    assert main(["busload"]) == 0
    out = capsys.readouterr().out
    assert "0x0A0  EBCM_MotorTorqueReq" in out
    assert "34.56" in out.splitlines()[-3]


def test_cli_missing_dbc_is_one_line_error(tmp_path, capsys):
    assert main(["busload", "--dbc", str(tmp_path / "nope.dbc")]) == 2
    assert capsys.readouterr().err.strip().endswith("nope.dbc: not found")


def test_fd_frame_bits_counted_by_hand():
    from hil.wire.busload import fd_frame_bits, fd_frame_time_s

    # 16 data bytes, CRC-17. Nominal rate: SOF 1 + ID 11 + RRS 1 + IDE 1 + FDF 1 + res 1 + BRS 1 = 17,
    # worst-case stuff bits in those 17: one after bit 5, then every 4 bits -> after 5, 9, 13, 17 = 4;
    # after the CRC: delimiter 1 + ACK slot 1 + ACK delimiter 1 + EOF 7 + intermission 3 = 13 -> 34 bits.
    # Data rate: ESI 1 + DLC 4 + data 128 = 133; dynamic stuff bits over SOF..data = 17 + 133 = 150 bits:
    # floor(149 / 4) = 37, less the 4 of the arbitration phase = 33; stuff count 4 + CRC 17 + fixed stuff
    # bits 6 (before the stuff count, then after every 4 of the 21 bits) -> 133 + 33 + 27 = 193 bits.
    assert fd_frame_bits(16) == (34, 193)
    assert fd_frame_time_s(16, 500_000, 2_000_000) == pytest.approx(34 / 500e3 + 193 / 2e6)   # 164.5 us
    # 20 bytes take CRC-21 and 7 fixed stuff bits: 5 + 160 + (floor(181 / 4) - 4 = 41) + 4 + 21 + 7
    assert fd_frame_bits(20) == (34, 238)
    # 8 bytes: 5 + 64 + (floor(85 / 4) - 4 = 17) + 4 + 17 + 6
    assert fd_frame_bits(8) == (34, 113)
    with pytest.raises(HilError, match="CAN FD data length"):
        fd_frame_bits(9)


def test_fd_profile_at_1_khz_at_most_40_percent(capsys):
    from hil.wire.dbc import default_dbc_path

    fd_dbc = default_dbc_path().with_name("brake_hil_fd.dbc")
    load = compute_bus_load(load_dbc(fd_dbc))
    assert (load.bitrate_bps, load.data_bitrate_bps) == (500_000, 2_000_000)
    # two 1 ms frames (16 and 20 bytes), accelerometer 12 B / 10 ms, pedals 12 B / 10 ms, pack status
    # 16 B / 20 ms, limits 12 B / 100 ms, status 8 B / 40 ms, SMC diagnostics 20 B / 40 ms: frame times [us]
    # from the hand count above
    us = {8: 34 * 2 + 113 / 2, 12: 34 * 2 + 153 / 2, 16: 34 * 2 + 193 / 2, 20: 34 * 2 + 238 / 2}
    expected = (us[16] / 1000 + us[20] / 1000 + us[12] / 10_000 + us[12] / 10_000 + us[16] / 20_000
                + us[12] / 100_000 + us[8] / 40_000 + us[20] / 40_000) * 100
    assert load.total_load_pct == pytest.approx(expected)
    assert load.total_load_pct <= 40.0
    assert set(load.event_messages) == {"RIG_Sync", "EBCM_SyncAck"}
    assert main(["busload", "--dbc", str(fd_dbc)]) == 0
    out = capsys.readouterr().out
    assert f"{load.total_load_pct:.2f}" in out and "data 2000000 bit/s" in out


def test_estimation_mode_counts_only_the_frames_that_mode_sends(capsys):
    """--estimation off: the paper's sensor set (REF_VehicleMotion, 2 ms; no IMU_Accel); on: IMU_Accel (10 ms)
    instead of the reference-speed frame. Each frame 135 bits worst case, as in the schedule above."""
    from hil.wire.busload import unsent_sensor_messages

    db = load_dbc()
    assert unsent_sensor_messages(db, False) == {"IMU_Accel"}
    assert unsent_sensor_messages(db, True) == {"REF_VehicleMotion"}
    every = compute_bus_load(db).total_bits_per_s
    paper = compute_bus_load(db, unsent_sensor_messages(db, False))
    estimating = compute_bus_load(db, unsent_sensor_messages(db, True))
    assert paper.total_bits_per_s == pytest.approx(every - 135 * 100)
    assert estimating.total_bits_per_s == pytest.approx(every - 135 * 500)
    assert paper.not_sent == ("IMU_Accel",) and "IMU_Accel" not in {row.name for row in paper.rows}
    assert main(["busload", "--estimation", "on"]) == 0
    out = capsys.readouterr().out
    assert "not sent in this mode (not counted): REF_VehicleMotion" in out and f"{estimating.total_load_pct:.2f}" in out
