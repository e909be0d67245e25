"""Wire codec for the rig bus: frames to and from signals with AUTOSAR E2E Profile 2, and receive supervision.

The DBC (``dbc/brake_hil.dbc``) is the single source of truth for layouts, ranges,
cycle times (``GenMsgCycleTime`` [ms]) and the E2E data IDs (``E2E_DataID``); nothing
here is laid out by hand per message.

Two codecs with one behaviour:

* default: :class:`FrameCodec` compiles, per message, an encoder and a decoder from
  cantools' model of the message (:mod:`hil.wire.fastcodec`), about ten times faster
  than cantools (``benchmarks/bench_codec.py``). Bytes, decoded values and every
  accept/reject decision equal the reference codec's
  (``tests/hil/wire/test_codec_equivalence.py``).
* ``FrameCodec(db, reference=True)``: the reference codec, cantools end to end:
  ``Message.encode(..., strict=True)`` / ``Message.decode`` and
  ``cantools.autosar.end_to_end.apply_profile2_crc`` / ``check_profile2_crc``. Also used
  for any message the generator does not cover (multiplexed, float-typed signals).

The DBC's loading and lookups are :mod:`hil.wire.dbc`; the E2E layout it declares, :mod:`hil.wire.e2e`.

Nothing here reads a clock: every time-dependent call takes ``now_s`` [s].
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from types import MappingProxyType
from typing import Iterable, Mapping

import cantools
from cantools.autosar.end_to_end import apply_profile2_crc, check_profile2_crc
from cantools.database.can import Database, Message

from hil.errors import HilError
from hil.wire.dbc import cycle_time_s, dbc_label, get_message
from hil.wire.e2e import COUNTER_MODULUS, MAX_DELTA_COUNTER, SYNC_FRAMES, E2eLayout, e2e_layout
from hil.wire.fastcodec import CompiledMessage, check_number, compile_message, signal_set_error
from hil.wire.secoc import secoc_trailer


def trailer_signals(message: Message) -> tuple[str, ...]:
    """The SecOC trailer's signals (freshness, MAC) of ``message``, or () (see :mod:`hil.wire.secoc`)."""
    trailer = secoc_trailer(message)
    return () if trailer is None else trailer[1:]


@dataclass(frozen=True, init=False)
class DecodedFrame:
    """One accepted frame: payload signals (CRC/Counter removed), in physical units."""

    name: str
    arbitration_id: int
    signals: Mapping[str, float]
    counter: int | None        # alive counter, None for unprotected messages
    time_s: float              # receive time [s] as given by the caller
    lost_frames: int           # frames skipped according to the counter (0 = continuous)
    out_of_range: tuple[str, ...]  # signals decoded outside their DBC [min, max]

    def __init__(self, name: str, arbitration_id: int, signals: Mapping[str, float],
                 counter: int | None, time_s: float, lost_frames: int,
                 out_of_range: tuple[str, ...]) -> None:
        # Same fields as the generated frozen __init__, which spends ~1 us (as much as a
        # whole fast decode) in seven object.__setattr__ calls; still frozen afterwards.
        fields = self.__dict__
        fields["name"] = name
        fields["arbitration_id"] = arbitration_id
        fields["signals"] = signals
        fields["counter"] = counter
        fields["time_s"] = time_s
        fields["lost_frames"] = lost_frames
        fields["out_of_range"] = out_of_range


@dataclass
class RxCounters:
    """Mutable per-message receive statistics (explicit codec state).

    ``received`` counts frames the codec accepted; rejected ones are in ``rejected_crc``,
    ``repeated`` (same counter twice), ``malformed`` (wrong DLC / undecodable),
    ``wrong_sequence`` (counter step beyond :data:`MAX_DELTA_COUNTER`) and ``resync`` (in-sequence
    frames still rejected while resynchronising). ``counter_jumps`` counts the events where the
    alive counter skipped (accepted or not), ``lost_frames`` the frames an accepted jump skipped
    (a jump from 3 to 6 is one event and two lost frames). ``implausible`` counts frames the
    codec accepted but the receiver's plausibility check rejected (out of the DBC range, a
    physically impossible change); they do not refresh the input, so they count toward staleness.
    """

    received: int = 0
    rejected_crc: int = 0
    counter_jumps: int = 0
    lost_frames: int = 0
    repeated: int = 0
    malformed: int = 0
    out_of_range: int = 0
    wrong_sequence: int = 0
    resync: int = 0
    implausible: int = 0
    rejected_secoc: int = 0     # SecOC verification failed (the reason is in the SecOC stats)


