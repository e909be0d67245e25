"""The streaming summary equals summarize() on whole traces, whatever the chunking; per-cycle rows add up."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hil.analysis.metrics import summarize
from hil.analysis.streammetrics import TraceSummary
from hil.run.config import RunConfig
from hil.run.metadata import trace_summary
from hil.run.sim import simulate
from tests.hil.synthetic_trace import SLIP_OPT, braking_trace

# summed in another order than numpy's pairwise sums: equal to rounding, not bit for bit
REORDERED = {"time_unstable_s", "net_torque_ratio_rear_front"}


def _stream(trace, chunks, **kwargs) -> TraceSummary:
    stream = TraceSummary(**kwargs)
    n = len(trace["time_s"])
    edges = [0, *sorted(set(chunks)), n]
    for start, stop in zip(edges, edges[1:]):
        stream.add({name: values[start:stop] for name, values in trace.items()})
    return stream


def _assert_same(streamed: dict, whole: dict) -> None:
    assert streamed.keys() == whole.keys()
    for key, value in whole.items():
        if key in REORDERED and value is not None:
            assert streamed[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
        elif isinstance(value, float) and math.isnan(value):
            assert math.isnan(streamed[key]), key
        else:
            assert streamed[key] == value, key


@pytest.fixture(scope="module")
def sim_traces():
    runs = {name: simulate(RunConfig(name)) for name in ("emergency", "locked", "us06")}
    runs["wet-disturbed"] = simulate(RunConfig("emergency", surface="wet", disturbance_nm=-300.0))
    return runs


@pytest.mark.parametrize("name", ["emergency", "locked", "us06", "wet-disturbed"])
@pytest.mark.parametrize("chunking", ["one", "single-rows-at-edges", "random"])
def test_streamed_equals_whole_trace(sim_traces, name, chunking):
    result = sim_traces[name]
    trace, summary = result.trace, result.summary
    n = len(trace["time_s"])
    chunks = {"one": [], "single-rows-at-edges": [1, 2, n - 2, n - 1],
              "random": np.random.default_rng(n).integers(1, n, 40).tolist()}[chunking]
    kwargs = dict(slip_opt=summary["slip_opt"], ideal_stopping_distance_m=summary["ideal_stopping_distance_m"] or 0.0,
                  drive_cycle=summary["drive_cycle"], locked_start=summary["locked_start"])
    whole = summarize(trace, **kwargs)
    _assert_same(_stream(trace, chunks, **kwargs).result(), whole)
    assert whole["max_abs_slip_error"] > 0.0   # the slip metrics are not trivially zero here


def test_synthetic_braking_trace():
    trace = braking_trace()
    kwargs = dict(slip_opt=SLIP_OPT, ideal_stopping_distance_m=20.0, drive_cycle=False, locked_start=False)
    whole = summarize(trace, **kwargs)
    for chunks in ([], [7], list(range(1, len(trace["time_s"]), 3))):
        _assert_same(_stream(trace, chunks, **kwargs).result(), whole)


def test_per_cycle_rows_add_up_to_the_totals(tmp_path):
    cycle = tmp_path / "cycle.csv"
    cycle.write_text("time_s,speed_mps\n0,0\n2,8\n4,8\n6,0\n8,0\n")
    result = simulate(RunConfig("cycle", cycle_file=str(cycle), repeat=3))
    setup = RunConfig("cycle", cycle_file=str(cycle), repeat=3).load()
    trace = result.trace
    stream = trace_summary(setup)
    n = len(trace["time_s"])
    for start in range(0, n, 1000):
        stream.add({name: values[start:start + 1000] for name, values in trace.items()})
    rows = stream.per_cycle()
    assert [row["cycle"] for row in rows] == [1, 2, 3]
    assert [row["start_s"] for row in rows] == pytest.approx([0.0, 8.0, 16.0])
    totals = stream.result()
    assert sum(row["distance_driven_m"] for row in rows) == pytest.approx(totals["distance_driven_m"], rel=1e-3)
    assert sum(row["regen_energy_j"] for row in rows) == pytest.approx(totals["regen_energy_j"], rel=1e-9)
    assert sum(row["friction_energy_j"] for row in rows) == pytest.approx(totals["friction_energy_j"], rel=1e-9, abs=1e-9)
    assert max(row["max_abs_slip_error"] for row in rows) == totals["max_abs_slip_error"]
    assert rows[-1]["soc_end"] == trace["soc"][-1]
    # the cycles drive the same trace: distances alike; SOC carries over (each cycle ends lower: it drives)
    distances = [row["distance_driven_m"] for row in rows]
    assert max(distances) - min(distances) < 0.05 * distances[0] and distances[0] > 20.0
    socs = [row["soc_end"] for row in rows]
    assert socs[0] > socs[1] > socs[2]
    # and the first cycle of the repeated run is the single cycle's run, until the driver's 0.3 s
    # preview sees the next cycle
    single = simulate(RunConfig("cycle", cycle_file=str(cycle)))
    k = int(np.searchsorted(single.trace["time_s"], 7.5))
    assert np.array_equal(trace["speed_mps"][:k], single.trace["speed_mps"][:k])



@pytest.fixture(scope="module")
def option_runs():
    """(setup, trace) of runs on roads of pieces and with the options beyond the paper's (estimation, lagged
    actuators, lag fill, a model mismatch)."""
    configs = {"checkerboard": RunConfig("emergency", surface="ice:dry@20/10"),
               "locked-road": RunConfig("locked", surface="dry:ice@0.5/0.02"),
               "estimation-lagged-road": RunConfig("emergency", surface="dry:ice@20/10", estimation=True,
                                                   actuators="lagged", lag_fill=True),
               "estimation-mismatch": RunConfig("emergency", surface="wet", estimation=True, mismatch="mass=+20%")}
    runs = {}
    for name, config in configs.items():
        setup = config.load()
        runs[name] = (setup, simulate(config, setup=setup).trace)
    return runs


# summed in another order than the whole trace's numpy sums (equal to rounding)
OPTION_REORDERED = REORDERED | {"friction_wrong_s", "net_torque_tracking_rms_nm", "net_torque_tracking_rise_rms_nm",
                                "motor_share_friction_rise"}


@pytest.mark.parametrize("name", ["checkerboard", "locked-road", "estimation-lagged-road", "estimation-mismatch"])
@pytest.mark.parametrize("chunking", ["one", "single-rows-at-edges", "random"])
def test_streamed_on_roads_and_with_the_options_equals_the_in_memory_summary(option_runs, name, chunking):
    """The streamed summary (--trace-decimate, us06-full) has every key of run_summary, equal: on a road of pieces
    the stable region of the piece under the car at each row (slip_opt_road), the piecewise ideal and the jump
    recovery; with --estimation on the speed and road estimates' keys; with the actuation options their keys."""
    from hil.run.metadata import run_summary, streamed_run_summary

    setup, trace = option_runs[name]
    whole = run_summary(setup, trace)
    n = len(trace["time_s"])
    chunks = {"one": [], "single-rows-at-edges": [1, 2, n - 2, n - 1],
              "random": np.random.default_rng(n).integers(1, n, 40).tolist()}[chunking]
    stream = trace_summary(setup)
    edges = [0, *sorted(set(chunks)), n]
    for start, stop in zip(edges, edges[1:]):
        stream.add({key: values[start:stop] for key, values in trace.items()})
    streamed = streamed_run_summary(setup, stream)
    assert list(streamed) == list(whole)
    for key, value in whole.items():
        if key in OPTION_REORDERED and value is not None:
            assert streamed[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
        else:
            assert streamed[key] == value, key
    if name != "estimation-mismatch":
        assert len(whole["road_jumps_m"]) >= 2 and whole["jump_recovery_s"] > 0.0 and whole["time_unstable_s"] > 0.0
        # the stable region follows the piece: the first piece's lambda_opt alone gives another time unstable
        first_only = summarize(trace, slip_opt=whole["slip_opt"], ideal_stopping_distance_m=1.0)
        assert first_only["time_unstable_s"] != whole["time_unstable_s"]
    if name == "locked-road":
        assert whole["recovery_time_s"] is not None
    if name.startswith("estimation"):
        assert whole["friction_tracking_s"] > 0.0 and whole["speed_probes"] >= 1 and whole["friction_wrong_s"] > 0.0
        assert whole["net_torque_tracking_rms_nm"] > 0.0 and whole["motor_share_friction_rise"] is not None
