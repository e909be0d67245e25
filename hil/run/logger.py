"""The rig's bus logger (HIL_RIG): every frame into ``bus.log`` (candump -L format), flushed on stop.

It is also the receiver of the EBCM's status frames, which it checks (CRC, counters) as the nodes
check theirs, and it counts every frame on the bus per arbitration ID: the "sent" figure of every
message in a bus run's summary is what the logger saw on the wire.

Losing no frame: the receive path does no per-frame decoding (the status frames are checked in
batches of ``CHECK_BATCH`` and when the log is closed, :meth:`BusLogger.check_status_frames`, so
the pending list stays bounded however long the run); on python-can's udp_multicast bus its thread
reads the socket itself (:class:`UdpLogReader`: one system call per datagram, no ``can.Message``
per standard data frame, the candump line written directly as python-can's writer writes it), the logger asks the kernel for a large socket
receive buffer (:func:`hil.wire.bus.enlarge_receive_buffer`), and what the kernel still drops
at its socket is counted (:func:`hil.wire.bus.socket_drops`, udp_multicast) and reported as
``socket_drops`` in the run's summary, so ``count + socket_drops`` is every frame on the bus.
"""
from __future__ import annotations

import time

import gzip
import shutil
from pathlib import Path

import can

from hil.errors import HilError
from hil.nodes.streamstats import IntervalStats
from hil.wire.bus import enlarge_receive_buffer, socket_drops, udp_data_frame
from hil.wire.codec import FrameCodec
from hil.wire.signals import rig_messages


CHECK_BATCH = 4096   # status frames held before they are checked together: bounded memory, no per-frame decode
GZIP_LEVEL = 6   # the rotated pieces of a .gz log: most of level 9's ratio at a fraction of its CPU time