class _Sequence:
    """The receiver's E2E Profile 2 counter state of one message (see :func:`check_sequence`)."""

    __slots__ = ("last", "sync_left")

    def __init__(self) -> None:
        self.last: int | None = None    # reference counter: that of the last CRC-valid frame
        self.sync_left = 0              # in-sequence frames still needed to resynchronise (0 = in sync)


def check_sequence(sequence: _Sequence, counter: int, stats: RxCounters, authenticated: bool = False) -> int:
    """The E2E state machine for one CRC-valid frame: its lost-frame count, or -1 to reject it.

    REPEATED (step 0): rejected, counted, the reference stays. OK / OK-SOME-LOST (step 1..
    MAX_DELTA_COUNTER): accepted (a step > 1 counts a jump and its lost frames). WRONG-SEQUENCE
    (larger step): rejected, and the next SYNC_FRAMES frames must each be in sequence; the last
    of them is accepted again. A first frame is accepted as it is. ``authenticated`` (the frame
    passed SecOC, whose freshness value and acceptance window are then the sequence check): a
    larger step is counted as a jump and its lost frames, and the frame is accepted.
    """
    last = sequence.last
    if last is None:
        sequence.last = counter
        return 0
    delta = (counter - last) % COUNTER_MODULUS
    if delta == 0:
        stats.repeated += 1
        return -1
    sequence.last = counter
    if authenticated and delta > 1:
        stats.counter_jumps += 1
        stats.lost_frames += delta - 1
        return delta - 1
    if delta > MAX_DELTA_COUNTER:
        stats.counter_jumps += 1
        stats.wrong_sequence += 1
        sequence.sync_left = SYNC_FRAMES
        return -1
    if sequence.sync_left:
        if delta != 1:
            stats.counter_jumps += 1
            stats.wrong_sequence += 1
            sequence.sync_left = SYNC_FRAMES
            return -1
        sequence.sync_left -= 1
        if sequence.sync_left:
            stats.resync += 1
            return -1
        return 0
    if delta == 1:
        return 0
    stats.counter_jumps += 1
    stats.lost_frames += delta - 1
    return delta - 1


class _FastState:
    """One message on the generated codec: its functions and its tx/rx state, kept together
    so that the hot path does one dict lookup per frame (by name on transmit, id on receive)."""

    __slots__ = ("name", "frame_id", "length", "protected", "encode", "decode", "stats",
                 "next_counter", "sequence", "protect", "verify")

    def __init__(self, compiled: CompiledMessage, protected: bool, stats: RxCounters) -> None:
        self.name, self.frame_id, self.length = compiled.name, compiled.frame_id, compiled.length
        self.protected = protected
        self.encode, self.decode = compiled.encode, compiled.decode
        self.stats = stats
        self.next_counter = 0                   # alive counter of the next transmission
        self.sequence = _Sequence()             # receiver's E2E counter state
        self.protect = None                     # SecOC (FrameCodec.attach_secoc): fills the trailer
        self.verify = None                      # SecOC: checks the trailer before E2E


