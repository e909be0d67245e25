"""`hil conformance`: drive any ECU on the bus with the plant's sensor frames and check it against the DBC.

Everything comes from the DBC: the ECU is one node of it (``--node``, default EBCM); its frame table
is the messages that node transmits (TX) and the periodic messages it receives (RX)
(:func:`frame_table`). The rig plays every other node: it sends each RX message at its
GenMsgCycleTime with E2E Profile 2 protection, carrying a steady brake application at 25 m/s
(regenerative braking territory, not a safe state), and records every frame the ECU sends.

Timeline (simulated seconds; ``time_scale`` K stretches it by 1/K on the wall clock):

======  =====================================================================================
0.0     all inputs valid (the ECU starts when they are; the first 0.2 s are its start-up)
0.6     the fastest input (the first RX message with the shortest cycle) stops: **sensor timeout**
0.8     it comes back: **recovery**
1.2     it is sent with a wrong CRC: **bad-CRC reaction**
1.4     it is sent correctly again: **recovery**; the run ends at 1.8 (unauthenticated)
1.8     with a key on an authenticated profile: it is sent with a wrong MAC (valid E2E CRC, the rig's
        freshness: a forger without the key): **wrong-MAC reaction**
2.0     it is sent correctly again: **recovery**; the run ends at 2.4
======  =====================================================================================

Checks (one row each, see :func:`check_record`): each TX message's median cycle within +-10 % of
GenMsgCycleTime (a message only the rig receives, an inspection frame, may be absent: SKIP); alive counters continuous (no repeat; gaps in at most 1 % of frames) and CRCs valid;
every signal within its DBC range; no frame of a message the ECU does not transmit; no safe state
while the inputs are valid; after the input stops, the status frame shows the safe-state mode and
the input-stale flag within 3 cycles of that input plus one cycle of the status frame (the first
status frame that can say so) plus one control period; it leaves the safe state within the same
bound after the input returns; the bad-CRC frames raise the CRC-error flag and are treated as no
frame (safe state, then recovery).

With a key (``--key FILE`` or ``$HIL_SECOC_KEY``) on a profile with SecOC (``dbc/brake_hil_fd.dbc``)
the rig's frames are authenticated (:meth:`hil.wire.secoc.SecOC.protect`, as the nodes' codecs do)
and, for every authenticated TX message of the ECU, the rig verifies each frame as a receiver does
(:meth:`hil.wire.secoc.SecOC.verify`, from L = 0: an ECU fresh from power-up): "SecOC MAC <msg>"
(no frame whose MAC fails) and "SecOC freshness <msg>" (no replayed or out-of-window freshness: strictly
increasing, at most W ahead). The wrong-MAC frames are no frame to an ECU that verifies: it must enter
the safe state with InputStale within the same bound and recover after (the built-in ECU counts them
as SecOC rejections, raises no CrcError: the DBC's FaultFlags have no authentication bit). Without a
key the FD profile runs unauthenticated (trailers zero, not checked) and the summary says so.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from statistics import median
from xml.etree import ElementTree

from hil.errors import HilError
from hil.wire.dbc import dbc_label
from hil.wire.e2e import e2e_layout
from hil.wire.fastcodec import profile2_crc
from hil.wire.secoc import secoc_trailer

DEFAULT_NODE = "EBCM"
RIG_NODE = "HIL_RIG"            # messages only this node receives are inspection frames: optional for an ECU
CYCLE_TOLERANCE = 0.10          # +-10 % of GenMsgCycleTime
COUNTER_GAP_SHARE = 0.01        # realtime: at most 1 % of frames may follow a gap
TIMEOUT_CYCLES = 3              # the ECU's reaction to a stopped input: within 3 of its cycles
PHASES_S = {"timeout": (0.6, 0.8), "bad_crc": (1.2, 1.4)}
STARTUP_S = 0.2
END_S = 1.8
BAD_MAC_S = (1.8, 2.0)          # authenticated: the stopped input with a wrong MAC
END_AUTHENTICATED_S = 2.4
# the steady brake application the rig's sensor frames carry (measurement field -> value)
STEADY_BRAKING = {
    "wheel_speed_front_radps": 62.0, "wheel_speed_rear_radps": 61.0, "vehicle_speed_mps": 25.0,
    "vehicle_accel_mps2": -9.0, "motor_speed_front_radps": 682.0, "motor_speed_rear_radps": 671.0,
    "soc": 0.5, "battery_voltage_v": 360.0, "battery_current_a": -100.0, "charge_current_limit_a": 550.0,
    "discharge_current_limit_a": 1500.0, "brake_pedal": 0.8, "accel_pedal": 0.0,
}


# -- the frame table, from the DBC ---------------------------------------------------------------------


@dataclass(frozen=True)
class FrameRow:
    direction: str          # "TX" (the ECU sends it) or "RX" (the ECU receives it)
    message: object         # cantools Message

    @property
    def periodic(self) -> bool:
        return bool(self.message.cycle_time)


def _receivers(message) -> set[str]:
    names = set(getattr(message, "receivers", ()) or ())
    for signal in message.signals:
        names.update(signal.receivers or ())
    return names


def frame_table(db, node: str = DEFAULT_NODE) -> list[FrameRow]:
    """The messages ``node`` transmits (TX) and receives (RX), in DBC order; HilError if it has none."""
    if node not in {n.name for n in db.nodes}:
        raise HilError(f"{dbc_label(db)}: no node {node!r} (nodes: {', '.join(n.name for n in db.nodes)})")
    rows = [FrameRow("TX", m) for m in db.messages if node in m.senders]
    rows += [FrameRow("RX", m) for m in db.messages if node not in m.senders and node in _receivers(m)]
    if not any(row.direction == "TX" for row in rows):
        raise HilError(f"{dbc_label(db)}: node {node} transmits no message")
    return rows


def format_frame_table(db, node: str = DEFAULT_NODE) -> str:
    """The frame table as Markdown: what an external ECU must send and receive (a SecOC column on a profile
    with authenticated messages: freshness and MAC bits, DataID)."""
    from hil.wire.secoc import secoc_profile

    profile = secoc_profile(db)
    secoc_head, secoc_rule = (" SecOC (DataID) |", "---|") if profile is not None else ("", "")
    lines = [f"Frames of node {node} in {dbc_label(db)}:", "",
             "| dir | ID | message | DLC | cycle | E2E (DataID) |" + secoc_head
             + " signals: name [min, max] unit (scale) |",
             "|---|---|---|---|---|---|" + secoc_rule + "---|"]
    for row in frame_table(db, node):
        message = row.message
        layout = e2e_layout(message)
        trailer = secoc_trailer(message)
        skip = ((layout.crc_signal, layout.counter_signal) if layout else ()) + (trailer[1:] if trailer else ())
        signals = ", ".join(
            f"{s.name} [{_num(s.minimum)}, {_num(s.maximum)}] {s.unit or ''} ({_num(s.scale)})".replace("  ", " ")
            for s in message.signals if s.name not in skip)
        cycle = f"{message.cycle_time} ms" if message.cycle_time else "event"
        e2e = f"Profile 2 ({layout.data_id})" if layout else "none"
        secoc = ""
        if profile is not None:
            auth = profile.messages.get(message.name)
            secoc = (f" {8 * auth.freshness_bytes}-bit FV + {8 * auth.mac_bytes}-bit MAC ({auth.data_id}) |"
                     if auth else " none |")
        lines.append(f"| {row.direction} | 0x{message.frame_id:03X} | {message.name} | {message.length} | {cycle} | "
                     f"{e2e} |{secoc} {signals} |")
    return "\n".join(lines)


def _num(value) -> str:
    return "-" if value is None else f"{value:g}"


# -- driving the ECU and recording it ------------------------------------------------------------------


@dataclass
class Record:
    """What the rig saw: the ECU's frames (wall time relative to the start [s], id, bytes) and the events."""

    frames: list = field(default_factory=list)
    events: dict = field(default_factory=dict)     # phase -> (wall start, wall end) [s]
    stopped_input: str = ""
    time_scale: float = 1.0
    # the rig's own stalls: (last tick before, first tick after) [s] where it sent nothing for longer than its
    # fastest input's timeout, so the ECU rightly found an input stale (the checks do not blame it for those)
    stalls: list = field(default_factory=list)


