"""Protocol constants of the rig bus, read from the DBC's value tables (``VAL_``).

Why: the nodes compare decoded signals with protocol values (RunState Run/Stop, the AckTick
that announces a ready ECU, the FaultFlags bits, the EBCM modes). Reading them from the
DBC keeps the DBC the single source of truth: a renumbered value table changes the code's
constants with it, and a table that lost a label fails at start-up with one line naming the
DBC file, instead of a node silently comparing against a stale number.

Where each constant lives (message.signal: labels; the message names of the classical profile --
the messages are found by the signals they carry, :func:`hil.wire.signals.rig_messages`):

* ``RIG_Sync.RunState``: ``Idle``, ``Run``, ``Stop``
* ``EBCM_SyncAck.AckTick``: ``Ready``
* ``EBCM_Status.FaultFlags``: ``InputStale``, ``CrcError``, ``CounterJump``,
  ``InputOutOfRange`` -- single-bit masks of a bitfield (a frame carries their OR)
* ``EBCM_Status.Mode``: every label, named as ``controller.brake_controller.Mode``'s members
"""
from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

from cantools.database.can import Database

from hil.errors import HilError
from hil.wire.dbc import dbc_label, get_message


@dataclass(frozen=True)
class ProtocolConstants:
    """Values of the rig protocol as the DBC defines them (raw signal values)."""

    run_state_idle: int
    run_state_run: int
    run_state_stop: int
    ready_tick: int                 # EBCM_SyncAck.AckTick of an ECU waiting for its first tick
    fault_input_stale: int          # FaultFlags bit masks
    fault_crc_error: int
    fault_counter_jump: int
    fault_input_out_of_range: int
    modes: Mapping[str, int]        # EBCM_Status.Mode label -> value

    @classmethod
    def from_dbc(cls, db: Database) -> ProtocolConstants:
        """Read every constant from ``db``'s value tables; a missing one is a one-line HilError."""
        from hil.wire.signals import rig_messages

        rig = rig_messages(db)
        sync, ack, status = rig.sync, rig.sync_ack, rig.mode_message
        run_state = _value_table(db, sync, "RunState")
        ready = _value_table(db, ack, "AckTick")
        faults = _value_table(db, status, "FaultFlags")
        modes = _value_table(db, status, "Mode")
        fault_names = ("InputStale", "CrcError", "CounterJump", "InputOutOfRange")
        masks = [_label(db, f"{status}.FaultFlags", faults, name) for name in fault_names]
        for name, mask in zip(fault_names, masks):
            if mask <= 0 or mask & (mask - 1):
                raise HilError(f"{dbc_label(db)}: {status}.FaultFlags {name} = {mask} is not a single bit")
        if len(set(masks)) != len(masks):
            raise HilError(f"{dbc_label(db)}: {status}.FaultFlags bits are not distinct")
        return cls(
            run_state_idle=_label(db, f"{sync}.RunState", run_state, "Idle"),
            run_state_run=_label(db, f"{sync}.RunState", run_state, "Run"),
            run_state_stop=_label(db, f"{sync}.RunState", run_state, "Stop"),
            ready_tick=_label(db, f"{ack}.AckTick", ready, "Ready"),
            fault_input_stale=masks[0],
            fault_crc_error=masks[1],
            fault_counter_jump=masks[2],
            fault_input_out_of_range=masks[3],
            modes=MappingProxyType(dict(modes)),
        )


def _value_table(db: Database, message_name: str, signal_name: str) -> dict[str, int]:
    """The signal's VAL_ table as label -> raw value."""
    message = get_message(db, message_name)
    signal = next((s for s in message.signals if s.name == signal_name), None)
    if signal is None:
        raise HilError(f"{dbc_label(db)}: CAN message {message_name} has no signal {signal_name}")
    if not signal.choices:
        raise HilError(f"{dbc_label(db)}: {message_name}.{signal_name} has no value table (VAL_)")
    table: dict[str, int] = {}
    for value, label in signal.choices.items():
        if str(label) in table:
            raise HilError(f"{dbc_label(db)}: {message_name}.{signal_name} value table repeats "
                           f"label {str(label)!r}")
        table[str(label)] = int(value)
    return table


def _label(db: Database, where: str, table: Mapping[str, int], label: str) -> int:
    try:
        return table[label]
    except KeyError:
        raise HilError(f"{dbc_label(db)}: {where} value table has no label {label!r}") from None
