"""Sensor and node faults in the single-thread lockstep: each asserts the ECU's (and the plant's) documented
reaction, and a faulted run is deterministic (same specs and seed -> the same summary).

Reactions (docs/faults.md, hil/nodes/plausibility.py, hil/run/faultrun.py):
* a rejected or missing input makes it stale: the ECU is in its safe state within 3 cycles of its
  2 ms inputs (the freshness timeout) and leaves it once every input is valid again;
* a stale input requalifies with a run of REQUALIFY_FRAMES (8) consecutive frames consistent with each other and
  corroborated by the other speed sensor (hil/nodes/plausibility.py), so a fault's value that became the
  reference cannot lock the genuine sender out after the window;
* after a gap longer than MaxDeltaCounter frames the receiver resynchronises (2 in-sequence frames), so
  the ECU's slowest input that is checked for staleness every tick (BMS_PackStatus, 20 ms) bounds its
  recovery: its first frame after the gap (up to 20 ms, WRONG-SEQUENCE), then 2 in sequence, plus a cycle;
* the plant's safe state (commands stale 3 cycles: motors off, pedal-only friction) engages within 3
  cycles of the ECU's 2 ms commands stopping;
* a fault the bounds cannot see (a stuck wheel, a small offset or scale) steers the controller, so only
  the stop is bounded: every run still stops, within the ratios measured here with a margin.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from hil.nodes.plausibility import REQUALIFY_FRAMES
from hil.run.busrun import fault_summary
from hil.run.faultrun import faulted_run

PERIOD = 0.002
SAFE_WITHIN_S = 3 * PERIOD + 1e-9            # 3 cycles of a 2 ms input
RESYNC_S = 3 * 0.020 + PERIOD + 1e-9         # 3 frames of BMS_PackStatus + a cycle


def test_a_wheel_speed_dropout_is_read_from_its_motor_without_a_safe_state():
    """One wheel reading 0 breaks its rate bound: read from its motor (*Substitution*, rate-caused for its first
    frames, then found stuck: the held 0), nothing refused, no safe state. Measured 1.0054 (1.0056 before: refused,
    the safe state 1.000-1.008 s, then the 0 reachable and found stuck)."""
    run = faulted_run("sensor:wheel_speed_front:dropout@1.0-1.2")
    field = "wheel_speed_front_radps"
    assert run.ecu_stats["implausible"] == {} and not run.ecu_safe.any()
    assert 95 <= run.ecu_stats["substituted"][field] <= 101 and list(run.ecu_stats["substituted"]) == [field]
    assert 1 <= run.ecu_stats["substituted_rate"][field] < run.ecu_stats["substituted"][field]
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.010


def test_both_wheel_speeds_dropping_out_are_rejected_and_the_safe_state_engages():
    """Both wheels beyond their rate bounds in one frame: no substitution, refused as before (safe state within 3
    cycles; a reading of 0, slip -1, is not corroborated by the speed, so it never requalifies)."""
    run = faulted_run("sensor:wheel_speed_front:dropout@1.0-1.2", "sensor:wheel_speed_rear:dropout@1.0-1.2")
    assert run.ecu_stats["implausible"]["wheel_speed_rate"] >= 3
    assert run.ecu_stats["requalified"] == {}
    assert run.first(run.ecu_safe, 1.0) - 1.0 <= SAFE_WITHIN_S
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.06


def test_wheel_speed_noise_burst_is_substituted_frame_by_frame():
    """Each draw beyond the rate bound is read from the front motor, the draws within it are the sensor's own:
    nothing refused, no safe state. Measured 1.0063 (1.0227 before: 63 frames refused, safe state 1.007-1.09 s)."""
    run = faulted_run("sensor:wheel_speed_front:noise=20@1.0-1.1")
    assert run.ecu_stats["substituted_rate"]["wheel_speed_front_radps"] > 10
    assert run.ecu_stats["implausible"] == {} and not run.ecu_safe.any()
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.012


@pytest.mark.parametrize("spec, bound", [
    ("sensor:wheel_speed_rear:offset=3@1.0", 1.04),       # measured 1.024
    ("sensor:wheel_speed_front:scale=1.1@1.0", 1.02),     # measured 1.0065
])
def test_wheel_speed_faults_within_the_bounds_steer_but_the_car_stops(spec, bound):
    run = faulted_run(spec)
    assert not run.ecu_stats["implausible"] and not run.ecu_safe.any()   # nothing a bound can see
    assert run.summary["stopped"] and 1.0 < run.summary["distance_ratio"] <= bound


@pytest.mark.parametrize("spec, back_by_s, requalified, bound", [
    # a reading of 0 while the wheels say the car moves is not corroborated, so it never requalifies; the genuine
    # speed is reachable from the last genuine reference when the window ends (measured: back at 1.200 s, 1.013)
    ("sensor:vehicle_speed:dropout@1.0-1.2", 1.2 + PERIOD, {}, 1.02),
    # the offset is accepted once reachable (~1.32 s) and becomes the reference; the genuine speed's step back
    # requalifies with the 8th consistent frame after the window (measured: back at 1.514 s, 1.044; 1.076 before)
    ("sensor:vehicle_speed:offset=3@1.0-1.5", 1.5 + REQUALIFY_FRAMES * PERIOD, {"REF_VehicleMotion": 1}, 1.06),
])
def test_vehicle_speed_step_is_rejected_and_the_safe_state_engages(spec, back_by_s, requalified, bound):
    run = faulted_run(spec)
    assert run.ecu_stats["implausible"]["vehicle_speed_rate"] > 10
    assert run.first(run.ecu_safe, 1.0) - 1.0 <= SAFE_WITHIN_S
    assert run.ecu_stats["requalified"] == requalified
    assert run.last(run.ecu_safe) < back_by_s + 1e-9          # in control again from back_by_s on
    assert not run.plant_safe.any()
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= bound
    faults = fault_summary(SimpleNamespace(faults=(), faults_seed=1), {}, run.ecu_stats, {})
    assert faults["ecu_requalified"] == requalified            # the run summary shows it beside the rejections


def test_on_the_fd_profile_the_fast_frame_requalifies_with_its_8th_consistent_frame():
    # one 1 ms frame carries the wheel, vehicle and motor speeds: the offset refuses all of them, and after the
    # window the frame's own wheel speeds corroborate its speed (measured: back at 1.507 s, 1.043; before
    # requalification safe to 3.007 s, 1.076)
    run = faulted_run("sensor:vehicle_speed:offset=3@1.0-1.5", dbc="fd")
    fd_period = run.period_s
    assert fd_period == pytest.approx(0.001)
    assert run.first(run.ecu_safe, 1.0) - 1.0 <= 3 * fd_period + 1e-9
    assert run.ecu_stats["requalified"] == {"SNS_ChassisFast": 1}
    assert run.last(run.ecu_safe) < 1.5 + REQUALIFY_FRAMES * fd_period + 1e-9
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.06


def test_vehicle_accel_fault_is_bounded():
    run = faulted_run("sensor:vehicle_accel:offset=20@1.0-1.2")
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.01


def test_an_accelerometer_fault_moves_the_imu_reading_in_its_window_only_and_the_lockstep_equals_sim():
    """sensor:imu_accel acts on the plant's accelerometer (IMU_Accel, --estimation on): every column of the trace
    equals the fault-free run's up to the window, the first reading in it is the fault-free one + the offset, and
    the reading less the car's deceleration (dV/dt of the trace) is the sensor's offset (0.1 m/s^2) + the fault's
    inside the window and the offset alone after it. The lockstep run equals the quantized `hil sim` bit for bit."""
    from hil.run.config import RunConfig
    from hil.run.sim import simulate
    from hil.wire.faultspec import parse_fault

    spec = "sensor:imu_accel:offset=1@1.0-1.2"
    run, clean = faulted_run(spec, estimation=True), faulted_run(estimation=True)
    start = int(run.t.searchsorted(1.0 - 1e-9))
    for name, column in clean.trace.items():
        np.testing.assert_array_equal(np.asarray(run.trace[name])[:start], np.asarray(column)[:start], err_msg=name)
    reading = np.asarray(run.trace["accel_meas_mps2"])
    assert reading[start] - clean.trace["accel_meas_mps2"][start] == pytest.approx(1.0, abs=1e-9)
    residual = reading[:-1] - np.diff(np.asarray(run.trace["speed_mps"])) / PERIOD
    window, after = int(0.2 / PERIOD), int(0.4 / PERIOD)
    assert residual[start:start + window].mean() == pytest.approx(1.1, abs=0.05)
    assert residual[start + window:start + window + after].mean() == pytest.approx(0.1, abs=0.05)
    sim = simulate(RunConfig("emergency", estimation=True, quantize=True, faults=(parse_fault(spec),)))
    for name, column in sim.trace.items():
        np.testing.assert_array_equal(run.trace[name], column, err_msg=name)
    assert run.summary["stopped"]


def test_ecu_killed_leaves_the_plant_in_its_safe_state():
    run = faulted_run("node:ecu:kill@1.0")
    assert run.ecu_stats["ecu_exit_s"] == pytest.approx(1.0)
    assert run.first(run.plant_safe, 1.0) - 1.0 <= SAFE_WITHIN_S
    assert run.plant_safe[run.t > 1.0 + SAFE_WITHIN_S].all()          # for the rest of the run
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.08   # measured 1.057: pedal-only


def test_ecu_frozen_plant_safe_then_both_recover():
    run = faulted_run("node:ecu:freeze=50ms@1.0")
    assert run.ecu_stats["frozen_ticks"] == 25
    assert run.first(run.plant_safe, 1.0) - 1.0 <= SAFE_WITHIN_S
    assert run.last(run.plant_safe) <= 1.05 + SAFE_WITHIN_S
    assert run.last(run.ecu_safe) <= 1.05 + RESYNC_S                  # its inputs resynchronise after the gap
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.02


def test_ecu_restarted_the_plant_resynchronises_without_a_safe_state():
    run = faulted_run("node:ecu:restart@1.0")
    assert run.ecu_stats["restarts"] == 1
    assert not run.plant_safe.any() and not run.ecu_safe.any()
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.01


def test_plant_frozen_ecu_safe_within_3_cycles_then_recovers():
    run = faulted_run("node:plant:freeze=50ms@1.0")
    assert run.first(run.ecu_safe, 1.0) - 1.0 <= SAFE_WITHIN_S
    assert run.last(run.ecu_safe) <= 1.05 + RESYNC_S
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.02


@pytest.mark.parametrize("spec, start_s, duration_s", [
    ("sensor:wheel_speed_front:noise=20@1.0-1.1", 1.0, 0.1),
    ("sensor:wheel_speed_front:noise=5@1.0-1.5", 1.0, 0.5),
])
def test_with_estimation_a_wheel_speed_noise_burst_costs_at_most_that_axle_for_the_burst(spec, start_s, duration_s):
    """--estimation on: the ECU estimates V from the wheels it is braking. A noise burst on one wheel-speed sensor
    must not cost more than losing that axle's braking for the burst (what a controller that ignored the wheel and
    released its axle would lose), on top of the estimating ECU's fault-free target (1.03 x ideal). Losing a share
    s of the deceleration a for T from V_0 lengthens the stop by s T (V_0 - a T (1 - s) / 2) <= s T V_0 (d = V^2/2a
    from the speed deficit s a T, plus the distance in the window); s is the front axle's load share at the road's
    peak mu (Eq. 3-4), 0.6-0.7 here. Before the validation gate the car did not stop (the estimate ran away from a
    noisy wheel the one-sided bound took), and the speed error stays within the estimator's 2 % target."""
    from plant.equations import axle_loads_n
    from plant.tire import peak_friction

    run = faulted_run(spec, estimation=True)
    setup_body = _vehicle().body
    decel = peak_friction(_vehicle().surface("dry")) * setup_body.gravity_mps2
    front, rear = axle_loads_n(-decel, setup_body)
    share = front / (front + rear)
    speed_at_start = float(run.trace["speed_mps"][run.t.searchsorted(start_s - 1e-9)])
    ideal = run.summary["ideal_stopping_distance_m"]
    assert 0.55 < share < 0.75 and 15.0 < speed_at_start < 19.0
    assert run.ecu_stats["substituted_rate"]["wheel_speed_front_radps"] > 10      # the burst was there and seen
    assert run.summary["stopped"]
    assert run.summary["distance_ratio"] <= 1.03 + share * duration_s * speed_at_start / ideal
    assert run.summary["max_speed_estimate_error"] <= 0.02


