"""A third node that fuzzes the bus: random IDs (half of them the rig's own), random DLC, random payloads, at a
rate, until SIGTERM; prints the number of frames it sent. Used by benchmarks/bench_fuzz.py.

    python benchmarks/fuzzer.py --bus udp_multicast --rate 40000 [--seed 1]
"""
from __future__ import annotations

import argparse
import random
import signal
import sys
import time

import can

from hil.wire.bus import open_bus, parse_bus_spec
from hil.wire.dbc import load_dbc


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bus", default="udp_multicast")
    parser.add_argument("--rate", type=float, default=40000.0, help="frames per second of wall time")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    rig_ids = [message.frame_id for message in load_dbc().messages]
    bus = open_bus(parse_bus_spec(args.bus))
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    sent = 0
    started = time.monotonic()
    try:
        while not stopping:
            due = int((time.monotonic() - started) * args.rate)
            if sent >= due:
                time.sleep(0.0005)
                continue
            for _ in range(min(due - sent, 200)):
                arbitration_id = rng.choice(rig_ids) if rng.random() < 0.5 else rng.randrange(0x800)
                data = rng.randbytes(rng.randrange(9))   # DLC 0..8, random bytes (one call: less CPU per frame)
                try:
                    bus.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False, check=False))
                except can.CanError:
                    continue
                sent += 1
    except KeyboardInterrupt:
        pass
    finally:
        bus.shutdown()
        print(sent, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
