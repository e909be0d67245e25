"""The plant's sensor schedule (hil/nodes/plant_side.py): each sensor message at its DBC cycle, at phase 0 unless a
phase is given (the experiment of benchmarks/bench_frame_phases.py)."""
from __future__ import annotations

from pathlib import Path

import pytest

from hil.errors import HilError
from hil.nodes.plant_side import SensorFramer, sensor_schedule
from hil.run.config import RunConfig
from hil.run.sim import build_cores
from hil.wire.dbc import default_dbc_path

FD = str(Path(default_dbc_path()).with_name("brake_hil_fd.dbc"))


def _sent(framer, plant, ticks: int) -> dict[str, list[int]]:
    names = {m.frame_id: m.name for m in plant.codec.db.messages}
    sent: dict[str, list[int]] = {}
    for tick in range(ticks):
        for frame_id, _data in framer.frames(tick, plant.values):
            sent.setdefault(names[frame_id], []).append(tick)
    return sent


def test_unit_each_message_goes_at_its_cycle_and_phase():
    setup = RunConfig("emergency", dbc_file=FD).load()
    plant, _ecu = build_cores(setup, exact=False)
    plant.sense()   # the plant's measurement values exist
    schedule = sensor_schedule(setup.db, setup.settings.control_period_s)
    assert schedule == plant.schedule and schedule["BMS_PackStatus"] == 20 and schedule["SNS_ChassisFast"] == 1
    rig = _sent(SensorFramer(schedule, plant.codec), plant, 200)
    for name, period in schedule.items():
        assert rig[name] == list(range(0, 200, period)), name
    staggered = _sent(SensorFramer(schedule, plant.codec, {"BMS_PackStatus": 3, "BMS_Limits": 107}), plant, 200)
    assert staggered["BMS_PackStatus"] == list(range(3, 200, 20))
    assert staggered["BMS_Limits"] == [7, 107]          # the phase is taken modulo the period
    assert staggered["DRV_Pedals"] == rig["DRV_Pedals"] and staggered["SNS_ChassisFast"] == rig["SNS_ChassisFast"]


def test_unit_a_phase_for_a_message_not_scheduled_is_refused():
    setup = RunConfig("emergency", dbc_file=FD).load()
    plant, _ecu = build_cores(setup, exact=False)
    with pytest.raises(HilError, match="frame offsets: EBCM_Status is no scheduled sensor message"):
        SensorFramer(plant.schedule, plant.codec, {"EBCM_Status": 1})
