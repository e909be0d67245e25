"""Worst-case bus load of the DBC's periodic schedule (pure; no bus, no clock).

Classical CAN base frame (11-bit identifier), data frame with n data bytes:
47 fixed bits (SOF, ID, RTR, IDE, r0, DLC, CRC, delimiters, ACK, EOF, 3-bit
intermission) + 8n data bits + worst-case stuff bits floor((34 + 8n - 1) / 4)
over the 34 + 8n stuffable bits (Tindell/Davis formula).

CAN FD base frame with bit-rate switching (ISO 11898-1:2015), n data bytes, nominal rate R_n
(``Baudrate``), data rate R_d (``BaudrateCANFD``)::

    t = (17 + S_a + 13) / R_n  +  (5 + 8n + S_d + 4 + C + F) / R_d

* at R_n: 17 arbitration bits (SOF, 11 ID, RRS, IDE, FDF, res, BRS) and the 13 bits after the
  CRC (CRC delimiter, ACK slot, ACK delimiter, 7 EOF, 3 intermission);
* at R_d: ESI and the 4-bit DLC, the 8n data bits, the 4-bit stuff count (3-bit Gray count and
  parity), the CRC of C = 17 bits (n <= 16) or 21 bits (n > 16), and its F fixed stuff bits, one
  before the stuff count and one after every 4 bits of stuff count and CRC: F = 6 (CRC-17) or 7
  (CRC-21), whatever the data;
* dynamic stuff bits, worst case, over the 22 + 8n bits from SOF to the end of the data field:
  S = floor((22 + 8n - 1) / 4); at most S_a = floor((17 - 1) / 4) = 4 of them fall in the
  arbitration phase, and the worst case (the slow rate) puts them there: S_d = S - 4.

A frame's share of the bus is t / cycle time; a row's ``bits_per_s`` is that share times R_n
(nominal-rate equivalent bits), so ``load_pct = 100 * bits_per_s / R_n`` for both formats.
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


FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
FD_ARBITRATION_BITS = 17       # SOF, 11-bit ID, RRS, IDE, FDF, res, BRS (nominal rate)
FD_TAIL_BITS = 13              # CRC delimiter, ACK slot, ACK delimiter, 7 EOF, 3 intermission (nominal)


def fd_frame_bits(length: int) -> tuple[int, int]:
    """(bits at the nominal rate, bits at the data rate) of one FD base frame of ``length`` bytes, worst case."""
    if length not in FD_LENGTHS:
        raise HilError(f"CAN FD data length must be one of {', '.join(map(str, FD_LENGTHS))}, got {length}")
    stuff = (FD_ARBITRATION_BITS + 5 + 8 * length - 1) // 4
    stuff_arbitration = (FD_ARBITRATION_BITS - 1) // 4
    crc_bits, fixed_stuff = (17, 6) if length <= 16 else (21, 7)
    nominal = FD_ARBITRATION_BITS + stuff_arbitration + FD_TAIL_BITS
    data = 5 + 8 * length + (stuff - stuff_arbitration) + 4 + crc_bits + fixed_stuff
    return nominal, data


def fd_frame_time_s(length: int, nominal_bps: float, data_bps: float) -> float:
    """Worst-case time on the bus [s] of one FD frame with bit-rate switching."""
    nominal, data = fd_frame_bits(length)
    return nominal / nominal_bps + data / data_bps


def data_bitrate_bps(db: Database) -> int | None:
    """The CAN FD data-phase bit rate [bit/s] (``BaudrateCANFD`` attribute), None when the DBC has none."""
    attribute = db.dbc.attributes.get("BaudrateCANFD") if db.dbc else None
    return None if attribute is None else int(attribute.value)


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
    dlc: int                 # data bytes
    cycle_ms: float
    frame_bits: int          # all bits of the frame (FD: nominal + data phase)
    bits_per_s: float        # nominal-rate equivalent (see the module docstring)
    load_pct: float
    fd: bool = False
    frame_time_us: float = 0.0


@dataclass(frozen=True)
class BusLoad:
    bitrate_bps: int                       # nominal rate
    rows: tuple[BusLoadRow, ...]           # periodic messages, by frame ID
    event_messages: tuple[str, ...]        # messages without a cycle time (not counted)
    total_bits_per_s: float
    total_load_pct: float
    data_bitrate_bps: int | None = None    # FD data phase (with bit-rate switching)
    not_sent: tuple[str, ...] = ()         # periodic messages the run's mode does not send (not counted)


def unsent_sensor_messages(db: Database, estimation: bool) -> frozenset[str]:
    """The plant's sensor messages a run does not send: the accelerometer in the paper mode, the reference-speed
    message with ``estimation`` (:meth:`hil.wire.signals.RigMessages.sensors`)."""
    from hil.wire.signals import rig_messages

    rig = rig_messages(db)
    return frozenset((set(rig.sensors(False)) | set(rig.sensors(True))) - set(rig.sensors(estimation)))


def compute_bus_load(db: Database, exclude: frozenset[str] = frozenset()) -> BusLoad:
    """Worst-case load of every message with a ``GenMsgCycleTime`` at the DBC bitrate(s); the messages named
    in ``exclude`` (not sent in the run's mode, :func:`unsent_sensor_messages`) are listed, not counted."""
    rate = bitrate_bps(db)
    data_rate = data_bitrate_bps(db)
    rows = []
    events = []
    not_sent = []
    for message in sorted(db.messages, key=lambda m: m.frame_id):
        if message.is_extended_frame:
            raise HilError(f"{message.name}: only standard (11-bit) identifiers are supported")
        if message.is_fd and data_rate is None:
            raise HilError(f"{message.name}: a CAN FD frame, but the DBC declares no data bit rate (BaudrateCANFD)")
        if not message.cycle_time:
            events.append(message.name)
            continue
        if message.name in exclude:
            not_sent.append(message.name)
            continue
        if message.is_fd:
            nominal, data = fd_frame_bits(message.length)
            time_s = nominal / rate + data / data_rate
            bits = nominal + data
        else:
            bits = worst_case_frame_bits(message.length)
            time_s = bits / rate
        bits_per_s = time_s * rate * 1000.0 / message.cycle_time
        rows.append(BusLoadRow(message.frame_id, message.name, message.length,
                               float(message.cycle_time), bits, bits_per_s,
                               100.0 * bits_per_s / rate, message.is_fd, time_s * 1e6))
    total = sum(row.bits_per_s for row in rows)
    fd = any(row.fd for row in rows) or any(m.is_fd for m in db.messages)
    return BusLoad(rate, tuple(rows), tuple(events), total, 100.0 * total / rate, data_rate if fd else None,
                   tuple(not_sent))


def format_bus_load(load: BusLoad) -> str:
    lines = [f"{'id':>5}  {'message':<24} {'dlc':>3} {'cycle ms':>8} {'bits':>5} {'us':>7} {'bit/s':>9} {'load %':>7}"]
    for row in load.rows:
        lines.append(f"0x{row.frame_id:03X}  {row.name:<24} {row.dlc:>3} {row.cycle_ms:>8g} "
                     f"{row.frame_bits:>5} {row.frame_time_us:>7.1f} {row.bits_per_s:>9.0f} {row.load_pct:>7.2f}")
    lines.append(f"{'':5}  {'total':<24} {'':>3} {'':>8} {'':>5} {'':>7} {load.total_bits_per_s:>9.0f} "
                 f"{load.total_load_pct:>7.2f}")
    if load.data_bitrate_bps is None:
        lines.append(f"bitrate {load.bitrate_bps} bit/s; worst-case bit stuffing, 11-bit IDs")
    else:
        lines.append(f"CAN FD: nominal {load.bitrate_bps} bit/s, data {load.data_bitrate_bps} bit/s (bit-rate "
                     "switching); worst-case bit stuffing incl. the fixed stuff bits of the CRC field, 11-bit IDs; "
                     "bit/s = nominal-rate equivalent")
    if load.event_messages:
        lines.append("event-driven (not counted): " + ", ".join(load.event_messages))
    if load.not_sent:
        lines.append("not sent in this mode (not counted): " + ", ".join(load.not_sent))
    return "\n".join(lines)
