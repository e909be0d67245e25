"""Reference deceleration and slip (Eq. 13-15) against an independent tyre curve."""
from __future__ import annotations

import pytest
from hypothesis import given, settings, strategies as st

from controller.reference import slip_reference
from ecu_test_support import SURFACES, ecu_params, indep_drag_n, indep_mu, indep_optimum


def _setup(surface_name: str):
    params = ecu_params(surface_name)
    return params.model.body, params.surface


@pytest.mark.parametrize("surface_name", SURFACES)
@pytest.mark.parametrize("speed_mps", [0.0, 5.0, 26.8224, 60.0])
def test_full_pedal_asks_peak_friction_and_clamped_slip(surface_name, speed_mps):
    body, surface = _setup(surface_name)
    lam_opt, mu_max = indep_optimum(surface)
    ref = slip_reference(1.0, speed_mps, body, surface)
    # Eq. 13 (braking sign) and Eq. 14: M*V'_ref + drag = -M*g*mu_max exactly at u_b = 1.
    assert ref.decel_ref_mps2 == pytest.approx(-(body.gravity_mps2 * mu_max + indep_drag_n(speed_mps, body) / body.mass_kg),
                                               rel=1e-9)
    assert ref.mu_ref == pytest.approx(-mu_max, abs=1e-9)
    # Eq. 15: -lambda_opt is clamped to 0.9*(-lambda_opt)
    assert ref.slip_ref == pytest.approx(-0.9 * lam_opt, abs=1e-8)


@pytest.mark.parametrize("surface_name", SURFACES)
@pytest.mark.parametrize("speed_mps", [3.0, 10.0, 30.0])
def test_half_pedal_slip_gives_the_eq14_friction(surface_name, speed_mps):
    body, surface = _setup(surface_name)
    _, mu_max = indep_optimum(surface)
    drag_term = indep_drag_n(speed_mps, body) / (body.mass_kg * body.gravity_mps2)
    ref = slip_reference(0.5, speed_mps, body, surface)
    expected = -0.5 * mu_max + 0.5 * drag_term
    # evaluate the tyre curve at the returned slip; the drag share is > 1e-5 at 3 m/s, far above the tolerance
    assert indep_mu(ref.slip_ref, surface) == pytest.approx(expected, abs=1e-9)
    assert abs(expected - (-0.5 * mu_max)) > 1e3 * 1e-9
    assert -0.9 * indep_optimum(surface)[0] < ref.slip_ref < 0.0  # not clamped, braking side


def test_light_pedal_at_high_speed_never_asks_drive_slip():
    body, surface = _setup("ice")
    # u_b = 0.001 at 60 m/s: mu_ref = -0.001*0.1 + 0.999*drag/(Mg) > 0
    ref = slip_reference(0.001, 60.0, body, surface)
    assert ref.mu_ref > 0.0
    assert ref.slip_ref == 0.0


@settings(max_examples=300, deadline=None)
@given(pedal=st.floats(0.0, 1.0), speed=st.floats(0.0, 60.0), surface_name=st.sampled_from(SURFACES))
def test_reference_slip_is_braking_side_and_within_margin(pedal, speed, surface_name):
    body, surface = _setup(surface_name)
    lam_opt, _ = indep_optimum(surface)
    ref = slip_reference(pedal, speed, body, surface)
    assert ref.slip_ref <= 0.0
    assert ref.slip_ref >= -0.9 * lam_opt - 1e-9
    assert ref.decel_ref_mps2 <= 0.0


@settings(max_examples=300, deadline=None)
@given(p1=st.floats(0.0, 1.0), p2=st.floats(0.0, 1.0), speed=st.floats(0.0, 60.0),
       surface_name=st.sampled_from(SURFACES))
def test_reference_slip_is_monotone_in_pedal(p1, p2, speed, surface_name):
    body, surface = _setup(surface_name)
    low, high = sorted((p1, p2))
    # more pedal asks at least as much (negative) slip
    assert slip_reference(high, speed, body, surface).slip_ref <= slip_reference(low, speed, body, surface).slip_ref + 1e-12
    assert slip_reference(high, speed, body, surface).mu_ref <= slip_reference(low, speed, body, surface).mu_ref + 1e-12
