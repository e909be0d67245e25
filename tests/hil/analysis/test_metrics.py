"""hil.analysis.metrics.summarize against synthetic traces with known answers."""
from __future__ import annotations

import json

import numpy as np
import pytest

from hil.analysis.metrics import summarize
from synthetic_trace import SLIP_OPT, braking_trace, flat_trace


def _summarize(trace, **kwargs):
    kwargs.setdefault("slip_opt", SLIP_OPT)
    kwargs.setdefault("ideal_stopping_distance_m", 20.0)
    return summarize(trace, **kwargs)


def test_constant_deceleration_stops_in_25_m_at_2_5_s():
    result = _summarize(braking_trace(v0_mps=20.0, decel_mps2=8.0, dt_s=0.005), stop_speed_mps=0.0)
    assert result["stopped"] is True
    assert result["stopping_distance_m"] == pytest.approx(25.0, abs=1e-3)
    assert result["stop_time_s"] == pytest.approx(2.5, abs=1e-9)
    assert result["distance_ratio"] == pytest.approx(25.0 / 20.0, abs=1e-4)
    assert result["peak_decel_mps2"] == pytest.approx(8.0, rel=1e-6)


def test_default_stop_speed_interpolates_between_ticks():
    # V = 20 - 8 t reaches 0.1 m/s at t = 19.9 / 8 = 2.4875 s, between the 2.485 and 2.49 s ticks.
    result = _summarize(braking_trace(), stop_speed_mps=0.1)
    assert result["stop_time_s"] == pytest.approx(19.9 / 8.0, abs=1e-9)
    assert result["stopping_distance_m"] == pytest.approx(25.0, abs=1e-3)


def test_run_that_ends_moving_is_not_stopped():
    result = _summarize(flat_trace(1.0, speed_mps=5.0))
    assert result["stopped"] is False
    assert result["stop_time_s"] is None
    assert result["stopping_distance_m"] is None
    assert result["distance_ratio"] is None


def test_run_starting_from_rest_reports_the_final_stop_not_t0():
    trace = flat_trace(3.0, 0.01, speed_mps=0.0)
    t = trace["time_s"]
    trace["speed_mps"] = np.where((t > 1.0) & (t < 2.0), 5.0, 0.0)
    result = _summarize(trace, stop_speed_mps=0.1)
    assert 1.99 < result["stop_time_s"] <= 2.0  # not 0.0, where the run starts at rest


def test_rear_slip_excursion_of_0_3_s_counts_once():
    trace = flat_trace(2.0, 0.005)
    t = trace["time_s"]
    trace["slip_rear"] = np.where((t >= 0.5 - 1e-9) & (t < 0.8 - 1e-9), 1.5 * SLIP_OPT, 0.5 * SLIP_OPT)
    trace["slip_front"][:] = 0.5 * SLIP_OPT
    result = _summarize(trace)
    assert result["time_unstable_s"] == pytest.approx(0.3, abs=0.005)


def test_excursion_inside_settle_time_is_not_counted():
    trace = flat_trace(2.0, 0.005)
    t = trace["time_s"]
    trace["slip_front"] = np.where(t < 0.15, 3.0 * SLIP_OPT, 0.5 * SLIP_OPT)
    assert _summarize(trace, settle_time_s=0.2)["time_unstable_s"] == 0.0
    # ...but it is counted once the settle time is shorter than the excursion.
    assert _summarize(trace, settle_time_s=0.05)["time_unstable_s"] == pytest.approx(0.1, abs=0.005)


def test_constant_charging_power_50_kw_for_2_s_is_100_kj():
    trace = flat_trace(2.0, 0.005)
    trace["battery_current_a"][:] = -50e3 / 400.0  # -V_b * i_batt = +50 kW into the pack
    result = _summarize(trace)
    assert result["regen_energy_j"] == pytest.approx(100e3, rel=1e-9)


def test_discharging_is_not_regenerated_energy():
    trace = flat_trace(2.0, 0.005)
    trace["battery_current_a"][:] = +100.0
    assert _summarize(trace)["regen_energy_j"] == 0.0


def test_friction_power_10_kw_for_1_s_is_10_kj():
    trace = flat_trace(1.0, 0.005)
    trace["friction_power_w"][:] = 10e3
    result = _summarize(trace)
    assert result["friction_energy_j"] == pytest.approx(10e3, rel=1e-9)


def test_recovery_from_locked_wheels_interpolates_the_crossing():
    # Slip ramps from -1 (locked) at t = 0 to -0.1 at t = 0.3 s on a 10 ms grid; |slip| = 0.15
    # is crossed at t = 0.85 / 3 = 0.28333 s, between the 0.28 and 0.29 s ticks.
    trace = flat_trace(1.0, 0.01)
    t = trace["time_s"]
    ramp = np.where(t < 0.3, -1.0 + 3.0 * t, -0.1)
    trace["slip_front"] = ramp
    trace["slip_rear"] = np.maximum(ramp, -0.5)  # rear recovers first; the front decides
    result = _summarize(trace, slip_opt=-0.15)
    assert result["recovery_time_s"] == pytest.approx(0.85 / 3.0, abs=1e-9)


def test_recovery_never_reached_is_none():
    trace = flat_trace(1.0, 0.01)
    trace["slip_front"][:] = -1.0
    assert _summarize(trace)["recovery_time_s"] is None


def test_slip_error_only_while_braking_above_min_speed_after_settling():
    trace = flat_trace(2.0, 0.005)
    t = trace["time_s"]
    trace["brake_pedal"] = np.where(t >= 1.0, 0.5, 0.0)
    trace["slip_ref_front"] = np.where(t >= 1.0, SLIP_OPT, 0.0)
    trace["slip_front"] = np.where(t >= 1.0, SLIP_OPT + 0.02, 0.0)
    trace["slip_rear"] = np.where(t < 1.0, 0.5, 0.0)  # big error while not braking: ignored
    trace["slip_front"][:10] = -0.9  # big error in the settle time: ignored (not braking either)
    assert _summarize(trace)["max_abs_slip_error"] == pytest.approx(0.02, abs=1e-12)
    trace["speed_mps"][:] = 0.5  # below slip_error_min_speed_mps: no samples at all
    assert _summarize(trace)["max_abs_slip_error"] == 0.0


def test_friction_used_threshold_and_speed_error():
    trace = flat_trace(1.0, 0.01)
    trace["torque_friction_rear_nm"][:] = 0.9
    result = _summarize(trace)
    assert result["friction_used"] is False
    assert result["max_speed_error_mps"] is None
    trace["torque_friction_rear_nm"][50] = 1.5
    trace["speed_ref_mps"][20:30] = 21.5
    result = _summarize(trace)
    assert result["friction_used"] is True
    assert result["max_speed_error_mps"] == pytest.approx(1.5)


def test_summary_is_json_safe_plain_types():
    result = _summarize(braking_trace())
    assert json.loads(json.dumps(result)) == result
    for value in result.values():
        assert value is None or type(value) in (bool, float)
    assert result["duration_s"] == pytest.approx(3.0)
