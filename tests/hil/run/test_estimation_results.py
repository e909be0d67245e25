"""`--estimation on`: the ECU without the reference speed (the speed-estimate target on every surface),
on the bus as in `hil sim`; the paper mode is untouched."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hil.run.config import RunConfig
from hil.run.sim import run_cores, simulate
from hil.wire.dbc import load_dbc
from hil.wire.signals import rig_messages
from plant.sensors import Accelerometer
from plant.tire import peak_friction
from rig_testkit import assert_two_processes_equal_single_thread, fresh_virtual_channel, run_cli

SPEED_ERROR_TARGET = 0.02   # |V_est - V|/V above 5 m/s in an emergency stop, every surface


@pytest.mark.parametrize("surface", ["dry", "wet", "snow", "ice"])
def test_speed_estimate_within_two_percent_on_every_surface(surface):
    result = simulate(RunConfig("emergency", surface=surface, estimation=True))
    summary = result.summary
    assert summary["estimation"] is True
    assert summary["stopped"]
    assert summary["max_speed_estimate_error"] <= SPEED_ERROR_TARGET
    assert summary["speed_probes"] >= 1
    assert summary["time_unstable_s"] == 0.0
    assert summary["distance_ratio"] <= 1.03
    trace = result.trace
    # not told the road: it found it (from the dry prior) within 0.05 s of braking, and kept it
    assert summary["friction_tracking_s"] <= 0.05
    braking_mask = (trace["brake_pedal"] > 0.0) & (trace["speed_mps"] > 1.0)
    assert np.all(trace["mu_max_road"] == peak_friction(RunConfig("emergency", surface=surface).load().vehicle
                                                         .surface(surface)))
    assert set(np.unique(trace["mu_max_est"][braking_mask][25:])) == {trace["mu_max_road"][0]}
    # the true speed stays in the plant's trace; the ECU's is the estimate, and the IMU reading is offset
    assert not np.array_equal(trace["speed_est_mps"], trace["speed_mps"])
    braking = (trace["speed_mps"] > 5.0) & (trace["time_s"] > 0.1)
    offset = np.mean(trace["accel_meas_mps2"][braking]) - np.mean(np.gradient(trace["speed_mps"], trace["time_s"])[braking])
    assert offset == pytest.approx(Accelerometer().bias_mps2, abs=0.02)


def test_the_ecu_is_not_told_the_road_with_estimation_on():
    """Give the ECU the wrong surface (dry, while the plant runs ice): the run is the same to the bit."""
    setup = RunConfig("emergency", surface="ice:dry@20", estimation=True).load()
    told = run_cores(setup, exact=True).trace
    wrong = dataclasses.replace(setup, controller=dataclasses.replace(
        setup.controller, surface=setup.vehicle.surface("dry"), surface_name="wet"))
    untold = run_cores(wrong, exact=True).trace
    for name, column in told.items():
        np.testing.assert_array_equal(untold[name], column, err_msg=name)
    # and the paper mode is told (the same swap changes its run)
    paper = RunConfig("emergency", surface="ice:dry@20").load()
    swapped = dataclasses.replace(paper, controller=dataclasses.replace(
        paper.controller, surface=paper.vehicle.surface("dry"), surface_name="wet"))
    assert not np.array_equal(run_cores(swapped, exact=True).trace["speed_mps"],
                              run_cores(paper, exact=True).trace["speed_mps"])


@pytest.mark.parametrize("surface", ["dry", "ice"])
@pytest.mark.parametrize("bias_mps2", [-0.1, 0.3])
def test_speed_estimate_target_holds_for_other_accelerometer_offsets(surface, bias_mps2):
    setup = RunConfig("emergency", surface=surface, estimation=True, seed=2).load()
    setup = dataclasses.replace(setup, settings=dataclasses.replace(
        setup.settings, accelerometer=Accelerometer(bias_mps2=bias_mps2)))
    trace = run_cores(setup, exact=True).trace
    speed = trace["speed_mps"]
    mask = (speed > 5.0) & (trace["brake_pedal"] > 0.0)
    assert np.max(np.abs(trace["speed_est_mps"][mask] - speed[mask]) / speed[mask]) <= SPEED_ERROR_TARGET


def test_paper_mode_has_no_estimator_and_uses_the_reference_speed():
    result = simulate(RunConfig("emergency", surface="wet"))
    summary, trace = result.summary, result.trace
    assert summary["estimation"] is False
    assert "max_speed_estimate_error" not in summary and "speed_probes" not in summary
    np.testing.assert_array_equal(trace["speed_est_mps"], trace["speed_mps"])
    assert np.all(np.isnan(trace["accel_meas_mps2"])) and np.all(np.isnan(trace["accel_bias_est_mps2"]))
    assert not np.any(trace["speed_probe"])


def test_the_car_sensor_set_has_no_reference_speed():
    rig = rig_messages(load_dbc(None))
    paper, car = rig.sensors(False), rig.sensors(True)
    assert "REF_VehicleMotion" in paper and "IMU_Accel" not in paper
    assert "REF_VehicleMotion" not in car and "IMU_Accel" in car
    assert set(car) - {"IMU_Accel"} == set(paper) - {"REF_VehicleMotion"}
    db = load_dbc(None)
    assert db.get_message_by_name("IMU_Accel").cycle_time == 10


def test_lockstep_bus_run_with_estimation_equals_quantized_sim_bit_for_bit(tmp_path):
    args = ["emergency", "--surface", "ice:dry@20", "--estimation", "on"]   # speed and road estimated, a mu-jump
    bus_summary, bus_trace = run_cli(["run", *args, "--bus", fresh_virtual_channel(), "--clock", "lockstep"],
                                     tmp_path / "bus")
    sim_summary, sim_trace = run_cli(["sim", *args, "--quantize"], tmp_path / "simq")
    for name, column in sim_trace.items():
        np.testing.assert_array_equal(bus_trace[name], column, err_msg=name)
    assert bus_summary["max_speed_estimate_error"] == sim_summary["max_speed_estimate_error"] <= SPEED_ERROR_TARGET
    assert bus_summary["friction_tracking_s"] == sim_summary["friction_tracking_s"] <= 0.3
    assert set(np.unique(bus_trace["mu_max_est"])) >= {0.1, 1.0}     # found ice, then dry, from the bus signals
    frames = bus_summary["frames"]
    assert "REF_VehicleMotion" not in frames
    assert frames["IMU_Accel"]["received"] == frames["IMU_Accel"]["sent"] > 0
    log = (tmp_path / "bus" / "bus.log").read_text().splitlines()
    assert not any(" 0C1#" in line for line in log)      # no reference speed on the wire
    imu = [line for line in log if " 0C2#" in line]
    wheels = [line for line in log if " 0C0#" in line]
    assert len(imu) == pytest.approx(len(wheels) / 5, abs=1)   # 10 ms against the 2 ms wheel speeds


@pytest.mark.netns
def test_two_processes_with_estimation_equal_the_single_thread_lockstep(tmp_path, namespace):
    summary = assert_two_processes_equal_single_thread(
        ["emergency", "--surface", "ice:dry@20", "--estimation", "on"], namespace, tmp_path)
    assert summary["max_speed_estimate_error"] <= SPEED_ERROR_TARGET
    assert summary["frames"]["IMU_Accel"]["received"] > 0
    assert summary["friction_tracking_s"] <= 0.3 and summary["jump_recovery_s"] <= 0.3