@pytest.mark.parametrize("spec, start_s, duration_s", [
    ("drop:WSS_WheelSpeeds:1.0@1.0-1.2", 1.0, 0.2),
    ("node:plant:freeze=50ms@1.0", 1.0, 0.05),
])
def test_with_estimation_the_speed_estimate_follows_the_car_through_a_loss_of_inputs(spec, start_s, duration_s):
    """--estimation on: while an input is stale (the ECU's safe state) the speed filter integrates the
    accelerometer alone, so the estimate is not left at the speed of the last control step: it stays within the
    estimator's 2 % target, and the stop costs at most coasting through the loss (s = 1 in the bound above:
    V_0 T). Before, a 0.2 s loss of the wheel speeds left the estimate 2 m/s high and the stop took 2.5 x ideal."""
    run = faulted_run(spec, estimation=True)
    speed_at_start = float(run.trace["speed_mps"][run.t.searchsorted(start_s - 1e-9)])
    assert run.first(run.ecu_safe, start_s) - start_s <= SAFE_WITHIN_S
    assert run.summary["stopped"]
    assert run.summary["distance_ratio"] <= 1.03 + duration_s * speed_at_start / run.summary["ideal_stopping_distance_m"]
    assert run.summary["max_speed_estimate_error"] <= 0.02


