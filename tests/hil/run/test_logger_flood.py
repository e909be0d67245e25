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
from hil.wire.codec import load_dbc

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
