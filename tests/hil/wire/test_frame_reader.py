"""The nodes' acceptance filter and their udp_multicast reader (hil.wire.bus.FrameReader) against python-can.

The reader must return exactly what python-can's udp_multicast ``recv`` followed by the node's filter returns
(``accepted_frames``), for genuine frames, fuzzed ones (random IDs and DLCs), extended, remote, error and FD
frames, and never raise on a datagram that is no frame.
"""
from __future__ import annotations

import json
import os
import random
import subprocess
import sys

import can
import pytest
from can.interfaces.udp_multicast.utils import pack_message, unpack_message

from hil.wire.bus import FrameReader, accepted_frames, udp_data_frame


class _Socket:
    def __init__(self, datagrams):
        self.datagrams = list(datagrams)

    def recv(self, size, flags=0):
        if not self.datagrams:
            raise BlockingIOError
        return self.datagrams.pop(0)


def _python_can(datagrams, wanted, fd):
    """What a node got before: python-can's unpack (recv drops FD frames on a classical bus), then its filter."""
    messages = []
    for datagram in datagrams:
        message = unpack_message(datagram, replace={"timestamp": 1.0}, check=True)
        if message.is_fd and not fd:
            continue
        messages.append(message)
    return accepted_frames(messages, wanted)


def _random_messages(rng, count, ids):
    messages = []
    for _ in range(count):
        fd = rng.random() < 0.2
        extended = rng.random() < 0.1
        arbitration_id = rng.choice(ids) if rng.random() < 0.5 else rng.randrange(0x20000000 if extended else 0x800)
        length = rng.choice((0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64) if fd else range(9))
        kind = rng.random()
        messages.append(can.Message(arbitration_id=arbitration_id, is_extended_id=extended, is_fd=fd,
                                    bitrate_switch=fd and rng.random() < 0.5, is_remote_frame=kind < 0.05 and not fd,
                                    is_error_frame=0.05 <= kind < 0.1,
                                    data=None if kind < 0.05 and not fd else bytes(rng.randrange(256) for _ in range(length)),
                                    error_state_indicator=fd and rng.random() < 0.05,
                                    channel=rng.choice((None,) * 8 + ("vcan0", 3)),
                                    dlc=length, timestamp=rng.random() * 1e9))
    return messages


