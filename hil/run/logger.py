"""The rig's bus logger (HIL_RIG): every frame into ``bus.log`` (candump -L format), flushed on stop.

It is also the receiver of the EBCM's status frames, which it checks (CRC, counters) as the nodes
check theirs, and it counts every frame on the bus per arbitration ID: the "sent" figure of every
message in a bus run's summary is what the logger saw on the wire.
"""
from __future__ import annotations

from pathlib import Path

import can

from hil.errors import HilError
from hil.wire.codec import FrameCodec
from hil.wire.signals import rig_messages


class BusLogger(can.Listener):
    """Log frames to a candump-format file.

    Three ways to feed it: ``threaded`` (a python-can Notifier thread reads its own bus connection:
    realtime runs and separate processes), :meth:`drain` (the owner polls its bus connection), or
    :meth:`log_frames` (the single-thread lockstep hands it the tick's frames with the simulated
    time as their timestamp; then ``bus`` may be None).
    """

    def __init__(self, bus: can.BusABC | None, path: Path | None, db, *, threaded: bool = True,
                 watch_id: int | None = None, channel: str = "brake-hil"):
        """``path`` None: count and check the frames, write no file (replaying a log)."""
        self.bus = bus
        self.codec = FrameCodec(db)
        self._checked = frozenset(db.get_message_by_name(name).frame_id for name in rig_messages(db).status)
        self._fd_ids = frozenset(message.frame_id for message in db.messages if message.is_fd)
        self.writer = can.Logger(str(path)) if path is not None else None
        self.channel = channel
        self.count = 0
        self.watch_id = watch_id
        self.watched: can.Message | None = None     # latest frame with ``watch_id`` (for progress)
        self.first_timestamp: float | None = None
        self.timestamps: dict[int, list[float]] = {}   # per arbitration ID, for the cycle-time figures
        self.notifier = can.Notifier(bus, [self], timeout=0.05) if threaded and bus is not None else None

    @classmethod
    def replay(cls, path: Path, db, notes: list[str]) -> "BusLogger | None":
        """A logger fed from a candump / python-can log at ``path`` (None when there is no frame in it).

        An unreadable line (a log cut short by a killed writer) ends the replay with a note in ``notes``.
        """
        if not path.is_file() or path.stat().st_size == 0:
            return None
        logger = cls(None, None, db, threaded=False)
        try:
            reader = iter(can.LogReader(str(path)))
            while True:
                try:
                    message = next(reader)
                except StopIteration:
                    break
                except (ValueError, IndexError, TypeError) as exc:
                    notes.append(f"{path}: stopped reading at an unreadable line after {logger.count} frames "
                                 f"({' '.join(str(exc).split()) or type(exc).__name__})")
                    break
                logger.on_message_received(message)
        except (OSError, ValueError) as exc:
            raise HilError(f"{path}: cannot read it as a CAN log ({' '.join(str(exc).split())})") from None
        if not logger.count:
            notes.append(f"{path}: holds no CAN frame")
            return None
        return logger

    def on_message_received(self, msg: can.Message) -> None:
        if self.writer is not None:
            self.writer.on_message_received(msg)
        self.count += 1
        if self.first_timestamp is None:
            self.first_timestamp = msg.timestamp
        self.timestamps.setdefault(msg.arbitration_id, []).append(msg.timestamp)
        if msg.arbitration_id in self._checked:
            self.codec.decode(msg.arbitration_id, bytes(msg.data), msg.timestamp)
        if msg.arbitration_id == self.watch_id:
            self.watched = msg

    def log_frames(self, time_s: float, *groups) -> None:
        """Log ``(arbitration_id, bytes)`` frames of one tick, stamped with simulated time ``time_s`` [s].

        The single-thread lockstep's hot path: standard received data frames go straight to the file
        as the lines python-can's candump writer makes of them (:func:`candump_line`, held to
        ``CanutilsLogWriter`` by a test), without building a ``can.Message`` per frame.
        """
        write = self.writer.file.write
        checked, timestamps, fd_ids = self._checked, self.timestamps, self._fd_ids
        if self.first_timestamp is None:
            self.first_timestamp = time_s
        for frames in groups:
            for arbitration_id, data in frames:
                write(candump_line(time_s, self.channel, arbitration_id, data, arbitration_id in fd_ids))
                self.count += 1
                stamps = timestamps.get(arbitration_id)
                if stamps is None:
                    stamps = timestamps[arbitration_id] = []
                stamps.append(time_s)
                if arbitration_id in checked:
                    self.codec.decode(arbitration_id, data, time_s)

    def on_frames(self, time_s: float, sensor, commands) -> None:
        """The tick core's ``on_frames`` hook."""
        self.log_frames(time_s, sensor, commands)

    def drain(self) -> None:
        while (message := self.bus.recv(timeout=0.0)) is not None:
            self.on_message_received(message)

    def frames_on_bus(self, db) -> dict[str, int]:
        """Frames logged per message name."""
        return {message.name: len(self.timestamps.get(message.frame_id, ())) for message in db.messages}

    def stop(self) -> None:
        """Listener protocol (the Notifier calls it on its own stop): the file is closed by :meth:`close`."""

    def close(self) -> None:
        if self.notifier is not None:
            self.notifier.stop()
            self.notifier = None
        if self.bus is not None:
            self.drain()
        if self.writer is not None:
            self.writer.stop()


def candump_line(time_s: float, channel: str, arbitration_id: int, data: bytes, fd: bool = False) -> str:
    """One received standard-ID data frame as a ``candump -L`` line, exactly as python-can writes it
    (``fd``: a CAN FD frame with bit-rate switching, ``ID##1DATA``)."""
    if fd:
        return f"({time_s:f}) {channel} {arbitration_id:03X}##1{data.hex().upper()} R\n"
    return f"({time_s:f}) {channel} {arbitration_id:03X}#{data.hex().upper()} R\n"
