"""hil.analysis.metrics.summarize against synthetic traces with known answers."""
from __future__ import annotations

import json

import numpy as np
import pytest

from hil.analysis import metrics
from hil.analysis.metrics import LOW_SPEED_HOLD_MODE, handover_times_s, summarize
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
    trace["slip_rear"] = np.where(t < 0.3, -1.0 + 4.0 * t, -0.1)  # rear recovers first; the front decides
    result = _summarize(trace, slip_opt=-0.15)
    assert result["locked_start"] is True
    assert result["recovery_time_front_s"] == pytest.approx(0.85 / 3.0, abs=1e-9)
    assert result["recovery_time_rear_s"] == pytest.approx(0.85 / 4.0, abs=1e-9)
    assert result["recovery_time_s"] == pytest.approx(0.85 / 3.0, abs=1e-9)
    assert result["recovery_time_s"] > 0.0


def test_recovery_is_none_without_a_locked_start_even_when_unstable():
    # Free-rolling start (slip 0) that runs past the peak for 0.4 s: unstable, but nothing to recover from.
    trace = flat_trace(2.0, 0.005)
    t = trace["time_s"]
    trace["slip_front"] = np.where((t > 0.5) & (t < 0.9), 2.0 * SLIP_OPT, 0.5 * SLIP_OPT)
    trace["slip_front"][0] = 0.0
    trace["slip_rear"][:] = 0.5 * SLIP_OPT
    trace["slip_rear"][0] = 0.0
    result = _summarize(trace)
    assert result["locked_start"] is False
    assert result["time_unstable_s"] == pytest.approx(0.4, abs=0.006)
    assert result["recovery_time_s"] is None
    assert result["recovery_time_front_s"] is None and result["recovery_time_rear_s"] is None


def test_one_locked_axle_is_not_a_locked_start_unless_told():
    trace = flat_trace(1.0, 0.01)
    trace["slip_front"] = np.where(trace["time_s"] < 0.1, -1.0, -0.05)
    assert _summarize(trace)["recovery_time_s"] is None
    told = _summarize(trace, locked_start=True)
    assert told["locked_start"] is True and told["recovery_time_s"] == pytest.approx(0.1, abs=0.01)


def test_recovery_never_reached_is_none():
    trace = flat_trace(1.0, 0.01)
    trace["slip_front"][:] = -1.0
    trace["slip_rear"][:] = -1.0
    result = _summarize(trace)
    assert result["locked_start"] is True
    assert result["recovery_time_s"] is None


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


def test_friction_used_is_more_than_1_j_dissipated_while_moving():
    trace = flat_trace(1.0, 0.01)
    trace["friction_power_w"][40] = 40.0             # one 40 W sample, trapezoid: 2 x 0.2 J, below 1 J
    result = _summarize(trace)
    assert result["friction_energy_moving_j"] == pytest.approx(0.4, rel=1e-9)
    assert result["friction_used"] is False
    trace["friction_power_w"][40:42] = 80.0           # two 80 W samples: 0.4 + 0.8 + 0.4 J
    result = _summarize(trace)
    assert result["friction_energy_moving_j"] == pytest.approx(1.6, rel=1e-9)
    assert result["friction_used"] is True


def test_friction_at_standstill_counts_in_the_energy_not_in_friction_used():
    # The US06 case: the brakes hold the car below 0.1 m/s at the end, dissipating a few joules.
    trace = flat_trace(2.0, 0.01, speed_mps=5.0)
    t = trace["time_s"]
    trace["speed_mps"] = np.where(t < 1.0, 5.0, 0.05)
    trace["friction_power_w"] = np.where(t >= 1.0, 10.0, 0.0)   # 10 W for 1 s at V = 0.05 m/s
    result = _summarize(trace)
    assert result["friction_energy_j"] == pytest.approx(10.0, abs=0.1)
    assert result["friction_energy_moving_j"] == 0.0
    assert result["friction_used"] is False


