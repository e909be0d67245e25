"""plant.params: the shipped vehicle file loads; bad files fail with a one-line ParameterError naming the key."""
from __future__ import annotations

import dataclasses
import math

import pytest

from importlib import resources
from pathlib import Path

from plant.params import (DEFAULT_VEHICLE_FILE, BodyParams, ParameterError, SurfaceParams, data_file, load_vehicle,
                          read_toml, vehicle_file, vehicle_from_dict)
from plant_testkit import SURFACE_NAMES, shipped_raw, shipped_toml_text, shipped_vehicle, toml_with

SECTIONS = ("body", "front_wheel", "rear_wheel", "rolling_resistance", "front_motor", "rear_motor", "battery",
            "friction_brake")


def _load_text(tmp_path, text: str):
    path = tmp_path / "vehicle.toml"
    path.write_text(text)
    return load_vehicle(path)


def _error_from_text(tmp_path, text: str) -> str:
    with pytest.raises(ParameterError) as info:
        _load_text(tmp_path, text)
    message = str(info.value)
    assert "\n" not in message, f"not one line: {message!r}"
    return message


def _error_from_dict(data: dict) -> str:
    with pytest.raises(ParameterError) as info:
        vehicle_from_dict(data)
    message = str(info.value)
    assert "\n" not in message, f"not one line: {message!r}"
    return message


def _all_keys():
    raw = shipped_raw()
    keys = [(section, key) for section in SECTIONS for key in raw[section]]
    keys += [(f"surfaces.{name}", key) for name in raw["surfaces"] for key in raw["surfaces"][name]]
    return keys


def _table(data: dict, section: str) -> dict:
    for part in section.split("."):
        data = data[part]
    return data


# --- the shipped file ---------------------------------------------------------------------------


def test_shipped_file_loads_with_the_values_written_in_it():
    vehicle = shipped_vehicle()
    raw = shipped_raw()
    assert vehicle.name == "lyriq_awd"
    assert set(vehicle.surfaces) == set(SURFACE_NAMES)
    for section in SECTIONS:
        for key, value in raw[section].items():
            assert getattr(getattr(vehicle, section), key) == value, f"{section}.{key}"
    for name, table in raw["surfaces"].items():
        for key, value in table.items():
            assert getattr(vehicle.surface(name), key) == value
    assert vehicle.body.cg_to_rear_axle_m == pytest.approx(3.094 - 1.578, abs=1e-12)
    assert len(vehicle.cell_soc) == 21 and vehicle.cell_soc[0] == 0.0 and vehicle.cell_soc[-1] == 1.0
    assert isinstance(vehicle.battery.cells_series, int) and vehicle.battery.cells_series == 96


def test_dataclasses_are_frozen():
    vehicle = shipped_vehicle()
    with pytest.raises(dataclasses.FrozenInstanceError):
        vehicle.body.mass_kg = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        vehicle.surface("dry").mu_scale = 0.5
    with pytest.raises(dataclasses.FrozenInstanceError):
        vehicle.name = "other"


def test_axle_inertia_is_two_wheels_plus_rotor_times_gear_squared():
    vehicle = shipped_vehicle()
    # 2 * 1.0 + 0.035 * 11^2 from the TOML numbers
    assert vehicle.axle_inertia_kgm2("front") == pytest.approx(2 * 1.0 + 0.035 * 121.0, rel=1e-12)
    # distinct front/rear values catch a front/rear mix-up
    tweaked = dataclasses.replace(
        vehicle,
        front_wheel=dataclasses.replace(vehicle.front_wheel, wheel_inertia_kgm2=1.3),
        rear_motor=dataclasses.replace(vehicle.rear_motor, gear_ratio=9.0, rotor_inertia_kgm2=0.05))
    assert tweaked.axle_inertia_kgm2("front") == pytest.approx(2.6 + 0.035 * 121.0, rel=1e-12)
    assert tweaked.axle_inertia_kgm2("rear") == pytest.approx(2.0 + 0.05 * 81.0, rel=1e-12)


def test_unknown_surface_names_it_and_lists_the_known():
    with pytest.raises(ParameterError) as info:
        shipped_vehicle().surface("gravel")
    message = str(info.value)
    assert "'gravel'" in message and all(name in message for name in SURFACE_NAMES)


# --- bad files, end to end through load_vehicle ---------------------------------------------------


