"""`hil sim`: the closed loop with no bus, the reference every bus run is judged against.

The same plant and controller step functions as the bus nodes, on the same DBC schedule (each
sensor message is sampled at its GenMsgCycleTime, the controller runs at the command frames'
cycle time). With ``quantize=True`` every value also passes through the DBC encoding, exactly as
on the wire, so a lockstep bus run must reproduce it bit for bit.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from controller.params import ControllerParams
from hil.nodes.ecu_side import EcuSide, controller_trace_columns
from hil.wire.codec import FrameCodec
from hil.run.metadata import run_summary
from hil.nodes.plant_side import PlantSide, RunSettings, due_messages, plant_trace_columns, sensor_fields, sensor_schedule
from hil.run.runlog import TRACE_COLUMNS
from hil.wire.signals import COMMAND_MESSAGES, SENSOR_MESSAGES, fields_from_signals, signals_from_fields
from plant.params import VehicleParams


@dataclass
class SimResult:
    trace: dict[str, np.ndarray]
    summary: dict


def run_closed_loop(vehicle: VehicleParams, controller: ControllerParams, settings: RunSettings, db, *,
                    quantize: bool = False, on_tick: Callable[[float, float, float], None] | None = None) -> SimResult:
    """Run one scenario to its end condition and summarise it."""
    schedule = sensor_schedule(db, settings.control_period_s)
    codec = FrameCodec(db)
    plant = PlantSide(vehicle, settings)
    ecu = EcuSide(controller)
    rows: list[dict[str, float]] = []
    while True:
        readings, pedals, outputs = plant.sense()
        values = sensor_fields(readings, pedals)
        for message in due_messages(plant.tick, schedule):
            mapping = SENSOR_MESSAGES[message]
            signals = signals_from_fields(mapping, values)
            if quantize:
                signals = codec.quantize(message, signals, clamp=True)
            ecu.update_inputs(fields_from_signals(mapping, signals))
        command = ecu.tick()
        applied = _command_values(command, codec if quantize else None)
        plant.apply_commands(*applied)
        row = plant_trace_columns(plant.time_s, plant.state, outputs, readings, pedals, plant.inputs)
        row.update(controller_trace_columns(command))
        rows.append(row)
        if on_tick is not None:
            on_tick(plant.time_s, plant.state.speed_mps, plant.state.distance_m)
        if plant.finished():
            break
        plant.advance()
    trace = {name: np.array([row[name] for row in rows], dtype=float) for name in TRACE_COLUMNS}
    summary = run_summary(vehicle, settings, controller, trace)
    summary["quantized"] = quantize
    if quantize:
        summary["clamped_signals"] = dict(codec.clamped)
    return SimResult(trace, summary)


def _command_values(command, codec: FrameCodec | None) -> tuple[float, float, float, float]:
    """(motor front, motor rear, friction front, friction rear), through the wire encoding if asked."""
    values: dict[str, float] = {}
    for message, mapping in COMMAND_MESSAGES.items():
        signals = signals_from_fields(mapping, command)
        if codec is not None:
            signals = codec.quantize(message, signals, clamp=True)
        values.update(fields_from_signals(mapping, signals))
    return (values["motor_torque_front_nm"], values["motor_torque_rear_nm"],
            values["friction_torque_front_nm"], values["friction_torque_rear_nm"])


def write_run(out_dir: Path, result: SimResult) -> None:
    from hil.run.runlog import write_summary, write_trace

    out_dir.mkdir(parents=True, exist_ok=True)
    write_trace(out_dir / "trace.csv", result.trace)
    write_summary(out_dir / "summary.json", result.summary)
