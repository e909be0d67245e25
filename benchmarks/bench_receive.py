"""Benchmark: the receive path's cost per frame, by node and stage, for genuine and fuzzed frames.

Nodes: the ECU (consumes the sensor frames and RIG_Sync), the plant (the command frames and
EBCM_SyncAck) and the bus logger (every frame). Stages of one frame on udp_multicast:

* ``bus``: python-can's ``UdpMulticastBus.recv`` after the socket read (msgpack unpack, the
  ``can.Message`` built with ``check=True``, python-can's filter test), as the nodes' drain loop
  calls it; the datagrams come from a stand-in socket, so the two system calls per frame (select,
  recvmsg) are not counted. ``fast bus``: the nodes' reader of the same datagrams
  (:class:`hil.wire.bus.FrameReader`), which returns only the ``(id, bytes)`` frames the node consumes.
* ``filter``: the node's acceptance filter (``Node.frames_of``: the IDs it consumes, data frames); before
  the reader, a node's bus read was ``bus`` + ``filter``.
* ``decode`` (ECU): the codec's ``decode`` alone (length, SecOC if keyed, E2E CRC and counter, scaling).
* ``receive``: the node's core (ECU: ``EcuCore.compute``'s receive loop: codec decode, i.e. length,
  SecOC if keyed, E2E CRC and counter, scaling, then the supervisor's range and plausibility checks;
  plant: ``PlantCore.receive``).
* logger ``log``: ``BusLogger.on_message_received`` (candump line into a temporary file, per-ID
  counts and cycle times, the status frames held for the batch check): before, the logger's cost was
  ``bus`` + ``log``; ``fast log``: its udp_multicast thread's work on the same datagrams
  (:class:`hil.run.logger.UdpLogReader`, the socket read included), the logger's cost now.
  The loggers are primed with one frame of every standard ID first (their per-ID records exist).

Frame classes (per node, "own" = an ID that node consumes): ``genuine`` (the frames of one ``hil sim
--quantize`` emergency loop, in order), ``foreign`` (an ID the node does not consume, random DLC and
payload), ``own, bad DLC``, ``own, bad CRC`` (the DBC length, a random payload), ``own, CRC ok`` (a random
payload with a valid E2E CRC: what 1 in 256 random frames is), and ``fuzz mix`` (benchmarks/fuzzer.py's
distribution: half the rig's IDs, DLC 0..8).

Two measures: wall time per frame [us], best of ``--repeats`` (on a loaded machine "under load"), and
with ``--instructions`` the executed instructions per frame under valgrind's callgrind (independent of
the load; each item's work runs inside one ``functools.reduce`` call, whose cost callgrind dumps alone).
Prints figures; asserts nothing.

Run: python benchmarks/bench_receive.py [--dbc fd|classical] [--frames 2000] [--repeats 7] [--instructions]
"""
from __future__ import annotations

import argparse
import functools
import gc
import os
import random
import struct
import subprocess
import threading
import sys
import tempfile
import time
from pathlib import Path

CLASSES = ("genuine", "foreign", "own, bad DLC", "own, bad CRC", "own, CRC ok", "fuzz mix")