def test_the_fixed_layout_read_gives_what_msgpack_gives_or_steps_aside():
    rng = random.Random(11)
    read = 0
    for message in _random_messages(rng, 5000, [0x7F, 0x80, 0xFF, 0x100, 0x7FF]):
        datagram = pack_message(message)
        unpacked = unpack_message(datagram, check=True)
        plain = (not (unpacked.is_extended_id or unpacked.is_remote_frame or unpacked.is_error_frame)
                 and unpacked.channel is None and not unpacked.error_state_indicator
                 and unpacked.bitrate_switch == unpacked.is_fd)
        got = udp_data_frame(datagram)
        if plain:
            assert got == (unpacked.arbitration_id, bytes(unpacked.data), unpacked.is_fd)
            read += 1
        else:
            assert got is None
        for cut in (1, 5, len(datagram) // 2):            # a datagram cut short is never read as a frame
            assert udp_data_frame(datagram[:-cut]) is None
        assert udp_data_frame(datagram + b"\x00") is None
    assert read > 2000


@pytest.mark.parametrize("fd", [False, True], ids=["classical-bus", "fd-bus"])
@pytest.mark.parametrize("wanted", [frozenset({0x0C0, 0x0C1, 0x120, 0x7F0}), frozenset({0x7F, 0x80, 0xFF, 0x100}),
                                    None], ids=["rig-ids", "encoding-edges", "all"])
def test_the_reader_returns_what_python_can_and_the_filter_return(fd, wanted):
    rng = random.Random(7)
    ids = sorted(wanted or {0x0C0, 0x7F0})
    datagrams = [pack_message(message) for message in _random_messages(rng, 3000, ids)]
    expected = _python_can(datagrams, wanted, fd)
    got = FrameReader.for_socket(_Socket(datagrams).recv, wanted, fd=fd).drain()
    assert got == expected
    assert sum(1 for _ in expected) > 100      # the comparison covered accepted frames, not only rejections
    assert all(data.__class__ is bytes for _, data in got)


def test_the_acceptance_filter_passes_standard_data_frames_of_consumed_ids_only():
    wanted = frozenset({0x0C0})
    messages = [can.Message(arbitration_id=0x0C0, data=b"\x01\x02", is_extended_id=False),
                can.Message(arbitration_id=0x0C0, data=b"\x03", is_extended_id=True),        # extended: another ID
                can.Message(arbitration_id=0x0C0, is_remote_frame=True, is_extended_id=False),
                can.Message(arbitration_id=0x0C0, data=b"\x04", is_error_frame=True, is_extended_id=False),
                can.Message(arbitration_id=0x0C1, data=b"\x05", is_extended_id=False)]
    assert accepted_frames(messages, wanted) == [(0x0C0, b"\x01\x02")]
    assert accepted_frames(messages, None) == [(0x0C0, b"\x01\x02"), (0x0C1, b"\x05")]


def test_a_datagram_that_is_no_frame_is_counted_not_raised():
    genuine = pack_message(can.Message(arbitration_id=0x0C0, data=b"\x01" * 8, is_extended_id=False))
    rubbish = [b"", b"\x00", b"\x8b\xa9timestamp\xcb" + bytes(8) + b"\xaearbitration_id\x0c",   # cut short
               genuine[:-3], b"\x93\x01\x02\x03", os.urandom(64),
               genuine.replace(b"\xa4data", b"\xa4datx")]                                          # no data field
    reader = FrameReader.for_socket(_Socket([*rubbish, genuine]).recv, frozenset({0x0C0}))
    assert reader.drain() == [(0x0C0, b"\x01" * 8)]
    assert 1 <= reader.undecodable <= len(rubbish)


def test_a_foreign_id_is_dropped_before_it_is_unpacked():
    # a datagram of a foreign ID whose body is not even msgpack: dropped at the ID, never unpacked or counted
    foreign = pack_message(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
    broken = foreign[:36] + b"\xc1" * 40     # 0xc1 is "never used" in msgpack
    reader = FrameReader.for_socket(_Socket([broken]).recv, frozenset({0x0C0}))
    assert reader.drain() == [] and reader.undecodable == 0


_ON_THE_BUS = r"""
import json, sys
import can
from hil.wire.bus import FrameReader, accepted_frames, drain, open_bus, parse_bus_spec
spec = parse_bus_spec("udp_multicast")
fd = sys.argv[1] == "fd"
reader_bus, plain_bus = (open_bus(spec, fd=fd) for _ in range(2))
sender = open_bus(spec, fd=True)   # a classical bus drops its FD frame
wanted = frozenset({0x0C0, 0x7F0})
frames = [(0x0C0, bytes(range(8)), False), (0x123, b"\x01", False), (0x7F0, b"\x02" * 8, False),
          (0x0C0, b"\x03", True), (0x0C0, b"\x04" * 12, False)]
for arbitration_id, data, extended in frames:
    sender.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=extended, is_fd=len(data) > 8))
import time; time.sleep(0.3)
reader = FrameReader(reader_bus, wanted)
print(json.dumps({"fast": reader._recv is not None, "reader": [[i, d.hex()] for i, d in reader.drain()],
                  "python_can": [[i, d.hex()] for i, d in accepted_frames(drain(plain_bus), wanted)]}))
for bus in (reader_bus, plain_bus, sender):
    bus.shutdown()
"""


@pytest.mark.netns
@pytest.mark.parametrize("profile", ["classical", "fd"])
def test_on_udp_multicast_the_reader_reads_the_socket_and_agrees_with_python_can(namespace, profile):
    done = subprocess.run(["ip", "netns", "exec", namespace, sys.executable, "-c", _ON_THE_BUS, profile],
                          capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["fast"] is True
    assert result["reader"] == result["python_can"]
    expected = [[0x0C0, bytes(range(8)).hex()], [0x7F0, "02" * 8]] + ([[0x0C0, "04" * 12]] if profile == "fd" else [])
    assert result["reader"] == expected


def test_on_any_other_bus_the_reader_drains_it_and_applies_the_filter():
    channel = f"frame-reader-{random.random()}"
    receiver, sender = (can.Bus(interface="virtual", channel=channel) for _ in range(2))
    try:
        reader = FrameReader(receiver, frozenset({0x0C0}))
        assert reader._recv is None           # no socket: python-can's recv, then accepted_frames
        for message in (can.Message(arbitration_id=0x0C0, data=b"\x01", is_extended_id=False),
                        can.Message(arbitration_id=0x0C0, data=b"\x02", is_extended_id=True),
                        can.Message(arbitration_id=0x0C1, data=b"\x03", is_extended_id=False),
                        can.Message(arbitration_id=0x0C0, data=b"\x04", is_extended_id=False)):
            sender.send(message)
        assert reader.drain() == [(0x0C0, b"\x01"), (0x0C0, b"\x04")]
        assert reader.drain() == []
    finally:
        receiver.shutdown()
        sender.shutdown()


def test_a_bit_flip_anywhere_in_a_datagram_reads_as_python_can_reads_it_or_not_at_all():
    wanted = frozenset({0x0C0, 0x7F0})
    for message in (can.Message(arbitration_id=0x0C0, data=bytes(range(8)), is_extended_id=False, timestamp=12.5),
                    can.Message(arbitration_id=0x7F0, data=bytes(range(16)), is_fd=True, bitrate_switch=True,
                                is_extended_id=False)):
        datagram = pack_message(message)
        for position in range(len(datagram)):
            for bit in range(8):
                flipped = bytearray(datagram)
                flipped[position] ^= 1 << bit
                flipped = bytes(flipped)
                got = udp_data_frame(flipped)
                try:     # as python-can's recv does it: the receive time replaces the sender's timestamp
                    unpacked = unpack_message(flipped, replace={"timestamp": 1.0}, check=True)
                except Exception:   # noqa: BLE001 - python-can's recv raises: no frame
                    unpacked = None
                if got is not None:     # read at the fixed positions: exactly what python-can reads
                    assert unpacked is not None and not unpacked.is_extended_id and unpacked.channel is None
                    assert got == (unpacked.arbitration_id, bytes(unpacked.data), unpacked.is_fd)
                reader = FrameReader.for_socket(_Socket([flipped]).recv, wanted, fd=True)
                expected = [] if unpacked is None else accepted_frames([unpacked], wanted)
                assert reader.drain() == expected, (position, bit)
