"""Pacejka-Sharp magic formula for the longitudinal adhesion coefficient (Eq. 6).

mu(lambda) = mu_scale * D * sin(C * atan(B*lambda - E*(B*lambda - atan(B*lambda))))

The curve is odd in lambda: braking (lambda < 0) mirrors traction. Its peak sits where
C * atan(x) = pi/2 with x = B*lambda - E*(B*lambda - atan(B*lambda)); for |lambda| below the
peak slip (lambda_opt) the curve rises monotonically - the *stable* branch the controller
works on (Eq. 14-15). Pure functions over a surface's coefficients (:class:`MagicFormula`, which
:class:`plant.params.SurfaceParams` is: its derived constants call this module, so this module does not import it).
"""
from __future__ import annotations

import math
from typing import Protocol


class MagicFormula(Protocol):
    """The coefficients of Eq. 6 a surface gives (:class:`plant.params.SurfaceParams`), and its derived constants."""

    stiffness_b: float      # B
    shape_c: float          # C
    peak_d: float           # D
    curvature_e: float      # E
    mu_scale: float         # the road's scale of D
    peak_mu: float          # mu_scale * D
    optimal_slip: float     # lambda_opt (solve_optimal_slip, computed once)
    peak_friction: float    # mu(lambda_opt)


def friction_coefficient(slip: float, surface: MagicFormula) -> float:
    """mu_eqv(lambda), Eq. 6 [-]."""
    bx = surface.stiffness_b * slip
    x = bx - surface.curvature_e * (bx - math.atan(bx))
    return surface.peak_mu * math.sin(surface.shape_c * math.atan(x))    # peak_mu = mu_scale * D


def friction_slope(slip: float, surface: MagicFormula) -> float:
    """d mu / d lambda of Eq. 6 [-]."""
    b, e = surface.stiffness_b, surface.curvature_e
    bx = b * slip
    x = bx - e * (bx - math.atan(bx))
    dx = b * (1.0 - e) + e * b / (1.0 + bx * bx)
    return surface.peak_mu * math.cos(surface.shape_c * math.atan(x)) * surface.shape_c * dx / (1.0 + x * x)


def max_slope(surface: MagicFormula) -> float:
    """The largest |d mu / d lambda| (at lambda = 0): B*C*D*mu_scale [-]."""
    return surface.stiffness_b * surface.shape_c * surface.peak_d * surface.mu_scale


def optimal_slip(surface: MagicFormula) -> float:
    """lambda_opt > 0: the slip of the tyre-curve peak (traction side; braking uses -lambda_opt).

    :func:`solve_optimal_slip`, computed once per surface (``SurfaceParams.optimal_slip``)."""
    return surface.optimal_slip


def solve_optimal_slip(surface: MagicFormula) -> float:
    """:func:`optimal_slip`, solved (every call).

    Solves C*atan(x) = pi/2, i.e. x* = tan(pi/(2C)), for the slip with
    B*l - E*(B*l - atan(B*l)) = x* by bisection (x(l) is increasing for E <= 1).
    """
    target = math.tan(math.pi / (2.0 * surface.shape_c))
    b, e = surface.stiffness_b, surface.curvature_e

    def inner(slip: float) -> float:
        bx = b * slip
        return bx - e * (bx - math.atan(bx))

    low, high = 0.0, 1.0
    if inner(high) < target:
        return 1.0  # the curve still rises at full slip: its 'peak' is lambda = 1
    for _ in range(80):
        mid = 0.5 * (low + high)
        if inner(mid) < target:
            low = mid
        else:
            high = mid
    return 0.5 * (low + high)


def peak_friction(surface: MagicFormula) -> float:
    """mu_max = mu(lambda_opt) [-], computed once per surface (``SurfaceParams.peak_friction``)."""
    return surface.peak_friction


def slip_for_friction(mu: float, surface: MagicFormula) -> float:
    """Inverse of Eq. 6 on the stable branch: the slip with mu(lambda) = mu, |lambda| <= lambda_opt.

    |mu| beyond the peak saturates at +-lambda_opt. Odd like the curve itself.
    """
    lam_opt = surface.optimal_slip
    magnitude = abs(mu)
    if magnitude >= surface.peak_friction:
        return math.copysign(lam_opt, mu)
    low, high = 0.0, lam_opt
    # friction_coefficient(mid, surface) inlined, the same operations in the same order (bit for bit):
    # the bisection is the controller's costliest step at part pedal (60 evaluations a tick)
    b, e, c = surface.stiffness_b, surface.curvature_e, surface.shape_c
    scale = surface.peak_mu
    atan, sin = math.atan, math.sin
    for _ in range(60):
        mid = 0.5 * (low + high)
        bx = b * mid
        if scale * sin(c * atan(bx - e * (bx - atan(bx)))) < magnitude:
            low = mid
        else:
            high = mid
    return math.copysign(0.5 * (low + high), mu)
