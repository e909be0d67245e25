"""Opening the rig's CAN bus from a `--bus` spec, python-can's environment, or the default.

Specs use python-can's own terms: ``INTERFACE[:CHANNEL]``, e.g. ``socketcan:vcan0``,
``virtual`` (in-process only), ``virtual:rig``, ``udp_multicast`` (IPv4 group
239.74.163.2, TTL/hop limit 0 so frames never leave the host), ``udp_multicast:239.1.2.3``.
Without a spec, python-can's conventions apply when set (``CAN_INTERFACE``/``CAN_CHANNEL``
environment variables or a ``can.ini``/``~/.canrc`` config file); otherwise the rig uses
vcan0 when it exists, else the in-process ``virtual`` bus.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import can

from hil.errors import HilError

UDP_MULTICAST_IPV4_GROUP = "239.74.163.2"
VIRTUAL_DEFAULT_CHANNEL = "brake-hil"
VCAN_HELP = "create it with: sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0 (or: hil vcan up)"


@dataclass(frozen=True)
class BusSpec:
    interface: str
    channel: str
    source: str   # where the choice came from: "--bus", "python-can config", "default"

    def __str__(self) -> str:
        return f"{self.interface}:{self.channel}"

    @property
    def crosses_processes(self) -> bool:
        """False for python-can's virtual bus, which only connects buses inside one process."""
        return self.interface != "virtual"


def parse_bus_spec(spec: str) -> BusSpec:
    interface, _, channel = spec.partition(":")
    interface = interface.strip()
    if interface not in ("socketcan", "virtual", "udp_multicast"):
        if interface not in can.interfaces.VALID_INTERFACES:
            raise HilError(f"unknown bus interface {interface!r} in --bus {spec!r} "
                           f"(use socketcan:vcan0, virtual or udp_multicast)")
    if not channel:
        channel = {"socketcan": "vcan0", "virtual": VIRTUAL_DEFAULT_CHANNEL,
                   "udp_multicast": UDP_MULTICAST_IPV4_GROUP}.get(interface, "")
    return BusSpec(interface, channel, "--bus")


def python_can_config() -> BusSpec | None:
    """The bus python-can's environment variables / config files name, if any."""
    if not (os.environ.get("CAN_INTERFACE") or _config_file_present()):
        return None
    config = can.util.load_config()
    interface = config.get("interface")
    if not interface:
        return None
    return BusSpec(interface, str(config.get("channel") or ""), "python-can config")


def _config_file_present() -> bool:
    candidates = [Path("can.ini"), Path.home() / ".canrc", Path.home() / "can.ini"]
    if os.environ.get("CAN_CONFIG"):
        return True
    return any(path.is_file() for path in candidates)


def vcan_state(name: str = "vcan0") -> str:
    """'missing', 'down' or 'up' for a network interface, from sysfs."""
    base = Path("/sys/class/net") / name
    if not base.exists():
        return "missing"
    try:
        flags = int((base / "flags").read_text().strip(), 16)
    except (OSError, ValueError):
        return "down"
    return "up" if flags & 0x1 else "down"


def resolve_bus(spec: str | None) -> BusSpec:
    """The bus to use: --bus, then python-can's config, then vcan0 if up, else virtual."""
    if spec:
        return parse_bus_spec(spec)
    configured = python_can_config()
    if configured is not None:
        return configured
    if vcan_state("vcan0") == "up":
        return BusSpec("socketcan", "vcan0", "default")
    return BusSpec("virtual", VIRTUAL_DEFAULT_CHANNEL, "default")


CANFD_MTU = 72   # struct canfd_frame: a SocketCAN interface carries FD frames only with this MTU


def dbc_is_fd(db) -> bool:
    """Whether the DBC's profile is CAN FD (any FD frame: then every bus connection is opened for FD)."""
    return any(message.is_fd for message in db.messages)


def fd_frame_ids(db) -> frozenset[int]:
    """The arbitration IDs the DBC marks as FD frames (sent with ``is_fd`` and bit-rate switching)."""
    return frozenset(message.frame_id for message in db.messages if message.is_fd)


def interface_mtu(name: str) -> int | None:
    try:
        return int((Path("/sys/class/net") / name / "mtu").read_text().strip())
    except (OSError, ValueError):
        return None


