"""Assertions on a :class:`hil.run.result.RunResult` that print the run folder and its key figures when they fail."""
from __future__ import annotations

import math


class HilAssertionError(AssertionError):
    """A rig assertion that failed; the message names the run folder and shows the key figures."""


def _fail(result, what: str) -> None:
    __tracebackhide__ = True
    from hil.analysis.report import format_summary_table

    folder = result.out_dir if result.out_dir is not None else "(not written)"
    raise HilAssertionError(f"{what}\nrun folder: {folder}\n{format_summary_table(result.summary)}")


def assert_stops_within(result, ratio: float) -> None:
    """The car stopped, within ``ratio`` x the ideal stopping distance (both axles at the tyre peak)."""
    __tracebackhide__ = True
    summary = result.summary
    if not summary.get("stopped"):
        _fail(result, f"the car did not stop (distance driven {summary.get('distance_driven_m', math.nan):.3f} m)")
    measured = summary.get("distance_ratio")
    if measured is None:
        _fail(result, "the run has no stopping-distance ratio (a drive cycle has no ideal stop)")
    if not measured <= ratio:
        _fail(result, f"stopping distance {summary.get('stopping_distance_m', math.nan):.3f} m is "
                      f"{measured:.4f} x the ideal {summary.get('ideal_stopping_distance_m', math.nan):.3f} m, "
                      f"more than {ratio:g} x")


def assert_stable(result, max_unstable_s: float = 0.0) -> None:
    """Neither axle spent more than ``max_unstable_s`` beyond the tyre peak (|lambda| > |lambda_opt|)."""
    __tracebackhide__ = True
    unstable = result.summary.get("time_unstable_s")
    if unstable is None or not unstable <= max_unstable_s:
        _fail(result, f"an axle was beyond the tyre peak for {unstable} s (allowed {max_unstable_s:g} s); "
                      f"max slip error {result.summary.get('max_abs_slip_error')}")


def assert_no_friction(result) -> None:
    """The friction brakes dissipated no more than 1 J while the car moved (all braking regenerative)."""
    __tracebackhide__ = True
    if result.summary.get("friction_used") is not False:
        energy = result.summary.get("friction_energy_moving_j")
        _fail(result, f"the friction brakes were used: {energy:.1f} J while moving" if energy is not None
              else "the friction brakes were used")


def assert_no_controller_faults(result) -> None:
    """The controller never raised, never returned NaN or junk, never asked for a command outside the DBC."""
    __tracebackhide__ = True
    from hil.analysis.report import controller_fault_lines

    lines = controller_fault_lines(result.summary)
    if lines:
        _fail(result, "; ".join(lines))
