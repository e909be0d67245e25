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