class BusLogger(can.Listener):
    """Log frames to a candump-format file.

    Three ways to feed it: ``threaded`` (a python-can Notifier thread reads its own bus connection:
    realtime runs and separate processes), :meth:`drain` (the owner polls its bus connection), or
    :meth:`log_frames` (the single-thread lockstep hands it the tick's frames with the simulated
    time as their timestamp; then ``bus`` may be None).
    """

    def __init__(self, bus: can.BusABC | None, path: Path | None, db, *, threaded: bool = True,
                 watch_id: int | None = None, channel: str = "brake-hil", rotate_bytes: int = 0):
        """``path`` None: count and check the frames, write no file (replaying a log, --bus-log none).

        The file's suffix picks python-can's writer: ``.log`` candump -L, ``.log.gz`` the same through
        gzip. ``rotate_bytes`` > 0: python-can's :class:`can.SizedRotatingLogger` starts a new piece
        once the current one holds that many bytes of candump text (before compression): the full
        pieces are renamed ``bus_<time>_#NNN.log[.gz]`` (NNN counts from 000), the newest stays ``path``.
        """
        self.bus = bus
        self.codec = FrameCodec(db)
        self._checked = frozenset(db.get_message_by_name(name).frame_id for name in rig_messages(db).status)
        self._fd_ids = frozenset(message.frame_id for message in db.messages if message.is_fd)
        self.path = path
        self.rotating = rotate_bytes > 0 and path is not None
        self._compress_pieces = self.rotating and path.suffix == ".gz"
        if path is None:
            self.writer = None
        elif self._compress_pieces:
            # python-can's SizedRotatingLogger writes only uncompressed formats; its documented hooks
            # (namer, rotator) compress each piece as it is rotated out, like logging's handlers
            self.writer = can.SizedRotatingLogger(str(path.with_suffix("")), max_bytes=rotate_bytes)
            self.writer.namer = lambda name: f"{name}.gz"
            self.writer.rotator = gzip_piece
        elif self.rotating:
            self.writer = can.SizedRotatingLogger(str(path), max_bytes=rotate_bytes)
        else:
            self.writer = can.Logger(str(path))

        self.channel = channel
        self.count = 0
        self.watch_id = watch_id
        self.watched: can.Message | None = None     # latest frame with ``watch_id`` (for progress)
        self.first_timestamp: float | None = None
        # per arbitration ID: frame count and cycle times [ms], fixed size whatever the run length (an ID
        # the DBC does not define: its count, first and last stamp only, see FrameCount)
        self.intervals: dict[int, IntervalStats | FrameCount] = {}
        self._rig_ids = frozenset(message.frame_id for message in db.messages)
        self._unchecked: list[tuple[int, bytes, float]] = []   # status frames not yet checked
        self.receive_buffer_bytes = enlarge_receive_buffer(bus) if bus is not None else None
        self._drops_at_start = socket_drops(bus) if bus is not None else None
        self.socket_drops: int | None = None if self._drops_at_start is None else 0
        self.notifier = self.reader = None
        if threaded and bus is not None:
            self.reader = UdpLogReader.start(self, bus)
            if self.reader is None:
                self.notifier = can.Notifier(bus, [self], timeout=0.05)

    @classmethod
    def replay(cls, path: Path, db, notes: list[str]) -> "BusLogger | None":
        """A logger fed from a candump / python-can log at ``path`` and the pieces rotated out of it
        (:func:`log_pieces`, oldest first; None when there is no frame in them).

        An unreadable line (a log cut short by a killed writer) ends the replay with a note in ``notes``.
        """
        pieces = [piece for piece in log_pieces(path) if piece.stat().st_size > 0]
        if not pieces:
            return None
        logger = cls(None, None, db, threaded=False)
        for piece in pieces:
            if not logger._replay_piece(piece, notes):
                break
        if not logger.count:
            notes.append(f"{path}: holds no CAN frame")
            return None
        logger.check_status_frames()
        return logger

    def _replay_piece(self, path: Path, notes: list[str]) -> bool:
        """Feed one log file's frames; False when an unreadable line ended it (noted)."""
        try:
            reader = iter(can.LogReader(str(path)))
            while True:
                try:
                    message = next(reader)
                except StopIteration:
                    return True
                except (ValueError, IndexError, TypeError, EOFError) as exc:
                    notes.append(f"{path}: stopped reading at an unreadable line after {self.count} frames "
                                 f"({' '.join(str(exc).split()) or type(exc).__name__})")
                    return False
                self.on_message_received(message)
        except (OSError, ValueError) as exc:
            raise HilError(f"{path}: cannot read it as a CAN log ({' '.join(str(exc).split())})") from None

    def on_message_received(self, msg: can.Message) -> None:
        if self.writer is not None:
            self.writer.on_message_received(msg)
        self.book(msg.arbitration_id, msg.data, msg.timestamp)
        if msg.arbitration_id == self.watch_id:
            self.watched = msg

    def log_frames(self, time_s: float, *groups) -> None:
        """Log ``(arbitration_id, bytes)`` frames of one tick, stamped with simulated time ``time_s`` [s].

        The single-thread lockstep's hot path: standard received data frames go straight to the file
        as the lines python-can's candump writer makes of them (:func:`candump_line`, held to
        ``CanutilsLogWriter`` by a test), without building a ``can.Message`` per frame.
        """
        write = self._candump_file().write if self.writer is not None else _no_file
        book, channel, fd_ids = self.book, self.channel, self._fd_ids
        if self.first_timestamp is None:
            self.first_timestamp = time_s
        for frames in groups:
            for arbitration_id, data in frames:
                write(candump_line(time_s, channel, arbitration_id, data, arbitration_id in fd_ids))
                book(arbitration_id, data, time_s)
        if self.rotating and self.writer.should_rollover(None):
            self._rotate()

    def book(self, arbitration_id: int, data, time_s: float) -> None:
        """One logged frame's bookkeeping, whichever way it came (a python-can message, the lockstep's tick, the
        udp reader): the count, the first stamp, its ID's record (cycle times, or a count for an ID outside the
        DBC) and, for a status frame, the batch the envelope check reads."""
        self.count += 1
        if self.first_timestamp is None:
            self.first_timestamp = time_s
        stamps = self.intervals.get(arbitration_id)
        if stamps is None:
            stamps = self.intervals[arbitration_id] = self._stamps(arbitration_id)
        stamps.add(time_s)
        if arbitration_id in self._checked:
            self._unchecked.append((arbitration_id, data, time_s))
            if len(self._unchecked) >= CHECK_BATCH:
                self.check_status_frames()

    def _stamps(self, arbitration_id: int) -> "IntervalStats | FrameCount":
        """The per-ID record of a first frame: cycle-time statistics for the DBC's messages, a count elsewhere."""
        return IntervalStats() if arbitration_id in self._rig_ids else FrameCount()

    def _candump_file(self):
        return self._inner_writer().file

    def _inner_writer(self):
        """python-can's candump writer of the current piece (under a SizedRotatingLogger when rotating)."""
        return self.writer.writer if self.rotating else self.writer

    def _rotate(self) -> None:
        """python-can's own rollover (what SizedRotatingLogger does on a message), for the direct writes."""
        self.writer.do_rollover()
        self.writer.rollover_count += 1

    def on_frames(self, time_s: float, sensor, commands) -> None:
        """The tick core's ``on_frames`` hook."""
        self.log_frames(time_s, sensor, commands)

    def check_status_frames(self) -> None:
        """Check (CRC, counters) the status frames logged so far, off the receive path."""
        pending, self._unchecked = self._unchecked, []
        decode = self.codec.decode
        for arbitration_id, data, time_s in pending:
            decode(arbitration_id, bytes(data), time_s)

    def drain(self) -> None:
        """Log what is queued at the close; frames stamped after it (a third node still sending: a flood)
        belong to no run and would keep the drain going for ever."""
        closed_at = time.time()
        if self.reader is not None:
            self.reader.read_waiting(until=closed_at)
            return
        while (message := self.bus.recv(timeout=0.0)) is not None:
            self.on_message_received(message)
            if message.timestamp and message.timestamp > closed_at:
                break

    def frames_on_bus(self, db) -> dict[str, int]:
        """Frames logged per message name."""
        return {message.name: self.frames_with_id(message.frame_id) for message in db.messages}

    def frames_with_id(self, arbitration_id: int) -> int:
        stamps = self.intervals.get(arbitration_id)
        return stamps.count if stamps is not None else 0

    def stop(self) -> None:
        """Listener protocol (the Notifier calls it on its own stop): the file is closed by :meth:`close`."""

    def close(self) -> None:
        if self.notifier is not None:
            self.notifier.stop()
            self.notifier = None
        if self.reader is not None:
            self.reader.stop()
        if self.bus is not None:
            self.drain()
            drops = socket_drops(self.bus)
            if drops is not None and self._drops_at_start is not None:
                self.socket_drops = drops - self._drops_at_start
        self.check_status_frames()
        if self.reader is not None and self.reader.error is not None:
            error, self.reader.error = self.reader.error, None
            raise HilError(f"bus logger: reading the bus failed: {' '.join(str(error).split()) or type(error).__name__}")
        if self.writer is not None:
            self.writer.stop()
            if self._compress_pieces:   # the last piece too: every piece of a .gz log is gzip
                gzip_piece(self.path.with_suffix(""), self.path)
            self.writer = None

    def pieces(self) -> list[str]:
        """The bus log's files in the run folder, oldest first: the rotated pieces, then the current one."""
        if self.path is None:
            return []
        return [path.name for path in log_pieces(self.path)]


