"""Worst-case bus load of the DBC's periodic schedule (pure; no bus, no clock).

Classical CAN base frame (11-bit identifier), data frame with n data bytes:
47 fixed bits (SOF, ID, RTR, IDE, r0, DLC, CRC, delimiters, ACK, EOF, 3-bit
intermission) + 8n data bits + worst-case stuff bits floor((34 + 8n - 1) / 4)
over the 34 + 8n stuffable bits (Tindell/Davis formula).
"""
from __future__ import annotations

from dataclasses import dataclass

from cantools.database.can import Database

from hil.errors import HilError


def worst_case_frame_bits(dlc: int) -> int:
    """Bits on the wire for one classical standard-ID frame of ``dlc`` bytes, worst-case stuffing."""
    if not 0 <= dlc <= 8:
        raise HilError(f"classical CAN DLC must be 0..8, got {dlc}")
    return 8 * dlc + 47 + (34 + 8 * dlc - 1) // 4


def bitrate_bps(db: Database) -> int:
    """Bus bitrate [bit/s] from the DBC (``Baudrate`` attribute)."""
    for bus in db.buses:
        if bus.baudrate:
            return int(bus.baudrate)
    attribute = db.dbc.attributes.get("Baudrate") if db.dbc else None
    if attribute is None:
        raise HilError("DBC declares no bitrate (Baudrate attribute)")
    return int(attribute.value)


@dataclass(frozen=True)
class BusLoadRow:
    frame_id: int
    name: str
    dlc: int
    cycle_ms: float
    frame_bits: int
    bits_per_s: float
    load_pct: float


@dataclass(frozen=True)
class BusLoad:
    bitrate_bps: int
    rows: tuple[BusLoadRow, ...]           # periodic messages, by frame ID
    event_messages: tuple[str, ...]        # messages without a cycle time (not counted)
    total_bits_per_s: float
    total_load_pct: float


def compute_bus_load(db: Database) -> BusLoad:
    """Worst-case load of every message with a ``GenMsgCycleTime`` at the DBC bitrate."""
    rate = bitrate_bps(db)
    rows = []
    events = []
    for message in sorted(db.messages, key=lambda m: m.frame_id):
        if message.is_extended_frame or message.is_fd:
            raise HilError(f"{message.name}: only classical standard-ID frames are supported")
        if not message.cycle_time:
            events.append(message.name)
            continue
        bits = worst_case_frame_bits(message.length)
        bits_per_s = bits * 1000.0 / message.cycle_time
        rows.append(BusLoadRow(message.frame_id, message.name, message.length,
                               float(message.cycle_time), bits, bits_per_s,
                               100.0 * bits_per_s / rate))
    total = sum(row.bits_per_s for row in rows)
    return BusLoad(rate, tuple(rows), tuple(events), total, 100.0 * total / rate)


def format_bus_load(load: BusLoad) -> str:
    lines = [f"{'id':>5}  {'message':<24} {'dlc':>3} {'cycle ms':>8} {'bits':>5} {'bit/s':>9} {'load %':>7}"]
    for row in load.rows:
        lines.append(f"0x{row.frame_id:03X}  {row.name:<24} {row.dlc:>3} {row.cycle_ms:>8g} "
                     f"{row.frame_bits:>5} {row.bits_per_s:>9.0f} {row.load_pct:>7.2f}")
    lines.append(f"{'':5}  {'total':<24} {'':>3} {'':>8} {'':>5} {load.total_bits_per_s:>9.0f} "
                 f"{load.total_load_pct:>7.2f}")
    lines.append(f"bitrate {load.bitrate_bps} bit/s; worst-case bit stuffing, 11-bit IDs")
    if load.event_messages:
        lines.append("event-driven (not counted): " + ", ".join(load.event_messages))
    return "\n".join(lines)