def check_available(spec: BusSpec, *, fd: bool = False) -> None:
    """A one-line error for a SocketCAN interface that is missing or down (or, for ``fd``, not FD-capable)."""
    if spec.interface != "socketcan":
        return
    state = vcan_state(spec.channel)
    if state == "missing":
        raise HilError(f"CAN interface {spec.channel} does not exist; {VCAN_HELP}")
    if state == "down":
        raise HilError(f"CAN interface {spec.channel} is down; bring it up with: sudo ip link set up {spec.channel}")
    if fd:
        mtu = interface_mtu(spec.channel)
        if mtu is not None and mtu != CANFD_MTU:
            raise HilError(f"CAN interface {spec.channel} has MTU {mtu} (classical CAN); the CAN FD profile needs "
                           f"MTU {CANFD_MTU}: hil vcan up --fd (or: sudo ip link set {spec.channel} down && "
                           f"sudo ip link set {spec.channel} mtu {CANFD_MTU} && sudo ip link set {spec.channel} up)")


def open_bus(spec: BusSpec, *, receive_own_messages: bool = False, fd: bool = False) -> can.BusABC:
    """Open one connection to the bus (one per node, plus one for the logger); ``fd``: for CAN FD frames."""
    check_available(spec, fd=fd)
    kwargs: dict = {}
    if spec.interface == "udp_multicast":
        kwargs.update(hop_limit=0, fd=fd)
    if spec.interface == "socketcan" and fd:
        kwargs.update(fd=True)
    if spec.interface == "virtual":
        kwargs.update(preserve_timestamps=False)
    try:
        return can.Bus(interface=spec.interface, channel=spec.channel,
                       receive_own_messages=receive_own_messages, **kwargs)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise HilError(f"cannot open bus {spec}: {detail}") from None


def consume_only(bus: can.BusABC, db, message_names) -> frozenset[int]:
    """The arbitration IDs a node consumes; on SocketCAN also installed as kernel receive filters.

    Elsewhere the node skips other IDs itself: python-can's software filters make
    ``recv(timeout=0)`` return None at the first frame they drop, which would stall a drain loop
    (and udp_multicast loops every node's own frames back to it).
    """
    ids = frozenset(db.get_message_by_name(name).frame_id for name in message_names)
    if type(bus).__module__.startswith("can.interfaces.socketcan"):
        bus.set_filters([{"can_id": frame_id, "can_mask": 0x7FF, "extended": False} for frame_id in sorted(ids)])
    return ids


def send_frame(bus: can.BusABC, arbitration_id: int, data: bytes, who: str, fd: bool = False) -> None:
    """Send one standard frame (``fd``: CAN FD with bit-rate switching); a bus error is a one-line HilError."""
    try:
        bus.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False, is_fd=fd,
                             bitrate_switch=fd))
    except can.CanError as exc:
        raise HilError(f"{who}: cannot send frame 0x{arbitration_id:03X}: {' '.join(str(exc).split())}") from None


def drain(bus: can.BusABC) -> list[can.Message]:
    """Every frame already waiting on ``bus``, without blocking."""
    messages = []
    while (message := bus.recv(timeout=0.0)) is not None:
        messages.append(message)
    return messages


def accepted_frames(messages, wanted: frozenset[int] | None) -> list[tuple[int, bytes]]:
    """``(id, bytes)`` of the standard-ID data frames among ``messages`` whose ID is in ``wanted`` (None: all).

    The acceptance filter of a node: what SocketCAN's kernel filters of :func:`consume_only` pass (standard
    IDs only; error and remote frames carry no data)."""
    return [(m.arbitration_id, bytes(m.data)) for m in messages
            if (wanted is None or m.arbitration_id in wanted)
            and not (m.is_extended_id or m.is_error_frame or m.is_remote_frame)]


# python-can's udp_multicast datagram (can.interfaces.udp_multicast.utils.pack_message): a msgpack map of 11
# entries whose first two are "timestamp" (a float64) and "arbitration_id"; the ID's encoding starts at byte 35
_UDP_HEAD = b"\x8b\xa9timestamp\xcb"
_UDP_ID_KEY = b"\xaearbitration_id"
_UDP_ID_AT = 35
# ... then, for a standard-ID data frame without a channel: the three flags False, channel nil, the DLC (a fixint),
# the data (bin 8), and is_fd / bitrate_switch / error_state_indicator (classical, or FD with bit-rate switch)
_UDP_FLAGS = b"\xaeis_extended_id\xc2\xafis_remote_frame\xc2\xaeis_error_frame\xc2\xa7channel\xc0\xa3dlc"
_UDP_FLAGS_LENGTH = len(_UDP_FLAGS)
_UDP_DATA_KEY = b"\xa4data\xc4"
_UDP_TAILS = {b"\xa5is_fd\xc2\xaebitrate_switch\xc2\xb5error_state_indicator\xc2": False,
              b"\xa5is_fd\xc3\xaebitrate_switch\xc3\xb5error_state_indicator\xc2": True}