class SensorDriver:
    """Sends the ECU's RX messages on their DBC cycles, with the timeline's faults, and records the bus."""

    def __init__(self, bus, db, node: str = DEFAULT_NODE, time_scale: float = 1.0, key=None):
        from hil.wire.codec import FrameCodec
        from hil.wire.secoc import SecOC, secoc_profile

        self.bus = bus
        self.db = db
        self.node = node
        self.time_scale = time_scale
        self.codec = FrameCodec(db)     # no SecOC attached: the trailer is filled in after a bad-CRC fault
        profile = secoc_profile(db)
        if key is not None and profile is None:
            raise HilError(f"{dbc_label(db)} declares no authenticated (SecOC) message; it takes no key")
        self.secoc = SecOC(profile, key) if key is not None else None
        self._protected = set(profile.messages) if self.secoc is not None else set()
        self.rx = [row.message for row in frame_table(db, node) if row.direction == "RX" and row.periodic]
        if not self.rx:
            raise HilError(f"{dbc_label(db)}: node {node} receives no periodic message; nothing to drive it with")
        self.period_s = min(m.cycle_time for m in self.rx) / 1000.0
        self.stopped = next(m for m in self.rx if m.cycle_time / 1000.0 == self.period_s)
        self._signals_of = {m.name: self._signals(m) for m in self.rx}
        self._every = {m.name: max(1, round(m.cycle_time / 1000.0 / self.period_s)) for m in self.rx}
        phases, end_s = dict(PHASES_S), END_S
        if self.stopped.name in self._protected:
            phases["bad_mac"], end_s = BAD_MAC_S, END_AUTHENTICATED_S
        self.ticks = int(round(end_s / self.period_s))
        self.phase_ticks = {name: (int(round(a / self.period_s)), int(round(b / self.period_s)))
                            for name, (a, b) in phases.items()}

    @property
    def authenticated(self) -> bool:
        return self.secoc is not None

    def _signals(self, message) -> dict[str, float]:
        from hil.wire.signals import SENSOR_SIGNALS as mapping   # signal -> measurement field
        layout, trailer = e2e_layout(message), secoc_trailer(message)
        skip = ((layout.crc_signal, layout.counter_signal) if layout else ()) + (trailer[1:] if trailer else ())
        values = {}
        for signal in message.signals:
            if signal.name in skip:
                continue
            value = STEADY_BRAKING.get(mapping.get(signal.name, ""), 0.0)
            low = signal.minimum if signal.minimum is not None else value
            high = signal.maximum if signal.maximum is not None else value
            values[signal.name] = min(max(value, low), high)
        return values

    def frames_for(self, tick: int) -> list[tuple[int, bytes]]:
        """The frames the rig sends on its tick ``tick`` (DBC schedule, with the timeline's faults)."""
        frames = []
        timeout, bad_crc = self.phase_ticks["timeout"], self.phase_ticks["bad_crc"]
        bad_mac = self.phase_ticks.get("bad_mac", (-1, -1))
        for message in self.rx:
            if tick % self._every[message.name]:
                continue
            stopped = message is self.stopped
            if stopped and timeout[0] <= tick < timeout[1]:
                continue
            arbitration_id, data = self.codec.encode(message.name, self._signals_of[message.name], clamp=True)
            if stopped and bad_crc[0] <= tick < bad_crc[1]:
                data = bytes([data[0] ^ 0x5A]) + data[1:]     # a sender's wrong CRC, then authenticated
            if message.name in self._protected:
                data = self.secoc.protect(message.name, data)
                if stopped and bad_mac[0] <= tick < bad_mac[1]:
                    data = data[:-1] + bytes([data[-1] ^ 0xA5])   # valid CRC and freshness, MAC without the key
            frames.append((arbitration_id, data))
        return frames

    def stall_s(self) -> float:
        """The longest the rig may send nothing [s of wall time] before its fastest input goes stale at the ECU
        (``TIMEOUT_CYCLES`` of its cycle, slowed by the time scale)."""
        return TIMEOUT_CYCLES * self.period_s / self.time_scale

    def note_gap(self, record: Record, last_s: float | None, now_s: float) -> None:
        """Record a gap in the rig's sending from ``last_s`` to ``now_s`` [s] as its own stall when it is longer than
        :meth:`stall_s` (the realtime loop's ticks; the simulated silences of ``simulate_builtin``)."""
        if last_s is not None and now_s - last_s > self.stall_s():
            record.stalls.append((last_s, now_s))

    def events_s(self, tick_time_s) -> dict[str, tuple[float, float]]:
        """phase -> (start, end) in the record's time base, ``tick_time_s(tick)`` being a tick's instant."""
        return {name: (tick_time_s(a), tick_time_s(b)) for name, (a, b) in self.phase_ticks.items()}

    def run(self, stop: threading.Event | None = None) -> Record:
        """Realtime on the bus: send on the DBC cycles, record the ECU's frames (wall time from the start)."""
        import can

        from hil.run.clock import RealtimeClock
        from hil.wire.bus import drain, fd_frame_ids

        record = Record(stopped_input=self.stopped.name, time_scale=self.time_scale)
        clock = RealtimeClock(self.period_s, self.time_scale)
        start = time.time()
        started: dict[int, float] = {}
        marks = {tick for pair in self.phase_ticks.values() for tick in pair}
        fd_ids = fd_frame_ids(self.db)    # the DBC's FD frames go out with is_fd and bit-rate switching
        # unauthenticated a handful of distinct frames (steady values, 16 counters); with SecOC one per frame
        sent: set[tuple[int, bytes]] = set()
        last = None
        while True:
            tick = clock.wait_next()
            if tick >= self.ticks or (stop is not None and stop.is_set()):
                break
            now = time.time() - start
            self.note_gap(record, last, now)   # this process stalled (a loaded host)
            last = now
            for mark in marks:
                if tick >= mark and mark not in started:
                    started[mark] = now
            for arbitration_id, data in self.frames_for(tick):
                sent.add((arbitration_id, data))
                fd = arbitration_id in fd_ids
                self.bus.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False,
                                          is_fd=fd, bitrate_switch=fd))
            for message in drain(self.bus):
                # udp_multicast loops the rig's own frames back: those are not the ECU's
                if not (message.is_error_frame or message.is_remote_frame) and \
                        (message.arbitration_id, bytes(message.data)) not in sent:
                    record.frames.append((message.timestamp - start, message.arbitration_id, bytes(message.data)))
        record.events = self.events_s(lambda tick: started.get(tick, math.inf))
        return record