class FrameCodec:
    """Encode/decode rig frames with E2E Profile 2; holds tx/rx counter state explicitly.

    One instance per node: it numbers what the node sends (alive counter per message,
    starting at 0) and checks what the node receives. ``reference=True`` runs every
    message through cantools (the reference codec) instead of the generated one.
    """

    def __init__(self, db: Database, *, reference: bool = False) -> None:
        self.db = db
        self.reference = reference
        label = dbc_label(db)
        self._e2e: dict[str, E2eLayout | None] = {}
        self._trailer: dict[str, tuple[str, ...]] = {}
        for message in db.messages:
            try:
                self._e2e[message.name] = e2e_layout(message)
                self._trailer[message.name] = trailer_signals(message)
            except HilError as exc:
                raise HilError(f"{label}: {exc}") from None
        ids = [layout.data_id for layout in self._e2e.values() if layout is not None]
        if len(ids) != len(set(ids)):
            raise HilError(f"{label}: E2E_DataID values are not unique")
        self._payload: dict[str, tuple[str, ...]] = {
            m.name: tuple(
                s.name for s in m.signals
                if (self._e2e[m.name] is None
                    or s.name not in (self._e2e[m.name].crc_signal, self._e2e[m.name].counter_signal))
                and s.name not in self._trailer[m.name]
            )
            for m in db.messages
        }
        self.secoc = None   # hil.wire.secoc.SecOC once attached (attach_secoc)
        self._secoc_reference: dict[int, str] = {}
        self._messages: dict[str, Message] = {m.name: m for m in db.messages}
        self._signals = {m.name: {sig.name: sig for sig in m.signals} for m in db.messages}
        self._tx_counter: dict[str, int] = {}      # reference-path state
        self._rx_sequence: dict[str, _Sequence] = {m.name: _Sequence() for m in db.messages}
        self.sent: dict[str, int] = {}
        self.clamped: dict[str, int] = {}          # "Message.Signal" -> count
        self.rx: dict[str, RxCounters] = {m.name: RxCounters() for m in db.messages}
        self.unknown_ids: dict[int, int] = {}
        # Generated codecs by name, and by the frame ids cantools resolves to that very
        # message (other ids take the cantools lookup, so resolution stays cantools').
        self._state: dict[str, _FastState] = {}
        if not reference:
            for message in db.messages:
                compiled = compile_message(message, self._e2e[message.name], self._trailer[message.name])
                if compiled is not None:
                    self._state[message.name] = _FastState(
                        compiled, self._e2e[message.name] is not None, self.rx[message.name])
        self._by_id: dict[int, _FastState] = {
            state.frame_id: state for name, state in self._state.items()
            if _resolves_to(db, state.frame_id, self._messages[name])
        }

    def attach_secoc(self, secoc) -> None:
        """Authenticate what this codec sends and verify what it receives (a :class:`hil.wire.secoc.SecOC`).

        Only a keyed SecOC hooks in; without a key the trailer stays zero and is not checked.
        """
        self.secoc = secoc
        if not secoc.authenticated:
            return
        for name in secoc.messages():
            state = self._state.get(name)
            if state is not None:
                state.protect = lambda data, _name=name, _protect=secoc.protect: _protect(_name, data)
                state.verify = secoc.verify
            self._secoc_reference[self._messages[name].frame_id] = name

    def generated_messages(self) -> tuple[str, ...]:
        """Messages on the generated codec (the rest, or all with ``reference=True``, use cantools)."""
        return tuple(self._state)

    def e2e(self, message_name: str) -> E2eLayout | None:
        get_message(self.db, message_name)
        return self._e2e[message_name]

    def payload_signals(self, message_name: str) -> tuple[str, ...]:
        get_message(self.db, message_name)
        return self._payload[message_name]

    def _message(self, message_name: str) -> Message:
        message = self._messages.get(message_name)
        return message if message is not None else get_message(self.db, message_name)

    # ------------------------------------------------------------------ transmit
    def _prepare(self, message: Message, signals: Mapping[str, float], clamp: bool) -> dict[str, float]:
        expected = self._payload[message.name]
        if set(signals) != set(expected):
            raise signal_set_error(message.name, expected, signals)
        values: dict[str, float] = {}
        for name in expected:
            value = check_number(message.name, name, signals[name])
            if clamp:
                signal = self._signals[message.name][name]
                low, high = signal.minimum, signal.maximum
                if low is not None and value < low:
                    value = low
                elif high is not None and value > high:
                    value = high
                else:
                    values[name] = value
                    continue
                key = f"{message.name}.{name}"
                self.clamped[key] = self.clamped.get(key, 0) + 1
            values[name] = value
        return values

    def _encode_raw(self, message: Message, values: dict[str, float], counter: int) -> bytes:
        """Reference encoder: cantools strict encode, then cantools' Profile 2 CRC."""
        layout = self._e2e[message.name]
        full = dict(values)
        for name in self._trailer[message.name]:
            full[name] = 0
        if layout is not None:
            full[layout.crc_signal] = 0
            full[layout.counter_signal] = counter
        try:
            data = message.encode(full, scaling=True, padding=False, strict=True)
        except (cantools.database.EncodeError, ValueError, KeyError, OverflowError) as exc:
            raise _encode_error(message.name, exc) from exc
        if layout is not None:
            cut = len(data) if layout.length is None else layout.length
            protected = apply_profile2_crc(data[:cut], layout.data_id)
            if protected is None:
                raise HilError(f"encode {message.name}: frame too short for E2E Profile 2")
            data = bytes(protected) + bytes(data[cut:])
        return bytes(data)

    def encode(self, message_name: str, signals: Mapping[str, float], *,
               clamp: bool = False, counter: int | None = None) -> tuple[int, bytes]:
        """Encode ``signals`` (physical units, exactly the payload signals) to a frame.

        Returns ``(arbitration_id, data)``. The alive counter and CRC are filled in;
        the counter then advances mod 16. ``strict``: a value outside the DBC range
        raises :class:`HilError` unless ``clamp=True``, which saturates it to the range
        and counts it in :attr:`clamped` (senders of physics values use ``clamp=True``).
        ``counter`` overrides the alive counter (fault injection); the sequence then
        continues from it.
        """
        state = self._state.get(message_name)
        if state is None:
            return self._encode_reference(message_name, signals, clamp, counter)
        value = 0
        if state.protected:
            value = state.next_counter if counter is None else counter
            if not 0 <= value < COUNTER_MODULUS:
                # the reference checks (and clamp-counts) the signals before the counter
                self._prepare(self._messages[message_name], signals, clamp)
                raise HilError(f"encode {message_name}: counter {value} outside 0..15")
        try:
            data = state.encode(signals, value, clamp, self.clamped)
        except (ValueError, OverflowError) as exc:
            raise _encode_error(message_name, exc) from exc
        if state.protected:
            state.next_counter = (value + 1) % COUNTER_MODULUS
        if state.protect is not None:
            data = state.protect(data)
        sent = self.sent
        sent[message_name] = sent.get(message_name, 0) + 1
        return state.frame_id, data

    def _encode_reference(self, message_name: str, signals: Mapping[str, float], clamp: bool,
                          counter: int | None) -> tuple[int, bytes]:
        message = self._message(message_name)
        values = self._prepare(message, signals, clamp)
        layout = self._e2e[message_name]
        value = 0
        if layout is not None:
            value = self._tx_counter.get(message_name, 0) if counter is None else counter
            if not 0 <= value < COUNTER_MODULUS:
                raise HilError(f"encode {message_name}: counter {value} outside 0..15")
        data = self._encode_raw(message, values, value)
        if message.frame_id in self._secoc_reference:
            data = self.secoc.protect(message_name, data)
        if layout is not None:
            self._tx_counter[message_name] = (value + 1) % COUNTER_MODULUS
        self.sent[message_name] = self.sent.get(message_name, 0) + 1
        return message.frame_id, data

    def quantize(self, message_name: str, signals: Mapping[str, float], *,
                 clamp: bool = False) -> dict[str, float]:
        """``decode(encode(signals))`` payload values: exactly the wire quantisation.

        Same validation and ``clamp`` semantics (and clamp counting) as :meth:`encode`,
        but touches no counter state, so the offline simulator can call it freely.
        """
        state = self._state.get(message_name)
        if state is not None:
            try:
                data = state.encode(signals, 0, clamp, self.clamped)
            except (ValueError, OverflowError) as exc:
                raise _encode_error(message_name, exc) from exc
            values, _, _ = state.decode(data)
            return values
        message = self._message(message_name)
        data = self._encode_raw(message, self._prepare(message, signals, clamp), 0)
        decoded = message.decode(data, decode_choices=False, scaling=True)
        return {name: float(decoded[name]) for name in self._payload[message_name]}

    # ------------------------------------------------------------------- receive
    def decode(self, arbitration_id: int, data: bytes, now_s: float) -> DecodedFrame | None:
        """Check and decode a received frame; ``None`` if it is rejected.

        Order: unknown ID -> length -> CRC -> counter (the E2E state machine of
        :func:`check_sequence`: a repeat or a wrong sequence rejects the frame, a jump of up to
        :data:`MAX_DELTA_COUNTER` is counted and the frame accepted).
        """
        state = self._by_id.get(arbitration_id)
        if state is None:
            try:
                message = self.db.get_message_by_frame_id(arbitration_id)
            except KeyError:
                self.unknown_ids[arbitration_id] = self.unknown_ids.get(arbitration_id, 0) + 1
                return None
            state = self._state.get(message.name)
            if state is None:
                return self._decode_reference(message, arbitration_id, data, now_s)
        if data.__class__ is not bytes:
            data = bytes(data)
        stats = state.stats
        if len(data) != state.length:
            stats.malformed += 1
            return None
        if state.verify is not None and not state.verify(arbitration_id, data):
            stats.rejected_secoc += 1
            return None
        result = state.decode(data)
        if result is None:
            stats.rejected_crc += 1
            return None
        values, counter, out_of_range = result
        lost = 0
        if counter is not None:
            sequence = state.sequence
            last = sequence.last
            if last is not None and not sequence.sync_left and (counter - last) % COUNTER_MODULUS == 1:
                sequence.last = counter        # the next in sequence: check_sequence's OK, inline (every frame)
            else:
                lost = check_sequence(sequence, counter, stats, state.verify is not None)
                if lost < 0:
                    return None
        if out_of_range:
            stats.out_of_range += 1
        stats.received += 1
        return DecodedFrame(state.name, arbitration_id, MappingProxyType(values), counter, now_s, lost,
                            out_of_range)

    def _decode_reference(self, message: Message, arbitration_id: int, data: bytes,
                          now_s: float) -> DecodedFrame | None:
        """Reference decoder: cantools' Profile 2 check and ``Message.decode``."""
        stats = self.rx[message.name]
        payload = bytes(data)
        if len(payload) != message.length:
            stats.malformed += 1
            return None
        if message.frame_id in self._secoc_reference and not self.secoc.verify(message.frame_id, payload):
            stats.rejected_secoc += 1
            return None
        layout = self._e2e[message.name]
        if layout is not None and not check_profile2_crc(
                payload if layout.length is None else payload[:layout.length], layout.data_id):
            stats.rejected_crc += 1
            return None
        try:
            decoded = message.decode(payload, decode_choices=False, scaling=True)
        except (cantools.database.DecodeError, ValueError):
            stats.malformed += 1
            return None
        counter: int | None = None
        lost = 0
        if layout is not None:
            counter = int(decoded[layout.counter_signal])
            lost = check_sequence(self._rx_sequence[message.name], counter, stats,
                                  message.frame_id in self._secoc_reference)
            if lost < 0:
                return None
        values = {name: float(decoded[name]) for name in self._payload[message.name]}
        out_of_range = tuple(
            name for name in self._payload[message.name]
            if _outside(self._signals[message.name][name], values[name])
        )
        if out_of_range:
            stats.out_of_range += 1
        stats.received += 1
        return DecodedFrame(message.name, arbitration_id, MappingProxyType(values), counter,
                            now_s, lost, out_of_range)

    def stats(self) -> dict:
        """Plain-dict transmit/receive statistics (JSON-serialisable)."""
        stats = {
            "sent": dict(sorted(self.sent.items())),
            "clamped": dict(sorted(self.clamped.items())),
            "rx": {name: asdict(c) for name, c in sorted(self.rx.items()) if any(asdict(c).values())},
            "unknown_ids": {f"0x{k:03X}": v for k, v in sorted(self.unknown_ids.items())},
        }
        if self.secoc is not None:
            stats["secoc"] = self.secoc.stats()
        return stats