def test_with_estimation_an_ecu_restarted_mid_stop_releases_the_rear_and_stops_as_without_the_restart():
    """--estimation on, node:ecu:restart@1.0 (dry, ~17 m/s, both wheels near lambda_opt): the new ECU's filter starts
    unqualified with the rear axle released (controller.estimation._braked_start) and is seeded from the wheel once
    it rolls along, within 60 ms. Before, it started from the fastest braked wheel as if that rolled freely (16 %
    low) and the stop took 28 x ideal; now 1.034 against 1.022 without the restart."""
    run = faulted_run("node:ecu:restart@1.0", estimation=True)
    start = int(run.t.searchsorted(1.0 - 1e-9))
    probe = np.asarray(run.trace["speed_probe"])
    assert probe[start:start + 3].all() and not probe[start + int(0.06 / PERIOD):start + int(0.1 / PERIOD)].any()
    error = np.asarray(run.trace["speed_est_mps"]) / np.asarray(run.trace["speed_mps"]) - 1.0
    assert np.abs(error[start + int(0.06 / PERIOD):start + int(1.0 / PERIOD)]).max() < 0.02
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.045


@pytest.mark.parametrize("specs, seed, bound", [
    (("sensor:wheel_speed_rear:offset=3@1.0",), 1, 1.04),   # measured 1.025 (paper mode 1.024); before: not stopped
    (("drop:*:0.1",), 2, 1.07),                             # measured 1.046; before: not stopped
])
def test_with_estimation_a_rear_wheel_offset_and_a_lossy_bus_stop_on_dry(specs, seed, bound):
    """--estimation on, dry. A rear wheel-speed offset inside every bound: the first release finds the rear wheel
    reading high (controller.estimation._reads_high), the ECU takes the rear speed from its motor from then on.
    10 % loss of every message, seed 2: the ECU's first estimate comes after the plant's safe state braked the
    wheels (a lost first frame), so it is a braked start (controller.estimation._braked_start)."""
    run = faulted_run(*specs, seed=seed, estimation=True)
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= bound