class _Datagrams:
    """A stand-in for the udp_multicast socket: hands out prepared datagrams, then would block."""

    def __init__(self, datagrams):
        self.datagrams = datagrams
        self.position = 0

    def rewind(self):
        self.position = 0

    # the python-can side (GeneralPurposeUdpMulticastBus.recv's result)
    def recv(self, timeout=None):
        if self.position >= len(self.datagrams):
            return None
        self.position += 1
        return self.datagrams[self.position - 1], None, 0.0

    # the socket side (FrameReader: recv(bufsize, MSG_DONTWAIT))
    def recv_socket(self, size, flags=0):
        if self.position >= len(self.datagrams):
            raise BlockingIOError
        self.position += 1
        return self.datagrams[self.position - 1]

    # the logger's side (UdpLogReader: recvmsg with the kernel's SO_TIMESTAMPNS stamp)
    def recvmsg(self, size, ancillary, flags=0):
        datagram = self.recv_socket(size, flags)
        stamp = (1_700_000_000 + self.position // 10_000, (self.position % 10_000) * 100_000)
        return datagram, [(1, 35, struct.pack("@ll", *stamp))], 0, None


def _udp_bus(source: _Datagrams, fd: bool):
    """A python-can UdpMulticastBus object without a socket, reading from ``source``."""
    from can import CanProtocol
    from can.interfaces.udp_multicast import UdpMulticastBus

    bus = object.__new__(UdpMulticastBus)
    bus._multicast = source
    bus._can_protocol = CanProtocol.CAN_FD if fd else CanProtocol.CAN_20
    bus._filters = None
    bus._is_filtered = False
    bus._periodic_tasks = []
    bus._is_shutdown = True
    return bus


def _frames(db, rng, node_ids, kind, count, genuine):
    """``count`` frames ``(id, data, fd)`` of one class for a node that consumes ``node_ids``."""
    from hil.wire.e2e import e2e_layout
    from hil.wire.fastcodec import profile2_crc

    rig = {message.frame_id: message for message in db.messages}
    own = sorted(node_ids)
    protected = [i for i in own if e2e_layout(rig[i]) is not None]   # the CRC classes: E2E-protected IDs
    foreign = [i for i in range(0x800) if i not in node_ids]
    out = []
    while len(out) < count:
        if kind == "genuine":
            out.extend(genuine[:count - len(out)])
            continue
        if kind == "fuzz mix":   # benchmarks/fuzzer.py
            frame_id = rng.choice(sorted(rig)) if rng.random() < 0.5 else rng.randrange(0x800)
            out.append((frame_id, bytes(rng.randrange(256) for _ in range(rng.randrange(9))), False))
            continue
        if kind == "foreign":
            out.append((rng.choice(foreign), bytes(rng.randrange(256) for _ in range(rng.randrange(9))), False))
            continue
        if kind == "own, bad DLC":
            message = rig[rng.choice(own)]
            length = rng.choice([n for n in range(9) if n != message.length])
            out.append((message.frame_id, bytes(rng.randrange(256) for _ in range(length)), message.is_fd))
            continue
        message = rig[rng.choice(protected)]
        layout = e2e_layout(message)
        data = bytearray(rng.randrange(256) for _ in range(message.length))
        crc = profile2_crc(bytes(data[:layout.length or message.length]), layout.data_id)
        if kind == "own, bad CRC":
            data[0] = (crc + rng.randrange(1, 256)) % 256
        else:
            data[0] = crc
        out.append((message.frame_id, bytes(data), message.is_fd))
    return out


def _datagram(frame_id, data, fd):
    import can
    from can.interfaces.udp_multicast.utils import pack_message

    return pack_message(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False, is_fd=fd,
                                    bitrate_switch=fd, timestamp=time.time()))


def _primed(logger):
    """``logger`` after one frame of every standard ID: its per-ID counters exist, as a few seconds into a fuzzed
    run (their one-time set-up is not a per-frame cost)."""
    import can

    for frame_id in range(0x800):
        logger.on_message_received(can.Message(arbitration_id=frame_id, data=b"", is_extended_id=False, timestamp=0.5))
    return logger


