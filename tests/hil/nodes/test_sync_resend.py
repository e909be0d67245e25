"""Lockstep over a bus: a forged RIG_Sync with the right CRC and the next alive counter makes the plant's
genuine sync of the next tick fail E2E (REPEATED) at the ECU. The plant sends that sync again after
SYNC_RESEND_S without an ack (the next counter: accepted), the ECU answers a tick it computed already with
its ack again, and the run goes on: the forged frame costs one resend interval, not the run, and the
trace is bit for bit the unforged run's."""
from __future__ import annotations

import itertools
import threading
import time

import can

from hil.nodes.ecu_node import EcuNode
from hil.nodes.plant_node import PlantNode
from hil.nodes.tick import run_ticks
from hil.run.config import RunConfig
from hil.run.sim import build_cores
from hil.wire.bus import BusSpec, open_bus
from hil.wire.codec import FrameCodec
from hil.wire.dbc import get_message
from hil.wire.protocol import ProtocolConstants
from hil.wire.signals import rig_messages

_channels = itertools.count()
FORGED_AFTER_TICKS = (300, 301, 900)


class _Forger(can.BusABC):
    """The plant's bus connection; after the plant's RIG_Sync of a chosen tick a third node puts a forged one
    on the bus at once: the same tick, the right CRC, the genuine frame's alive counter + 1."""

    def __init__(self, bus, third, db):
        self._bus, self._third, self.forged = bus, third, 0
        self._sync = rig_messages(db).sync
        self._sync_id = get_message(db, self._sync).frame_id
        self._reader, self._writer = FrameCodec(db), FrameCodec(db)
        self._run = ProtocolConstants.from_dbc(db).run_state_run
        self.channel_info = "forger"
        super().__init__(channel="forger")

    def send(self, msg, timeout=None):
        self._bus.send(msg, timeout)
        if msg.arbitration_id != self._sync_id:
            return
        genuine = self._reader.decode(msg.arbitration_id, bytes(msg.data), 0.0)
        tick = int(genuine.signals["SyncTick"])
        if tick in FORGED_AFTER_TICKS and genuine.signals["RunState"] == self._run:
            arbitration_id, data = self._writer.encode(self._sync, {"SyncTick": tick, "RunState": self._run},
                                                       counter=(genuine.counter + 1) % 16)
            self._third.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False))
            self.forged += 1

    def _recv_internal(self, timeout):
        return self._bus._recv_internal(timeout)

    def shutdown(self):
        super().shutdown()


def test_a_forged_sync_costs_a_resend_not_the_run():
    setup = RunConfig("emergency").load()
    spec = BusSpec("virtual", f"resend-{next(_channels)}", "test")
    ecu_bus, plant_bus, third = open_bus(spec), open_bus(spec), open_bus(spec)
    forger = _Forger(plant_bus, third, setup.db)
    ecu = EcuNode(ecu_bus, setup.db, setup.controller, codec=setup.config.make_codec(setup.db))
    plant = PlantNode(forger, setup.db, setup.vehicle, setup.settings, codec=setup.config.make_codec(setup.db))
    errors = []

    def ecu_main():
        try:
            ecu.run(None, None, 10.0)
        except BaseException as exc:   # reported below
            errors.append(exc)

    thread = threading.Thread(target=ecu_main, daemon=True)
    thread.start()
    started = time.monotonic()
    try:
        plant.run(None, None, 10.0)
        thread.join(timeout=10.0)
    finally:
        for bus in (ecu_bus, plant_bus, third):
            bus.shutdown()
    wall_s = time.monotonic() - started
    assert not errors and not thread.is_alive()
    assert forger.forged == len(FORGED_AFTER_TICKS)
    stats = plant.stats_dict()
    # the genuine syncs after the forged ones were refused as REPEATED and sent again (measured: 2 resends; a
    # tick slower than the resend interval on a loaded machine could add one, answered by the ECU's re-ack)
    assert ecu.codec.rx["RIG_Sync"].repeated >= 2
    assert 2 <= stats["sync_resends"] <= len(FORGED_AFTER_TICKS) + 2
    assert ecu.end_reason.startswith("plant's Stop after tick")
    assert wall_s < 60.0   # without the resend the plant waited 60 s for the first ack and failed (HilError)
    reference_plant, reference_ecu = build_cores(setup, exact=False)
    reference = run_ticks(reference_plant, reference_ecu)
    assert plant.core.tick == reference_plant.tick
    assert plant.core.side.state == reference_plant.side.state   # bit for bit the unforged run
