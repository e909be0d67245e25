"""The controller registry and the ECU's containment of a controller that breaks the contract."""
from __future__ import annotations

import math
import os
import subprocess
import sys
from importlib import metadata

import numpy as np
import pytest

from controller.brake_controller import ControllerOutput, Mode
from controller.brake_controller import step as law_step
from controller.protocol import Controller
from hil.errors import HilError
from hil.nodes.controllers import (ENTRY_POINT_GROUP, build_controller, check_controller_spec, controller_names,
                                   register_controller, resolve_controller, unregister_controller)
from hil.run.config import RunConfig
from hil.run.sim import simulate
from faulty_controllers import Raises, ReturnsNan, ReturnsNone, ReturnsTooMuch


@pytest.fixture
def registered():
    names = []

    def register(name, factory):
        names.append(register_controller(name, factory))
        return name
    yield register
    for name in names:
        unregister_controller(name)


def test_builtin_laws_are_entry_points_of_the_same_group():
    entries = {entry.name: entry.value for entry in metadata.entry_points(group=ENTRY_POINT_GROUP)}
    assert entries["proposed"] == "controller.protocol:proposed"
    assert entries["traditional"] == "controller.protocol:traditional"
    assert {"proposed", "traditional"} <= set(controller_names())


@pytest.mark.parametrize("law", ["proposed", "traditional"])
def test_builtin_factory_steps_exactly_like_the_law(law):
    params = RunConfig("emergency", law=law).load_controller()
    controller, state = build_controller(law, params)
    assert isinstance(controller, Controller)
    from test_ecu_node import SENSORS

    from controller.brake_controller import ControllerState, Measurements

    meas = Measurements(**SENSORS)
    ours, ours_state = controller.step(meas, state)
    direct, direct_state = law_step(meas, ControllerState(), params)
    assert ours == direct and ours_state == direct_state and ours.mode == Mode.SMC_BRAKING


def test_module_factory_spec_resolves():
    assert resolve_controller("faulty_controllers:Raises") is Raises
    assert check_controller_spec("faulty_controllers:Raises")


@pytest.mark.parametrize("spec, words", [
    ("pid", ["unknown controller", "proposed", "module:factory"]),
    ("no_such_module_xyz:make", ["no module named 'no_such_module_xyz'"]),
    ("faulty_controllers:Missing", ["has no attribute 'Missing'"]),
    ("faulty_controllers:math", ["not callable"]),
    (":make", ["expected package.module:factory"]),
])
def test_bad_spec_is_one_line_error(spec, words):
    with pytest.raises(HilError) as info:
        resolve_controller(spec)
    text = str(info.value)
    assert "\n" not in text and spec in text
    for word in words:
        assert word in text


def test_factory_that_raises_or_returns_junk_is_one_line_error(registered):
    def broken(params):
        raise RuntimeError("no licence")
    registered("t-broken", broken)
    registered("t-junk", lambda params: object())
    with pytest.raises(HilError, match="t-broken: the factory raised RuntimeError: no licence"):
        simulate(RunConfig("emergency", law="t-broken"))
    with pytest.raises(HilError, match="t-junk: the factory returned a object"):
        simulate(RunConfig("emergency", law="t-junk"))


@pytest.mark.parametrize("factory, kind, safe", [
    (Raises, "raised", True), (ReturnsNan, "non_finite", True), (ReturnsNone, "bad_output", True),
    (ReturnsTooMuch, "out_of_range", False),
])
def test_faulty_controller_is_contained_and_named(registered, tmp_path, factory, kind, safe):
    name = registered(f"t-{kind}", factory)
    result = simulate(RunConfig("emergency", law=name, quantize=True))
    faults = result.summary["controller_faults"]
    assert faults["name"] == name and result.summary["controller"] == name
    assert faults["faults"][kind] > 0
    assert sum(faults["faults"].values()) == faults["faults"][kind]
    assert faults["first"][kind].startswith("tick ")
    mode = result.trace["mode"]
    if safe:
        assert faults["safe_state_ticks"] == faults["faults"][kind]
        assert np.count_nonzero(mode == Mode.SAFE_STATE) == faults["safe_state_ticks"]
        # the safe state: no regen, friction from the pedal
        assert np.all(result.trace["torque_motor_front_nm"][mode == Mode.SAFE_STATE] == 0.0)
    else:
        assert faults["safe_state_ticks"] == 0
        assert result.trace["torque_friction_front_nm"].max() == pytest.approx(16383.75)
    assert result.summary["stopping_distance_m"] is not None and math.isfinite(result.summary["stopping_distance_m"])
    report = result.report(tmp_path / "run").read_text()
    assert "## Controller faults" in report and name in report and faults["first"][kind] in report


def test_raise_only_below_20mps_is_safe_state_only_there(registered):
    name = registered("t-raise20", Raises)
    result = simulate(RunConfig("emergency", law=name, noise=False))
    speed, mode = result.trace["speed_mps"], result.trace["mode"]
    assert not np.any(mode[speed > 20.5] == Mode.SAFE_STATE)
    assert np.all(mode[(speed < 19.5) & (speed > 1.0)] == Mode.SAFE_STATE)


def test_bus_run_names_the_fault(registered, tmp_path):
    from hil.run.busrun import run_on_bus
    from hil.wire.bus import resolve_bus

    name = registered("t-nan-bus", ReturnsNan)
    config = RunConfig("emergency", law=name, bus="virtual", clock="lockstep")
    result = run_on_bus(config.load(), resolve_bus("virtual"), "lockstep", tmp_path)
    faults = result.summary["controller_faults"]
    assert faults["name"] == name and faults["faults"]["non_finite"] == faults["safe_state_ticks"] > 100
    assert "controller fault: t-nan-bus returned a NaN/inf command" in result.report(tmp_path).read_text()


def test_cli_runs_a_module_controller_and_names_its_fault(tmp_path):
    from pathlib import Path

    root = Path(__file__).resolve().parents[3]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parent)}
    completed = subprocess.run(
        [sys.executable, "-m", "hil", "sim", "emergency", "--controller", "faulty_controllers:Raises",
         "--no-report", "--out", str(tmp_path / "run")], cwd=root, env=env, capture_output=True, text=True,
        timeout=300)
    assert completed.returncode == 0, completed.stderr
    assert "controller fault: faulty_controllers:Raises raised an exception" in completed.stdout
    assert "ZeroDivisionError: speed below 20" in completed.stdout
    assert "Traceback" not in completed.stderr
    bad = subprocess.run([sys.executable, "-m", "hil", "sim", "emergency", "--controller", "nosuch:thing",
                          "--out", str(tmp_path / "bad")], cwd=root, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "nosuch" in bad.stderr
    assert not (tmp_path / "bad").exists()