def test_unknown_key_names_it(tmp_path):
    message = _error_from_text(tmp_path, toml_with(shipped_toml_text(), "body", "mass_lb", "5842.0"))
    assert "body.mass_lb" in message and "unknown" in message


def test_missing_key_names_it(tmp_path):
    message = _error_from_text(tmp_path, toml_with(shipped_toml_text(), "body", "mass_kg", None))
    assert "body.mass_kg" in message and "missing" in message


@pytest.mark.parametrize("section, key, literal", [
    ("body", "mass_kg", "-2650.0"),
    ("body", "mass_kg", "0.0"),
    ("front_motor", "efficiency", "1.2"),
    ("rear_motor", "efficiency", "0.0"),
    ("body", "mass_kg", "nan"),
    ("body", "cg_height_m", "inf"),
    ("body", "mass_kg", "true"),
    ("body", "mass_kg", '"2650"'),
    ("battery", "cells_series", "96.5"),
    ("battery", "cells_parallel", "true"),
    ("battery", "charge_taper_start_soc", "1.5"),
    ("front_wheel", "damping_nmspr", "-0.1"),
    ("rolling_resistance", "coefficient_a", "-3.6"),
    ("friction_brake", "max_torque_rear_nm", "-1.0"),
    ("surfaces.wet", "peak_d", "-0.82"),
    ("surfaces.ice", "stiffness_b", "nan"),
])
def test_non_physical_or_mistyped_value_names_the_key(tmp_path, section, key, literal):
    message = _error_from_text(tmp_path, toml_with(shipped_toml_text(), section, key, literal))
    assert f"{section}.{key}" in message
    assert message.startswith(str(tmp_path / "vehicle.toml"))  # ... and the file it came from


def test_zero_damping_and_negative_curvature_are_allowed(tmp_path):
    text = toml_with(shipped_toml_text(), "front_wheel", "damping_nmspr", "0.0")
    text = toml_with(text, "surfaces.dry", "curvature_e", "-0.5")
    vehicle = _load_text(tmp_path, text)
    assert vehicle.front_wheel.damping_nmspr == 0.0 and vehicle.surface("dry").curvature_e == -0.5


def test_malformed_toml_is_one_line(tmp_path):
    message = _error_from_text(tmp_path, shipped_toml_text().replace("mass_kg = 2650.0", "mass_kg = = 2650.0"))
    assert message.startswith(f"{tmp_path / 'vehicle.toml'}: not a TOML file: ") and "line" in message


def test_missing_file_is_a_parameter_error(tmp_path):
    with pytest.raises(ParameterError) as info:
        load_vehicle(tmp_path / "nope.toml")
    assert str(info.value) == f"{tmp_path / 'nope.toml'}: not found"


def test_directory_is_a_one_line_parameter_error(tmp_path):
    """``--vehicle DIR`` / ``--controller-config DIR``: one line naming the path, no traceback."""
    with pytest.raises(ParameterError) as info:
        load_vehicle(tmp_path)
    message = str(info.value)
    assert message.startswith(f"{tmp_path}: is a directory") and "\n" not in message


