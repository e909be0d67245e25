"""plant.tire: the magic formula (Eq. 6), its slope, peak and stable-branch inverse."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import brentq

from plant.params import SurfaceParams
from plant.tire import (friction_coefficient, friction_slope, max_slope, optimal_slip, peak_friction,
                        slip_for_friction)
from plant_testkit import SURFACE_NAMES, shipped_vehicle

surfaces = st.sampled_from(SURFACE_NAMES).map(lambda name: shipped_vehicle().surface(name))
slips = st.floats(-1.0, 1.0, allow_nan=False)


def _inner(slip: float, surface: SurfaceParams) -> float:
    """x(lambda) of Eq. 6, written out here independently."""
    bx = surface.stiffness_b * slip
    return bx - surface.curvature_e * (bx - math.atan(bx))


@given(slip=slips, surface=surfaces)
def test_mu_is_odd(slip, surface):
    assert friction_coefficient(-slip, surface) == -friction_coefficient(slip, surface)


def test_mu_matches_eq6_at_hand_checked_point():
    # dry, lambda = -0.1: x = 1 - 0.97*(1 - atan 1); mu = -sin(1.9*atan x)
    x = 1.0 - 0.97 * (1.0 - math.pi / 4.0)
    assert friction_coefficient(-0.1, shipped_vehicle().surface("dry")) == pytest.approx(-math.sin(1.9 * math.atan(x)),
                                                                                          rel=1e-14)
    assert friction_coefficient(0.0, shipped_vehicle().surface("dry")) == 0.0


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_optimal_slip_is_the_dense_argmax(name):
    surface = shipped_vehicle().surface(name)
    grid = np.linspace(0.0, 1.0, 100_001)   # step 1e-5
    mu = np.array([friction_coefficient(float(x), surface) for x in grid])
    assert optimal_slip(surface) == pytest.approx(grid[int(np.argmax(mu))], abs=1e-4)
    assert peak_friction(surface) >= mu.max() - 1e-12


@pytest.mark.parametrize("name, expected", [("dry", 0.1802), ("wet", 0.0882), ("snow", 0.3115), ("ice", 0.3894)])
def test_known_optimal_slips(name, expected):
    surface = shipped_vehicle().surface(name)
    # independent root of C*atan(x(lambda)) = pi/2
    root = brentq(lambda l: surface.shape_c * math.atan(_inner(l, surface)) - math.pi / 2, 1e-6, 1.0, xtol=1e-15)
    assert optimal_slip(surface) == pytest.approx(root, abs=1e-12)
    assert optimal_slip(surface) == pytest.approx(expected, abs=1e-4)


@pytest.mark.parametrize("name", SURFACE_NAMES)
@pytest.mark.parametrize("mu_scale", [1.0, 0.6])
def test_peak_friction_is_mu_scale_times_d(name, mu_scale):
    base = shipped_vehicle().surface(name)
    surface = SurfaceParams(base.stiffness_b, base.shape_c, base.peak_d, base.curvature_e, mu_scale)
    assert surface.shape_c * math.atan(_inner(optimal_slip(surface), surface)) == pytest.approx(math.pi / 2, abs=1e-12)
    assert peak_friction(surface) == pytest.approx(mu_scale * base.peak_d, rel=1e-12)
    assert optimal_slip(surface) == optimal_slip(base)   # the scale does not move the peak


def test_curve_still_rising_at_full_slip_has_peak_at_one():
    surface = SurfaceParams(10.0, 1.0, 1.0, 0.97, 1.0)   # C = 1: sin(atan x) is monotone
    assert optimal_slip(surface) == 1.0
    assert peak_friction(surface) == friction_coefficient(1.0, surface)


@settings(max_examples=300)
@given(slip=slips, surface=surfaces)
def test_slope_matches_central_difference(slip, surface):
    h = 1e-6
    numeric = (friction_coefficient(slip + h, surface) - friction_coefficient(slip - h, surface)) / (2 * h)
    assert friction_slope(slip, surface) == pytest.approx(numeric, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_max_slope_is_bcd_and_bounds_the_slope(name):
    surface = shipped_vehicle().surface(name)
    assert max_slope(surface) == pytest.approx(
        surface.stiffness_b * surface.shape_c * surface.peak_d * surface.mu_scale, rel=1e-12)
    assert friction_slope(0.0, surface) == pytest.approx(max_slope(surface), rel=1e-12)
    grid = np.linspace(-1.0, 1.0, 4001)
    assert max(abs(friction_slope(float(x), surface)) for x in grid) <= max_slope(surface) * (1 + 1e-12)


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_slope_positive_on_stable_branch_negative_beyond(name):
    surface = shipped_vehicle().surface(name)
    lam_opt = optimal_slip(surface)
    for x in np.linspace(0.0, lam_opt * 0.999, 50):
        assert friction_slope(float(x), surface) > 0
    if lam_opt < 0.99:
        assert friction_slope(min(1.0, lam_opt * 1.05), surface) < 0


@settings(max_examples=300)
@given(fraction=st.floats(0.0, 1.0), surface=surfaces)
def test_slip_for_friction_inverts_the_stable_branch(fraction, surface):
    lam = fraction * optimal_slip(surface)
    mu = friction_coefficient(lam, surface)
    assert slip_for_friction(mu, surface) == pytest.approx(lam, abs=1e-6)
    assert slip_for_friction(-mu, surface) == -slip_for_friction(mu, surface)
    assert slip_for_friction(-mu, surface) == pytest.approx(-lam, abs=1e-6)


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_slip_for_friction_saturates_beyond_peak(name):
    surface = shipped_vehicle().surface(name)
    lam_opt, peak = optimal_slip(surface), peak_friction(surface)
    for mu in (peak * (1 + 1e-9), peak + 0.1, 5.0):
        assert slip_for_friction(mu, surface) == lam_opt
        assert slip_for_friction(-mu, surface) == -lam_opt
    assert slip_for_friction(0.0, surface) == pytest.approx(0.0, abs=1e-15)
    # just below the peak stays on the stable branch (not the mirrored unstable slip)
    assert 0.5 * lam_opt < slip_for_friction(peak * 0.999, surface) < lam_opt


def test_curve_constants_cached_per_surface_equal_the_solved_values_and_follow_replace():
    """lambda_opt, mu_max and mu_scale*D are read several times a control tick: computed once per surface
    object (no hashing, no cache lookup), equal to the solver and to Eq. 6 written out, and a replaced
    surface computes its own."""
    import dataclasses

    from plant.params import vehicle_from_dict
    from plant.tire import solve_optimal_slip
    from plant_testkit import shipped_raw

    surface = vehicle_from_dict(shipped_raw()).surface("wet")     # a fresh instance: nothing cached yet
    assert "optimal_slip" not in vars(surface)
    lam_opt = solve_optimal_slip(surface)
    assert optimal_slip(surface) == surface.optimal_slip == lam_opt
    x = _inner(lam_opt, surface)
    assert peak_friction(surface) == surface.mu_scale * surface.peak_d * math.sin(surface.shape_c * math.atan(x))
    assert {"optimal_slip", "peak_friction", "peak_mu"} <= set(vars(surface))
    for slip in (-1.0, -0.31, -lam_opt, -1e-6, 0.0, 0.05, 0.9):   # Eq. 6 with the amplitude precomputed: bit for bit
        x = _inner(slip, surface)
        assert friction_coefficient(slip, surface) == (surface.mu_scale * surface.peak_d
                                                      * math.sin(surface.shape_c * math.atan(x)))
    stiffer = dataclasses.replace(surface, stiffness_b=2.0 * surface.stiffness_b, mu_scale=0.5)
    assert stiffer.optimal_slip == solve_optimal_slip(stiffer) != lam_opt
    assert stiffer.peak_friction == friction_coefficient(solve_optimal_slip(stiffer), stiffer) != surface.peak_friction
    assert stiffer.peak_mu == 0.5 * surface.peak_d
    assert surface == dataclasses.replace(surface) and hash(surface) == hash(dataclasses.replace(surface))