def test_with_estimation_an_accelerometer_offset_step_is_re_learned_from_a_released_wheel_on_dry():
    """--estimation on, dry: the accelerometer's offset steps by +0.5 m/s^2 at 1.0 s, after the filter has learned
    it. The guard (controller.estimation._accel_guard_mps2) sees the accelerometer read less deceleration than the
    released rear wheel's motor-speed derivative, restarts V on the wheel and re-seeds the offset. Measured 1.063;
    without the guard 1.182 (every release ran its full 1 s, the too-high estimate refusing the wheel)."""
    run = faulted_run("sensor:imu_accel:offset=0.5@1.0", estimation=True)
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.10


def test_with_estimation_a_stuck_accelerometer_is_found_in_5_frames_and_the_filter_integrates_the_commands():
    """--estimation on, dry: IMU_Accel's value stuck from 1.0 s. Five frames with one raw value (controller.accel_stuck:
    1.8e-9 for a working sensor) find it at 1.04 s; from then the speed filter integrates the acceleration of the
    ECU's own net torques, and InputOutOfRange is raised to the end of the run. Measured 1.027; before: not found,
    1.672 x ideal (the estimate integrated the held value and ran away)."""
    run = faulted_run("sensor:imu_accel:stuck@1.0", estimation=True)
    assert run.ecu_stats["imu_stuck_frames"] == 5
    assert run.ecu_stats["imu_stuck_at_s"] == pytest.approx(1.04, abs=1e-9)
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.05
    points = run.ecu_stats["reaction"]["points"]
    flagged = [t for t, _mode, flags, _safe in points if flags & 8]
    assert flagged and flagged[0] == pytest.approx(1.04, abs=1e-9)
    assert points[-1][2] & 8                          # still flagged at the last change point (latched)
    assert faulted_run(estimation=True).ecu_stats["imu_stuck_at_s"] is None


