"""Controller parameter loading: one-line ParameterErrors naming the key."""
from __future__ import annotations

import re

import pytest

from controller.params import DEFAULT_CONTROLLER_FILE, load_controller
from plant.params import ParameterError

SHIPPED = DEFAULT_CONTROLLER_FILE.read_text()


def _write(tmp_path, text: str):
    path = tmp_path / "ecu.toml"
    path.write_text(text)
    return path


def _replace_line(text: str, key: str, new_line: str | None) -> str:
    pattern = re.compile(rf"^{re.escape(key)}\s*=.*$", re.MULTILINE)
    assert len(pattern.findall(text)) == 1, key
    return pattern.sub(new_line if new_line is not None else "", text)


def _error(path, **kwargs) -> str:
    with pytest.raises(ParameterError) as info:
        load_controller(0.002, "dry", path, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_shipped_file_loads():
    params = load_controller(0.002, "dry")
    assert params.law == "proposed"
    assert params.smc.max_gain_per_tick == 0.35
    assert params.eta_traditional_per_s == pytest.approx(200.0 / 26.8224)


def test_unknown_top_level_key(tmp_path):
    message = _error(_write(tmp_path, "colour = 'red'\n" + SHIPPED))
    assert "colour" in message and "unknown" in message and "ecu.toml" in message


def test_unknown_key_in_a_section(tmp_path):
    text = SHIPPED.replace("[smc]\n", "[smc]\nchatter_gain = 2.0\n")
    message = _error(_write(tmp_path, text))
    assert "smc.chatter_gain" in message and "unknown" in message


@pytest.mark.parametrize("key,named", [("boundary_layer", "smc.boundary_layer"),
                                       ("release_speed_mps", "low_speed.release_speed_mps"),
                                       ("slip_speed_floor_mps", "model.slip_speed_floor_mps"),
                                       ("law", "law")])
def test_missing_key(tmp_path, key, named):
    message = _error(_write(tmp_path, _replace_line(SHIPPED, key, None)))
    assert named in message and "missing" in message


def test_missing_section(tmp_path):
    start = SHIPPED.index("[low_speed]")
    end = SHIPPED.index("[model]")
    message = _error(_write(tmp_path, SHIPPED[:start] + SHIPPED[end:]))
    assert "low_speed" in message and "missing" in message


@pytest.mark.parametrize("value", ['"sliding"', '"Proposed"', "1"])
def test_bad_law_name_in_file(tmp_path, value):
    message = _error(_write(tmp_path, _replace_line(SHIPPED, "law", f"law = {value}")))
    assert message.count("law") >= 1 and "unknown controller" in message


def test_bad_law_name_as_argument():
    message = _error(DEFAULT_CONTROLLER_FILE, law="pid")
    assert "law" in message and "pid" in message


def test_with_law_rejects_unknown():
    params = load_controller(0.002, "dry")
    assert params.with_law("traditional").law == "traditional"
    with pytest.raises(ParameterError, match="unknown controller"):
        params.with_law("bang-bang")


@pytest.mark.parametrize("value", ["0.0", "-0.5", "1.0000001", "2", "nan", "true"])
def test_max_gain_per_tick_outside_0_1_rejected(tmp_path, value):
    message = _error(_write(tmp_path, _replace_line(SHIPPED, "max_gain_per_tick", f"max_gain_per_tick = {value}")))
    assert "smc.max_gain_per_tick" in message


@pytest.mark.parametrize("value", ["1.0", "0.001"])
def test_max_gain_per_tick_edges_accepted(tmp_path, value):
    path = _write(tmp_path, _replace_line(SHIPPED, "max_gain_per_tick", f"max_gain_per_tick = {value}"))
    params = load_controller(0.002, "dry", path)
    assert params.smc.max_gain_per_tick == float(value)
    assert params.gain_speed_floor_mps == pytest.approx(200.0 * 0.002 / (float(value) * 0.1))


@pytest.mark.parametrize("key,value,named", [("eta_mps2", "0", "smc.eta_mps2"),
                                             ("boundary_layer", "-0.1", "smc.boundary_layer"),
                                             ("release_speed_mps", "0.5", "low_speed.release_speed_mps"),
                                             ("standstill_speed_mps", "1.0", "low_speed.standstill_speed_mps"),
                                             ("slip_speed_floor_mps", "0", "model.slip_speed_floor_mps"),
                                             ("eta_mps2", '"fast"', "smc.eta_mps2")])
def test_non_physical_values_rejected(tmp_path, key, value, named):
    message = _error(_write(tmp_path, _replace_line(SHIPPED, key, f"{key} = {value}")))
    assert named in message


def test_malformed_toml(tmp_path):
    message = _error(_write(tmp_path, SHIPPED + "\n[smc\n"))
    assert "ecu.toml" in message


def test_missing_file(tmp_path):
    message = _error(tmp_path / "nope.toml")
    assert "nope.toml" in message and "not found" in message


def test_control_period_must_be_positive():
    with pytest.raises(ParameterError, match="control period"):
        load_controller(0.0, "dry")


def test_unknown_surface():
    with pytest.raises(ParameterError, match="surface"):
        load_controller(0.002, "gravel")


def test_derived_constants_are_computed_once_per_params_and_follow_replace():
    """The control step reads eta_trad, V_floor and J_w every tick: computed once per params object, by the
    same expressions (bit for bit), and a replaced params (another period, another model) gets its own."""
    import dataclasses

    params = load_controller(0.002, "dry")
    smc, model = params.smc, params.model
    assert params.gain_speed_floor_mps == smc.eta_mps2 * 0.002 / (smc.max_gain_per_tick * smc.boundary_layer)
    assert params.eta_traditional_per_s == smc.eta_mps2 / smc.traditional_gain_match_speed_mps
    assert params.axle_inertias_kgm2 == (model.axle_inertia_kgm2("front"), model.axle_inertia_kgm2("rear"))
    assert "gain_speed_floor_mps" in vars(params)            # cached on the instance
    faster = dataclasses.replace(params, control_period_s=0.001)
    assert faster.gain_speed_floor_mps == smc.eta_mps2 * 0.001 / (smc.max_gain_per_tick * smc.boundary_layer)
    assert faster == dataclasses.replace(faster)             # equality and replace see the fields only
    heavier = dataclasses.replace(params, model=dataclasses.replace(
        model, front_wheel=dataclasses.replace(model.front_wheel, wheel_inertia_kgm2=2.0)))
    assert heavier.axle_inertias_kgm2[0] == heavier.model.axle_inertia_kgm2("front") != params.axle_inertias_kgm2[0]


def test_sensor_noise_is_validated_and_absent_means_every_stuck_check_off(tmp_path):
    assert load_controller(0.002, "dry").sensor_noise.wheel_slip_noise_relative == 0.05
    text = SHIPPED.replace("wheel_slip_noise_relative = 0.05", "wheel_slip_noise_relative = -0.05")
    assert "sensor_noise.wheel_slip_noise_relative" in _error(_write(tmp_path, text))
    start, end = SHIPPED.index("[sensor_noise]"), SHIPPED.index("[estimation]")
    params = load_controller(0.002, "dry", _write(tmp_path, SHIPPED[:start] + SHIPPED[end:]))
    assert params.sensor_noise.wheel_slip_noise_relative == 0.0 and params.sensor_noise.vehicle_speed_noise_mps == 0.0
