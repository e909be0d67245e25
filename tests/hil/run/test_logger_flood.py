"""The bus logger loses no frame at twice the rig's nominal traffic plus a 2000 frames/s flood
(udp_multicast inside a network namespace this test creates and deletes), and counts what the kernel
drops at its socket, so that its count plus its drops is exactly what was sent."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.netns

SCRIPT = r"""
import json, sys, time
import can
from hil.run.logger import BusLogger
from hil.wire.bus import open_bus, parse_bus_spec
from hil.wire.dbc import load_dbc

db = load_dbc()
spec = parse_bus_spec("udp_multicast")
log_bus, tx = open_bus(spec), open_bus(spec)
logger = BusLogger(log_bus, None, db, threaded=True)
# twice the DBC's nominal traffic: every periodic message at twice its rate, for one second, plus a
# 2000 frames/s flood of random IDs (the flood probe), all from this process
periodic = [(m.frame_id, m.length, m.cycle_time / 1000.0 / 2.0) for m in db.messages if m.cycle_time]
sent, started = 0, time.perf_counter()
next_at = {fid: 0.0 for fid, _, _ in periodic}
flood_next, step = 0.0, 0.0005
import random
rng = random.Random(5)
while (now := time.perf_counter() - started) < 1.0:
    for fid, length, period in periodic:
        while next_at[fid] <= now:
            tx.send(can.Message(arbitration_id=fid, data=bytes(length), is_extended_id=False))
            sent += 1
            next_at[fid] += period
    while flood_next <= now:
        tx.send(can.Message(arbitration_id=rng.randrange(0x800), data=rng.randbytes(rng.randrange(9)),
                            is_extended_id=False))
        sent += 1
        flood_next += step
    time.sleep(0.0002)
time.sleep(1.0)
logger.close()
print(json.dumps({"sent": sent, "logged": logger.count, "drops": logger.socket_drops,
                  "buffer": logger.receive_buffer_bytes}))
for bus in (log_bus, tx):
    bus.shutdown()
"""


def test_logger_count_equals_what_was_sent_under_flood(namespace):
    result = subprocess.run(["ip", "netns", "exec", namespace, sys.executable, "-c", SCRIPT],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout.strip().splitlines()[-1])
    assert figures["sent"] > 6000                     # ~5000 nominal x 2 + 2000 flood in 1 s
    assert figures["drops"] is not None               # the kernel's count is read (udp: /proc/net/udp)
    assert figures["logged"] + figures["drops"] == figures["sent"]
    assert figures["drops"] == 0, figures             # the 64 MB socket buffer absorbs the backlog


SAME_LOG = r"""
import json, random, sys, time
import can
import hil.run.logger as logging_
from hil.run.logger import BusLogger
from hil.wire.bus import open_bus, parse_bus_spec
from hil.wire.dbc import load_dbc

db = load_dbc(sys.argv[2])
spec = parse_bus_spec("udp_multicast")
fd = any(m.is_fd for m in db.messages)
fast_bus, plain_bus, tx = open_bus(spec, fd=fd), open_bus(spec, fd=fd), open_bus(spec, fd=True)
rotate = int(sys.argv[3])
fast = BusLogger(fast_bus, __import__("pathlib").Path(sys.argv[1]) / "fast" / "bus.log", db, threaded=True,
                 rotate_bytes=rotate)
start = logging_.UdpLogReader.start
logging_.UdpLogReader.start = classmethod(lambda cls, logger, bus: None)      # python-can's Notifier
plain = BusLogger(plain_bus, __import__("pathlib").Path(sys.argv[1]) / "plain" / "bus.log", db, threaded=True,
                  rotate_bytes=rotate)
logging_.UdpLogReader.start = start
rng = random.Random(3)
ids = [m.frame_id for m in db.messages]
for k in range(3000):
    kind = rng.random()
    frame_id = rng.choice(ids) if rng.random() < 0.5 else rng.randrange(0x800)
    # (rotated: no FD frame on the classical bus: python-can's recv(timeout=0) returns None at one, which ends
    # the Notifier logger's drain at its close early, and that path is what the reader is compared with)
    is_fd = kind < 0.2 and not rotate
    data = rng.randbytes(rng.choice((0, 8, 12, 64)) if is_fd else rng.randrange(9))
    message = can.Message(arbitration_id=frame_id if kind < 0.9 else rng.randrange(1 << 29), data=data,
                          is_extended_id=kind >= 0.9, is_fd=is_fd, bitrate_switch=is_fd and kind < 0.15,
                          error_state_indicator=is_fd and kind < 0.02)
    if 0.85 <= kind < 0.87:
        message = can.Message(arbitration_id=frame_id, is_remote_frame=True, is_extended_id=False, dlc=2)
    tx.send(message)
    if k % 200 == 0:
        time.sleep(0.01)
time.sleep(0.5)
fast.close(); plain.close()
out = {}
for name, logger in (("fast", fast), ("plain", plain)):
    out[name] = {"count": logger.count, "per_id": {str(i): s.count for i, s in sorted(logger.intervals.items())},
                 "rx": logger.codec.stats()["rx"], "reader": logger.reader is not None, "pieces": logger.pieces()}
print(json.dumps(out))
for bus in (fast_bus, plain_bus, tx):
    bus.shutdown()
"""


@pytest.mark.parametrize("profile, rotate", [("classical", 0), ("fd", 0), ("classical", 20_000)],
                         ids=["classical", "fd", "rotated"])
def test_the_logger_s_udp_reader_writes_the_log_python_can_s_notifier_writes(namespace, tmp_path, profile, rotate):
    for name in ("fast", "plain"):
        (tmp_path / name).mkdir()
    result = subprocess.run(["ip", "netns", "exec", namespace, sys.executable, "-c", SAME_LOG, str(tmp_path), profile,
                             str(rotate)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout.strip().splitlines()[-1])
    fast, plain = figures["fast"], figures["plain"]
    assert fast["reader"] is True and plain["reader"] is False
    assert fast["count"] == plain["count"] > 2000
    assert fast["per_id"] == plain["per_id"] and fast["rx"] == plain["rx"]
    # every line equal but its kernel receive timestamp (each socket has its own)
    assert len(fast["pieces"]) == len(plain["pieces"]) == (1 if not rotate else len(plain["pieces"]))
    if rotate:
        assert len(plain["pieces"]) > 3
    strip = lambda path: [line.split(") ", 1)[1] for line in path.read_text().splitlines()]   # noqa: E731
    for fast_piece, plain_piece in zip(fast["pieces"], plain["pieces"]):
        assert strip(tmp_path / "fast" / fast_piece) == strip(tmp_path / "plain" / plain_piece)
    fast_lines = [line for piece in fast["pieces"] for line in strip(tmp_path / "fast" / piece)]
    assert len(fast_lines) == fast["count"]
    assert any("##1" in line for line in fast_lines) == (profile == "fd")
    assert any(line.split()[1].split("#")[0].__len__() == 8 for line in fast_lines)     # extended IDs logged too