# -- the checks --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Check:
    name: str
    passed: bool
    detail: str            # the measured figure, or the one-line reason of a failure
    skipped: bool = False  # not applicable (e.g. recovery from a safe state never entered); passed is True

    @property
    def status(self) -> str:
        return "SKIP" if self.skipped else ("PASS" if self.passed else "FAIL")


def _status_signals(db, node: str):
    """(message, mode signal, SAFE_STATE value, fault signal, InputStale bit, CrcError bit) from the VAL_ tables."""
    for row in frame_table(db, node):
        if row.direction != "TX":
            continue
        mode = next((s for s in row.message.signals if s.choices and "SAFE_STATE" in map(str, s.choices.values())),
                    None)
        faults = next((s for s in row.message.signals
                       if s.choices and "InputStale" in map(str, s.choices.values())), None)
        if mode is not None and faults is not None:
            value = {str(label): int(v) for v, label in mode.choices.items()}["SAFE_STATE"]
            bits = {str(label): int(v) for v, label in faults.choices.items()}
            return row.message, mode.name, value, faults.name, bits["InputStale"], bits.get("CrcError", 0)
    raise HilError(f"{dbc_label(db)}: no message of node {node} carries a mode with label SAFE_STATE and fault "
                   "flags with label InputStale; the safe-state checks need both")