def test_with_estimation_a_plant_freeze_on_ice_in_the_first_fix_stops_as_on_dry():
    """--estimation on, ice: the plant freezes for 50 ms at 1.0 s, one tick into the stop's first measurement phase
    (the released rear wheel on ice still ~1 % slow). That one sample taught the offset +0.32 m/s^2, the safe state
    cut the phase short before the rest could outweigh it, and V ran away low; the next release's rear wheel, ahead
    of it beyond the gate, was taken for a sensor reading high: 1.586 x ideal. Its motor speed agrees with it, so the
    estimate is low (controller.estimation._motor_agrees) and restarts on the wheel: measured 1.021."""
    run = faulted_run("node:plant:freeze=50ms@1.0", surface="ice", estimation=True)
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.06


def test_with_estimation_an_accelerometer_reading_too_much_deceleration_is_found_by_both_rear_sensors_on_snow():
    """--estimation on, snow: the accelerometer's offset steps by -0.5 m/s^2 at 1.0 s (it reads more deceleration).
    V drifts low; the slip controller holds the wheels in slip below that low estimate, so no braked wheel runs ahead.
    The next release finds the released rear wheel ahead beyond the gate; its motor speed agrees with it, so the
    estimate is low, not the sensor high (controller.estimation._motor_agrees): V restarts on the wheel. Measured
    1.037; before, the wheel was taken for a sensor reading high, the rear latched onto its motor and the controller
    drove the rear axle: 1.657 x ideal."""
    run = faulted_run("sensor:imu_accel:offset=-0.5@1.0", surface="snow", estimation=True)
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.06


