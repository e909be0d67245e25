"""Protocol constants come from the DBC's value tables, and agree with the controller."""
from __future__ import annotations

import dataclasses

import pytest

from controller.brake_controller import Mode
from hil.errors import HilError
from hil.wire.dbc import default_dbc_path, load_dbc
from hil.wire.protocol import ProtocolConstants

DB = load_dbc()


def test_controller_modes_equal_the_dbc_mode_table():
    """Fails if either the controller's Mode enum or EBCM_Status.Mode's VAL_ table changes alone."""
    constants = ProtocolConstants.from_dbc(DB)
    assert dict(constants.modes) == {mode.name: mode.value for mode in Mode}
    choices = DB.get_message_by_name("EBCM_Status").get_signal_by_name("Mode").choices
    assert {int(value): str(label) for value, label in choices.items()} == {mode.value: mode.name for mode in Mode}


def test_constants_read_as_the_protocol_defines_them():
    constants = ProtocolConstants.from_dbc(DB)
    assert (constants.run_state_idle, constants.run_state_run, constants.run_state_stop) == (0, 1, 2)
    assert constants.ready_tick == 0xFFFFFFFF == (1 << 32) - 1
    faults = (constants.fault_input_stale, constants.fault_crc_error, constants.fault_counter_jump,
              constants.fault_input_out_of_range)
    assert faults == (0x1, 0x2, 0x4, 0x8)
    with pytest.raises(dataclasses.FrozenInstanceError):
        constants.run_state_run = 3
    with pytest.raises(TypeError):
        constants.modes["INIT"] = 7


def test_fault_bits_fit_the_fault_field():
    constants = ProtocolConstants.from_dbc(DB)
    field = DB.get_message_by_name("EBCM_Status").get_signal_by_name("FaultFlags")
    every = (constants.fault_input_stale | constants.fault_crc_error | constants.fault_counter_jump
             | constants.fault_input_out_of_range)
    assert every < 1 << field.length and every <= field.maximum


def _edited_dbc(tmp_path, old: str, new: str):
    text = default_dbc_path().read_text()
    assert old in text
    path = tmp_path / "edited.dbc"
    path.write_text(text.replace(old, new))
    return load_dbc(path)


@pytest.mark.parametrize("old, new, message", [
    ('VAL_ 2033 AckTick 4294967295 "Ready" ;\n', "", "EBCM_SyncAck.AckTick has no value table"),
    ('1 "Run" 2 "Stop"', '1 "Go" 2 "Stop"', "RIG_Sync.RunState value table has no label 'Run'"),
    ('4 "CounterJump"', '6 "CounterJump"', "FaultFlags CounterJump = 6 is not a single bit"),
    ('8 "InputOutOfRange"', '8 "InputOutOfRange" 16 "CrcError"', "repeats label 'CrcError'"),
])
def test_missing_or_bad_table_is_one_line_naming_the_file(tmp_path, old, new, message):
    db = _edited_dbc(tmp_path, old, new)
    with pytest.raises(HilError) as info:
        ProtocolConstants.from_dbc(db)
    text = str(info.value)
    assert text.startswith(f"DBC file {tmp_path / 'edited.dbc'}: ") and message in text
    assert "\n" not in text
