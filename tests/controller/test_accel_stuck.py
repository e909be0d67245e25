"""The accelerometer's stuck-signal check (controller.accel_stuck): the repeat probability against a Monte Carlo of
a quantised noisy sensor, the debounce count it gives, the latch, and the commanded acceleration (Eq. 12)."""
from __future__ import annotations

import numpy as np
import pytest

from controller.accel_stuck import (StuckSignal, commanded_acceleration_mps2, repeat_probability,
                                    stuck_frames)
from plant.params import load_vehicle

SIGMA, LSB = 0.05, 0.001     # the plant's accelerometer noise (plant.sensors.Accelerometer), IMU_Accel.LongAccel


@pytest.mark.parametrize("frames, chunks, rel", [(2, 1, 0.05), (3, 6, 0.2)])
def test_the_repeat_probability_is_that_of_rounded_gaussian_draws(frames, chunks, rel):
    """A Monte Carlo of the quantised sensor (2e6 draws a chunk; ~440 hits of 3 repeats: 5 % sampling sigma)."""
    rng = np.random.default_rng(5)
    hits = 0
    for _ in range(chunks):
        draws = np.round((-2.0 + SIGMA * rng.standard_normal((2_000_000, frames))) / LSB)
        hits += int(np.count_nonzero(np.all(draws == draws[:, :1], axis=1)))
    assert hits / (2_000_000 * chunks) == pytest.approx(repeat_probability(frames, SIGMA, LSB), rel=rel)


def test_five_frames_with_the_packaged_noise_and_lsb_and_none_where_the_noise_does_not_reach_the_lsb():
    assert repeat_probability(4, SIGMA, LSB) > 1e-8 >= repeat_probability(5, SIGMA, LSB)
    assert stuck_frames(SIGMA, LSB) == 5
    assert stuck_frames(0.5, LSB) == 4                  # noisier: repeats rarer, fewer frames
    assert stuck_frames(1.9 * LSB, LSB) is None and stuck_frames(0.0, LSB) is None


def test_the_check_latches_at_the_nth_frame_of_one_raw_value_and_a_change_restarts_the_count():
    check = StuckSignal(5)
    values = [0.1, 0.2, 0.2, 0.2, 0.2, 0.3, 0.3, 0.3, 0.3]
    assert not any(check.sample(v, 0.01 * k) for k, v in enumerate(values)) and not check.stuck
    found = [check.sample(0.3, 0.09), check.sample(0.3, 0.10)]
    assert found == [True, False] and check.stuck and check.stuck_at_s == 0.09
    assert not check.sample(0.4, 0.11) and check.stuck                          # latched
    off = StuckSignal(None)
    assert not any(off.sample(0.0, k) for k in range(20)) and not off.stuck


def test_the_commanded_acceleration_is_eq_12_with_the_net_axle_torques_as_tyre_forces():
    model = load_vehicle()
    body = model.body
    r_f, r_r = model.front_wheel.loaded_radius_m, model.rear_wheel.loaded_radius_m
    accel = commanded_acceleration_mps2(-2000.0, -1000.0, 20.0, model)
    assert accel == pytest.approx((-2000.0 / r_f - 1000.0 / r_r - body.drag_force_n(20.0)) / body.mass_kg, rel=1e-12)
    assert commanded_acceleration_mps2(0.0, 0.0, 0.0, model) == 0.0
