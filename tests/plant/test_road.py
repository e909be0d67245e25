"""Roads of pieces (plant/road.py): parsing, lookup, and the piecewise ideal stopping distance
against the uniform closed form and a numerical integration."""
from __future__ import annotations

import math

import pytest

from plant.equations import ideal_stopping_distance_m as uniform_ideal
from plant.params import ParameterError, load_vehicle
from plant.road import Road, ideal_stopping_distance_m, parse_road
from plant.tire import peak_friction

VEHICLE = load_vehicle()
KNOWN = tuple(VEHICLE.surfaces)
V0 = 26.8224


def test_parse_uniform_jump_and_checkerboard():
    assert parse_road("wet", KNOWN) == Road("wet", "wet")
    jump = parse_road("dry:ice@20", KNOWN)
    assert (jump.first, jump.second, jump.switch_m, jump.period_m) == ("dry", "ice", 20.0, None)
    board = parse_road("ice:dry@5.5/2", KNOWN)
    assert (board.first, board.second, board.switch_m, board.period_m) == ("ice", "dry", 5.5, 2.0)
    assert parse_road("snow:snow@3", KNOWN).uniform


@pytest.mark.parametrize("spec, message", [
    ("gravel", "unknown surface 'gravel'"),
    ("dry:mud@20", "unknown surface 'mud'"),
    ("dry:ice@-1", "must be a finite distance >= 0"),
    ("dry:ice@20/0", "must be positive"),
    ("dry:ice@1e999", "must be a finite distance"),
    ("dry:ice@", "unknown surface 'dry:ice@'"),
])
def test_bad_specs_are_one_line_errors(spec, message):
    with pytest.raises(ParameterError, match=message) as caught:
        parse_road(spec, KNOWN)
    assert "\n" not in str(caught.value)


def test_surface_at_and_pieces():
    jump = parse_road("dry:ice@20", KNOWN)
    assert [jump.surface_at(x) for x in (0.0, 19.999, 20.0, 1e6)] == ["dry", "dry", "ice", "ice"]
    board = parse_road("dry:ice@20/10", KNOWN)
    assert [board.surface_at(x) for x in (19.9, 20.0, 29.9, 30.0, 39.9, 40.0)] == ["dry", "ice", "ice", "dry",
                                                                                  "dry", "ice"]
    assert board.pieces(45.0) == [(0.0, 20.0, "dry"), (20.0, 30.0, "ice"), (30.0, 40.0, "dry"), (40.0, 45.0, "ice")]
    assert board.jumps_m(45.0) == [20.0, 30.0, 40.0]
    assert jump.jumps_m(10.0) == []


@pytest.mark.parametrize("name", KNOWN)
def test_a_uniform_road_is_the_closed_form(name):
    road = parse_road(name, KNOWN)
    assert ideal_stopping_distance_m(V0, VEHICLE.body, road, VEHICLE.surfaces) == uniform_ideal(
        V0, VEHICLE.body, VEHICLE.surface(name))


def test_a_jump_beyond_the_stop_or_at_zero_is_one_surface():
    dry = uniform_ideal(V0, VEHICLE.body, VEHICLE.surface("dry"))
    ice = uniform_ideal(V0, VEHICLE.body, VEHICLE.surface("ice"))
    surfaces = VEHICLE.surfaces
    assert ideal_stopping_distance_m(V0, VEHICLE.body, parse_road(f"dry:ice@{dry + 0.01}", KNOWN), surfaces) == dry
    assert ideal_stopping_distance_m(V0, VEHICLE.body, parse_road("dry:ice@0", KNOWN), surfaces) == pytest.approx(ice)


def _integrated(road: Road, steps_per_m: int = 2000) -> float:
    """V dV/dx = -(mu(x)*g + k*V^2), RK4 in x with the speed squared as the state (exact pieces)."""
    body = VEHICLE.body
    k = 0.5 * body.air_density_kgpm3 * body.drag_coefficient * body.frontal_area_m2 / body.mass_kg
    h = 1.0 / steps_per_m
    x, w = 0.0, V0 * V0     # w = V^2: dw/dx = -2*(mu*g + k*w)
    while True:
        mu_g = peak_friction(VEHICLE.surface(road.surface_at(x + 0.5 * h))) * body.gravity_mps2

        def f(value):
            return -2.0 * (mu_g + k * value)
        k1 = f(w)
        k2 = f(w + 0.5 * h * k1)
        k3 = f(w + 0.5 * h * k2)
        k4 = f(w + h * k3)
        new = w + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if new <= 0.0:
            return x + h * w / (w - new)    # linear in the last step
        x, w = x + h, new


@pytest.mark.parametrize("spec", ["dry:ice@20", "ice:dry@20", "dry:ice@20/10", "snow:wet@7.5/3.25"])
def test_piecewise_ideal_matches_numerical_integration(spec):
    road = parse_road(spec, KNOWN)
    analytic = ideal_stopping_distance_m(V0, VEHICLE.body, road, VEHICLE.surfaces)
    assert analytic == pytest.approx(_integrated(road), rel=2e-4)
    # and it lies between the two surfaces' own ideals
    a, b = (uniform_ideal(V0, VEHICLE.body, VEHICLE.surface(name)) for name in road.names)
    assert min(a, b) < analytic < max(a, b)
    assert math.isfinite(analytic)