def check_record(record: Record, db, node: str = DEFAULT_NODE, key=None) -> list[Check]:
    """Every check of the module docstring on ``record``; one row each, in a fixed order. ``key`` (a
    :class:`hil.wire.secoc.SecocKey`): also the SecOC MAC and freshness of every authenticated TX message."""
    import cantools  # noqa: F401  (cantools' Message.decode is the oracle)
    from hil.wire.secoc import SecOC, secoc_profile

    profile = secoc_profile(db) if key is not None else None
    verifier = SecOC(profile, key) if profile is not None else None   # the MACs of the ECU's frames

    table = frame_table(db, node)
    tx = {row.message.frame_id: row.message for row in table if row.direction == "TX"}
    scale = record.time_scale
    checks: list[Check] = []
    by_id: dict[int, list] = {}
    unexpected: dict[int, int] = {}
    for stamp, arbitration_id, data in record.frames:
        if arbitration_id in tx:
            by_id.setdefault(arbitration_id, []).append((stamp, data))
        else:
            unexpected[arbitration_id] = unexpected.get(arbitration_id, 0) + 1
    decoded: dict[int, list] = {}
    for frame_id, message in tx.items():
        frames = by_id.get(frame_id, [])
        if not frames and message.cycle_time and _receivers(message) <= {RIG_NODE}:
            checks.append(Check(f"cycle time {message.name}", True,
                                f"{message.name}: not sent (inspection only: its one receiver is {RIG_NODE})",
                                skipped=True))
            continue
        if message.cycle_time:
            expected_ms = message.cycle_time / scale
            if len(frames) < 3:
                checks.append(Check(f"cycle time {message.name}", False,
                                    f"{message.name}: {len(frames)} frames, expected one every {expected_ms:g} ms"))
            else:
                stamps = [s for s, _ in frames]
                measured = median(b - a for a, b in zip(stamps, stamps[1:])) * 1e3
                ok = abs(measured - expected_ms) <= CYCLE_TOLERANCE * expected_ms
                checks.append(Check(f"cycle time {message.name}", ok,
                                    f"{message.name}: median cycle {measured:.3f} ms, expected {expected_ms:g} ms "
                                    f"+-{CYCLE_TOLERANCE:.0%}"))
        layout = e2e_layout(message)
        trailer = secoc_trailer(message)
        crc_span = trailer[0] if trailer else message.length   # E2E covers the authentic PDU, not a SecOC trailer
        values = []
        bad_crc = bad_length = 0
        counters = []
        authenticated = verifier is not None and message.name in profile.messages
        freshness: list[bytes] = []
        for stamp, data in frames:
            if len(data) != message.length:
                bad_length += 1
                continue
            if authenticated:
                freshness.append(data)
            if layout is not None:
                if profile2_crc(data[:crc_span], layout.data_id) != data[0]:
                    bad_crc += 1
                    continue
                counters.append(data[1] & 0x0F)
            values.append((stamp, message.decode(data, decode_choices=False)))
        decoded[frame_id] = values
        if layout is not None and frames:
            ok = bad_crc == 0 and bad_length == 0
            checks.append(Check(f"E2E CRC {message.name}", ok,
                                f"{message.name}: {bad_crc} of {len(frames)} frames with a wrong CRC"
                                + (f", {bad_length} with a wrong length" if bad_length else "")))
            steps = [(b - a) % 16 for a, b in zip(counters, counters[1:])]
            repeats = steps.count(0)
            gaps = sum(1 for step in steps if step > 1)
            ok = bool(steps) and repeats == 0 and gaps <= COUNTER_GAP_SHARE * len(steps)
            checks.append(Check(f"alive counter {message.name}", ok,
                                f"{message.name}: {repeats} repeated and {gaps} skipped counters in {len(steps) + 1} "
                                "frames" if steps else f"{message.name}: no frame with a valid CRC"))
        if authenticated and frames:
            checks += _secoc_checks(message.name, freshness, verifier, profile.messages[message.name], profile.window)
        outside = []
        for _stamp, signals in values:
            for signal in message.signals:
                value = signals.get(signal.name)
                if value is None:
                    continue
                tol = abs(signal.scale) * 1e-6
                if (signal.minimum is not None and value < signal.minimum - tol) or \
                        (signal.maximum is not None and value > signal.maximum + tol):
                    outside.append((signal, value))
        if frames:
            detail = (f"{message.name}: {len(outside)} values outside the DBC range, first "
                      f"{outside[0][0].name} = {outside[0][1]:g} not in [{_num(outside[0][0].minimum)}, "
                      f"{_num(outside[0][0].maximum)}]" if outside else f"{message.name}: every signal in range")
            checks.append(Check(f"signal ranges {message.name}", not outside, detail))
    names = {m.frame_id: m.name for m in db.messages}
    checks.append(Check("no unexpected frames", not unexpected,
                        "none" if not unexpected else "unexpected: " + ", ".join(
                            f"0x{i:03X} {names.get(i, '(not in the DBC)')} x{n}" for i, n in sorted(unexpected.items()))))
    checks += _reaction_checks(record, db, node, decoded)
    return checks