class FrameCount:
    """The frames of an ID the DBC does not define (a fuzzer's, a flood's): count, first and last stamp [s].

    No cycle-time statistics: nothing reads them for such an ID, and each would hold a histogram of ~2 800 bins
    (a fuzzer on every standard ID: ~45 MB, and a list built at each ID's first frame)."""

    __slots__ = ("count", "first", "last")

    def __init__(self) -> None:
        self.count = 0
        self.first: float | None = None
        self.last: float | None = None

    def add(self, timestamp: float) -> None:
        if self.first is None:
            self.first = timestamp
        self.last = timestamp
        self.count += 1


class UdpLogReader:
    """The logger's thread on python-can's udp_multicast bus: reads the socket itself (what python-can's
    Notifier and ``recv`` do per frame, less the ``select`` per frame and the ``can.Message``).

    A standard-ID data frame (the rig's and any flood's) goes straight into the log as the line python-can's
    candump writer makes of it (:func:`candump_line`; the writer's timestamp rule: never before the first
    frame's), into the per-ID counts and, for the status frames, into the batch check; any other frame
    (extended, remote, error, FD without bit-rate switch or with ESI, a channel in the datagram) is built
    as python-can builds it and takes :meth:`BusLogger.on_message_received`. The kernel's receive timestamp
    (SO_TIMESTAMPNS) is the frame's, as in python-can. A datagram python-can could not unpack is counted
    (:attr:`undecodable`), not logged.
    """

    def __init__(self, logger: BusLogger, bus, multicast) -> None:
        import struct

        self.logger = logger
        self.bus = bus
        self._socket = multicast._socket
        self._size = multicast.max_buffer
        self._ancillary = multicast.received_ancillary_buffer_size
        self._stamp = struct.Struct(multicast.received_timestamp_struct).unpack
        self._fd = bus.protocol.name == "CAN_FD"
        self.undecodable = 0
        self.error: BaseException | None = None
        import threading

        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="hil-bus-logger", daemon=True)

    @classmethod
    def start(cls, logger: BusLogger, bus) -> "UdpLogReader | None":
        """A running reader of ``bus``, or None where it does not apply (another bus; no nanosecond stamps)."""
        from hil.wire.bus import udp_multicast_socket

        multicast = udp_multicast_socket(bus)
        if multicast is None or not getattr(multicast, "timestamp_nanosecond", False) or logger.writer is not None \
                and not hasattr(logger._inner_writer(), "file"):
            return None
        reader = cls(logger, bus, multicast)
        reader._thread.start()
        return reader

    def _run(self) -> None:
        import select

        sock, stopping = self._socket, self._stopping
        try:
            while not stopping.is_set():
                if select.select([sock], [], [], 0.05)[0]:
                    self.read_waiting()
        except BaseException as exc:   # noqa: BLE001 - reported by BusLogger.close
            self.error = exc

    def stop(self) -> None:
        self._stopping.set()
        if self._thread.is_alive():
            self._thread.join()

    def read_waiting(self, until: float | None = None) -> None:
        """Log every datagram waiting at the socket (``until``: stop after a frame stamped later)."""
        import socket

        from can.interfaces.udp_multicast.utils import unpack_message

        logger = self.logger
        recvmsg, size, ancillary, stamp = self._socket.recvmsg, self._size, self._ancillary, self._stamp
        flags, fd_bus = socket.MSG_DONTWAIT, self._fd
        writer = logger._inner_writer() if logger.writer is not None else None
        write = writer.file.write if writer is not None else _no_file
        channel = _writer_channel(writer)
        book, watch_id = logger.book, logger.watch_id
        with self._lock:
            while True:
                try:
                    datagram, ancdata, _, _ = recvmsg(size, ancillary, flags)
                except BlockingIOError:
                    break
                plain = udp_data_frame(datagram)
                try:
                    seconds, nanoseconds = stamp(ancdata[0][2])
                    timestamp = seconds + nanoseconds * 1.0e-9
                    if plain is not None:
                        arbitration_id, data, fd = plain
                    else:                    # anything else: python-can's own unpacking and check
                        message = unpack_message(datagram, replace={"timestamp": timestamp}, check=True)
                        fd = message.is_fd
                except Exception:   # noqa: BLE001 - whatever a datagram holds, it is no frame
                    self.undecodable += 1
                    continue
                if fd and not fd_bus:
                    continue                 # python-can drops an FD frame on a classical bus
                if plain is None:            # the old path: python-can's writer, the logger's counts
                    logger.on_message_received(message)
                    writer = logger._inner_writer() if logger.writer is not None else None   # a rollover
                    write = writer.file.write if writer is not None else _no_file
                else:
                    if logger.rotating and logger.writer.should_rollover(None):   # as SizedRotatingLogger: first
                        logger._rotate()
                        writer = logger._inner_writer()
                        write = writer.file.write
                    if writer is not None:       # CanutilsLogWriter's rule: never before the first frame's stamp
                        if writer.last_timestamp is None:
                            writer.last_timestamp = timestamp or 0.0
                        line_time = timestamp if timestamp >= writer.last_timestamp else writer.last_timestamp
                    else:
                        line_time = timestamp
                    write(candump_line(line_time, channel, arbitration_id, data, fd))
                    book(arbitration_id, data, timestamp)
                    if arbitration_id == watch_id:
                        logger.watched = can.Message(timestamp=timestamp, arbitration_id=arbitration_id, data=data,
                                                     is_extended_id=False, is_fd=fd, bitrate_switch=fd, check=False)
                if until is not None and timestamp > until:
                    break


