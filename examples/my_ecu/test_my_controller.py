"""Five tests of a user's controller on the brake-hil rig (the plugin's `hil_rig` fixture; no conftest needed).

    cd examples/my_ecu && python3 -m pytest                                    # lockstep on python-can's virtual bus
    python3 -m pytest --hil-keep-runs runs/                                    # keep every run folder, with its report
    PYTHONPATH=. python3 -m pytest --hil-bus socketcan:vcan0                   # the same tests, two processes on vcan0
"""
import pytest

from hil.testing import assert_no_controller_faults, assert_no_friction, assert_stable, assert_stops_within

MINE = "my_controller:PiSlipController"


def test_stops_near_the_ideal_distance_on_dry(hil_rig):
    result = hil_rig.run("emergency", controller=MINE)
    assert_no_controller_faults(result)
    assert_stops_within(result, 1.01)


@pytest.mark.parametrize("surface", ["wet", "snow"])
def test_stays_on_the_stable_side_of_the_tyre_peak(hil_rig, surface):
    assert_stable(hil_rig.run("emergency", controller=MINE, surface=surface))


def test_rejects_an_unknown_axle_torque_better_than_the_proposed_law(hil_rig):
    mine = hil_rig.run("emergency", controller=MINE, disturbance_nm=-300.0)
    proposed = hil_rig.run("emergency", controller="proposed", disturbance_nm=-300.0)
    assert mine.summary["max_abs_slip_error"] < proposed.summary["max_abs_slip_error"]
    assert_stable(mine, max_unstable_s=proposed.summary["time_unstable_s"])


def test_recovers_from_locked_wheels(hil_rig):
    result = hil_rig.run("locked", controller=MINE)
    assert result.summary["recovery_time_s"] < 0.2
    assert_stops_within(result, 1.02)   # the integral winds up during the recovery: 1.013 here


def test_drive_cycle_brakes_on_the_motors_alone(hil_rig):
    assert_no_friction(hil_rig.run("us06", controller=MINE))
