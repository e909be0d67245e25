"""Worst-case bus load of the DBC schedule and `hil busload`."""
from __future__ import annotations

import pytest

from hil.wire.busload import compute_bus_load, worst_case_frame_bits
from hil.cli import main
from hil.wire.codec import load_dbc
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
