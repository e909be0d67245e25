"""A full-precision stand-in for the wire codec: the frames of `hil sim` without quantisation.

`hil sim` runs the very same tick as the bus runs (:mod:`hil.nodes.tick`): sensor values become
frames, the ECU decodes and supervises them, its command frames become plant inputs. With
``--quantize`` the frames are the real DBC frames (:class:`hil.wire.codec.FrameCodec`); without it,
this codec carries each message's payload signals as IEEE-754 doubles in DBC signal order, so the
values pass through the loop unchanged (no resolution, no range clamp, no E2E: nothing on this
"wire" can be lost or corrupted). It has the receive-side interface the supervisor needs
(``db``, ``rx``, ``decode``, ``stats``) and the transmit side the nodes call (``encode``).
"""
from __future__ import annotations

import struct
from dataclasses import asdict
from typing import Mapping

from hil.errors import HilError
from hil.wire.codec import DecodedFrame, RxCounters, trailer_signals
from hil.wire.dbc import get_message
from hil.wire.e2e import e2e_layout


class ExactCodec:
    """Encode/decode payload signals exactly (float64); the interface of :class:`FrameCodec`."""

    def __init__(self, db) -> None:
        self.db = db
        self._layout: dict[str, tuple[int, tuple[str, ...], struct.Struct]] = {}
        self._by_id: dict[int, tuple[str, tuple[str, ...], struct.Struct]] = {}
        for message in db.messages:
            layout = e2e_layout(message)
            trailer = trailer_signals(message)
            names = tuple(s.name for s in message.signals
                          if (layout is None or s.name not in (layout.crc_signal, layout.counter_signal))
                          and s.name not in trailer)
            packer = struct.Struct(f"<{len(names)}d")
            self._layout[message.name] = (message.frame_id, names, packer)
            self._by_id[message.frame_id] = (message.name, names, packer)
        self.sent: dict[str, int] = {}
        self.clamped: dict[str, int] = {}
        self.rx: dict[str, RxCounters] = {m.name: RxCounters() for m in db.messages}
        self.unknown_ids: dict[int, int] = {}

    def payload_signals(self, message_name: str) -> tuple[str, ...]:
        return self._entry(message_name)[1]

    def _entry(self, message_name: str):
        entry = self._layout.get(message_name)
        if entry is None:
            get_message(self.db, message_name)   # the one-line error naming the message
        return entry

    def encode(self, message_name: str, signals: Mapping[str, float], *, clamp: bool = False,
               counter: int | None = None) -> tuple[int, bytes]:
        """``(arbitration_id, payload)``: the payload signals as doubles; ``clamp``/``counter`` have no effect."""
        frame_id, names, packer = self._entry(message_name)
        try:
            data = packer.pack(*[signals[name] for name in names])
        except KeyError as exc:
            raise HilError(f"encode {message_name}: missing {exc.args[0]}") from None
        if len(signals) != len(names):
            extra = sorted(set(signals) - set(names))
            raise HilError(f"encode {message_name}: unexpected {', '.join(extra)}")
        self.sent[message_name] = self.sent.get(message_name, 0) + 1
        return frame_id, data

    def decode(self, arbitration_id: int, data: bytes, now_s: float) -> DecodedFrame | None:
        entry = self._by_id.get(arbitration_id)
        if entry is None:
            self.unknown_ids[arbitration_id] = self.unknown_ids.get(arbitration_id, 0) + 1
            return None
        name, names, packer = entry
        stats = self.rx[name]
        if len(data) != packer.size:
            stats.malformed += 1
            return None
        stats.received += 1
        return DecodedFrame(name, arbitration_id, dict(zip(names, packer.unpack(data))), None, now_s, 0, ())

    def stats(self) -> dict:
        return {
            "sent": dict(sorted(self.sent.items())),
            "clamped": {},
            "rx": {name: asdict(c) for name, c in sorted(self.rx.items()) if any(asdict(c).values())},
            "unknown_ids": {f"0x{k:03X}": v for k, v in sorted(self.unknown_ids.items())},
        }