def _vehicle():
    from plant.params import load_vehicle

    return load_vehicle()


def test_same_specs_and_seed_give_the_same_summary():
    specs = ("sensor:wheel_speed_front:noise=5@0.5-0.8", "node:ecu:freeze=20ms@1.2", "drop:*:0.05")
    first, second = faulted_run(*specs, seed=3), faulted_run(*specs, seed=3)
    assert first.summary == second.summary and first.ecu_stats == second.ecu_stats
    assert first.layer_counts == second.layer_counts
    other = faulted_run(*specs, seed=4)
    assert other.layer_counts != first.layer_counts


@pytest.mark.parametrize("spec, estimation, bound, before", [
    ("sensor:wheel_speed_front:stuck@1.0", False, 1.010, 1.056),
    ("sensor:wheel_speed_rear:stuck@1.0", True, 1.026, 1.070),
])
def test_a_stuck_wheel_speed_is_read_from_its_motor_and_slip_control_keeps_running(spec, estimation, bound, before):
    """A wheel-speed sensor held at 1.0 s in a stop on dry (controller.stuck_signal via hil.nodes.plausibility): its
    noise at ~10 % slip is ~0.3 rad/s, so 5 frames of one raw value find it at 1.008 s. From then on that wheel
    alone is read from its axle's motor speed over the gear ratio (*Substitution*): no safe state, InputOutOfRange
    in FaultFlags for as long as it lasts (to the end: the fault is permanent). Measured 1.0053 (front, told V;
    1.0054 without the fault) and 1.0219 (rear, --estimation on; 1.0218 without); ``before``: the whole
    WSS_WheelSpeeds frame refused, the safe state to the end (1.883 / 1.443 before the stuck check)."""
    run = faulted_run(spec, estimation=estimation)
    field = spec.split(":")[1] + "_radps"
    assert run.ecu_stats["stuck_at_s"] == {field: pytest.approx(1.008, abs=1e-9)}
    assert run.ecu_stats["substituted"][field] > 500 and list(run.ecu_stats["substituted"]) == [field]
    assert run.ecu_stats["implausible"].get("wheel_speed_stuck", 0) == 0      # the frame is not refused
    assert not run.ecu_safe.any()
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= bound < before
    points = run.ecu_stats["reaction"]["points"]
    assert any(flags & 8 for t, _mode, flags, _safe in points if t >= 1.008)   # the ECU's timeline shows it
    assert not any(safe for _t, _mode, _flags, safe in points)
    clean = faulted_run(estimation=estimation)
    assert clean.ecu_stats["stuck_at_s"] == {} and clean.ecu_stats["substituted"] == {}


def test_a_wheel_speed_stuck_for_half_a_second_is_substituted_while_held_and_read_again_once_it_moves():
    """The README's ``sensor:wheel_speed_front:stuck@1.0-1.5``: found at 1.008 s, read from the front motor to the
    window's end (246 frames), the sensor's own reading again on the first frame after it (the genuine value is
    within the rate bound of the substitute, the reference while substituted). No safe state. Measured 1.0054;
    before: the safe state 1.012-1.498 s, 1.026; before the stuck check: the front wheel locked unseen, 1.045."""
    run = faulted_run("sensor:wheel_speed_front:stuck@1.0-1.5")
    assert run.ecu_stats["stuck_at_s"] == {"wheel_speed_front_radps": pytest.approx(1.008, abs=1e-9)}
    assert 240 <= run.ecu_stats["substituted"]["wheel_speed_front_radps"] <= 250
    assert not run.ecu_safe.any() and run.ecu_stats["implausible"] == {}
    flagged = [t for t, _mode, flags, _safe in run.ecu_stats["reaction"]["points"] if flags & 8]
    cleared = [t for t, _mode, flags, _safe in run.ecu_stats["reaction"]["points"] if t > 1.008 and not flags & 8]
    assert flagged and flagged[0] == pytest.approx(1.008, abs=1e-9)
    assert cleared and cleared[0] <= 1.5 + 0.004                         # InputOutOfRange gone once it moves
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.010