def _secoc_checks(name: str, frames: list[bytes], verifier, layout, window: int) -> list[Check]:
    """"SecOC MAC" and "SecOC freshness" of one message's frames (of the right length), judged apart.

    The full freshness value of each frame is the one nearest the previous frame's whose low bits are
    the frame's (from 0: an ECU fresh from power-up); it must be strictly above the previous one and at
    most W ahead of it (what a receiver accepts), and the MAC must verify for it
    (:meth:`hil.wire.secoc.SecOC.mac_matches`: the codec's CMAC, not a second one)."""
    auth = layout.authentic_length
    modulus = 1 << (8 * layout.freshness_bytes)
    last = 0
    bad_mac = behind = ahead = 0
    for data in frames:
        delta = (int.from_bytes(data[auth:auth + layout.freshness_bytes], "little") - last) % modulus
        fresh = last + delta if delta <= modulus // 2 else last + delta - modulus
        if fresh <= last:
            behind += 1
        elif fresh > last + window:
            ahead += 1
        if fresh < 0 or not verifier.mac_matches(name, data, fresh):
            bad_mac += 1
        last = max(last, fresh)
    n = len(frames)
    return [Check(f"SecOC MAC {name}", n > 0 and bad_mac == 0,
                  f"{name}: {bad_mac} of {n} frames with a MAC that does not verify"),
            Check(f"SecOC freshness {name}", n > 0 and behind + ahead == 0,
                  f"{name}: {behind} repeated or older and {ahead} more than W = {window} ahead freshness values "
                  f"in {n} frames")]


