"""The frames an ECU core receives in one closed loop, recorded for replay into fresh cores (the ECU benchmarks)."""
from __future__ import annotations


def record_ecu_frames(setup) -> list[tuple[int, float, list]]:
    """``(tick, now_s, frames)`` of every ``EcuCore.compute`` call in one ``hil sim`` loop of ``setup``."""
    from hil.nodes.tick import run_ticks
    from hil.run.sim import build_cores

    plant, ecu = build_cores(setup, exact=False)
    recorded = []

    class Recorder:
        def compute(self, tick, now_s, frames):
            frames = list(frames)
            recorded.append((tick, now_s, frames))
            return ecu.compute(tick, now_s, frames)

        def row(self):
            return ecu.row()

    run_ticks(plant, Recorder())
    return recorded