def test_a_stuck_wheel_speed_without_its_motor_speed_is_refused_as_before():
    """Both sensors of the front axle gone: the wheel stuck from 1.0 s and MCU_MotorSpeeds lost 1.2-1.4 s. While the
    motor speed is stale there is no substitute, so WSS_WheelSpeeds is refused as without substitution (and the ECU
    is in its safe state: the motor speeds are an input too); before and after it the front wheel is read from its
    motor. Measured: safe state 1.22-1.42 s, 101 wheel-speed frames refused, 1.0125."""
    run = faulted_run("sensor:wheel_speed_front:stuck@1.0", "drop:MCU_MotorSpeeds:1@1.2-1.4")
    assert 80 <= run.ecu_stats["implausible"]["wheel_speed_stuck"] <= 110
    assert 1.2 < run.first(run.ecu_safe, 1.0) <= 1.2 + 0.03 + 0.0065     # the motor frame's 30 ms timeout
    assert run.last(run.ecu_safe) <= 1.4 + 0.025     # measured 1.42: the motor frames' 10 ms cycle, then a WSS frame
    assert run.ecu_stats["substituted"]["wheel_speed_front_radps"] > 500   # before 1.2 s and after 1.4 s
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= 1.02


@pytest.mark.parametrize("spec, surface, estimation, bound, before", [
    ("sensor:wheel_speed_front:offset=20@1.0-1.5", "dry", False, 1.010, 1.157),   # measured 1.0054
    ("sensor:wheel_speed_front:scale=0.5@1.0-1.5", "dry", True, 1.026, 1.168),    # measured 1.0218
    ("sensor:wheel_speed_rear:offset=-20@1.0", "dry", True, 1.026, 2.113),        # measured 1.0219
    ("sensor:wheel_speed_rear:offset=-20@1.0", "ice", False, 1.005, 1.830),       # measured 1.0020
])
def test_one_wheel_beyond_its_rate_bound_is_read_from_its_motor_and_slip_control_keeps_running(
        spec, surface, estimation, bound, before):
    """A wheel-speed fault that breaks the one-cycle rate bound on one wheel (*Substitution*, rate-caused): that
    wheel is read from its axle's motor speed for as long as the fault lasts (its readings beyond the bound from
    the substitute), the other wheel's reading in use, InputOutOfRange in FaultFlags from the fault's first frame,
    no frame refused, no safe state; after a window the sensor's own reading again. The stop is within a margin of
    the fault-free one (1.0054 dry / 1.0020 ice told V, 1.0218 dry with --estimation on); ``before``: the frame
    refused, the safe state, then the faulty value reachable and accepted as the reference."""
    run = faulted_run(spec, surface=surface, estimation=estimation)
    field = spec.split(":")[1] + "_radps"
    start, end = 1.0, (1.5 if "-1.5" in spec else None)
    frames = round(((end or run.t[-1]) - start) / PERIOD)
    assert run.ecu_stats["implausible"] == {} and not run.ecu_safe.any() and run.ecu_stats["requalified"] == {}
    assert list(run.ecu_stats["substituted"]) == [field]
    assert run.ecu_stats["substituted_rate"][field] == run.ecu_stats["substituted"][field] >= frames - 10
    points = run.ecu_stats["reaction"]["points"]
    flagged = [t for t, _mode, flags, _safe in points if flags & 8]
    assert flagged and start <= flagged[0] <= start + PERIOD + 1e-9
    if end is not None:
        assert run.ecu_stats["substituted"][field] <= frames + 1
        assert not any(flags & 8 for t, _mode, flags, _safe in points if t > end + 2 * PERIOD + 1e-9)
    assert run.summary["stopped"] and run.summary["distance_ratio"] <= bound < before
