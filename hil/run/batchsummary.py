"""The summary of one vehicle of a batch (:mod:`hil.run.batch`, :mod:`hil.run.batch_jit`), as `hil sim` gives it.

Both batch kernels record the trace columns the metrics read; :func:`vehicle_summary` rebuilds the rest of the
trace `hil sim` would have (time, pedals) and computes :func:`hil.analysis.metrics.summarize` with the inputs
:func:`metric_inputs` takes from the case's setup, so a batch case and its scalar run are summarised by the same
functions from the same columns.
"""
from __future__ import annotations

import numpy as np

from hil.run.config import RunSetup


def metric_inputs(setup: RunSetup) -> dict:
    """The keyword arguments of :func:`hil.analysis.metrics.summarize` for ``setup`` (as run_summary)."""
    from plant.equations import ideal_stopping_distance_m
    from plant.tire import optimal_slip

    scenario = setup.settings.scenario
    surface = setup.vehicle.surface(setup.settings.surface_name)
    return {"slip_opt": -optimal_slip(surface),
            "ideal_stopping_distance_m": ideal_stopping_distance_m(scenario.initial_speed_mps, setup.vehicle.body,
                                                                    surface),
            "drive_cycle": scenario.cycle_csv is not None, "locked_start": scenario.initial_slip <= -1.0}


def vehicle_summary(setup: RunSetup, recorded: dict[str, np.ndarray], period: float) -> dict:
    """summarize()'s metrics of one vehicle from its recorded columns (_RECORDED, one row per tick), and
    ``simulated_s``: the trace `hil sim` would have, rebuilt with its pedal and time columns."""
    from hil.analysis.metrics import summarize

    count = len(recorded["speed_mps"])
    driver = setup.settings.scenario.driver
    time_s = np.arange(count, dtype=float) * period     # k * T, as the tick core's tick * period
    trace = dict(recorded)
    trace["time_s"] = time_s
    trace["brake_pedal"] = np.where(time_s >= driver.start_s, driver.level, 0.0)
    trace["accel_pedal"] = np.zeros(count)
    trace["speed_ref_mps"] = np.full(count, np.nan)
    summary = summarize(trace, **metric_inputs(setup))
    summary["simulated_s"] = float(count * period)
    return summary
