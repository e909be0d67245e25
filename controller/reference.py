"""Reference deceleration and slip (Eq. 13-15).

Eq. 13 as printed (V'_ref = +u_b(...)) contradicts Eq. 14: the braking reference must be negative.
With V'_ref = -u_b * (g*mu_max + rho*C_d*A*V^2/(2*M)), Eq. 14 gives
    mu(lambda_ref) = (M*V'_ref + drag)/(M*g) = -u_b*mu_max + (1 - u_b)*drag/(M*g),
so full pedal (u_b = 1) asks for exactly -mu_max, i.e. lambda_ref = -lambda_opt, which Eq. 15
clamps to 0.9*lambda_opt (lambda_opt < 0 on the braking side). Equal slip is targeted on both
axles. While braking the reference is kept <= 0 (a tiny pedal at high speed would otherwise ask
for drive slip to cancel drag).
"""
from __future__ import annotations

from dataclasses import dataclass

from controller.records import fast_init
from plant.params import BodyParams, SurfaceParams
from plant.tire import slip_for_friction


@fast_init
@dataclass(frozen=True)
class SlipReference:
    decel_ref_mps2: float   # V'_ref (negative while braking) [m/s^2]
    mu_ref: float           # mu_eqv(lambda_ref) asked by Eq. 14 [-]
    slip_ref: float         # lambda_ref after Eq. 15 [-]


def slip_reference(brake_pedal: float, speed_mps: float, body: BodyParams, surface: SurfaceParams,
                   margin: float = 0.9) -> SlipReference:
    """lambda_ref for pedal u_b at speed V; ``margin`` is Eq. 15's 0.9."""
    return SlipReference(*reference_terms(brake_pedal, speed_mps, body, surface, margin))


def reference_terms(brake_pedal: float, speed_mps: float, body: BodyParams, surface: SurfaceParams,
                    margin: float = 0.9) -> tuple[float, float, float]:
    """:func:`slip_reference` as a plain ``(decel_ref_mps2, mu_ref, slip_ref)`` (the control step's form)."""
    mu_max = surface.peak_friction   # peak_friction(surface): computed once per surface, read without the call
    drag_n = body.drag_force_n(speed_mps)
    drag_per_mass = drag_n / body.mass_kg
    decel_ref = -brake_pedal * (body.gravity_mps2 * mu_max + drag_per_mass)                # Eq. 13 (sign fixed)
    mu_ref = (body.mass_kg * decel_ref + drag_n) / (body.mass_kg * body.gravity_mps2)  # Eq. 14
    # min(slip, 0.0) and max(floor, slip) written out (the operand the builtins return, without their ~0.12 us
    # call on Python 3.11: the control step's form)
    slip = slip_for_friction(mu_ref, surface)
    slip = 0.0 if 0.0 < slip else slip                                                      # min(., 0)
    floor = -margin * surface.optimal_slip   # optimal_slip(surface), read as mu_max above
    slip = slip if slip > floor else floor                                                  # Eq. 15: max(floor, .)
    return decel_ref, mu_ref, slip