def _reaction_checks(record: Record, db, node: str, decoded) -> list[Check]:
    message, mode, safe, faults, stale_bit, crc_bit = _status_signals(db, node)
    status = decoded.get(message.frame_id, [])
    scale = record.time_scale
    input_cycle_s = db.get_message_by_name(record.stopped_input).cycle_time / 1000.0
    control_s = min(m.cycle_time for m in db.messages if node in m.senders and m.cycle_time) / 1000.0
    bound_s = (TIMEOUT_CYCLES * input_cycle_s + message.cycle_time / 1000.0 + control_s) / scale
    bound_text = (f"{TIMEOUT_CYCLES} x {input_cycle_s * 1e3:g} ms + one {message.name} cycle "
                  f"{message.cycle_time:g} ms + {control_s * 1e3:g} ms")
    checks = []

    def in_safe(signals) -> bool:
        return int(signals[mode]) == safe

    nominal = [(t, s) for t, s in status if STARTUP_S / scale <= t < record.events["timeout"][0]]
    # a stall of the rig itself starves the ECU's inputs: its safe state from the stall until one bound after it
    # is the right reaction, so those frames are not judged (the detail says how many and how long)
    judged, after_stall = [], []
    for t, s in nominal:
        (after_stall if any(a <= t <= b + bound_s for a, b in record.stalls) else judged).append((t, s))
    bad = [t for t, s in judged if in_safe(s)]
    excluded = ""
    if after_stall:
        longest = max(b - a for a, b in record.stalls)
        excluded = (f"; {len(after_stall)} after the rig's own stalls not judged ({len(record.stalls)} stall(s), "
                    f"the longest {longest * 1e3:.0f} ms)")
    if judged:
        checks.append(Check("no safe state with valid inputs", not bad,
                            f"{len(bad)} of {len(judged)} {message.name} frames in SAFE_STATE before any fault"
                            + excluded))
    elif after_stall:
        checks.append(Check("no safe state with valid inputs", True, "not applicable: every frame before the first "
                            f"fault came after a stall of the rig{excluded}", skipped=True))
    else:
        checks.append(Check("no safe state with valid inputs", False,
                            f"no {message.name} frame before the first fault"))
    phases = [("timeout", f"{record.stopped_input} stopped"), ("bad_crc", f"{record.stopped_input} with a bad CRC")]
    if "bad_mac" in record.events:
        phases.append(("bad_mac", f"{record.stopped_input} with a wrong MAC"))
    for phase, label in phases:
        begin, end = record.events[phase]
        # the last valid frame of the input was sent one input cycle before the phase began, at the latest
        entered = next((t for t, s in status if t >= begin and in_safe(s) and int(s[faults]) & stale_bit), None)
        latency = None if entered is None else entered - (begin - input_cycle_s / scale)
        ok = latency is not None and latency <= bound_s and entered < end + bound_s
        what = {"timeout": "sensor timeout", "bad_crc": "bad CRC", "bad_mac": "wrong MAC"}[phase]
        if latency is None:
            detail = f"{label}: no SAFE_STATE with InputStale in {message.name} within {bound_s * 1e3:.0f} ms ({bound_text})"
        else:
            detail = (f"{label}: SAFE_STATE + InputStale after {latency * 1e3:.1f} ms "
                      f"(bound {bound_s * 1e3:.0f} ms: {bound_text})")
        checks.append(Check(f"{what}: safe state", ok, detail))
        if phase == "bad_crc" and crc_bit:
            flagged = any(int(s[faults]) & crc_bit for t, s in status if begin <= t < end + bound_s)
            checks.append(Check("bad CRC: CrcError flag", flagged,
                                f"{label}: CrcError raised in {message.name}" if flagged else
                                f"{label}: no {message.name} frame raised CrcError"))
        if entered is None:
            checks.append(Check(f"{what}: recovery", True, "not applicable: the ECU never entered SAFE_STATE",
                                skipped=True))
            continue
        left = next((t for t, s in status if t >= max(end, entered) and not in_safe(s)
                     and not int(s[faults]) & stale_bit), None)
        returned = _returned_s(end, record.stalls, bound_s)
        # left before a stall of the rig starved its inputs again: from the phase's end; else from the stall's end
        since = end if left is None or left <= returned else returned
        latency = None if left is None else left - since
        ok = latency is not None and latency <= bound_s
        stalled = (f"; the rig itself stalled until {(returned - end) * 1e3:.0f} ms after the phase, measured from "
                   "there" if since > end else "")
        checks.append(Check(f"{what}: recovery", ok,
                            f"{label}, then valid again: still in SAFE_STATE after {bound_s * 1e3:.0f} ms" + stalled
                            if latency is None else f"left SAFE_STATE {latency * 1e3:.1f} ms after the input returned "
                            f"(bound {bound_s * 1e3:.0f} ms{stalled})"))
    return checks


