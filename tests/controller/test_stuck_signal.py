"""The stuck-signal check with a state-dependent noise (controller.stuck_signal, the wheel speeds): the frames a run
needs follow its least noisy frame (P_n <= 1e-8 at +-eps of each bound), a frame below 2 LSB is not counted, and
without the latch the check clears at the first frame with another value."""
from __future__ import annotations

import pytest

from controller.stuck_signal import FALSE_RATE, StuckSignal, repeat_probability, stuck_frames

LSB = 0.005    # WSS_WheelSpeeds.WheelSpeedFront [rad/s]


def _frames_to_find(check: StuckSignal, sigma: float, limit: int = 80) -> int | None:
    for frame in range(1, limit + 1):
        if check.sample(1.0, 0.002 * frame, sigma):
            return frame
    return None


@pytest.mark.parametrize("sigma", [2.0 * LSB, 0.0365, 0.163, 0.35, 5.0])
def test_a_run_needs_the_frames_of_a_fixed_noise_of_its_sigma(sigma):
    assert _frames_to_find(StuckSignal(None, lsb=LSB, latch=False), sigma) == stuck_frames(sigma, LSB)


def test_each_bound_is_where_p_n_reaches_the_false_rate():
    for n in range(3, 12):    # n = 11 is the last whose sigma reaches 2 LSB
        check = StuckSignal(None, lsb=LSB)
        bound = check._sigma_for[n - 2]
        assert repeat_probability(n, bound * (1 + 1e-9), LSB) <= FALSE_RATE < repeat_probability(n, bound * (1 - 1e-9), LSB)
        assert _frames_to_find(StuckSignal(None, lsb=LSB), bound * (1 + 1e-9)) <= n
        assert _frames_to_find(StuckSignal(None, lsb=LSB), bound * (1 - 1e-9)) > n


def test_the_least_noisy_frame_of_a_run_sets_its_count_and_a_silent_frame_restarts_it():
    check = StuckSignal(None, lsb=LSB, latch=False)
    # four frames at 0.35 rad/s (5 needed), then one at 0.02 (9 needed for the run): not found at the 5th
    assert not any(check.sample(1.0, k, 0.35) for k in range(4))
    assert not check.sample(1.0, 4, 0.02)
    assert stuck_frames(0.35, LSB) == 5 and stuck_frames(0.02, LSB) == 9
    assert [check.sample(1.0, k, 0.35) for k in range(5, 9)] == [False, False, False, True]
    # a frame whose noise does not reach 2 LSB (free rolling) says nothing: it neither counts nor ends the run
    other = StuckSignal(None, lsb=LSB, latch=False)
    assert not any(other.sample(2.0, k, 0.35) for k in range(4))
    assert not other.sample(2.0, 4, 1.9 * LSB) and not other.sample(2.0, 5, None)
    assert other.sample(2.0, 6, 0.35)                                      # the 5th frame that counts
    assert other.sample(2.0, 7, 0.0) and other.stuck                      # found stuck: it stays so through it
    assert not other.sample(2.005, 8, 0.0) and not other.stuck            # until the value moves
    assert _frames_to_find(StuckSignal(None, lsb=LSB), 0.0) is None      # a noise-free sensor: never
    assert _frames_to_find(StuckSignal(None, lsb=LSB), None) is None     # no sigma known: never


def test_without_the_latch_it_holds_while_the_value_stays_and_clears_at_the_next_value():
    check = StuckSignal(None, lsb=LSB, latch=False)
    assert [check.sample(1.0, k, 0.35) for k in range(7)] == [False] * 4 + [True] * 3
    assert check.stuck and check.stuck_at_s == 4 and check.detections == 1
    assert not check.sample(1.005, 7, 0.35) and not check.stuck            # the sensor moves again
    assert [check.sample(1.005, k, 0.35) for k in range(8, 12)] == [False, False, False, True]
    assert check.detections == 2 and check.stuck_at_s == 4                # the first detection is kept
