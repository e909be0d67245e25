"""Faults in a run: the realtime ECU's bus behind the fault layer, the node faults of the single-thread lockstep loop,
and a faulted run for the tests.

A run's fault plan (:class:`hil.wire.faultspec.FaultPlan`) sends frame faults into the fault layer between the
nodes (:mod:`hil.wire.faults`), sensor faults into the plant's sensor model
(:func:`plant.sensors.apply_sensor_faults`), and node faults into the run loop (:class:`FaultyEcu` and the plant
freeze of :class:`NodeFaultLink`).

Node faults (single-thread lockstep): ``kill`` - from T on the ECU computes and sends nothing (it
has left its loop: ``ecu_exit`` 1); ``freeze=D`` - from T for D the ECU neither reads nor sends (the
frames it would have read are lost), then it goes on from its state; ``restart`` - at T the ECU
starts afresh (new controller state, new alive counters: its receivers resynchronise); plant
``freeze=D`` - for D the plant sends no sensor frame and takes in no command (its physics goes on
under its own supervision, i.e. its safe state once the commands are stale).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hil.errors import HilError
from hil.wire.faults import FaultLayer, FaultLink, FaultyBus
from hil.wire.faultspec import FaultPlan, FaultSpec


def wrap_in_faults(bus, bus_spec, config, db):
    """The ECU's bus behind the fault layer of ``config``'s frame faults (the bus itself without any): a realtime
    ECU node (``hil ecu``, ``hil run`` over threads). Node faults are refused here, in one line: they run in the
    single-thread lockstep (:class:`FaultyEcu`) or over processes (:mod:`hil.run.nodefaults`)."""
    plan = FaultPlan.of(config.faults, config.faults_seed)
    if plan.node:
        raise HilError(f"--fault {plan.node[0].text!r}: node faults run in the single-thread lockstep only "
                       "(`hil run --bus virtual --clock lockstep`)")
    if not plan.frame:
        return bus
    return FaultyBus(bus, FaultLayer(db, plan.frame, plan.seed), loops_back=bus_spec.interface == "udp_multicast")


class FaultyEcu:
    """An :class:`hil.nodes.ecu_side.EcuCore` under node faults (the run loop's side of them)."""

    def __init__(self, make_core, faults: tuple[FaultSpec, ...]):
        self._make = make_core
        self.core = make_core()
        self.faults = tuple(f for f in faults if f.target == "ecu")
        self.exited_at_s: float | None = None
        self.restarts = 0
        self.frozen_ticks = 0
        self._restarted: set[FaultSpec] = set()

    def __getattr__(self, name):
        return getattr(self.core, name)

    def compute(self, tick: int, now_s: float, frames):
        for fault in self.faults:
            start = fault.window[0]
            if fault.mode == "kill" and now_s >= start:
                if self.exited_at_s is None:
                    self.exited_at_s = now_s
                return []
            if fault.mode == "freeze" and start <= now_s < start + fault.delay_s:
                self.frozen_ticks += 1
                return []
            if fault.mode == "restart" and now_s >= start and fault not in self._restarted:
                self._restarted.add(fault)
                previous = self.core
                self.core = self._make()
                self.core.output = previous.output
                self.restarts += 1
        return self.core.compute(tick, now_s, frames)

    def row(self):
        return self.core.row()

    def stats(self) -> dict:
        return {**self.core.stats(), "ecu_exit_s": self.exited_at_s, "restarts": self.restarts,
                "frozen_ticks": self.frozen_ticks}


class NodeFaultLink(FaultLink):
    """The fault link of the single-thread lockstep with the plant's freeze."""

    def __init__(self, layer: FaultLayer, faults: tuple[FaultSpec, ...]):
        super().__init__(layer)
        self.freezes = tuple(f for f in faults if f.target == "plant" and f.mode == "freeze")
        self.frozen_ticks = 0

    def _plant_frozen(self, now_s: float) -> bool:
        return any(f.window[0] <= now_s < f.window[0] + f.delay_s for f in self.freezes)

    def to_ecu(self, now_s: float, frames):
        if self._plant_frozen(now_s):
            self.frozen_ticks += 1
            frames = []
        return super().to_ecu(now_s, frames)

    def to_plant(self, now_s: float, frames):
        delivered = super().to_plant(now_s, frames)
        return [] if self._plant_frozen(now_s) else delivered


def build_faulty_cores(setup, plan: FaultPlan, *, exact: bool = False):
    """(plant core, ECU, link) of a single-thread lockstep run under ``plan``."""
    from hil.nodes.ecu_side import EcuCore
    from hil.nodes.plant_side import PlantCore

    config = setup.config
    plant = PlantCore(setup.vehicle, setup.settings, setup.db, config.make_codec(setup.db, exact=exact))
    make = lambda: EcuCore(setup.db, setup.controller, config.make_codec(setup.db, exact=exact),   # noqa: E731
                           compiled=config.ecu_jit)
    ecu = FaultyEcu(make, plan.node) if plan.node else make()
    link = NodeFaultLink(FaultLayer(setup.db, plan.frame, plan.seed), plan.node)
    return plant, ecu, link


@dataclass
class FaultedRun:
    """A faulted run with the ECU's and the plant's reaction per tick."""

    summary: dict
    trace: dict
    t: np.ndarray               # simulated time of each tick [s]
    ecu_safe: np.ndarray        # the ECU in its safe state after that tick
    plant_safe: np.ndarray      # the plant applied its own safe state on that tick
    ecu_stats: dict
    layer_counts: dict
    period_s: float

    def first(self, which: np.ndarray, after_s: float) -> float | None:
        """The first tick time >= after_s where ``which`` holds."""
        hits = np.flatnonzero(which & (self.t >= after_s - 1e-9))
        return float(self.t[hits[0]]) if len(hits) else None

    def last(self, which: np.ndarray) -> float | None:
        hits = np.flatnonzero(which)
        return float(self.t[hits[-1]]) if len(hits) else None


def faulted_run(*specs: str, surface: str = "dry", seed: int = 1, scenario: str = "emergency",
                dbc: str | None = None, estimation: bool = False) -> FaultedRun:
    """The single-thread lockstep run of ``scenario`` under ``specs`` (fault grammar, seeded by ``seed``), with
    the ECU's and the plant's safe state at every tick (the fault tests and scripts/fault_reactions_table.py);
    ``estimation``: the ECU estimates V and the road (``--estimation on``)."""
    from hil.nodes.tick import run_ticks
    from hil.run.config import RunConfig
    from hil.run.metadata import run_summary
    from hil.wire.faultspec import parse_fault

    faults = tuple(parse_fault(spec) for spec in specs)
    config = RunConfig(scenario, dbc_file=dbc, estimation=estimation).replace(surface=surface, seed=seed,
                                                                             faults=faults, fault_seed=seed)
    setup = config.load()
    plant, ecu, link = build_faulty_cores(setup, FaultPlan.of(faults, seed))
    t, ecu_safe, plant_safe = [], [], []
    seen = [0]

    def on_tick(now_s, _speed, _distance):
        t.append(now_s)
        ecu_safe.append(bool(ecu.in_safe_state))
        plant_safe.append(plant.safe_state_ticks > seen[0])
        seen[0] = plant.safe_state_ticks

    trace = run_ticks(plant, ecu, on_tick=on_tick, link=link)
    return FaultedRun(run_summary(setup, trace), trace, np.array(t), np.array(ecu_safe), np.array(plant_safe),
                      ecu.stats(), link.layer.stats()["counts"], setup.settings.control_period_s)
