"""AUTOSAR E2E Profile 2 as the DBC declares it: the alive counter's constants and a message's layout.

E2E Profile 2 (as laid out in the DBC): byte 0 = ``<Msg>_CRC``, byte 1 bits 0..3 = ``<Msg>_Counter``. The CRC is
CRC8H2F (poly 0x2F, init 0xFF, xor-out 0xFF) over bytes 1..DLC-1 followed by the data ID. The data ID is a plain
``int`` read from the message's ``E2E_DataID`` attribute: cantools only attaches ``Message.autosar.e2e`` for ARXML,
so a DBC ``Message`` cannot carry it. One data ID per message is used for every counter value (i.e. a Profile 2
DataIDList whose 16 entries are all equal). On an authenticated message the CRC covers the authentic PDU before
the SecOC trailer (:mod:`hil.wire.secoc`). The receiver's state machine is :func:`hil.wire.codec.check_sequence`.
"""
from __future__ import annotations

from dataclasses import dataclass

from cantools.database.can import Message

from hil.errors import HilError
from hil.wire.secoc import secoc_trailer

COUNTER_MODULUS = 16  # Profile 2 alive counter is 4 bit (AUTOSAR E2E spec, not a tunable)
# AUTOSAR E2E Profile 2 receiver configuration (the rig's contract, documented in the README):
# MaxDeltaCounter: a counter step of 2..3 (one or two frames lost, the most the 3-cycle freshness
# timeout tolerates) is OK-SOME-LOST and accepted; a larger step is WRONG-SEQUENCE: rejected, and
# the receiver resynchronises: it accepts again with the SYNC_FRAMES-th consecutive in-sequence
# frame (E2E_P02 SyncCounter). Every CRC-valid frame moves the reference counter, so a burst of
# forged frames with the right CRC cannot lock the genuine sender out: SYNC_FRAMES of its frames
# after the burst and it is back.
MAX_DELTA_COUNTER = 3
SYNC_FRAMES = 2


@dataclass(frozen=True)
class E2eLayout:
    """Profile 2 protection of one message, as declared in the DBC."""

    data_id: int
    crc_signal: str
    counter_signal: str
    length: int | None = None   # bytes of the authentic PDU the CRC covers (1..length-1); None: the frame


# (start, length) of CRC and Counter per byte order: byte 0, and byte 1 bits 0..3. A
# Motorola (big-endian) signal's start is its most significant bit.
_PROFILE2_POSITIONS = {"little_endian": (0, 8, 8, 4), "big_endian": (7, 8, 11, 4)}


def e2e_layout(message: Message) -> E2eLayout | None:
    """The message's E2E layout, or ``None`` for unprotected (rig-only) messages.

    A message is protected iff it has ``<Msg>_CRC`` and ``<Msg>_Counter``; it must then
    also set ``E2E_DataID`` explicitly (0..255, else :class:`HilError`), and both signals
    must be plain unsigned raw fields (scale 1, offset 0) at the Profile 2 positions.
    """
    crc_name, counter_name = f"{message.name}_CRC", f"{message.name}_Counter"
    names = {signal.name for signal in message.signals}
    attribute = message.dbc.attributes.get("E2E_DataID") if message.dbc else None
    if crc_name not in names and counter_name not in names:
        if attribute is not None:
            raise HilError(f"CAN message {message.name} has E2E_DataID but no CRC/Counter signals")
        return None
    if crc_name not in names or counter_name not in names:
        raise HilError(f"CAN message {message.name} needs both {crc_name} and {counter_name}")
    if attribute is None:
        raise HilError(f"CAN message {message.name} is E2E protected but sets no E2E_DataID")
    data_id = int(attribute.value)
    if not 0 <= data_id <= 0xFF:
        raise HilError(f"CAN message {message.name}: E2E_DataID {data_id} is not a byte (0..255)")
    crc = message.get_signal_by_name(crc_name)
    counter = message.get_signal_by_name(counter_name)
    if (crc.byte_order != counter.byte_order
            or (crc.start, crc.length, counter.start, counter.length)
            != _PROFILE2_POSITIONS[crc.byte_order]):
        raise HilError(f"CAN message {message.name}: CRC/Counter not at Profile 2 positions")
    for signal in (crc, counter):
        if signal.is_signed or signal.conversion.is_float or signal.scale != 1 or signal.offset != 0:
            raise HilError(f"CAN message {message.name}: {signal.name} must be an unsigned raw "
                           "field (scale 1, offset 0)")
    trailer = secoc_trailer(message)     # SecOC: the CRC covers the authentic PDU before the trailer
    if trailer is not None:
        return E2eLayout(data_id, crc_name, counter_name, trailer[0])
    return E2eLayout(data_id, crc_name, counter_name)
