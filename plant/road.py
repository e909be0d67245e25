"""Spatially varying adhesion: the road as pieces of the vehicle file's surfaces along the travel.

``--surface`` takes a uniform surface (``dry``), a mu-jump ``A:B@X`` (road A, then road B from X
metres of travel on, e.g. ``dry:ice@20``), or a checkerboard ``A:B@X/L`` (A up to X, then B and A
alternating every L metres). The plant looks the road up once per control period at the distance
travelled at the start of the period (a jump takes effect within one period, at most V*T = 5.4 cm
at 60 mph and 2 ms). Pure: no bus, no clock.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

from plant.params import BodyParams, ParameterError, SurfaceParams
from plant.tire import peak_friction

_SPEC = re.compile(r"^(?P<a>[A-Za-z_][\w-]*):(?P<b>[A-Za-z_][\w-]*)@(?P<x>[0-9.eE+-]+)(?:/(?P<l>[0-9.eE+-]+))?$")
MAX_PIECES = 100_000   # a checkerboard is laid out only as far as a stop can reach


@dataclass(frozen=True)
class Road:
    """Surfaces by distance: ``first`` from 0, then ``switch_m`` (the first jump), then alternating
    every ``period_m`` (checkerboard) or ``second`` for good (``period_m`` None)."""

    spec: str
    first: str
    second: str | None = None
    switch_m: float = math.inf
    period_m: float | None = None

    @property
    def uniform(self) -> bool:
        return self.second is None

    @property
    def names(self) -> tuple[str, ...]:
        return (self.first,) if self.second is None else (self.first, self.second)

    def surface_at(self, distance_m: float) -> str:
        """The surface under the car at ``distance_m`` of travel."""
        if self.second is None or distance_m < self.switch_m:
            return self.first
        if self.period_m is None:
            return self.second
        return self.second if int((distance_m - self.switch_m) // self.period_m) % 2 == 0 else self.first

    def pieces(self, up_to_m: float) -> list[tuple[float, float, str]]:
        """(start, end, surface) pieces covering [0, ``up_to_m``]."""
        if self.second is None:
            return [(0.0, up_to_m, self.first)]
        pieces = [(0.0, min(self.switch_m, up_to_m), self.first)]
        start, name = self.switch_m, self.second
        while start < up_to_m and len(pieces) < MAX_PIECES:
            end = up_to_m if self.period_m is None else min(start + self.period_m, up_to_m)
            pieces.append((start, end, name))
            if self.period_m is None:
                break
            start, name = end, (self.first if name == self.second else self.second)
        return pieces

    def jumps_m(self, up_to_m: float) -> list[float]:
        """The distances where the surface changes, up to ``up_to_m``."""
        return [start for start, _, _ in self.pieces(up_to_m)[1:]]


def parse_road(spec: str, known: tuple[str, ...] | list[str]) -> Road:
    """A :class:`Road` from ``--surface``; a one-line :class:`ParameterError` naming what is wrong."""
    if spec in known:
        return Road(spec, spec)
    match = _SPEC.match(spec)
    if match is None:
        raise ParameterError(f"unknown surface {spec!r} (known: {', '.join(sorted(known))}; or a jump A:B@X, "
                             "a checkerboard A:B@X/L with X, L in metres)")
    for name in (match["a"], match["b"]):
        if name not in known:
            raise ParameterError(f"--surface {spec}: unknown surface {name!r} (known: {', '.join(sorted(known))})")
    try:
        switch = float(match["x"])
        period = None if match["l"] is None else float(match["l"])
    except ValueError:
        raise ParameterError(f"--surface {spec}: X and L must be numbers of metres") from None
    if not (math.isfinite(switch) and switch >= 0):
        raise ParameterError(f"--surface {spec}: the jump at X = {match['x']} m must be a finite distance >= 0")
    if period is not None and not (math.isfinite(period) and period > 0):
        raise ParameterError(f"--surface {spec}: the checkerboard length L = {match['l']} m must be positive")
    if match["a"] == match["b"]:
        return Road(spec, match["a"])
    return Road(spec, match["a"], match["b"], switch, period)


def ideal_stopping_distance_m(initial_speed_mps: float, body: BodyParams, road: Road,
                              surfaces: dict[str, SurfaceParams]) -> float:
    """Both axles at each piece's own tyre-curve peak, plus drag (Eq. 1), piece by piece [m].

    On a piece of constant mu, M*V' = -(mu*M*g + k*M*V^2), k = rho*C_d*A/(2M), so
    V^2 + mu*g/k decays as exp(-2k*x): a piece of length L takes V1 to
    V2^2 = (V1^2 + mu*g/k)*exp(-2k*L) - mu*g/k, and the car stops in it after
    ln(1 + k*V1^2/(mu*g))/(2k) if that is shorter than L (uniform road: one piece, the closed form
    of plant.equations.ideal_stopping_distance_m).
    """
    k = 0.5 * body.air_density_kgpm3 * body.drag_coefficient * body.frontal_area_m2 / body.mass_kg
    speed_sq, distance = initial_speed_mps ** 2, 0.0
    name, length = road.first, (math.inf if road.second is None else road.switch_m)
    while True:
        mu_g = peak_friction(surfaces[name]) * body.gravity_mps2
        to_stop = math.log1p(k * speed_sq / mu_g) / (2.0 * k)
        if to_stop <= length:
            return distance + to_stop
        speed_sq = (speed_sq + mu_g / k) * math.exp(-2.0 * k * length) - mu_g / k
        distance += length
        if road.period_m is None:
            name, length = road.second, math.inf
        else:
            name, length = (road.second if name == road.first else road.first), road.period_m
