"""RunConfig: validated once, from the CLI's arguments and back to a node's command line."""
from __future__ import annotations

import math

import pytest

from hil.cli import build_parser
from hil.errors import HilError
from hil.run.config import RunConfig


def test_from_args_reads_every_option():
    args = build_parser("run").parse_args(
        ["run", "locked", "--controller", "traditional", "--surface", "ice", "--seed", "7", "--disturbance", "-300",
         "--no-noise", "--bus", "udp_multicast", "--clock", "realtime", "--time-scale", "0.5", "--codec", "reference",
         "--startup-timeout", "9"])
    config = RunConfig.from_args(args)
    assert config == RunConfig("locked", law="traditional", surface="ice", seed=7, disturbance_nm=-300.0,
                               noise=False, bus="udp_multicast", clock="realtime", time_scale=0.5, codec="reference",
                               startup_timeout_s=9.0)


@pytest.mark.parametrize("kind", ["ecu", "plant"])
def test_to_argv_starts_a_node_with_the_same_config(kind):
    config = RunConfig("us06", law="traditional", surface="wet", seed=3, disturbance_nm=-1e-3, noise=False,
                       bus="udp_multicast", clock="lockstep", time_scale=0.25, codec="reference",
                       startup_timeout_s=5.0)
    argv = config.to_argv(kind)
    back = RunConfig.from_args(build_parser(kind).parse_args(argv))
    if kind == "plant":   # the plant neither knows nor needs the law
        assert back == config.replace(law=None)
    else:                 # the ECU has no scenario, seed or disturbance of its own; it knows the sensors' noise
        assert back == RunConfig(law="traditional", surface="wet", bus="udp_multicast", clock="lockstep",
                                 time_scale=0.25, codec="reference", startup_timeout_s=5.0, noise=False)
        assert back.load_controller().sensor_noise.wheel_slip_noise_relative == 0.0   # its stuck checks are off


@pytest.mark.parametrize("changes, fragment", [
    ({"disturbance_nm": math.nan}, "--disturbance must be a finite axle torque in [-5000, 5000]"),
    ({"disturbance_nm": math.inf}, "--disturbance"),
    ({"disturbance_nm": 5000.0 + 1e-9}, "--disturbance"),
    ({"disturbance_nm": -5000.0 - 1e-9}, "--disturbance"),
    ({"seed": -1}, "--seed must be an integer"),
    ({"time_scale": 0.0}, "--time-scale must be in"),
    ({"time_scale": math.inf}, "--time-scale must be in"),
    ({"startup_timeout_s": -1.0}, "--startup-timeout must be a positive"),
    ({"clock": "wall"}, "--clock must be one of"),
    ({"codec": "c"}, "--codec must be one of"),
])
def test_impossible_values_are_one_line_errors(changes, fragment):
    with pytest.raises(HilError) as error:
        RunConfig("emergency", **changes)
    assert fragment in str(error.value) and "\n" not in str(error.value)


def test_the_range_edges_are_accepted():
    assert RunConfig(disturbance_nm=5000.0).disturbance_nm == 5000.0
    assert RunConfig(disturbance_nm=-5000.0, seed=0).seed == 0