def build_items(dbc: str, count: int, seed: int = 1):
    """``[(node, class, stage, frames, setup, work)]``: ``work(setup())`` handles the item's frames once."""
    import can

    from hil.nodes.node import Node
    from hil.nodes.tick import run_ticks
    from hil.run.config import RunConfig
    from hil.run.logger import BusLogger, UdpLogReader
    from hil.run.sim import build_cores
    from hil.wire.bus import FrameReader
    from hil.wire.signals import rig_messages

    setup = RunConfig("emergency", dbc_file=dbc, quantize=True).load()
    db = setup.db
    rig = rig_messages(db)
    # the genuine frames of one loop, as each side received them: (tick time, id, data)
    to_ecu, to_plant = [], []
    plant, ecu = build_cores(setup, exact=False)

    class Recorder:
        def compute(self, tick, now_s, frames):
            frames = list(frames)
            to_ecu.extend((now_s, i, d) for i, d in frames)
            out = ecu.compute(tick, now_s, frames)
            to_plant.extend((now_s, i, d) for i, d in out)
            return out

        def row(self):
            return ecu.row()

    run_ticks(plant, Recorder())
    fd_ids = {m.frame_id for m in db.messages if m.is_fd}
    fd = bool(fd_ids)
    ids = lambda names: frozenset(db.get_message_by_name(name).frame_id for name in names)   # noqa: E731
    ecu_ids = ids((*rig.sensors(False), rig.sync))
    plant_ids = ids((*rig.command, rig.sync_ack))
    sync_id = db.get_message_by_name(rig.sync).frame_id
    folder = Path(tempfile.mkdtemp(prefix="bench-receive-"))
    rng = random.Random(seed)
    items = []
    for node, node_ids, stream in (("ECU", ecu_ids, to_ecu), ("plant", plant_ids, to_plant),
                                   ("logger", None, sorted(to_ecu + to_plant, key=lambda f: f[0]))):
        class_ids = node_ids if node_ids is not None else frozenset(m.frame_id for m in db.messages)
        genuine = [(i, d, i in fd_ids) for _, i, d in stream[:count]]
        for kind in CLASSES:
            if node == "logger" and kind.startswith("own"):
                continue
            frames = genuine if kind == "genuine" else _frames(db, rng, class_ids, kind, count, genuine)
            now = [t for t, _, _ in stream[:count]] if kind == "genuine" else [stream[-1][0]] * len(frames)
            datagrams = [_datagram(*frame) for frame in frames]
            messages = [can.Message(arbitration_id=i, data=d, is_extended_id=False, is_fd=f, bitrate_switch=f,
                                    timestamp=1.0 + k * 1e-4) for k, (i, d, f) in enumerate(frames)]
            plain = [(i, d) for i, d, _ in frames]
            n = len(frames)

            def bus_setup(datagrams=datagrams):
                return _udp_bus(_Datagrams(datagrams), fd)

            def bus_work(bus):
                recv = bus.recv
                while recv(timeout=0.0) is not None:
                    pass

            def fast_setup(datagrams=datagrams, node_ids=node_ids):
                return FrameReader.for_socket(_Datagrams(datagrams).recv_socket, node_ids)

            items.append((node, kind, "bus", n, bus_setup, bus_work))
            items.append((node, kind, "fast bus", n, fast_setup, FrameReader.drain))
            if node == "logger":
                def log_setup(path=folder / f"bus-{len(items)}.log"):
                    return _primed(BusLogger(None, path, db, threaded=False))

                def log_work(logger, messages=messages):
                    on = logger.on_message_received
                    for message in messages:
                        on(message)
                items.append((node, kind, "log", n, log_setup, log_work))

                def fast_log_setup(datagrams=datagrams, path=folder / f"bus-fast-{len(items)}.log"):
                    reader = object.__new__(UdpLogReader)
                    reader.logger = _primed(BusLogger(None, path, db, threaded=False))
                    reader._socket, reader._size, reader._ancillary = _Datagrams(datagrams), 4096, 32
                    reader._stamp, reader._fd, reader.undecodable = struct.Struct("@ll").unpack, fd, 0
                    reader._lock = threading.Lock()
                    return reader
                items.append((node, kind, "fast log", n, fast_log_setup, UdpLogReader.read_waiting))
                continue
            filter_node = object.__new__(Node)
            filter_node._wanted = node_ids
            items.append((node, kind, "filter", n, lambda: None,
                          lambda _state, messages=messages, frames_of=filter_node.frames_of: frames_of(messages)))
            if node == "ECU":
                def decode_setup(kind=kind):
                    codec = setup.config.make_codec(db, exact=False)
                    if kind != "genuine":
                        for t, i, d in to_ecu:
                            codec.decode(i, d, t)
                    return codec

                def decode_work(codec, plain=plain, now=now, input_ids=ecu_ids - {sync_id}):
                    decode = codec.decode
                    for (i, d), t in zip(plain, now):
                        if i in input_ids:
                            decode(i, d, t)
                items.append((node, kind, "decode", n, decode_setup, decode_work))
            if node == "ECU":
                def receive_setup(kind=kind):
                    core = build_cores(setup, exact=False)[1]
                    if kind != "genuine":   # primed with the genuine stream: sequences and checks as in a run
                        for t, i, d in to_ecu:
                            if i in core.input_ids:
                                core.supervisor.receive(i, d, t)
                    return core

                def receive_work(core, plain=plain, now=now):
                    receive, input_ids = core.supervisor.receive, core.input_ids
                    for (i, d), t in zip(plain, now):
                        if i in input_ids:
                            receive(i, d, t)
            else:
                def receive_setup(kind=kind):
                    core = build_cores(setup, exact=False)[0]
                    if kind != "genuine":
                        core.receive([(i, d) for _, i, d in to_plant])
                    return core

                def receive_work(core, plain=plain):
                    core.receive(plain)
            items.append((node, kind, "receive", n, receive_setup, receive_work))
    return items


