"""`hil compare`: the proposed and the traditional sliding-mode law on the same scenario, side by side.

Each law runs through :func:`hil.run.sim.run_closed_loop` (no bus) with the same scenario, surface,
noise seed and disturbance, into a full run folder of its own (trace.csv, summary.json, report).
The comparison folder gets the overlaid figures and a ``report.md`` with a column per run. With
several surfaces each gets its own subfolder: ``<surface>/<law>/`` and ``<surface>/compare_*.png``.

Besides the metrics of :func:`hil.analysis.metrics.summarize`, every summary gets
``max_abs_s_by_speed``: the largest |S| while braking in speed bands (:func:`max_abs_s_by_speed`),
which shows the traditional law's error growing as the car slows under a disturbance (paper
Figs 3 and 4).
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Callable

import numpy as np

from controller.params import DEFAULT_CONTROLLER_FILE, LAWS
from hil.analysis.metrics import max_abs_s_by_speed
from plant.params import DEFAULT_VEHICLE_FILE


def compare(
    scenario: str,
    surfaces: tuple[str, ...],
    seed: int,
    disturbance_nm: float,
    noise: bool,
    out_dir: Path,
    *,
    laws: tuple[str, ...] = LAWS,
    vehicle_file: str = str(DEFAULT_VEHICLE_FILE),
    controller_file: str = str(DEFAULT_CONTROLLER_FILE),
    dbc: str | None = None,
    on_run: Callable[[str, str], Callable[[float, float, float], None] | None] | None = None,
) -> dict[str, dict[str, dict]]:
    """Run every law on every surface and write the comparison folder; returns {surface: {law: summary}}.

    One surface: ``out_dir/<law>/`` and the overlaid figures and report.md in ``out_dir``. Several:
    ``out_dir/<surface>/<law>/``, the figures in ``out_dir/<surface>/`` and one ``out_dir/report.md``.
    Every scenario/surface/parameter file is checked before anything runs (HilError on bad input).
    ``on_run(surface, law)`` may return a per-tick callback ``(t [s], V [m/s], distance [m])``.
    """
    from hil.analysis.report import build_comparison_report, build_grouped_comparison_report, build_report
    from hil.run.runsetup import load_run
    from hil.run.sim import run_closed_loop, write_run

    out_dir = Path(out_dir)
    setups = {}
    for surface in surfaces:
        args = argparse.Namespace(scenario=scenario, controller=None, surface=surface, seed=seed,
                                  disturbance=disturbance_nm, no_noise=not noise, vehicle=vehicle_file,
                                  controller_config=controller_file, dbc=dbc)
        setups[surface] = {law: load_run(args, law=law) for law in laws}

    grouped = len(surfaces) > 1
    groups: dict[str, dict[str, tuple[dict[str, np.ndarray], dict]]] = {}
    for surface, by_law in setups.items():
        groups[surface] = {}
        for law, setup in by_law.items():
            on_tick = on_run(surface, law) if on_run is not None else None
            result = run_closed_loop(setup.vehicle, setup.controller, setup.settings, setup.db, on_tick=on_tick)
            result.summary["max_abs_s_by_speed"] = max_abs_s_by_speed(result.trace)
            run_dir = out_dir / surface / law if grouped else out_dir / law
            write_run(run_dir, result)
            build_report(run_dir)
            groups[surface][law] = (result.trace, result.summary)

    if grouped:
        build_grouped_comparison_report(out_dir, groups)
    else:
        build_comparison_report(out_dir, groups[surfaces[0]])
    return {surface: {law: summary for law, (_, summary) in runs.items()} for surface, runs in groups.items()}
