"""The bus logger: its fast candump lines are python-can's own, and it checks the status frames."""
from __future__ import annotations

import io

import can
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.run.logger import BusLogger, candump_line
from hil.wire.codec import FrameCodec
from hil.wire.dbc import load_dbc


@settings(max_examples=300, deadline=None)
@given(time_s=st.floats(0.0, 1e5, allow_nan=False), arbitration_id=st.integers(0, 0x7FF),
       data=st.binary(min_size=0, max_size=8), channel=st.sampled_from(["brake-hil", "vcan0", "rig-test-3"]))
def test_candump_line_is_what_python_can_writes(time_s, arbitration_id, data, channel):
    buffer = io.StringIO()
    writer = can.CanutilsLogWriter(buffer, channel=channel)
    writer.on_message_received(can.Message(timestamp=time_s, arbitration_id=arbitration_id, data=data,
                                           is_extended_id=False, channel=channel))
    assert candump_line(time_s, channel, arbitration_id, data) == buffer.getvalue()


@settings(max_examples=200, deadline=None)
@given(time_s=st.floats(0.0, 1e5, allow_nan=False), arbitration_id=st.integers(0, 0x7FF),
       length=st.sampled_from([0, 1, 8, 12, 16, 20, 24, 32, 48, 64]), seed=st.binary(min_size=64, max_size=64),
       channel=st.sampled_from(["brake-hil", "vcan0"]))
def test_fd_candump_line_is_what_python_can_writes(time_s, arbitration_id, length, seed, channel):
    data = seed[:length]
    buffer = io.StringIO()
    writer = can.CanutilsLogWriter(buffer, channel=channel)
    writer.on_message_received(can.Message(timestamp=time_s, arbitration_id=arbitration_id, data=data,
                                           is_extended_id=False, channel=channel, is_fd=True, bitrate_switch=True))
    line = candump_line(time_s, channel, arbitration_id, data, fd=True)
    assert line == buffer.getvalue()
    assert "##1" in line


def test_log_frames_counts_stamps_and_checks_status_frames(tmp_path):
    db = load_dbc()
    codec = FrameCodec(db)
    logger = BusLogger(None, tmp_path / "bus.log", db, threaded=False, channel="brake-hil")
    status = codec.encode("EBCM_SlidingVariable", {"SlidingFront": 0.01, "SlidingRear": -0.02})
    bad = (status[0], bytes([status[1][0] ^ 0xFF]) + status[1][1:])
    logger.log_frames(0.0, [status], [bad])
    logger.log_frames(0.002, [(0x0C0, bytes(8))])
    logger.close()
    frames = list(can.LogReader(str(tmp_path / "bus.log")))
    assert [(f.timestamp, f.arbitration_id) for f in frames] == [(0.0, status[0]), (0.0, status[0]), (0.002, 0x0C0)]
    assert logger.count == 3 and logger.intervals[status[0]].count == 2 and logger.intervals[status[0]].last == 0.0
    rx = logger.codec.rx["EBCM_SlidingVariable"]
    assert (rx.received, rx.rejected_crc) == (1, 1)


def test_an_id_outside_the_dbc_is_counted_without_cycle_time_statistics():
    from hil.run.logger import FrameCount
    from hil.nodes.streamstats import IntervalStats

    db = load_dbc()
    logger = BusLogger(None, None, db, threaded=False)
    rig_id = db.get_message_by_name("WSS_WheelSpeeds").frame_id
    foreign = next(i for i in range(0x800) if i not in {m.frame_id for m in db.messages})
    for k in range(50):
        for arbitration_id in (rig_id, foreign):
            logger.on_message_received(can.Message(timestamp=1.0 + 0.002 * k, arbitration_id=arbitration_id,
                                                   data=bytes(8), is_extended_id=False))
    logger.log_frames(2.0, [(foreign, b"\x01")])
    assert logger.count == 101
    assert logger.frames_with_id(rig_id) == 50 and logger.frames_with_id(foreign) == 51
    assert isinstance(logger.intervals[rig_id], IntervalStats) and logger.intervals[rig_id].intervals.count == 49
    record = logger.intervals[foreign]
    assert isinstance(record, FrameCount) and (record.first, record.last) == (1.0, 2.0)
