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


@pytest.mark.parametrize("scenario, road", [("emergency", "ice:dry@20/10"), ("locked", "dry:ice@0.5/0.02")])
@pytest.mark.parametrize("chunking", ["one", "single-rows-at-edges", "random"])
def test_streamed_on_a_road_of_pieces_equals_the_in_memory_summary(scenario, road, chunking):
    """The stream takes each row's stable region from the piece under the car (slip_opt_road), as run_summary
    does from the road, and gives the same time unstable, recovery, ideal and jump recovery."""
    from hil.run.metadata import run_summary

    config = RunConfig(scenario, surface=road)
    setup = config.load()
    trace = simulate(config, setup=setup).trace
    whole = run_summary(setup, trace)
    n = len(trace["time_s"])
    chunks = {"one": [], "single-rows-at-edges": [1, 2, n - 2, n - 1],
              "random": np.random.default_rng(n).integers(1, n, 40).tolist()}[chunking]
    stream = trace_summary(setup)
    edges = [0, *sorted(set(chunks)), n]
    for start, stop in zip(edges, edges[1:]):
        stream.add({name: values[start:stop] for name, values in trace.items()})
    streamed = stream.result()
    _assert_same(streamed, {key: whole[key] for key in streamed})
    assert streamed["road_jumps_m"] == whole["road_jumps_m"] and len(whole["road_jumps_m"]) >= 2
    assert whole["jump_recovery_s"] > 0.0 and whole["time_unstable_s"] > 0.0   # not trivially zero
    # the stable region follows the piece: the first piece's lambda_opt alone gives another time unstable
    first_only = summarize(trace, slip_opt=whole["slip_opt"], ideal_stopping_distance_m=1.0)
    assert first_only["time_unstable_s"] != whole["time_unstable_s"]
    if scenario == "locked":
        assert whole["recovery_time_s"] is not None and streamed["recovery_time_s"] == whole["recovery_time_s"]
