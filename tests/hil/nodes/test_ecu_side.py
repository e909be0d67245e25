"""EcuCore's hot-path layouts (laid out once from the DBC) read what the DBC mapping says, on both profiles."""
from __future__ import annotations

import pytest

from controller.brake_controller import Measurements
from hil.run.config import RunConfig
from hil.run.sim import build_cores
from hil.wire.dbc import resolve_dbc
from hil.wire.signals import rig_messages

TICKS = 60   # past the first frame of every input (BMS_Limits: 100 ms on FD, 100 ms classical)


def _cores_after(dbc: str, ticks: int, **options):
    plant, ecu = build_cores(RunConfig("emergency", dbc_file=str(resolve_dbc(dbc)), quantize=True, **options).load(),
                             exact=False)
    frames = []
    for _ in range(ticks):
        frames = ecu.compute(plant.tick, plant.time_s, plant.sense())
        plant.receive(frames)
        plant.apply()
        plant.advance()
    return plant, ecu, frames


@pytest.mark.parametrize("dbc", ["classical", "fd"])
def test_measurements_are_the_latest_frames_by_the_dbc_mapping(dbc):
    _, ecu, _ = _cores_after(dbc, TICKS)
    assert ecu._measurement_order is not None     # paper mode: the positional layout
    by_name = {}
    for name, mapping in rig_messages(ecu.codec.db).sensors(False).items():
        signals = ecu.supervisor.latest_frame(name).signals
        by_name.update({field: signals[signal] for signal, field in mapping.items()})
    expected = Measurements(**by_name)
    got = ecu._measurements()
    assert got == expected
    assert all(getattr(got, field) is not None for field in by_name)
    assert got.vehicle_speed_mps > 20.0 and got.brake_pedal > 0.0   # a braking car: real values, not defaults


@pytest.mark.parametrize("dbc", ["classical", "fd"])
def test_status_frames_carry_the_output_by_the_dbc_mapping(dbc):
    """Each status frame of the rotation, decoded, holds the controller output's fields (and Mode, FaultFlags)."""
    plant, ecu, _ = _cores_after(dbc, TICKS)
    rig = rig_messages(ecu.codec.db)
    seen = set()
    for _ in range(ecu.status_ticks):
        frames = ecu.compute(plant.tick, plant.time_s, plant.sense())
        plant.receive(frames)
        plant.apply()
        plant.advance()
        for arbitration_id, data in frames:
            message = ecu.codec.db.get_message_by_frame_id(arbitration_id)
            if message.name not in rig.status:
                continue
            seen.add(message.name)
            decoded = message.decode(data, decode_choices=False)
            for signal, field in rig.status[message.name].items():
                scale = message.get_signal_by_name(signal).scale
                assert decoded[signal] == pytest.approx(getattr(ecu.output, field), abs=scale), (message.name, signal)
            if message.name == rig.mode_message:
                assert decoded["Mode"] == int(ecu.output.mode) and decoded["FaultFlags"] == ecu.fault_flags
    assert seen == set(rig.status)