def measure_wall(items, repeats: int) -> dict:
    """Wall time per frame [us] of every item, the best of ``repeats``."""
    results = {}
    for node, kind, stage, count, setup, work in items:
        best = float("inf")
        for _ in range(repeats):
            state = setup()
            started = time.perf_counter()
            work(state)
            best = min(best, time.perf_counter() - started)
        results[(node, kind, stage)] = best / count * 1e6
    return results


def run_under_valgrind(argv) -> list[int]:
    """Every item's instructions (one functools.reduce call each, dumped alone), in item order."""
    folder = tempfile.mkdtemp(prefix="bench-receive-cg-")
    out = os.path.join(folder, "cg.out")
    command = ["valgrind", "--tool=callgrind", "--collect-atstart=no", "--toggle-collect=functools_reduce",
               "--dump-after=functools_reduce", f"--callgrind-out-file={out}", sys.executable, __file__, *argv,
               "--child"]
    done = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "PYTHONHASHSEED": "0"})
    if done.returncode != 0:
        sys.exit(f"bench_receive: valgrind failed: {done.stderr.strip().splitlines()[-3:]}")
    totals = []
    for dump in sorted(Path(folder).glob("cg.out.*"), key=lambda p: int(p.suffix[1:])):
        for line in dump.read_text().splitlines():
            if line.startswith("totals:"):
                totals.append(int(line.split()[1]))
                break
    return totals


def _run_child(items) -> None:
    """Under valgrind: every item once to warm up, every item's state set up, then every item once inside a
    functools.reduce call, in a row: the last len(items) dumps (libraries call reduce in their set-up too)."""
    for _node, _kind, _stage, _count, setup, work in items:
        work(setup())
    states = [setup() for _node, _kind, _stage, _count, setup, _work in items]
    gc.collect()
    gc.freeze()     # as a node does before its loop: the set-up's objects leave the collector's view
    for (_node, _kind, _stage, _count, _setup, work), state in zip(items, states):
        functools.reduce(lambda _acc, _x, work=work, state=state: work(state), (0,), None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", default="fd", help="fd, classical or a DBC file (default: fd)")
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--instructions", action="store_true", help="instructions per frame (valgrind callgrind)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_ecu_tick import resolve_dbc

    dbc = str(resolve_dbc(args.dbc))
    items = build_items(dbc, args.frames)
    if args.child:
        _run_child(items)
        return
    if args.instructions:
        totals = run_under_valgrind(["--dbc", args.dbc, "--frames", str(args.frames)])
        if len(totals) < len(items):
            sys.exit(f"bench_receive: {len(totals)} callgrind dumps for {len(items)} items")
        totals = totals[-len(items):]
        figures = {(n, k, s): total / count for (n, k, s, count, _, _), total in zip(items, totals)}
        unit, fmt = "instructions per frame (callgrind)", "{:9.0f}"
    else:
        figures = measure_wall(items, args.repeats)
        unit, fmt = f"us per frame, wall, best of {args.repeats} (under load on a shared machine)", "{:9.2f}"
    print(f"Receive path per frame: {Path(dbc).name}, {unit}")
    stages = ("bus", "filter", "fast bus", "decode", "receive", "log", "fast log")
    for node in ("ECU", "plant", "logger"):
        shown = [s for s in stages if (node, CLASSES[0], s) in figures]
        print(f"  {node:7s} {'class':14s} " + " ".join(f"{s:>9s}" for s in shown))
        for kind in CLASSES:
            if (node, kind, shown[0]) not in figures:
                continue
            print(f"  {'':7s} {kind:14s} " + " ".join(fmt.format(figures[(node, kind, s)]) for s in shown))


if __name__ == "__main__":
    main()