@pytest.mark.parametrize("content, fragment", [
    (b"\xff\xfe\x00\x00 binary", "not a TOML file: "),               # not UTF-8
    (b"PK\x03\x04 not toml at all", "not a TOML file: "),             # a zip, say
    (b"[body]\nmass_kg = 1\n[body]\nmass_kg = 2\n", "not a TOML file: "),  # duplicate table
    (b"key = 'unterminated\n", "not a TOML file: "),
])
def test_read_toml_rejects_non_toml_content_in_one_line(tmp_path, content, fragment):
    path = tmp_path / "params.toml"
    path.write_bytes(content)
    with pytest.raises(ParameterError) as info:
        read_toml(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {fragment}") and len(message) > len(f"{path}: {fragment}")
    assert "\n" not in message


def test_read_toml_accepts_str_paths_and_returns_the_table(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text("a = 1\n[b]\nc = 'd'\n")
    assert read_toml(str(path)) == {"a": 1, "b": {"c": "d"}}


# --- shipped files, located through importlib.resources ------------------------------------------


def test_shipped_files_are_package_resources():
    vehicles = resources.files("plant") / "vehicles"
    assert DEFAULT_VEHICLE_FILE == Path(str(vehicles / "lyriq_awd.toml")) and DEFAULT_VEHICLE_FILE.is_file()
    assert vehicle_file("lyriq_awd.toml") == DEFAULT_VEHICLE_FILE
    assert data_file("us06.csv") == Path(str(resources.files("plant") / "data" / "us06.csv"))
    for name in ("us06.csv", "ecm_100Ah_cell_25C.csv", "README.md"):
        assert data_file(name).is_file(), name


def test_vehicle_file_keeps_absolute_paths_and_nests_relative_ones(tmp_path):
    assert vehicle_file(tmp_path / "mine.toml") == tmp_path / "mine.toml"
    assert vehicle_file("variants/mine.toml") == DEFAULT_VEHICLE_FILE.parent / "variants" / "mine.toml"


def test_default_cell_table_is_the_shipped_one_whatever_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    vehicle = vehicle_from_dict(shipped_raw())
    assert vehicle.cell_soc == shipped_vehicle().cell_soc and len(vehicle.cell_soc) == 21


def test_missing_cell_table_names_the_key(tmp_path):
    text = toml_with(shipped_toml_text(), "battery", "cell_table", '"no_such_cell.csv"')
    message = _error_from_text(tmp_path, text)
    assert "battery.cell_table" in message and "no_such_cell.csv" in message


@pytest.mark.parametrize("csv_text, fragment", [
    ("soc,ocv_V\n0.0,3.2\n1.0,4.1\n", "Rint_dc_ohm"),                       # column missing
    ("soc,ocv_V,Rint_dc_ohm\n0.0,3.2,1e-3\n1.0,abc,1e-3\n", "numeric"),     # not a number
    ("soc,ocv_V,Rint_dc_ohm\n0.0,3.2,1e-3\n0.9,4.1,1e-3\n", "SOC 0..1"),    # does not reach SOC 1
    ("soc,ocv_V,Rint_dc_ohm\n0.0,3.2,1e-3\n0.5,3.6,1e-3\n0.5,3.7,1e-3\n1.0,4.1,1e-3\n", "SOC 0..1"),
    ("soc,ocv_V,Rint_dc_ohm\n0.0,3.2,0.0\n1.0,4.1,1e-3\n", "non-positive"),
])
def test_bad_cell_table_names_the_key(tmp_path, csv_text, fragment):
    (tmp_path / "cells.csv").write_text(csv_text)
    data = shipped_raw()
    data["battery"]["cell_table"] = "cells.csv"
    with pytest.raises(ParameterError) as info:
        vehicle_from_dict(data, data_dir=tmp_path)
    message = str(info.value)
    assert "\n" not in message and "battery.cell_table" in message and fragment in message


# --- every key, through vehicle_from_dict ---------------------------------------------------------


@pytest.mark.parametrize("section, key", _all_keys())
def test_every_missing_key_is_named(section, key):
    data = shipped_raw()
    del _table(data, section)[key]
    assert f"{section}.{key}: missing key" in _error_from_dict(data)


@pytest.mark.parametrize("section, key", [
    (section, key) for section, key in _all_keys()
    if key not in ("load_exponent", "pressure_exponent", "curvature_e", "cell_table")])
def test_every_physical_quantity_rejects_a_negative_value(section, key):
    data = shipped_raw()
    table = _table(data, section)
    table[key] = -abs(table[key]) - 1
    assert f"{section}.{key}" in _error_from_dict(data)


@pytest.mark.parametrize("key", ["name", "body", "surfaces", "battery"])
def test_missing_top_level_table_is_named(key):
    data = shipped_raw()
    del data[key]
    assert f"{key}: missing key" in _error_from_dict(data)


def test_unknown_top_level_key_and_empty_surfaces():
    data = shipped_raw()
    data["trailer"] = {"mass_kg": 500.0}
    assert "trailer: unknown key" in _error_from_dict(data)
    data = shipped_raw()
    data["surfaces"] = {}
    assert "surfaces" in _error_from_dict(data)


def test_section_that_is_not_a_table():
    data = shipped_raw()
    data["body"] = 2650.0
    assert "body: expected a table" in _error_from_dict(data)


def test_cg_behind_the_rear_axle_is_rejected():
    data = shipped_raw()
    data["body"]["cg_to_front_axle_m"] = data["body"]["wheelbase_m"]
    assert "body.cg_to_front_axle_m" in _error_from_dict(data)


def test_tyre_curve_without_peak_below_full_slip_is_rejected():
    data = shipped_raw()
    data["surfaces"]["dry"]["shape_c"] = 1.0   # sin(atan(x)) rises monotonically: no peak in (0, 1]
    assert "surfaces.dry" in _error_from_dict(data)


def test_integer_literals_become_floats():
    data = shipped_raw()
    data["body"]["mass_kg"] = 2650
    body = vehicle_from_dict(data).body
    assert isinstance(body.mass_kg, float) and body.mass_kg == 2650.0


def test_drag_force_opposes_motion():
    body: BodyParams = shipped_vehicle().body
    expected = 0.5 * 1.2 * 0.29 * 2.7 * 20.0 ** 2
    assert body.drag_force_n(20.0) == pytest.approx(expected, rel=1e-12)
    assert body.drag_force_n(-20.0) == pytest.approx(-expected, rel=1e-12)
    assert body.drag_force_n(0.0) == 0.0


def test_surface_params_hashable_for_the_tire_cache():
    surface = shipped_vehicle().surface("dry")
    assert hash(surface) == hash(SurfaceParams(10.0, 1.9, 1.0, 0.97, 1.0))
    assert math.isclose(shipped_vehicle().battery.cell_capacity_c, 103.0 * 3600.0)


def test_derived_constants_equal_their_formulas_once_per_instance_and_follow_replace():
    """The algebra reads l_r, 0.5*rho*C_d*A, M/l_0, J_w and Q_n [C] every tick: cached on the instance, the
    same value as the formula (bit for bit), and a replaced section (dataclasses.replace) computes its own."""
    vehicle = vehicle_from_dict(shipped_raw())      # a fresh instance: nothing cached yet
    body = vehicle.body
    assert "drag_factor_kgpm" not in vars(body)
    assert body.cg_to_rear_axle_m == body.wheelbase_m - body.cg_to_front_axle_m
    assert body.drag_factor_kgpm == 0.5 * body.air_density_kgpm3 * body.drag_coefficient * body.frontal_area_m2
    assert body.load_scale_kgpm == body.mass_kg / body.wheelbase_m
    assert {"cg_to_rear_axle_m", "drag_factor_kgpm", "load_scale_kgpm"} <= set(vars(body))
    for speed in (-33.3, -1e-3, 0.0, 0.7, 26.8224, 61.0):   # Eq. 1's drag: the same products, left to right
        assert body.drag_force_n(speed) == (0.5 * body.air_density_kgpm3 * body.drag_coefficient
                                            * body.frontal_area_m2 * speed * abs(speed))
    moved = dataclasses.replace(body, cg_to_front_axle_m=1.1, mass_kg=3000.0, drag_coefficient=0.35)
    assert moved.cg_to_rear_axle_m == moved.wheelbase_m - 1.1 != body.cg_to_rear_axle_m
    assert moved.load_scale_kgpm == 3000.0 / moved.wheelbase_m
    assert moved.drag_factor_kgpm == 0.5 * moved.air_density_kgpm3 * 0.35 * moved.frontal_area_m2
    assert moved == dataclasses.replace(moved) and body == vehicle_from_dict(shipped_raw()).body   # fields only

    def inertia(wheel, motor):
        return 2.0 * wheel.wheel_inertia_kgm2 + motor.rotor_inertia_kgm2 * motor.gear_ratio ** 2

    assert vehicle.axle_inertia_kgm2("front") == inertia(vehicle.front_wheel, vehicle.front_motor)
    assert vehicle.axle_inertia_kgm2("rear") == inertia(vehicle.rear_wheel, vehicle.rear_motor)
    heavier = dataclasses.replace(vehicle, rear_wheel=dataclasses.replace(vehicle.rear_wheel, wheel_inertia_kgm2=3.0))
    assert heavier.axle_inertia_kgm2("rear") == inertia(heavier.rear_wheel, heavier.rear_motor) \
        != vehicle.axle_inertia_kgm2("rear")
    assert heavier.axle_inertia_kgm2("front") == vehicle.axle_inertia_kgm2("front")
    bigger = dataclasses.replace(vehicle.battery, cell_capacity_ah=vehicle.battery.cell_capacity_ah * 2)
    assert vehicle.battery.cell_capacity_c == vehicle.battery.cell_capacity_ah * 3600.0
    assert bigger.cell_capacity_c == bigger.cell_capacity_ah * 3600.0 == 2 * vehicle.battery.cell_capacity_c