def _returned_s(end_s: float, stalls, bound_s: float) -> float:
    """When the rig's inputs came back after a fault phase that ended at ``end_s`` [s]: then, or the end of the last
    of the rig's own stalls (``Record.stalls``) that began before the ECU had a bound to recover from the one before
    (each starves the inputs again, and the ECU's safe state through it is the right reaction)."""
    returned = end_s
    for start, stop in sorted(stalls):
        if start <= returned + bound_s and stop > returned:
            returned = stop
    return returned


# -- output ------------------------------------------------------------------------------------------


def format_checks(checks: list[Check]) -> str:
    width = max(len(c.name) for c in checks)
    return "\n".join(f"{c.status}  {c.name.ljust(width)}  {c.detail}" for c in checks)


def junit_xml(suites: dict[str, list[Check]]) -> bytes:
    """{suite: checks} as JUnit XML (one testcase per check; a failure carries its one-line reason)."""
    root = ElementTree.Element("testsuites", name="hil conformance")
    for suite, checks in suites.items():
        element = ElementTree.SubElement(root, "testsuite", name=suite, tests=str(len(checks)),
                                         failures=str(sum(not c.passed for c in checks)), errors="0",
                                         skipped=str(sum(c.skipped for c in checks)))
        for check in checks:
            case = ElementTree.SubElement(element, "testcase", classname=suite, name=check.name)
            if check.skipped:
                ElementTree.SubElement(case, "skipped", message=check.detail)
            elif check.passed:
                ElementTree.SubElement(case, "system-out").text = check.detail
            else:
                ElementTree.SubElement(case, "failure", message=check.detail).text = check.detail
    return ElementTree.tostring(root, encoding="utf-8", xml_declaration=True)


def first_failure(checks: list[Check]) -> Check | None:
    return next((c for c in checks if not c.passed), None)