def udp_data_frame(datagram: bytes) -> tuple[int, bytes, bool] | None:
    """``(id, data, fd)`` of a python-can udp_multicast datagram of a standard-ID data frame without a channel
    (classical, or FD with bit-rate switching), read at the fixed positions of python-can's msgpack layout;
    None for anything else (another kind of frame, another layout: then unpack it with msgpack).

    The same values msgpack and python-can's ``unpack_message`` give (``tests/hil/wire/test_frame_reader.py``),
    at a fraction of the cost: no dict, no key strings, no ``can.Message``."""
    try:
        if datagram[20:35] != _UDP_ID_KEY or datagram[:12] != _UDP_HEAD:
            return None
        tag = datagram[35]
        if tag < 0x80:
            arbitration_id, at = tag, 36
        elif tag == 0xCD:
            arbitration_id, at = (datagram[36] << 8) | datagram[37], 38
        elif tag == 0xCC:
            arbitration_id, at = datagram[36], 37
        else:
            return None
        flags_end = at + _UDP_FLAGS_LENGTH
        if datagram[at:flags_end] != _UDP_FLAGS or datagram[flags_end] >= 0x80 \
                or datagram[flags_end + 1:flags_end + 7] != _UDP_DATA_KEY:
            return None
        start = flags_end + 8
        length = datagram[flags_end + 7]
        end = start + length
        fd = _UDP_TAILS.get(datagram[end:])
        # python-can's Message check: a standard ID, DLC = the data's length, at most 8 bytes (64 for FD)
        if fd is None or arbitration_id >= 0x800 or datagram[flags_end] != length or length > (64 if fd else 8):
            return None
        return arbitration_id, datagram[start:end], fd
    except IndexError:
        return None


class FrameReader:
    """The frames a node consumes, read off its bus connection without blocking: ``(id, bytes)`` in arrival order.

    On python-can's ``udp_multicast`` bus (which has no kernel filter: every node reads every frame on the
    bus) it reads the socket itself, as an acceptance filter would: the arbitration ID is read from the
    datagram's fixed position and a frame of an ID the node does not consume is dropped there, before any
    object is built; a consumed one is unpacked (msgpack) straight into ``(id, bytes)``, without python-can's
    ``can.Message``. What it returns is what ``accepted_frames(drain(bus), wanted)`` returns for the same
    datagrams, except that a datagram python-can cannot unpack is dropped and counted in :attr:`undecodable`
    (python-can's ``recv`` raises on it) and an FD frame on a classical bus is dropped without ending the drain.
    Any other bus (``virtual``, SocketCAN, a :class:`hil.wire.faults.FaultyBus` wrapping any of them) is read
    with :func:`drain` and :func:`accepted_frames`.
    """

    def __init__(self, bus: can.BusABC, wanted: frozenset[int] | None):
        self.bus = bus
        self.wanted = wanted
        self.undecodable = 0     # udp_multicast datagrams that are no python-can frame
        self._recv = None
        self._size = 4096
        self._fd = True
        udp = udp_multicast_socket(bus)
        if udp is not None:
            self._recv, self._size = udp._socket.recv, udp.max_buffer
            self._fd = getattr(getattr(bus, "protocol", None), "name", "CAN_FD") == "CAN_FD"

    @classmethod
    def for_socket(cls, recv, wanted: frozenset[int] | None, fd: bool = True) -> "FrameReader":
        """A reader of a socket's ``recv(bufsize, flags)`` (python-can udp_multicast datagrams; benchmarks, tests)."""
        reader = cls.__new__(cls)
        reader.bus, reader.wanted, reader.undecodable = None, wanted, 0
        reader._recv, reader._size, reader._fd = recv, 4096, fd
        return reader

    def drain(self) -> list[tuple[int, bytes]]:
        """Every consumed frame already waiting, without blocking."""
        recv = self._recv
        if recv is None:
            return accepted_frames(drain(self.bus), self.wanted)
        import socket

        wanted, size, flags = self.wanted, self._size, socket.MSG_DONTWAIT
        head, id_key, at = _UDP_HEAD, _UDP_ID_KEY, _UDP_ID_AT
        frames = []
        while True:
            try:
                datagram = recv(size, flags)
            except BlockingIOError:
                return frames
            if wanted is not None and datagram[20:35] == id_key and datagram[:12] == head and len(datagram) > 37:
                tag = datagram[at]
                if tag < 0x80:
                    arbitration_id = tag
                elif tag == 0xCD:
                    arbitration_id = (datagram[at + 1] << 8) | datagram[at + 2]
                elif tag == 0xCC:
                    arbitration_id = datagram[at + 1]
                else:
                    arbitration_id = -1      # a 32-bit ID (extended): never a consumed standard ID
                if arbitration_id not in wanted:
                    continue
            plain = udp_data_frame(datagram)
            if plain is not None:
                if plain[2] and not self._fd:
                    continue                 # python-can drops an FD frame on a classical bus
                frame = plain[:2]
            else:
                frame = self._unpack(datagram)
            if frame is not None and (wanted is None or frame[0] in wanted):
                frames.append(frame)

    def _unpack(self, datagram: bytes) -> tuple[int, bytes] | None:
        """``(id, bytes)`` of a standard-ID data frame, or None (another kind of frame, or undecodable): python-can's
        own unpacking and check (``recv`` replaces the sender's timestamp by the receive time, so it is not checked)."""
        from can.interfaces.udp_multicast.utils import unpack_message

        try:
            message = unpack_message(datagram, replace={"timestamp": 0.0}, check=True)
        except Exception:   # noqa: BLE001 - whatever a datagram holds, it is no frame (python-can's recv raises)
            self.undecodable += 1
            return None
        if message.is_fd and not self._fd:
            return None          # python-can drops an FD frame on a classical bus
        frames = accepted_frames((message,), None)
        return frames[0] if frames else None


