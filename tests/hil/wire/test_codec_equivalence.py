"""The generated codec equals cantools: bytes, decoded values and every accept/reject decision.

For every message of every DBC in the repository's ``dbc/`` folder (globbed, so a new DBC is
covered automatically) the generated encoder is compared with ``Message.encode(...,
strict=True)`` + ``apply_profile2_crc`` and the generated decoder with
``check_profile2_crc`` + ``Message.decode(..., decode_choices=False, scaling=True)``, on
ENCODE_FRAMES + DECODE_FRAMES (>= 100 000) seeded random frames per run. Encode values mix
uniform in-range values, exact raw grid points, exact half-LSB ties (Python rounds them to
even) and their neighbouring floats, both range edges, cantools' tolerance bounds and the
floats just beyond them, integers, far-out values, NaN and infinities. Decode payloads are
random bytes (a third of them mostly 0x00/0xFF/0x80/0x7F, for raw 0 and the extremes), three
quarters of them with a valid E2E CRC. Floats are compared bit for bit.

A synthetic DBC (written to a temporary folder) adds what the rig DBC lacks: Motorola and
mixed byte order, offsets, integer and negative scales, VAL_ entries outside the range,
open ranges, 64-bit signals (with integer scale: cantools' exact divmod path for big ints), a 64-byte CAN FD frame and an extended identifier.

The stateful API (clamp counting, error texts, alive counters, stats) is compared between
``FrameCodec(db)`` and ``FrameCodec(db, reference=True)``.
"""
from __future__ import annotations

import enum
import math
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from cantools.autosar.end_to_end import apply_profile2_crc, check_profile2_crc
from cantools.database import EncodeError

from hil.errors import HilError
from hil.wire.codec import FrameCodec
from hil.wire.dbc import load_dbc
from hil.wire.fastcodec import CRC8H2F_TABLE, compile_message, profile2_crc
from hil.wire.codec import trailer_signals
from hil.wire.secoc import secoc_trailer

REPO_DBC_DIR = Path(__file__).resolve().parents[3] / "dbc"
DBC_FILES = sorted(REPO_DBC_DIR.glob("*.dbc"))
ENCODE_FRAMES = 60_000      # over all messages of all repository DBCs, per run
DECODE_FRAMES = 40_000

SYNTHETIC_DBC = """VERSION ""

NS_ :
\tCM_
\tBA_DEF_
\tBA_
\tVAL_
\tBA_DEF_DEF_

BS_:

BU_: N

BO_ 100 Motorola: 8 N
 SG_ Motorola_CRC : 7|8@0+ (1,0) [0|255] "-" N
 SG_ Motorola_Counter : 11|4@0+ (1,0) [0|15] "-" N
 SG_ BeSigned : 23|12@0- (0.1,-5) [-200|200] "-" N
 SG_ BeOdd : 27|7@0+ (3,2) [2|383] "-" N
 SG_ BeWide : 36|28@0+ (0.5,0) [0|0] "-" N

BO_ 101 Heartbeat: 2 N
 SG_ Heartbeat_CRC : 0|8@1+ (1,0) [0|255] "-" N
 SG_ Heartbeat_Counter : 8|4@1+ (1,0) [0|15] "-" N

BO_ 2566844926 FdFrame: 64 N
 SG_ FdFrame_CRC : 0|8@1+ (1,0) [0|255] "-" N
 SG_ FdFrame_Counter : 8|4@1+ (1,0) [0|15] "-" N
 SG_ Neg : 16|16@1- (-0.01,0) [-327.67|327.68] "-" N
 SG_ Big64 : 64|64@1+ (1,0) [0|18446744073709551615] "-" N
 SG_ Signed64 : 128|64@1- (1,0) [-9223372036854775808|9223372036854775807] "-" N
 SG_ Odd13 : 200|13@1- (0.5,100) [0|0] "-" N
 SG_ Scaled64 : 256|64@1+ (2,1) [1|36893488147419103231] "-" N
 SG_ Choice : 480|4@1+ (1,0) [0|9] "-" N
 SG_ Last : 504|8@1+ (2,0) [0|500] "-" N

BO_ 300 Mixed: 8 N
 SG_ LeA : 0|12@1- (0.25,0) [-512|511.75] "-" N
 SG_ BeB : 23|10@0+ (1,0) [0|1023] "-" N
 SG_ LeC : 40|8@1+ (1,-128) [-128|127] "-" N
 SG_ BeD : 55|16@0- (0.001,1.5) [-30|35] "-" N

BA_DEF_ BO_  "E2E_DataID" INT 0 255;
BA_DEF_DEF_  "E2E_DataID" 0;
BA_ "E2E_DataID" BO_ 100 40;
BA_ "E2E_DataID" BO_ 101 41;
BA_ "E2E_DataID" BO_ 2566844926 42;
VAL_ 2566844926 Choice 0 "Off" 1 "On" 15 "SNA" ;
VAL_ 300 LeC 0 "Zero" 255 "Max" ;
"""