def _encode_error(message_name: str, exc: Exception) -> HilError:
    """One-line encode error with the underlying (cantools or arithmetic) message."""
    return HilError(f"encode {message_name}: {' '.join(str(exc).split())}")


def _resolves_to(db: Database, frame_id: int, message: Message) -> bool:
    """Whether cantools' ``get_message_by_frame_id(frame_id)`` gives exactly ``message``."""
    try:
        return db.get_message_by_frame_id(frame_id) is message
    except KeyError:
        return False


def _outside(signal, value: float) -> bool:
    tolerance = abs(signal.scale) * 1e-6
    return ((signal.minimum is not None and value < signal.minimum - tolerance)
            or (signal.maximum is not None and value > signal.maximum + tolerance))


@dataclass
class _Track:
    frame: DecodedFrame | None = None
    stale: bool = True          # last observed state; starts stale (nothing received)
    stale_events: int = 0


class ReceiveSupervisor:
    """Latest valid frame per message and its age against ``timeout_cycles`` x cycle time.

    A message is stale when ``now_s - t_rx > timeout_cycles * GenMsgCycleTime`` (a frame
    exactly at the boundary is still valid) or when nothing valid was received yet.
    Default ``timeout_cycles = 3``: tolerates two consecutive lost frames. A
    ``stale_event`` is counted on each observed valid -> stale transition, i.e. when
    :meth:`is_stale` / :meth:`all_valid` (polled every control tick) first sees it.

    Plausibility, as a production gateway does it: a frame the codec accepted but with a value
    outside its DBC range is rejected (counted in ``implausible``), and so is one the optional
    ``plausible(frame, previous, latest_frame) -> bool`` refuses (``previous``: the message's
    last accepted frame; ``latest_frame``: :meth:`latest_frame`, for cross-message checks). A
    rejected frame does not refresh the input, so it counts toward staleness like a lost one.
    """

    def __init__(self, codec: FrameCodec, timeout_cycles: float = 3.0, plausible=None) -> None:
        if not timeout_cycles > 0:
            raise HilError(f"receive timeout must be > 0 cycles, got {timeout_cycles}")
        self.codec = codec
        self.plausible = plausible
        self.timeout_cycles = timeout_cycles
        self._tracks: dict[str, _Track] = {m.name: _Track() for m in codec.db.messages}
        self._timeouts: dict[str, float] = {}
        self._plans: dict[tuple[str, ...], tuple] = {}   # stale_names' per-tuple lookups (see _plan)

    def receive(self, arbitration_id: int, data: bytes, now_s: float) -> DecodedFrame | None:
        """Feed one received frame; returns it if accepted (then it is the latest)."""
        frame = self.codec.decode(arbitration_id, data, now_s)
        if frame is not None:
            track = self._tracks[frame.name]
            if frame.out_of_range or (self.plausible is not None
                                      and not self.plausible(frame, track.frame, self.latest_frame)):
                self.codec.rx[frame.name].implausible += 1
                return None
            track.frame = frame
            track.stale = False
        return frame

    def timeout_s(self, name: str) -> float:
        timeout = self._timeouts.get(name)
        if timeout is None:
            timeout = self._timeouts[name] = self.timeout_cycles * cycle_time_s(self.codec.db, name)
        return timeout

    def is_stale(self, name: str, now_s: float) -> bool:
        track = self._track(name)
        timeout = self.timeout_s(name)
        stale = track.frame is None or (now_s - track.frame.time_s) > timeout
        if stale and not track.stale:
            track.stale_events += 1
        track.stale = stale
        return stale

    def stale_names(self, names: Iterable[str], now_s: float) -> tuple[str, ...]:
        """The given messages that are stale now (evaluates every one of them, as :meth:`is_stale`).

        Called for every input on every control tick, so it is :meth:`is_stale` inlined.
        """
        plan = self._plans.get(names) if names.__class__ is tuple else None
        if plan is None:
            plan = self._plan(names)
        stale_now = []
        for name, track, timeout in plan:
            frame = track.frame
            if frame is not None and not (now_s - frame.time_s) > timeout:
                track.stale = False
                continue
            if not track.stale:
                track.stale_events += 1
            track.stale = True
            stale_now.append(name)
        return tuple(stale_now)

    def _plan(self, names: Iterable[str]) -> tuple[tuple[str, _Track, float], ...]:
        """``(name, track, timeout [s])`` of each of ``names``, kept for a tuple of names (the ECU's inputs,
        polled every tick with the same tuple): the tracks are never replaced, the timeouts never change."""
        plan = tuple((name, self._track(name), self.timeout_s(name)) for name in names)
        if names.__class__ is tuple:
            self._plans[names] = plan
        return plan

    def all_valid(self, names: Iterable[str], now_s: float) -> bool:
        return not self.stale_names(names, now_s)

    def latest(self, name: str) -> dict[str, float] | None:
        """Signals of the latest accepted frame (a copy), ``None`` if none yet."""
        frame = self._track(name).frame
        return None if frame is None else dict(frame.signals)

    def latest_frame(self, name: str) -> DecodedFrame | None:
        track = self._tracks.get(name)     # _track inlined: the ECU reads every input's latest frame per tick
        return track.frame if track is not None else self._track(name).frame

    def _track(self, name: str) -> _Track:
        track = self._tracks.get(name)
        if track is None:
            get_message(self.codec.db, name)   # raises the one-line error for an unknown name
        return track

    def stats(self) -> dict:
        """Per-message receive counters for summary.json (messages with any activity)."""
        messages = {}
        for name, track in sorted(self._tracks.items()):
            entry = asdict(self.codec.rx[name])
            entry["stale_events"] = track.stale_events
            if any(entry.values()):
                messages[name] = entry
        return {
            "timeout_cycles": self.timeout_cycles,
            "messages": messages,
            "unknown_ids": sum(self.codec.unknown_ids.values()),
        }