def udp_multicast_socket(bus: can.BusABC):
    """The multicast socket wrapper of python-can's own UdpMulticastBus (not a subclass or a wrapper), or None."""
    try:
        from can.interfaces.udp_multicast import UdpMulticastBus
    except ImportError:
        return None
    if type(bus) is not UdpMulticastBus:
        return None
    multicast = getattr(bus, "_multicast", None)
    if multicast is None or not hasattr(getattr(multicast, "_socket", None), "recv"):
        return None
    return multicast


LOGGER_RECEIVE_BUFFER_BYTES = 64 * 1024 * 1024   # the logger's socket buffer: seconds of a flooded bus


def _socket_of(bus: can.BusABC):
    """The OS socket under a python-can bus (SocketCAN, udp_multicast), or None (virtual: a queue)."""
    sock = getattr(bus, "socket", None)
    if sock is None:
        sock = getattr(getattr(bus, "_multicast", None), "_socket", None)
    return sock if hasattr(sock, "setsockopt") else None


def enlarge_receive_buffer(bus: can.BusABC, size_bytes: int = LOGGER_RECEIVE_BUFFER_BYTES) -> int | None:
    """Ask for a ``size_bytes`` kernel receive buffer on the bus's socket (SO_RCVBUFFORCE as root, past
    net.core.rmem_max; else SO_RCVBUF, capped by it); the size the kernel granted, None without a socket.

    The default buffer (~200 kB) holds ~150 udp_multicast datagrams: a reader that falls behind for a
    fraction of a second on a loaded machine loses frames in the kernel."""
    import socket

    sock = _socket_of(bus)
    if sock is None:
        return None
    force = getattr(socket, "SO_RCVBUFFORCE", 33)
    try:
        sock.setsockopt(socket.SOL_SOCKET, force, size_bytes)
    except OSError:
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size_bytes)
        except OSError:
            pass
    return int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))


def socket_drops(bus: can.BusABC) -> int | None:
    """Datagrams the kernel dropped at this bus's UDP socket (its receive buffer was full), from the
    ``drops`` column of /proc/net/udp{,6}; None where the kernel keeps no such count (SocketCAN, virtual)."""
    sock = _socket_of(bus)
    if sock is None or sock.type != 2:   # SOCK_DGRAM over IP only (a CAN_RAW socket is SOCK_RAW)
        return None
    try:
        inode = os.fstat(sock.fileno()).st_ino
    except OSError:
        return None
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) >= 13 and fields[9] == str(inode):
                return int(fields[-1])
    return None