def test_speed_error_only_where_there_is_a_target_speed():
    trace = flat_trace(1.0, 0.01)
    assert _summarize(trace)["max_speed_error_mps"] is None
    trace["speed_ref_mps"][20:30] = 21.5
    assert _summarize(trace)["max_speed_error_mps"] == pytest.approx(1.5)


def test_drive_cycle_reports_distance_driven_and_no_stopping_distance():
    trace = flat_trace(3.0, 0.01, speed_mps=0.0)
    t = trace["time_s"]
    trace["speed_mps"] = np.where((t > 1.0) & (t < 2.0), 5.0, 0.0)
    trace["distance_m"] = np.cumsum(trace["speed_mps"]) * 0.01
    trace["speed_ref_mps"] = trace["speed_mps"].copy()
    result = _summarize(trace, ideal_stopping_distance_m=0.0)
    assert result["drive_cycle"] is True and result["stopped"] is True
    assert result["distance_driven_m"] == pytest.approx(trace["distance_m"][-1])
    assert result["stopping_distance_m"] is None and result["stop_time_s"] is None
    assert result["ideal_stopping_distance_m"] is None and result["distance_ratio"] is None
    stop = _summarize(braking_trace())
    assert stop["drive_cycle"] is False and stop["stopping_distance_m"] is not None


def test_handover_to_low_speed_hold_is_the_first_entry_into_mode_4():
    trace = flat_trace(1.0, 0.01)
    trace["mode"][:] = LOW_SPEED_HOLD_MODE        # starts in the hold (at rest): no hand-over yet
    trace["mode"][10:60] = 3.0
    trace["mode"][80:90] = 3.0
    np.testing.assert_allclose(handover_times_s(trace), [0.6, 0.9])
    assert _summarize(trace)["handover_time_s"] == pytest.approx(0.6)
    trace["mode"][:] = 3.0
    assert _summarize(trace)["handover_time_s"] is None


def test_low_speed_hold_mode_is_the_controllers():
    from controller.brake_controller import Mode

    assert LOW_SPEED_HOLD_MODE == int(Mode.LOW_SPEED_HOLD)


def test_summarize_composes_the_single_metrics():
    trace = braking_trace()
    result = _summarize(trace)
    assert result["max_abs_slip_error"] == metrics.max_abs_slip_error(trace)
    assert result["time_unstable_s"] == metrics.time_unstable_s(trace, SLIP_OPT)
    assert result["regen_energy_j"] == metrics.regen_energy_j(trace)
    assert result["peak_decel_mps2"] == metrics.peak_decel_mps2(trace)
    stop = metrics.final_stop(trace)
    assert (result["stop_time_s"], result["stopping_distance_m"]) == (stop.time_s, stop.distance_m)
    assert result["distance_ratio"] == metrics.distance_ratio(stop.distance_m, 20.0)


def test_band_metric_lives_in_metrics_and_compare_uses_it():
    from hil.run import compare

    assert compare.max_abs_s_by_speed is metrics.max_abs_s_by_speed
    trace = braking_trace(v0_mps=22.0, decel_mps2=8.0, duration_s=3.5)
    trace["sliding_front"] = -trace["speed_mps"] / 40.0
    bands = metrics.max_abs_s_by_speed(trace, bands_mps=((10.0, None), (1.0, 10.0)))
    assert [b["max_abs_s"] for b in bands] == pytest.approx([20.4 / 40.0, 10.0 / 40.0], abs=0.001)


def test_summary_is_json_safe_plain_types():
    result = _summarize(braking_trace())
    assert json.loads(json.dumps(result)) == result
    for value in result.values():
        assert value is None or type(value) in (bool, float)
    assert result["recovery_time_s"] is None and result["locked_start"] is False   # an emergency-like stop
    assert result["duration_s"] == pytest.approx(3.0)
