"""Benchmark: wire codec cost per frame [us], generated (fast) vs cantools (reference) codec.

Times the public API a node calls: ``FrameCodec.encode`` (strict, alive counter, CRC) and
``FrameCodec.decode`` (CRC, counter supervision, ``DecodedFrame``), round-robin over every
message of the DBC with mid-range signal values. Prints the median over ``--repeats`` of the
mean thread CPU time per frame; not a test, nothing is asserted.
Run: python benchmarks/bench_codec.py [--dbc PATH] [--repeats N] [--frames N]
"""
from __future__ import annotations

import argparse
import gc
import platform
import statistics
import time

from hil.wire.codec import FrameCodec
from hil.wire.dbc import load_dbc
from hil.wire.e2e import COUNTER_MODULUS
from hil.wire.fastcodec import compile_message


def mid_range_signals(codec: FrameCodec) -> dict[str, dict[str, float]]:
    """Per message, every payload signal at the middle of its DBC range (an ordinary frame)."""
    signals = {}
    for message in codec.db.messages:
        values = {}
        for name in codec.payload_signals(message.name):
            signal = message.get_signal_by_name(name)
            low = signal.minimum if signal.minimum is not None else 0.0
            high = signal.maximum if signal.maximum is not None else low
            values[name] = float(round((low + high) / 2 / signal.scale) * signal.scale)
        signals[message.name] = values
    return signals


def _per_frame_us(run, frames: int, repeats: int) -> float:
    """Median over repeats of (thread CPU time / frames) [us], garbage collector off.

    CPU time of this thread rather than wall time: on a shared machine the wall clock also
    counts the time the process waits for a CPU, which is not the codec's cost.
    """
    samples = []
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeats):
            start = time.thread_time_ns()
            run(frames)
            samples.append((time.thread_time_ns() - start) / frames / 1e3)
    finally:
        if enabled:
            gc.enable()
    return statistics.median(samples)


def measure(db, reference: bool, frames: int, repeats: int) -> dict[str, float]:
    """encode, decode and encode+decode [us per frame] for one codec variant."""
    sender = FrameCodec(db, reference=reference)
    signals = mid_range_signals(sender)
    work = [(name, signals[name]) for name in signals]
    # frames with successive alive counters, so that cyclic decoding never repeats a counter
    stream = [sender.encode(name, values) for _ in range(COUNTER_MODULUS) for name, values in work]
    frames = max(1, round(frames / len(stream))) * len(stream)     # whole counter cycles
    encode_items = (work * (frames // len(work) + 1))[:frames]
    decode_items = stream * (frames // len(stream))
    tx, rx, receiver = (FrameCodec(db, reference=reference) for _ in range(3))

    def encode(_: int) -> None:
        enc = tx.encode
        for name, values in encode_items:
            enc(name, values)

    def decode(_: int) -> None:
        dec = receiver.decode
        for frame_id, data in decode_items:
            if dec(frame_id, data, 0.0) is None:
                raise RuntimeError("benchmark frame rejected")

    def round_trip(_: int) -> None:
        enc, dec = sender.encode, rx.decode
        for name, values in encode_items:
            frame_id, data = enc(name, values)
            dec(frame_id, data, 0.0)

    sender = FrameCodec(db, reference=reference)
    for run in (encode, decode, round_trip):      # warm-up
        run(frames)
    return {"encode": _per_frame_us(encode, frames, repeats),
            "decode": _per_frame_us(decode, frames, repeats),
            "encode+decode": _per_frame_us(round_trip, frames, repeats)}


def measure_generated(db, frames: int, repeats: int) -> dict[str, float]:
    """The generated functions alone [us per frame]: no counters, statistics or DecodedFrame."""
    codec = FrameCodec(db)
    signals = mid_range_signals(codec)
    compiled = [compile_message(m, codec.e2e(m.name)) for m in db.messages]
    work = [(c.encode, c.decode, signals[c.name]) for c in compiled if c is not None]
    items = (work * (frames // len(work) + 1))[:frames]
    clamped: dict[str, int] = {}
    frames_of = [(encode, decode, encode(values, 0, False, clamped)) for encode, decode, values in items]

    def encode(_: int) -> None:
        for enc, _dec, values in items:
            enc(values, 0, False, clamped)

    def decode(_: int) -> None:
        for _enc, dec, data in frames_of:
            dec(data)

    def round_trip(_: int) -> None:
        for enc, dec, values in items:
            dec(enc(values, 0, False, clamped))

    return {"encode": _per_frame_us(encode, frames, repeats),
            "decode": _per_frame_us(decode, frames, repeats),
            "encode+decode": _per_frame_us(round_trip, frames, repeats)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", default=None, help="DBC file (default: the rig's)")
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--frames", type=int, default=20_000, help="frames per repeat (fast codec)")
    args = parser.parse_args()
    db = load_dbc(args.dbc)
    build_start = time.perf_counter()
    FrameCodec(db)
    build_ms = (time.perf_counter() - build_start) * 1e3
    fast = measure(db, False, args.frames, args.repeats)
    generated = measure_generated(db, args.frames, args.repeats)
    reference = measure(db, True, max(1, args.frames // 10), args.repeats)
    print(f"wire codec, {len(db.messages)} messages, Python {platform.python_version()}, "
          f"median of {args.repeats} repeats (thread CPU time); first FrameCodec(db), compiling, {build_ms:.1f} ms")
    print("FrameCodec API (counters, statistics, DecodedFrame); 'generated' = the compiled "
          "per-message functions alone")
    print(f"{'us per frame':<16}{'fast':>10}{'reference':>12}{'speed-up':>10}{'generated':>12}")
    for key in ("encode", "decode", "encode+decode"):
        print(f"{key:<16}{fast[key]:>10.2f}{reference[key]:>12.2f}{reference[key] / fast[key]:>9.1f}x"
              f"{generated[key]:>12.2f}")


if __name__ == "__main__":
    main()