def _writer_channel(writer) -> str:
    """The channel python-can's candump writer names for a frame without one (``vcan0`` unless set)."""
    channel = getattr(writer, "channel", "vcan0") if writer is not None else "vcan0"
    if isinstance(channel, int) or (isinstance(channel, str) and channel.isdigit()):
        channel = f"can{channel}"
    return channel


def log_pieces(path: Path) -> list[Path]:
    """``path`` (bus.log or bus.log.gz) and the pieces python-can's SizedRotatingLogger rotated out of it
    (``bus_<time>_#NNN<suffixes>``), oldest first."""
    path = Path(path)
    suffixes = "".join(path.suffixes[-2:])
    stem = path.name.split(".")[0]
    rotated = [item for item in path.parent.glob(f"{stem}_*_#*{suffixes}")
               if item.name[len(stem) + 1:].split("_#")[-1][:-len(suffixes)].isdigit()]
    rotated.sort(key=lambda item: int(item.name.split("_#")[-1][:-len(suffixes)]))
    return rotated + ([path] if path.is_file() else [])


def gzip_piece(source, dest) -> None:
    """Compress the finished log piece ``source`` into ``dest`` (gzip) and remove ``source``."""
    source = Path(source)
    if not source.exists():
        return
    with open(source, "rb") as plain, gzip.open(dest, "wb", compresslevel=GZIP_LEVEL) as packed:
        shutil.copyfileobj(plain, packed, 1 << 20)
    source.unlink()


def _no_file(line: str) -> None:
    """--bus-log none: the frames are counted and checked, not written."""


def candump_line(time_s: float, channel: str, arbitration_id: int, data: bytes, fd: bool = False) -> str:
    """One received standard-ID data frame as a ``candump -L`` line, exactly as python-can writes it
    (``fd``: a CAN FD frame with bit-rate switching, ``ID##1DATA``)."""
    if fd:
        return f"({time_s:f}) {channel} {arbitration_id:03X}##1{data.hex().upper()} R\n"
    return f"({time_s:f}) {channel} {arbitration_id:03X}#{data.hex().upper()} R\n"
