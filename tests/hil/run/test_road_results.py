"""mu-jumps and checkerboards (`--surface A:B@X`, `A:B@X/L`): the plant follows the road, the summary's
ideal follows the pieces, the slip controller recovers after each jump; also on the bus."""
from __future__ import annotations

import numpy as np
import pytest

from hil.errors import HilError
from hil.run.config import RunConfig
from hil.run.sim import simulate
from rig_testkit import assert_bus_run_equals_quantized_sim


@pytest.mark.parametrize("spec, estimation, ratio_bound", [
    ("dry:ice@20", False, 1.02), ("ice:dry@20", False, 1.02),
    ("dry:ice@20", True, 1.05), ("ice:dry@20", True, 1.05),
])
def test_jump_targets(spec, estimation, ratio_bound):
    result = simulate(RunConfig("emergency", surface=spec, estimation=estimation))
    summary, trace = result.summary, result.trace
    assert summary["surface"] == spec and summary["road_jumps_m"] == [20.0]
    assert summary["stopped"]
    assert summary["distance_ratio"] <= ratio_bound
    assert summary["jump_recovery_s"] <= 0.3       # both axles back in the stable region within 0.3 s
    if estimation:   # not told the road: the estimate found each piece (from the dry prior) within 0.15 s
        assert summary["friction_tracking_s"] <= 0.15
        assert set(np.unique(trace["mu_max_est"])) <= {0.1, 0.3, 0.82, 1.0} and trace["mu_max_est"][-1] == \
            trace["mu_max_road"][-1]
    # the plant changed road at 20 m: the deceleration on either side follows that road's peak
    speed, time_s, distance = trace["speed_mps"], trace["time_s"], trace["distance_m"]
    decel = -np.gradient(speed, time_s)
    before = (distance > 10.0) & (distance < 19.0)
    after = (distance > 22.0) & (distance < 30.0) & (speed > 2.0)
    dry_g, ice_g = 9.81 * 1.0, 9.81 * 0.1
    first, second = (dry_g, ice_g) if spec.startswith("dry") else (ice_g, dry_g)
    assert np.median(decel[before]) == pytest.approx(first, rel=0.15)
    assert np.median(decel[after]) == pytest.approx(second, rel=0.15)


def test_checkerboard_runs_and_recovers():
    summary = simulate(RunConfig("emergency", surface="dry:ice@20/10")).summary
    assert summary["road_jumps_m"][:3] == [20.0, 30.0, 40.0]
    assert summary["distance_ratio"] <= 1.02
    assert summary["jump_recovery_s"] <= 0.3


def test_the_ideal_of_a_road_is_piecewise():
    jump = simulate(RunConfig("emergency", surface="dry:ice@20", noise=False)).summary
    dry = simulate(RunConfig("emergency", surface="dry", noise=False)).summary
    ice = simulate(RunConfig("emergency", surface="ice", noise=False)).summary
    assert dry["ideal_stopping_distance_m"] < jump["ideal_stopping_distance_m"] < ice["ideal_stopping_distance_m"]
    assert jump["ideal_stopping_distance_m"] == pytest.approx(180.169, abs=1e-3)


def test_a_bad_road_is_refused_before_the_run():
    with pytest.raises(HilError, match="unknown surface 'mud'"):
        RunConfig("emergency", surface="dry:mud@20").load()


def test_lockstep_bus_run_on_a_jump_equals_quantized_sim(tmp_path):
    bus_summary, sim_summary = assert_bus_run_equals_quantized_sim(["emergency", "--surface", "ice:dry@20"], tmp_path)
    assert bus_summary["jump_recovery_s"] == sim_summary["jump_recovery_s"]


def test_the_paper_mode_ecu_is_told_the_piece_under_the_car_at_every_tick():
    # the ECU finds the piece by its odometer: a sum of V*T ran 2.7 cm ahead of the plant's distance by 80 m
    # and told it dry on the last 3 ticks of the ice piece before 80 m (its slip then passed ice's peak:
    # jump_recovery_s 1.764 s); the trapezoid of the speed follows the plant's distance to ~1e-6 m
    result = simulate(RunConfig("emergency", surface="ice:dry@20/10"))
    trace = result.trace
    np.testing.assert_array_equal(trace["mu_max_est"], trace["mu_max_road"])
    np.testing.assert_array_equal(trace["slip_opt_est"], trace["slip_opt_road"])
    assert len(result.summary["road_jumps_m"]) == 7
    assert result.summary["jump_recovery_s"] <= 0.3