class _Level(enum.IntEnum):
    """An int subclass as callers pass (e.g. the controller's Mode)."""

    LOW = 1
    HIGH = 2


def _seed(*parts: str) -> int:
    return zlib.crc32("/".join(parts).encode())


def _bits(value) -> tuple:
    """Type and IEEE-754 bits: 0.0 vs -0.0 and int vs float count as different."""
    return type(value), struct.pack("<d", value)


def _integer(rng: np.random.Generator, low: int, high: int) -> int:
    """Uniform Python int in [low, high], also beyond numpy's int64 (64-bit signals)."""
    if high - low < 2 ** 62:
        return low + int(rng.integers(0, high - low, endpoint=True))
    wide = int(rng.integers(0, 2 ** 62)) << 62 | int(rng.integers(0, 2 ** 62))
    return low + wide % (high - low + 1)


def _raw_limits(signal) -> tuple[int, int]:
    if signal.is_signed:
        return -(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1
    return 0, (1 << signal.length) - 1


class ValueGenerator:
    """Physical test values for one signal: in range, on the raw grid, ties, edges, outside."""

    KINDS = ("uniform", "grid", "tie", "tie_neighbour", "edge", "integer", "far", "special", "numpy")
    WEIGHTS = (0.28, 0.14, 0.16, 0.06, 0.18, 0.07, 0.05, 0.03, 0.03)

    def __init__(self, signal) -> None:
        self.signal = signal
        scale, offset = signal.conversion.scale, signal.conversion.offset
        raw_low, raw_high = _raw_limits(signal)
        ends = sorted((raw_low * scale + offset, raw_high * scale + offset))
        self.low = signal.minimum if signal.minimum is not None else ends[0]
        self.high = signal.maximum if signal.maximum is not None else ends[1]
        self.scale, self.offset = scale, offset
        # raw values whose physical value lies in [low, high] (grid points and ties there)
        raw_ends = sorted(((self.low - offset) / scale, (self.high - offset) / scale))
        self.raw_low = max(raw_low, math.ceil(raw_ends[0]))
        self.raw_high = min(raw_high, math.floor(raw_ends[1]))
        tolerance = abs(scale) * 1e-6
        edges = []
        for bound, sign in ((signal.minimum, -1.0), (signal.maximum, 1.0)):
            if bound is None:
                continue
            threshold = bound + sign * tolerance     # cantools accepts up to here ...
            edges += [bound, threshold, float(np.nextafter(threshold, sign * math.inf)),  # ... not beyond
                      bound + sign * 2 * tolerance, bound - sign * tolerance / 2]
        self.edges = edges or [self.low, self.high]

    def draw(self, rng: np.random.Generator, kind: str):
        if kind == "uniform":
            return float(rng.uniform(self.low, self.high))
        if kind in ("grid", "tie", "tie_neighbour"):
            raw = _integer(rng, self.raw_low, self.raw_high)
            if kind == "grid":
                return raw * self.scale + self.offset
            tie = (raw + 0.5) * self.scale + self.offset
            return tie if kind == "tie" else float(np.nextafter(tie, rng.choice([-math.inf, math.inf])))
        if kind == "edge":
            return self.edges[int(rng.integers(len(self.edges)))]
        if kind == "integer":
            low, high = math.floor(self.low) - 2, math.ceil(self.high) + 2
            if rng.random() < 0.5:
                return [low, low + 1, low + 2, high - 2, high - 1, high][int(rng.integers(6))]
            return _integer(rng, low, high)
        if kind == "far":
            span = (self.high - self.low) or 1.0
            return float(rng.uniform(self.low - span, self.high + span))
        if kind == "special":
            return [math.nan, math.inf, -math.inf][int(rng.integers(3))]
        return np.float64(rng.uniform(self.low, self.high))


class MessageCase:
    """One message: its generated codec and the direct cantools reference calls."""

    def __init__(self, db, codec: FrameCodec, message) -> None:
        self.message = message
        self.layout = codec.e2e(message.name)
        self.payload = codec.payload_signals(message.name)
        self.trailer = trailer_signals(message)   # SecOC's freshness and MAC: encoded as 0, not decoded
        self.compiled = compile_message(message, self.layout, self.trailer)
        trailer = secoc_trailer(message)   # SecOC: E2E covers the authentic PDU, the trailer follows it
        self.crc_length = message.length if trailer is None else trailer[0]
        self.generators = [ValueGenerator(message.get_signal_by_name(name)) for name in self.payload]

    def reference_encode(self, values: dict, counter: int) -> bytes | None:
        full = dict(values)
        full.update(dict.fromkeys(self.trailer, 0))
        if self.layout is not None:
            full[self.layout.crc_signal] = 0
            full[self.layout.counter_signal] = counter
        try:
            data = self.message.encode(full, scaling=True, padding=False, strict=True)
        except (EncodeError, ValueError, KeyError, OverflowError):
            return None
        if self.layout is not None:
            n = self.crc_length
            data = bytes(apply_profile2_crc(data[:n], self.layout.data_id)) + bytes(data[n:])
        return bytes(data)

    def fast_encode(self, values: dict, counter: int) -> bytes | None:
        try:
            return self.compiled.encode(values, counter, False, {})
        except (HilError, ValueError, OverflowError):
            return None

    def reference_decode(self, data: bytes):
        if self.layout is not None and not check_profile2_crc(data[:self.crc_length], self.layout.data_id):
            return None
        decoded = self.message.decode(data, decode_choices=False, scaling=True)
        values = {name: float(decoded[name]) for name in self.payload}
        counter = int(decoded[self.layout.counter_signal]) if self.layout is not None else None
        out_of_range = tuple(name for name in self.payload
                             if _outside(self.message.get_signal_by_name(name), values[name]))
        return values, counter, out_of_range


def _outside(signal, value: float) -> bool:
    """The receive-side range rule: DBC range widened by |scale| * 1e-6."""
    tolerance = abs(signal.scale) * 1e-6
    return ((signal.minimum is not None and value < signal.minimum - tolerance)
            or (signal.maximum is not None and value > signal.maximum + tolerance))


def _same_decoded(fast, reference) -> bool:
    if fast is None or reference is None:
        return fast is reference
    (fast_values, fast_counter, fast_oor), (ref_values, ref_counter, ref_oor) = fast, reference
    return (list(fast_values) == list(ref_values)
            and all(_bits(fast_values[k]) == _bits(ref_values[k]) for k in ref_values)
            and fast_counter == ref_counter and fast_oor == ref_oor)


def run_encode_frames(case: MessageCase, frames: int, rng: np.random.Generator) -> dict[str, int]:
    """Compare ``frames`` encodes; returns how many were accepted/rejected (by both)."""
    kinds = ValueGenerator.KINDS
    picks = rng.choice(len(kinds), size=(frames, max(1, len(case.generators))), p=ValueGenerator.WEIGHTS)
    # half the frames draw every signal in range (uniform, grid, tie), so a message with many signals (the
    # FD profile's 20-byte sensor frame) still sees the accepting path often; the rest mix every kind
    in_range = np.array([kinds.index(kind) for kind in ("uniform", "grid", "tie")])
    clean = rng.random(frames) < 0.5
    picks[clean] = in_range[rng.integers(0, len(in_range), size=picks[clean].shape)]
    counters = rng.integers(0, 16, size=frames)
    outcome = {"accepted": 0, "rejected": 0}
    for row, counter in zip(picks, counters):
        values = {gen.signal.name: gen.draw(rng, kinds[k]) for gen, k in zip(case.generators, row)}
        fast = case.fast_encode(values, int(counter))
        reference = case.reference_encode(values, int(counter))
        assert fast == reference, (case.message.name, values, int(counter), fast, reference)
        outcome["accepted" if fast is not None else "rejected"] += 1
    return outcome


def run_decode_frames(case: MessageCase, frames: int, rng: np.random.Generator) -> dict[str, int]:
    """Compare ``frames`` decodes of random payloads (most with a valid CRC)."""
    length = case.message.length
    payloads = rng.integers(0, 256, size=(frames, length), dtype=np.uint8)
    # a third of the payloads mostly made of 0x00/0xFF/0x80/0x7F bytes: raw 0, -1, extremes
    extreme = np.array([0x00, 0xFF, 0x80, 0x7F], dtype=np.uint8)[rng.integers(0, 4, size=(frames, length))]
    use_extreme = (rng.random((frames, 1)) < 0.33) & (rng.random((frames, length)) < 0.7)
    payloads = np.where(use_extreme, extreme, payloads)
    fix_crc = rng.random(frames) < 0.75
    outcome = {"accepted": 0, "rejected": 0}
    for row, fix in zip(payloads, fix_crc):
        data = row.tobytes()
        if case.layout is not None and fix:
            data = bytes([profile2_crc(data[:case.crc_length], case.layout.data_id)]) + data[1:]
        fast, reference = case.compiled.decode(data), case.reference_decode(data)
        assert _same_decoded(fast, reference), (case.message.name, data.hex(), fast, reference)
        outcome["accepted" if fast is not None else "rejected"] += 1
    return outcome


def _cases(db) -> list[MessageCase]:
    codec = FrameCodec(db)
    missing = [m.name for m in db.messages if m.name not in codec.generated_messages()]
    assert not missing, f"messages left to cantools: {missing}"
    return [MessageCase(db, codec, message) for message in db.messages]


def _frame_budget() -> tuple[int, int]:
    """Encode and decode frames per message so that the repository's DBCs get the totals."""
    messages = sum(len(load_dbc(path).messages) for path in DBC_FILES)
    return math.ceil(ENCODE_FRAMES / messages), math.ceil(DECODE_FRAMES / messages)


def test_repository_has_dbc_files_and_the_budget_is_100k_frames():
    assert DBC_FILES, f"no DBC in {REPO_DBC_DIR}"
    per_encode, per_decode = _frame_budget()
    messages = sum(len(load_dbc(path).messages) for path in DBC_FILES)
    assert messages * (per_encode + per_decode) >= 100_000


@pytest.mark.parametrize("dbc_file", DBC_FILES, ids=[path.name for path in DBC_FILES])
def test_generated_codec_equals_cantools(dbc_file):
    db = load_dbc(dbc_file)
    per_encode, per_decode = _frame_budget()
    totals = {"encoded": 0, "decoded": 0, "rejected_encodes": 0, "accepted_decodes": 0}
    for case in _cases(db):
        rng = np.random.default_rng(_seed(dbc_file.name, case.message.name))
        encoded = run_encode_frames(case, per_encode, rng)
        decoded = run_decode_frames(case, per_decode, rng)
        totals["encoded"] += sum(encoded.values())
        totals["decoded"] += sum(decoded.values())
        totals["rejected_encodes"] += encoded["rejected"]
        totals["accepted_decodes"] += decoded["accepted"]
        assert encoded["accepted"] > per_encode // 3 and encoded["rejected"] > 0, (case.message.name, encoded)
    assert totals["encoded"] == per_encode * len(db.messages)
    assert totals["decoded"] == per_decode * len(db.messages)
    assert totals["accepted_decodes"] > totals["decoded"] // 2


@pytest.fixture(scope="module")
def synthetic_db(tmp_path_factory):
    path = tmp_path_factory.mktemp("dbc") / "synthetic.dbc"
    path.write_text(SYNTHETIC_DBC)
    return load_dbc(path)


def test_generated_codec_equals_cantools_on_synthetic_layouts(synthetic_db):
    for case in _cases(synthetic_db):
        rng = np.random.default_rng(_seed("synthetic", case.message.name))
        encoded = run_encode_frames(case, 2_500, rng)
        run_decode_frames(case, 1_500, rng)
        assert encoded["accepted"] > 0 and (encoded["rejected"] > 0 or not case.payload)


def test_exact_ties_round_half_to_even():
    """cantools rounds raw = (v - offset) / scale with Python's round(): 0.5 -> 0, 1.5 -> 2."""
    db = load_dbc(DBC_FILES[0]) if DBC_FILES else None
    message = next(m for m in db.messages for s in m.signals if s.scale == 0.25)
    signal = next(s for s in message.signals if s.scale == 0.25)
    codec = FrameCodec(db)
    others = {name: 0.0 for name in codec.payload_signals(message.name) if name != signal.name}
    raws = []
    for value in (0.125, 0.375, 0.625, 0.875):       # raw 0.5, 1.5, 2.5, 3.5: exact ties
        _, data = codec.encode(message.name, {**others, signal.name: value})
        raws.append(int.from_bytes(data, "little") >> signal.start & ((1 << signal.length) - 1))
    assert raws == [0, 2, 2, 4]


def test_crc_table_matches_bitwise_crc8h2f():
    from test_codec import crc8h2f as bitwise   # the independent bitwise CRC of the codec tests

    rng = np.random.default_rng(7)
    for length in (2, 5, 8, 12, 64):
        for _ in range(50):
            payload, data_id = rng.integers(0, 256, length, dtype=np.uint8).tobytes(), int(rng.integers(256))
            assert profile2_crc(payload, data_id) == bitwise(payload[1:] + bytes([data_id]))
    assert len(CRC8H2F_TABLE) == 256
    assert profile2_crc(b"\x00123456789", 0x00) == bitwise(b"123456789\x00")


# ------------------------------------------------------------ stateful API, fast vs reference
def _outcome(call):
    try:
        return "ok", call()
    except HilError as exc:
        text = str(exc)
        # bitstruct's and the generated bit-field overflow texts differ (and may name another
        # signal); the decision is what must agree there.
        overflow = any(marker in text for marker in (
            "does not fit in", "out of range.", "negative int to unsigned", "too big to convert"))
        return "error", "bit-field overflow" if overflow else text


def _frame_view(frame):
    if frame is None:
        return None
    return (frame.name, frame.arbitration_id, {k: _bits(v) for k, v in frame.signals.items()},
            frame.counter, frame.time_s, frame.lost_frames, frame.out_of_range)


def _odd_values(rng, name, value):
    """Callers' mistakes and unusual numeric types."""
    choice = int(rng.integers(8))
    return [True, None, "1.0", _Level.HIGH, np.float32(0.5), int(value) if math.isfinite(value) else 0,
            np.int64(1), [value]][choice]


def _api_stream(db, steps: int, seed: int):
    """The same random operations on the fast and the reference FrameCodec, outcome by outcome."""
    fast, reference = FrameCodec(db), FrameCodec(db, reference=True)
    cases = {m.name: MessageCase(db, fast, m) for m in db.messages}
    rng = np.random.default_rng(seed)
    last_frame: dict[str, tuple[int, bytes]] = {}
    for step in range(steps):
        name = db.messages[int(rng.integers(len(db.messages)))].name
        case = cases[name]
        op = rng.random()
        if op < 0.55:
            values = {g.signal.name: g.draw(rng, ValueGenerator.KINDS[int(k)])
                      for g, k in zip(case.generators, rng.choice(9, len(case.generators), p=ValueGenerator.WEIGHTS))}
            mutation = rng.random()
            if values and mutation < 0.04:
                values.pop(next(iter(values)))
            elif mutation < 0.07:
                values["NotASignal"] = 1.0
            elif values and mutation < 0.12:
                key = list(values)[int(rng.integers(len(values)))]
                values[key] = _odd_values(rng, key, float(values[key]) if isinstance(values[key], float) else 0.0)
            clamp = bool(rng.random() < 0.5)
            counter = None if rng.random() < 0.8 else [0, 7, 15, 16, -1, 3.0][int(rng.integers(6))]
            if op < 0.45:
                results = [_outcome(lambda c=c: c.encode(name, values, clamp=clamp, counter=counter))
                           for c in (fast, reference)]
                if results[0][0] == "ok":
                    last_frame[name] = results[0][1]
            else:
                results = [_outcome(lambda c=c: {k: _bits(v) for k, v in c.quantize(name, values, clamp=clamp).items()})
                           for c in (fast, reference)]
        else:
            frame_id, data = last_frame.get(name, (db.get_message_by_name(name).frame_id, bytes(8)))
            tamper = rng.random()
            if tamper < 0.1:
                data = bytes([data[0] ^ 1]) + data[1:]
            elif tamper < 0.15:
                data = data[:-1]
            elif tamper < 0.2:
                frame_id = int(rng.integers(0, 0x7FF))
            elif tamper < 0.23:
                data = bytearray(data)
            elif tamper < 0.26:
                frame_id |= 0x80000000      # cantools' extended-id lookup, not the fast table
            now_s = step * 1e-3
            results = [_frame_view(c.decode(frame_id, data, now_s)) for c in (fast, reference)]
        assert results[0] == results[1], (step, name, results)
    assert fast.stats() == reference.stats()
    assert fast.clamped == reference.clamped and fast.sent == reference.sent
    return fast.stats()


@pytest.mark.parametrize("dbc_file", DBC_FILES, ids=[path.name for path in DBC_FILES])
def test_frame_codec_api_matches_reference_codec(dbc_file):
    stats = _api_stream(load_dbc(dbc_file), 6_000, _seed("api", dbc_file.name))
    assert stats["sent"] and stats["clamped"] and stats["rx"] and stats["unknown_ids"]


def test_frame_codec_api_matches_reference_codec_on_synthetic_layouts(synthetic_db):
    _api_stream(synthetic_db, 3_000, _seed("api", "synthetic"))


def test_reference_switch_uses_cantools_only():
    db = load_dbc(DBC_FILES[0])
    assert FrameCodec(db, reference=True).generated_messages() == ()
    assert set(FrameCodec(db).generated_messages()) == {m.name for m in db.messages}


def test_frame_id_resolution_is_cantools(synthetic_db):
    """Ids outside the fast table (extended flag, unknown) resolve exactly as cantools does."""
    fast, reference = FrameCodec(synthetic_db), FrameCodec(synthetic_db, reference=True)
    signals = {"Neg": 1.5, "Big64": 7, "Signed64": -3, "Odd13": 100.5, "Choice": 15, "Last": 12,
               "Scaled64": 2 ** 60 + 3}
    frame_id, data = fast.encode("FdFrame", signals)
    assert (frame_id, data) == reference.encode("FdFrame", signals)
    for arbitration_id in (frame_id, frame_id | 0x80000000, frame_id & 0x7FF, 0x12345):
        assert _frame_view(fast.decode(arbitration_id, data, 0.0)) == \
            _frame_view(reference.decode(arbitration_id, data, 0.0))
    assert fast.stats() == reference.stats()
    assert fast.stats()["rx"]["FdFrame"]["repeated"] == 1
